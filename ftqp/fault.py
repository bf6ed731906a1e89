"""The locked-joint fault model (paper Sec. 2.2 and 3.1).

A fault locks the joints of a set ``S``; the others, ``H``, stay healthy. The
locked joints stop contributing to the end-effector velocity, which loses
``b = sum_{k in S} j_k qd_k`` (the *lost contribution*).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from ._validation import as_jacobian, as_vector, count, joint_indices
from .errors import ShapeError


@dataclass(frozen=True)
class Fault:
    """A set of locked joints of an ``n``-joint arm (0-based indices).

    Construct it with :meth:`Fault.of`, which validates the indices.
    """

    n: int
    locked: tuple[int, ...]

    @classmethod
    def of(cls, n: int, locked) -> Fault:
        """Validate ``locked`` (0-based, distinct, not every joint) for an ``n``-joint arm."""
        if type(n) is not int or n < 1:
            n = count(n, "n", 1)
        return cls(n, joint_indices(locked, n))

    @property
    def healthy(self) -> tuple[int, ...]:
        """Indices of the joints that still move, ascending."""
        # Computed once; not functools.cached_property, whose lock costs more than the tuple on the hot path.
        healthy = self.__dict__.get("_healthy")
        if healthy is None:
            locked = set(self.locked)
            healthy = tuple(k for k in range(self.n) if k not in locked)
            object.__setattr__(self, "_healthy", healthy)
        return healthy

    @property
    def mask(self) -> np.ndarray:
        """Boolean mask of length ``n``, True on locked joints."""
        m = np.zeros(self.n, dtype=bool)
        m[list(self.locked)] = True
        return m

    def one_based(self) -> tuple[int, ...]:
        """The locked joints numbered as in the paper (1..n)."""
        return tuple(k + 1 for k in self.locked)


def check_inputs(J, qd, locked) -> tuple[np.ndarray, np.ndarray, Fault]:
    """Validate a Jacobian, joint velocities and a locked set together."""
    J = as_jacobian(J)
    qd = as_vector(qd, "qd")
    if qd.shape[0] != J.shape[1]:
        raise ShapeError(f"qd has length {qd.shape[0]} but J has {J.shape[1]} columns")
    return J, qd, Fault.of(J.shape[1], locked)


def lost_contribution(J, qd, locked) -> np.ndarray:
    r"""The end-effector velocity that the locked joints no longer produce.

    :math:`b = \sum_{k \in S} j_k \dot q_k` (the bracket of Eq. 48 and 56), shape
    ``(m,)``, in the units of ``J @ qd`` (m/s for position rows).
    """
    J, qd, fault = check_inputs(J, qd, locked)
    idx = list(fault.locked)
    return J[:, idx] @ qd[idx]


def reduced_jacobian(J, locked) -> np.ndarray:
    """``J`` without the locked columns (Eq. 9, 13, 16), shape ``(m, n - r)``."""
    J = as_jacobian(J)
    fault = Fault.of(J.shape[1], locked)
    return J[:, list(fault.healthy)]


def perturbation(J, qd, locked) -> tuple[np.ndarray, np.ndarray]:
    r"""The perturbations ``(Delta J, Delta qd)`` of Eq. 18-19 and 40.

    ``Delta J`` is ``-J`` on the locked columns and zero elsewhere;
    ``Delta qd`` is ``-qd`` on the locked joints and zero elsewhere:

    .. math::

        \Delta j_k = -j_k, \quad \Delta \dot q_k = -\dot q_k \quad (k \in S);
        \qquad \Delta j_k = 0, \quad \Delta \dot q_k = 0 \quad (k \in H).
    """
    J, qd, fault = check_inputs(J, qd, locked)
    mask = fault.mask
    dJ = np.where(mask, -J, 0.0)
    dqd = np.where(mask, -qd, 0.0)
    return dJ, dqd


def jump(J, qd, locked, u) -> np.ndarray:
    r"""End-effector velocity jump for a correction ``u`` (Eq. 23 and 41).

    .. math::

        \Delta \dot x = \Delta J\, \dot q + (J + \Delta J)\, u = -b + J_H u_H
        \qquad \text{(Eq. 22-23)};

    entries of ``u`` on locked joints are ignored because a locked joint cannot
    move (Eq. 20-22).
    """
    J, qd, fault = check_inputs(J, qd, locked)
    u = as_vector(u, "u", J.shape[1])
    h = list(fault.healthy)
    return J[:, h] @ u[h] - lost_contribution(J, qd, fault.locked)


def fault_sets(n: int, size: int | None = None, max_size: int | None = None) -> Iterator[tuple[int, ...]]:
    """Every fault set of an ``n``-joint arm, in the paper's ascending order (Eq. 55).

    Parameters
    ----------
    n : int
        Number of joints.
    size : int, optional
        Only sets of exactly this many locked joints (1..n-1).
    max_size : int, optional
        All sets of 1..max_size locked joints (default n - 1). Ignored when
        ``size`` is given.

    Yields
    ------
    tuple of int
        0-based locked joints, ascending.
    """
    n = count(n, "n", 1)
    if size is not None:
        sizes = [count(size, "size", 0)]
    else:
        sizes = list(range(1, (n - 1 if max_size is None else count(max_size, "max_size", 0)) + 1))
    for r in sizes:
        if not 1 <= r <= n - 1:
            raise ShapeError(f"fault set size must be in 1..{n - 1} for {n} joints, got {r}")
        yield from combinations(range(n), r)

"""Building the limit-aware QP, separately from solving it (docs/qp.md).

For a fault with reduced Jacobian ``J_H`` (m x h) and lost contribution ``b``,
the correction ``u`` of the healthy joints is bounded by ``lb <= u <= ub``
(:class:`ftqp.Limits`). Two formulations, each a ``qpsolvers.Problem`` that a
user can print, save and solve with any solver:

Lexicographic (exact, the default), two stages.

- Stage 1, variables ``x = (u, w)``, the residual ``w = J_H u - b`` kept as a
  variable so that ``J_H^T J_H`` is never formed (which would square the
  condition number)::

      min 1/2 ||w||^2   s.t.  [J_H  -I] x = b,   lb <= u <= ub,  w free.

- Stage 2, built from stage 1's answer ``u1`` (every stage-1 minimiser has the
  same ``J_H u``)::

      min 1/2 ||u||^2   s.t.  J_H u = J_H u1,   lb <= u <= ub.

  With no bound active this is ``pinv(J_H) b`` (Eq. 56) for square, fat and
  skinny ``J_H``.

Weighted (one QP, biased by O(lam))::

      min 1/2 ||w||^2 + lam/2 ||u||^2   s.t.  [J_H  -I] x = b,  lb <= u <= ub.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from qpsolvers import Problem

from .._validation import as_vector
from ..errors import InputError, LimitsError, OutputError, ShapeError, UnknownNameError
from ..fault import check_inputs
from ..limits import Limits

METHODS = ("lexicographic", "weighted")
DEFAULT_LAM = 1e-6
"""Default weight of ``1/2 ||u||^2`` in the weighted formulation.

In the units of ``J_H^T J_H``: m^2/rad^2 for position rows.
"""

_CAP = 1e300
"""Where :meth:`QPProblem.active` caps an infinite bound before scaling its tolerance."""

_STAGE1_CACHE: dict[tuple[int, int, float], tuple[np.ndarray, ...]] = {}
_INDEX_CACHE: dict[tuple[int, tuple[int, ...]], tuple[np.ndarray, np.ndarray]] = {}


def joint_index(n: int, locked: tuple[int, ...], healthy: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Read-only index arrays of the healthy and the locked joints, cached per fault.

    Indexing with an integer array skips the conversion that a list or tuple costs on every call.
    """
    key = (n, locked)
    cached = _INDEX_CACHE.get(key)
    if cached is None:
        cached = (_readonly(np.array(healthy, dtype=np.intp)), _readonly(np.array(locked, dtype=np.intp)))
        if len(_INDEX_CACHE) < 4096:  # pragma: no mutate (equivalent: the size bound of a cache)
            _INDEX_CACHE[key] = cached
    return cached


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _stage1_constants(h: int, m: int, lam: float) -> tuple[np.ndarray, ...]:
    """``P = diag(lam I_h, I_m)``, ``q = 0``, the ``-I_m`` block of ``A`` and infinite bounds, cached per shape.

    They depend on nothing else; building them per call would cost more than the solver does on small problems.
    """
    key = (h, m, lam)
    cached = _STAGE1_CACHE.get(key)
    if cached is None:
        P = np.zeros((h + m, h + m))
        P[np.arange(h), np.arange(h)] = lam
        P[np.arange(h, h + m), np.arange(h, h + m)] = 1.0
        cached = (
            _readonly(P),
            _readonly(np.zeros(h + m)),
            _readonly(-np.eye(m)),
            _readonly(np.full(h + m, -np.inf)),
            _readonly(np.full(h + m, np.inf)),
        )
        if len(_STAGE1_CACHE) < 256:  # pragma: no mutate (equivalent: the size bound of a cache)
            _STAGE1_CACHE[key] = cached
    return cached


def stage1_problem(J_H: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, lam: float = 0.0) -> Problem:
    """Stage 1 (``lam = 0``) or the weighted QP as a ``qpsolvers.Problem`` in the variables ``x = (u, w)``.

    ``min 1/2 ||w||^2 + lam/2 ||u||^2  s.t.  J_H u - w = b,  lb <= u <= ub``.
    """
    m, h = J_H.shape
    P, q, minus_eye, lo, hi = _stage1_constants(h, m, lam)
    # A copy per problem: solvers receive writable arrays and the cache stays intact.
    P, q, lo, hi = P.copy(), q.copy(), lo.copy(), hi.copy()
    A = np.empty((m, h + m))
    A[:, :h] = J_H
    A[:, h:] = minus_eye
    lo[:h] = lb
    hi[:h] = ub
    return Problem(P, q, None, None, A, np.array(b, dtype=float), lo, hi)


def stage2_problem(J_H: np.ndarray, lb: np.ndarray, ub: np.ndarray, u1: np.ndarray) -> Problem:
    """Stage 2, ``min 1/2 ||u||^2  s.t.  J_H u = J_H u1,  lb <= u <= ub``, with ``u1`` clipped into the box.

    The clip keeps the right-hand side the image of a feasible point, so stage 2
    stays feasible despite a solver's tolerances on ``u1``.
    """
    h = J_H.shape[1]
    u1 = np.minimum(np.maximum(u1, lb), ub)
    return Problem(np.eye(h), np.zeros(h), None, None, J_H, J_H.dot(u1), np.array(lb), np.array(ub))


@dataclass(eq=False)
class QPProblem:
    """The limit-aware QP of one fault, ready to be solved or inspected.

    Build it with :func:`build`. Arrays are read-only.

    Attributes
    ----------
    J : numpy.ndarray, shape (m, n)
        Jacobian at the fault instant.
    qd : numpy.ndarray, shape (n,)
        Joint velocities just before the fault (rad/s).
    locked, healthy : tuple of int
        0-based joint indices.
    J_H : numpy.ndarray, shape (m, h)
        Reduced Jacobian (Eq. 9, 13, 16).
    b : numpy.ndarray, shape (m,)
        Lost contribution ``J[:, locked] @ qd[locked]``.
    lb, ub : numpy.ndarray, shape (h,)
        Bounds on the correction ``u`` of the healthy joints (rad/s); may be infinite.
    method : {"lexicographic", "weighted"}
    lam : float
        Weight of ``1/2 ||u||^2`` in the weighted formulation (0 for lexicographic).
    conflicts : tuple of ftqp.limits.BoundConflict
        Limits that could not all hold on some healthy joint, and which one
        yielded (:meth:`ftqp.Limits.resolve`); empty when none conflicted.
    build_time : float
        Seconds that :func:`build` took (validation, bounds, problem data).
    """

    J: np.ndarray = field(repr=False)
    qd: np.ndarray = field(repr=False)
    locked: tuple[int, ...]
    healthy: tuple[int, ...]
    J_H: np.ndarray = field(repr=False)
    b: np.ndarray = field(repr=False)
    lb: np.ndarray = field(repr=False)
    ub: np.ndarray = field(repr=False)
    method: str = "lexicographic"
    lam: float = 0.0
    conflicts: tuple = ()
    build_time: float = 0.0
    _stage1: Problem | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        """Number of joints of the arm."""
        return self.J.shape[1]

    @property
    def m(self) -> int:
        """Number of task rows."""
        return self.J.shape[0]

    @property
    def stage1(self) -> Problem:
        """Stage 1 (lexicographic) or the single QP (weighted), variables ``(u, w)``."""
        if self._stage1 is None:
            self._stage1 = stage1_problem(self.J_H, self.b, self.lb, self.ub, self.lam)
        return self._stage1

    def stage2(self, u1) -> Problem:
        """Stage 2 of the lexicographic QP, built from stage 1's answer ``u1`` (shape (h,)).

        ``min 1/2 ||u||^2  s.t.  J_H u = J_H u1,  lb <= u <= ub``. ``u1`` is clipped
        into the box first, so that the right-hand side is the image of a
        feasible point and stage 2 stays feasible despite a solver's tolerances.
        """
        if self.method != "lexicographic":
            raise InputError("stage2 exists only for method='lexicographic'")
        return stage2_problem(self.J_H, self.lb, self.ub, as_vector(u1, "u1", self.J_H.shape[1]))

    def stages(self) -> int:
        """How many QPs the method solves: 2 (lexicographic) or 1 (weighted)."""
        return 2 if self.method == "lexicographic" else 1

    @property
    def index(self) -> tuple[np.ndarray, np.ndarray]:
        """Integer index arrays of the healthy and the locked joints (read-only)."""
        return joint_index(self.n, self.locked, self.healthy)

    def full(self, u_H: np.ndarray) -> np.ndarray:
        """A correction on the healthy joints, as a length-n vector with zeros on the locked ones."""
        u = np.zeros(self.n)
        u[list(self.healthy)] = u_H
        return u

    def active(self, u_H: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
        """Which bound each healthy joint's ``u`` sits on: -1 lower, +1 upper, 0 none (shape (h,))."""
        # Infinite bounds are capped (not masked) before scaling: inf - inf would be NaN; this is the hot path.
        tol_lo = rtol * (1.0 + np.minimum(np.abs(self.lb), _CAP))
        tol_hi = rtol * (1.0 + np.minimum(np.abs(self.ub), _CAP))
        act = (u_H >= self.ub - tol_hi).view(np.int8) - (u_H <= self.lb + tol_lo).view(np.int8)
        return act

    def summary(self) -> str:
        """A readable description: sizes, shape of ``J_H``, bounds per joint (1-based)."""
        h = self.J_H.shape[1]
        m = self.m
        shape = "square" if h == m else ("fat" if h > m else "skinny")
        lines = [
            f"ftqp QP ({self.method}{f', lam={self.lam:g}' if self.method == 'weighted' else ''}): "
            f"{self.n} joints, locked {[k + 1 for k in self.locked]} (1-based), "
            f"J_H {m} x {h} ({shape}), ||b|| = {np.linalg.norm(self.b):.6g}",
            "  stage 1: min 1/2||w||^2" + (f" + {self.lam:g}/2||u||^2" if self.method == "weighted" else "")
            + f"  s.t. J_H u - w = b, lb <= u <= ub   ({h + m} variables, {m} equalities)",
        ]
        if self.method == "lexicographic":
            lines.append(f"  stage 2: min 1/2||u||^2  s.t. J_H u = J_H u1, lb <= u <= ub   ({h} variables)")
        lines.append("  joint        lb (rad/s)       ub (rad/s)")
        for k, lo, hi in zip(self.healthy, self.lb, self.ub, strict=True):  # pragma: no mutate (equal lengths)
            lines.append(f"  {k + 1:5d} {lo:16.6g} {hi:16.6g}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        h = self.J_H.shape[1]
        finite = int(np.sum(np.isfinite(self.lb)) + np.sum(np.isfinite(self.ub)))
        return (
            f"QPProblem(method={self.method!r}, n={self.n}, locked={list(self.locked)}, "
            f"J_H={self.m}x{h}, finite bounds={finite}"
            + (f", lam={self.lam:g}" if self.method == "weighted" else "")
            + ")"
        )

    def save(self, path) -> Path:
        """Save to a ``.npz`` file (the data needed to rebuild every stage); returns the path."""
        if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
            raise InputError(f"path must be a file path, got {path!r}")
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        # Written beside the target and renamed: an interrupted or failed save leaves no partial file.
        part = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.part")
        try:
            with open(part, "wb") as f:
                np.savez(f, J=self.J, qd=self.qd, locked=np.asarray(self.locked, dtype=int), lb=self.lb,
                         ub=self.ub, method=np.array(self.method), lam=np.array(self.lam))
            os.replace(part, path)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
        finally:
            with contextlib.suppress(FileNotFoundError, NotADirectoryError):  # never written: nothing to remove
                part.unlink()
        return path

    @classmethod
    def load(cls, path) -> QPProblem:
        """Load a problem saved by :meth:`save` (``InputError`` if the file is missing or not such a problem)."""
        try:
            # allow_pickle None or omitted is numpy's default False; True is tested (tests/test_mutation_problem.py).
            with np.load(Path(path), allow_pickle=False) as data:  # pragma: no mutate (equivalent: see above)
                J, qd = data["J"], data["qd"]
                locked = data["locked"].tolist()
                lb, ub = np.array(data["lb"], dtype=float), np.array(data["ub"], dtype=float)
                method, lam = str(data["method"]), float(data["lam"])
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            raise InputError(f"cannot load a QPProblem from {path}: {' '.join(str(exc).split())[:120]}") from None
        J, qd, fault = check_inputs(J, qd, locked)
        h = len(fault.healthy)
        if lb.shape != (h,) or ub.shape != (h,):
            raise ShapeError(f"{path}: lb and ub need one entry per healthy joint ({h}), got {lb.shape}, {ub.shape}")
        return _make(J, qd, fault.locked, fault.healthy, lb, ub, method, lam)


def _make(J, qd, locked, healthy, lb, ub, method, lam, conflicts=()) -> QPProblem:
    H, L = joint_index(J.shape[1], locked, healthy)
    J_H = J[:, H]
    with np.errstate(over="ignore"):  # beyond the range: inf, which solve refuses (scaling.Scaling.of)
        b = J[:, L].dot(qd[L])
    return QPProblem(
        J=J,
        qd=qd,
        locked=locked,
        healthy=healthy,
        J_H=J_H,
        b=b,
        lb=_readonly(lb),
        ub=_readonly(ub),
        method=method,
        lam=lam,
        conflicts=tuple(conflicts),
    )


def check_method(method: str, lam) -> float:
    """Validate ``method`` and ``lam``; return the weight to use (0 for lexicographic)."""
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; use one of {METHODS}")
    if method == "lexicographic":
        if lam is not None:
            raise InputError("lam is the weight of the weighted method; method='lexicographic' takes none")
        return 0.0
    lam = DEFAULT_LAM if lam is None else lam
    try:
        lam = float(lam)
    except (TypeError, ValueError) as exc:
        raise InputError(f"lam must be a positive number, got {lam!r}") from exc
    if not np.isfinite(lam) or lam <= 0:
        raise InputError(f"lam must be positive and finite, got {lam}")
    return lam


def bounds_for(limits: Limits | None, qd: np.ndarray, healthy: np.ndarray):
    """Bounds ``(lb, ub)`` on ``u`` for the healthy joints and the limit conflicts settled on the way."""
    if limits is None:
        h = len(healthy)
        return np.full(h, -np.inf), np.full(h, np.inf), ()
    if not isinstance(limits, Limits):
        raise LimitsError(f"limits must be an ftqp.Limits, got {type(limits).__name__}")
    if limits.n is not None and limits.n != qd.shape[0]:
        raise LimitsError(f"limits are for {limits.n} joints but the arm has {qd.shape[0]}")
    return limits.resolve(qd, healthy)


def build(
    J,
    qd,
    locked,
    limits: Limits | None = None,
    *,
    method: str = "lexicographic",
    lam: float | None = None,
) -> QPProblem:
    r"""Build the limit-aware QP of a fault without solving it (docs/qp.md).

    The correction :math:`u` of the healthy joints, bounded by :math:`u_{\min} \le u \le u_{\max}`
    (``lb``, ``ub``: the ``limits``), with the residual :math:`w = J_H u - b` kept as a
    variable so that :math:`J_H^T J_H` is never formed. Lexicographic (the default):

    .. math::

        \text{stage 1:} \quad \min_{u, w}\ \tfrac12 \lVert w \rVert^2
        \quad \text{s.t.} \quad J_H u - w = b, \quad u_{\min} \le u \le u_{\max};

        \text{stage 2:} \quad \min_{u}\ \tfrac12 \lVert u \rVert^2
        \quad \text{s.t.} \quad J_H u = J_H u_1, \quad u_{\min} \le u \le u_{\max},

    with :math:`u_1` stage 1's answer. With no bound active, stage 2 gives
    :math:`J_H^{+} b`, the paper's Eq. 56. Weighted (one QP, biased by
    :math:`O(\lambda)`):

    .. math::

        \min_{u, w}\ \tfrac12 \lVert w \rVert^2 + \tfrac{\lambda}{2} \lVert u \rVert^2
        \quad \text{s.t.} \quad J_H u - w = b, \quad u_{\min} \le u \le u_{\max}.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Jacobian at the fault instant.
    qd : array_like, shape (n,)
        Joint velocities just before the fault (rad/s).
    locked : sequence of int
        0-based indices of the joints that lock.
    limits : ftqp.Limits, optional
        Joint limits of the whole arm; none means unbounded.
    method : {"lexicographic", "weighted"}
    lam : float, optional
        Weight of ``1/2 ||u||^2`` for ``method="weighted"`` (default
        :data:`DEFAULT_LAM`).

    Returns
    -------
    QPProblem
        ``.stage1`` is a ``qpsolvers.Problem``; ``.stage2(u1)`` builds stage 2.

    Raises
    ------
    ftqp.errors.InfeasibleBoundsError
        The limits cannot all hold (the message names the joints, 1-based).
    """
    t0 = time.perf_counter()
    lam_value = check_method(method, lam)
    J, qd, fault = check_inputs(J, qd, locked)
    lb, ub, conflicts = bounds_for(limits, qd, joint_index(J.shape[1], fault.locked, fault.healthy)[0])
    prob = _make(J, qd, fault.locked, fault.healthy, lb, ub, method, lam_value, conflicts)
    prob.build_time = time.perf_counter() - t0
    return prob


__all__ = ["DEFAULT_LAM", "METHODS", "QPProblem", "build", "stage1_problem", "stage2_problem"]

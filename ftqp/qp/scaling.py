"""Normalising a fault's QP by powers of two, so that its answer does not depend on units.

The QP is homogeneous: scaling ``qd`` and every limit by ``a`` scales the
answer ``u`` by ``a``; scaling ``J`` by ``c`` leaves ``u`` unchanged. ftqp
therefore solves and certifies every problem in normalised units,

    J_H = s_J J',   u = s_u u',   b = s_J s_u b',   lb = s_u lb',   ub = s_u ub',

where ``s_J`` is ``||J_H||_F`` and ``s_u`` the velocity scale ``||b|| /
||J_H||_F``, each rounded down to a power of two. Multiplying by a power of two is
exact in floating point, so a problem scaled by ``2^k`` maps onto the very
same normalised problem, and any other scaling onto one that differs by a
rounding of its inputs: the tolerances (``ftqp.qp.activeset``), which are
relative to the normalised problem's own size, are then scale-invariant. The
norms are computed without overflow, so a Jacobian of 1e155 or 1e-155 is as
good as one of 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..closed_form import safe_norm
from ..errors import InputError


def _power_of_two(x: float) -> float:
    """A power of two within a factor of two of ``x > 0``, kept within the normal floating-point range."""
    exponent = math.frexp(x)[1]
    return math.ldexp(0.5, max(-1000, min(1000, exponent)))  # pragma: no mutate (equivalent: any clamp well inside)


@dataclass(frozen=True)
class Scaling:
    """The powers of two that map a problem onto its normalised form.

    Attributes
    ----------
    jacobian : float
        ``s_J``, the size of ``J_H`` (task units per joint unit, e.g. m/rad).
    velocity : float
        ``s_u``, the size of the correction ``u`` (rad/s).
    jacobian_norm, b_norm : float
        ``||J_H||_F`` and ``||b||``, in physical units.
    """

    jacobian: float = 1.0
    velocity: float = 1.0
    jacobian_norm: float = 1.0
    b_norm: float = 0.0

    @property
    def norms(self) -> tuple[float, float]:
        """``||J'||_F`` and ``||b'||`` of the normalised problem (exact: the scalings are powers of two)."""
        return self.jacobian_norm / self.jacobian, self.b_norm / (self.jacobian * self.velocity)

    @classmethod
    def of(cls, J_H: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Scaling:
        """The scaling of one problem: ``s_J`` from ``||J_H||_F``, ``s_u`` from ``||b|| / ||J_H||_F``.

        When nothing is lost (``b = 0``), the velocity scale comes from the
        bounds that exclude ``u = 0`` (a position limit that forces a joint to
        move), and is 1 when there is none (then ``u = 0`` is the answer).
        """
        nJ = safe_norm(J_H)
        nb = safe_norm(b)
        if not (math.isfinite(nJ) and math.isfinite(nb)):
            raise InputError("||J_H|| or the lost contribution ||b|| = ||J[:, locked] @ qd[locked]|| exceeds the "
                             "floating-point range (1.8e308); rescale J or qd (the answer scales with them)")
        s_J = _power_of_two(nJ) if nJ > 0 else 1.0
        v = nb / s_J
        if not v > 0:
            push = np.concatenate([np.maximum(lb, 0.0), np.maximum(-ub, 0.0)])
            push = push[np.isfinite(push)]
            v = float(np.max(push, initial=0.0))
        s_u = _power_of_two(v) if v > 0 and math.isfinite(v) else 1.0
        return cls(s_J, s_u, nJ, nb)

    def problem(self, J_H, b, lb, ub) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``J', b', lb', ub'``: the normalised problem (exact: powers of two)."""
        return J_H / self.jacobian, b / (self.jacobian * self.velocity), lb / self.velocity, ub / self.velocity


__all__ = ["Scaling"]

"""KKT residuals: one home for every check of a QP answer.

Two kinds of check live here:

- :func:`residuals` and :func:`scaled_violation`: the KKT conditions of any
  QP in qpsolvers' form at a point ``(x, y, z, z_box)``, as absolute
  infinity norms (:class:`ftqp.qp.StageResult`) or scaled by the size of
  their terms (a sanity check of a backend's "optimal");
- :func:`certify`: whether a correction ``u`` of a fault's QP is the
  lexicographic optimum, by ftqp's certificate (:mod:`ftqp.qp.activeset`,
  docs/qp.md), computed independently of any solver's multipliers. The
  benchmark's success test uses it.

Multipliers follow the qpsolvers convention: ``P x + q + G^T z + A^T y +
z_box = 0`` with ``z_box <= 0`` on an active lower bound and ``>= 0`` on an
active upper one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import as_bounds, as_float_array, as_vector, number
from ..closed_form import default_rtol
from ..errors import InputError, ShapeError
from . import activeset
from .scaling import Scaling


def _inf_norm(x) -> float:
    return float(np.max(np.abs(x), initial=0.0))


def residuals(problem, x, y=None, z=None, z_box=None) -> tuple[float, float]:
    """``(primal, dual)`` residuals of a ``qpsolvers.Problem`` at ``x`` (absolute infinity norms).

    Primal: the largest violation of ``G x <= h``, ``A x = b`` and the bounds.
    Dual: ``||P x + q + G^T z + A^T y + z_box||_inf`` (inf when a needed
    multiplier is missing). Missing ``z_box`` entries (a shorter vector)
    count as zero.
    """
    x = np.asarray(x, dtype=float)
    # Sparse matrices (scipy.sparse) work as they are: their products with a vector are dense vectors.
    P, q, G, h, A, b = problem.P, problem.q, problem.G, problem.h, problem.A, problem.b
    primal = 0.0
    grad = P @ x + q
    if G is not None:
        primal = max(primal, float(np.max(G @ x - h, initial=0.0)))
        if z is None:
            return primal, math.inf
        grad = grad + G.T @ z
    if A is not None:
        primal = max(primal, _inf_norm(A @ x - b))
        if y is None:
            return primal, math.inf
        grad = grad + A.T @ y
    if problem.lb is not None:
        primal = max(primal, float(np.max(problem.lb - x, initial=0.0)))
    if problem.ub is not None:
        primal = max(primal, float(np.max(x - problem.ub, initial=0.0)))
    if problem.lb is not None or problem.ub is not None:
        if z_box is None:
            return primal, math.inf
        zb = np.zeros_like(x)
        zb[: len(z_box)] = z_box
        grad = grad + zb
    return primal, _inf_norm(grad)


def scaled_violation(P, q, a, lba, uba, lbx, ubx, x, lam_a, lam_x) -> float:
    """Scaled violation of the KKT conditions of a QP in CasADi's conic form.

    ``min 1/2 x^T P x + q^T x  s.t.  lba <= a x <= uba,  lbx <= x <= ubx``.
    Primal feasibility is scaled by ``1 + max(|x|, |a x|)``, stationarity
    ``P x + q + a^T lam_a + lam_x = 0`` by ``1 +`` the largest of its terms, and
    complementarity (a positive multiplier only on an active upper bound, a
    negative one only on an active lower bound) by the product of both
    scales. Returns the largest of the three.
    """
    ax = a @ x
    primal_scale = 1.0 + max(np.abs(x).max(initial=0.0), np.abs(ax).max(initial=0.0))
    primal = max(
        np.max(lba - ax, initial=0.0),
        np.max(ax - uba, initial=0.0),
        np.max(lbx - x, initial=0.0),
        np.max(x - ubx, initial=0.0),
    )
    terms = (P @ x, q, a.T @ lam_a, lam_x)
    dual_scale = 1.0 + max(np.abs(t).max(initial=0.0) for t in terms)
    dual = np.abs(sum(terms)).max(initial=0.0)

    def complementarity(lam, value, lower, upper) -> float:
        # On an infinite bound the multiplier itself must vanish: its gap counts as primal_scale.
        gap_up = np.where(np.isinf(upper), primal_scale, upper - value)
        gap_low = np.where(np.isinf(lower), primal_scale, value - lower)
        up = np.maximum(lam, 0.0) * np.abs(gap_up)
        low = np.minimum(lam, 0.0) * np.abs(gap_low)
        return max(np.abs(up).max(initial=0.0), np.abs(low).max(initial=0.0))

    comp = max(complementarity(lam_a, ax, lba, uba), complementarity(lam_x, x, lbx, ubx))
    return float(max(primal / primal_scale, dual / dual_scale, comp / (primal_scale * dual_scale)))


@dataclass(frozen=True)
class Verdict:
    """What :func:`certify` found for a correction ``u``.

    Attributes
    ----------
    certified : bool
        ``u`` is the certified lexicographic optimum to ``rtol`` (:data:`CERTIFY_RTOL`).
    distance : float
        ``max_i |u_i - u*_i| / (max|u*| + min(s_u, ub_i - lb_i))``: ``u*`` the certified optimum, ``s_u`` the
        velocity scale (``inf`` when ``u`` is outside the box beyond ``rtol`` times that scale or no optimum was
        certified).
    dual_violation : float
        The largest normalised wrong-sign multiplier over its tolerance on the face read off ``u`` (``inf``
        when that face's optimum is not certified as it is: ``u`` is then on no optimal face).
    """

    certified: bool
    distance: float
    dual_violation: float


CERTIFY_RTOL = 1e-7
"""How close (relative) a correction must be to the certified optimum for :func:`certify` to accept it."""


def certify(J_H, b, lb, ub, u, rtol: float = CERTIFY_RTOL) -> Verdict:
    """Whether ``u`` is the lexicographic optimum of ``min ||J_H u - b||, then min ||u||`` within the box.

    The face is read off ``u`` (joints within tolerance of a bound are held)
    and ftqp's active-set method goes from it to the certified optimum ``u*``
    (no step when ``u``'s face is the optimum's). ``u`` passes when it is in
    the box and within ``rtol`` of ``u*`` in the distance of
    :class:`Verdict`, and its jump exceeds ``u*``'s by at most ``rtol ||b||``
    plus the jump's rounding (docs/qp.md, "What certified means").
    Scale-invariant.

    Raises
    ------
    ftqp.errors.InputError
        ``J_H`` not a finite ``m x h`` matrix, ``b`` not a finite vector of length ``m``, ``lb``/``ub`` not
        vectors of length ``h`` without NaN (``+-inf``: no bound) or with ``lb > ub``, ``u`` not a finite vector
        of length ``h``, or ``rtol`` not a positive finite number.
    """
    J_H = as_float_array(J_H, "J_H", ndim=2)
    if 0 in J_H.shape:
        raise ShapeError(f"J_H must have at least one row and one column, got shape {J_H.shape}")
    m, h = J_H.shape
    b, u = as_vector(b, "b", m), as_vector(u, "u", h)
    lb, ub = as_bounds(lb, "lb", h), as_bounds(ub, "ub", h)
    if (lb > ub).any():
        raise InputError(f"lb > ub at healthy columns {np.flatnonzero(lb > ub).tolist()} (0-based)")
    return certify_unchecked(J_H, b, lb, ub, u, number(rtol, "rtol", positive=True))


def _unit(lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Each joint's absolute term of the distance: its box width, at most the velocity scale (1 here)."""
    width = ub - lb
    return np.where(width < 1.0, width, 1.0)  # an infinite width (no bound) too: 1


def _sigma_min(J: np.ndarray) -> float:
    """The smallest singular value of ``J`` above the rank threshold of :func:`ftqp.closed_form` (1 if none)."""
    s = np.linalg.svd(J, compute_uv=False)
    kept = s[s > default_rtol(*J.shape) * s[0]] if s.size and s[0] > 0 else s[:0]
    return float(kept[-1]) if kept.size else 1.0


def certify_unchecked(J_H, b, lb, ub, u, rtol: float = CERTIFY_RTOL) -> Verdict:
    """:func:`certify` without its input checks, for :func:`ftqp.solve`, whose arrays are checked once."""
    scaling = Scaling.of(J_H, b, lb, ub)
    J, bn, lbn, ubn = scaling.problem(J_H, b, lb, ub)
    un = np.asarray(u) / scaling.velocity
    size = _inf_norm(un)
    unit = _unit(lbn, ubn)
    slack = rtol * (size + unit)
    if np.any(un < lbn - slack) or np.any(un > ubn + slack):
        return Verdict(False, math.inf, math.inf)
    act = activeset.guess_active(un, lbn, ubn)
    point = activeset.solve(J, bn, lbn, ubn, act, steps=0)
    dual = math.inf if point is None else point.dual_violation
    if point is None:
        # u's face is not the optimum's as read (a joint held in a box narrower than the guess's tolerance, or
        # multipliers that are rounding on a degenerate face): the method's steps find the optimum's.
        point = activeset.solve(J, bn, lbn, ubn, act, np.minimum(np.maximum(un, lbn), ubn))
        if point is None:
            return Verdict(False, math.inf, math.inf)
    optimum = point.u
    top = _inf_norm(optimum)
    # The rounding of a jump, and how far it leaves u undetermined along J_H's smallest singular direction.
    rounding = 64.0 * default_rtol(*J.shape) * math.hypot(*J.ravel().tolist()) * max(size, top)
    excess = np.maximum(np.abs(un - optimum) - rounding / _sigma_min(J), 0.0)
    scale = top + unit  # 0 only for a joint whose box is the point 0 when u* = 0: any excess is then infinite
    distance = _inf_norm(np.divide(excess, scale, out=np.where(excess > 0, math.inf, 0.0), where=scale > 0))
    # The distance bounds the jump's excess by ||J|| max|u*|, loose where max|u*| is far above the velocity scale
    # (ill-conditioned J_H): the jump is compared too, to rtol ||b|| plus its rounding (docs/qp.md).
    w = J.dot(un) - bn
    jump, least = math.sqrt(float(w.dot(w))), math.sqrt(float(point.w.dot(point.w)))
    b_norm = math.hypot(*bn.tolist())
    certified = distance <= rtol and jump <= least + rtol * b_norm + rounding
    return Verdict(certified, distance, dual)


__all__ = ["CERTIFY_RTOL", "Verdict", "certify", "residuals", "scaled_violation"]

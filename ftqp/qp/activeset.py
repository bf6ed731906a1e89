"""ftqp's exact active-set method for the lexicographic QP, and its certificate (docs/qp.md).

Everything here works on the normalised problem (:mod:`ftqp.qp.scaling`):
the tolerances are relative to its size, hence scale-invariant.

On a face of the box (the joints of an active set ``A`` held at their bounds
``c_A``, the others ``F`` free) the lexicographic optimum has a closed form,
``u_F = pinv(J_F) (b - J_A c_A)``: the least-squares solution on the face of
least norm, which is what stage 1 then stage 2 give on that face. The method
is a primal active-set method on faces (as Stark and Parker's BVLS, with the
lexicographic objective):

1. solve the face; if a free joint would leave its bounds, step towards the
   face's optimum as far as the box allows and hold the joint that blocks;
2. otherwise the face's optimum is the iterate; check the KKT conditions of
   both stages (below); release the bound whose multiplier is most wrong, or
   stop: the point is certified.

Each step lowers the objective (stage 1's, then stage 2's) or holds one more
joint, so the method ends at the optimum from any start; started from a
solver's active set it usually ends at once, and then it is the *polishing*
of that solver's answer.

The certificate (what "optimal" means):

- primal: ``lb <= u <= ub`` (to ``FEAS_RTOL (1 + max|u|)``; the answer is
  then clipped into the box), and ``u_F`` is the face's least-norm
  least-squares solution;
- stage 1: for each held joint ``i``, let ``p_i = pinv(J_F) j_i`` and
  ``d_i = j_i - J_F p_i``, the part of its column that the free joints cannot
  produce. Its multiplier, measured along that unit direction,
  ``mu_i = d_i^T w / ||d_i||`` (``w = J_H u - b``, the jump), is how fast
  releasing the joint alone would shrink the jump. It must have the right sign
  to ``DUAL_RTOL ||b||`` plus the rounding of the jump,
  ``64 max(m, h) eps ||J_H||_F max|u|``. This is the sign test in a
  well-conditioned basis: the raw multiplier ``j_i^T w`` of an
  ill-conditioned ``J_H`` is small along its small singular directions
  whatever the face, and a test on it accepts wrong faces. A joint whose
  ``||d_i||`` is below the rank tolerance of :func:`ftqp.closed_form`
  cannot change the jump (``mu_i = 0``);
- stage 2: a joint held by stage 1 (``mu_i`` of the right sign, beyond the
  tolerance) stays at its bound for every stage-1 minimiser, so its stage-2
  multiplier may take either sign. For the others (*weakly active*), some
  ``nu`` with ``J_F^T nu = -u_F`` must make ``z_i = -(u_i + j_i^T nu)`` of
  the right sign, to ``DUAL_RTOL (1 + max|u|)`` after dividing by
  ``sqrt(1 + ||p_i||^2)`` (so that ``z_i`` too measures how fast the release
  would shrink ``||u||``). The least-norm ``nu`` is tried first, then a
  linear program over the ``nu`` that ``J_F`` leaves free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from ..closed_form import default_rtol
from .linalg import Face
from .multipliers import DUAL_RTOL, SMALL, _amax, _max_abs, multipliers, stage1, stage2, weighted_check

FEAS_RTOL = 1e-10
"""Tolerance on the bounds, relative to ``1 + max|u|`` (normalised units)."""

GUESS_RTOL = 1e-7
"""A solver's ``u`` within ``GUESS_RTOL (1 + max|u|)`` of a bound counts as on it."""

POLISH_STEPS = 20
"""Active-set steps allowed when polishing a solver's answer (``strict=True``); past them it is not certified."""


def max_steps(h: int) -> int:
    """Active-set steps allowed from an arbitrary start: enough for every joint to be held and released twice."""
    return 4 * h + 20  # pragma: no mutate (equivalent: a larger budget; the method ends well within it)


@dataclass
class Certified:
    """A point that meets the certificate, in normalised units.

    Attributes
    ----------
    u : numpy.ndarray, shape (h,)
    active : numpy.ndarray of int8, shape (h,)
        -1 at a lower bound, +1 at an upper bound, 0 free.
    w : numpy.ndarray, shape (m,)
        ``J_H u - b``, the jump (Eq. 23).
    steps : int
        Active-set steps taken.
    dual_violation : float
        Largest normalised multiplier of the wrong sign divided by its tolerance (at most 1).
    lexicographic : bool
        Certified for both stages (False: the weighted QP).
    z1 : numpy.ndarray, shape (h,)
        Stage-1 (or weighted) bound multipliers ``-g`` (qpsolvers convention), 0 on free joints.
    nu, z2 : numpy.ndarray or None
        Stage-2 multipliers: of ``J_H u = J_H u1`` and of the bounds (lexicographic only).
    """

    u: np.ndarray
    active: np.ndarray
    w: np.ndarray
    steps: int
    dual_violation: float
    lexicographic: bool
    _multipliers: Any = field(repr=False)

    # The multipliers that the certificate's decision did not need are formed when first read (result records).
    def _values(self) -> tuple:
        if callable(self._multipliers):
            self._multipliers = self._multipliers()
        return self._multipliers

    @property
    def z1(self) -> np.ndarray:
        return self._values()[0]

    @property
    def nu(self) -> np.ndarray | None:
        return self._values()[1]

    @property
    def z2(self) -> np.ndarray | None:
        return self._values()[2]


def guess_active(u: np.ndarray, lb: np.ndarray, ub: np.ndarray, z_box: np.ndarray | None = None) -> np.ndarray:
    """The active set a solver's answer suggests: -1 / +1 where ``u`` is within tolerance of ``lb`` / ``ub``.

    Within tolerance of both (a box narrower than the tolerance, such as a
    pinned joint with ``lb == ub``), the nearer bound is held (ties: ``lb``).

    With ``z_box`` (the solver's bound multipliers), a clearly nonzero
    multiplier also marks its bound active, whatever the distance.
    """
    if u.shape[0] <= SMALL:
        # On Python floats: the same comparisons in fewer numpy calls, which cost more than the work at these sizes.
        values = u.tolist()
        tol = GUESS_RTOL * (1.0 + max(map(abs, values)))
        bounds = zip(values, lb.tolist(), ub.tolist(), strict=True)
        act = np.array([_held(x, lo, hi, tol) for x, lo, hi in bounds], dtype=np.int8)
    else:
        tol = GUESS_RTOL * (1.0 + _max_abs(u))
        near_ub, near_lb = u >= ub - tol, u <= lb + tol
        act = near_ub.astype(np.int8)
        act -= near_lb
        # A box narrower than the tolerance (a pinned joint, lb == ub): held at its nearer bound, not left free.
        both = near_ub & near_lb
        act[both] = np.where(ub[both] - u[both] < u[both] - lb[both], 1, -1)
    if z_box is not None and z_box.shape[0] >= u.shape[0]:
        z = z_box[: u.shape[0]]
        big = 1e-6 * max(_max_abs(z), 1e-300)
        act[(z < -big) & (lb > -np.inf)] = -1
        act[(z > big) & (ub < np.inf)] = 1
    return act


def _held(x: float, lo: float, hi: float, tol: float) -> int:
    """-1 / +1 / 0 for one joint, as :func:`guess_active`: a box narrower than ``tol`` holds the nearer bound."""
    near_hi, near_lo = x >= hi - tol, x <= lo + tol
    if near_hi and near_lo:
        return 1 if hi - x < x - lo else -1
    return int(near_hi) - int(near_lo)


class _Problem:
    """The data of one (normalised) problem and the constants its checks share."""

    __slots__ = ("J", "_pinned", "b", "b_norm", "lam", "lb", "noise", "rank_tol", "scale", "ub")

    def __init__(self, J, b, lb, ub, lam, norms=None):
        self.J, self.b, self.lb, self.ub, self.lam = J, b, lb, ub, lam
        if norms is None:
            norms = math.hypot(*J.ravel().tolist()), math.hypot(*b.tolist())
        self.scale, self.b_norm = norms
        self.rank_tol = default_rtol(*J.shape) * self.scale
        self.noise = 64.0 * default_rtol(*J.shape)
        self._pinned: np.ndarray | bool | None = False

    @property
    def pinned(self) -> np.ndarray | None:
        """Joints whose interval is a point (held whatever their multiplier: never released); None if none."""
        if self._pinned is False:
            mask = self.lb == self.ub
            self._pinned = mask if mask.any() else None
        return self._pinned

    def face(self, act: np.ndarray) -> tuple[np.ndarray, Face]:
        """The optimum on the face of ``act`` (held joints at their bounds) and the face's factorisation."""
        free = act == 0
        u = np.where(act < 0, self.lb, self.ub)  # pragma: no mutate (the free joints' entries are overwritten)
        u[free] = 0.0
        face = Face(self.J[:, free], self.lam, self.scale)
        u[free] = face.solve(self.b - self.J.dot(u))
        return u, face


def _start(u0: np.ndarray | None, act: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """A feasible iterate that sits on the bounds that ``act`` holds."""
    x = np.zeros(lb.shape[0]) if u0 is None else np.array(u0, dtype=float)
    np.minimum(np.maximum(x, lb), ub, out=x)
    x[act < 0] = lb[act < 0]
    x[act > 0] = ub[act > 0]
    return x


def _leaves_box(p: np.ndarray, pr: _Problem) -> bool:
    """Whether a free joint of the face's optimum ``p`` is outside its bounds (beyond ``FEAS_RTOL``)."""
    if p.shape[0] <= SMALL:
        values = p.tolist()
        tol = FEAS_RTOL * (1.0 + max(map(abs, values)))
        bounds = zip(values, pr.lb.tolist(), pr.ub.tolist(), strict=True)
        return any(lo - x > tol or x - hi > tol for x, lo, hi in bounds)
    tol = FEAS_RTOL * (1.0 + _max_abs(p))
    return _amax(pr.lb - p) > tol or _amax(p - pr.ub) > tol


def _target(x: np.ndarray, p: np.ndarray, face: Face, pr: _Problem, act: np.ndarray) -> np.ndarray:
    """Where to step from ``x`` on the face: the jump's minimiser nearest ``x`` while the jump can still shrink,
    then the face's least-norm minimiser ``p``.

    The nearest minimiser, ``x + pinv(J_F) (b - J x)`` on the free joints, moves a joint just released for
    its stage-1 multiplier inwards (by ``-mu_i / ||d_i||``); the least-norm one need not when ``J_F`` is fat
    or singular, and stepping towards it would be blocked at once by the bound just released.
    """
    if pr.lam:
        return p  # the weighted QP is strictly convex: its face minimiser is unique
    free = act == 0
    r = pr.b - pr.J.dot(x)
    near = x.copy()
    near[free] += face.solve(r)
    w_x = math.sqrt(float(r.dot(r)))
    w_near = pr.J.dot(near) - pr.b
    if math.sqrt(float(w_near.dot(w_near))) < w_x - FEAS_RTOL * (pr.b_norm + pr.scale * _max_abs(x)):
        return near
    return p


def _advance(x: np.ndarray, target: np.ndarray, pr: _Problem, act: np.ndarray) -> tuple[float, int | None]:
    """Move ``x`` to ``target``, or as far towards it as the box allows, holding the joint that blocks.

    Returns the fraction of the step taken and the joint that blocked it (None if none did).
    """
    if _leaves_box(target, pr):
        return _step_into_box(x, target, pr, act)
    np.minimum(np.maximum(target, pr.lb), pr.ub, out=x)
    return 1.0, None  # pragma: no mutate (equivalent: only the sign of the fraction is read)


def _step_into_box(x: np.ndarray, p: np.ndarray, pr: _Problem, act: np.ndarray) -> tuple[float, int]:
    """Step from ``x`` towards ``p`` as far as the box allows, and hold the joint that blocks (returned)."""
    tol = FEAS_RTOL * (1.0 + float(np.abs(p).max()))
    low = p < pr.lb - tol
    high = p > pr.ub + tol
    step = p - x
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.full(x.shape[0], np.inf)
        t[low] = (pr.lb[low] - x[low]) / step[low]
        t[high] = (pr.ub[high] - x[high]) / step[high]
    k = int(np.argmin(t))
    fraction = max(0.0, min(1.0, float(t[k])))
    x += fraction * step
    act[k] = -1 if low[k] else 1
    x[k] = pr.lb[k] if low[k] else pr.ub[k]
    np.minimum(np.maximum(x, pr.lb), pr.ub, out=x)
    return fraction, k


def solve(J, b, lb, ub, act, u0=None, *, lam: float = 0.0, steps: int | None = None,
          norms: tuple[float, float] | None = None) -> Certified | None:
    """The certified optimum, by active-set steps from the guess ``act`` (and iterate ``u0``); None past ``steps``.

    ``lam = 0``: the lexicographic QP (both stages). ``lam > 0``: the weighted
    QP ``min 1/2 ||J u - b||^2 + lam/2 ||u||^2`` (strictly convex; stage 1's
    test with the gradient ``J^T w + lam u``). Normalised units; ``norms``,
    ``(||J||_F, ||b||)`` when the caller has them.
    """
    pr = _Problem(J, b, lb, ub, lam, norms)
    act = act.astype(np.int8, copy=True)
    x = None  # the feasible iterate, needed only once a face's optimum leaves the box
    # A joint released for its multiplier that its bound stops at once (a step of length 0) cannot move the point:
    # its multiplier is rounding on a degenerate face. It stays held, and its multiplier is ignored, until a step
    # moves the point.
    frozen = np.zeros(J.shape[1], dtype=bool)
    any_frozen = False
    released = None
    limit = max_steps(J.shape[1]) if steps is None else steps
    for step in range(limit + 1):
        p, face = pr.face(act)
        if _leaves_box(p, pr):
            if x is None:
                x = _start(u0, act, lb, ub)
            fraction, blocked = _advance(x, _target(x, p, face, pr, act), pr, act)
            if blocked is not None and blocked == released and fraction <= 0.0:
                frozen[blocked] = True
                any_frozen = True
            elif fraction > 0.0:
                frozen[:] = False
                any_frozen = False
            released = None
            continue
        x = np.minimum(np.maximum(p, lb), ub)
        held = act != 0
        w = J.dot(x) - b
        if lam:
            found = weighted_check(pr, x, act, w, held)
            if isinstance(found, int):
                act[found] = 0
                continue
            z1, violation = found
            return Certified(x, act, w, step, violation, False, (z1, None, None))
        held_frozen = frozen if any_frozen else None
        release, g, strong, P, d, violation1 = stage1(pr, x, act, w, face, held, held_frozen)
        if release is None:
            release, nu, z_A, violation2 = stage2(pr, x, act, held, face, strong, P, d, held_frozen)
        if release is not None:
            act[release] = 0
            released = release
            continue
        return Certified(x, act, w, step, max(violation1, violation2), True,
                         partial(multipliers, pr, x, held, face, w, g, nu, z_A))
    return None


def cold_start(J, b, lb, ub, lam: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A start that needs no solver: the closed form clipped into the box, holding the joints it clips."""
    face = Face(J, lam, math.sqrt(float(J.ravel().dot(J.ravel()))))
    u = face.solve(b)
    x = np.minimum(np.maximum(u, lb), ub)
    act = (u > ub).astype(np.int8) - (u < lb)
    return x, act


__all__ = ["DUAL_RTOL", "FEAS_RTOL", "GUESS_RTOL", "POLISH_STEPS", "Certified", "cold_start", "guess_active",
           "max_steps", "solve"]

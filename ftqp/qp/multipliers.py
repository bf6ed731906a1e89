"""The sign tests of ftqp's certificate: stage-1 and stage-2 multipliers in a well-conditioned basis.

:func:`ftqp.qp.activeset.solve` calls these on each face it reaches; the
module docstring of :mod:`ftqp.qp.activeset` states the certificate they
implement (docs/qp.md, "What certified means"), and
:mod:`ftqp.qp.batch_certificate` is their vectorised twin. ``pr`` is the
active-set method's normalised problem (``J``, ``lb``, ``ub``, ``b_norm``,
``scale``, ``noise``, ``rank_tol``, ``pinned``, ``lam``).
"""

from __future__ import annotations

import math

import numpy as np

from .linalg import Face

DUAL_RTOL = 1e-9
"""Tolerance on a normalised multiplier's sign, relative to the problem's size (the certificate of
:mod:`ftqp.qp.activeset`)."""


def _constant_mask(value: bool) -> np.ndarray:
    # Run once, at import: mutmut activates a mutant only after the import, so mutants of these lines never run.
    mask = np.full(256, value)  # pragma: no mutate (runs at import only)
    mask.setflags(write=False)  # pragma: no mutate (runs at import only)
    return mask


_ALL = _constant_mask(True)
_NONE = _constant_mask(False)


def _mask(value: bool, n: int) -> np.ndarray:
    """A read-only boolean array of ``n`` equal values (a view of a constant for small ``n``: the hot path)."""
    base = _ALL if value else _NONE
    return base[:n] if n <= base.shape[0] else np.full(n, value)


SMALL = 32
"""Up to this length a vector's maximum is taken on Python floats: a numpy reduction costs more at these sizes."""


def _amax(x: np.ndarray) -> float:
    """``max`` of a non-empty vector of finite numbers."""
    if x.shape[0] > SMALL:
        return float(np.maximum.reduce(x))
    return max(x.tolist())


def _amin(x: np.ndarray) -> float:
    """``min`` of a non-empty vector of finite numbers."""
    if x.shape[0] > SMALL:
        return float(np.minimum.reduce(x))
    return min(x.tolist())


def _all(x: np.ndarray) -> bool:
    """Whether every entry of a boolean vector is True (True for an empty one)."""
    if x.shape[0] > SMALL:
        return bool(np.logical_and.reduce(x))
    return False not in x.tolist()


def _max_abs(x: np.ndarray) -> float:
    """``max|x|`` of a non-empty ``x``."""
    return _amax(np.abs(x))


def compensation(face: Face, J_A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P = pinv(J_F) J_A`` and the norms ``||J_A - J_F P||`` of what the free joints cannot produce.

    ``J_A`` has a column at least: the callers return earlier when no joint is held.
    """
    P = face.solve(J_A)
    if face.full_row_rank:
        return P, np.zeros(J_A.shape[1])
    D = J_A - face.J.dot(P)
    return P, np.sqrt(np.einsum("ij,ij->j", D, D))  # pragma: no mutate (equivalent: upper-case subscripts)


def stage1(pr, u, act, w, face, held, frozen):
    """Normalised stage-1 multipliers on the held joints.

    Returns ``(release, g, strong, P, d, violation)``: the joint to release
    (or None), the gradient ``J^T w`` (None when the test did not need it), which held joints stage 1 holds (its
    multiplier of the right sign beyond the tolerance, on a direction the free
    joints lack), and ``P``, ``d`` when they were needed (else None).
    """
    # Relative to the jump's scale ||b||, plus the rounding of w = J u - b (a few eps of sum |J_ij u_j|): a
    # tolerance proportional to ||J|| max|u| would be loose where large opposing motions cancel.
    tol1 = max(DUAL_RTOL * pr.b_norm + pr.noise * pr.scale * _max_abs(u), 1e-300)
    w_norm = math.sqrt(float(w.dot(w)))
    act_A = act[held]
    if w_norm <= tol1 or act_A.size == 0:
        # |mu_i| <= ||w||: no release can shrink the jump, and no joint is held by stage 1.
        return None, None, _mask(False, act_A.shape[0]), None, None, 0.0
    g = pr.J.T.dot(w)
    signed = act_A * g[held]
    # Since d_i <= ||j_i|| <= ||J_H||_F and |g_i| <= d_i ||w||, a raw multiplier of the right sign and beyond
    # this bound has a normalised one of the right sign beyond tol1, on an independent direction.
    if _amax(signed) < -max(tol1 * pr.scale, pr.rank_tol * w_norm) * 4.0:
        return None, g, _mask(True, act_A.shape[0]), None, None, 0.0
    free = ~held
    P, d = compensation(face, pr.J[:, held])
    # g_i - p_i^T g_F removes the rounding of w along range(J_F), which d_i would otherwise amplify.
    reduced = g[held] - P.T.dot(g[free])
    independent = d > pr.rank_tol
    mu = np.zeros(d.shape[0])
    mu[independent] = reduced[independent] / d[independent]
    wrong = np.maximum(act_A * mu, 0.0)
    if frozen is not None:
        wrong[frozen[held]] = 0.0
    if pr.pinned is not None:
        wrong[pr.pinned[held]] = 0.0
    worst = _amax(wrong)
    release = int(np.flatnonzero(held)[int(np.argmax(wrong))]) if worst > tol1 else None
    strong = independent & (act_A * mu < -tol1)
    return release, g, strong, P, d, worst / tol1


def stage2(pr, u, act, held, face, strong, P, d, frozen):
    """Stage-2 multipliers: ``(release, nu, z_A, violation)``: the index to release or None, the multipliers
    of the equality rows and of the held bounds (None where the test did not need them), the violation
    relative to the tolerance."""
    # Joints held by stage 1, pinned joints and frozen ones take stage-2 multipliers of either sign: when every
    # held joint is one of them, there is nothing to test.
    if strong.shape[0] == 0 or _all(strong):
        return None, None, None, 0.0
    if frozen is not None:
        strong = strong | frozen[held]
    if pr.pinned is not None:
        strong = strong | pr.pinned[held]
    if _all(strong):
        return None, None, None, 0.0
    free = ~held
    u_F = u[free]
    nu = -face.solution_dual(u_F)
    act_A = act[held]
    weak = ~strong
    z_A = -(u[held] + pr.J[:, held].T.dot(nu))
    tol2 = DUAL_RTOL * (1.0 + _max_abs(u))
    wrong = np.maximum(-act_A * z_A, 0.0)
    wrong[strong] = 0.0
    first = _amax(wrong)
    if 0.0 < first <= tol2:
        # No release, and the same one after normalising (norm >= 1): only the violation reported is normalised,
        # as documented (the multiplier along the feasible direction e_i - p_i).
        if P is None:
            P, d = compensation(face, pr.J[:, held])
        wrong = wrong / np.sqrt(1.0 + np.einsum("ij,ij->j", P, P))
    elif first > tol2:
        # Measured along the feasible direction (e_i - p_i): divide by sqrt(1 + ||p_i||^2), and use the stable
        # form -(u_A - P^T u_F) of z_A, which the huge nu of an ill-conditioned face would spoil.
        if P is None:
            P, d = compensation(face, pr.J[:, held])
        z_A = -(u[held] - P.T.dot(u_F))
        norm = np.sqrt(1.0 + np.einsum("ij,ij->j", P, P))
        wrong = np.where(weak, np.maximum(-act_A * z_A, 0.0) / norm, 0.0)
        if wrong.max() > tol2 and np.any(weak & (d > pr.rank_tol)):
            shifted = sign_feasible_shift(pr.J[:, free], pr.J[:, held][:, weak], z_A[weak], act_A[weak],
                                           tol2 * norm[weak])
            if shifted is not None:
                nu = nu + shifted
                z_A = z_A - pr.J[:, held].T.dot(shifted)
                wrong = np.where(weak, np.maximum(-act_A * z_A, 0.0) / norm, 0.0)
    worst = _amax(wrong)
    release = int(np.flatnonzero(held)[int(np.argmax(wrong))]) if worst > tol2 else None
    return release, nu, z_A, worst / tol2


def multipliers(pr, u, held, face, w, g, nu, z_A) -> tuple:
    """``(z1, nu, z2)`` at a certified lexicographic point, from what the tests computed (None: not needed)."""
    if g is None:
        g = pr.J.T.dot(w)
    z1 = np.where(held, -g, 0.0)
    if nu is None:
        nu = -face.dual(u[~held])
    z2 = np.zeros(u.shape[0])
    if z_A is None:
        z_A = -(u[held] + pr.J[:, held].T.dot(nu))
    z2[held] = z_A
    return z1, nu, z2


def sign_feasible_shift(J_F, J_W, z_W, act_W, tol) -> np.ndarray | None:
    """A ``delta`` with ``J_F^T delta = 0`` that gives ``z_W - J_W^T delta`` the right signs (a linear program).

    Needed only when ``J_F`` leaves ``nu`` free (rank below m) and a weakly
    active joint's column has a part outside ``range(J_F)``.
    """
    from scipy.optimize import linprog

    # Right sign: z <= 0 at a lower bound (act -1), z >= 0 at an upper bound: -act (z - J_W^T delta) <= tol.
    # Aimed at half the tolerance: the answer is a vertex, on the boundary of the constraints it asks for,
    # which the rounding of z - J_W^T delta would push past a full tolerance about half the time.
    A_ub = act_W[:, None] * J_W.T
    b_ub = 0.5 * tol + act_W * z_W
    m = J_W.shape[0]
    eq = J_F.shape[1] > 0
    res = linprog(np.zeros(m), A_ub=A_ub, b_ub=b_ub, A_eq=J_F.T if eq else None, b_eq=np.zeros(J_F.shape[1]) if eq
                  else None, bounds=[(None, None)] * m, method="highs")
    return res.x if res.status == 0 else None


def weighted_check(pr, u, act, w, held):
    """The weighted QP's sign test: an index to release, or ``(z1, violation)``."""
    g = pr.J.T.dot(w) + pr.lam * u
    z1 = np.where(held, -g, 0.0)
    nu = _max_abs(u)
    tol = DUAL_RTOL * max(pr.scale * (pr.b_norm + pr.scale * nu) + pr.lam * nu, 1e-300)
    wrong = np.maximum(act * g, 0.0)
    if pr.pinned is not None:
        wrong[pr.pinned] = 0.0
    k = int(np.argmax(wrong))
    if wrong[k] > tol:
        return k
    return z1, float(wrong[k]) / tol

"""An independent reference for the lexicographic limit-aware QP, written for the tests.

It shares no code with ftqp (numpy and scipy only). For ``A`` (m x h, the
reduced Jacobian ``J_H``), ``b`` (m) and a box ``lb <= u <= ub`` it computes the
lexicographic optimum (docs/qp.md, docs/testing.md):

- stage 1: ``rho = min ||A u - b||`` over the box (the end-effector velocity
  jump of Eq. 23, made as small as the limits allow);
- stage 2: the smallest ``||u||`` among the stage-1 minimisers.

Two independent routes:

:func:`lexicographic`
    Stage 1 by ``scipy.optimize.lsq_linear(method="bvls")`` at a tight
    tolerance, on the problem scaled to unit size, its face then re-solved
    exactly: its objective value is the robust part. Not robust enough to be
    the exact reference: BVLS accepts a face when the gradient ``A^T (A u -
    b)`` has no component of the wrong sign above ``tol``, and along small
    singular directions that gradient is tiny, so at ``cond(A)`` above about
    1e6 it can stop on a wrong face (a jump a few % too large). Every stage-1 minimiser
    has the same image ``t = A u1``, so stage 2 is a least-distance problem on
    the affine set ``A u = t``: ``u = u_p + N y`` with ``u_p = pinv(A) t`` (the
    row-space part of ``u1``, computed as the projection ``V_r V_r^T u1``,
    which equals ``pinv(A) A u1`` without amplifying the rounding of ``t`` by
    ``1/sigma_min``) and ``N`` an orthonormal basis of the null space. As
    ``u_p`` is orthogonal to ``N``, ``||u||^2 = ||u_p||^2 + ||y||^2``, and stage
    2 is ``min ||y||  s.t.  G y >= g`` (the box rows), solved by Lawson and
    Hanson's LDP algorithm (Solving Least Squares Problems, 1974, ch. 23) on
    ``scipy.optimize.nnls``.

:func:`brute_force`
    Every face of the box (each joint at its lower bound, free or at its upper
    bound: ``3^h`` faces, fewer with infinite or equal bounds) for ``h <= 7``.
    On a face, the free joints take the minimum-norm least-squares solution
    ``pinv(A_F) (b - A_B u_B)``. The lexicographic optimum sits on the face
    where exactly its joints at a bound are fixed; there its free part is that
    face's solution (KKT of both stages with zero multipliers on free joints),
    so it is among the candidates. Among the feasible candidates, the smallest
    jump wins, then the smallest norm among those within rounding of it.

Rank decision (both routes): a singular value counts as zero when it is at or
below ``max(m, h) * eps * sigma_max(A)``, the default of
``numpy.linalg.matrix_rank`` and of :func:`ftqp.closed_form` (relative to the
whole ``A``, also on a face: a column that is zero up to rounding is zero on
every face). Where this decision is clean (no singular value within a few
orders of magnitude of the threshold), the brute force is exact up to
rounding; the tests use it as the exact reference where it applies.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear, nnls

BRUTE_FORCE_MAX_H = 7
"""Largest number of healthy joints that :func:`brute_force` enumerates (3^7 = 2187 faces)."""


@dataclass(frozen=True)
class Reference:
    """A lexicographic optimum: ``u`` (h,), its jump ``||A u - b||`` and its norm ``||u||``."""

    u: np.ndarray
    jump: float
    norm: float
    route: str


def rank_tol(A: np.ndarray) -> float:
    """The rank threshold ``max(m, h) * eps * sigma_max(A)`` (0 for an empty or zero ``A``)."""
    if A.size == 0:
        return 0.0
    s = np.linalg.svd(A, compute_uv=False)
    return max(A.shape) * np.finfo(float).eps * float(s[0]) if s.size else 0.0


def _check(A, b, lb, ub):
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    lb = np.asarray(lb, dtype=float)
    ub = np.asarray(ub, dtype=float)
    m, h = A.shape
    if b.shape != (m,) or lb.shape != (h,) or ub.shape != (h,):
        raise ValueError(f"shapes: A {A.shape}, b {b.shape}, lb {lb.shape}, ub {ub.shape}")
    if np.any(lb > ub):
        raise ValueError("lb > ub: the box is empty")
    return A, b, lb, ub


def _row_space(A: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal bases (columns) of the row space and of the null space of ``A`` at threshold ``tol``."""
    h = A.shape[1]
    if A.shape[0] == 0 or h == 0:
        return np.zeros((h, 0)), np.eye(h)
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    r = int(np.count_nonzero(s > tol))
    return Vt[:r].T, Vt[r:].T


def _nnls_kkt_ok(E: np.ndarray, f: np.ndarray, z: np.ndarray) -> bool:
    """Whether ``z`` meets the KKT conditions of ``min ||E z - f||, z >= 0`` (to rounding)."""
    if not np.all(np.isfinite(z)) or np.any(z < 0):
        return False
    w = E.T @ (f - E @ z)
    tol = 1e-9 * max(1.0, float(np.linalg.norm(E, 1)) * (1.0 + float(np.max(z, initial=0.0))))
    return bool(np.all(w <= tol) and np.all(np.abs(w[z > 0]) <= tol))


def _lawson_hanson_nnls(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """NNLS by Lawson and Hanson's active-set algorithm (1974, ch. 23), subproblems by ``lstsq``."""
    n = E.shape[1]
    z = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    tol = 10 * np.finfo(float).eps * float(np.linalg.norm(E, 1)) * max(E.shape)
    for _ in range(3 * n + 10):
        w = E.T @ (f - E @ z)
        if passive.all() or np.max(np.where(passive, -np.inf, w)) <= tol:
            break
        passive[int(np.argmax(np.where(passive, -np.inf, w)))] = True
        while True:
            s = np.zeros(n)
            s[passive] = np.linalg.lstsq(E[:, passive], f, rcond=None)[0]
            if np.all(s[passive] > 0):
                z = s
                break
            bad = passive & (s <= 0)
            alpha = float(np.min(z[bad] / (z[bad] - s[bad])))
            z = z + alpha * (s - z)
            passive &= z > tol
            z[~passive] = 0.0
    return z


def least_distance(G: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """``min ||y||  s.t.  G y >= g`` by Lawson and Hanson's LDP through NNLS; None if infeasible.

    With ``E = [G^T; g^T]`` and ``f = e_{p+1}``, the NNLS solution ``z`` of
    ``min ||E z - f||, z >= 0`` gives the residual ``r = E z - f``; the
    problem is feasible iff ``r != 0``, and then ``y = -r[:p] / r[p]``. The
    NNLS is ``scipy.optimize.nnls``; its answer is checked by the NNLS's KKT
    conditions, and on degenerate problems where it fails them (scipy 1.17
    can return a huge ``z`` there) a plain Lawson-Hanson NNLS is used instead.
    The answer is also checked for feasibility (None if it fails).
    """
    k, p = G.shape
    if k == 0:
        return np.zeros(p)
    # A row of an orthonormal basis below 1e-10 is zero up to rounding (a joint that the null space
    # does not move): keeping it would turn rounding into a constraint.
    row = np.linalg.norm(G, axis=1)
    keep = row > 1e-10 * max(float(np.max(row, initial=0.0)), 1.0)
    G, g = G[keep], g[keep]
    if G.shape[0] == 0:  # scipy's nnls crashes on an empty matrix
        return np.zeros(p)
    E = np.vstack([G.T, g[None, :]])
    f = np.zeros(p + 1)
    f[p] = 1.0
    z = nnls(E, f, maxiter=50 * (k + p + 1))[0]
    if not _nnls_kkt_ok(E, f, z):
        z = _lawson_hanson_nnls(E, f)
    r = E @ z - f
    if abs(r[p]) <= 1e-12:
        return None
    y = -r[:p] / r[p]
    slack = 1e-9 * (float(np.max(np.abs(g), initial=0.0)) + float(np.linalg.norm(y)))
    return y if np.all(G @ y >= g - slack) else None


def _stage2(A, lb, ub, u1, tol) -> np.ndarray:
    """The least-norm point of ``{A u = A u1} ∩ box`` (LDP on the null space of ``A``)."""
    V, N = _row_space(A, tol)
    u_p = V @ (V.T @ u1)
    if N.shape[1] == 0:
        return u_p
    lo, hi = np.isfinite(lb), np.isfinite(ub)
    G = np.vstack([N[lo], -N[hi]])
    g = np.concatenate([lb[lo] - u_p[lo], u_p[hi] - ub[hi]])
    y = least_distance(G, g)
    if y is None:  # only by rounding: u1 itself is feasible (y = N^T u1)
        y = N.T @ u1
    return u_p + N @ y


def _bvls(A, b, lb, ub) -> np.ndarray:
    """Stage 1 by BVLS on the problem scaled to unit size.

    scipy's BVLS stops when the bound-violating gradient ``A^T (A u - b)`` is
    below ``tol`` in absolute terms: at velocities of 1e-6 rad/s that holds
    from the first step. So ``A``, ``u`` and ``b`` are scaled to O(1) first
    (the optimum scales with them). Joints with ``lb == ub`` are fixed before
    (``lsq_linear`` needs ``lb < ub``).
    """
    h = A.shape[1]
    u = np.zeros(h)
    fixed = lb == ub
    u[fixed] = lb[fixed]
    free = ~fixed
    if not np.any(free):
        return u
    A_f = A[:, free]
    rhs = b - A[:, fixed] @ u[fixed]
    a_scale = float(np.linalg.norm(A_f, 2)) if A_f.size else 0.0
    if a_scale == 0.0:
        u[free] = np.clip(0.0, lb[free], ub[free])
        return u
    bounds = np.concatenate([np.abs(lb[free]), np.abs(ub[free])])
    bounds = bounds[np.isfinite(bounds)]
    u_scale = max(float(np.linalg.norm(rhs)) / a_scale, float(np.max(bounds, initial=0.0)), 1e-300)
    res = lsq_linear(
        A_f / a_scale,
        rhs / (a_scale * u_scale),
        bounds=(lb[free] / u_scale, ub[free] / u_scale),
        method="bvls",
        tol=1e-15,
        max_iter=10000,
    )
    u[free] = res.x * u_scale
    u = np.clip(u, lb, ub)
    # BVLS can stop inside a step (no cost change): re-solve its face exactly, as brute_force does.
    state = np.zeros(h, dtype=int)
    state[free] = res.active_mask.astype(int)
    state[fixed] = -1
    face = _face_point(A, b, lb, ub, state, rank_tol(A))
    if face is not None and np.linalg.norm(A @ face - b) <= np.linalg.norm(A @ u - b):
        return face
    return u


def lexicographic(A, b, lb, ub) -> Reference:
    """The lexicographic optimum by BVLS (stage 1) and least distance (stage 2); see the module docstring."""
    A, b, lb, ub = _check(A, b, lb, ub)
    tol = rank_tol(A)
    u1 = _bvls(A, b, lb, ub)
    u = np.clip(_stage2(A, lb, ub, u1, tol), lb, ub)
    j1 = np.linalg.norm(A @ u1 - b)
    # Clipping moves the least-distance answer by rounding only; if it cost jump, stage 1's point stands.
    if np.linalg.norm(A @ u - b) > j1 + 1e-12 * (j1 + np.linalg.norm(b)) and np.linalg.norm(u1) <= np.linalg.norm(u):
        u = u1
    return Reference(u=u, jump=float(np.linalg.norm(A @ u - b)), norm=float(np.linalg.norm(u)), route="bvls+ldp")


def _face_states(lb: np.ndarray, ub: np.ndarray) -> list[tuple[int, ...]]:
    """Per joint the possible states: -1 at lb, 0 free, +1 at ub (a fixed joint, lb == ub, has only -1)."""
    states = []
    for lo, hi in zip(lb, ub, strict=True):
        if lo == hi:
            states.append((-1,))
            continue
        s = [0]
        if np.isfinite(lo):
            s.append(-1)
        if np.isfinite(hi):
            s.append(1)
        states.append(tuple(s))
    return states


def _pinv_solve(A_F: np.ndarray, r: np.ndarray, tol: float) -> np.ndarray:
    if A_F.shape[1] == 0:
        return np.zeros(0)
    U, s, Vt = np.linalg.svd(A_F, full_matrices=False)
    k = int(np.count_nonzero(s > tol))
    return Vt[:k].T @ ((U[:, :k].T @ r) / s[:k])


def _face_point(A, b, lb, ub, state: np.ndarray, tol: float, feas_tol: float = 0.0) -> np.ndarray | None:
    """The face's candidate: bounded joints (state -1/+1) at their bounds, the free ones ``pinv(A_F) r``.

    None if it leaves the box by more than ``feas_tol``; otherwise clipped into it.
    """
    u = np.where(state < 0, lb, np.where(state > 0, ub, 0.0))
    F = state == 0
    u[F] = _pinv_solve(A[:, F], b - A[:, ~F] @ u[~F], tol)
    if np.all(u >= lb - feas_tol) and np.all(u <= ub + feas_tol):
        return np.clip(u, lb, ub)
    return None


def brute_force(A, b, lb, ub, *, max_h: int = BRUTE_FORCE_MAX_H) -> Reference:
    """The lexicographic optimum by enumeration of the faces of the box (h <= ``max_h``); see the module docstring."""
    A, b, lb, ub = _check(A, b, lb, ub)
    h = A.shape[1]
    if h > max_h:
        raise ValueError(f"brute force enumerates 3^h faces; h = {h} > {max_h}")
    tol = rank_tol(A)
    finite = np.concatenate([np.abs(lb[np.isfinite(lb)]), np.abs(ub[np.isfinite(ub)])])
    u_scale = max(float(np.max(finite, initial=0.0)), float(np.linalg.norm(_pinv_solve(A, b, tol))), 1e-300)
    feas_tol = 1e-9 * u_scale
    candidates = []
    for face in itertools.product(*_face_states(lb, ub)):
        u = _face_point(A, b, lb, ub, np.array(face), tol, feas_tol)
        if u is not None:
            candidates.append((float(np.linalg.norm(A @ u - b)), float(np.linalg.norm(u)), u))
    if not candidates:
        raise RuntimeError("brute force found no feasible face (a bug in the reference)")
    best_jump, best_norm, _ = min(candidates, key=lambda c: c[0])
    # Rounding of a residual: a few eps of its terms (||A|| ||u|| + ||b||), for the two points compared (a face
    # point's own error moves its jump only to second order: the jump is stationary in its free joints). The
    # candidates' own size, not the unconstrained optimum's: in a box far smaller than pinv(A) b, jumps of faces
    # differ by 1e-12 ||b|| and less, and a slack from pinv(A) b (or of 1e-12 ||b||) would call them ties.
    a_norm, b_norm = np.linalg.norm(A, 2), np.linalg.norm(b)
    rounding = 64 * max(A.shape) * np.finfo(float).eps

    def tie(c) -> bool:
        return c[0] <= best_jump + rounding * (a_norm * (c[1] + best_norm) + b_norm + best_jump)

    jump, norm, u = min((c for c in candidates if tie(c)), key=lambda c: c[1])
    return Reference(u=u, jump=jump, norm=norm, route="brute force")


def reference(A, b, lb, ub) -> Reference:
    """The best answer of both routes: the smallest jump, then the smallest norm within rounding of it.

    Brute force (``h <= 7``) is exact; for larger ``h`` BVLS + least distance
    alone, which can be above the optimum (see the module docstring), so a
    test against it is weaker there, never wrong in the other direction.
    """
    A, b, lb, ub = _check(A, b, lb, ub)
    routes = [lexicographic(A, b, lb, ub)]
    if A.shape[1] <= BRUTE_FORCE_MAX_H:
        routes.append(brute_force(A, b, lb, ub))
    best = min(r.jump for r in routes)
    slack = 1e-12 * (float(np.linalg.norm(b)) + best)
    return min((r for r in routes if r.jump <= best + slack), key=lambda r: r.norm)


__all__ = ["BRUTE_FORCE_MAX_H", "Reference", "brute_force", "least_distance", "lexicographic", "rank_tol", "reference"]

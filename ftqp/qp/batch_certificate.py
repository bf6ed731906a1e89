"""ftqp's certificate (:mod:`ftqp.qp.activeset`) for a stack of problems at once, and the face solves it needs.

The scalar certificate, :func:`ftqp.qp.multipliers.stage1` and ``stage2``,
decides for one problem whether a point on a face of the box is the
lexicographic optimum, or which held joint to release. :func:`check` makes
the same decision, with the same formulas and tolerances, for ``C``
problems at once.

Layout: a structure of arrays, the members along the *last* axis, so that
every step is a few long vector operations (numpy's batched matrix routines
pay a call's overhead per member, which on matrices this small costs more
than the arithmetic). Normalised units (:mod:`ftqp.qp.scaling`); the
problems share ``m`` task rows and ``n`` joints; ``J`` is ``(m, n, C)`` with
the locked joints' columns zeroed, ``healthy`` ``(n, C)`` marks the others,
and ``act`` ``(n, C)`` holds -1 / +1 on the joints held at their lower /
upper bound, 0 elsewhere (locked joints included). Zeroing a column instead
of deleting it changes nothing: ``pinv`` of a matrix with zero columns has
zero rows there and ``pinv(J_F)`` elsewhere (:mod:`ftqp.batch`).

One case stays with the scalar code: a weakly active joint whose stage-2
multiplier has the wrong sign for the least-norm ``nu`` on a face that
leaves ``nu`` free, where the scalar certificate solves a linear program.
:func:`check` reports such members as undecided.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .activeset import DUAL_RTOL
from .batch_linalg import blocks, cholesky, default_rtol, gram, inverse, mat_t_vec, mat_vec, take, well_conditioned


@dataclass
class Members:
    """The normalised data of ``C`` problems and the per-member constants their checks share.

    As :class:`ftqp.qp.activeset._Problem`: ``scale = ||J_H||_F``, ``b_norm = ||b||``,
    ``rank_tol = default_rtol(m, h) scale`` and ``noise = 64 default_rtol(m, h)``,
    each of shape (C,); ``pinned`` (n, C) marks healthy joints whose interval is a point, ``negligible``
    (n, C) healthy joints whose column is below the rank tolerance (the Panda's last joint on a position
    task, ~1e-17): the SVD of every face that holds them would drop them, so the faces leave them out.
    """

    J: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    healthy: np.ndarray
    scale: np.ndarray
    b_norm: np.ndarray
    rank_tol: np.ndarray
    noise: np.ndarray
    pinned: np.ndarray
    negligible: np.ndarray

    @classmethod
    def of(cls, J, b, lb, ub, healthy, scale, b_norm) -> Members:
        h = np.count_nonzero(healthy, axis=0)
        rtol = default_rtol(J.shape[0], h)
        rank_tol = rtol * scale
        negligible = healthy & (np.sqrt(np.einsum("mnc,mnc->nc", J, J)) <= rank_tol)
        return cls(J, b, lb, ub, healthy, scale, b_norm, rank_tol, 64.0 * rtol, (lb == ub) & healthy, negligible)

    def take(self, cols: np.ndarray) -> Members:
        """The members ``cols`` (an index or boolean array over the last axis)."""
        return Members(*(take(getattr(self, f.name), cols) for f in fields(self)))


SVD_REFINEMENTS = 4
"""Refinements of a face solve on the SVD route (ill-conditioned or rank-deficient faces); one on the Gram route."""


class FaceStack:
    """``pinv(J_F)`` of ``C`` faces, stored transposed as ``(m, n, C)``, zero on the columns of non-free joints.

    As :class:`ftqp.qp.linalg.Face`: a face of ``k >= m`` free columns whose
    Gram matrix ``J_F J_F^T`` passes the conditioning test takes the right
    inverse ``J_F^T G^{-1}``; a face of ``k < m`` columns, ``G^{-1} J_F^T``
    with ``G = J_F^T J_F`` on the free columns gathered; the others the SVD,
    with ranks decided relative to ``max(sigma_max, scale)``. Solves are
    refined once.
    """

    def __init__(self, J: np.ndarray, free: np.ndarray, scale: np.ndarray):
        m, n, C = J.shape
        self.Jz = J * free
        k = np.count_nonzero(free, axis=0)
        self.pinv_t = np.zeros((m, n, C))
        self.rank = np.zeros(C, dtype=int)
        self.svd = np.zeros(C, dtype=bool)
        done = k == 0
        for fat in blocks(np.flatnonzero((k >= m) & ~done)):
            self._fat(fat, m, scale[fat], done)
        for skinny in blocks(np.flatnonzero((k < m) & ~done)):
            self._skinny(skinny, k[skinny], take(free, skinny), scale[skinny], done)
        rest = np.flatnonzero(~done)
        if rest.size:
            self._svd(rest, m, k[rest], scale[rest], take(free, rest))
        self.full_row_rank = self.rank == m

    def _gram_route(self, cols, G, p, scale, done, tr, bordered=0) -> np.ndarray | None:
        """Members ``cols`` whose Gram matrix ``G`` (rank ``p``, trace ``tr``) is well conditioned: ``(their mask,
        G^{-1})``."""
        L, ok, log_det = cholesky(G)
        ok = well_conditioned(L, ok, log_det, p, scale, tr, bordered)
        if not ok.any():
            return ok, None
        done[cols[ok]] = True
        return ok, inverse(take(L, ok))

    def _fat(self, cols, m, scale, done) -> None:
        """Right inverses ``J_F^T G^{-1}``, ``G = J_F J_F^T``: ``pinv^T = G^{-1} J_F``."""
        Jz = take(self.Jz, cols)
        G = gram(Jz, rows=True)
        ok, Ginv = self._gram_route(cols, G, np.full(cols.size, m), scale, done, np.einsum("iic->c", G))
        if Ginv is not None:
            self.pinv_t[:, :, cols[ok]] = np.einsum("ijc,jnc->inc", Ginv, take(Jz, ok))
            self.rank[cols[ok]] = m

    def _skinny(self, cols, k, free, scale, done) -> None:
        """Left inverses ``G^{-1} J_F^T``, ``G = J_F^T J_F`` (k x k, k < m), for faces of any ``k`` at once.

        Each member's free columns are gathered into the first of ``p = max(k) < m`` slots, the other slots
        holding zero columns (joints that are not free); their Gram matrix with 1 on the diagonal of the empty
        slots is ``G`` bordered by the identity, whose Cholesky factor and inverse are ``G``'s bordered by the
        identity (exact zeros off the block), so ``J_F G^{-1} = pinv^T``, scattered back to the joints. No group
        per ``k``, and O(m^3) per member whatever ``n``.
        """
        p = int(k.max())
        slots = np.argsort(~free, axis=0, kind="stable")[:p]  # free joints first
        Jc = np.take_along_axis(take(self.Jz, cols), slots[None], axis=1)  # (m, p, members)
        G = gram(Jc, rows=False)
        tr = np.einsum("iic->c", G)
        G[np.arange(p), np.arange(p)] += np.arange(p)[:, None] >= k
        ok, Ginv = self._gram_route(cols, G, k, scale, done, tr, p - k)
        if Ginv is None:
            return
        good = cols[ok]
        full = np.zeros((Jc.shape[0], self.Jz.shape[1], good.size))
        np.put_along_axis(full, take(slots, ok)[None], np.einsum("mkc,kjc->mjc", take(Jc, ok), Ginv), axis=1)
        self.pinv_t[:, :, good] = full
        self.rank[good] = k[ok]

    def _svd(self, rest: np.ndarray, m: int, k: np.ndarray, scale: np.ndarray, free: np.ndarray) -> None:
        U, s, Vt = np.linalg.svd(self.Jz[:, :, rest].transpose(2, 0, 1), full_matrices=False)
        tol = default_rtol(m, k) * np.maximum(s[:, 0], scale)
        keep = s > tol[:, None]
        inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        pinv_t = (U * inv_s[:, None, :]) @ Vt  # (c, m, n)
        self.pinv_t[:, :, rest] = pinv_t.transpose(1, 2, 0) * free
        self.rank[rest] = np.count_nonzero(keep, axis=1)
        self.svd[rest] = True

    def solve(self, r: np.ndarray) -> np.ndarray:
        """``pinv(J_F) r`` per member, refined once, on the SVD route :data:`SVD_REFINEMENTS` times: (m, C) -> (n, C).

        The explicit pseudoinverse of an ill-conditioned face turns the rounding of a large ``r`` into errors in
        every direction (at cond 5e11 one refinement left a jump of 2.6 where the optimum has 1e-4)."""
        u = mat_t_vec(self.pinv_t, r)
        u += mat_t_vec(self.pinv_t, r - mat_vec(self.Jz, u))
        if self.svd.any():
            S = np.flatnonzero(self.svd)
            pinv_t, Jz, r_S, u_S = self.pinv_t[:, :, S], self.Jz[:, :, S], r[:, S], u[:, S]
            for _ in range(SVD_REFINEMENTS - 1):
                u_S += mat_t_vec(pinv_t, r_S - mat_vec(Jz, u_S))
            u[:, S] = u_S
        return u

    def dual(self, v: np.ndarray) -> np.ndarray:
        """The least-norm ``nu`` with ``J_F^T nu = v``, ``pinv(J_F)^T v`` per member: (n, C) -> (m, C)."""
        return mat_vec(self.pinv_t, v)

    def compensation_t(self, J: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``P^T v`` for ``P = pinv(J_F) J`` refined once (as :meth:`solve`), without forming ``P``: (n, C) -> (n, C).

        ``P = pinv (2 J - J_F pinv J)``, so ``P^T v = 2 J^T y - J^T pinv^T J_F^T y`` with ``y = pinv^T v``.
        """
        y = self.dual(v)
        z = mat_vec(self.pinv_t, mat_t_vec(self.Jz, y))
        return 2.0 * mat_t_vec(J, y) - mat_t_vec(J, z)

    def residual_norms(self, J: np.ndarray) -> np.ndarray:
        """``d_i = ||j_i - J_F p_i||`` (n, C) with ``P = pinv(J_F) J`` refined once: what the free joints cannot
        produce of each column (0 on full-row-rank faces).

        ``J - J_F P = (I - Q)^2 J`` with ``Q = J_F pinv`` (m x m): the projection applied twice, as the
        refinement of ``P`` does, so that ``d_i`` of a column in ``range(J_F)`` is rounding, not the error of
        ``pinv``.
        """
        Q = np.einsum("mkc,jkc->mjc", self.Jz, self.pinv_t)
        D = J - np.einsum("mjc,jnc->mnc", Q, J)
        D -= np.einsum("mjc,jnc->mnc", Q, D)
        d = np.sqrt(np.einsum("mnc,mnc->nc", D, D))
        d[:, self.full_row_rank] = 0.0
        return d

    def compensation_norms(self, J: np.ndarray) -> np.ndarray:
        """``sqrt(1 + ||p_i||^2)`` (n, C) for ``P = pinv(J_F) J`` refined once, ``P = pinv (2 I - J_F pinv) J``.

        ``P`` is n x n per member: formed a block of members at a time, to bound the memory on long arms.
        """
        _, n, C = J.shape
        T = 2.0 * J - np.einsum("mjc,jnc->mnc", np.einsum("mkc,jkc->mjc", self.Jz, self.pinv_t), J)
        out = np.empty((n, C))
        block = max(1, 4_000_000 // (n * n))
        for start in range(0, C, block):
            cols = slice(start, start + block)
            P = np.einsum("mjc,mnc->jnc", self.pinv_t[:, :, cols], T[:, :, cols])
            out[:, cols] = np.sqrt(1.0 + np.einsum("jnc,jnc->nc", P, P))
        return out

    def take(self, cols: np.ndarray) -> FaceStack:
        out = object.__new__(FaceStack)
        out.Jz, out.pinv_t = take(self.Jz, cols), take(self.pinv_t, cols)
        out.rank, out.full_row_rank, out.svd = self.rank[cols], self.full_row_rank[cols], self.svd[cols]
        return out


@dataclass
class Decision:
    """What :func:`check` decided for each member (arrays of shape (C,)).

    Attributes
    ----------
    release : numpy.ndarray of int
        The held joint to release, -1 for none.
    certified : numpy.ndarray of bool
        No release and not undecided: the point is the certified optimum.
    undecided : numpy.ndarray of bool
        The scalar certificate's linear program is needed (see the module docstring).
    violation : numpy.ndarray
        Largest normalised wrong-sign multiplier over its tolerance (as ``Certified.dual_violation``).
    """

    release: np.ndarray
    certified: np.ndarray
    undecided: np.ndarray
    violation: np.ndarray


def _argmax_release(wrong: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    worst = wrong.max(axis=0)
    return np.where(worst > tol, np.argmax(wrong, axis=0), -1), worst / tol


def _stage1(mem: Members, face: FaceStack, x, act, w, held, frozen):
    """:func:`ftqp.qp.multipliers.stage1` per member: ``(release, strong, d, violation)``.

    ``d`` is computed for every member here (the scalar code computes it only past its two shortcuts; the
    decisions are the same).
    """
    free = mem.healthy & ~held
    g = mat_t_vec(mem.J, w)
    u_max = np.abs(x).max(axis=0)
    tol1 = np.maximum(DUAL_RTOL * mem.b_norm + mem.noise * mem.scale * u_max, 1e-300)
    w_norm = np.sqrt(np.einsum("mc,mc->c", w, w))
    quiet = (w_norm <= tol1) | ~held.any(axis=0)
    signed = np.where(held, act * g, -np.inf).max(axis=0)
    all_strong = ~quiet & (signed < -np.maximum(tol1 * mem.scale, mem.rank_tol * w_norm) * 4.0)
    d = face.residual_norms(mem.J)
    # g_i - p_i^T g_F removes the rounding of w along range(J_F), which d_i would otherwise amplify.
    reduced = g - face.compensation_t(mem.J, np.where(free, g, 0.0))
    independent = held & (d > mem.rank_tol)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(independent, reduced / np.where(independent, d, 1.0), 0.0)
    wrong = np.maximum(act * mu, 0.0)
    wrong[~held | frozen | mem.pinned] = 0.0
    release, violation = _argmax_release(wrong, tol1)
    strong = independent & (act * mu < -tol1)
    decided = quiet | all_strong
    release[decided] = -1
    violation[decided] = 0.0
    strong[:, quiet] = False
    strong[:, all_strong] = held[:, all_strong]
    return release, strong, d, violation


def _stage2(mem: Members, face: FaceStack, x, act, held, strong, d, frozen):
    """:func:`ftqp.qp.multipliers.stage2` per member: ``(release, undecided, violation)``."""
    free = mem.healthy & ~held
    u_F = np.where(free, x, 0.0)
    nu = -face.dual(u_F)
    strong = strong | frozen | mem.pinned
    weak = held & ~strong
    z = -(x + mat_t_vec(mem.J, nu))
    tol2 = DUAL_RTOL * (1.0 + np.abs(x).max(axis=0))
    wrong = np.where(weak, np.maximum(-act * z, 0.0), 0.0)
    peak = wrong.max(axis=0)
    again = np.flatnonzero(peak > tol2)
    within = np.flatnonzero((peak > 0.0) & (peak <= tol2))
    if within.size:
        # No release either way (sqrt(1 + ||p_i||^2) >= 1): the violation reported is the normalised one.
        wrong[:, within] /= face.take(within).compensation_norms(take(mem.J, within))
    undecided = np.zeros(x.shape[1], dtype=bool)
    if again.size:
        # Measured along the feasible direction (e_i - p_i), in the stable form -(u_A - P^T u_F).
        sub = face.take(again)
        J_a = take(mem.J, again)
        z_a = -(take(x, again) - sub.compensation_t(J_a, take(u_F, again)))
        norm = sub.compensation_norms(J_a)
        w_a = take(weak, again)
        wrong_a = np.where(w_a, np.maximum(-take(act, again) * z_a, 0.0) / norm, 0.0)
        wrong[:, again] = wrong_a
        lp = (wrong_a.max(axis=0) > tol2[again]) & np.any(w_a & (take(d, again) > mem.rank_tol[again]), axis=0)
        undecided[again] = lp
    release, violation = _argmax_release(wrong, tol2)
    return release, undecided, violation


def check(mem: Members, face: FaceStack, x: np.ndarray, act: np.ndarray, frozen: np.ndarray) -> Decision:
    """The certificate of ``x`` (n, C) on the faces of ``act`` (``x`` their optima, inside the box), per member.

    ``frozen`` (n, C): joints whose multiplier is ignored (released and stopped at once by their bound;
    :func:`ftqp.qp.activeset.solve`).
    """
    held = act != 0
    w = mat_vec(mem.J, x) - mem.b
    release1, strong, d, violation1 = _stage1(mem, face, x, act, w, held, frozen)
    release2, undecided, violation2 = _stage2(mem, face, x, act, held, strong, d, frozen)
    first = release1 >= 0
    undecided &= ~first
    release = np.where(first, release1, np.where(undecided, -1, release2))  # the linear program decides those
    certified = (release < 0) & ~undecided
    return Decision(release, certified, undecided, np.where(first, violation1, np.maximum(violation1, violation2)))


__all__ = ["Decision", "FaceStack", "Members", "check", "mat_t_vec", "mat_vec", "take"]

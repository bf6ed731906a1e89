"""The closed-form mapping for a whole stack of faults in one vectorised call.

Zeroing the locked columns instead of deleting them changes nothing: the
pseudoinverse of ``J`` with zero columns has zero rows there and ``pinv(J_H)``
elsewhere. So faults of any size, on any configuration, stack into one
``(B, m, n)`` array.

Members whose zeroed Jacobian ``Jz`` has full row rank and a moderate
condition number take the right-inverse route ``u = Jz^T (Jz Jz^T)^{-1} b``
(Eq. 30), with the ``m x m`` inverse written out for ``m <= 3`` and one step of
iterative refinement, which brings its accuracy to that of the SVD. The others
(skinny, rank-deficient or ill-conditioned) take the SVD route, with the same
rank tolerance as :func:`ftqp.closed_form`. A caller's ``rtol`` also narrows the
right-inverse route to members whose bound proves full rank at that ``rtol``, so
every member's rank is the one :func:`ftqp.closed_form` decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import as_float_array, as_mask
from .closed_form import check_rtol
from .errors import AllJointsLockedError, ShapeError

COND_LIMIT = 1e10
"""Upper bound on an estimate of ``cond(Jz Jz^T)`` for the right-inverse route.

The estimate ``tr(G) (tr(G) / (m - 1))^(m - 1) / det(G)`` is never below the
true condition number, so a member on this route has ``cond(Jz) < 1e5``; one
refinement step then leaves a relative error near ``(cond(G) eps)^2``.
"""


def _cond_limit(rtol: float | None) -> float:
    """The bound on ``cond(Jz Jz^T)`` below which a member may take the right-inverse route.

    With ``rtol`` given, ``closed_form`` drops the singular values at or below ``rtol * s_max``; a member
    whose bound is below ``1 / (2 rtol^2)`` has ``s_min > sqrt(2) rtol s_max``, so it keeps full rank there
    too, and the factor 2 covers the rounding of ``G``, of its bound (``cond(G) eps`` relative, ``1e-6`` at
    ``COND_LIMIT``) and of the singular values. The others take the SVD route and ``rtol`` decides.
    The default tolerance, ``max(m, n_H) eps``, is far below ``1 / sqrt(COND_LIMIT)``: ``COND_LIMIT`` alone.
    """
    if rtol is None or rtol * rtol * COND_LIMIT <= 0.5:
        return COND_LIMIT
    return 0.5 / (rtol * rtol)


def row_norms(x: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
    """``||x[i]||_2`` per row of ``x`` (B, k), without overflow or underflow (as :func:`ftqp.closed_form.safe_norm`).

    ``norms``, the plain ``sqrt(sum x^2)`` if already computed. Rows whose squares leave the
    floating-point range (norms beyond 1e145 or below 1e-145: velocities of 1e160 rad/s give an
    infinite sum, of 1e-160 a subnormal one) are computed again scaled by their largest entry.
    """
    if norms is None:
        norms = np.sqrt(np.einsum("ck,ck->c", x, x))
    odd = np.flatnonzero(~((norms > 1e-145) & (norms < 1e145)))
    if odd.size:
        part = x[odd]
        with np.errstate(invalid="ignore"):
            big = np.abs(part).max(axis=1) if part.shape[1] else np.zeros(odd.size)
            scaled = part / np.where(big > 0, big, 1.0)[:, None]
            again = np.sqrt(np.einsum("ck,ck->c", scaled, scaled)) * big
        norms = norms.copy()
        norms[odd] = np.where(np.isfinite(big), again, norms[odd])
    return norms


@dataclass(frozen=True)
class BatchResult:
    """Closed-form mappings of a stack of faults, member ``i`` as ``closed_form`` would give it.

    Attributes
    ----------
    u : numpy.ndarray, shape (B, n)
        Corrections (rad/s), zero on locked joints.
    qd_after : numpy.ndarray, shape (B, n)
        Joint velocities after each fault (rad/s).
    jump : numpy.ndarray, shape (B, m)
        End-effector velocity jumps (Eq. 57).
    jump_norm : numpy.ndarray, shape (B,)
    lost_contribution : numpy.ndarray, shape (B, m)
    rank : numpy.ndarray of int, shape (B,)
        Numerical rank of each reduced Jacobian.
    n_healthy : numpy.ndarray of int, shape (B,)
    svd_route : numpy.ndarray of bool, shape (B,)
        Members solved by SVD (skinny, rank-deficient, ill-conditioned, or not provably of full
        rank at the caller's ``rtol``).
    """

    u: np.ndarray
    qd_after: np.ndarray
    jump: np.ndarray
    jump_norm: np.ndarray
    lost_contribution: np.ndarray
    rank: np.ndarray
    n_healthy: np.ndarray
    svd_route: np.ndarray

    @property
    def rank_deficient(self) -> np.ndarray:
        """Members whose reduced Jacobian lost rank, shape (B,)."""
        m = self.jump.shape[1]
        return self.rank < np.minimum(m, self.n_healthy)

    def __len__(self) -> int:
        return self.u.shape[0]


CHUNK = 4096
"""Members per block of the structure-of-arrays route: numpy's per-call overhead
is spread over many members while a block's arrays stay in cache."""


class _Workspace:
    """Scratch arrays of the structure-of-arrays route, reused from block to block.

    Fresh arrays of a few hundred kB come straight from the kernel, and their
    page faults cost as much as the arithmetic; reusing them halves the time.
    """

    def __init__(self, m: int, n: int, size: int):
        self.Jt = np.empty((m, n, size))
        self.qd = np.empty((n, size))
        self.healthy = np.empty((n, size))
        self.scratch = np.empty((n, size))

    def views(self, size: int):
        return self.Jt[..., :size], self.qd[:, :size], self.healthy[:, :size], self.scratch[:, :size]


def _right_inverse_soa(J, qd, mask, work, u, qd_after, jump, b, limit=COND_LIMIT):
    """The right-inverse route (Eq. 30) for ``m <= 3``, on one block of ``C`` members.

    The block is turned into a structure of arrays: ``Jt[i, k]`` is the
    contiguous vector of entry ``(i, k)`` over the members, so the ``m x m``
    Gram matrix, its inverse (written out) and every product are a handful of
    long vector operations instead of ``C`` tiny matrix ones.

    ``u``, ``qd_after`` (n, C), ``jump`` and ``b`` (m, C) are filled in place.
    Returns the jump norms (C,) and ``good`` (C,), the members with full row
    rank and a bound on ``cond(G)`` below ``limit`` (:func:`_cond_limit`); the others' values are meaningless.
    """
    C, m, _ = J.shape
    Jt, qd_t, healthy, scratch = work.views(C)
    np.copyto(Jt, J.transpose(1, 2, 0))
    np.copyto(qd_t, qd.T)
    np.copyto(healthy, mask.T)
    np.multiply(qd_t, healthy, out=scratch)  # healthy still holds the locked mask here
    np.einsum("ikc,kc->ic", Jt, scratch, out=b)
    np.subtract(1.0, healthy, out=healthy)
    Jt *= healthy
    dot = np.einsum
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if m == 1:
            g00 = dot("kc,kc->c", Jt[0], Jt[0])
            inv = 1.0 / g00
            good = (inv > 0) & (inv < np.inf)  # g00 neither 0 nor beyond the floating-point range
            Ginv = ((inv,),)
        elif m == 2:
            g00, g01, g11 = (dot("kc,kc->c", Jt[i], Jt[j]) for i, j in ((0, 0), (0, 1), (1, 1)))
            tr = g00 + g11
            inv = 1.0 / (g00 * g11 - g01 * g01)
            # inv > 0 is det > 0; tr^2 / det bounds cond(G) from above.
            good = (inv > 0) & (tr * tr * inv < limit)
            Ginv = ((g11 * inv, -g01 * inv), (-g01 * inv, g00 * inv))
        else:
            pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
            g00, g01, g02, g11, g12, g22 = (dot("kc,kc->c", Jt[i], Jt[j]) for i, j in pairs)
            # G is symmetric, so its cofactor matrix is too and equals the adjugate.
            c00 = g11 * g22 - g12 * g12
            c01 = g12 * g02 - g01 * g22
            c02 = g01 * g12 - g11 * g02
            det = g00 * c00 + g01 * c01 + g02 * c02
            tr = g00 + g11 + g22
            inv = 1.0 / det
            good = (inv > 0) & (tr * (0.25 * tr * tr) * inv < limit)
            c00 *= inv
            c01 *= inv
            c02 *= inv
            c11 = (g00 * g22 - g02 * g02) * inv
            c12 = (g01 * g02 - g00 * g12) * inv
            c22 = (g00 * g11 - g01 * g01) * inv
            Ginv = ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))

        def times_ginv(r):
            out = np.empty_like(r)
            for i in range(m):
                np.multiply(Ginv[i][0], r[0], out=out[i])
                for j in range(1, m):
                    out[i] += Ginv[i][j] * r[j]
            return out

        dot("ikc,ic->kc", Jt, times_ginv(b), out=u)
        # One step of iterative refinement: the residual is computed in
        # b-space, where it is exact to working precision, so the error of u
        # shrinks by cond(G) * eps.
        r = b - dot("ikc,kc->ic", Jt, u)
        u += dot("ikc,ic->kc", Jt, times_ginv(r), out=scratch)
        dot("ikc,kc->ic", Jt, u, out=jump)
        jump -= b
        jump_norm = np.sqrt(dot("ic,ic->c", jump, jump))
        np.add(qd_t, u, out=qd_after)
        qd_after *= healthy
    return jump_norm, good


def _right_inverse_route(Jz, b, limit=COND_LIMIT):
    """Indices of full-row-rank members whose bound on ``cond(G)`` is below ``limit``, and their ``u`` (m > 3)."""
    m = Jz.shape[1]
    # Entries beyond the floating-point range make G, det or the bound inf or NaN: those members take the SVD.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        G = Jz @ np.swapaxes(Jz, 1, 2)
        tr = np.trace(G, axis1=1, axis2=2)
        det = np.linalg.det(G)
        bound = tr * (tr / (m - 1)) ** (m - 1) / det
    good = np.flatnonzero((det > 0) & (tr > 0) & (bound < limit))
    if good.size == 0:
        return good, np.zeros((0, Jz.shape[2]))
    Jg, bg = Jz[good], b[good]
    Ginv = np.linalg.inv(G[good])
    u = np.einsum("bij,bi->bj", Jg, np.einsum("bij,bj->bi", Ginv, bg))
    # Iterative refinement, as in _right_inverse_soa.
    r = bg - np.einsum("bij,bj->bi", Jg, u)
    u += np.einsum("bij,bi->bj", Jg, np.einsum("bij,bj->bi", Ginv, r))
    return good, u


def _svd_route(Jz, mask, b, rtol):
    """Minimum-norm least-squares solutions by SVD of the compact reduced Jacobians.

    Members are grouped by their number of healthy joints and each group's
    healthy columns gathered into a ``(g, m, n_H)`` stack, so the SVD sees
    exactly the matrix that :func:`ftqp.closed_form` decomposes. On
    ill-conditioned members, where two different algorithms may differ by
    ``cond(J_H) * eps``, the batch still agrees with the single call.
    """
    B, _, n = Jz.shape
    u = np.zeros((B, n))
    rank = np.zeros(B, dtype=int)
    healthy_first = np.argsort(mask, axis=1, kind="stable")
    n_healthy = n - np.count_nonzero(mask, axis=1)
    for k in np.unique(n_healthy):
        g = np.flatnonzero(n_healthy == k)
        cols = healthy_first[g, :k]
        J_H = np.take_along_axis(Jz[g], cols[:, None, :], axis=2)
        b_g = b[g]
        big = np.abs(J_H).max(axis=(1, 2)) if J_H.size else np.zeros(g.size)
        if np.any(big > 2.0**900):
            # Near the end of the range the singular values overflow: the same answer from J_H and b times 2^-k.
            c = np.where(big > 2.0**900, np.ldexp(1.0, -np.frexp(big)[1]), 1.0)
            J_H, b_g = J_H * c[:, None, None], b_g * c[:, None]
        U, s, Vt = np.linalg.svd(J_H, full_matrices=False)
        smax = s[:, :1]
        keep = (s > rtol[g, None] * smax) & (smax > 0)
        inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        coef = np.einsum("bij,bi->bj", U, b_g) * inv_s
        u_g = np.zeros((g.size, n))
        np.put_along_axis(u_g, cols, np.einsum("bij,bi->bj", Vt, coef), axis=1)
        u[g] = u_g
        rank[g] = keep.sum(axis=1)
    return u, rank


def closed_form_batch(J, qd, locked_mask, rtol: float | None = None) -> BatchResult:
    r"""Closed-form optimal mapping (Eq. 56-57) of ``B`` faults at once.

    Each member's locked columns are zeroed rather than deleted (docs/math.md): with
    :math:`J_z` the Jacobian with zeros on the locked columns, :math:`J_z^{+}` has zero
    rows there and :math:`J_H^{+}` elsewhere. A member of full row rank and moderate
    condition number takes the right inverse of Eq. 30,

    .. math::

        u = J_z^T \left(J_z J_z^T\right)^{-1} b \qquad \text{(Eq. 30)},

    the others the SVD of their compact :math:`J_H`, as :func:`ftqp.closed_form` does.

    Parameters
    ----------
    J : array_like, shape (B, m, n)
        Jacobians (one per member; repeat one configuration for several faults).
    qd : array_like, shape (B, n)
        Joint velocities before each fault (rad/s).
    locked_mask : array_like of bool, shape (B, n)
        True on the locked joints of each member. Every member keeps at least
        one healthy joint.
    rtol : float, optional
        Relative rank tolerance (dimensionless, in [0, 1)), as in :func:`ftqp.closed_form`: singular
        values of ``J_H`` at or below ``rtol`` times the largest count as zero, on every member. Members
        whose bound on ``cond(Jz Jz^T)`` is not below ``min(COND_LIMIT, 1 / (2 rtol^2))`` take the SVD
        route, so that ``rtol`` decides their rank. Default ``max(m, n_H) * eps`` per member.

    Returns
    -------
    BatchResult
        Member ``i`` equals ``closed_form(J[i], qd[i], flatnonzero(locked_mask[i]), rtol=rtol)``.
    """
    J = as_float_array(J, "J", ndim=3)
    qd = as_float_array(qd, "qd", ndim=2)
    if rtol is not None:
        rtol = check_rtol(rtol)
    mask = as_mask(locked_mask, "locked_mask")
    B, m, n = J.shape
    if qd.shape != (B, n) or mask.shape != (B, n):
        raise ShapeError(
            f"shapes disagree: J {J.shape}, qd {qd.shape}, locked_mask {mask.shape}; "
            f"expected (B, m, n), (B, n), (B, n)"
        )
    if m == 0 or n == 0:
        raise ShapeError(f"J must have at least one row and one column, got shape {J.shape}")
    # A small integer product counts the locked joints faster than a reduction along rows.
    n_locked = mask.view(np.uint8) @ np.ones(n, np.uint8) if n < 256 else np.count_nonzero(mask, axis=1)
    all_locked = np.flatnonzero(n_locked == n)
    if all_locked.size:
        raise AllJointsLockedError(
            f"members {all_locked[:10].tolist()} lock every joint: no healthy joint is left"
        )

    n_healthy = n - n_locked.astype(int)

    rank = np.full(B, m)
    svd_route = np.ones(B, dtype=bool)
    if m <= 3:
        # The results stay in the structure-of-arrays layout: u is the transpose
        # of an (n, B) array, which spares a transposing copy of every output.
        u_t, qd_after_t = np.empty((n, B)), np.empty((n, B))
        jump_t, b_t = np.empty((m, B)), np.empty((m, B))
        jump_norm = np.empty(B)
        work = _Workspace(m, n, min(B, CHUNK))
        limit = _cond_limit(rtol)
        for start in range(0, B, CHUNK):
            block = slice(start, start + CHUNK)
            outputs = u_t[:, block], qd_after_t[:, block], jump_t[:, block], b_t[:, block]
            jump_norm[block], good = _right_inverse_soa(J[block], qd[block], mask[block], work, *outputs, limit)
            np.logical_not(good, out=svd_route[block])
        u, qd_after, jump, b = u_t.T, qd_after_t.T, jump_t.T, b_t.T
        rest = np.flatnonzero(svd_route)
        Jz_rest = J[rest] * ~mask[rest, None, :]
    else:
        u = np.empty((B, n))
        Jz = J * ~mask[:, None, :]
        b = np.einsum("bij,bj->bi", J, np.where(mask, qd, 0.0))
        good, u_good = _right_inverse_route(Jz, b, _cond_limit(rtol))
        u[good] = u_good
        svd_route[good] = False
        rest = np.flatnonzero(svd_route)
        Jz_rest = Jz[rest]
    if rest.size:
        rtol_rest = (
            np.maximum(m, n_healthy[rest]) * np.finfo(float).eps if rtol is None else np.full(rest.size, float(rtol))
        )
        u_rest, rank[rest] = _svd_route(Jz_rest, mask[rest], b[rest], rtol_rest)
        u[rest] = np.where(mask[rest], 0.0, u_rest)
    # Norms whose squares overflow are computed again by row_norms.
    with np.errstate(over="ignore"):
        if m > 3:
            jump = np.einsum("bij,bj->bi", Jz, u) - b
            jump_norm = np.linalg.norm(jump, axis=1)
            qd_after = np.where(mask, 0.0, qd + u)
        elif rest.size:
            jump[rest] = np.einsum("bij,bj->bi", Jz_rest, u[rest]) - b[rest]
            jump_norm[rest] = np.linalg.norm(jump[rest], axis=1)
            qd_after[rest] = np.where(mask[rest], 0.0, qd[rest] + u[rest])

    return BatchResult(
        u=u,
        qd_after=qd_after,
        jump=jump,
        jump_norm=row_norms(jump, jump_norm),
        lost_contribution=b,
        rank=rank,
        n_healthy=n_healthy,
        svd_route=svd_route,
    )

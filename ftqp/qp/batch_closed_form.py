"""The first stage of :func:`ftqp.solve_batch`: every member's closed form, and the normalisation (docs/qp.md,
"Many problems at once").

:func:`ftqp.solve` normalises a problem by powers of two (:mod:`ftqp.qp.scaling`) before it tries the closed
form ``pinv(J_H) b`` (Eq. 56). Scaling by a power of two commutes with the rounding of ``+ - * /`` as long as
no result leaves the normal range, so for a member of moderate size (``2^-100 < ||J_H||_F < 2^100`` and ``b``
zero or ``2^-600 < ||b|| < 2^300``) the closed form of the normalised problem, scaled back, is the closed form
of the problem as given, bit for bit. :func:`closed_form` computes it from the data as given, and normalises
only the other members first: the stack is not copied to be scaled.

Up to 3 task rows the closed form is :func:`ftqp.closed_form_batch` (its right inverse written out); beyond,
:func:`soa_closed_form` (the face of the healthy joints, one Cholesky factor per member in the
structure-of-arrays layout), as ftqp.solve's fast path takes its :class:`~ftqp.qp.linalg.Face`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..batch import closed_form_batch, row_norms
from ..errors import InputError
from .batch_certificate import FaceStack
from .batch_linalg import blocks, cholesky, cholesky_solve, gram, mat_t_vec, mat_vec, take, well_conditioned


@dataclass
class ClosedForms:
    """The closed forms of a stack (unnormalised units), member ``i`` along the first axis, with the velocities
    after the fault and the jump norms (without overflow: :func:`ftqp.batch.row_norms`).

    ``soa`` is the members' ``J`` with zeros on the locked columns as a structure of arrays (m, n, B), where
    the route built it (more than 3 task rows), else None.
    """

    u: np.ndarray
    jump: np.ndarray
    b: np.ndarray
    qd_after: np.ndarray
    jump_norm: np.ndarray
    soa: np.ndarray | None


def power_of_two(x: np.ndarray) -> np.ndarray:
    """:func:`ftqp.qp.scaling._power_of_two` per entry."""
    return np.ldexp(0.5, np.clip(np.frexp(x)[1], -1000, 1000))


def scalings(J, healthy, b, lb, ub) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`ftqp.qp.scaling.Scaling.of` per member: ``s_J, s_u, ||J_H||_F, ||b||``."""
    nJ = np.sqrt(np.einsum("cn,cn->c", np.einsum("cmn,cmn->cn", J, J), healthy.astype(float)))
    nb = np.sqrt(np.einsum("cm,cm->c", b, b))
    # Squares beyond the floating-point range: those members again, scaled by their largest entry first.
    for norms, A in ((nJ, None), (nb, b)):
        odd = np.flatnonzero(~((norms > 1e-145) & (norms < 1e145)))
        if odd.size:
            part = (J[odd] * healthy[odd, None, :] if A is None else A[odd]).reshape(odd.size, -1)
            big = np.abs(part).max(axis=1)
            part = part / np.where(big > 0, big, 1.0)[:, None]
            norms[odd] = np.sqrt(np.einsum("ck,ck->c", part, part)) * big
    s_J = power_of_two(np.where(nJ > 0, nJ, 1.0))  # power_of_two(1) = 1
    v = nb / s_J
    idle = np.flatnonzero(~(v > 0))
    if idle.size:
        # Bounds that exclude u = 0, each on its own (as Scaling.of: an infinite one is skipped, not its joint).
        h = healthy[idle]
        push = np.where(np.concatenate([h, h], 1), np.maximum(np.concatenate([lb[idle], -ub[idle]], 1), 0.0), 0.0)
        v[idle] = np.where(np.isfinite(push), push, 0.0).max(axis=1)
    usable = (v > 0) & np.isfinite(v)
    s_u = power_of_two(np.where(usable, v, 1.0))
    return s_J, s_u, nJ, nb


def soa(J: np.ndarray, healthy: np.ndarray) -> np.ndarray:
    """The members' ``J`` with zeros on the locked columns, as a structure of arrays ``(m, n, B)``."""
    return np.ascontiguousarray(J.transpose(1, 2, 0)) * healthy.T


def soa_closed_form(J: np.ndarray, b: np.ndarray, healthy: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``pinv(J_H) b`` (Eq. 56) of ``C`` members, (m, n, C) with zero locked columns and (m, C) -> (n, C).

    :meth:`FaceStack.solve` on the faces of all healthy joints, without forming ``pinv``: a member of full row
    rank whose ``J_H J_H^T`` passes the conditioning test, ``J_H^T G^{-1} b`` by its Cholesky factor, refined
    once; the others through :class:`FaceStack` (skinny faces, the SVD).
    """
    m, n, C = J.shape
    u = np.empty((n, C))
    k = np.count_nonzero(healthy, axis=0)
    done = np.zeros(C, dtype=bool)
    for cols in blocks(np.flatnonzero(k >= m)):
        # Usually a run of members: a view, not a copy.
        part = slice(cols[0], cols[-1] + 1) if cols[-1] - cols[0] + 1 == cols.size else cols
        Jc, bc = J[..., part], b[..., part]
        G = gram(Jc, rows=True)
        L, ok, log_det = cholesky(G)
        ok = well_conditioned(L, ok, log_det, np.full(cols.size, m), scale[cols], np.einsum("iic->c", G))
        x = mat_t_vec(Jc, cholesky_solve(L, bc))
        x += mat_t_vec(Jc, cholesky_solve(L, bc - mat_vec(Jc, x)))
        u[:, cols[ok]] = x[:, ok]
        done[cols[ok]] = True
    rest = np.flatnonzero(~done)
    if rest.size:
        u[:, rest] = FaceStack(take(J, rest), take(healthy, rest), scale[rest]).solve(take(b, rest))
    return u


def _moderate(nJ: np.ndarray, nb: np.ndarray) -> np.ndarray:
    """Members whose closed form needs no normalisation (the module docstring's range); NaN and inf fail."""
    return (nJ > 2.0**-100) & (nJ < 2.0**100) & ((nb == 0.0) | (nb > 2.0**-600)) & (nb < 2.0**300)


def closed_form(J: np.ndarray, qd: np.ndarray, mask: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> ClosedForms:
    """``pinv(J_H) b`` (Eq. 56), its jump ``J_H u - b`` (Eq. 57) and ``b = J_L qd_L`` of every member, each as
    ftqp.solve's fast path computes it on the normalised problem (bounds ``lb, ub`` (B, n) on ``u``)."""
    healthy = ~mask
    # Members beyond the moderate range may overflow here: they are computed again below.
    with np.errstate(over="ignore", invalid="ignore"):
        if J.shape[1] <= 3:
            nJ = np.sqrt(np.einsum("cn,cn->c", np.einsum("cmn,cmn->cn", J, J), healthy.astype(float)))
            cf = closed_form_batch(J, qd, mask)
            out = ClosedForms(cf.u, cf.jump, cf.lost_contribution, cf.qd_after, cf.jump_norm, None)
        else:
            Jt = np.ascontiguousarray(J.transpose(1, 2, 0))
            b_t = mat_vec(Jt, np.where(mask, qd, 0.0).T)
            Jt = Jt * healthy.T  # not in place: for one member the transposed view is contiguous, the caller's J
            nJ = np.sqrt(np.einsum("mnc,mnc->c", Jt, Jt))
            u_t = soa_closed_form(Jt, b_t, healthy.T, nJ)
            jump = (mat_vec(Jt, u_t) - b_t).T
            out = ClosedForms(u_t.T, jump, b_t.T, np.where(mask, 0.0, qd + u_t.T), row_norms(jump), Jt)
        nb = np.sqrt(np.einsum("cm,cm->c", out.b, out.b))
    odd = np.flatnonzero(~_moderate(nJ, nb))
    if odd.size:
        _normalised(J[odd], qd[odd], mask[odd], lb[odd], ub[odd], out, odd)
    return out


def _check_range(odd: np.ndarray, nJ: np.ndarray, nb: np.ndarray) -> None:
    """Members whose ``||J_H||_F`` or ``||b||`` is beyond the floating-point range cannot be normalised."""
    beyond = odd[~(np.isfinite(nJ) & np.isfinite(nb))]
    if beyond.size:
        more = f" and {beyond.size - 10} more" if beyond.size > 10 else ""
        raise InputError(f"members {beyond[:10].tolist()}{more} (0-based): ||J_H|| or the lost contribution ||b|| "
                         "exceeds the floating-point range (1.8e308); rescale J or qd (the answer scales with them)")


def _lost_as_one_column(Jn: np.ndarray, b_n: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J, qd)`` whose healthy columns are ``Jn``'s and whose lost contribution is ``b_n``: ``b_n`` as the first
    locked column, at unit velocity, the other locked columns and velocities zero.

    ``J_L / s_J`` and ``qd_L / s_u`` may each leave the floating-point range where their product ``b / (s_J s_u)``
    does not (locked columns 2^1000 times the healthy ones, healthy velocities 2^1000 times the lost ones).
    """
    rows = np.flatnonzero(mask.any(axis=1))  # the others lose nothing: b_n = 0
    first = np.argmax(mask[rows], axis=1)
    Jn[rows, :, first] = b_n[rows]
    qd = np.zeros(mask.shape)
    qd[rows, first] = 1.0
    return Jn, qd


def _normalised(J, qd, mask, lb, ub, out: ClosedForms, odd: np.ndarray) -> None:
    """The closed forms of the members ``odd`` (their data given) from their normalised problems, into ``out``."""
    b = out.b[odd]
    with np.errstate(over="ignore", invalid="ignore"):  # members beyond the range: refused by _check_range
        s_J, s_u, nJ, nb = scalings(J, ~mask, b, lb, ub)
    _check_range(odd, nJ, nb)
    if out.soa is None:
        Jn, qd_n = _lost_as_one_column(J * ~mask[:, None, :] / s_J[:, None, None], b / (s_J * s_u)[:, None], mask)
        cf = closed_form_batch(Jn, qd_n, mask)
        u_n, jump_n = cf.u, cf.jump
    else:
        Jn = take(out.soa, odd) / s_J
        b_n = b.T / (s_J * s_u)
        u_t = soa_closed_form(Jn, b_n, ~mask.T, nJ / s_J)
        u_n, jump_n = u_t.T, (mat_vec(Jn, u_t) - b_n).T
    out.u[odd] = u_n * s_u[:, None]
    out.jump[odd] = jump_n * (s_J * s_u)[:, None]
    out.qd_after[odd] = np.where(mask, 0.0, qd + out.u[odd])
    with np.errstate(over="ignore"):  # squares beyond the range: computed again by row_norms
        out.jump_norm[odd] = row_norms(out.jump[odd])


__all__ = ["ClosedForms", "closed_form", "power_of_two", "scalings", "soa", "soa_closed_form"]

"""Linear algebra on a stack of small matrices stored as a structure of arrays, the members along the last axis.

numpy's batched matrix routines pay a call's overhead per member, which on matrices this small costs more
than the arithmetic; here every step is a few long vector operations over the members instead. Used by
:mod:`ftqp.qp.batch_certificate` (the faces of the active-set method) and :mod:`ftqp.qp.batch_closed_form`.
"""

from __future__ import annotations

import numpy as np

from .linalg import GRAM_COND_LIMIT

_EPS = np.finfo(float).eps


def default_rtol(m: int, h: np.ndarray) -> np.ndarray:
    """:func:`ftqp.closed_form.default_rtol` per member: ``max(m, h) * eps``."""
    return np.maximum(m, h) * _EPS


def take(a: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The members ``cols`` (an index or boolean array over the last axis) of ``a``, in the same layout.

    ``a[..., cols]`` would return them member-major (each member's entries together), and every later step
    would then read its vectors over the members with a large stride.
    """
    return np.compress(cols, a, axis=-1) if cols.dtype == bool else np.take(a, cols, axis=-1)


def mat_vec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A x`` per member: (p, q, C) and (q, C) -> (p, C)."""
    return np.einsum("pqc,qc->pc", A, x)


def mat_t_vec(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``A^T y`` per member: (p, q, C) and (p, C) -> (q, C)."""
    return np.einsum("pqc,pc->qc", A, y)


def cond_ok(tr: np.ndarray, log_det: np.ndarray, p: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """:func:`ftqp.qp.linalg._well_conditioned` per member, from the trace and log-determinant of a p x p Gram
    matrix (``cond(G) <= tr(G) (tr(G) / (p - 1))^(p - 1) / det(G)``)."""
    # A zero trace gives a lower bound of 0 or NaN, which fails the test below; at p = 1 the bound is tr(G) up to
    # rounding. log_bound >= 0 for a Gram matrix (AM-GM), so the division cannot overflow.
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.maximum(p - 1, 1)
        log_bound = np.log(tr) + (p - 1) * np.log(tr / q) - log_det
        bound = np.exp(np.minimum(log_bound, 700.0))  # pragma: no mutate (the clamp only avoids overflow)
        lower = tr / (p * bound)
    return lower * GRAM_COND_LIMIT > np.maximum(tr, scale * scale)


def gram(A: np.ndarray, rows: bool) -> np.ndarray:
    """``A A^T`` (``rows``) or ``A^T A`` per member of ``A`` (p, q, C), one vector operation per entry."""
    M = A if rows else A.transpose(1, 0, 2)
    p = M.shape[0]
    G = np.empty((p, p, M.shape[2]))
    for i in range(p):
        G[i, : i + 1] = np.einsum("kc,jkc->jc", M[i], M[: i + 1])
        G[: i, i] = G[i, : i]
    return G


def cholesky(G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cholesky factors ``L`` (p, p, C) of ``C`` symmetric matrices, which are positive definite, and ``log det``."""
    p, _, C = G.shape
    L = np.zeros_like(G)
    ok = np.ones(C, dtype=bool)
    log_det = np.zeros(C)
    for j in range(p):
        s = G[j, j] - np.einsum("kc,kc->c", L[j, :j], L[j, :j])
        ok &= s > 0.0
        d = np.sqrt(np.where(s > 0.0, s, 1.0))
        L[j, j] = d
        log_det += 2.0 * np.log(d)
        L[j + 1:, j] = (G[j + 1:, j] - np.einsum("ikc,kc->ic", L[j + 1:, :j], L[j, :j])) / d
    return L, ok, log_det


def triangular_inverse(L: np.ndarray) -> np.ndarray:
    """``L^{-1}`` (p, p, C) of the factors of :func:`_cholesky`."""
    p = len(L)
    Linv = np.zeros_like(L)
    for i in range(p):
        Linv[i, i] = 1.0 / L[i, i]
        if i:
            Linv[i, :i] = -np.einsum("kc,kjc->jc", L[i, :i], Linv[:i, :i]) * Linv[i, i]
    return Linv


def inverse(L: np.ndarray) -> np.ndarray:
    """``G^{-1} = L^{-T} L^{-1}`` (p, p, C) from the factors of :func:`_cholesky`."""
    Linv = triangular_inverse(L)
    return np.einsum("kic,kjc->ijc", Linv, Linv)


def well_conditioned(L, ok, log_det, p, scale, tr, bordered=0) -> np.ndarray:
    """The conditioning test of :func:`cond_ok`, and for the members its bound leaves out, again with
    ``lambda_min(G) >= 1 / tr(G^{-1})``, ``tr(G^{-1}) = ||L^{-1}||_F^2`` (at most ``p`` times below
    ``lambda_min``, where the AM-GM bound can be orders of magnitude below).

    ``bordered`` (C,): identity entries on the diagonal of ``G`` beyond the Gram matrix proper (each adds 1 to
    ``tr(G^{-1})``).
    """
    good = ok & cond_ok(tr, log_det, p, scale)
    again = np.flatnonzero(ok & ~good)
    if again.size:
        Linv = triangular_inverse(take(L, again))
        inv_tr = np.einsum("ijc,ijc->c", Linv, Linv) - take(np.broadcast_to(bordered, good.shape), again)
        good[again] = inv_tr * np.maximum(tr[again], scale[again] ** 2) < GRAM_COND_LIMIT
    return good


def cholesky_solve(L: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``G^{-1} r`` per member from the factors ``L`` (p, p, C) of :func:`_cholesky`: (p, C) -> (p, C)."""
    p = len(L)
    y = np.empty_like(r)
    for i in range(p):
        y[i] = (r[i] - np.einsum("kc,kc->c", L[i, :i], y[:i])) / L[i, i]
    for i in reversed(range(p)):
        y[i] = (y[i] - np.einsum("kc,kc->c", L[i + 1:, i], y[i + 1:])) / L[i, i]
    return y


BLOCK = 2048
"""Members per block of a face's Gram route: its dozen temporaries of (p, p, block) stay in cache."""


def blocks(cols: np.ndarray):
    """``cols`` in runs of at most :data:`BLOCK`."""
    for start in range(0, cols.size, BLOCK):
        yield cols[start:start + BLOCK]


__all__ = ["BLOCK", "blocks", "cholesky", "cholesky_solve", "cond_ok", "default_rtol", "gram", "inverse", "mat_t_vec",
           "mat_vec", "take", "triangular_inverse", "well_conditioned"]

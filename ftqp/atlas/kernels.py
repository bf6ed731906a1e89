"""Batched Householder QR of ``J^T`` in a structure-of-arrays layout (docs/atlas.md, Throughput).

Every fault-tolerance measure of an atlas starts from the null space of the task
Jacobian: with ``J^T = Q R`` (``Q`` orthogonal n x n, ``R`` upper triangular n x m),
the last ``n - m`` columns of ``Q`` are an orthonormal basis ``Z`` of the null space
of ``J``, and ``|prod diag R| = sqrt(det(J J^T))``. ``numpy.linalg.qr`` on a stack of
small matrices pays LAPACK's per-matrix set-up for each one; here the m Householder
reflections are applied to a whole block of configurations at once, each operation
one numpy call over the block (the layout of :mod:`ftqp.arms.chain`). The
reflections are the ones LAPACK's ``geqrf`` uses, so the result has the same
backward stability: every entry of ``Z`` is accurate to a few ulps absolutely,
which keeps a small relative manipulability (a row norm of ``Z``) accurate down
to rounding, near rank-deficient faults included.
"""

from __future__ import annotations

import numpy as np

BLOCK = 2048
"""Configurations per block: a block's (n, m, BLOCK) working array stays in cache."""


def _reflect(A: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reflect column ``j`` of ``A`` (n, m, B) onto ``alpha e_j``, updating the later columns in place.

    Returns ``(v, beta, alpha)``: the reflection is ``I - beta v v^T`` on rows ``j:``,
    ``alpha`` the new diagonal entry (0 with ``beta = 0`` for a zero column).
    """
    x = A[j:, j]
    norm = np.sqrt(np.einsum("rb,rb->b", x, x))
    # The sign opposite to x_0 avoids cancellation in v_0 (as LAPACK's dlarfg).
    alpha = np.where(x[0] >= 0.0, -norm, norm)
    v = x.copy()
    v[0] -= alpha
    vv = np.einsum("rb,rb->b", v, v)
    beta = np.divide(2.0, vv, out=np.zeros_like(vv), where=vv > 0.0)
    if j + 1 < A.shape[1]:
        rest = A[j:, j + 1:]
        rest -= v[:, None, :] * (np.einsum("rb,rkb->kb", v, rest) * beta)[None]
    return v, beta, alpha


def null_space_qr(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal of ``R`` and the null-space basis ``Z`` of a stack of Jacobians.

    Parameters
    ----------
    J : numpy.ndarray, shape (C, m, n), m < n

    Returns
    -------
    diag : numpy.ndarray, shape (C, m)
        The diagonal of ``R`` in ``J^T = Q R`` (signed); ``|prod(diag)| = sqrt(det(J J^T))``.
    Z : numpy.ndarray, shape (C, n, n - m)
        The last ``n - m`` columns of ``Q``: ``J Z = 0``, ``Z^T Z = I`` (to rounding),
        ``Z Z^T = I - pinv(J) J``.
    """
    C, m, n = J.shape
    d = n - m
    diag, Z = np.empty((C, m)), np.empty((C, n, d))
    for start in range(0, C, BLOCK):
        block = slice(start, start + BLOCK)
        A = np.ascontiguousarray(J[block].transpose(2, 1, 0))  # (n, m, B): the block's J^T
        reflections = []
        for j in range(m):
            v, beta, diag[block, j] = _reflect(A, j)
            reflections.append((v, beta))
        # Z = H_0 H_1 ... H_{m-1} [0; I_d], applied from the last reflection back.
        Zb = np.zeros((n, d, A.shape[2]))
        Zb[m:] = np.eye(d)[:, :, None]
        for j in reversed(range(m)):
            v, beta = reflections[j]
            part = Zb[j:]
            part -= v[:, None, :] * (np.einsum("rb,rkb->kb", v, part) * beta)[None]
        Z[block] = Zb.transpose(2, 0, 1)
    return diag, Z


__all__ = ["null_space_qr"]

"""Small dense least-squares solves for polishing, with little call overhead.

On a face of the box (the joints of an active set held at their bounds), the
lexicographic optimum is the minimum-norm least-squares solution of
``J_F u_F = r``, ``u_F = pinv(J_F) r``; the weighted optimum solves
``(J_F^T J_F + lam I) u_F = J_F^T r``. These systems have at most a dozen
unknowns, where ``numpy.linalg``'s per-call overhead dominates, so a
well-conditioned fat face (more free joints than task rows) and every face of
the weighted QP go through LAPACK's Cholesky routines directly on the smaller
Gram matrix, with one step of iterative refinement; ill-conditioned,
rank-deficient, square and skinny faces take the SVD route of
:func:`ftqp.closed_form.solve_pinv` (LAPACK's ``dgesdd``, called directly). Ranks are decided relative to the whole
reduced Jacobian (``Face(scale=...)``: its Frobenius norm when polishing), so
a column that is zero up to rounding stays zero on every face.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

from ..closed_form import default_rtol, thin_svd

GRAM_COND_LIMIT = 1e10
"""Largest (upper estimate of the) condition number of a Gram matrix that the Cholesky route takes.

So ``cond(J_F) < 1e5``; with one refinement step the relative error is then
near ``(cond(G) eps)^2``, far below the tests' 1e-9. Beyond it the SVD decides
the rank.
"""


def _well_conditioned(G: np.ndarray, L: np.ndarray, scale: float) -> bool:
    """Whether ``lambda_min(G) > max(tr(G), scale^2) / GRAM_COND_LIMIT`` provably holds, for ``G = L L^T``.

    ``L`` is the Cholesky factor that LAPACK's ``dpotrf`` returned with ``info = 0`` (a positive diagonal).

    ``cond(G) <= tr(G) (tr(G) / (p - 1))^(p - 1) / det(G)`` (AM-GM on the
    other eigenvalues), so ``lambda_min >= lambda_max / cond >= tr(G) / (p
    cond_bound)``; exact for ``p = 1``. On Python floats: at p <= 12, numpy's
    per-call cost would dominate.
    """
    d = L.diagonal().tolist()  # positive: dpotrf succeeded
    p = len(d)
    tr = math.fsum(G.diagonal().tolist())
    if p == 1:
        lower = tr
    else:
        log_det = 2.0 * math.fsum(map(math.log, d))
        log_bound = math.log(tr) + (p - 1) * math.log(tr / (p - 1)) - log_det
        bound = math.exp(min(log_bound, 700.0))  # pragma: no mutate (the clamp only avoids OverflowError)
        lower = tr / (p * bound)
    return lower * GRAM_COND_LIMIT > max(tr, scale * scale)


_ONE = np.ones((1, 1))
_ONE.setflags(write=False)


class Face:
    """Factorisation of the free columns ``J_F`` (m x k) of the reduced Jacobian.

    Parameters
    ----------
    J_F : numpy.ndarray, shape (m, k)
    lam : float
        Tikhonov weight; 0 for the minimum-norm least-squares solution.
    scale : float, optional
        Size of the whole reduced Jacobian ``J_H`` (for example its Frobenius
        norm). Ranks are decided relative to it, not to ``J_F`` alone: a free
        column that is zero up to rounding (the Panda's last joint on a
        position task, ~1e-17) must count as zero, not be inverted.
    """

    __slots__ = ("J", "U", "Vt", "_v", "chol", "fat", "lam", "rank", "s")

    def __init__(self, J_F: np.ndarray, lam: float = 0.0, scale: float = 0.0):
        self.J = J_F
        self.lam = lam
        m, k = J_F.shape
        self.fat = k >= m  # pragma: no mutate (k = m reaches Cholesky only with lam > 0: both Gram matrices are m x m)
        self.chol = None
        self.U = self.s = self.Vt = None  # pragma: no mutate (read only on the SVD route, which sets them)
        self._v = None
        if k == 0:
            self.rank = 0
            return
        # A square or skinny face of a lexicographic problem goes to the SVD at once: its Gram matrix J^T J
        # squares the condition number, and at these sizes the SVD costs about what Cholesky and its check do.
        if lam or k > m:
            G = J_F.dot(J_F.T) if self.fat else J_F.T.dot(J_F)
            if lam:
                G[np.diag_indices_from(G)] += lam
            L, info = dpotrf(G, lower=1)
            if info == 0 and (lam or _well_conditioned(G, L, scale)):
                self.chol = L
                self.rank = min(m, k)
                return
        if k == 1:
            self._column(J_F, scale)
            return
        U, s, Vt = thin_svd(J_F)
        tol = default_rtol(m, k) * max(float(s[0]), scale)
        r = int(np.count_nonzero(s > tol))
        self.rank = r
        if r == s.shape[0]:
            self.U, self.s, self.Vt = U, s, Vt
        else:
            self.U, self.s, self.Vt = U[:, :r], s[:r], Vt[:r]

    def _column(self, J_F: np.ndarray, scale: float) -> None:
        """The SVD of a single column ``j``: ``U = j / ||j||``, ``s = ||j||``, ``Vt = 1`` (LAPACK's costs more here)."""
        norm = math.hypot(*J_F.ravel().tolist())
        if norm > default_rtol(*J_F.shape) * max(norm, scale):
            self.rank = 1
            self.U, self.s, self.Vt = J_F / norm, np.array([norm]), _ONE
        else:
            self.rank = 0
            self.U, self.s, self.Vt = J_F[:, :0], _ONE[0, :0], _ONE[:0]

    def _gram_solve(self, rhs: np.ndarray) -> np.ndarray:
        return dpotrs(self.chol, rhs, lower=1)[0]

    def solve(self, r: np.ndarray) -> np.ndarray:
        """``pinv(J_F) r``, or with ``lam > 0`` the solution of ``(J_F^T J_F + lam I) u = J_F^T r``.

        ``r`` is a vector (m,) or a matrix (m, p) of right-hand sides.
        """
        J = self.J
        if J.shape[1] == 0:
            return np.zeros((0, *r.shape[1:]))
        if self.chol is None:
            s = self.s if r.ndim == 1 else self.s[:, None]
            if self.lam:  # ridge through the SVD: V diag(s / (s^2 + lam)) U^T r
                return self.Vt.T @ ((self.U.T @ r) * (s / (s**2 + self.lam)))
            return self.Vt.T.dot(self.U.T.dot(r) / s)
        if self.fat:
            # u = J^T (J J^T + lam I)^{-1} r, refined once on the m x m system.
            v = self._gram_solve(r)
            if self.lam:
                v += self._gram_solve(r - J @ (J.T @ v) - self.lam * v)
            else:
                v += self._gram_solve(r - J.dot(J.T.dot(v)))
                if r.ndim == 1:
                    self._v = v  # pragma: no mutate (a cache: solution_dual computes the same v without it)
            return J.T.dot(v)
        # Skinny (only a weighted face: a lexicographic one takes the SVD): the (corrected) semi-normal
        # equations, refined once.
        u = self._gram_solve(J.T.dot(r))
        u += self._gram_solve(J.T @ (r - J @ u) - self.lam * u)
        return u

    @property
    def full_row_rank(self) -> bool:
        """Whether ``J_F J_F^+ = I``: every task direction is reachable on this face (zero residual)."""
        return self.rank == self.J.shape[0]

    def solution_dual(self, u_F: np.ndarray) -> np.ndarray:
        """:meth:`dual` of the last :meth:`solve`'s answer ``u_F``.

        On the fat Cholesky route ``u_F = J^T v`` with ``v = G^{-1} r``, and
        ``pinv(J)^T u_F = G^{-1} J J^T v = v``: the solve already computed it.
        """
        if self._v is not None:
            return self._v
        return self.dual(u_F)

    def dual(self, v: np.ndarray) -> np.ndarray:
        """The minimum-norm ``nu`` with ``J_F^T nu = v`` (least squares): ``pinv(J_F)^T v``.

        Only for ``lam = 0``.
        """
        J = self.J
        if J.shape[1] == 0:
            return np.zeros(J.shape[0])
        if self.chol is None:
            return self.U.dot(self.Vt.dot(v) / self.s)
        return self._gram_solve(J.dot(v))  # with lam = 0 only a fat face takes Cholesky


__all__ = ["GRAM_COND_LIMIT", "Face"]

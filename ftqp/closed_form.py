"""The paper's closed-form optimal mapping (Eq. 29, 48, 52-53, 56-57, 68).

For a locked set ``S`` with lost contribution ``b`` and reduced Jacobian
``J_H``, the correction of the healthy joints that makes the end-effector
velocity jump as small as possible is ``u_H = pinv(J_H) b`` (Eq. 56); the jump
that remains is ``(J_H pinv(J_H) - I) b`` (Eq. 57). Among all minimisers of the
jump, ``pinv`` gives the one of least norm, which also makes the solution
unique when ``J_H`` is rank-deficient.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dgesdd as _dgesdd

from ._validation import as_float_array, as_vector
from .errors import InputError, ShapeError, UnknownNameError
from .fault import Fault, check_inputs, fault_sets

STRATEGIES = ("compensate", "restart")
METHODS = ("pinv", "qr")

ZERO_JUMP_CONDITIONS = {
    "full_row_rank": "J_H is square or fat with full row rank (Sec. 5.3, condition 1)",
    "locked_at_rest": "every locked joint was at rest when it locked (Sec. 5.3, condition 2)",
    "self_motion": "the locked joints' contributions cancel, b = 0 (Sec. 5.3, condition 3)",
    "in_range": "b lies in the range of a rank-deficient or skinny J_H (beyond the paper, "
    "which assumes J has full rank)",
}
"""Why the jump is zero, by the name that :attr:`MappingResult.zero_jump` takes."""

ZERO_TOL = 1e-12
"""Relative tolerance under which a jump or a lost contribution counts as zero.

Relative to ``||J||_F ||qd||``, the largest velocity the arm produces.
"""


_EPS = float(np.finfo(float).eps)


def default_rtol(m: int, n_healthy: int) -> float:
    """Default relative rank tolerance: ``max(m, n_H) * eps`` (as ``numpy.linalg.matrix_rank``)."""
    return max(m, n_healthy) * _EPS


def safe_norm(x: np.ndarray) -> float:
    """``||x||_2`` (Frobenius for a matrix) by ``math.hypot``, which neither overflows nor underflows."""
    return math.hypot(*(x.ravel() if isinstance(x, np.ndarray) else np.ravel(x)).tolist())


def check_rtol(rtol) -> float:
    """A relative rank tolerance: a real number in [0, 1)."""
    try:
        value = float(rtol)
    except (TypeError, ValueError):
        raise InputError(f"rtol must be a number in [0, 1), got {rtol!r}") from None
    if not 0.0 <= value < 1.0:  # also rejects NaN
        raise InputError(f"rtol must be in [0, 1) (a fraction of the largest singular value), got {rtol!r}")
    return value


def _shape(m: int, n_healthy: int) -> str:
    return "fat" if n_healthy > m else ("skinny" if n_healthy < m else "square")


def thin_svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``U, s, Vt`` of ``A`` (economy size), by LAPACK's ``dgesdd`` called directly.

    ``numpy.linalg.svd`` adds Python overhead that dominates at a Jacobian's size. If
    ``dgesdd`` does not converge, the slower but more robust ``dgesvd`` answers.
    """
    U, s, Vt, info = _dgesdd(A, full_matrices=0)
    if info != 0:
        U, s, Vt = scipy.linalg.svd(
            A, full_matrices=False, lapack_driver="gesvd",  # pragma: no mutate (no matrix that gesdd fails on)
        )
    return U, s, Vt


def solve_pinv(J_H: np.ndarray, b: np.ndarray, rtol: float | None = None) -> tuple[np.ndarray, int]:
    """Minimum-norm least-squares solution ``pinv(J_H) b`` by SVD, and the numerical rank (Eq. 56's kernel).

    Singular values at or below ``rtol * sigma_max`` count as zero (default
    :func:`default_rtol`). The inputs are checked (``J_H`` a finite ``m x h``
    matrix, ``b`` a finite vector of length ``m``, ``rtol`` in [0, 1)):
    :func:`pinv_kernel` is the same without the checks, for callers in a loop
    that have validated their arrays once.

    Raises
    ------
    ftqp.errors.InputError
        A malformed or non-finite ``J_H`` or ``b`` (``ShapeError``, ``NonFiniteError``), or a bad ``rtol``.
    """
    J_H = as_float_array(J_H, "J_H", ndim=2)
    if 0 in J_H.shape:
        raise ShapeError(f"J_H must have at least one row and one column, got shape {J_H.shape}")
    b = as_vector(b, "b", J_H.shape[0])
    return pinv_kernel(J_H, b, None if rtol is None else check_rtol(rtol))


def pinv_kernel(J_H: np.ndarray, b: np.ndarray, rtol: float | None = None) -> tuple[np.ndarray, int]:
    """:func:`solve_pinv` without input checks: the kernel of :func:`closed_form` and of the controllers.

    LAPACK's ``dgesdd`` is called directly, which saves the Python overhead that ``numpy.linalg.svd``
    adds at this size.
    """
    if rtol is None:
        rtol = default_rtol(*J_H.shape)
    U, s, Vt = thin_svd(J_H)
    if s.size and not s[0] < math.inf:
        # ||J_H|| beyond the floating-point range: the same answer from J_H and b scaled by a power of two (exact).
        c = math.ldexp(1.0, -math.frexp(float(np.max(np.abs(J_H))))[1])
        return pinv_kernel(J_H * c, b * c, rtol)
    # A zero J_H has s[0] = 0 and no s > 0: rank 0.
    rank = int(np.count_nonzero(s > rtol * s[0])) if s.size else 0
    u = Vt[:rank].T @ ((U[:, :rank].T @ b) / s[:rank])
    return u, rank


def solve_qr(J_H: np.ndarray, b: np.ndarray, rtol: float) -> tuple[np.ndarray, int]:
    """The same solution by QR (Eq. 52), robust to rank deficiency.

    A column-pivoted QR ``J_H P = Q R`` reveals the rank ``k``; a second QR of
    the first ``k`` rows of ``R`` (transposed) gives the complete orthogonal
    decomposition ``J_H = Q_k T^T Z^T P^T``, so that
    ``pinv(J_H) = P Z T^{-T} Q_k^T``. For full column rank this is Eq. 52 with
    ``R~^dagger = R~^{-1}``.
    """
    big = float(np.max(np.abs(J_H), initial=0.0))
    if big > 2.0**900:  # near the end of the floating-point range: as solve_pinv, scaled by a power of two
        c = math.ldexp(1.0, -math.frexp(big)[1])
        return solve_qr(J_H * c, b * c, rtol)
    Q, R, piv = scipy.linalg.qr(J_H, mode="economic", pivoting=True)  # pragma: no mutate (full: unread extra Q, R)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > rtol * diag[0])) if diag.size else 0
    if rank == 0:
        return np.zeros(J_H.shape[1]), 0
    Z, T = np.linalg.qr(R[:rank].T)  # R[:rank] (k x n_H) = T^T Z^T
    y = scipy.linalg.solve_triangular(T, Q[:, :rank].T @ b, trans="T")
    u = np.empty(J_H.shape[1])
    u[piv] = Z @ y
    return u, rank


@dataclass(frozen=True)
class MappingResult:
    r"""The closed-form mapping of one fault.

    Attributes
    ----------
    locked, healthy : tuple of int
        0-based joint indices.
    u : numpy.ndarray, shape (n,)
        Correction added to the healthy joints' velocities (rad/s), zero on the
        locked joints (Eq. 32, 45).
    qd_after : numpy.ndarray, shape (n,)
        Joint velocities after the fault: ``qd + u`` on healthy joints, 0 on
        locked ones (rad/s).
    jump : numpy.ndarray, shape (m,)
        End-effector velocity jump :math:`J \dot q^{\mathrm{after}} - J \dot q`
        (Eq. 57), m/s for position rows.
    jump_norm : float
        :math:`\lVert \Delta \dot x \rVert`, the norm of ``jump``.
    lost_contribution : numpy.ndarray, shape (m,)
        :math:`b = \sum_{k \in S} j_k \dot q_k`.
    xd : numpy.ndarray, shape (m,)
        End-effector velocity before the fault, :math:`\dot x = J \dot q`.
    reduced_jacobian : numpy.ndarray, shape (m, n - r)
        ``J_H``.
    shape : {"square", "fat", "skinny"}
        Shape of ``J_H``.
    rank : int
        Numerical rank of ``J_H`` at tolerance ``rtol``.
    zero_jump : str or None
        The zero-jump condition that holds (a key of :data:`ZERO_JUMP_CONDITIONS`).
    strategy : {"compensate", "restart"}
    method : {"pinv", "qr"}
    rtol : float
        Relative rank tolerance that was used.
    """

    locked: tuple[int, ...]
    healthy: tuple[int, ...]
    u: np.ndarray
    qd_after: np.ndarray
    jump: np.ndarray
    jump_norm: float
    lost_contribution: np.ndarray
    xd: np.ndarray
    reduced_jacobian: np.ndarray = field(repr=False)
    shape: str
    rank: int
    zero_jump: str | None
    strategy: str
    method: str
    rtol: float

    @property
    def full_rank(self) -> bool:
        """True when ``J_H`` has full rank ``min(m, n - r)``."""
        return self.rank == min(self.reduced_jacobian.shape)

    @property
    def rank_deficient(self) -> bool:
        """True when ``J_H`` lost rank: the paper's formulas assume this never happens."""
        return not self.full_rank

    @property
    def u_healthy(self) -> np.ndarray:
        r"""The correction on the healthy joints only, :math:`{}^S u^{\mathrm{opt}}` of Eq. 56."""
        return self.u[list(self.healthy)]


def _zero_jump_condition(J, qd, locked, b, jump_norm, rank) -> str | None:
    if rank == J.shape[0]:
        return "full_row_rank"
    if not np.any(qd[locked]):
        return "locked_at_rest"
    tol = ZERO_TOL * max(safe_norm(J) * safe_norm(qd), sys.float_info.min)
    if safe_norm(b) <= tol:  # pragma: no mutate (equivalent: < differs only on an exact tie)
        return "self_motion"
    if jump_norm <= tol:  # pragma: no mutate (equivalent: < differs only on an exact tie)
        return "in_range"
    return None


def closed_form(
    J,
    qd,
    locked,
    *,
    strategy: str = "compensate",
    method: str = "pinv",
    rtol: float | None = None,
) -> MappingResult:
    r"""Map a locked-joint fault to healthy-joint velocities (Eq. 56-57).

    With the lost contribution :math:`b = \sum_{k \in S} j_k \dot q_k` of the locked set
    :math:`S` and the reduced Jacobian :math:`J_H` of the healthy set :math:`H`, the
    correction of least norm among those that minimise the end-effector velocity jump,
    and the jump that remains, are

    .. math::

        {}^S u^{\mathrm{opt}} = J_H^{+}\, b \qquad \text{(Eq. 56)}, \qquad
        \Delta \dot x_{\min} = \left(J_H J_H^{+} - I\right) b \qquad \text{(Eq. 57)}.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Jacobian at the fault instant.
    qd : array_like, shape (n,)
        Joint velocities just before the fault (rad/s).
    locked : sequence of int
        0-based indices of the joints that lock.
    strategy : {"compensate", "restart"}
        ``"compensate"`` (the paper): :math:`u_H = J_H^{+} b`. ``"restart"``
        (Eq. 68): re-resolve :math:`\dot q_H^{\mathrm{after}} = J_H^{+} J \dot q` from
        scratch. Both give the same jump; they differ by
        :math:`-(I - J_H^{+} J_H)\, \dot q_H`.
    method : {"pinv", "qr"}
        SVD pseudoinverse, or the rank-revealing QR form of Eq. 52-53.
    rtol : float, optional
        Relative rank tolerance: singular values (or pivots of R) at or below
        ``rtol`` times the largest count as zero. Default
        :func:`default_rtol`.

    Returns
    -------
    MappingResult
    """
    if strategy not in STRATEGIES:
        raise UnknownNameError(f"unknown strategy {strategy!r}; use one of {STRATEGIES}")
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; use one of {METHODS}")
    J, qd, fault = check_inputs(J, qd, locked)
    m, n = J.shape
    S, H = list(fault.locked), list(fault.healthy)
    J_H = J[:, H]
    rtol = default_rtol(m, len(H)) if rtol is None else check_rtol(rtol)
    solve = pinv_kernel if method == "pinv" else solve_qr

    with np.errstate(over="ignore"):  # products beyond the floating-point range are inf, as they should be
        xd = J @ qd
        b = J[:, S] @ qd[S]
        u_H, rank = solve(J_H, b if strategy == "compensate" else xd, rtol)
        if strategy == "restart":
            u_H = u_H - qd[H]
        u = np.zeros(n)
        u[H] = u_H
        qd_after = np.zeros(n)
        qd_after[H] = qd[H] + u_H
        jump = J_H @ u_H - b
    jump_norm = safe_norm(jump)
    return MappingResult(
        locked=fault.locked,
        healthy=fault.healthy,
        u=u,
        qd_after=qd_after,
        jump=jump,
        jump_norm=jump_norm,
        lost_contribution=b,
        xd=xd,
        reduced_jacobian=J_H,
        shape=_shape(m, len(H)),
        rank=rank,
        zero_jump=_zero_jump_condition(J, qd, S, b, jump_norm, rank),
        strategy=strategy,
        method=method,
        rtol=float(rtol),
    )


def restart(J, qd, locked, **kwargs) -> MappingResult:
    r"""The re-resolution of Eq. 68: ``closed_form(..., strategy="restart")``.

    .. math::

        \dot q_H^{\mathrm{after}} = J_H^{+} J \dot q \qquad \text{(Eq. 68)},

    the same jump as Eq. 57, without the null-space part
    :math:`(I - J_H^{+} J_H)\, \dot q_H` of the healthy joints' velocities.
    """
    return closed_form(J, qd, locked, strategy="restart", **kwargs)


def map_all_faults(
    J,
    qd,
    size: int | None = None,
    max_size: int | None = None,
    **kwargs,
) -> dict[tuple[int, ...], MappingResult]:
    """The mapping of every fault set of a given size, or of every size up to one.

    Parameters
    ----------
    J, qd :
        As in :func:`closed_form`.
    size, max_size : int, optional
        As in :func:`ftqp.fault.fault_sets`; default every size 1..n-1.
    **kwargs :
        Passed to :func:`closed_form`.

    Returns
    -------
    dict
        ``{locked (0-based tuple): MappingResult}`` in the paper's order.
    """
    J, qd, _ = check_inputs(J, qd, [])
    return {S: closed_form(J, qd, S, **kwargs) for S in fault_sets(J.shape[1], size, max_size)}


def single_fault_matrices(J, qd, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    r"""The matrices ``W`` and ``V`` of Eq. 33-34 for every single fault.

    With :math:`{}^k J` the Jacobian without column :math:`k`,

    .. math::

        W = \left[\, ({}^1 J)^{+} j_1 \dot q_1 \;\; \cdots \;\; ({}^n J)^{+} j_n \dot q_n \,\right]
        \qquad \text{(Eq. 33)},

    and :math:`V` is :math:`W` with a zero inserted at row :math:`k` of column :math:`k`
    (Eq. 34).

    Returns
    -------
    W : numpy.ndarray, shape (n - 1, n)
        Column ``k`` is ``pinv(^k J) j_k qd_k``, the correction of the other
        joints when joint ``k`` locks.
    V : numpy.ndarray, shape (n, n)
        ``W`` with a zero inserted at row ``k`` of column ``k`` (Eq. 32), so that
        column ``k`` is the full correction ``u`` for a fault of joint ``k``.
    """
    J, qd, _ = check_inputs(J, qd, [])
    n = J.shape[1]
    V = np.column_stack([closed_form(J, qd, [k], **kwargs).u for k in range(n)])
    W = np.column_stack([np.delete(V[:, k], k) for k in range(n)])
    return W, V


def joint_contributions(J, qd) -> np.ndarray:
    r"""Each joint's share of the end-effector motion, :math:`\lVert j_k \dot q_k \rVert / \lVert J \dot q \rVert`.

    The last column of the paper's Tables II and VII. Shape ``(n,)``.
    """
    J, qd, _ = check_inputs(J, qd, [])
    xd_norm = np.linalg.norm(J @ qd)
    if xd_norm == 0:
        raise InputError("the end effector is at rest (J qd = 0): contributions are undefined")
    return np.linalg.norm(J * qd, axis=0) / xd_norm


__all__ = [
    "METHODS",
    "STRATEGIES",
    "ZERO_JUMP_CONDITIONS",
    "Fault",
    "MappingResult",
    "closed_form",
    "default_rtol",
    "joint_contributions",
    "map_all_faults",
    "restart",
    "safe_norm",
    "single_fault_matrices",
    "solve_pinv",
    "solve_qr",
]

"""Local fault-tolerance measures of a configuration (paper Sec. 1, refs. 15-16).

Both measures look at the reduced Jacobians ``J_H`` that faults would leave.
"""

from __future__ import annotations

import numpy as np

from ._validation import as_jacobian
from .errors import InputError, ShapeError
from .fault import Fault, fault_sets


def _sigma_min(A: np.ndarray, m: int) -> float:
    """The ``m``-th singular value of ``A`` (0 when ``A`` has fewer than ``m`` columns)."""
    if A.shape[1] < m:
        return 0.0
    return float(np.linalg.svd(A, compute_uv=False)[m - 1])


def relative_manipulability(J, locked) -> float:
    r"""Manipulability kept after a fault, ``sqrt(det(J_H J_H^T) / det(J J^T))``.

    .. math::

        \frac{\sqrt{\det(J_H J_H^T)}}{\sqrt{\det(J J^T)}}
        = \prod_{i=1}^{m} \frac{\sigma_i(J_H)}{\sigma_i(J)}

    The ratio of Yoshikawa's manipulability of the reduced Jacobian to that of
    the full one, the *relative manipulability* of the fault-tolerance
    literature (the paper's ref. 15). 1 means the fault costs nothing, 0 that
    ``J_H`` lost rank (in particular when ``J_H`` is skinny). Computed from
    singular values, which avoids forming the determinants.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Jacobian of the healthy arm, full row rank.
    locked : sequence of int
        0-based locked joints.

    Returns
    -------
    float, in [0, 1]
    """
    J = as_jacobian(J)
    m, n = J.shape
    fault = Fault.of(n, locked)
    if n < m:
        raise ShapeError(f"J is skinny ({m} x {n}): det(J J^T) = 0 and the measure is undefined")
    s_full = np.linalg.svd(J, compute_uv=False)
    if s_full[m - 1] <= m * np.finfo(float).eps * s_full[0]:
        raise InputError("J is singular: det(J J^T) = 0 and the measure is undefined")
    J_H = J[:, list(fault.healthy)]
    if J_H.shape[1] < m:
        return 0.0
    s_red = np.linalg.svd(J_H, compute_uv=False)[:m]
    return float(np.prod(s_red / s_full[:m]))


def worst_case_dexterity(J, r: int = 1) -> tuple[float, tuple[int, ...]]:
    r"""Smallest ``sigma_min(J_H)`` over every fault set of size ``r``, and that set.

    .. math::

        \min_{|S| = r} \sigma_m\!\left(J_H\right), \qquad H = \{1, \dots, n\} \setminus S

    The worst-case dexterity of Roberts and Maciejewski (the paper's ref. 16):
    the minimum singular value of the worst reduced Jacobian, a lower bound on
    the end-effector speed that the arm keeps in every direction after any
    ``r`` faults. Zero when some fault of that size leaves ``J_H`` rank-deficient.

    Parameters
    ----------
    J : array_like, shape (m, n)
    r : int
        Number of locked joints, 1..n-1.

    Returns
    -------
    (float, tuple of int)
        The measure (units of ``J``) and the 0-based locked set that attains it.
    """
    J = as_jacobian(J)
    m, n = J.shape
    worst = (np.inf, ())
    for S in fault_sets(n, size=r):
        H = [k for k in range(n) if k not in S]
        value = _sigma_min(J[:, H], m)
        if value < worst[0]:
            worst = (value, S)
    return worst

"""Behaviours of ftqp.closed_form that a mutmut run found untested (docs/testing.md).

References are numpy's and scipy's own decompositions and the formulas of the docstrings.
"""

from __future__ import annotations

import importlib
import warnings

import numpy as np
import pytest
import scipy.linalg
from scipy.linalg.lapack import dgesdd

import ftqp
from ftqp.errors import InputError

cf = importlib.import_module("ftqp.closed_form")  # the module; ftqp.closed_form is also the function

# A 2 x 2 block whose pivoted QR and SVD decide its rank differently at rtol = 0.03: sigma_2 / sigma_1 = 0.024
# but |r_22| / |r_11| = 0.045 (|r_11| = 1.49 is a column norm, below sigma_1 = 2.05).
_A = np.array([[1.0, 1.0], [1.0, 1.1]])
_J = np.hstack([_A, [[0.3], [-0.2]]])
_QD = np.array([0.2, -0.1, 0.5])
_RTOL = 0.03


def test_the_qr_and_svd_routes_decide_the_rank_as_documented():
    s = np.linalg.svd(_A, compute_uv=False)
    r = np.abs(np.diag(scipy.linalg.qr(_A, pivoting=True)[1]))
    assert s[1] / s[0] <= _RTOL < r[1] / r[0]  # the premise of the test
    pinv = ftqp.closed_form(_J, _QD, [2], method="pinv", rtol=_RTOL)
    qr = ftqp.closed_form(_J, _QD, [2], method="qr", rtol=_RTOL)
    assert (pinv.rank, qr.rank, pinv.method, qr.method) == (1, 2, "pinv", "qr")
    b = _J[:, 2] * _QD[2]
    # Rank 2: the exact solve; rank 1: the truncated SVD.
    np.testing.assert_allclose(qr.u_healthy, np.linalg.solve(_A, b), rtol=1e-12)
    U, s, Vt = np.linalg.svd(_A)
    np.testing.assert_allclose(pinv.u_healthy, Vt[0] * (U[:, 0] @ b) / s[0], rtol=1e-12)
    np.testing.assert_allclose(pinv.xd, _J @ _QD, rtol=1e-15)


def test_keyword_arguments_reach_every_fault():
    """``restart``, ``map_all_faults`` and ``single_fault_matrices`` pass ``method`` and ``rtol`` on."""
    assert ftqp.restart(_J, _QD, [2], method="qr", rtol=_RTOL).rank == 2
    assert ftqp.restart(_J, _QD, [2], rtol=_RTOL).rank == 1
    assert ftqp.map_all_faults(_J, _QD, size=1, method="qr", rtol=_RTOL)[(2,)].rank == 2
    assert ftqp.map_all_faults(_J, _QD, size=1, rtol=_RTOL)[(2,)].rank == 1
    W, V = ftqp.single_fault_matrices(_J, _QD, method="pinv", rtol=_RTOL)
    _, Vqr = ftqp.single_fault_matrices(_J, _QD, method="qr", rtol=_RTOL)
    b = _J[:, 2] * _QD[2]
    np.testing.assert_allclose(Vqr[:2, 2], np.linalg.solve(_A, b), rtol=1e-12)
    U, s, Vt = np.linalg.svd(_A)
    np.testing.assert_allclose(V[:2, 2], Vt[0] * (U[:, 0] @ b) / s[0], rtol=1e-12)
    np.testing.assert_array_equal(W[:, 2], V[:2, 2])


@pytest.mark.parametrize("method", ["pinv", "qr"])
def test_a_zero_reduced_jacobian_has_rank_zero_and_no_correction(method):
    J = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    res = ftqp.closed_form(J, [0.3, 0.1, 0.5], [2], method=method)
    assert res.rank == 0 and res.rank_deficient
    np.testing.assert_array_equal(res.u, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(res.jump, -J[:, 2] * 0.5)


def test_rtol_zero_keeps_every_nonzero_singular_value():
    """``J_H = diag(1, 2, 1e-17)`` (an exact SVD): the default 3 eps cuts the last direction, ``rtol = 0`` keeps it."""
    J = np.hstack([np.diag([1.0, 2.0, 1e-17]), [[1.0], [1.0], [1e-17]]])
    qd = np.array([0.1, 0.2, 0.3, 0.5])
    assert ftqp.closed_form(J, qd, [3]).rank == 2
    res = ftqp.closed_form(J, qd, [3], rtol=0.0)
    assert res.rank == 3 and res.rtol == 0.0
    np.testing.assert_allclose(res.u[:3], [0.5, 0.25, 0.5], rtol=1e-15)  # b / diag


@pytest.mark.parametrize(
    ("rtol", "message"),
    [
        ("tight", "rtol must be a number in [0, 1), got 'tight'"),
        (1.0, "rtol must be in [0, 1) (a fraction of the largest singular value), got 1.0"),
        (1.5, "rtol must be in [0, 1) (a fraction of the largest singular value), got 1.5"),
        (-1e-3, "rtol must be in [0, 1) (a fraction of the largest singular value), got -0.001"),
    ],
)
def test_a_bad_rtol_is_named(rtol, message):
    with pytest.raises(InputError) as info:
        ftqp.closed_form(_J, _QD, [2], rtol=rtol)
    assert str(info.value) == message


@pytest.mark.parametrize(("m", "h", "shape"), [(3, 3, "square"), (2, 3, "fat"), (4, 3, "skinny")])
def test_shape_of_the_reduced_jacobian(m, h, shape):
    J = np.random.default_rng(m).standard_normal((m, h + 1))
    assert ftqp.closed_form(J, np.ones(h + 1), [h]).shape == shape


def test_solve_qr_of_no_columns_is_empty():
    u, rank = cf.solve_qr(np.zeros((3, 0)), np.ones(3), 1e-12)
    assert u.shape == (0,) and rank == 0


def test_solve_pinv_defaults_to_the_matrix_rank_tolerance():
    rng = np.random.default_rng(8)
    for m, h in [(3, 5), (5, 3), (4, 4)]:
        J_H, b = rng.standard_normal((m, h)), rng.standard_normal(m)
        u, rank = cf.solve_pinv(J_H, b)
        assert rank == np.linalg.matrix_rank(J_H)
        np.testing.assert_allclose(u, np.linalg.lstsq(J_H, b, rcond=None)[0], rtol=1e-12)


@pytest.mark.parametrize(("m", "n"), [(3, 6), (6, 3), (4, 4)])
def test_thin_svd_is_lapacks_dgesdd_in_economy_size(m, n):
    A = np.random.default_rng(m + n).standard_normal((m, n))
    U, s, Vt = cf.thin_svd(A)
    k = min(m, n)
    assert U.shape == (m, k) and s.shape == (k,) and Vt.shape == (k, n)
    U0, s0, _, info = dgesdd(A, full_matrices=0)
    assert info == 0
    np.testing.assert_array_equal(U, U0)  # the routine the docstring names, not another one
    np.testing.assert_array_equal(s, s0)
    np.testing.assert_allclose(U @ np.diag(s) @ Vt, A, atol=1e-14)


def test_thin_svd_falls_back_to_gesvd_when_gesdd_does_not_converge(monkeypatch):
    A = np.random.default_rng(1).standard_normal((3, 5))

    def not_converged(a, full_matrices=1):
        U, s, Vt, _ = dgesdd(a, full_matrices=full_matrices)
        return U * np.nan, s * np.nan, Vt * np.nan, 1  # info > 0: "did not converge"

    monkeypatch.setattr(cf, "_dgesdd", not_converged)
    U, s, Vt = cf.thin_svd(A)
    assert U.shape == (3, 3) and Vt.shape == (3, 5)
    np.testing.assert_allclose(s, np.linalg.svd(A, compute_uv=False), rtol=1e-14)
    np.testing.assert_allclose(U @ np.diag(s) @ Vt, A, atol=1e-14)


def test_joint_contributions_are_shares_of_the_end_effector_velocity():
    rng = np.random.default_rng(2)
    J, qd = rng.standard_normal((3, 5)), rng.standard_normal(5)
    xd = np.linalg.norm(J @ qd)
    expected = [np.linalg.norm(J[:, k] * qd[k]) / xd for k in range(5)]
    np.testing.assert_allclose(ftqp.joint_contributions(J, qd), expected, rtol=1e-14)
    with pytest.raises(InputError) as info:
        ftqp.joint_contributions(J, np.zeros(5))
    assert str(info.value) == "the end effector is at rest (J qd = 0): contributions are undefined"


def test_products_beyond_the_range_are_quietly_inf():
    """``J qd`` of the healthy joints overflows (unused by ``compensate``): the answer is numpy's pinv, no warning."""
    J = np.array([[1e10, 2e10, 3e10], [1.0, -2e10, 5e9]])
    qd = np.array([1e300, 1e299, 0.5])
    ref = np.linalg.pinv(J[:, :2]) @ (J[:, 2] * qd[2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in ("pinv", "qr"):
            res = ftqp.closed_form(J, qd, [2], method=method)
            np.testing.assert_allclose(res.u[:2], ref, rtol=1e-12, atol=0)
            np.testing.assert_array_equal(res.qd_after[:2], qd[:2] + res.u[:2])


@pytest.mark.parametrize("method", ["pinv", "qr"])
def test_a_jacobian_near_overflow_keeps_the_callers_rtol(method):
    """Scaled back into the range, the rank is still decided by the ``rtol`` given."""
    rng = np.random.default_rng(12)
    U, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    V, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    A = U[:, :2] @ np.diag([1.0, 1e-3]) @ V[:, :2].T  # 3 x 3 of rank 2, sigma_2 / sigma_1 = 1e-3
    J = np.hstack([A, [[0.5], [-0.25], [0.125]]])
    J /= np.abs(J).max()  # entries at most 1, ||J_H||_2 = 1 / max|A| above 1.06
    A = J[:, :3]
    assert np.linalg.norm(A, 2) > 1.8 / 1.7
    qd = np.array([0.0, 0.0, 0.0, 0.5])
    b = J[:, 3] * qd[3]
    for rtol in (1e-2, 1e-5):
        res = ftqp.closed_form(J * 1.7e308, qd, [3], method=method, rtol=rtol)  # ||J_H||_2 beyond 1.8e308
        assert res.rank == (1 if rtol == 1e-2 else 2)
        # The answer at scale 1 (to rounding: LAPACK scales by its own rules), and for the SVD numpy's truncated pinv.
        np.testing.assert_allclose(res.u, ftqp.closed_form(J, qd, [3], method=method, rtol=rtol).u, rtol=1e-9)
        if method == "pinv":
            np.testing.assert_allclose(res.u[:3], np.linalg.pinv(A, rcond=rtol) @ b, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("m, h", [(1, 1), (1, 4), (4, 1), (3, 5)])
def test_solve_pinv_of_a_single_row_or_column_is_numpys_pinv(m, h):
    rng = np.random.default_rng(10 * m + h)
    J_H, b = rng.standard_normal((m, h)), rng.standard_normal(m)
    u, rank = cf.solve_pinv(J_H, b)
    np.testing.assert_allclose(u, np.linalg.pinv(J_H) @ b, rtol=1e-12, atol=1e-14)
    assert rank == np.linalg.matrix_rank(J_H) == min(m, h)


@pytest.mark.parametrize("J_H, b, message", [
    (np.full((2, 3), np.nan), np.zeros(2), "J_H contains NaN or inf"),
    ("x", np.zeros(2), "J_H must be a numeric array, got 'x'"),
    (np.zeros((0, 3)), np.zeros(0), "J_H must have at least one row and one column, got shape (0, 3)"),
    (np.zeros((3, 0)), np.zeros(3), "J_H must have at least one row and one column, got shape (3, 0)"),
    (np.zeros((2, 3)), np.zeros(3), "b must have length 2, got 3"),
    (np.eye(2), [np.inf, 0.0], "b contains NaN or inf"),
])
def test_solve_pinv_names_a_bad_argument(J_H, b, message):
    with pytest.raises(InputError) as info:
        cf.solve_pinv(J_H, b)
    assert str(info.value) == message

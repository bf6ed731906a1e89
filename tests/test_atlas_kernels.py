"""The batched Householder QR of ftqp.atlas.kernels against LAPACK (numpy.linalg) and pinv."""

from __future__ import annotations

import numpy as np
import pytest

from ftqp import models
from ftqp.atlas import Sampler, sample
from ftqp.atlas.kernels import BLOCK, null_space_qr


@pytest.mark.parametrize(("arm_name", "rows"), [("panda", "full"), ("iiwa7", "xyz"), ("paper_planar5", "xy")])
def test_null_space_and_determinant_match_lapack(arm_name, rows):
    arm = models.get(arm_name)
    count = BLOCK + 37  # two blocks, the second partial
    J = arm.jacobian(sample(Sampler.UNIFORM, arm, count, 11, 0, count), rows=rows)
    m, n = J.shape[1:]
    diag, Z = null_space_qr(J)
    assert Z.shape == (count, n, n - m)
    np.testing.assert_allclose(np.prod(np.abs(diag), axis=1), np.sqrt(np.linalg.det(J @ np.swapaxes(J, 1, 2))),
                               rtol=1e-10)
    np.testing.assert_allclose(np.swapaxes(Z, 1, 2) @ Z, np.broadcast_to(np.eye(n - m), (count, n - m, n - m)),
                               atol=1e-13)
    scale = np.linalg.norm(J, axis=(1, 2))[:, None, None]
    assert np.abs(J @ Z / scale).max() < 1e-14
    N = np.eye(n) - np.linalg.pinv(J) @ J
    np.testing.assert_allclose(Z @ np.swapaxes(Z, 1, 2), N, atol=1e-10)
    # The same null space as LAPACK's complete QR: equal projectors, and R's diagonal up to sign.
    Q, R = np.linalg.qr(np.swapaxes(J, 1, 2), mode="complete")
    Z_lapack = Q[:, :, m:]
    np.testing.assert_allclose(Z @ np.swapaxes(Z, 1, 2), Z_lapack @ np.swapaxes(Z_lapack, 1, 2), atol=1e-12)
    np.testing.assert_allclose(np.abs(diag), np.abs(np.diagonal(R[:, :m], axis1=1, axis2=2)), rtol=1e-9,
                               atol=1e-14)


def test_rank_deficient_fault_stays_at_rounding():
    # iiwa7, 6-row: the elbow swivel leaves joint 4 still, so row 4 of Z is zero at every configuration.
    arm = models.iiwa7()
    J = arm.jacobian(sample(Sampler.UNIFORM, arm, 500, 2, 0, 500), rows="full")
    _, Z = null_space_qr(J)
    assert np.abs(Z[:, 3, 0]).max() < 1e-11
    assert np.linalg.norm(Z, axis=2)[:, [0, 1, 2, 4, 5, 6]].min() > 1e-6


def test_zero_column_and_singular_jacobian():
    J = np.zeros((2, 2, 4))
    J[0] = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]]  # column 2 zero, full row rank
    J[1] = [[1.0, 1.0, 0.0, 0.0], [2.0, 2.0, 0.0, 0.0]]  # rank 1
    diag, Z = null_space_qr(J)
    assert np.prod(np.abs(diag[0])) == pytest.approx(2.0)
    np.testing.assert_allclose(Z[0] @ Z[0].T, np.diag([0.0, 1.0, 0.0, 1.0]), atol=1e-15)
    assert np.prod(np.abs(diag[1])) < 1e-15
    np.testing.assert_allclose(np.swapaxes(Z, 1, 2) @ Z, np.broadcast_to(np.eye(2), (2, 2, 2)), atol=1e-15)

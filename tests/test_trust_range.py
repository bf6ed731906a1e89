"""The ends of the floating-point range: the answers do not depend on J's or qd's scale (docs/qp.md §2).

Reproducer r11 (a Jacobian of 1e155: "optimal" with ``jump_norm = inf``) is
one case of the class; the batch paths took their norms as ``sqrt(sum x^2)``,
so velocities of 1e160 rad/s gave ``jump_norm = inf`` and of 1e-200 rad/s a
jump norm of 0 (a perfect mapping, on a fault with a large jump). Reference:
``ftqp.closed_form`` and ``numpy.linalg.pinv`` at scale 1, scaled back.
"""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import errors

SCALES = (1e-300, 1e-200, 1e-160, 1e-150, 1.0, 1e150, 1e160, 1e200, 1e300)


def _stack(seed: int, m: int, n: int, B: int = 6):
    rng = np.random.default_rng([7, seed, m, n])
    J = rng.standard_normal((B, m, n))
    qd = rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[np.arange(B), rng.integers(0, n, B)] = True
    mask[:, 0] |= rng.random(B) < 0.5
    return J, qd, mask


@pytest.mark.parametrize("m, n", [(3, 4), (3, 7), (6, 4), (6, 9), (2, 3)])
@pytest.mark.parametrize("s", SCALES)
def test_batch_jump_norms_at_every_velocity_scale(m, n, s):
    """closed_form_batch and solve_batch: ``jump_norm / s`` the same at every scale ``s`` of qd."""
    J, qd, mask = _stack(1, m, n)
    ref = ftqp.closed_form_batch(J, qd, mask)
    ref_norm = np.array([np.linalg.norm(j) for j in ref.jump])
    cf = ftqp.closed_form_batch(J, qd * s, mask)
    assert np.allclose(cf.jump_norm / s, ref_norm, rtol=1e-12, atol=1e-13 * np.linalg.norm(J[0]))
    assert np.allclose(cf.u / s, ref.u, rtol=1e-12, atol=1e-13)
    lim = ftqp.Limits(qd_max=0.05 * s)
    qp = ftqp.solve_batch(J, qd * s, mask, lim)
    qp1 = ftqp.solve_batch(J, qd, mask, ftqp.Limits(qd_max=0.05))
    assert qp.certified.all()
    assert np.allclose(qp.jump_norm / s, qp1.jump_norm, rtol=1e-12, atol=0)
    for i in range(len(J)):
        one = ftqp.solve(J[i], qd[i] * s, np.flatnonzero(mask[i]), lim)
        assert np.isclose(one.jump_norm / s, qp1.jump_norm[i], rtol=1e-9)


@pytest.mark.parametrize("c", [1e200, 1e300, 1e307, 2.0**1020, 1e308, 1.7e308])
@pytest.mark.parametrize("method", ["pinv", "qr"])
def test_closed_form_of_a_jacobian_near_overflow(c, method):
    """``||J_H||_2`` beyond 1.8e308 (a finite J): the answer of J / c, not u = 0 (an SVD of inf singular values)."""
    rng = np.random.default_rng(3)
    J = rng.standard_normal((3, 5))
    J /= np.abs(J).max()
    qd = rng.standard_normal(5)
    qd /= 2 * np.abs(qd).max()  # b = J[:, 1] qd[1] within the range
    ref = np.linalg.pinv(np.delete(J, 1, axis=1)) @ (J[:, 1] * qd[1])
    res = ftqp.closed_form(J * c, qd, [1], method=method)
    assert np.allclose(np.delete(res.u, 1), ref, rtol=1e-12, atol=1e-13)
    flat = ftqp.closed_form(np.full((3, 5), c), np.arange(5.0), [1], method=method)
    assert np.allclose(flat.u, [0.25, 0, 0.25, 0.25, 0.25], rtol=1e-12)  # rank 1: the least-norm answer
    batch = ftqp.closed_form_batch((J * c)[None], qd[None], np.eye(1, 5, 1, dtype=bool))
    assert np.allclose(np.delete(batch.u[0], 1), ref, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("J_scale, qd_scale", [(1e308, 1.0), (1.0, 1.5e308), (1e200, 1e200)])
def test_beyond_the_range_the_qp_says_so(J_scale, qd_scale):
    """``||J_H||`` or ``||b||`` beyond 1.8e308 cannot be normalised: InputError, not a numpy ValueError."""
    J = np.full((3, 5), J_scale)
    qd = np.full(5, qd_scale)
    lim = ftqp.Limits(dqd_max=qd_scale)
    with pytest.raises(errors.InputError, match="floating-point range"):
        ftqp.solve(J, qd, [1], lim)
    with pytest.raises(errors.InputError, match=r"members \[0\]"):
        ftqp.solve_batch(J[None], qd[None], np.eye(1, 5, 1, dtype=bool), lim)


def test_the_largest_normalisable_problems_are_still_certified():
    rng = np.random.default_rng(11)
    J = rng.standard_normal((3, 6))
    qd = rng.standard_normal(6)
    lim = ftqp.Limits(dqd_max=0.1)
    ref = ftqp.solve(J, qd, [2], lim)
    for c in (1e300, 1e-300):
        res = ftqp.solve(J * c, qd, [2], lim)
        assert res.certified and np.allclose(res.u, ref.u, rtol=1e-12, atol=1e-14)
        assert np.isclose(res.jump_norm / c, ref.jump_norm, rtol=1e-12)

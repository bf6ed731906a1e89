"""Every public entry point leaves the caller's arrays as they were (no shared-state corruption).

solve_batch zeroed the locked columns of the caller's J for a single-member stack of more than three task
rows (the transposed view of a (1, m, n) array is contiguous, so "making it contiguous" did not copy it),
and every later use of J, a serial solve among them, then mapped a fault that loses nothing. Each entry
point is called on stacks of 1, 2 and 5 members (and single problems) of 2..6 rows, with arrays of
float64, float32, Fortran order and read-only views, and every input is compared with a copy afterwards.
"""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import models


def _arrays(B: int, m: int, n: int, order: str):
    rng = np.random.default_rng([B, m, n])
    J = np.asarray(rng.standard_normal((B, m, n)), order=order)
    qd = np.asarray(rng.standard_normal((B, n)), order=order)
    mask = np.zeros((B, n), dtype=bool)
    mask[np.arange(B), rng.integers(0, n, B)] = True
    return J, qd, mask


def _unchanged(call, *arrays):
    copies = [a.copy() for a in arrays]
    call(*arrays)
    for a, c in zip(arrays, copies, strict=True):
        assert np.array_equal(a, c), "an input was modified"


LIMITS = ftqp.Limits(dqd_max=0.05)


@pytest.mark.parametrize("B", [1, 2, 5])
@pytest.mark.parametrize("m, n", [(2, 4), (3, 5), (4, 7), (6, 7), (6, 9)])
@pytest.mark.parametrize("order", ["C", "F"])
def test_batch_entry_points_leave_their_inputs_alone(B, m, n, order):
    J, qd, mask = _arrays(B, m, n, order)
    _unchanged(lambda J, qd, mask: ftqp.solve_batch(J, qd, mask, LIMITS), J, qd, mask)
    _unchanged(lambda J, qd, mask: ftqp.solve_batch(J, qd, mask), J, qd, mask)
    _unchanged(ftqp.closed_form_batch, J, qd, mask)
    lim = [ftqp.Limits(qd_max=np.full(n, 0.3)) for _ in range(B)]
    _unchanged(lambda J, qd, mask: ftqp.solve_batch(J, qd, mask, lim), J, qd, mask)
    for i in range(B):
        locked = list(np.flatnonzero(mask[i]))
        _unchanged(lambda J, qd, locked=locked: ftqp.solve(J, qd, locked, LIMITS), J[i], qd[i])
        _unchanged(lambda J, qd, locked=locked: ftqp.closed_form(J, qd, locked), J[i], qd[i])


def test_a_batch_then_a_solve_on_the_same_arrays_agree():
    """The symptom: solve_batch on a (1, 6, 9) stack, then ftqp.solve on the same J, gave u = 0."""
    J, qd, mask = _arrays(1, 6, 9, "C")
    locked = list(np.flatnonzero(mask[0]))
    before = ftqp.solve(J[0], qd[0], locked, LIMITS)
    batch = ftqp.solve_batch(J, qd, mask, LIMITS)
    after = ftqp.solve(J[0], qd[0], locked, LIMITS)
    assert np.array_equal(before.u, after.u) and before.jump_norm > 0
    assert np.allclose(batch.u[0], before.u, rtol=1e-9, atol=1e-12)


def test_float32_and_read_only_inputs():
    J, qd, mask = _arrays(3, 6, 8, "C")
    J32, qd32 = J.astype(np.float32), qd.astype(np.float32)
    for a in (J, qd, mask):
        a.setflags(write=False)
    ftqp.solve_batch(J, qd, mask, LIMITS)
    ftqp.closed_form_batch(J, qd, mask)
    _unchanged(lambda J, qd, mask: ftqp.solve_batch(J, qd, mask, LIMITS), J32, qd32, mask)


def test_limits_and_arms_leave_their_inputs_alone():
    arm = models.panda()
    q = np.deg2rad([10, -40, 20, -120, 15, 95, 30])
    qd = np.array([0.6, 0.9, -0.5, 0.7, 0.8, -0.9, 1.0])
    qd_max = arm.qd_max.copy()
    _unchanged(lambda q: ftqp.Limits.from_arm(arm, q=q, dt=1e-3), q)
    _unchanged(lambda qd_max: ftqp.Limits(qd_max=qd_max, dqd_max=0.1).bounds(qd, [0, 2, 3]), qd_max)
    _unchanged(lambda q: arm.jacobian(q, rows="xyz"), q)
    Q = np.stack([q, q + 0.1])
    _unchanged(lambda Q: arm.jacobian(Q), Q)
    assert np.array_equal(arm.qd_max, qd_max)

"""Behaviours of ftqp.closed_form_batch (ftqp/batch.py) that a mutmut run found untested (docs/testing.md,
"Mutation testing"). The reference: ftqp.closed_form member by member (SVD of the compact J_H, safe norms)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ftqp


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("exponent", [-600, 0, 600])
def test_jump_norms_whose_squares_leave_the_floating_point_range(m, exponent):
    """Jacobians scaled by 2^e: each member's jump and its norm as ftqp.closed_form gives them, also where the
    squares of the jump overflow or underflow."""
    rng = np.random.default_rng(m)
    B, n = 12, m + 2
    J = rng.standard_normal((B, m, n)) * 2.0 ** exponent
    J[0] = 0.0  # no jump at all
    J[1, :, 1:] = 0.0  # all the jump stays
    qd = rng.uniform(-1.0, 1.0, (B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[:, 0] = True
    mask[2:, 1] = True  # m healthy joints left
    if m > 1:
        mask[7:, 2] = True  # m - 1 healthy joints: the jump stays large
    res = ftqp.closed_form_batch(J, qd, mask)
    for i in range(B):
        one = ftqp.closed_form(J[i], qd[i], np.flatnonzero(mask[i]).tolist())
        b_norm = math.hypot(*one.lost_contribution)
        np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=1e-12 * b_norm)
        assert res.jump_norm[i] == pytest.approx(math.hypot(*res.jump[i]), rel=1e-14, abs=0), i
        assert res.jump_norm[i] == pytest.approx(one.jump_norm, rel=0, abs=1e-12 * b_norm), i
    assert m == 1 or res.jump_norm[7:].min() > 1e-3 * 2.0 ** exponent

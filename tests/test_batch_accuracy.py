"""solve_batch's and closed_form_batch's closed forms against the exact answer on ill-conditioned, badly scaled
6-row members: both within what floating point can tell, ``10 cond(J_H) eps ||u||`` (docs/qp.md, section 9)."""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from benchmarks.qp_batch import closed_form_accuracy, exact_closed_form

EPS = np.finfo(float).eps


def ill_conditioned_stack(rng, B: int, m: int, n: int):
    """Single faults whose ``J_H`` (m x (n - 1)) has a condition number log-uniform in 1e1..1e9, every member
    scaled by its own ``2^k 10^j`` (|k| <= 60, |j| <= 3) and its velocities by ``10^i`` (|i| <= 3)."""
    J = np.empty((B, m, n))
    for i in range(B):
        U = np.linalg.qr(rng.standard_normal((m, m)))[0]
        V = np.linalg.qr(rng.standard_normal((n, n)))[0]
        s = np.logspace(0.0, -rng.uniform(1.0, 9.0), m)
        J[i] = (U * s) @ V[:m]
    J *= np.ldexp(10.0 ** rng.uniform(-3, 3, B), rng.integers(-60, 61, B))[:, None, None]
    qd = rng.uniform(-1.0, 1.0, (B, n)) * 10.0 ** rng.uniform(-3, 3, (B, 1))
    mask = np.zeros((B, n), dtype=bool)
    mask[np.arange(B), rng.integers(0, n, B)] = True
    return J, qd, mask


def test_the_exact_reference_is_exact_on_a_small_case():
    J = np.array([[[1.0, 2.0, 0.5], [0.0, 1.0, 3.0]]])
    qd, locked = np.array([0.0, 0.0, 2.0]), np.array([False, False, True])
    # J_H = [[1, 2], [0, 1]] square: u = J_H^-1 b, b = J_L qd_L = (1, 6).
    np.testing.assert_array_equal(exact_closed_form(J[0], qd, locked), [-11.0, 6.0, 0.0])
    assert exact_closed_form(J[0][:, [0, 0, 2]], qd, locked) is None  # singular J_H


@pytest.mark.parametrize("n", [7, 8])
def test_both_closed_forms_are_within_cond_eps_of_the_exact_answer(n):
    rng = np.random.default_rng(n)
    B, m = 40, 6
    J, qd, mask = ill_conditioned_stack(rng, B, m, n)
    res = ftqp.solve_batch(J, qd, mask)
    arrays = ftqp.solve_batch(J, qd, mask, ftqp.BatchLimits(dqd_max=np.full((B, n), np.inf), qd_max=np.inf, n=n))
    cf = ftqp.closed_form_batch(J, qd, mask)
    assert res.fast_path.all() and arrays.fast_path.all()
    np.testing.assert_array_equal(arrays.u, res.u)
    conds = []
    for i in range(B):
        exact = exact_closed_form(J[i], qd[i], mask[i])
        J_H = J[i][:, ~mask[i]]
        s = np.linalg.svd(J_H, compute_uv=False)
        cond = s[0] / s[-1]
        conds.append(cond)
        tol = 10 * cond * EPS * np.linalg.norm(exact)
        locked = np.flatnonzero(mask[i]).tolist()
        for name, u in (("solve_batch", res.u[i]), ("closed_form_batch", cf.u[i]),
                        ("closed_form", ftqp.closed_form(J[i], qd[i], locked).u),
                        ("solve", ftqp.solve(J[i], qd[i], locked).u)):
            assert np.linalg.norm(u - exact) <= tol, (name, i, cond, np.linalg.norm(u - exact) / tol)
    assert max(conds) > 1e8 and min(conds) < 1e3  # the class is what it says
    # The benchmark's figure: the two batches' difference in units of cond(J_H) eps ||u||, at most 10 + 10.
    acc = closed_form_accuracy(res.u, cf.u, J, qd, mask)
    assert acc["max_u_diff_cond_eps"] <= 20.0
    assert acc["max_cond_J_H"] == pytest.approx(max(conds), rel=1e-6)
    assert all(v is not None and v <= 10.0 for v in acc["exact_error_cond_eps"].values())

"""Both stages in one DAQP call (hierarchical mode), then polished: the default path of ``ftqp.solve``.

References: brute-force enumeration of faces (tests/reference.py) and the closed form of a one-variable
least-squares problem; the qpsolvers pipeline that a user would write instead is shown to lose accuracy
where ``J_H`` is ill-conditioned, while ftqp stays exact.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ftqp
from benchmarks import daqp_soft_rows
from benchmarks.overhead import Pipeline
from ftqp.backends import registry
from ftqp.qp.scaling import Scaling
from ftqp.qp.solve import HIERARCHICAL

from . import cases
from .reference import brute_force
from .test_qp_cases import active_cases

ACTIVE = active_cases(30, seed=41)


def _normalised(prob):
    scaling = Scaling.of(prob.J_H, prob.b, prob.lb, prob.ub)
    return scaling, scaling.problem(prob.J_H, prob.b, prob.lb, prob.ub)


def test_default_solve_is_one_hierarchical_call_and_equals_brute_force():
    for J, qd, locked, lim in ACTIVE:
        res = ftqp.solve(J, qd, locked, lim)
        prob = res.problem
        assert res.certified and res.answered_by == "daqp" and not res.fast_path
        assert res.stages[0].solver_called and not res.stages[1].solver_called
        assert res.stages[1].status == HIERARCHICAL
        ref = brute_force(prob.J_H, prob.b, prob.lb, prob.ub)
        b_norm = float(np.linalg.norm(prob.b))
        assert res.jump_norm <= ref.jump + 1e-9 * b_norm
        assert np.linalg.norm(res.u_healthy) <= ref.norm * (1 + 1e-7) + 1e-12 * b_norm
        assert np.max(np.abs(res.u_healthy - ref.u)) <= 1e-7 * (1.0 + np.max(np.abs(ref.u)))


def test_the_hierarchical_answer_itself_is_near_the_optimum():
    """Before polishing, DAQP's answer is off by its soft weight only (rho_soft = 1e-6 of normalised rows)."""
    daqp = registry.get("daqp")
    for J, qd, locked, lim in ACTIVE:
        prob = ftqp.build(J, qd, locked, lim)
        scaling, (J_n, b_n, lb_n, ub_n) = _normalised(prob)
        out = daqp.solve_lexicographic(J_n, b_n, lb_n, ub_n)
        assert out.found
        h = J_n.shape[1]
        u = out.x[:h] * scaling.velocity
        np.testing.assert_allclose(out.x[h:], J_n @ out.x[:h] - b_n, atol=1e-9)
        ref = brute_force(prob.J_H, prob.b, prob.lb, prob.ub)
        assert np.linalg.norm(prob.J_H @ u - prob.b) <= ref.jump + 1e-4 * np.linalg.norm(prob.b)
        assert np.all(u >= prob.lb - 1e-9 * scaling.velocity) and np.all(u <= prob.ub + 1e-9 * scaling.velocity)


def test_soft_task_rows_would_weigh_residuals_by_their_row_norms():
    """Why ftqp's soft rows are ``w = 0`` (unit rows), not ``J_H u = b``: DAQP normalises every row.

    ``min (u - 1)^2 + (10 u)^2`` has its minimum at ``u = 1/101``; with the
    rows ``[1]`` and ``[10]`` as soft constraints DAQP returns ``u = 1/2``,
    the minimum of ``(u - 1)^2 + u^2``, the residuals divided by the row norms
    (the reproducer of docs/qp.md, benchmarks/daqp_soft_rows.py).
    """
    small = daqp_soft_rows.minimal()
    assert small["least_squares"] == pytest.approx(1.0 / 101.0, rel=1e-12)
    assert small["soft_rows_exitflag"] > 0 and small["soft_rows"] == pytest.approx(0.5, abs=1e-6)
    assert small["residual_variables"] == pytest.approx(1.0 / 101.0, rel=1e-5)
    ftqp_form = registry.get("daqp").solve_lexicographic(np.array([[1.0], [10.0]]), np.array([1.0, 0.0]),
                                                        np.array([-10.0]), np.array([10.0]))
    assert ftqp_form.x[0] == pytest.approx(1.0 / 101.0, rel=1e-5)


def test_equal_norm_rotation_keeps_the_least_squares_objective():
    rng = np.random.default_rng(5)
    for m in (2, 3, 6):
        A = rng.standard_normal((m, 7)) * rng.uniform(0.01, 10.0, (m, 1))
        Q = daqp_soft_rows.equal_norm_rotation(A)
        norms = np.linalg.norm(Q @ A, axis=1)
        np.testing.assert_allclose(Q @ Q.T, np.eye(m), atol=1e-13)
        np.testing.assert_allclose(norms, np.full(m, np.linalg.norm(A) / np.sqrt(m)), rtol=1e-10)


def _ill_conditioned_case(seed: int, cond: float):
    """A fat 3 x 6 J_H of condition number ``cond`` and a box that cuts the closed form."""
    rng = np.random.default_rng(seed)
    J_H = cases._with_condition(rng, 3, 6, cond)
    u_cf = np.linalg.pinv(J_H, rcond=1e-15) @ (b := J_H @ rng.uniform(-1.0, 1.0, 6))
    bound = 0.6 * float(np.max(np.abs(u_cf)))
    return J_H, b, np.full(6, -bound), np.full(6, bound)


def _pipeline(J, qd, locked, lim):
    """What a user would write with qpsolvers (benchmarks.overhead.Pipeline): ``solve_ls``, then the least-change QP."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return Pipeline()(J, qd, locked, lim)
        except RuntimeError:  # no solution found
            return None


def test_ill_conditioned_jacobian_the_pipeline_is_off_ftqp_is_exact():
    pipeline_off = []
    for seed in range(6):
        J_H, b, lb, ub = _ill_conditioned_case(seed, 1e7)
        J = np.hstack([J_H, b[:, None]])
        qd = np.zeros(7)
        qd[6] = 1.0
        lim = ftqp.Limits(dqd_max=np.concatenate([ub, [1.0]]))
        res = ftqp.solve(J, qd, [6], lim)
        ref = brute_force(J_H, b, lb, ub)
        assert res.certified
        assert res.jump_norm <= ref.jump + 1e-9 * np.linalg.norm(b)
        assert np.max(np.abs(res.u_healthy - ref.u)) <= 1e-7 * (1.0 + np.max(np.abs(ref.u)))
        u = _pipeline(J, qd, [6], lim)
        off = np.inf if u is None else float(np.max(np.abs(u[:6] - ref.u)) / (1.0 + np.max(np.abs(ref.u))))
        pipeline_off.append(off)
    # Squaring J_H squares its condition number (1e14): the pipeline's answer is off by 0.2-0.4 on most cases.
    assert sum(off > 1e-2 for off in pipeline_off) >= 3

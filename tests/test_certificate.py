"""ftqp's certificate, its active-set method and the fallback: wrong faces are never called optimal.

References: brute-force enumeration of faces (tests/test_qp_cases.py) and scipy's BVLS for stage 1; the
closed form where no bound is active.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import ftqp
from ftqp.backends.base import Backend, make_solution
from ftqp.errors import InputError, SolverError
from ftqp.qp import activeset, kkt

from .test_qp_cases import active_cases, brute_force_lexicographic

ACTIVE = active_cases(40, seed=23)


class _Fixed(Backend):
    """A backend that answers stage 1 with a given ``u`` (and its residual), whatever the problem."""

    name = "fixed"

    def __init__(self, u_physical: np.ndarray, J_H: np.ndarray, b: np.ndarray):
        self.u, self.J_H, self.b = u_physical, J_H, b

    def solve(self, problem, *, initvals=None, verbose=False, time_limit=None):
        # Backends receive the normalised problem: map the physical answer onto it.
        h = self.J_H.shape[1]
        J_n = problem.A[:, :h]
        s_J = self.J_H[0, 0] / J_n[0, 0] if J_n[0, 0] else 1.0
        s_u = float(np.linalg.norm(self.b) / np.linalg.norm(problem.b) / s_J) if np.any(problem.b) else 1.0
        u = self.u / s_u
        if problem.P.shape[0] == h:  # stage 2: the same point
            return make_solution(problem, u, True, "solved")
        return make_solution(problem, np.concatenate([u, J_n @ u - problem.b]), True, "solved")


class _Failing(Backend):
    name = "failing"

    def solve(self, problem, *, initvals=None, verbose=False, time_limit=None):
        return make_solution(problem, None, False, "numerical trouble")


def _r01_case():
    """An ill-conditioned fat J_H (rows nearly proportional): the optimum has no bound active."""
    J = np.array([[0.05524223, -0.22153292, -0.12224167, 0.0], [0.14951198, -0.59962982, -0.33086816, 0.0]])
    b = np.array([0.12727623, 0.34450993])
    J[:, 3] = b
    qd = np.array([0.0, 0.0, 0.0, 1.0])
    lim = ftqp.Limits(dqd_max=np.full(4, 8.04527571))
    wrong_u = np.array([-8.04527571, -7.01986423, 8.04527571])  # a point on two bounds
    return J, qd, lim, wrong_u


def test_a_wrong_face_is_not_certified_and_is_repaired():
    J, qd, lim, wrong_u = _r01_case()
    cf = ftqp.closed_form(J, qd, [3])
    prob = ftqp.build(J, qd, [3], lim)
    # The raw multipliers on this face are tiny (cond(J_H) ~ 1e5), the normalised ones are not.
    verdict = kkt.certify(prob.J_H, prob.b, prob.lb, prob.ub, wrong_u)
    assert not verdict.certified and verdict.dual_violation > 1e3
    backend = _Fixed(wrong_u, prob.J_H, prob.b)
    raw = ftqp.solve(J, qd, [3], lim, solver=backend, fast_path=False, polish=False, strict=True)
    assert raw.status == "uncertified" and raw.status is ftqp.Status.UNCERTIFIED
    for strict in (False, True):  # polishing repairs it from the backend's face, within its steps
        res = ftqp.solve(J, qd, [3], lim, solver=backend, fast_path=False, strict=strict)
        assert res.status == "optimal" and res.stages[0].steps >= 1
        np.testing.assert_allclose(res.u, cf.u, rtol=0, atol=1e-12)
        assert res.jump_norm <= 1e-14


def test_a_failing_backend_falls_back_to_ftqps_active_set():
    for J, qd, locked, lim in ACTIVE:
        ref = ftqp.solve(J, qd, locked, lim, solver="daqp", fast_path=False)
        res = ftqp.solve(J, qd, locked, lim, solver=_Failing(), fast_path=False)
        assert res.status == "optimal" and res.answered_by == "ftqp" and res.fallback
        assert [a.by for a in res.attempts] == ["failing", "ftqp"]
        assert res.attempts[0].outcome == "failed on stage 1: numerical trouble"
        assert res.attempts[1].outcome == "certified"
        scale = 1.0 + np.abs(ref.u).max()
        np.testing.assert_allclose(res.u, ref.u, rtol=0, atol=1e-9 * scale)
        with pytest.raises(SolverError, match="failing failed on stage 1"):
            ftqp.solve(J, qd, locked, lim, solver=_Failing(), fast_path=False, strict=True)


def test_active_set_from_cold_start_equals_brute_force():
    for J, qd, locked, lim in ACTIVE:
        prob = ftqp.build(J, qd, locked, lim)
        u_bf = brute_force_lexicographic(prob.J_H, prob.b, prob.lb, prob.ub)
        x0, act0 = activeset.cold_start(prob.J_H, prob.b, prob.lb, prob.ub)
        point = activeset.solve(prob.J_H, prob.b, prob.lb, prob.ub, act0, x0)
        assert point is not None
        scale = 1.0 + np.abs(u_bf).max()
        np.testing.assert_allclose(point.u, u_bf, rtol=0, atol=1e-8 * scale)
        # Stage 1's value also agrees with scipy's BVLS, an independent method.
        bv = lsq_linear(prob.J_H, prob.b, bounds=(prob.lb, prob.ub), method="bvls", tol=1e-14)
        jump_bv = np.linalg.norm(prob.J_H @ np.clip(bv.x, prob.lb, prob.ub) - prob.b)
        assert np.linalg.norm(point.w) <= jump_bv + 1e-9 * (1 + np.linalg.norm(prob.b))


def test_certified_answers_meet_both_stages_kkt_conditions():
    for J, qd, locked, lim in ACTIVE:
        res = ftqp.solve(J, qd, locked, lim, fast_path=False)
        assert res.certified
        for stage in res.stages:
            scale = 1.0 + np.abs(stage.x).max()
            assert stage.primal_residual <= 1e-9 * scale
            assert stage.dual_residual <= 1e-8 * scale * (1.0 + np.abs(res.problem.J_H).max()) ** 2


@pytest.mark.parametrize("exponent", [-40, -20, -7, 0, 9, 30])
def test_power_of_two_scaling_gives_the_same_answer_bit_for_bit(exponent):
    """The QP is homogeneous, and ftqp solves it in normalised units: scaling by 2^k changes no bit."""
    a = 2.0**exponent
    for J, qd, locked, lim in ACTIVE[:15]:
        base = ftqp.solve(J, qd, locked, lim, fast_path=False)
        # qd and every velocity limit scale by a; the position limits through q_min/q_max would not.
        scaled_lim = ftqp.Limits(qd_min=lim.qd_min * a, qd_max=lim.qd_max * a, dqd_max=lim.dqd_max * a)
        base_lim = ftqp.solve(J, qd, locked, ftqp.Limits(qd_min=lim.qd_min, qd_max=lim.qd_max,
                                                          dqd_max=lim.dqd_max), fast_path=False)
        res = ftqp.solve(J * 2.0**-exponent, qd * a, locked, scaled_lim, fast_path=False)
        assert res.status == base.status == "optimal"
        np.testing.assert_array_equal(res.u / a, base_lim.u)


def test_huge_and_tiny_jacobians_give_the_unit_answer():
    J, qd, locked, lim = ACTIVE[0]
    base = ftqp.solve(J, qd, locked, lim)
    for S in (1e-150, 1e155, 1e200):
        res = ftqp.solve(J * S, qd, locked, lim)
        assert res.status == "optimal" and np.isfinite(res.jump_norm)
        np.testing.assert_allclose(res.u, base.u, rtol=0, atol=1e-12 * (1 + np.abs(base.u).max()))
        np.testing.assert_allclose(res.jump_norm / S, base.jump_norm, rtol=1e-12, atol=1e-300)
        cf = ftqp.closed_form(J * S, qd, locked)
        assert np.isfinite(cf.jump_norm)
        np.testing.assert_allclose(cf.jump_norm, np.linalg.norm(cf.jump / S) * S, rtol=1e-12)


def test_wide_finite_bounds_are_handled():
    J, qd, locked, _ = ACTIVE[1]
    cf = ftqp.closed_form(J, qd, locked)
    wide = ftqp.Limits(dqd_max=np.full(J.shape[1], 1e25))
    for solver in ftqp.solvers():
        res = ftqp.solve(J, qd, locked, wide, solver=solver, fast_path=False)
        assert res.status == "optimal", (solver, res.attempts)
        np.testing.assert_allclose(res.u, cf.u, rtol=0, atol=1e-9 * (1 + np.abs(cf.u).max()))


def test_complex_inputs_and_bad_rtol_are_typed_errors():
    J, qd, locked, lim = ACTIVE[0]
    with pytest.raises(InputError, match="real"):
        ftqp.solve(J + 0j, qd, locked, lim)
    with pytest.raises(InputError, match="real"):
        ftqp.closed_form(J, qd + 1j, locked)
    for rtol in (float("nan"), -1e-3, 1.0, 5.0, "x"):
        with pytest.raises(InputError, match="rtol"):
            ftqp.closed_form(J, qd, locked, rtol=rtol)
        with pytest.raises(InputError, match="rtol"):
            ftqp.closed_form_batch(J[None], qd[None], np.eye(1, J.shape[1], dtype=bool), rtol=rtol)


@pytest.mark.parametrize("seed", [100069, 100291, 101918, 102404])
def test_a_release_that_its_bound_stops_at_once_does_not_cycle(seed):
    """Faces whose released joint is dependent up to rounding (rank-deficient or near-singular J_H): releasing it
    steps nowhere. ftqp's active-set method used to release and re-hold it until its step limit; now it
    certifies, and the answer is the independent reference's (tests/reference.py)."""
    from .campaign import evaluate
    from .cases import make_case

    case = make_case(seed)
    prob = ftqp.build(case.J, case.qd, case.locked, ftqp.Limits(**case.limits))
    x0, act0 = activeset.cold_start(prob.J_H, prob.b, prob.lb, prob.ub)
    assert activeset.solve(prob.J_H, prob.b, prob.lb, prob.ub, act0, x0) is not None
    verdict = evaluate(case, solver=_Failing())  # the fallback alone
    assert verdict.optimal and not verdict.bad, verdict.describe()


@pytest.mark.parametrize("small", [True, False])
def test_certify_accepts_the_optimum_with_a_pinned_joint(monkeypatch, small):
    """A joint with ``lb == ub`` is held at its bound, not left free: ``kkt.certify`` accepts the brute-force
    optimum of every problem with one pinned joint (it refused all 300 when the two near-bound marks cancelled),
    on the Python-float branch of ``guess_active`` and on its numpy branch, and still refuses a moved point."""
    if not small:
        monkeypatch.setattr(activeset, "SMALL", 0)
    rng = np.random.default_rng(3)
    for _ in range(300):
        m, h = int(rng.integers(1, 4)), int(rng.integers(2, 7))
        A, b = rng.standard_normal((m, h)), 3.0 * rng.standard_normal(m)
        lb, ub = -rng.uniform(0.1, 1.0, h), rng.uniform(0.1, 1.0, h)
        j = int(rng.integers(h))
        lb[j] = ub[j] = rng.uniform(-0.5, 0.5)
        u = brute_force_lexicographic(A, b, lb, ub)
        assert kkt.certify(A, b, lb, ub, u).certified
        act = activeset.guess_active(u, lb, ub)
        assert act[j] != 0
        free = np.flatnonzero((u - lb > 1e-3) & (ub - u > 1e-3))
        if free.size:
            moved = u.copy()
            moved[free[0]] += 1e-4
            assert not kkt.certify(A, b, lb, ub, moved).certified

"""ftqp/qp/solve.py: each path of ``ftqp.solve`` and what it reports (docs/testing.md, "Mutation testing").

References: the brute force over the faces of the box and scipy's BVLS (tests/reference.py), numpy's least
squares for the closed form with no limit active, scipy's ``lsq_linear`` for the weighted QP, and what a
scripted backend (tests/scripted.py) was asked and answered. The paths: the fast path, the backend's
hierarchical call, stage 1 then the certificate, stage 2 on the backend, the weighted QP, the fallback.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import ftqp
from ftqp.backends import registry
from ftqp.backends.base import make_solution
from ftqp.errors import InputError, ShapeError, SolverError, UnknownNameError
from ftqp.qp import activeset
from ftqp.qp.records import HIERARCHICAL, SETTLED
from ftqp.qp.result import Attempt
from ftqp.qp.scaling import Scaling

from .reference import brute_force, reference
from .scripted import Scripted, answering, daqp, failing, nudged

JAC, VEL = 2.0**-9, 2.0**6
OPTIMAL, UNCERTIFIED = ftqp.Status.OPTIMAL, ftqp.Status.UNCERTIFIED


def _fault(seed: int, m: int = 3, n: int = 6, locked=(1,), d: float = 0.3):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((m, n)) * JAC
    qd = rng.uniform(-1.0, 1.0, n) * VEL
    return J, qd, list(locked), ftqp.Limits(dqd_max=d * VEL)


def _split(J, qd, locked):
    H = [k for k in range(J.shape[1]) if k not in locked]
    return H, J[:, H], J[:, locked] @ qd[locked]


def _optimum(J, qd, locked, lim):
    prob = ftqp.build(J, qd, locked, lim)
    ref = brute_force if prob.J_H.shape[1] <= 7 else reference
    return ref(prob.J_H, prob.b, prob.lb, prob.ub).u


def _weighted_fault(seed: int):
    """A fault, a large ``lam`` (a wrong unit of it moves the answer) and a box that the ridge solution leaves."""
    J, qd, locked, _ = _fault(seed)
    H, J_H, b = _split(J, qd, locked)
    lam = 0.3 * np.linalg.norm(J_H, 2) ** 2
    ridge = np.linalg.solve(J_H.T @ J_H + lam * np.eye(len(H)), J_H.T @ b)
    d = 0.5 * float(np.abs(ridge).max())
    return J, qd, locked, ftqp.Limits(dqd_max=d), H, J_H, b, lam, d


def _weighted_optimum(J_H, b, lb, ub, lam):
    """``min ||J_H u - b||^2 + lam ||u||^2`` in the box (docs/qp.md's weighted QP), by scipy's BVLS."""
    h = J_H.shape[1]
    A = np.vstack([J_H, np.sqrt(lam) * np.eye(h)])
    return lsq_linear(A, np.concatenate([b, np.zeros(h)]), bounds=(lb, ub), method="bvls", tol=1e-15).x


def _many_steps(seed: int = 0):
    """30 healthy joints, most at a bound at the optimum: from the free face, more than POLISH_STEPS steps."""
    J, qd, locked, _ = _fault(seed, m=3, n=31, locked=(0,))
    return J, qd, locked, ftqp.Limits(dqd_max=0.02 * VEL)


def _zeros(problem):
    return np.zeros(problem.q.shape[0])


def _close(a, b, scale=VEL):
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * scale)


# ---------------------------------------------------------------- the fast path


def test_fast_path_is_numpys_least_squares_with_the_box_inclusive():
    J, qd, locked, _ = _fault(0, m=2, n=6, locked=(1,))
    J[:, 4] = 0.0  # healthy joints that the closed form leaves at exactly 0: at a bound of 0 they stay within it
    J[:, 5] = 0.0
    H, J_H, b = _split(J, qd, locked)
    u_cf = np.linalg.lstsq(J_H, b, rcond=None)[0]
    qd_min = np.full(6, -10 * VEL)
    qd_max = np.full(6, 10 * VEL)
    qd_min[4], qd_max[5] = qd[4], qd[5]
    backend = Scripted()
    res = ftqp.solve(J, qd, locked, ftqp.Limits(qd_min=qd_min, qd_max=qd_max), solver=backend)
    assert res.fast_path and res.answered_by == "closed form" and res.status is OPTIMAL
    assert res.stages == () and res.attempts == () and backend.calls == []
    _close(res.u[H], u_cf)
    assert res.u[4] == 0.0 and res.u[5] == 0.0
    assert res.active == [None, None, None, None, "lower", "upper"]
    # fast_path=False asks the backend for the same answer.
    slow = ftqp.solve(J, qd, locked, ftqp.Limits(qd_min=qd_min, qd_max=qd_max), solver=backend, fast_path=False)
    assert not slow.fast_path and slow.answered_by == "scripted" and len(backend.calls) == 1
    _close(slow.u[H], u_cf)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_fast_path_declines_when_one_bound_binds(side):
    J, qd, locked, _ = _fault(1)
    H, J_H, b = _split(J, qd, locked)
    u_cf = np.linalg.lstsq(J_H, b, rcond=None)[0]
    k = int(np.argmin(u_cf)) if side == "lower" else int(np.argmax(u_cf))
    lo, hi = np.full(6, -np.inf), np.full(6, np.inf)
    if side == "lower":
        lo[H[k]] = qd[H[k]] + 0.5 * u_cf[k] if u_cf[k] < 0 else qd[H[k]] + 2 * u_cf[k]
    else:
        hi[H[k]] = qd[H[k]] + 0.5 * u_cf[k] if u_cf[k] > 0 else qd[H[k]] + 2 * u_cf[k]
    lim = ftqp.Limits(qd_min=lo, qd_max=hi)
    res = ftqp.solve(J, qd, locked, lim)
    assert not res.fast_path and res.answered_by == "daqp" and res.status is OPTIMAL
    _close(res.u, _optimum_full(J, qd, locked, lim))
    assert res.active[H[k]] == side


def _optimum_full(J, qd, locked, lim):
    H, _, _ = _split(J, qd, locked)
    u = np.zeros(J.shape[1])
    u[H] = _optimum(J, qd, locked, lim)
    return u


# ---------------------------------------------------------------- the backend's hierarchical call


def _daqp_lexicographic(J_H, b, lb, ub):
    return registry.get("daqp").solve_lexicographic(J_H, b, lb, ub)


def test_a_hierarchical_call_answers_both_stages():
    J, qd, locked, lim = _fault(2)
    calls = []

    def slow(J_H, b, lb, ub):
        calls.append(time.perf_counter())
        time.sleep(0.02)
        return make_solution(None, _daqp_lexicographic(J_H, b, lb, ub).x, True, "both stages", 9)

    backend = Scripted(lexicographic=slow)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, verbose=True, time_limit=3)
    assert backend.calls == [] and len(calls) == 1
    call = backend.lexicographic_calls[0]
    assert call["verbose"] is True and call["time_limit"] == 3.0 and isinstance(call["time_limit"], float)
    _close(res.u, _optimum_full(J, qd, locked, lim))
    s1, s2 = res.stages
    assert s1.solver_called and s1.status == "both stages" and s1.iterations == 9 and s1.polished
    assert 0.02 <= s1.solve_time < res.solve_time
    assert s2.status == HIERARCHICAL and not s2.solver_called
    assert res.attempts == (Attempt("scripted", "certified"),) and res.answered_by == "scripted"
    # Without polishing, no hierarchical call: stage 1 and stage 2 on the backend.
    unpolished = ftqp.solve(J, qd, locked, lim, solver=backend, polish=False)
    assert len(backend.lexicographic_calls) == 1 and len(backend.calls) == 2
    _close(unpolished.u, res.u)


@pytest.mark.parametrize(("answer", "status"), [
    (lambda J_H, b, lb, ub: make_solution(None, None, False, "cycling"), "cycling"),
    (lambda J_H, b, lb, ub: make_solution(None, None, True, "solved"), "solved"),
    (lambda J_H, b, lb, ub: make_solution(None, np.full(J_H.shape[1] + J_H.shape[0], np.inf), True, "big"), "big"),
])
def test_a_failed_hierarchical_call_goes_on_to_stage_1(answer, status):
    J, qd, locked, lim = _fault(3)
    backend = Scripted(lexicographic=answer)
    res = ftqp.solve(J, qd, locked, lim, solver=backend)
    assert res.attempts == (Attempt("scripted", f"failed on both stages in one call: {status}"),
                            Attempt("scripted", "certified"))
    assert len(backend.calls) == 1 and res.answered_by == "scripted" and res.status is OPTIMAL
    _close(res.u, _optimum_full(J, qd, locked, lim))
    assert res.stages[1].status == SETTLED


def test_an_uncertified_hierarchical_answer_goes_on_to_stage_1():
    J, qd, locked, lim = _many_steps()
    backend = Scripted(lexicographic=lambda J_H, b, lb, ub: make_solution(None, np.zeros(sum(J_H.shape)), True, "ok"))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, strict=True)  # strict: too few steps from 0
    assert res.attempts == (Attempt("scripted", "not certified (both stages in one call)"),
                            Attempt("scripted", "certified"))
    assert len(backend.calls) == 1 and res.status is OPTIMAL
    _close(res.u, _optimum_full(J, qd, locked, lim))


# ---------------------------------------------------------------- stage 1, polishing and the step budget


def test_polishing_takes_as_many_steps_as_it_needs_unless_strict():
    J, qd, locked, lim = _many_steps()
    u_ref = _optimum_full(J, qd, locked, lim)
    backend = Scripted(answering(_zeros))
    res = ftqp.solve(J, qd, locked, lim, solver=backend)
    assert res.answered_by == "scripted" and res.stages[0].steps > activeset.POLISH_STEPS
    _close(res.u, u_ref)
    # Strict: at most POLISH_STEPS from the zero answer, then stage 2 (zero again) cannot be certified either.
    strict = ftqp.solve(J, qd, locked, lim, solver=backend, strict=True)
    assert strict.status is UNCERTIFIED and strict.answered_by == "scripted"
    assert strict.attempts == (Attempt("scripted", "not certified"),)
    np.testing.assert_array_equal(strict.u, np.zeros(31))
    assert [s.solver_called for s in strict.stages] == [True, True]
    assert strict.active == [None] * 31


def test_under_strict_the_backends_multipliers_guess_the_face():
    J, qd, locked, lim = _many_steps()
    u_ref = _optimum_full(J, qd, locked, lim)

    def zero_with_multipliers(problem):  # no point, but DAQP's bound multipliers
        return make_solution(problem, _zeros(problem), True, "solved", 3, z_box=daqp(problem).z_box)

    backend = Scripted(zero_with_multipliers)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, strict=True)
    assert res.status is OPTIMAL and res.answered_by == "scripted" and len(backend.calls) == 1
    assert res.stages[0].steps <= activeset.POLISH_STEPS
    _close(res.u, u_ref)


def test_under_strict_stage_2_is_polished_from_the_backends_multipliers():
    """Stage 1 answers 0 (too far for strict's steps); stage 2 answers 0 with the optimum's bound multipliers."""
    J, qd, locked, lim = _many_steps()

    def zero_with_multipliers(problem):
        z = daqp(backend.calls[0]["problem"]).z_box[: problem.q.shape[0]]  # DAQP's, of stage 1's problem
        return make_solution(problem, _zeros(problem), True, "stage two", 4, z_box=z)

    backend = Scripted(answering(_zeros), zero_with_multipliers)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, strict=True)
    assert res.status is OPTIMAL and res.answered_by == "scripted" and len(backend.calls) == 2
    assert res.attempts == (Attempt("scripted", "certified"),)
    s1, s2 = res.stages
    assert not s1.polished and s2.polished and s2.solver_called and s2.status == "stage two"
    assert s2.steps <= activeset.POLISH_STEPS and s2.z_box is not None
    u_ref = _optimum_full(J, qd, locked, lim)
    _close(res.u, u_ref)
    d = 0.02 * VEL
    assert res.active == [None if k in locked else ("upper" if u >= d * (1 - 1e-9) else
                          ("lower" if u <= -d * (1 - 1e-9) else None)) for k, u in enumerate(u_ref)]


def test_under_strict_the_weighted_qp_is_polished_from_the_backends_multipliers():
    J, qd, locked, lim = _many_steps()
    H, J_H, b = _split(J, qd, locked)
    lam = 1e-3 * np.linalg.norm(J_H, 2) ** 2
    prob = ftqp.build(J, qd, locked, lim, method="weighted", lam=lam)
    ref = _weighted_optimum(J_H, b, prob.lb, prob.ub, lam)

    def zero_with_multipliers(problem):
        return make_solution(problem, _zeros(problem), True, "solved", 3, z_box=daqp(problem).z_box)

    res = ftqp.solve(J, qd, locked, lim, solver=Scripted(zero_with_multipliers), method="weighted", lam=lam,
                     strict=True)
    assert res.status is OPTIMAL and res.answered_by == "scripted" and res.stages[0].polished
    _close(res.u[H], ref)
    cold = ftqp.solve(J, qd, locked, lim, solver=Scripted(answering(_zeros)), method="weighted", lam=lam,
                      strict=True)  # no multipliers: too far from 0 for strict's steps
    assert cold.status is UNCERTIFIED and cold.answered_by == "scripted"


def test_stage_1_gets_the_warm_start_and_the_documented_problem():
    J, qd, locked, _ = _fault(4)
    big = 2.0**20  # velocities far from 1, so that the velocity scale is not 1
    qd *= big
    lim = ftqp.Limits(dqd_max=0.3 * VEL * big)
    H, J_H, b = _split(J, qd, locked)
    h, m = len(H), 3
    u_ref = _optimum_full(J, qd, locked, lim)
    for warm in (True, False):
        backend = Scripted(warm_start=warm)
        res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, initvals=u_ref + 0.01 * VEL * big)
        _close(res.u, u_ref, VEL * big)
        assert res.stages[0].solver_called and 0.0 < res.stages[0].solve_time < res.solve_time
        p, x0 = backend.calls[0]["problem"], backend.calls[0]["initvals"]
        s = Scaling.of(J_H, b, res.problem.lb, res.problem.ub)
        assert s.velocity != 1.0
        np.testing.assert_allclose(p.A, np.hstack([J_H / s.jacobian, -np.eye(m)]), rtol=1e-15, atol=0)
        np.testing.assert_allclose(p.b, b / (s.jacobian * s.velocity), rtol=1e-15, atol=0)
        np.testing.assert_array_equal(p.lb, np.concatenate([res.problem.lb / s.velocity, np.full(m, -np.inf)]))
        if not warm:
            assert x0 is None
            continue
        np.testing.assert_allclose(x0[:h] * s.velocity, u_ref[H] + 0.01 * VEL * big, rtol=1e-14, atol=0)
        np.testing.assert_allclose(x0[h:], p.A[:, :h] @ x0[:h] - p.b, rtol=0, atol=1e-14)
    assert backend.calls[0]["verbose"] is False and backend.calls[0]["time_limit"] is None


@pytest.mark.parametrize("solver", ["scripted", "failing"])
def test_a_fault_that_loses_nothing_but_whose_limits_push(solver):
    """``b = 0`` (the scale comes from the bounds): a joint below its velocity floor must be pushed up."""
    J, qd, locked, _ = _fault(16)
    qd[locked] = 0.0
    qd_min = np.full(6, -10 * VEL)
    qd_min[3] = qd[3] + 0.5 * VEL  # joint 4 must speed up by 0.5 VEL
    lim = ftqp.Limits(qd_min=qd_min, qd_max=np.full(6, 10 * VEL))
    backend = Scripted() if solver == "scripted" else Scripted(failing())
    res = ftqp.solve(J, qd, locked, lim, solver=backend)
    assert res.status is OPTIMAL and not res.fast_path
    _close(res.u, _optimum_full(J, qd, locked, lim))
    assert res.u[3] == pytest.approx(0.5 * VEL) and res.active[3] == "lower"


def test_a_bad_warm_start_is_a_shape_error_for_every_backend():
    J, qd, locked, lim = _fault(5)
    for bad, shape in [(np.zeros(5), "(5,)"), (np.zeros(6, complex), "(6,)"), (np.full(6, np.nan), "(6,)"),
                       (np.zeros((6, 1)), "(6, 1)")]:
        for backend in (Scripted(warm_start=True), Scripted(warm_start=False)):
            with pytest.raises(ShapeError) as info:
                ftqp.solve(J, qd, locked, lim, solver=backend, initvals=bad)
            assert str(info.value) == f"initvals must be a finite real vector of length 6, got shape {shape}"
    res = ftqp.solve(J, qd, locked, lim, solver=Scripted(), fast_path=False, initvals=[0, 1, 2, 3, 4, 5])
    assert res.status is OPTIMAL


def test_an_unconvertible_warm_start_is_named_by_its_value():
    J, qd, locked, lim = _fault(5)
    for bad, shown in [([[1, 2], [3]], "[[1, 2], [3]]"), (["a"] * 6, "['a', 'a', 'a', 'a', 'a', 'a']")]:
        with pytest.raises(ShapeError) as info:
            ftqp.solve(J, qd, locked, lim, solver=Scripted(), initvals=bad)
        assert str(info.value) == f"initvals must be a finite real vector of length 6, got {shown}"


# ---------------------------------------------------------------- stage 2 on the backend


def test_unpolished_stages_get_the_certificates_verdict():
    J, qd, locked, lim = _fault(6)
    H, _J_H, _b = _split(J, qd, locked)
    u_ref = _optimum_full(J, qd, locked, lim)
    backend = Scripted(warm_start=True)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, polish=False)
    assert res.status is OPTIMAL and res.attempts == (Attempt("scripted", "certified"),)
    assert [s.name for s in res.stages] == ["stage1", "stage2"]
    assert res.answered_by == "scripted" and not res.polished
    _close(res.u, u_ref)
    d = 0.3 * VEL
    assert res.active == [None if k in locked else ("upper" if u >= d * (1 - 1e-9) else
                          ("lower" if u <= -d * (1 - 1e-9) else None)) for k, u in enumerate(u_ref)]
    # Stage 2 got stage 1's answer clipped into the box, as warm start and right-hand side.
    h = len(H)
    p1, p2 = backend.calls[0]["problem"], backend.calls[1]["problem"]
    u1 = np.clip(daqp(p1).x[:h], p1.lb[:h], p1.ub[:h])
    np.testing.assert_array_equal(backend.calls[1]["initvals"], u1)
    np.testing.assert_allclose(p2.b, p2.A @ u1, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(p2.lb, p1.lb[:h])
    cold = Scripted(warm_start=False)
    ftqp.solve(J, qd, locked, lim, solver=cold, polish=False)
    assert cold.calls[1]["initvals"] is None


def test_an_uncertified_stage_2_falls_back_or_is_returned_under_strict():
    J, qd, locked, lim = _fault(7)
    u_ref = _optimum_full(J, qd, locked, lim)
    H = [k for k in range(6) if k not in locked]
    dx = np.zeros(5)
    k = int(np.argmin(np.abs(u_ref[H])))  # a free joint, moved off the optimum inside the box
    dx[k] = 0.05
    backend = Scripted(daqp, nudged(dx))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, polish=False)
    assert res.attempts == (Attempt("scripted", "not certified"), Attempt("ftqp", "certified"))
    assert res.answered_by == "ftqp" and res.status is OPTIMAL
    _close(res.u, u_ref)
    strict = ftqp.solve(J, qd, locked, lim, solver=backend, polish=False, strict=True)
    assert strict.attempts == (Attempt("scripted", "not certified"),) and strict.status is UNCERTIFIED
    assert strict.answered_by == "scripted"
    _close(strict.u[H], strict.stages[1].x)
    assert abs(strict.u[H][k] - u_ref[H][k]) > 0.01 * VEL


def test_a_failed_stage_2_falls_back_or_raises_under_strict():
    J, qd, locked, lim = _fault(8)
    backend = Scripted(daqp, failing("stage two broke"))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, polish=False)
    assert res.attempts == (Attempt("scripted", "failed on stage 2: stage two broke"), Attempt("ftqp", "certified"))
    assert res.answered_by == "ftqp" and [s.name for s in res.stages] == ["stage1", "stage2"]
    _close(res.u, _optimum_full(J, qd, locked, lim))
    s2 = res.stages[1]  # the fallback's stage 2: its certified point, no solver call
    assert s2.solve_time == 0.0 and not s2.solver_called and s2.polished
    np.testing.assert_array_equal(s2.x, res.u_healthy)
    np.testing.assert_allclose(s2.problem.b, res.problem.J_H @ s2.x, rtol=1e-12, atol=1e-15)
    with pytest.raises(SolverError, match=r"^scripted failed on stage 2: stage two broke$"):
        ftqp.solve(J, qd, locked, lim, solver=Scripted(daqp, failing("stage two broke")), fast_path=False,
                   polish=False, strict=True)


# ---------------------------------------------------------------- the fallback


def test_the_fallback_that_cannot_certify_says_so(monkeypatch):
    J, qd, locked, lim = _fault(9)
    H, J_H, b = _split(J, qd, locked)
    monkeypatch.setattr(activeset, "solve", lambda *args, **kwargs: None)
    res = ftqp.solve(J, qd, locked, lim, solver=Scripted(failing()), fast_path=False)
    d = 0.3 * VEL
    u_cf = np.linalg.lstsq(J_H, b, rcond=None)[0]
    _close(res.u[H], np.clip(u_cf, -d, d))  # the clipped closed form
    assert res.status is UNCERTIFIED and res.answered_by == "ftqp" and res.stages == ()
    assert res.attempts == (Attempt("scripted", "failed on stage 1: numerical trouble"),
                            Attempt("ftqp", f"not certified after {4 * 5 + 20} steps"))
    expect = [None if k in locked else ("upper" if u > d else ("lower" if u < -d else None))
              for k, u in zip(range(6), np.insert(u_cf, locked[0], 0.0), strict=True)]
    assert res.active == expect and {"lower", "upper"} & set(expect)


def test_the_weighted_fallback_that_cannot_certify_clips_the_weighted_closed_form(monkeypatch):
    J, qd, locked, lim = _fault(10)
    H, J_H, b = _split(J, qd, locked)
    lam = 0.5 * np.linalg.norm(J_H, 2) ** 2
    monkeypatch.setattr(activeset, "solve", lambda *args, **kwargs: None)
    res = ftqp.solve(J, qd, locked, lim, solver=Scripted(failing()), method="weighted", lam=lam)
    ridge = np.linalg.solve(J_H.T @ J_H + lam * np.eye(5), J_H.T @ b)
    d = 0.3 * VEL
    _close(res.u[H], np.clip(ridge, -d, d))
    assert res.status is UNCERTIFIED and res.method == "weighted"
    assert res.attempts[0] == Attempt("scripted", "failed on the weighted QP: numerical trouble")


# ---------------------------------------------------------------- the weighted QP


@pytest.mark.parametrize("solver", ["daqp", "failing"])
def test_the_weighted_qp_is_scipys_bounded_least_squares(solver):
    J, qd, locked, lim, H, J_H, b, lam, d = _weighted_fault(11)
    ref = _weighted_optimum(J_H, b, np.full(5, -d), np.full(5, d), lam)
    backend = Scripted(failing()) if solver == "failing" else Scripted(warm_start=True)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, method="weighted", lam=lam, initvals=np.zeros(6))
    _close(res.u[H], ref)
    assert res.status is OPTIMAL and res.method == "weighted" and [s.name for s in res.stages] == ["weighted"]
    assert res.answered_by == ("ftqp" if solver == "failing" else "scripted")
    assert res.attempts[-1] == Attempt("ftqp" if solver == "failing" else "scripted", "certified")
    s1 = res.stages[0]
    assert s1.solver_called == (solver == "daqp") and s1.found == (solver == "daqp")
    if solver == "daqp":
        assert s1.status == "optimal" and 0.0 < s1.solve_time < res.solve_time
        _close(s1.x[:5], res.u[H])
    w = J_H @ res.u[H] - b
    act = np.array([{None: 0, "lower": -1, "upper": 1}[res.active[k]] for k in H])
    assert np.any(act != 0) and np.any(act == 0)
    z = -(J_H.T @ w + lam * res.u[H])  # stationarity of the weighted QP
    np.testing.assert_allclose(s1.z_box[act != 0], z[act != 0], rtol=1e-6, atol=1e-12)
    assert np.all(s1.z_box[act == 0] == 0.0) and np.all(s1.z_box * act >= 0)
    if solver == "daqp":
        x0 = backend.calls[0]["initvals"]
        np.testing.assert_array_equal(x0[:5], np.zeros(5))
        p = backend.calls[0]["problem"]
        np.testing.assert_allclose(x0[5:], -p.b, rtol=1e-15, atol=0)


def test_the_weighted_qp_unpolished_falls_back_or_is_returned_under_strict():
    J, qd, locked, lim, H, J_H, b, lam, d = _weighted_fault(12)
    ref = _weighted_optimum(J_H, b, np.full(5, -d), np.full(5, d), lam)
    push = np.zeros(5)
    k = int(np.argmax(np.abs(ref)))
    push[k] = np.sign(ref[k]) * 1.0  # past the bound (normalised units): the answer is clipped
    backend = Scripted(nudged(push))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, method="weighted", lam=lam, polish=False)
    assert res.attempts == (Attempt("scripted", "not certified"), Attempt("ftqp", "certified"))
    _close(res.u[H], ref)
    strict = ftqp.solve(J, qd, locked, lim, solver=backend, method="weighted", lam=lam, polish=False, strict=True)
    assert strict.status is UNCERTIFIED and strict.attempts == (Attempt("scripted", "not certified"),)
    assert strict.answered_by == "scripted" and [s.name for s in strict.stages] == ["weighted"]
    s1 = strict.stages[0]
    assert not s1.polished and s1.solver_called and s1.status == "solved" and s1.iterations == 7
    assert 0.0 < s1.solve_time < strict.solve_time
    np.testing.assert_array_equal(s1.x[:5], strict.u[H])
    u = strict.u[H]
    assert np.all(np.abs(u) <= d) and u[k] == np.sign(ref[k]) * d
    _close(u, ref)  # DAQP's answer, clipped back onto the bound it was pushed past
    assert strict.active[H[k]] == ("upper" if ref[k] > 0 else "lower")


# ---------------------------------------------------------------- options and bad input


def test_solve_passes_every_option_on():
    J, qd, locked, lim = _fault(13)
    backend = Scripted(warm_start=True)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, polish=False, strict=True, verbose=True,
                     initvals=np.ones(6), time_limit="2.5")
    assert [c["verbose"] for c in backend.calls] == [True, True]
    assert [c["time_limit"] for c in backend.calls] == [2.5, 2.5]
    assert backend.calls[0]["initvals"] is not None and not res.polished
    weighted = ftqp.solve(J, qd, locked, lim, solver="daqp", method="weighted", lam=1e-3)
    assert weighted.method == "weighted" and weighted.problem.lam == 1e-3
    prob = ftqp.build(J, qd, locked, lim)
    assert ftqp.solve_problem(prob).answered_by == "daqp"
    with pytest.raises(InputError) as info:
        ftqp.solve_problem(np.eye(2))
    assert str(info.value) == "prob must be a QPProblem (from ftqp.build or QPProblem.load), got ndarray"
    with pytest.raises(UnknownNameError):
        ftqp.solve_problem(prob, solver="no such solver")


@pytest.mark.parametrize(("bad", "message"), [
    ("soon", "time_limit must be a number of seconds, got 'soon'"),
    ([1.0], "time_limit must be a number of seconds, got [1.0]"),
    (0, "time_limit must be positive and finite (s), got 0"),
    (-1.0, "time_limit must be positive and finite (s), got -1.0"),
    (float("inf"), "time_limit must be positive and finite (s), got inf"),
    (float("nan"), "time_limit must be positive and finite (s), got nan"),
])
def test_a_bad_time_limit_is_an_input_error(bad, message):
    J, qd, locked, lim = _fault(14)
    with pytest.raises(InputError) as info:
        ftqp.solve(J, qd, locked, lim, solver=Scripted(), time_limit=bad)
    assert str(info.value) == message


def test_a_small_time_limit_reaches_the_backend():
    J, qd, locked, lim = _fault(15)
    backend = Scripted()
    ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, polish=False, time_limit=1e-300)
    assert [c["time_limit"] for c in backend.calls] == [1e-300, 1e-300]

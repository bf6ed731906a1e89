"""ftqp/qp/records.py: the records of ``ftqp.solve``, field by field (docs/testing.md, "Mutation testing").

References: the fault's own arithmetic (``qd + u``, ``J qd_after - J qd``), the brute force over the faces of the
box (tests/reference.py), the KKT conditions of docs/qp.md written out entry by entry in physical units, and
what a scripted backend (tests/scripted.py) was asked and answered. The problems are scaled by powers of two
far from 1 so that a wrong unit conversion shows.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np
import pytest

import ftqp
from ftqp.errors import SolverError
from ftqp.qp import activeset, records
from ftqp.qp.scaling import Scaling

from .reference import brute_force
from .scripted import Scripted, answering, daqp, failing, nudged

JAC, VEL = 2.0**12, 2.0**-7


def _fault(seed: int, m: int = 3, n: int = 6, locked=(2,), d: float = 0.3, jac: float = JAC, vel: float = VEL):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((m, n)) * jac
    qd = rng.uniform(-1.0, 1.0, n) * vel
    lim = ftqp.Limits(dqd_max=d * vel)
    return J, qd, list(locked), lim


def _split(J, qd, locked):
    H = [k for k in range(J.shape[1]) if k not in locked]
    return H, J[:, H], J[:, locked] @ qd[locked]


def _optimum(J, qd, locked, d=0.3, vel=VEL):
    H, J_H, b = _split(J, qd, locked)
    h = len(H)
    return brute_force(J_H, b, np.full(h, -d * vel), np.full(h, d * vel)).u


# ---------------------------------------------------------------- the result


@pytest.mark.parametrize(("locked", "solver"), [((2,), "daqp"), ((0, 4), "scripted"), ((5,), "failing")])
def test_the_result_is_the_faults_arithmetic(locked, solver):
    J, qd, locked, lim = _fault(1, locked=locked)
    backend = {"daqp": "daqp", "scripted": Scripted(), "failing": Scripted(failing())}[solver]
    prob = ftqp.build(J, qd, locked, lim)
    t0 = time.perf_counter()
    res = ftqp.solve_problem(prob, solver=backend)
    wall = time.perf_counter() - t0
    H, _J_H, _b = _split(J, qd, locked)
    u_ref = _optimum(J, qd, locked)
    np.testing.assert_allclose(res.u[H], u_ref, rtol=0, atol=1e-12 * VEL)
    assert np.all(res.u[locked] == 0.0)
    np.testing.assert_array_equal(res.qd_after[H], qd[H] + res.u[H])
    assert np.all(res.qd_after[locked] == 0.0)
    jump = J @ res.qd_after - J @ qd
    np.testing.assert_allclose(res.jump, jump, rtol=0, atol=1e-12 * JAC * VEL)
    assert res.jump_norm == pytest.approx(np.linalg.norm(jump), rel=1e-12)
    d = 0.3 * VEL
    expect = [None] * J.shape[1]
    for k, u in zip(H, u_ref, strict=True):
        expect[k] = "upper" if u >= d * (1 - 1e-9) else ("lower" if u <= -d * (1 - 1e-9) else None)
    assert res.active == expect and {"lower", "upper"} & set(expect)
    name = backend if isinstance(backend, str) else backend.name
    assert res.solver == name and res.method == "lexicographic" and res.problem is prob
    assert res.status is ftqp.Status.OPTIMAL and not res.fast_path
    assert res.answered_by == (name if solver != "failing" else "ftqp")
    assert res.build_time == prob.build_time
    assert 0.0 < res.solve_time <= wall
    assert isinstance(res.stages, tuple) and isinstance(res.attempts, tuple) and res.polished
    if solver == "scripted":  # solve_problem's defaults: quiet, no time limit, no warm start
        assert [(c["verbose"], c["time_limit"], c["initvals"]) for c in backend.calls] == [(False, None, None)]
    assert [s.name for s in res.stages] == ["stage1", "stage2"]
    assert res.attempts[-1] == ftqp.qp.result.Attempt("ftqp" if solver == "failing" else name, "certified")


def test_solve_problem_takes_the_fast_path_by_default():
    J, qd, locked, _ = _fault(1)
    H, J_H, b = _split(J, qd, locked)
    res = ftqp.solve_problem(ftqp.build(J, qd, locked))
    assert res.fast_path and res.answered_by == "closed form" and res.solver == "daqp"
    np.testing.assert_allclose(res.u[H], np.linalg.lstsq(J_H, b, rcond=None)[0], rtol=0, atol=1e-12 * VEL)


def test_a_stages_solve_time_is_its_backend_call():
    J, qd, locked, lim = _fault(2)
    backend = Scripted(sleep=0.02)
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, polish=False)
    assert len(backend.calls) == 2
    for stage in res.stages:
        assert 0.02 <= stage.solve_time < res.solve_time
    assert res.stages[0].solve_time + res.stages[1].solve_time <= res.solve_time


# ---------------------------------------------------------------- stage 1 in physical units


def _stage1_kkt(res, J_H, b):
    """Stage 1's stationarity in physical units: ``y = w`` and ``z_box = -J_H^T y`` (docs/qp.md), signs at bounds."""
    h = J_H.shape[1]
    s1 = res.stages[0]
    u, w = s1.x[:h], s1.x[h:]
    np.testing.assert_allclose(w, J_H @ u - b, rtol=0, atol=1e-12 * JAC * VEL)
    np.testing.assert_allclose(s1.y, w, rtol=0, atol=0)
    z = -J_H.T @ w
    act = np.array([{None: 0, "lower": -1, "upper": 1}[a] for a in np.asarray(res.active, object)[list(res.healthy)]])
    scale = JAC * JAC * VEL
    np.testing.assert_allclose(s1.z_box[act == 0], 0.0, rtol=0, atol=0)
    np.testing.assert_allclose(s1.z_box[act != 0], z[act != 0], rtol=1e-7, atol=1e-9 * scale)
    assert np.all(s1.z_box * act >= 0.0)
    return s1


@pytest.mark.parametrize("seed", [3, 4])
def test_stage1_of_a_polished_answer_in_physical_units(seed):
    J, qd, locked, lim = _fault(seed)
    H, J_H, b = _split(J, qd, locked)
    dx = np.full(len(H), 0.05)  # the backend's answer is off; polishing repairs it
    backend = Scripted(nudged(dx, "solved", 11))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False)
    s1 = _stage1_kkt(res, J_H, b)
    np.testing.assert_allclose(s1.x[: len(H)], _optimum(J, qd, locked), rtol=0, atol=1e-12 * VEL)
    # x_solver: what the backend answered, in physical units: its u off by dx (normalised), its w unchanged.
    raw = daqp(backend.calls[0]["problem"]).x
    v = Scaling.of(J_H, b, res.problem.lb, res.problem.ub).velocity
    np.testing.assert_allclose(s1.x_solver[: len(H)], (raw[: len(H)] + dx) * v, rtol=1e-9, atol=0)
    w_solver = J_H @ (raw[: len(H)] * v) - b
    np.testing.assert_allclose(s1.x_solver[len(H):], w_solver, rtol=1e-6, atol=1e-12 * JAC * VEL)
    assert s1.name == "stage1" and s1.found and s1.solver_called and s1.polished
    assert s1.status == "solved" and s1.iterations == 11 and s1.steps >= 1
    assert 0.0 <= s1.dual_violation <= 1.0
    p = s1.problem
    np.testing.assert_array_equal(p.A[:, : len(H)], J_H)
    np.testing.assert_array_equal(p.b, b)


def test_stage1_of_the_fallback_has_no_solver_answer():
    J, qd, locked, lim = _fault(5)
    _H, J_H, b = _split(J, qd, locked)
    res = ftqp.solve(J, qd, locked, lim, solver=Scripted(failing("numerical trouble")), fast_path=False)
    s1 = _stage1_kkt(res, J_H, b)
    assert s1.x_solver is None and not s1.found and not s1.solver_called
    assert s1.status == "not called" and s1.iterations is None and s1.solve_time == 0.0
    assert s1.polished and 0.0 <= s1.dual_violation <= 1.0
    assert res.attempts == (ftqp.qp.result.Attempt("scripted", "failed on stage 1: numerical trouble"),
                            ftqp.qp.result.Attempt("ftqp", "certified"))


def test_stage1_unpolished_is_the_backends_answer_clipped():
    J, qd, locked, lim = _fault(6)
    H, J_H, b = _split(J, qd, locked)
    h = len(H)
    d = 0.3 * VEL
    res = ftqp.solve(J, qd, locked, lim, polish=False, strict=True)
    s1 = res.stages[0]
    assert not s1.polished and s1.steps == 0 and s1.dual_violation == 0.0
    assert s1.y is None and s1.z_box is None
    u1 = s1.x[:h]
    assert np.all(np.abs(u1) <= d)
    np.testing.assert_allclose(s1.x[h:], J_H @ u1 - b, rtol=0, atol=1e-12 * JAC * VEL)
    np.testing.assert_allclose(np.clip(s1.x_solver[:h], -d, d), u1, rtol=1e-12, atol=0)


def test_multipliers_beyond_the_float_range_come_without_warnings():
    """A Jacobian of about 1e155: stage 1's bound multipliers scale as ``||J||^2 ||u||``, beyond the float range."""
    J, qd, locked, lim = _fault(7, d=0.05, jac=2.0**515, vel=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = ftqp.solve(J, qd, locked, lim, fast_path=False)
        z = res.stages[0].z_box
    act = np.array([{None: 0, "lower": -1, "upper": 1}[a] for a in np.asarray(res.active, object)[list(res.healthy)]])
    assert np.any(act != 0)
    assert np.all(z[act == 1] == np.inf) and np.all(z[act == -1] == -np.inf)


# ---------------------------------------------------------------- stage 2 in physical units


def _stage2_kkt(res, J_H):
    """Stage 2's stationarity ``u + J_H^T nu + z_box = 0`` in physical units, 0 on free joints.

    (No sign test: a joint that stage 1 holds at its bound may take either sign in stage 2, docs/qp.md.)
    """
    s2 = res.stages[1]
    u = s2.x
    act = np.array([{None: 0, "lower": -1, "upper": 1}[a] for a in np.asarray(res.active, object)[list(res.healthy)]])
    np.testing.assert_allclose(u + J_H.T @ s2.y + s2.z_box, 0.0, rtol=0, atol=1e-9 * VEL)
    np.testing.assert_allclose(s2.z_box[act == 0], 0.0, rtol=0, atol=0)
    assert s2.y.shape == (J_H.shape[0],)
    return s2


def test_stage2_settled_by_the_certificate():
    J, qd, locked, lim = _fault(8)
    H, J_H, _b = _split(J, qd, locked)
    backend = Scripted()
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False)
    assert len(backend.calls) == 1
    s2 = _stage2_kkt(res, J_H)
    np.testing.assert_array_equal(s2.x, res.u[H])
    assert s2.x_solver is None and s2.found and not s2.solver_called
    assert s2.status == records.SETTLED and s2.iterations == 0 and s2.solve_time == 0.0
    assert s2.polished and s2.steps == res.stages[0].steps
    assert s2.dual_violation == res.stages[0].dual_violation
    p = s2.problem
    np.testing.assert_array_equal(p.P.toarray() if hasattr(p.P, "toarray") else p.P, np.eye(len(H)))
    np.testing.assert_array_equal(p.A, J_H)
    np.testing.assert_allclose(p.b, J_H @ s2.x, rtol=1e-12, atol=1e-12 * JAC * VEL)


def test_stage2_of_the_hierarchical_call():
    J, qd, locked, lim = _fault(9)
    H, J_H, b = _split(J, qd, locked)
    res = ftqp.solve(J, qd, locked, lim, fast_path=False)  # DAQP: both stages in one call
    assert res.stages[1].status == records.HIERARCHICAL and res.stages[1].iterations == 0
    _stage2_kkt(res, J_H)
    _stage1_kkt(res, J_H, b)
    np.testing.assert_allclose(res.u[H], _optimum(J, qd, locked), rtol=0, atol=1e-12 * VEL)


def test_stage2_on_the_backend_unpolished_is_clipped():
    J, qd, locked, lim = _fault(10)
    H, J_H, b = _split(J, qd, locked)
    h = len(H)
    d = 0.3 * VEL
    u_ref = _optimum(J, qd, locked)
    k = int(np.argmax(np.abs(u_ref)))
    assert abs(u_ref[k]) == pytest.approx(d)
    push = np.zeros(h)
    push[k] = np.sign(u_ref[k]) * 0.5  # stage 2's answer past its bound, normalised units
    backend = Scripted(daqp, nudged(push, "stage two", 5))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, polish=False, strict=True)
    s2 = res.stages[1]
    v = Scaling.of(J_H, b, res.problem.lb, res.problem.ub).velocity
    raw = daqp(backend.calls[1]["problem"]).x + push
    np.testing.assert_allclose(s2.x_solver, raw * v, rtol=1e-12, atol=0)
    assert abs(s2.x_solver[k]) > d and s2.x[k] == np.sign(u_ref[k]) * d
    np.testing.assert_array_equal(s2.x, np.clip(s2.x_solver, -d, d))
    assert s2.y is None and s2.z_box is None and not s2.polished
    assert s2.found and s2.solver_called and s2.status == "stage two" and s2.iterations == 5
    assert s2.steps == 0 and s2.dual_violation == 0.0
    assert res.stages[0].steps == 0


# ---------------------------------------------------------------- what reaches the backend


def test_far_bounds_reach_the_backend_as_infinite():
    f = records.FAR_BOUND
    run = records.Run(None, Scaling(), np.zeros((1, 5)), np.zeros(1),
                      np.array([-f - 0.5, -f, -1.0, -np.inf, -2 * f]), np.array([f + 0.5, f, 1.0, np.inf, 2 * f]),
                      None, None, True, False, False, None, 0.0)
    lb, ub = run.backend_bounds()
    np.testing.assert_array_equal(lb, [-np.inf, -f, -1.0, -np.inf, -np.inf])
    np.testing.assert_array_equal(ub, [np.inf, f, 1.0, np.inf, np.inf])
    run.lb, run.ub = np.array([-f, 3.0]), np.array([f, 4.0])
    for got, want in zip(run.backend_bounds(), ([-f, 3.0], [f, 4.0]), strict=True):
        np.testing.assert_array_equal(got, want)
    run.lb = run.ub = np.zeros(0)
    assert [a.shape for a in run.backend_bounds()] == [(0,), (0,)]


def test_wide_bounds_are_infinite_for_the_backend_and_still_enforced():
    J, qd, locked, _ = _fault(11)
    H, J_H, b = _split(J, qd, locked)
    u_free = np.linalg.lstsq(J_H, b, rcond=None)[0]
    ub = np.full(6, 1e12)
    ub[H[0]] = qd[H[0]] + 0.5 * u_free[0] if u_free[0] > 0 else 1e12
    lb = np.full(6, -1e12)
    lb[H[0]] = qd[H[0]] + 0.5 * u_free[0] if u_free[0] < 0 else -1e12
    lim = ftqp.Limits(qd_min=lb, qd_max=ub)
    backend = Scripted()
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False)
    p = backend.calls[0]["problem"]
    h = len(H)
    assert np.isinf(p.lb[1:h]).all() and np.isinf(p.ub[1:h]).all()
    assert np.isfinite(p.lb[0]) or np.isfinite(p.ub[0])
    # The reference with the far bounds left out (none of them is near the optimum).
    lo, hi = lb[H] - qd[H], ub[H] - qd[H]
    ref = brute_force(J_H, b, np.where(lo < -1e11, -np.inf, lo), np.where(hi > 1e11, np.inf, hi)).u
    np.testing.assert_allclose(res.u[H], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize(("bad", "status"), [
    (lambda p: np.zeros(p.q.shape[0] - 1), "an answer of shape ({h1},) for {h2} variables"),
    (lambda p: np.full(p.q.shape[0], np.nan), "a non-finite answer (solved)"),
    (None, "solved"),
])
def test_bad_answers_are_failures(bad, status):
    J, qd, locked, lim = _fault(12)
    h2 = 5 + 3
    status = status.format(h1=h2 - 1, h2=h2)
    backend = Scripted(answering(bad if bad is not None else lambda p: None))
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False)
    assert res.attempts[0] == ftqp.qp.result.Attempt("scripted", f"failed on stage 1: {status}")
    assert res.answered_by == "ftqp" and res.status is ftqp.Status.OPTIMAL
    with pytest.raises(SolverError) as info:
        ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False, strict=True)
    err = info.value
    assert str(err).startswith(f"scripted failed on stage 1: {status}")
    assert err.solver == "scripted" and err.status == status
    assert err.problem is backend.calls[-1]["problem"] and err.solution.extras["iterations"] == 7


@pytest.mark.parametrize("solver", ["scripted", "failing", "daqp"])
def test_both_stages_report_the_certificates_steps_and_violation(solver, monkeypatch):
    """The stage records carry the certified point's ``steps`` and ``dual_violation`` (marked here: 7 and 0.25)."""
    real = activeset.solve

    def marked(*args, **kwargs):
        point = real(*args, **kwargs)
        return None if point is None else dataclasses.replace(point, steps=7, dual_violation=0.25)

    monkeypatch.setattr(activeset, "solve", marked)
    J, qd, locked, lim = _fault(13)
    backend = {"daqp": "daqp", "scripted": Scripted(), "failing": Scripted(failing())}[solver]
    res = ftqp.solve(J, qd, locked, lim, solver=backend, fast_path=False)
    assert [s.steps for s in res.stages] == [7, 7]
    assert [s.dual_violation for s in res.stages] == [0.25, 0.25]

"""The task plan over the horizon (StepState.preview): what the loop hands, and the mpc controller tracking it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import ftqp
from ftqp.controllers import Controller, MPCController, MPCWeights, Preview
from ftqp.controllers.base import StepState
from ftqp.errors import InputError
from ftqp.simulation import Lock, scenarios, simulate


class _Recorder(Controller):
    """Compensates (Eq. 56) and keeps every step's time and preview."""

    name = "recorder"

    def __init__(self, steps: int):
        self.preview_steps = steps

    def reset(self):
        self.seen = []

    def command(self, step):
        self.seen.append((step.t, step.preview))
        return ftqp.controllers.map_fault(step.J, step.qd_nom, step.fault.locked)


def _line(sc, t):
    """The panda-limits straight line at times t, from its definition (quintic time law, held after its end)."""
    traj = sc.trajectory
    tau = np.clip(np.asarray(t) / traj.duration, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = 30 * tau**2 * (1 - tau) ** 2 / traj.duration
    return traj.p0 + s[:, None] * (traj.p1 - traj.p0), sd[:, None] * (traj.p1 - traj.p0)


def test_the_preview_is_the_plan_at_the_present_step_and_the_next_n():
    sc = scenarios.panda_limits(dt=0.01)
    N = 7
    ctrl = _Recorder(N)
    res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt)
    k_fault = round(sc.faults[0].time / sc.dt)
    assert len(ctrl.seen) == res.t.size - k_fault  # called from the fault's step to the last
    for i, (t, plan) in enumerate(ctrl.seen):
        k = k_fault + i
        assert t == res.t[k] and plan.steps == N
        times = (k + np.arange(N + 1)) * sc.dt
        np.testing.assert_allclose(plan.t, times, rtol=0, atol=1e-12)
        x, xd = _line(sc, times)
        np.testing.assert_allclose(plan.position, x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(plan.velocity, xd, rtol=0, atol=1e-12)
        # Row 0 is the plan the nominal controller tracks at this very step.
        np.testing.assert_allclose(plan.velocity[0], res.xd_ref[k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(plan.position[0], res.x_ref[k], rtol=0, atol=1e-15)
        assert not plan.position.flags.writeable
    # Past the run's end the plan holds still at its goal.
    last = ctrl.seen[-1][1]
    np.testing.assert_allclose(last.position[1:], np.tile(sc.trajectory.p1, (N, 1)), atol=1e-12)
    np.testing.assert_array_equal(last.velocity[1:], 0.0)


def test_a_joint_space_plan_is_previewed_by_its_forward_kinematics():
    sc = scenarios.paper(dt=0.5)
    ctrl = _Recorder(3)
    simulate(sc.arm, sc.trajectory, sc.q0, [Lock(2, 50.0)], controller=ctrl, dt=sc.dt, nominal="joint")
    t, plan = ctrl.seen[10]
    q, qd = sc.trajectory.joint_reference(t + sc.dt * np.arange(4))
    np.testing.assert_allclose(plan.position, sc.arm.position(q), atol=1e-12)
    np.testing.assert_allclose(plan.velocity, np.einsum("kij,kj->ki", sc.arm.jacobian(q, rows="xyz"), qd),
                               atol=1e-12)


def test_a_controller_that_asks_for_no_preview_gets_none_and_a_bad_request_is_an_input_error():
    sc = scenarios.panda_limits(dt=0.01)
    ctrl = _Recorder(0)
    simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt)
    assert all(plan is None for _, plan in ctrl.seen)
    for bad in (-1, 2.5, True):
        with pytest.raises(InputError, match="preview_steps"):
            simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=_Recorder(bad), dt=sc.dt)
    assert MPCController(horizon=12).preview_steps == 12
    assert MPCController(horizon=12, target="held").preview_steps == 0


def _one_joint_step(plan_speed, dt=1e-3, qd_prev=0.0):
    """A Panda with one healthy joint (joint 4, mid-range): the plan asks it for ``plan_speed[k]`` (rad/s)."""
    arm = ftqp.models.panda()
    q = np.array(scenarios.PANDA_READY)
    _, J = arm.pose_and_jacobian(q[None], rows="xyz")
    h = 3
    N = len(plan_speed) - 1
    times = np.arange(N + 1) * dt
    plan = Preview(t=times, position=np.tile(arm.position(q), (N + 1, 1)),
                   velocity=np.outer(plan_speed, J[0][:, h]))
    prev = np.zeros(arm.n)
    prev[h] = qd_prev
    step = StepState(J=J[0], qd_nom=np.zeros(arm.n), fault=ftqp.Fault(arm.n, tuple(j for j in range(7) if j != h)),
                     q=q, qd_prev=prev, dt=dt, t=0.0, arm=arm, preview=plan)
    return arm, step, h


def test_with_a_preview_the_plan_accelerates_ahead_of_a_step_in_the_plan_as_the_bounded_least_squares_does():
    # The plan: rest for 4 steps, then 0.1 rad/s, more than the acceleration limit (Franka's 12.5 rad/s^2 for
    # joint 4, 12.5 mrad/s per step) can reach at once. The plan over the horizon is then a scalar bounded least
    # squares in the increments u_k: min sum_k (v_prev + sum_{j<=k} u_j - c_k)^2, |u_k| <= a dt.
    N = 20
    c = np.r_[np.zeros(4), np.full(N - 4, 0.1)]
    arm, step, h = _one_joint_step(np.r_[c, c[-1]])
    ctrl = MPCController(horizon=N, plugin="qpoases", weights=MPCWeights(feedback=0.0))
    qd = ctrl.command(step)
    reach = arm.qdd_max[h] * step.dt
    L = np.tril(np.ones((N, N)))
    ref = lsq_linear(L, c, bounds=(-reach, reach), tol=1e-14, method="bvls").x
    np.testing.assert_allclose(ctrl._plan[:, 0], L @ ref, atol=1e-6, rtol=0)
    # It moves ahead of the plan's step, by half a step's reach (the optimum balances the stages before it).
    np.testing.assert_allclose(qd[h], (L @ ref)[0], atol=1e-6, rtol=0)
    assert 0.4 * reach < qd[h] < 0.6 * reach
    assert ctrl.previewed == 1 and ctrl.extra()["mpc_previewed"] == 1
    # The same step without its preview: the target now (rest) is held, and the joint stays at rest.
    held = MPCController(horizon=N, plugin="qpoases", weights=MPCWeights(feedback=0.0))
    assert abs(held.command(replace(step, preview=None))[h]) < 1e-6
    assert held.previewed == 0


def test_without_a_preview_the_default_target_is_the_held_one():
    rng = np.random.default_rng(3)
    arm = ftqp.models.panda()
    q = np.array(scenarios.PANDA_READY)
    _, J = arm.pose_and_jacobian(q[None], rows="xyz")
    qd_nom = 0.3 * rng.standard_normal(7)
    step = StepState(J=J[0], qd_nom=qd_nom, fault=ftqp.Fault(7, (1,)), q=q, qd_prev=qd_nom, dt=1e-3, t=0.0, arm=arm)
    a = MPCController(horizon=8, plugin="hpipm").command(step)
    b = MPCController(horizon=8, plugin="hpipm", target="held").command(step)
    np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)


def test_the_position_feedback_closes_the_error_against_the_plan_over_the_horizon():
    # Stage k adds K (1 - K dt)^k e to the plan's velocity, e = x_plan(t) - x: over the horizon the added
    # velocities move the end effector by (1 - (1 - K dt)^N) e, all of e as N grows (a geometric series).
    _, step, _ = _one_joint_step(np.zeros(401))
    offset = np.array([0.002, -0.001, 0.0005])
    plan = step.preview
    shifted = Preview(t=plan.t, position=plan.position + offset, velocity=plan.velocity)
    step = replace(step, preview=shifted)
    for K, N in ((20.0, 400), (5.0, 30)):
        ctrl = MPCController(horizon=N, plugin="hpipm", weights=MPCWeights(feedback=K))
        extra = ctrl._targets(step) - shifted.velocity[:N]
        np.testing.assert_allclose(extra.sum(axis=0) * step.dt, (1 - (1 - K * step.dt) ** N) * offset,
                                   rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(extra[0], K * offset, rtol=1e-9)  # the measured error, now


def test_a_preview_shorter_than_the_horizon_is_held_at_its_last_row():
    _, step, _ = _one_joint_step(np.array([0.0, 0.1, 0.2]))
    ctrl = MPCController(horizon=6, plugin="hpipm", weights=MPCWeights(feedback=0.0))
    np.testing.assert_allclose(ctrl._targets(step), step.preview.velocity[[0, 1, 2, 2, 2, 2]], rtol=0, atol=0)


def test_a_run_with_the_preview_keeps_every_limit_and_targets_the_plan_on_every_step():
    sc = scenarios.panda_limits()
    ctrl = MPCController(horizon=20, plugin="hpipm")
    res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
    qp = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller="qp", dt=sc.dt, nominal=sc.nominal)
    assert res.metrics.limit_violations == 0 and ctrl.fallbacks == 0
    assert ctrl.previewed == ctrl.solves == 751
    assert res.metrics.rms_position_error <= qp.metrics.rms_position_error

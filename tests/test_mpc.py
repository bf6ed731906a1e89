"""The receding-horizon controller: the paper's compensation at N = 1, limits kept over a run, bad input."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import ftqp
from ftqp.controllers import MPCController, make_controller
from ftqp.controllers.base import StepState
from ftqp.errors import InfeasibleBoundsError, InputError, UnknownNameError
from ftqp.simulation import scenarios, simulate


def _step(arm, q, qd_nom, locked, qd_prev=None, dt=1e-3) -> StepState:
    _, J = arm.pose_and_jacobian(q[None], rows="xyz")
    return StepState(J=J[0], qd_nom=qd_nom, fault=ftqp.Fault(arm.n, locked), q=q,
                     qd_prev=np.zeros(arm.n) if qd_prev is None else qd_prev, dt=dt, t=0.0, arm=arm)


def test_one_step_without_active_limits_is_the_closed_form_compensation():
    rng = np.random.default_rng(12)
    panda, spatial5 = ftqp.models.panda(), ftqp.models.paper_spatial5()
    for arm, locked in ((panda, (1,)), (panda, (0, 3)), (spatial5, (2,))):
        q = np.array(scenarios.PANDA_READY) if arm.n == 7 else np.deg2rad(scenarios.PAPER_TABLE_VII_Q_DEG)
        qd_nom = 0.05 * rng.standard_normal(arm.n)
        step0 = _step(arm, q, qd_nom, locked)
        ref = ftqp.closed_form(step0.J, qd_nom, list(locked)).qd_after
        # Previous command = the answer: the acceleration limit is centred on it, so no limit is active.
        step = _step(arm, q, qd_nom, locked, qd_prev=ref)
        if step.limits is not None:
            healthy = list(step.fault.healthy)
            lb, ub = step.limits.bounds(qd_nom, healthy)
            u = ref[healthy] - qd_nom[healthy]
            assert np.all(u > lb + 1e-4) and np.all(u < ub - 1e-4)
        qd = MPCController(horizon=1, plugin="qpoases").command(step)
        np.testing.assert_allclose(qd, ref, atol=1e-6, rtol=0)


def test_panda_limits_run_keeps_every_limit_and_beats_the_greedy_qp_position_error():
    sc = scenarios.get_scenario("panda-limits")
    ctrl = MPCController(horizon=5)
    mpc = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
    qp = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller="qp", dt=sc.dt, nominal=sc.nominal)
    assert mpc.metrics.limit_violations == 0, mpc.metrics.violations
    assert ctrl.fallbacks == 0 and ctrl.solves == 751
    assert mpc.extra["mpc_solves"] == 751
    # Independent of the metrics module: velocity and acceleration of the applied commands.
    arm, dt = sc.arm, sc.dt
    assert np.all(np.abs(mpc.qd) <= arm.qd_max * (1 + 1e-9))
    healthy = [j for j in range(arm.n) if j != sc.faults[0].joint]  # the locked joint stops at the fault
    assert np.all(np.abs(np.diff(mpc.qd[:, healthy], axis=0)) <= arm.qdd_max[healthy] * dt * (1 + 1e-9))
    assert np.all((mpc.q >= arm.q_min) & (mpc.q <= arm.q_max))
    assert mpc.metrics.rms_position_error <= qp.metrics.rms_position_error


def test_a_plan_without_room_to_brake_leaves_out_the_terminal_rows_and_is_counted():
    arm = ftqp.models.panda()
    q = np.array(scenarios.PANDA_READY)
    q[0] = arm.q_max[0] - 0.01
    qd = np.zeros(7)
    qd[0] = 1.0  # too fast towards the limit for the terminal braking rows at N = 1: that plan is infeasible
    step = _step(arm, q, qd, (1,), qd_prev=qd)
    ctrl = MPCController(horizon=1)
    out = ctrl.command(step)
    assert (ctrl.relaxed, ctrl.solves, ctrl.fallbacks) == (1, 1, 0)
    assert ctrl.extra()["mpc_relaxed"] == 1 and len(ctrl.solve_times) == 1
    healthy = list(step.fault.healthy)
    lb, ub = step.limits.bounds(qd, healthy)
    assert np.all(out[healthy] >= qd[healthy] + lb) and np.all(out[healthy] <= qd[healthy] + ub)


def test_a_copy_evaluates_without_touching_the_original():
    sc = scenarios.get_scenario("panda-limits")
    q = sc.q0
    step = _step(sc.arm, q, 0.05 * np.ones(7), (1,))
    ctrl = MPCController(horizon=3)
    ctrl.command(step)
    twin = copy.deepcopy(ctrl)
    twin.command(step)
    assert (ctrl.solves, twin.solves) == (1, 2)


@pytest.mark.parametrize("horizon", [0, -3, 1.5, True, "10"])
def test_a_bad_horizon_is_an_input_error(horizon):
    with pytest.raises(InputError, match="horizon"):
        MPCController(horizon=horizon)


def test_an_unknown_plugin_lists_the_available_ones():
    with pytest.raises(UnknownNameError) as info:
        MPCController(plugin="acados")
    assert "acados" in str(info.value) and "qpoases" in str(info.value)
    with pytest.raises(UnknownNameError):
        make_controller("mpc", ftqp.models.panda(), "casadi:nope")


def test_a_joint_past_its_position_limit_at_the_start_is_reported():
    arm = ftqp.models.panda()
    q = np.array(scenarios.PANDA_READY)
    q[3] = arm.q_max[3] + 0.05
    with pytest.raises(InfeasibleBoundsError, match=r"joints \[4\]") as info:
        MPCController(horizon=4).command(_step(arm, q, np.zeros(7), (1,)))
    assert info.value.joints == [3]


def test_make_controller_builds_the_mpc_controller():
    ctrl = make_controller("mpc", ftqp.models.panda(), "casadi:osqp", horizon=3)
    assert isinstance(ctrl, MPCController) and (ctrl.plugin, ctrl.horizon) == ("osqp", 3)
    assert make_controller("mpc", ftqp.models.panda()).horizon == 10


def _limited_step(N_fault=(1,)):
    """A Panda step 0.12 rad from joint 1's upper limit at 1 rad/s towards it, nominal 1.5 rad/s: limits bind."""
    arm = ftqp.models.panda()
    q = np.array(scenarios.PANDA_READY)
    q[0] = arm.q_max[0] - 0.12
    qd = np.array([1.5, 0.3, -0.4, 0.5, 0.2, -0.6, 0.8])
    prev = np.where(np.isin(np.arange(7), N_fault), 0.0, qd)
    prev[0] = 1.0
    return _step(arm, q, qd, N_fault, qd_prev=prev)


def _objective(ctrl, step, v):
    """Eq. M2 of the plan ``v`` (N, n_H), evaluated independently of the layouts."""
    healthy = list(step.fault.healthy)
    J_H = step.J[:, healthy]
    target = step.J @ step.qd_nom
    w = ctrl.weights
    reg = w.regularisation * np.sum((v - step.qd_nom[healthy]) ** 2)
    return w.velocity * np.sum((v @ J_H.T - target) ** 2) + reg


def _within_limits(step, v, tol=1e-7):
    """The plan keeps Eq. M3-M5, checked from the arm's limits directly."""
    arm, dt = step.arm, step.dt
    healthy = list(step.fault.healthy)
    lb, ub = step.limits.bounds(step.qd_nom, healthy)
    assert np.all(v[0] >= step.qd_nom[healthy] + lb - tol) and np.all(v[0] <= step.qd_nom[healthy] + ub + tol)
    assert np.all(np.abs(v) <= arm.qd_max[healthy] + tol)
    assert np.all(np.abs(np.diff(v, axis=0)) <= arm.qdd_max[healthy] * dt + tol)
    q = step.q[healthy] + dt * np.cumsum(v, axis=0)
    assert np.all(q >= arm.q_min[healthy] - tol) and np.all(q <= arm.q_max[healthy] + tol)
    # From the plan's end, braking by qdd_max dt per step (brute force) stops inside the range.
    stop, speed = q[-1].copy(), v[-1].copy()
    step_down = arm.qdd_max[healthy] * dt
    while np.any(speed != 0):
        speed = np.sign(speed) * np.maximum(np.abs(speed) - step_down, 0.0)
        stop += dt * speed
    assert np.all(stop <= arm.q_max[healthy] + tol) and np.all(stop >= arm.q_min[healthy] - tol)


@pytest.mark.parametrize("N", [4, 12, 40])
def test_the_staged_and_dense_layouts_reach_the_same_optimum_on_different_solvers(N):
    step = _limited_step()
    plans = {}
    for plugin, layout in (("qpoases", "dense"), ("hpipm", "staged"), ("osqp", "staged")):
        ctrl = MPCController(horizon=N, plugin=plugin, layout=layout)
        ctrl.command(step)
        assert ctrl.solves == 1, ctrl.last_failure
        plans[plugin, layout] = ctrl._plan
        _within_limits(step, ctrl._plan, tol=1e-5 if plugin == "osqp" else 1e-7)
    costs = {k: _objective(ctrl, step, v) for k, v in plans.items()}
    ref = costs["qpoases", "dense"]
    for key, cost in costs.items():
        # OSQP stops at eps_abs = 1e-6; hpipm ("speed_abs") at a duality measure of 1e-9, about 1e-6 of the cost.
        rtol = {"osqp": 1e-4, "hpipm": 2e-6}.get(key[0], 1e-7)
        assert abs(cost - ref) <= rtol * max(1.0, abs(ref)), (key, cost, ref)
    # The limits bind: joint 1 cannot reach its nominal speed (acceleration limit) nor keep it (position).
    step0 = plans["qpoases", "dense"][0, 0]
    assert step0 <= 1.0 + step.arm.qdd_max[0] * step.dt + 1e-9


@pytest.mark.parametrize("tracked", [None, (0, 2), ()])
def test_the_staged_layout_states_follow_its_dynamics(tracked):
    from ftqp.controllers.mpc_layouts import StagedLayout

    step = _limited_step()
    ctrl = MPCController(horizon=6, plugin="hpipm")
    ctrl._lag = np.zeros(3)
    hz = ctrl._horizon(step, list(step.fault.healthy), None)
    layout = StagedLayout(hz.N, hz.nh, hz.dt, hz.brake.shape[0], tracked)
    t = list(range(hz.nh)) if tracked is None else list(tracked)
    v = np.random.default_rng(3).standard_normal((hz.N, hz.nh))
    data = layout.data(hz, v)
    np.testing.assert_allclose(layout.velocities(data.x0), v, atol=0)
    A = data.A_sparse.toarray()
    gaps = hz.N * (len(t) + hz.nh)
    assert A.shape == (gaps + hz.brake.shape[0] * len(t), hz.N * (len(t) + 2 * hz.nh))
    # The dynamics rows meet their bounds (lba = uba: the known start enters stage 0's rows).
    np.testing.assert_allclose(A[:gaps] @ data.x0, data.lba[:gaps], atol=1e-12)
    np.testing.assert_array_equal(data.lba[:gaps], data.uba[:gaps])
    # The position states are the tracked joints' q_k - q: stage k's positions are dt times the sum of v.
    np.testing.assert_allclose(data.x0[layout._p], hz.dt * np.cumsum(v, axis=0)[:, t], atol=1e-15)
    # The terminal rows are q_N - q + s_i v_{N-1} of the tracked joints, one group per chord.
    term = (A[gaps:] @ data.x0).reshape(hz.brake.shape[0], len(t))
    np.testing.assert_allclose(term, hz.dt * v.sum(axis=0)[t] + hz.brake[:, t] * v[-1, t], atol=1e-12)
    # CasADi's matrices hold the same numbers as the dense ones.
    np.testing.assert_array_equal(np.asarray(data.A.full()), A)
    H = np.asarray(data.H.full())
    w = layout._w
    np.testing.assert_array_equal(H[np.ix_(w[2], w[2])], hz.blocks[2])
    assert np.count_nonzero(H) == np.count_nonzero(hz.blocks)
    assert layout.options["nx"] == [0] + [len(t) + hz.nh] * hz.N


def test_only_the_joints_a_plan_can_bring_to_a_position_row_are_tracked():
    step = _limited_step()
    healthy = list(step.fault.healthy)
    arm, dt = step.arm, step.dt
    for N in (5, 60):
        ctrl = MPCController(horizon=N, plugin="hpipm")
        ctrl._lag = np.zeros(3)
        hz = ctrl._horizon(step, healthy, None)
        # Joint 1, 0.12 rad from its limit at 1 rad/s: out of reach in 5 ms (and its braking), in reach in 60 ms.
        assert hz.tracked[0] == (N == 60)
        # Brute force: the farthest any joint can go, accelerating at qdd_max from step 0's fastest bound and
        # then braking to a stop, against its distance from its nearer limit.
        lb, ub = step.limits.bounds(step.qd_nom, healthy)
        for j, joint in enumerate(healthy):
            a, vmax = arm.qdd_max[joint], arm.qd_max[joint]
            speed = max(abs(step.qd_nom[joint] + lb[j]), abs(step.qd_nom[joint] + ub[j]))
            travel = 0.0
            for _ in range(N):
                travel += dt * speed
                speed = min(speed + a * dt, vmax)
            speed = max(speed - a * dt, 0.0)  # the plan's last speed is the one before this step's increase
            travel += speed * speed / (2 * a) + speed * dt / 2 + a * dt * dt / 8
            room = min(arm.q_max[joint] - step.q[joint], step.q[joint] - arm.q_min[joint])
            assert hz.tracked[j] == (travel >= room * (1 - 1e-9)), (N, joint, travel, room)


def test_leaving_untracked_positions_out_changes_no_plan():
    from ftqp.controllers.mpc_layouts import StagedLayout

    step = _limited_step()
    ctrl = MPCController(horizon=60, plugin="hpipm")
    ctrl.command(step)
    ctrl._lag = np.zeros(3)
    hz = ctrl._horizon(step, list(step.fault.healthy), None)
    assert 0 < len(hz.tracked_joints) < hz.nh
    full = MPCController(horizon=60, plugin="hpipm")
    full._layouts[(hz.N, hz.nh, hz.dt, hz.tracked_joints)] = StagedLayout(hz.N, hz.nh, hz.dt, hz.brake.shape[0])
    full.command(step)
    assert full._layouts[(hz.N, hz.nh, hz.dt, hz.tracked_joints)].tracked == tuple(range(hz.nh))
    # The same optimum as with every position state and as the dense layout on an active-set solver (the plan's
    # self-motion is set by the 1e-9 regularisation only, so the costs are compared, to hpipm's 2e-6 as above).
    dense = MPCController(horizon=60, plugin="qpoases")
    dense.command(step)
    ref = _objective(dense, step, dense._plan)
    for plan in (ctrl._plan, full._plan):
        assert abs(_objective(ctrl, step, plan) - ref) <= 2e-6 * ref
    _within_limits(step, ctrl._plan)


def test_hpipm_on_panda_limits_keeps_every_limit_and_beats_the_greedy_qp():
    sc = scenarios.get_scenario("panda-limits")
    ctrl = MPCController(horizon=10, plugin="hpipm")
    mpc = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
    qp = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller="qp", dt=sc.dt, nominal=sc.nominal)
    assert mpc.metrics.limit_violations == 0 and ctrl.fallbacks == 0, ctrl.last_failure
    assert mpc.extra["mpc_layout"] == "staged"
    assert mpc.metrics.rms_position_error <= qp.metrics.rms_position_error


def test_jacobians_along_the_plan_are_the_arm_jacobians_at_the_planned_configurations():
    step = _limited_step()
    ctrl = MPCController(horizon=5, plugin="hpipm", jacobian="plan")
    idx = list(step.fault.healthy)
    guess = np.random.default_rng(4).uniform(-1, 1, (5, len(idx)))
    Js = ctrl._jacobians(step, idx, guess)
    for k in range(5):
        q = step.q.copy()
        q[idx] += step.dt * guess[:k].sum(axis=0)
        _, J = step.arm.pose_and_jacobian(q[None], rows="xyz")
        np.testing.assert_allclose(Js[k], J[0][:, idx], atol=1e-12)
    # Without a previous plan, and in the frozen mode, every stage has the current Jacobian.
    np.testing.assert_array_equal(ctrl._jacobians(step, idx, None)[4], step.J[:, idx])
    frozen = MPCController(horizon=5, plugin="hpipm")
    np.testing.assert_array_equal(frozen._jacobians(step, idx, guess)[4], step.J[:, idx])


def test_a_run_relinearised_along_the_plan_keeps_every_limit():
    sc = scenarios.get_scenario("panda-limits")
    ctrl = MPCController(horizon=10, plugin="hpipm", jacobian="plan")
    res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
    assert res.metrics.limit_violations == 0 and ctrl.fallbacks == 0
    assert res.extra["mpc_jacobian"] == "plan"


def test_solver_failures_mid_run_fall_back_to_the_greedy_qp_and_are_counted_in_the_metrics(tmp_path):
    from ftqp.simulation import io

    sc = scenarios.get_scenario("panda-limits")
    # Two interior-point iterations are too few for any plan: every step fails, as a real failure would.
    ctrl = MPCController(horizon=10, plugin="hpipm", options={"hpipm": {"iter_max": 2}})
    res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
    qp = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller="qp", dt=sc.dt, nominal=sc.nominal)
    assert ctrl.solves == 0 and ctrl.fallbacks == 751 and "hpipm" in ctrl.last_failure
    assert res.metrics.limit_violations == 0
    np.testing.assert_allclose(res.qd, qp.qd, atol=1e-9)  # the fallback is the greedy qp controller
    io.save_result(res, tmp_path / "run", sc.name, {}, csv_file=False)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["extra"]["mpc_fallbacks"] == 751 and metrics["extra"]["mpc_solves"] == 0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"layout": "banded"}, "unknown mpc layout"),
    ({"plugin": "hpipm", "layout": "dense"}, "needs the staged"),
    ({"jacobian": "exact"}, "unknown mpc jacobian mode"),
    ({"target": "future"}, "unknown mpc target mode"),
    ({"fallback_solver": "nope"}, "nope"),
    ({"options": 3}, "options must be a dict"),
])
def test_bad_layouts_and_jacobian_modes_are_input_errors(kwargs, message):
    with pytest.raises(InputError, match=message):
        MPCController(**kwargs)


def test_options_a_plugin_rejects_are_an_input_error_at_construction():
    with pytest.raises(InputError, match=r"casadi:hpipm rejects the mpc option hpipm\.no_such_option"):
        MPCController(horizon=3, plugin="hpipm", options={"hpipm": {"no_such_option": 1}})


def test_the_terminal_braking_rows_bound_the_braking_travel_from_above_and_closely():
    step = _limited_step()
    ctrl = MPCController(horizon=5)
    ctrl._lag = np.zeros(3)
    healthy = list(step.fault.healthy)
    hz = ctrl._horizon(step, healthy, None)
    arm, dt = step.arm, step.dt
    lb, ub = step.limits.bounds(step.qd_nom, healthy)
    for j, joint in enumerate(healthy):
        a = arm.qdd_max[joint]
        # The fastest the plan can be at its last step: step 0's bound, then N - 1 acceleration steps.
        first = max(abs(step.qd_nom[joint] + lb[j]), abs(step.qd_nom[joint] + ub[j]), 0.0)
        vmax = min(arm.qd_max[joint], first + 4 * a * dt)
        for v in np.linspace(0.0, vmax, 97):
            # The travel of braking by a dt per step from v, brute force (after the step at v itself).
            travel, speed = v * dt, v
            while speed > 0:
                speed = max(speed - a * dt, 0.0)
                travel += speed * dt
            bound = np.max(hz.brake[:, j] * v + hz.margin[:, j])
            assert travel <= bound + 1e-12
            gap = (vmax / hz.brake.shape[0]) ** 2 / (8 * a) + a * dt**2 / 8 + v * dt
            assert bound <= travel + gap + 1e-12


def test_the_docs_mpc_table_is_rendered_from_the_committed_run():
    from benchmarks import mpc_panda

    rows = json.loads((mpc_panda.ROOT / "docs" / "runs" / "mpc-panda.json").read_text())
    text = mpc_panda.DOC.read_text()
    assert mpc_panda.render(text, rows) == text
    assert set(rows) == {label for label, _, _ in mpc_panda.RUNS}
    # What the docs and the README say of these runs.
    assert all(r["limit_violations"] == 0 for r in rows.values())
    mpc = rows["mpc qpoases N=10 (default)"]
    assert mpc["rms_position_error_mm"] <= rows["greedy qp"]["rms_position_error_mm"]


def test_the_readme_quotes_the_committed_mpc_run():
    from benchmarks import mpc_panda

    rows = json.loads((mpc_panda.ROOT / "docs" / "runs" / "mpc-panda.json").read_text())
    text = (mpc_panda.ROOT / "README.md").read_text()
    mpc, qp = rows["mpc qpoases N=10 (default)"], rows["greedy qp"]
    assert f"RMS position error of {mpc['rms_position_error_mm']:.2f} mm against the greedy qp's " \
           f"{qp['rms_position_error_mm']:.2f} mm" in text
    assert f"`--feedback 20`: {rows['greedy qp, feedback 20']['rms_position_error_mm']:.2f} mm" in text
    assert f"from {mpc['max_position_error_mm']:.2f} to {rows['mpc hpipm N=150']['max_position_error_mm']:.2f} mm" \
        in text


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"norm_floor": 0.0}, "norm_floor"), ({"norm_floor": -1e-3}, "norm_floor"), ({"norm_floor": np.inf}, "norm_floor"),
    ({"norm_floor": "1e-3"}, "norm_floor"), ({"velocity": -1.0}, "velocity"), ({"feedback": np.nan}, "feedback"),
    ({"regularisation": True}, "regularisation"),
])
def test_bad_weights_are_input_errors(kwargs, message):
    from ftqp.controllers import MPCWeights

    with pytest.raises(InputError, match=message):
        MPCWeights(**kwargs)


def test_the_ramp_target_extrapolates_the_last_change_and_the_held_one_does_not():
    step = _limited_step()
    later = _limited_step()
    later.qd_nom[1] += 0.1  # the nominal command changes between the two steps
    for mode in ("held", "ramp"):
        ctrl = MPCController(horizon=4, plugin="hpipm", target=mode)
        ctrl._lag = np.zeros(3)
        first = ctrl._targets(step)
        np.testing.assert_allclose(first, step.J @ step.qd_nom, atol=1e-15)  # no past yet: held
        second = np.broadcast_to(ctrl._targets(later), (4, 3))
        x0, x1 = step.J @ step.qd_nom, later.J @ later.qd_nom
        expected = x1 + np.arange(4)[:, None] * (x1 - x0) if mode == "ramp" else np.tile(x1, (4, 1))
        np.testing.assert_allclose(second, expected, atol=1e-15)
    assert ctrl.extra()["mpc_target"] == "ramp"


def test_norm_weights_are_the_inverse_errors_of_the_shifted_plan_and_change_the_objective_accordingly():
    from ftqp.controllers import MPCWeights

    step = _limited_step()
    healthy = list(step.fault.healthy)
    guess = np.random.default_rng(5).uniform(-1, 1, (6, len(healthy)))
    ctrl = MPCController(horizon=6, plugin="hpipm", weights=MPCWeights(feedback=0.0, norm_floor=0.05))
    ctrl._lag = np.zeros(3)
    J_H = step.J[:, healthy]
    target = step.J @ step.qd_nom
    r = np.linalg.norm(guess @ J_H.T - target, axis=1)
    s = 1 / np.maximum(r, 0.05)
    hz = ctrl._horizon(step, healthy, guess)
    plain = MPCController(horizon=6, plugin="hpipm", weights=MPCWeights(feedback=0.0))
    plain._lag = np.zeros(3)
    ref = plain._horizon(step, healthy, guess)
    reg = 2e-9 * np.eye(len(healthy))
    for k in range(6):
        np.testing.assert_allclose(hz.blocks[k] - reg, (ref.blocks[k] - reg) * s[k] / s.mean(), rtol=1e-12)
    # Without a previous plan, the squares are summed as in Eq. M2.
    np.testing.assert_array_equal(ctrl._horizon(step, healthy, None).blocks, ref.blocks)

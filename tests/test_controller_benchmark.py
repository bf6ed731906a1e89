"""The controller benchmark's metrics and verdicts, on hand-made numbers."""

from __future__ import annotations

import numpy as np

from benchmarks import controller_report, controllers


def test_recovery_is_the_time_after_which_the_error_stays_below_the_tolerance():
    t = np.arange(10) * 1e-3 + 0.5
    tol = controllers.RECOVERY_TOL
    err = np.array([5, 5, 0, 5, 0, 0, 0, 0, 0, 0]) * tol
    assert np.isclose(controllers._recovery(t, err, 0.5), 0.004)  # the dip at step 2 does not count
    assert controllers._recovery(t, np.zeros(10), 0.5) == 0.0
    assert controllers._recovery(t, np.r_[np.zeros(9), 2 * tol], 0.5) is None  # still above at the end


def _row(scenario, controller, integrated, recovery, violations=0):
    return {"scenario": scenario, "controller": controller, "integrated_velocity_error_m": integrated,
            "recovery_s": recovery, "limit_violations": violations, "failures": 0}


def test_targets_count_limit_bound_scenarios_lower_errors_and_later_recoveries():
    cases = [{"name": n} for n in ("a", "b", "c")]
    rows = [_row("a", "compensate", 0.0, 0.0, 5), _row("b", "compensate", 0.0, 0.0, 3),
            _row("c", "compensate", 0.0, 0.0, 0),
            _row("a", "qp", 2.0, 0.1), _row("b", "qp", 2.0, None), _row("c", "qp", 1.0, 0.0),
            _row("a", "mpc hpipm N=50", 1.0, 0.2), _row("b", "mpc hpipm N=50", 3.0, None, 1),
            _row("c", "mpc hpipm N=50", 0.999, 0.0)]
    for r, steps in zip(rows[3:6], (4, 0, 2), strict=True):
        r["bound_steps"] = steps
    data = {"cases": cases, "controllers": ["compensate", "qp", "mpc hpipm N=50"], "rows": rows}
    t = controller_report.targets(data)
    assert t["limit_bound"] == ["a", "b"]  # where the paper's compensation breaks a limit
    assert t["greedy_bound"] == ["a", "c"]  # where a position or braking bound holds the greedy qp
    assert t["violations"] == [("b", "mpc hpipm N=50")]
    # Compensation-breaking: lower on a only; later on a (0.2 s after 0.1 s); on b neither recovers (no later).
    old = t["mpc_all"]["mpc hpipm N=50"]
    assert (old["n"], old["lower"], old["later"], old["clearly_lower"], old["tied"]) == (2, 1, ["a"], 1, 0)
    assert np.isclose(old["later_by"][0][1], 0.1)
    # Greedy-bound: a (half the error) and c (0.1 % lower: lower, and a tie within 0.5 %).
    new = t["mpc"]["mpc hpipm N=50"]
    assert (new["n"], new["lower"], new["clearly_lower"], new["tied"], new["later"]) == (2, 2, 1, 1, ["a"])


def test_held_by_position_names_the_joints_whose_tightest_bound_is_a_position_or_braking_one():
    from benchmarks.controller_oracle import held_by_position

    inf = np.inf
    kinds = {"acceleration": (np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])),
             "position": (np.array([-inf, -inf, -0.5]), np.array([0.5, inf, inf])),
             "braking": (np.array([-inf, -inf, -inf]), np.array([inf, 0.8, inf]))}
    qd = np.array([0.5, 0.8, -0.5])
    assert held_by_position(kinds, qd, [0, 1, 2]) == [0, 1, 2]
    assert held_by_position(kinds, qd, [1]) == [1]
    # On the acceleration limit (tighter than its position bound), or inside its bounds: not held.
    assert held_by_position(kinds, np.array([0.4, 0.8 - 1e-6, -0.3]), [0, 1, 2]) == []
    kinds["acceleration"] = (np.array([-0.2, -1.0, -1.0]), np.array([0.2, 1.0, 1.0]))
    assert held_by_position(kinds, np.array([0.2, 0.0, 0.0]), [0]) == []


def test_the_greedy_qp_near_a_limit_is_counted_as_held_and_commands_as_the_qp_controller():
    import ftqp
    from benchmarks.controller_oracle import BoundQP
    from ftqp.controllers import QPController
    from ftqp.controllers.base import StepState

    arm = ftqp.models.panda()
    q = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
    q[0] = arm.q_max[0] - 0.0332  # 33 mrad from the limit at 1 rad/s: braking (not acceleration) holds joint 1
    qd = np.array([1.0, 0.2, 0.0, 0.3, 0.0, 0.0, 0.0])
    _, J = arm.pose_and_jacobian(q[None], rows="xyz")
    step = StepState(J=J[0], qd_nom=qd, fault=ftqp.Fault(7, (3,)), q=q, qd_prev=qd, dt=1e-3, t=0.0, arm=arm)
    ctrl = BoundQP()
    out = ctrl.command(step)
    np.testing.assert_array_equal(out, QPController().command(step))
    assert ctrl.bound_steps == 1 and ctrl.extra()["bound_joints"] == [0]
    braking = step.limits.kinds(qd)["braking"][1][0]
    accel = step.limits.kinds(qd)["acceleration"][0][0]
    assert accel < braking < qd[0] and np.isclose(out[0], braking, rtol=0, atol=1e-9)


def test_the_preview_targets_the_reference_ahead_and_holds_its_end():
    from benchmarks.controller_oracle import PreviewMPC

    ref = np.arange(30.0)[:, None] * np.ones(3)
    ctrl = PreviewMPC(horizon=5, plugin="hpipm", reference=ref)
    assert ctrl.jacobian == "plan" and ctrl.weights.feedback == 0.0

    class _Step:  # what _targets reads of a StepState
        dt, t = 1e-3, 0.027

    np.testing.assert_array_equal(ctrl._targets(_Step())[:, 0], [27, 28, 29, 29, 29])


def test_the_readme_and_the_docs_quote_the_committed_controller_report():
    import json

    root = controllers.OUT.parents[2]
    data = json.loads((controllers.OUT / "results.json").read_text())
    t = controller_report.targets(data)
    head = t["mpc"][controllers.HEADLINE]
    readme = (root / "README.md").read_text()
    docs = (root / "docs" / "simulation.md").read_text()
    assert f"on {head['lower']} of the {head['n']} scenarios where the greedy qp's own" in readme
    assert f"below the greedy qp's on {head['lower']}\n  of the {head['n']} greedy-limit-bound scenarios" in docs
    verdict = "met" if head["lower"] >= 0.8 * head["n"] else "missed"
    assert f"(target 80 %: {verdict};" in readme and f"The target is {verdict} by the headline" in docs
    assert (not head["later"]) == ("recovers no later on every one" in readme)
    everywhere = t["mpc_all"][controllers.HEADLINE]
    assert f"over all 20 it is lower on {everywhere['lower']}," in readme

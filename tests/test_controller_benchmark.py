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
            _row("c", "mpc hpipm N=50", 0.5, 0.0)]
    data = {"cases": cases, "controllers": ["compensate", "qp", "mpc hpipm N=50"], "rows": rows}
    t = controller_report.targets(data)
    assert t["limit_bound"] == ["a", "b"]  # where the paper's compensation breaks a limit
    assert t["violations"] == [("b", "mpc hpipm N=50")]
    # Lower on a only; later on a (0.2 s after 0.1 s); on b neither recovers, which is no later.
    assert t["mpc"]["mpc hpipm N=50"] == {"n": 2, "lower": 1, "later": ["a"]}

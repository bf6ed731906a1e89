"""MPCController's CasADi options are checked when it is built, each rejected one named (docs/simulation.md)."""

from __future__ import annotations

import numpy as np
import pytest

from ftqp.controllers import MPCController
from ftqp.controllers.mpc_plugins import available_plugins
from ftqp.errors import InputError
from ftqp.simulation import scenarios, simulate

PLUGINS = available_plugins()


@pytest.mark.parametrize(("plugin", "options", "message"), [
    ("qpoases", {"no_such": 1}, r"option no_such=1: unknown option 'no_such'; did you mean one of .*nWSR"),
    ("qpoases", {"nWSR": "x"}, r"option nWSR='x': Illegal type for nWSR"),
    ("qpoases", {"printLevel": "bogus"}, r"option printLevel='bogus': No such qpOASES::PrintLevel"),
    ("qpoases", {"nWSR": 10, "epsNum": "tiny"}, r"option epsNum='tiny'"),  # the culprit among good ones
    ("osqp", {"osqp": {"nope": 1}}, r"option osqp.nope=1: Not recognised"),
    ("osqp", {"osqp": {"eps_abs": "x"}}, r"option osqp.eps_abs='x': type mismatch"),
    ("hpipm", {"hpipm": {"no_such_option": 1}}, r"option hpipm.no_such_option=1: Unknown option"),
    ("hpipm", {"hpipm": {"iter_max": "a"}}, r"option hpipm.iter_max='a': type mismatch"),
    ("hpipm", {"N": 3, "nx": [1]}, r"may not set N, nx"),
])
def test_rejected_options_raise_one_line_naming_the_option_before_any_step(plugin, options, message):
    if plugin not in PLUGINS:
        pytest.skip(f"casadi:{plugin} does not load here")
    with pytest.raises(InputError, match=message) as info:
        MPCController(horizon=3, plugin=plugin, options=options)
    assert "\n" not in str(info.value) and ".cpp" not in str(info.value)


@pytest.mark.parametrize(("plugin", "options"), [
    ("qpoases", {"nWSR": 50}), ("osqp", {"osqp": {"eps_abs": 1e-6}}), ("hpipm", {"hpipm": {"iter_max": 40}}),
])
def test_accepted_options_build_and_steer_like_the_default(plugin, options):
    if plugin not in PLUGINS:
        pytest.skip(f"casadi:{plugin} does not load here")
    sc = scenarios.get_scenario("panda-limits")
    runs = []
    for opts in (None, options):
        ctrl = MPCController(horizon=3, plugin=plugin, options=opts)
        res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt, nominal=sc.nominal)
        assert ctrl.fallbacks == 0 and res.metrics.limit_violations == 0
        runs.append(res.qd)
    # A tolerance or iteration cap that still converges changes the commands by at most the solver's accuracy.
    np.testing.assert_allclose(runs[1], runs[0], atol=1e-4)

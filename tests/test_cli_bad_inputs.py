"""Bad values of the commands' newer options: one typed line on stderr, nothing written."""

from __future__ import annotations

import pytest

from ftqp.cli import main


@pytest.mark.parametrize("option", ["--start", "--goal"])
@pytest.mark.parametrize("value", ["nan,0,0.3", "0.4,inf,0.3"])
def test_simulate_refuses_a_non_finite_start_or_goal_by_its_option_name(option, value, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--scenario", "panda-limits", "--no-plots", option, value, "--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (f"ftqp simulate: error: argument {option}: "
                   f"expected three finite numbers X,Y,Z in metres, got {value!r}")
    assert not out.exists()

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


MAP = ["--lock", "3", "--q", "10,20,30,40,50,60,70", "--qd", "0.1,0.1,0.1,0.1,0.1,0.1,0.1"]


def test_map_refuses_empty_rows_instead_of_taking_the_default(capsys):
    assert main(["map", "gen3_dh", *MAP, "--rows", ""]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ftqp map: error: unknown row set ''; use one of") and err.count("\n") == 1


@pytest.mark.parametrize("command", [["map", "urdf:", "--tip", "tool0", *MAP],
                                     ["bench", "--quick", "--arm", "urdf:", "--tip", "tool0"]])
def test_an_empty_urdf_path_is_named_as_such(command, tmp_path, capsys):
    pytest.importorskip("pinocchio")
    out = ["--out", str(tmp_path / "bench")] if command[0] == "bench" else []
    assert main([*command, *out]) == 1
    err = capsys.readouterr().err
    assert err == f"ftqp {command[0]}: error: URDF path is empty: give a URDF file's path or its XML text\n"
    assert not (tmp_path / "bench").exists()


def test_from_urdf_refuses_an_empty_path_with_a_model_error():
    pytest.importorskip("pinocchio")
    from ftqp import models
    from ftqp.errors import ModelError

    for source in ("", "   "):
        with pytest.raises(ModelError, match="URDF path is empty"):
            models.from_urdf(source, tip="tool0")


def test_the_models_page_names_the_class_each_constructor_returns():
    """The API page of ftqp.models opens with its docstring: it must not say every arm is a DHArm."""
    pytest.importorskip("pinocchio")
    from ftqp import models

    for arm in (models.gen3_dh(), models.robot("gen3"), models.load("gen3")):
        assert type(arm).__name__ in models.__doc__
    assert "Each function returns a new :class:`ftqp.DHArm`" not in models.__doc__


def test_get_and_robot_point_at_each_other_and_refuse_unhashable_names():
    from ftqp import models
    from ftqp.errors import UnknownNameError

    urdf_hint = r"^unknown arm 'gen3' \('gen3' is a URDF robot: models\.robot\('gen3'\)\); built-in arms: \["
    with pytest.raises(UnknownNameError, match=urdf_hint):
        models.get("gen3")
    with pytest.raises(UnknownNameError, match=r"'gen3_dh' is a DH table: models\.get\('gen3_dh'\)"):
        models.robot("gen3_dh")
    with pytest.raises(UnknownNameError, match=r"^unknown arm \['gen3'\]; built-in arms: \[[^;]*\]$"):
        models.get(["gen3"])  # a list, not a name: no TypeError from the dict lookup


@pytest.mark.parametrize(("option", "values"), [("--q", "10,-40,20,-120,15,95,inf"), ("--qd", "nan,0,0,0,0,0,0")])
def test_map_names_the_option_that_is_not_finite(option, values, capsys):
    state = {"--q": "10,-40,20,-120,15,95,30", "--qd": "0.6,0.9,-0.5,0.7,0.8,-0.9,1.0", option: values}
    assert main(["map", "panda", "--lock", "2", "--q", state["--q"], "--qd", state["--qd"]]) == 1
    err = capsys.readouterr().err
    assert err == f"ftqp map: error: {option} must be finite (no NaN or inf), got {values}\n"

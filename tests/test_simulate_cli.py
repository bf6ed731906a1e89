"""``ftqp simulate``'s output folder is all or nothing, and each crash of the front-door review stays fixed."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ftqp import models
from ftqp.cli import main
from ftqp.simulation import run_scenario, scenarios

QUICK = ["--scenario", "panda-limits", "--dt", "0.01", "--no-plots", "--quiet"]


def _leftovers(folder):
    """Temporary siblings that a run may have left beside its output folder."""
    return [p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")]


def test_no_fault_run_above_4000_steps_draws_its_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--no-fault", "--dt", "0.02", "--out", str(out)]) == 0  # 5001 steps
    text = capsys.readouterr().out
    assert "no fault: the faulty arm is the healthy arm" in text
    assert "nan" not in text and "after the fault" not in text
    assert (out / "ee_velocity.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "metrics.json").read_text())["faults"] == []


def test_a_non_empty_folder_is_refused_and_overwrite_replaces_it_whole(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.csv").write_text("from an earlier run")
    assert main(["simulate", *QUICK, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not empty: pass --overwrite" in err
    assert [p.name for p in out.iterdir()] == ["old.csv"]
    assert main(["simulate", *QUICK, "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metadata.json", "metrics.json", "timeseries.csv",
                                                     "timeseries.npz"]
    assert _leftovers(out) == []


def test_metrics_json_being_a_directory(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "metrics.json").mkdir(parents=True)
    assert main(["simulate", *QUICK, "--out", str(out)]) == 1
    assert capsys.readouterr().err.startswith("ftqp simulate: error: output directory")
    assert (out / "metrics.json").is_dir()
    assert main(["simulate", *QUICK, "--out", str(out), "--overwrite"]) == 0
    assert json.loads((out / "metrics.json").read_text())["controller"] == "compensate"


def test_a_full_disk_gives_one_line_and_no_partial_set(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "savez_compressed", full)
    assert main(["simulate", *QUICK, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err == f"ftqp simulate: error: cannot write the results into {str(out)!r}: No space left on device\n"
    assert not out.exists() and _leftovers(out) == []


def test_a_failing_run_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "panda-limits", "--nominal", "joint", "--out", str(out)]) == 1
    assert "joint-space trajectory" in capsys.readouterr().err
    assert not out.exists() and _leftovers(out) == []


def test_ctrl_c_keeps_the_previous_set_and_exits_130(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *QUICK, "--controller", "all", "--out", str(out)]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    calls = []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:  # the second controller's run, after the first one's files are written
            raise KeyboardInterrupt
        return run_scenario(*args, **kwargs)

    monkeypatch.setattr("ftqp.simulation.run_scenario", interrupted)
    capsys.readouterr()
    argv = ["simulate", *QUICK, "--controller", "all", "--lock", "3@0.5", "--out", str(out), "--overwrite"]
    assert main(argv) == 130
    assert capsys.readouterr().err == "ftqp simulate: interrupted\n"
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert _leftovers(out) == []


def test_sigint_during_a_rerun_leaves_the_first_run_whole(tmp_path):
    # ../shared/reliability/r08: SIGINT while a second run into the same folder writes its results.
    out = tmp_path / "mix"
    cmd = [sys.executable, "-m", "ftqp", "simulate", "--scenario", "paper", "--dt", "0.002", "--no-plots", "--quiet",
           "--out", str(out)]
    subprocess.run(cmd, check=True)
    first = json.loads((out / "metrics.json").read_text())["faults"]
    proc = subprocess.Popen([*cmd, "--lock", "1@30", "--overwrite"], stderr=subprocess.PIPE, text=True)
    # Interrupt once the run is under way: its temporary sibling folder exists from then on.
    deadline = time.monotonic() + 60
    while not _leftovers(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    files = sorted(p.name for p in out.iterdir())
    faults = json.loads((out / "metrics.json").read_text())["faults"]
    locked = np.load(out / "timeseries.npz")["locked_mask"][-1]
    meta = json.loads((out / "metadata.json").read_text())["faults"]
    assert files == ["metadata.json", "metrics.json", "timeseries.csv", "timeseries.npz"]
    # Whichever run the set belongs to, its files agree with each other.
    assert [f["joint"] for f in faults] == [f["joint"] for f in meta] == [int(k) + 1 for k in np.flatnonzero(locked)]
    if proc.returncode == 130:
        assert err == "ftqp simulate: interrupted\n" and faults == first
    else:
        assert proc.returncode == 0  # the machine finished the run before the signal
    assert _leftovers(out) == []


@pytest.mark.parametrize("arm", sorted(models.MODELS))
def test_every_built_in_arm_has_a_default_motion(arm, tmp_path):
    out = tmp_path / arm
    assert main(["simulate", "--arm", arm, *QUICK, "--out", str(out)]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    np.testing.assert_allclose(meta["q0"], np.deg2rad(scenarios.ARM_POSES_DEG[arm]), atol=1e-8)


def test_the_paper_scenario_on_the_panda(tmp_path):
    # The paper's start point is out of the Panda's reach: the Panda makes its own default motion.
    argv = ["simulate", "--arm", "panda", "--dt", "0.05", "--no-plots", "--quiet", "--out", str(tmp_path / "p")]
    assert main(argv) == 0


def test_q0_sets_the_pose_and_is_checked(tmp_path, capsys):
    q0 = "0,-30,0,-120,0,90,45"
    assert main(["simulate", "--arm", "panda", "--q0", q0, *QUICK, "--out", str(tmp_path / "a")]) == 0
    meta = json.loads((tmp_path / "a" / "metadata.json").read_text())
    np.testing.assert_allclose(meta["q0"], np.deg2rad([0, -30, 0, -120, 0, 90, 45]), atol=1e-8)
    assert main(["simulate", "--arm", "panda", "--q0", "1,2", *QUICK, "--out", str(tmp_path / "b")]) == 1
    assert "--q0 needs 7 numbers" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_unreachable_start_names_q0_and_prints_millimetres(tmp_path, capsys):
    argv = ["simulate", "--arm", "panda", "--start", "1.15,-0.134,0.034", *QUICK, "--out", str(tmp_path / "x")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "[1.1500, -0.1340, 0.0340] m" in err and "--q0" in err


def test_summary_names_the_kind_of_limit_and_hides_rounding_noise(tmp_path, capsys):
    assert main(["simulate", "--scenario", "panda-limits", "--controller", "all", "--dt", "0.01", "--no-plots",
                 "--out", str(tmp_path / "all")]) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "all" / "metrics.json").read_text())["controllers"]
    v = data["compensate"]["violations"]["velocity"]
    assert (f"velocity on {v['steps']} (worst: joint {v['worst_joint']}, {100 * v['worst_relative']:.3g} % over its "
            "limit)") in out
    assert data["qp"]["limit_violations"] == 0
    assert "limit violations: none (no limit exceeded by more than 1e-09 relative)" in out
    assert "0 samples" not in out


def test_progress_bar_follows_tqdms_disable_none(capsys):
    sc = scenarios.panda_limits(dt=0.0002)  # 7501 steps: long enough for the default bar
    run_scenario(sc, "compensate")  # stderr is not a terminal here: no bar
    assert capsys.readouterr().err == ""
    run_scenario(sc, "compensate", progress=True)
    assert "simulate compensate" in capsys.readouterr().err


def test_mpc_on_panda_limits_writes_metrics_without_violations(tmp_path, capsys):
    out = tmp_path / "mpc"
    # The command, at its defaults (N = 10, qpOASES), without the plots and the CSV.
    assert main(["simulate", "--scenario", "panda-limits", "--controller", "mpc", "--no-plots",
                 "--no-csv", "--out", str(out)]) == 0
    assert "mpc: horizon 10, casadi:qpoases" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == "mpc" and metrics["limit_violations"] == 0
    qp = run_scenario(scenarios.get_scenario("panda-limits"), "qp", progress=False).metrics
    assert metrics["rms_position_error"] <= qp.rms_position_error


@pytest.mark.parametrize(("options", "message"), [
    (["--controller", "mpc", "--horizon", "0"], "horizon must be a positive"),
    (["--controller", "mpc", "--solver", "acados"], "available here: qpoases"),
    (["--controller", "mpc", "--solver", "casadi:hpipm", "--horizon", "-2"], "horizon must be a positive"),
    (["--controller", "qp", "--horizon", "5"], "--horizon is an option of --controller mpc"),
])
def test_bad_mpc_options_are_one_line_and_write_nothing(options, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *QUICK, *options, "--out", str(out)]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists() and _leftovers(out) == []


def test_plots_label_every_fault_clip_spikes_and_name_limit_free_arms():
    from ftqp.simulation import Lock, plots

    sc = scenarios.paper(dt=0.01)
    res = run_scenario(sc.with_(faults=(Lock(2, 50.0), Lock(0, 70.0))), "compensate", feedback=0.5)
    fig = plots.plot_ee_velocity(res)
    top = fig.axes[0]
    labels = top.get_legend_handles_labels()[1]
    assert "joint 3 locks (50 s)" in labels and "joint 1 locks (70 s)" in labels
    worst = np.abs(res.xd_actual).max()
    low, high = top.get_ylim()
    assert low > -worst
    assert high < worst  # the spike is clipped ...
    assert any(t.get_text().startswith("clipped: the faulty arm reaches") for t in top.texts)  # ... and says so
    title = plots.plot_joint_velocities(res).texts[0].get_text()
    assert "the arm stores no limits" in title and "samples break a limit" not in title


def test_without_matplotlib_the_run_writes_its_data_and_says_why_there_are_no_plots(tmp_path, monkeypatch, capsys):
    """The README's `ftqp simulate --scenario paper` after `pip install .` (no sim extra): results, no figures."""
    from ftqp.commands import simulate as command

    monkeypatch.setattr(command, "have_matplotlib", lambda: False)
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "panda-limits", "--dt", "0.01", "--quiet", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err == ("ftqp simulate: note: no plots, matplotlib is not installed (pip install 'ftqp[sim]'; "
                   "--no-plots silences this)\n")
    assert sorted(p.name for p in out.iterdir()) == ["metadata.json", "metrics.json", "timeseries.csv",
                                                     "timeseries.npz"]
    assert json.loads((out / "metrics.json").read_text())["limit_violations"] > 0  # compensate breaks them


def test_without_matplotlib_a_refused_run_prints_its_error_alone(tmp_path, monkeypatch, capsys):
    """A second `ftqp simulate` into the same folder (no sim extra): the error, not the plots' note before it."""
    from ftqp.commands import simulate as command

    monkeypatch.setattr(command, "have_matplotlib", lambda: False)
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    assert main(["simulate", "--scenario", "panda-limits", "--dt", "0.01", "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ftqp simulate: error: output directory") and "note" not in err


def test_the_plots_module_without_matplotlib_is_a_missing_extra_error(monkeypatch):
    import importlib
    import sys

    from ftqp.errors import MissingExtraError

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # what an install without the sim extra sees
    monkeypatch.delitem(sys.modules, "ftqp.simulation.plots", raising=False)
    with pytest.raises(MissingExtraError, match=r'needs matplotlib, the sim extra \(pip install "ftqp\[sim\]"\)'):
        importlib.import_module("ftqp.simulation.plots")

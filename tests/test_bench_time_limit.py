"""`ftqp bench --time-limit SECONDS`: the solver comparison's per-problem guard, settable and checked."""

from __future__ import annotations

import csv
import gzip

import pytest

from ftqp.cli import main


def test_a_time_limit_too_short_for_any_solve_records_timeouts_then_skips(tmp_path):
    """The limit reaches the watcher: at 1 us every problem times out, two per family, the rest skipped."""
    out = tmp_path / "bench"
    argv = ["bench", "--quick", "--solvers", "daqp", "--skip", "throughput", "overhead", "simulation",
            "--no-progress", "--time-limit", "1e-6", "--out", str(out)]
    assert main(argv) == 0
    with gzip.open(out / "results.csv.gz", "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(r["success"] == "False" for r in rows)
    statuses = {r["status"].split(":")[0] for r in rows}
    assert statuses == {"timeout", "skipped"}
    by_family: dict[str, set] = {}
    for r in rows:
        by_family.setdefault(r["family"], set()).add(r["problem"] if r["status"].startswith("timeout") else None)
    assert all(len(problems - {None}) <= 2 for problems in by_family.values())
    assert "--time-limit 1e-06" in (out / "REPORT.md").read_text()


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "soon"])
def test_a_bad_time_limit_is_one_line_and_writes_nothing(value, tmp_path, capsys):
    out = tmp_path / "bench"
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "--quick", "--time-limit", value, "--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("ftqp bench: error: argument --time-limit: ") and value in err
    assert not out.exists()


def test_an_interrupted_report_leaves_the_previous_one_whole(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the report is written (its table done, its plot not): the previous set stays, byte for byte."""
    from benchmarks import report

    out = tmp_path / "bench"
    argv = ["bench", "--quick", "--solvers", "daqp", "--skip", "throughput", "overhead", "simulation",
            "--no-progress", "--out", str(out), "--time-limit"]
    assert main([*argv, "1e-6"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(before) == {"REPORT.md", "results.csv.gz", "time_vs_joints.png"}

    def interrupted(rows, path, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "plot_time_vs_joints", interrupted)
    assert main([*argv, "2e-6"]) == 130
    assert capsys.readouterr().err.endswith("ftqp bench: interrupted\n")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no .part file left either


def test_ctrl_c_in_the_solver_comparison_is_one_line_and_leaves_no_folder_or_process(tmp_path):
    """Ctrl-C reaches the process group: the solver processes stay quiet, the parent prints one line."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "ftqp", "bench", "--quick", "--solvers", "daqp", "osqp", "--skip", "throughput",
           "overhead", "simulation", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=root, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "TQDM_DISABLE": "1"})
    lines = []
    for line in proc.stderr:  # "[bench] solver comparison: ..." once the solver processes run
        lines.append(line)
        if "solver comparison" in line:
            break
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    rest = proc.stderr.read()
    proc.wait(timeout=60)
    if proc.returncode == 130:
        assert rest == "ftqp bench: interrupted\n", rest
        assert not out.exists()
    else:
        assert proc.returncode == 0  # the machine finished the comparison before the signal
    assert subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True).stdout == b""


def test_the_solver_processes_leave_ctrl_c_to_the_parent(monkeypatch):
    """The deterministic half of the test above: a solver process ignores SIGINT (its parent kills it)."""
    import signal

    from benchmarks import run

    class Conn:
        def close(self):
            pass

    monkeypatch.setattr(signal, "signal", lambda sig, handler: calls.append((sig, handler)))
    calls = []
    run._worker(Conn(), [], "daqp", "polished", 0, 1)
    assert calls == [(signal.SIGINT, signal.SIG_IGN)]

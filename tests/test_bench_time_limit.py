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

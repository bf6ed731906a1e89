"""`ftqp atlas` options that Dask, the store or the plots would otherwise reject with a traceback."""

from __future__ import annotations

import pytest

pytest.importorskip("dask")
pytest.importorskip("zarr")
pytest.importorskip("pyarrow")

from ftqp.cli import main

BASE = ["--samples", "40", "--no-progress", "--rows", "xy"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--chunk-size", "0"], "--chunk-size must be at least 1, got 0"),
        (["--workers", "0"], "--workers must be at least 1, got 0"),
        (["--workers", "-1", "--scheduler", "local"], "--workers must be at least 1, got -1"),
        (["--timeout", "nan", "--scheduler", "tcp://127.0.0.1:9"], "--timeout must be a positive number of seconds"),
        (["--timeout", "-1", "--scheduler", "tcp://127.0.0.1:9"], "--timeout must be a positive number of seconds"),
        (["--measures", "velocity_limits", "--qd-max", "nan"], "--qd-max must be positive, finite rad/s"),
        (["--measures", "velocity_limits", "--qd-max", "1,2,0,1,1"], "--qd-max must be positive, finite rad/s"),
    ],
)
def test_bad_run_options_are_one_line_and_write_no_store(tmp_path, capsys, extra, message):
    out = tmp_path / "a.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE, *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ftqp atlas: error: ") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_an_empty_out_asks_for_a_store_instead_of_naming_the_current_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["atlas", "paper_planar5", "--out", "", *BASE]) == 1
    err = capsys.readouterr().err
    assert err == "ftqp atlas: error: give --samples N and --out STORE (or `ftqp atlas show STORE`)\n"
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    out = tmp_path_factory.mktemp("atlas") / "planar.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE]) == 0
    return out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--thresholds", "0.2,nan"], "--thresholds must be finite numbers"),
        (["--plots", "/proc/no/such/dir"], "--plots: cannot create output directory '/proc/no/such/dir': "),
    ],
)
def test_bad_show_options_are_one_line(store, tmp_path, capsys, extra, message):
    capsys.readouterr()
    assert main(["atlas", "show", str(store), *extra]) == 1
    captured = capsys.readouterr()
    assert captured.err.startswith("ftqp atlas show: error: ") and message in captured.err
    assert captured.err.count("\n") == 1 and captured.out == ""


def test_plots_into_a_new_nested_folder(store, tmp_path, capsys):
    plots = tmp_path / "a" / "b"
    assert main(["atlas", "show", str(store), "--plots", str(plots)]) == 0
    assert sorted(p.name for p in plots.iterdir()) == ["fractions.png", "histograms.png", "workspace.png"]


def test_without_tqdm_the_atlas_runs_with_no_bar_and_a_bar_asked_for_is_refused_first(tmp_path, monkeypatch, capsys):
    """The atlas extra does not install tqdm (the sim extra's): no bar then, not a traceback."""
    import sys

    from ftqp import models
    from ftqp.atlas import open_atlas, run_atlas
    from ftqp.errors import MissingExtraError

    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setattr("ftqp.atlas.run._has_tqdm", lambda: False)
    out = tmp_path / "a.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), "--samples", "40", "--rows", "xy"]) == 0
    assert open_atlas(out).complete and capsys.readouterr().err == ""
    with pytest.raises(MissingExtraError, match=r"progress bar needs tqdm, the sim extra"):
        run_atlas(models.paper_planar5(), tmp_path / "b.zarr", samples=40, rows="xy", progress=True)
    assert not (tmp_path / "b.zarr").exists()

"""`ftqp atlas` and `ftqp atlas show` end to end, and their refusals of bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("dask")
pytest.importorskip("zarr")
pytest.importorskip("pyarrow")

from ftqp.atlas import open_atlas
from ftqp.cli import main

BASE = ["--samples", "600", "--chunk-size", "128", "--no-progress", "--rows", "xy", "--faults", "2",
        "--measures", "relative_manipulability,jump,manipulability"]


def test_atlas_then_show_reports_what_the_store_holds(tmp_path, capsys):
    out = tmp_path / "planar.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE]) == 0
    assert "600 configurations, 5 chunks, 5 computed" in capsys.readouterr().out
    assert main(["atlas", "show", str(out), "--json", "--thresholds", "0.2,0.5", "--plots", str(tmp_path / "p")]) == 0
    report = json.loads(capsys.readouterr().out)
    rel = open_atlas(out)["relative_manipulability"]
    sets = open_atlas(out).fault_sets
    assert report["configurations"] == 600 and report["missing_chunks"] == 0
    for f, row in enumerate(report["faults"]):
        assert tuple(row["locked"]) == sets[f]
        assert row["min"] == pytest.approx(rel[:, f].min()) and row["mean"] == pytest.approx(rel[:, f].mean())
        assert row["above"] == pytest.approx([(rel[:, f] >= 0.2).mean(), (rel[:, f] >= 0.5).mean()])
    pairs = [f for f, S in enumerate(sets) if len(S) == 2]
    assert report["worst_above"]["2"] == pytest.approx([(rel[:, pairs].min(axis=1) >= t).mean() for t in (0.2, 0.5)])
    assert sorted(p.rsplit("/", 1)[1] for p in report["plots"]) == ["fractions.png", "histograms.png", "workspace.png"]
    assert main(["atlas", "show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "relative manipulability per fault set" in text and "zero jump" in text
    # The same command again resumes: nothing left to compute.
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE]) == 0
    assert "0 computed now (already complete)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--faults", "5"], "fault-set size must be in 1..4"),
        (["--samples", "0"], "at least 1"),
        (["--scheduler", "tcp://127.0.0.1:9", "--timeout", "1"], "cannot reach the Dask scheduler"),
        (["--measures", "relative_manipulability,bogus"], "unknown measures"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "a.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE, *extra]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_store_of_another_arm_is_refused_then_overwritten(tmp_path, capsys):
    out = tmp_path / "a.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE]) == 0
    before = open_atlas(out)["relative_manipulability"]
    args = ["atlas", "paper_spatial5", "--out", str(out), *BASE]
    assert main(args) == 1
    assert "arm name: store has 'paper_planar5', asked for 'paper_spatial5'" in capsys.readouterr().err
    np.testing.assert_array_equal(open_atlas(out)["relative_manipulability"], before)
    assert main([*args, "--overwrite"]) == 0
    assert open_atlas(out).meta["arm"]["name"] == "paper_spatial5"
    assert main(["atlas", "show", str(tmp_path / "nothing")]) == 1
    assert f"{tmp_path / 'nothing'} is not an atlas store: no such file or directory" in capsys.readouterr().err
    assert main(["atlas", "show", str(tmp_path)]) == 1
    assert capsys.readouterr().err == f"ftqp atlas show: error: {tmp_path} is not an atlas store\n"


def test_workspace_map_cells_hold_the_best_worst_case_of_their_configurations(tmp_path):
    from ftqp.atlas.report import workspace_maps

    out = tmp_path / "planar.zarr"
    assert main(["atlas", "paper_planar5", "--out", str(out), *BASE]) == 0
    atlas = open_atlas(out)
    singles = np.array([f for f, S in enumerate(atlas.fault_sets) if len(S) == 1])
    [(_, ea, eb, grid)] = workspace_maps(atlas, "relative_manipulability", singles, cells=7)
    worst = atlas["relative_manipulability"][:, singles].min(axis=1)
    pos = atlas["position"]
    for i in range(7):
        for j in range(7):
            inside = ((pos[:, 0] >= ea[i]) & ((pos[:, 0] < ea[i + 1]) | (i == 6))
                      & (pos[:, 1] >= eb[j]) & ((pos[:, 1] < eb[j + 1]) | (j == 6)))
            expected = worst[inside].max() if inside.any() else np.nan
            np.testing.assert_equal(grid[i, j], expected)

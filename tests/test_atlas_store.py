"""Atlas stores on Dask: equal to a serial computation, resumable, and refusing bad input cleanly."""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask")
pytest.importorskip("distributed")
pytest.importorskip("zarr")
pytest.importorskip("pyarrow")

from ftqp import models
from ftqp.atlas import Sampler, Task, compute_chunk, open_atlas, run_atlas
from ftqp.atlas import store as atlas_store
from ftqp.errors import ClusterError, InputError, StoreError, StoreMismatchError

MEASURES = ("relative_manipulability", "jump", "velocity_limits", "manipulability", "dexterity")
SMALL = {"samples": 1000, "chunk_size": 128, "measures": MEASURES, "max_faults": 2, "rows": "xyz",
         "sampler": "sobol", "seed": 7, "progress": False}


def _arrays(path):
    atlas = open_atlas(path)
    names = ["q", "position", *(name for name, _, _ in atlas.meta["outputs"])]
    return {name: atlas[name] for name in names}


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def _serial(arm, task, count, chunk):
    """The atlas computed chunk by chunk in this process, without Dask or zarr."""
    parts = [compute_chunk(arm, task, Sampler.SOBOL, count, 7, chunk, count, i) for i in range(-(-count // chunk))]
    out = {"q": np.vstack([q for q, _ in parts])}
    for name in parts[0][1]:
        out[name] = np.concatenate([v[name] for _, v in parts])
    return out


def test_two_worker_local_cluster_equals_serial_computation(tmp_path):
    distributed = pytest.importorskip("distributed")
    arm = models.panda()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl, set_as_default=False) as client:
        run = run_atlas(arm, tmp_path / "a.zarr", scheduler=client, **SMALL)
        assert len(client.scheduler_info()["workers"]) == 2
    assert run.computed == run.chunks == 8 and run.configurations == 1000
    stored = _arrays(tmp_path / "a.zarr")
    task = Task(rows="xyz", max_faults=2, measures=MEASURES).checked(arm)
    serial = _serial(arm, task, 1000, 128)
    for name, value in stored.items():
        np.testing.assert_array_equal(value, serial[name], err_msg=name)
    summary = open_atlas(tmp_path / "a.zarr").summary()
    assert summary.num_rows == 1000
    sizes = np.array([len(S) for S in task.fault_sets])
    np.testing.assert_array_equal(summary["worst_relative_manipulability_r2"].to_numpy(),
                                  serial["relative_manipulability"][:, sizes == 2].min(axis=1))


def test_interrupted_run_resumes_to_the_uninterrupted_store(tmp_path, monkeypatch):
    arm = models.panda()
    run_atlas(arm, tmp_path / "whole.zarr", **SMALL)
    real = atlas_store.write_chunk
    calls = []

    def dying_write(path, index, q, values):
        calls.append(index)
        if len(calls) == 4:
            # Half a chunk written, then the process is interrupted: its done flag stays unset.
            import zarr
            zarr.open_group(str(path), mode="r+")["q"][index * 128:(index + 1) * 128] = q
            raise KeyboardInterrupt
        real(path, index, q, values)

    monkeypatch.setattr(atlas_store, "write_chunk", dying_write)
    with pytest.raises(KeyboardInterrupt):
        run_atlas(arm, tmp_path / "resumed.zarr", workers=1, **SMALL)
    monkeypatch.setattr(atlas_store, "write_chunk", real)
    partial = open_atlas(tmp_path / "resumed.zarr")
    missing = partial.missing
    assert 0 < missing.size < 8 and not partial.complete
    rerun = run_atlas(arm, tmp_path / "resumed.zarr", **SMALL)
    assert rerun.computed == missing.size
    _assert_same(_arrays(tmp_path / "whole.zarr"), _arrays(tmp_path / "resumed.zarr"))
    assert run_atlas(arm, tmp_path / "resumed.zarr", **SMALL).computed == 0


def test_store_of_another_atlas_is_refused_naming_the_difference(tmp_path):
    run_atlas(models.panda(), tmp_path / "a.zarr", **SMALL)
    before = _arrays(tmp_path / "a.zarr")
    with pytest.raises(StoreMismatchError, match="arm name: store has 'panda', asked for 'iiwa7'"):
        run_atlas(models.iiwa7(), tmp_path / "a.zarr", **SMALL)
    with pytest.raises(StoreMismatchError, match="measures"):
        run_atlas(models.panda(), tmp_path / "a.zarr", **{**SMALL, "measures": ("dexterity",)})
    _assert_same(before, _arrays(tmp_path / "a.zarr"))
    run = run_atlas(models.iiwa7(), tmp_path / "a.zarr", overwrite=True, **SMALL)
    assert run.computed == 8 and open_atlas(tmp_path / "a.zarr").meta["arm"]["name"] == "iiwa7"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "keep.txt").write_text("not an atlas")
    with pytest.raises(StoreError, match="not an atlas store"):
        run_atlas(models.panda(), tmp_path / "other", overwrite=True, **SMALL)
    assert (tmp_path / "other" / "keep.txt").exists()


def test_bad_input_fails_before_anything_is_written(tmp_path):
    arm = models.panda()
    out = tmp_path / "a.zarr"
    with pytest.raises(InputError, match="fault-set size"):
        run_atlas(arm, out, **{**SMALL, "max_faults": 7})
    with pytest.raises(InputError, match="at least 1"):
        run_atlas(arm, out, **{**SMALL, "samples": 0})
    for bad in ({"workers": -1}, {"workers": 0}, {"scheduler": "local", "workers": -1},
                {"scheduler": "tcp://127.0.0.1:9", "timeout": float("nan")}, {"timeout": 0}):
        with pytest.raises(InputError, match=r"workers|timeout"):
            run_atlas(arm, out, **{**SMALL, **bad})
    t0 = time.perf_counter()
    with pytest.raises(ClusterError, match="cannot reach"):
        run_atlas(arm, out, scheduler="tcp://127.0.0.1:9", timeout=1.0, **SMALL)
    assert time.perf_counter() - t0 < 10
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_read_only_directory_is_refused(tmp_path):
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
    elif os.path.isdir("/sys/kernel"):
        ro = Path("/sys/kernel")  # root may write anywhere but here: sysfs refuses new directories
    else:
        pytest.skip("no read-only directory available to root on this system")
    try:
        with pytest.raises(StoreError, match="read-only"):
            run_atlas(models.panda(), ro / "a.zarr", **SMALL)
        assert not (ro / "a.zarr").exists()
        assert not [p for p in ro.iterdir() if "a.zarr" in p.name]
    finally:
        if ro.is_relative_to(tmp_path):
            ro.chmod(0o755)


def test_disk_full_is_a_store_error_and_leaves_a_resumable_store(tmp_path, monkeypatch):
    arm = models.panda()
    import pyarrow.parquet as pq

    calls = []
    original = pq.write_table

    def full_disk(table, where, *args, **kwargs):
        calls.append(where)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(table, where, *args, **kwargs)

    monkeypatch.setattr(pq, "write_table", full_disk)
    with pytest.raises(StoreError, match="disk is full"):
        run_atlas(arm, tmp_path / "a.zarr", workers=1, **SMALL)
    monkeypatch.setattr(pq, "write_table", original)
    assert not open_atlas(tmp_path / "a.zarr").complete
    run_atlas(arm, tmp_path / "a.zarr", **SMALL)
    run_atlas(arm, tmp_path / "b.zarr", **SMALL)
    _assert_same(_arrays(tmp_path / "a.zarr"), _arrays(tmp_path / "b.zarr"))


def test_sigint_leaves_a_valid_store_that_the_same_command_finishes(tmp_path):
    import signal
    import subprocess
    import sys

    import zarr

    out = tmp_path / "a.zarr"
    cmd = [sys.executable, "-m", "ftqp", "atlas", "panda", "--samples", "8192", "--chunk-size", "256",
           "--measures", "relative_manipulability,jump,dexterity", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "done").exists() and zarr.open_group(str(out), mode="r")["done"][:].sum() >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    atlas = open_atlas(out)
    if proc.returncode == 0:
        assert atlas.complete  # the machine finished before the signal
    else:
        assert proc.returncode == 130 and err.count("\n") == 1 and "interrupted" in err and "rerun" in err
        assert 0 < atlas.missing.size < 32
    missing = atlas.missing
    subprocess.run(cmd, check=True, capture_output=True)
    atlas = open_atlas(out)
    assert atlas.complete
    task = Task(rows="full", measures=("relative_manipulability", "jump", "dexterity")).checked(models.panda())
    for i in {0, 31, *missing[:2].tolist()}:
        q, values = compute_chunk(models.panda(), task, Sampler.UNIFORM, 8192, 0, 256, 8192, i)
        rows = slice(i * 256, (i + 1) * 256)
        np.testing.assert_array_equal(atlas.group["q"][rows], q)
        for name in ("relative_manipulability", "dexterity", "jump_norm", "zero_jump"):
            np.testing.assert_array_equal(atlas.group[name][rows], values[name], err_msg=name)

"""Saving a run: time series (NPZ and CSV), settings (``metadata.json``) and ``metrics.json``.

Every file is written to a temporary name in the output directory and then
renamed with :func:`os.replace`, which is atomic on POSIX and Windows: a
crash, a full disk or an exception while writing leaves no half-written result
file under its final name, only nothing (or the previous complete file), and
no output directory that the failed call created.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

import ftqp
from ftqp._output import atomic_write, check_output_dir, output_dir, staged_files

from .results import SimulationResult


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


def write_json(path, data: dict) -> Path:
    """Atomically write ``data`` as indented JSON (NaN and inf become null)."""
    return atomic_write(path, lambda f: json.dump(_jsonable(data), f, indent=2, sort_keys=False))


def time_series(res: SimulationResult) -> dict[str, np.ndarray]:
    """The run's arrays by name (SI units; see :class:`SimulationResult`)."""
    return {
        "t": res.t,
        "x_ref": res.x_ref,
        "xd_ref": res.xd_ref,
        "q_healthy": res.q_healthy,
        "qd_healthy": res.qd_healthy,
        "x_healthy": res.x_healthy,
        "xd_healthy": res.xd_healthy,
        "q": res.q,
        "qd": res.qd,
        "x": res.x,
        "xd": res.xd,
        "xd_actual": res.xd_actual,
        "xd_actual_healthy": res.xd_actual_healthy,
        "locked_mask": res.locked_mask,
        "sigma_min_reduced": res.sigma_min_reduced,
        "controller_time": res.controller_time,
    }


def _csv_columns(series: dict[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    names, cols = [], []
    axes = "xyz"
    for key, arr in series.items():
        arr = np.asarray(arr, dtype=float)
        if arr.ndim == 1:
            names.append(key)
            cols.append(arr[:, None])
        else:
            width = arr.shape[1]
            suffix = axes if key.startswith("x") and width == 3 else [str(i + 1) for i in range(width)]
            names.extend(f"{key}_{s}" for s in suffix)
            cols.append(arr)
    return names, np.hstack(cols)


def metrics_dict(res: SimulationResult, scenario: str) -> dict[str, Any]:
    """The content of ``metrics.json``."""
    m = res.metrics
    d = {"scenario": scenario, "controller": res.controller, "dt": res.dt, "nominal": res.nominal,
         "feedback": res.feedback}
    d.update(m.to_dict())
    d.update({"extra": res.extra})
    return d


def _arm_dict(arm) -> dict[str, Any]:
    """The arm's model: its DH table, or the URDF chain's frames (docs/models.md)."""
    out: dict[str, Any] = {"name": arm.name, "n": arm.n, "joint_names": list(arm.joint_names),
                           "joint_types": arm.joint_types}
    if isinstance(arm, ftqp.DHArm):
        out.update(convention=arm.convention, a=arm.a, alpha=arm.alpha, d=arm.d, offset=arm.offset)
    else:
        out.update(base_frame=getattr(arm, "base_frame", None), tip_frame=getattr(arm, "tip_frame", None))
    out.update(q_min=arm.q_min, q_max=arm.q_max, qd_max=arm.qd_max, qdd_max=arm.qdd_max)
    return out


def metadata_dict(res: SimulationResult, scenario: str, settings: dict | None = None) -> dict[str, Any]:
    """The run's settings, for ``metadata.json``."""
    arm = res.arm
    traj = res.trajectory
    return {
        "scenario": scenario,
        "ftqp_version": ftqp.__version__,
        "numpy_version": np.__version__,
        "arm": _arm_dict(arm),
        "trajectory": {"type": type(traj).__name__, "duration_s": traj.duration, "start_m": traj.start,
                       "end_m": traj.end},
        "q0": res.q_healthy[0],
        "faults": [{"joint": f.joint + 1, "time": f.time} for f in res.faults],
        "joints_numbered": "1..n (1-based) in this file",
        "controller": res.controller,
        "dt": res.dt,
        "steps": res.steps,
        "feedback": res.feedback,
        "nominal": res.nominal,
        "settings": settings or {},
        "files": {"timeseries.npz": "arrays by name, SI units (s, m, rad, m/s, rad/s)",
                  "timeseries.csv": "the same, one column per component, every settings.csv_stride-th sample"},
    }


CSV_MAX_ROWS = 10_001
"""Longest CSV written by :func:`save_result`; longer runs keep every ``stride``-th sample there."""


def csv_stride(steps: int, max_rows: int = CSV_MAX_ROWS) -> int:
    """Sample stride of the CSV file: 1 up to ``max_rows`` samples (the NPZ always has every sample)."""
    return max(1, -(-steps // max_rows))


def save_result(res: SimulationResult, out_dir, scenario: str = "custom", settings: dict | None = None,
                csv_file: bool = True, csv_max_rows: int = CSV_MAX_ROWS) -> dict[str, Path]:
    """Save a run in ``out_dir``: timeseries.npz (and .csv), metadata.json, metrics.json.

    The NPZ file holds every sample; the CSV file at most ``csv_max_rows``
    rows (every ``csv_stride``-th sample, recorded in ``metadata.json``), so
    that case III at ``dt = 1 ms`` gives a 7 MB rather than a 65 MB text file.
    Returns the written paths by name. The files are renamed into place
    together: a failure or Ctrl-C leaves the previous set (or none, and no
    folder this call made); an ``OSError`` (a full disk, no permission) is an
    :class:`~ftqp.errors.OutputError`.
    """
    check_output_dir(out_dir)
    names = ["timeseries.npz", *(["timeseries.csv"] if csv_file else []), "metadata.json", "metrics.json"]
    with output_dir(out_dir) as out, staged_files(out, names) as parts:
        _save_result(res, parts, scenario, settings, csv_file, csv_max_rows)
    return {name: out / name for name in names}


def _save_result(res, parts: dict[str, Path], scenario, settings, csv_file, csv_max_rows) -> None:
    series = time_series(res)
    stride = csv_stride(res.steps, csv_max_rows)
    settings = {**(settings or {}), "csv_stride": stride if csv_file else None}

    def npz(f):
        np.savez_compressed(f, **series)

    atomic_write(parts["timeseries.npz"], npz, binary=True)
    if csv_file:
        names, table = _csv_columns(series)
        table = table[::stride]

        def write_csv(f):
            buf = io.StringIO()
            np.savetxt(buf, table, delimiter=",", fmt="%.10g")
            csv.writer(f).writerow(names)
            f.write(buf.getvalue())

        atomic_write(parts["timeseries.csv"], write_csv)
    write_json(parts["metadata.json"], metadata_dict(res, scenario, settings))
    write_json(parts["metrics.json"], metrics_dict(res, scenario))


__all__ = ["atomic_write", "check_output_dir", "metadata_dict", "metrics_dict", "save_result",
           "time_series", "write_json"]

"""The zarr store of an atlas: layout, metadata, chunk writes and resumption (docs/atlas.md).

Layout of ``STORE/`` (a zarr v3 group):

- ``q`` (N, n) and ``position`` (N, 3): the configurations (rad or m) and the
  end-effector positions (m);
- one array per measure output (:data:`ftqp.atlas.measures.OUTPUTS`), (N,) or (N, F)
  with F the fault sets of the metadata, in the order of ``fault_sets``;
- ``done`` (number of chunks,): a chunk is complete once its flag is set, which
  happens after all its arrays and its summary are written;
- ``summary/part-NNNNNN.parquet``: one row per configuration of a chunk (``summary``
  is an empty zarr group that holds them);
- the group attribute ``ftqp_atlas``: the arm, the task, the sampling, the measure
  definitions, the fault sets (1-based) and the ftqp version.
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._output import atomic_write, check_output_dir, output_dir
from ..errors import InputError, MissingExtraError, OutputError, StoreError, StoreMismatchError
from .measures import MEASURES, Task

FORMAT = 1
"""Version of the store layout."""

ATTR = "ftqp_atlas"

FINGERPRINT_CONFIGS = 3
"""Fixed configurations whose Jacobians (and positions) identify an arm in the metadata."""


def missing_extra(exc: ImportError) -> MissingExtraError:
    return MissingExtraError(f"atlases need the atlas extra (pip install \"ftqp[atlas]\"): {exc}")


def _zarr():
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise missing_extra(exc) from None
    return zarr


def describe_arm(arm, task: Task) -> dict:
    """The arm as the metadata records it: name, joints and a fingerprint of its kinematics.

    The fingerprint hashes the Jacobians and positions at fixed configurations,
    so any arm with the ``jacobian`` interface is identified, DH or not.
    """
    rng = np.random.default_rng(20120101)
    q = rng.uniform(-1.0, 1.0, (FINGERPRINT_CONFIGS, arm.n))
    J = np.asarray(arm.jacobian(q, frame="base", rows="full"))
    digest = hashlib.sha256(np.round(J, 10).tobytes()).hexdigest()[:16]
    lim = {k: (None if getattr(arm, k, None) is None else np.asarray(getattr(arm, k)).round(12).tolist())
           for k in ("q_min", "q_max", "qd_max")}
    return {"name": getattr(arm, "name", "") or type(arm).__name__, "n": int(arm.n),
            "class": type(arm).__name__, "fingerprint": digest, **lim}


def metadata(arm, task: Task, sampler: str, samples: int, count: int, seed: int, chunk_size: int) -> dict:
    """The ``ftqp_atlas`` attribute of a new store (everything that determines its values)."""
    from .. import __version__

    return {
        "format": FORMAT,
        "arm": describe_arm(arm, task),
        "task": {"rows": task.rows if isinstance(task.rows, str) else list(task.rows), "frame": task.frame,
                 "max_faults": task.max_faults, "direction": None if task.direction is None else list(task.direction),
                 "speed": task.speed, "qd_max": None if task.qd_max is None else list(task.qd_max)},
        "measures": {name: MEASURES[name] for name in task.measures},
        "outputs": [list(o) for o in task.outputs()],
        "fault_sets": [[k + 1 for k in S] for S in task.fault_sets],
        "sampling": {"sampler": sampler, "samples": int(samples), "count": int(count), "seed": int(seed),
                     "chunk_size": int(chunk_size)},
        "ftqp_version": __version__,
    }


def _differences(old: dict, new: dict) -> list[str]:
    """What differs between two metadata records, by name (the version is not compared)."""
    out = []
    if old.get("format") != new["format"]:
        return [f"store format {old.get('format')} (this ftqp writes {new['format']})"]
    for key in ("arm", "task", "sampling"):
        for field in sorted(set(old[key]) | set(new[key])):
            a, b = old[key].get(field), new[key].get(field)
            if a != b:
                out.append(f"{key} {field}: store has {a!r}, asked for {b!r}")
    if sorted(old["measures"]) != sorted(new["measures"]):
        out.append(f"measures: store has {sorted(old['measures'])}, asked for {sorted(new['measures'])}")
    return out


def _check_writable(parent: Path) -> None:
    if not parent.exists():
        try:
            check_output_dir(parent)  # creatable: made by prepare, and removed again if the store is not created
        except InputError as exc:
            raise StoreError(f"cannot create the atlas store: {exc}") from None
        return
    if not parent.is_dir():
        raise StoreError(f"cannot create the atlas store: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise StoreError(f"cannot create the atlas store: {parent} is read-only")


def _as_store_error(exc: OSError, path: Path) -> StoreError:
    while isinstance(exc, OutputError) and isinstance(exc.__cause__, OSError):
        exc = exc.__cause__  # atomic_write's, raised from the OSError that says why
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        reason = "the disk is full"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        reason = f"the location is read-only ({exc.strerror})"
    else:
        reason = exc.strerror or str(exc)
    return StoreError(f"cannot write the atlas store {path}: {reason}")


def read_metadata(path: Path) -> dict | None:
    """The ``ftqp_atlas`` attribute of the store at ``path``, or None if it is not an atlas store."""
    zarr = _zarr()
    if not (path / "zarr.json").is_file():
        return None
    try:
        group = zarr.open_group(str(path), mode="r")
    except Exception:
        return None
    return dict(group.attrs.get(ATTR) or {}) or None


MOSTLY_ZERO = frozenset({"jump_norm"})
"""Double outputs that are zero almost everywhere (no jump wherever ``J_H`` keeps full rank)."""


def _compressors(name: str, dtype: str):
    """Flags and mostly-zero arrays compress (zarr's default zstd); other doubles are stored raw.

    Sampled configurations and measures are full-entropy doubles: zstd saved 4 %
    of their bytes and tripled the time of a chunk's write (docs/atlas.md).
    """
    return "auto" if dtype == "bool" or name in MOSTLY_ZERO else None


def _create(path: Path, meta: dict, arm_n: int) -> None:
    """Create the store in a sibling directory, then rename it into place (never half-created)."""
    zarr = _zarr()
    count, C = meta["sampling"]["count"], meta["sampling"]["chunk_size"]
    F = len(meta["fault_sets"])
    tmp = path.with_name(f".{path.name}.creating-{os.getpid()}")
    try:
        group = zarr.open_group(str(tmp), mode="w", attributes={ATTR: meta})
        group.create_array("q", shape=(count, arm_n), chunks=(C, arm_n), dtype="f8", fill_value=np.nan,
                           compressors=None)
        group.create_array("position", shape=(count, 3), chunks=(C, 3), dtype="f8", fill_value=np.nan,
                           compressors=None)
        for name, kind, dtype in meta["outputs"]:
            shape, chunks = ((count,), (C,)) if kind == "config" else ((count, F), (C, F))
            fill = np.nan if dtype == "f8" else False
            group.create_array(name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
                               compressors=_compressors(name, dtype),
                               dimension_names=("config",) if kind == "config" else ("config", "fault"))
        group.create_array("done", shape=(n_chunks(meta),), chunks=(1,), dtype="bool", fill_value=False)
        # A zarr group of its own, so that zarr recognises the directory; it holds Parquet files only.
        group.create_group("summary", attributes={"parts": "summary/part-NNNNNN.parquet, one per chunk"})
        os.replace(tmp, path)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _as_store_error(exc, path) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def n_chunks(meta: dict) -> int:
    s = meta["sampling"]
    return -(-s["count"] // s["chunk_size"])


def prepare(path, meta: dict, arm_n: int, overwrite: bool) -> Path:
    """Create the store at ``path``, or check that the one there matches ``meta``.

    An existing store of a different arm, task or sampling is refused (the
    differences named) unless ``overwrite``; a directory that is not an atlas
    store is never overwritten.
    """
    path = Path(path).expanduser().absolute()
    if path.exists():
        old = read_metadata(path)
        if old is None:
            if path.is_dir() and not any(path.iterdir()):
                path.rmdir()
            else:
                raise StoreError(f"{path} exists and is not an atlas store: choose another output path")
        else:
            diff = _differences(old, meta)
            if not diff:
                return path
            if not overwrite:
                raise StoreMismatchError(
                    f"{path} holds a different atlas ({'; '.join(diff)}): pass overwrite (--overwrite) to replace it")
            shutil.rmtree(path)
    _check_writable(path.parent)
    with output_dir(path.parent):
        _create(path, meta, arm_n)
    return path


def missing_chunks(path: Path) -> np.ndarray:
    """Indices of the chunks whose ``done`` flag is not set."""
    group = _zarr().open_group(str(path), mode="r")
    return np.flatnonzero(~group["done"][:])


WORST = {"relative_manipulability": "min", "dexterity": "min", "post_manipulability": "min",
         "jump_norm": "max", "max_task_speed": "min", "zero_jump": "all", "within_limits": "all"}
"""How each per-fault output is reduced to the worst case over the fault sets of one size."""


def summary_columns(meta: dict, values: dict, q: np.ndarray) -> dict[str, np.ndarray]:
    """One row per configuration: q (1-based names), position, per-config outputs, worst cases by size."""
    cols = {f"q{j + 1}": q[:, j] for j in range(q.shape[1])}
    cols.update({axis: values["position"][:, i] for i, axis in enumerate("xyz")})
    sizes = np.array([len(S) for S in meta["fault_sets"]])
    for name, kind, _ in meta["outputs"]:
        v = values[name]
        if kind == "config":
            cols[name] = v
            continue
        reduce = {"min": np.min, "max": np.max, "all": np.all}[WORST[name]]
        for k in np.unique(sizes):
            cols[f"worst_{name}_r{k}"] = reduce(v[:, sizes == k], axis=1)
    return cols


def write_chunk(path: Path, index: int, q: np.ndarray, values: dict) -> None:
    """Write chunk ``index`` (arrays, then its summary, then its ``done`` flag)."""
    zarr = _zarr()
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover
        raise missing_extra(exc) from None
    try:
        group = zarr.open_group(str(path), mode="r+")
        meta = dict(group.attrs[ATTR])
        C = meta["sampling"]["chunk_size"]
        rows = slice(index * C, index * C + q.shape[0])
        group["q"][rows] = q
        group["position"][rows] = values["position"]
        for name, _, _ in meta["outputs"]:
            group[name][rows] = values[name]
        table = pa.table({"config": np.arange(rows.start, rows.stop), **summary_columns(meta, values, q)})
        part = path / "summary" / f"part-{index:06d}.parquet"
        # Dictionaries of unique floats cost 10x the write. No fsync: after a crash the chunk is computed
        # again, its done flag being set after this file.
        atomic_write(part, lambda f: pq.write_table(table, f, use_dictionary=False), binary=True, fsync=False)
        group["done"][index] = True
    except OSError as exc:
        raise _as_store_error(exc, path) from None


@dataclass(frozen=True)
class Atlas:
    """An atlas store opened for reading.

    Attributes
    ----------
    path : pathlib.Path
    meta : dict
        The ``ftqp_atlas`` metadata.
    group :
        The zarr group (``group["relative_manipulability"][...]`` reads values).
    """

    path: Path
    meta: dict
    group: object

    @property
    def fault_sets(self) -> list[tuple[int, ...]]:
        """The fault sets of the F axis, 1-based as in reports."""
        return [tuple(S) for S in self.meta["fault_sets"]]

    @property
    def missing(self) -> np.ndarray:
        """Chunks not yet computed."""
        return np.flatnonzero(~self.group["done"][:])

    @property
    def complete(self) -> bool:
        return self.missing.size == 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.group[name][...]

    def summary(self):
        """The per-configuration summary as a ``pyarrow.Table`` (completed chunks only), in order."""
        import pyarrow.parquet as pq

        parts = sorted((self.path / "summary").glob("part-*.parquet"))
        if not parts:
            raise InputError(f"{self.path} has no completed chunk yet")
        import pyarrow as pa

        return pa.concat_tables([pq.read_table(p) for p in parts])


def open_atlas(path) -> Atlas:
    """Open the atlas store at ``path`` for reading."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"path must be a path to an atlas store, got {path!r}")
    path = Path(path).expanduser().absolute()
    meta = read_metadata(path) if path.exists() else None
    if meta is None:
        raise InputError(f"{path} is not an atlas store" + ("" if path.exists() else ": no such file or directory"))
    return Atlas(path=path, meta=meta, group=_zarr().open_group(str(path), mode="r"))

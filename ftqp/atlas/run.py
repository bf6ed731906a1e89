"""Computing an atlas on Dask, chunk by chunk, into a zarr store that a rerun resumes.

The chunks still missing from the store form a ``dask.array`` of chunk indices
whose every block is one task: sample the chunk's configurations, evaluate the
measures (:func:`ftqp.atlas.evaluate`), write the chunk's arrays and summary,
then set its ``done`` flag. A task interrupted at any point leaves its flag
unset, so the store stays valid and a rerun computes exactly the chunks without
a flag. Tasks write disjoint chunks and need no lock.

Schedulers: ``None`` or ``"threads"`` (Dask's threaded scheduler, in process),
``"local"`` (a ``LocalCluster`` of worker processes), a scheduler address
(``"tcp://host:8786"``), or a ``distributed.Client``.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import count as whole_number
from ..errors import ClusterError, InputError, MissingExtraError, UnknownNameError
from . import store
from .measures import Task, evaluate
from .sampling import Sampler, as_sampler, sample, sample_count

DEFAULT_CHUNK = 1 << 15
"""Configurations per chunk: about a quarter of a second of work for a 7-joint arm,
few enough tasks for a 10^7 atlas, a few tens of MB per worker."""

CONNECT_TIMEOUT = 5.0
"""Seconds to wait for a scheduler address before giving up."""


@dataclass(frozen=True)
class AtlasRun:
    """What one call of :func:`run_atlas` did.

    Attributes
    ----------
    path : pathlib.Path
        The store.
    chunks : int
        Chunks of the whole atlas.
    computed : int
        Chunks computed by this call (the others were already done).
    configurations : int
        Configurations of the whole atlas.
    seconds : float
        Wall time of the computation (s), store set-up excluded.
    """

    path: Path
    chunks: int
    computed: int
    configurations: int
    seconds: float


def _sampler(value) -> Sampler:
    return as_sampler(value)


def compute_chunk(arm, task: Task, sampler: Sampler, samples: int, seed: int, chunk_size: int, count: int,
                  index: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Configurations and measures of chunk ``index``, exactly as a store holds them."""
    chunk_size, count, index = whole_number(chunk_size, "chunk_size", 1), whole_number(count, "count", 1), \
        whole_number(index, "index", 0)
    if index * chunk_size >= count:
        raise InputError(f"chunk {index} of {chunk_size} configurations is past the sequence's {count}")
    start = index * chunk_size
    q = sample(sampler, arm, samples, seed, start, min(start + chunk_size, count))
    return q, evaluate(arm, q, task)


def _block(index_block, *, path, arm, task, sampler, samples, seed, chunk_size, count):
    """One Dask task: compute and write the chunks of an index block (one chunk)."""
    for index in np.asarray(index_block).ravel():
        q, values = compute_chunk(arm, task, sampler, samples, seed, chunk_size, count, int(index))
        store.write_chunk(Path(path), int(index), q, values)
    return np.asarray(index_block)


MMAP_THRESHOLD = 16 << 20
"""Bytes (glibc ``M_MMAP_THRESHOLD``) below which the workers of a ``"local"`` cluster
allocate from the heap, and twice it the ``M_TRIM_THRESHOLD``: distributed starts its
workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which fixes glibc's mmap threshold at
128 KiB, so that every temporary of a block (hundreds of KiB) is mapped and unmapped
again; that slowed a chunk's computation by 1.3 to 1.9 times (docs/atlas.md)."""


def tune_malloc() -> bool:
    """Set this process's glibc allocation thresholds to :data:`MMAP_THRESHOLD`; False off glibc.

    Called in the worker processes of the cluster that :func:`run_atlas` starts
    (they are its own), never in the caller's process.
    """
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(-3, MMAP_THRESHOLD)) and bool(libc.mallopt(-1, 2 * MMAP_THRESHOLD))
    except (OSError, AttributeError):
        return False


def tune_workers(client) -> None:
    """Register :func:`tune_malloc` on every worker of ``client``, restarted ones included.

    ``run_atlas`` does it for the ``"local"`` cluster it starts; call it on a client of
    your own cluster to give its workers the same allocation thresholds.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class MallocTuning(WorkerPlugin):
        """Runs :func:`tune_malloc` on every worker, restarted ones included."""

        name = "ftqp-atlas-malloc"
        idempotent = True

        def setup(self, worker):
            tune_malloc()

    client.register_plugin(MallocTuning())


@contextmanager
def _client(scheduler, workers: int | None, timeout: float):
    """A ``distributed.Client`` for the scheduler argument, or None for the threaded scheduler."""
    if scheduler is None or scheduler == "threads":
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover
        raise store.missing_extra(exc) from None
    if not isinstance(scheduler, str):
        if not isinstance(scheduler, Client):
            raise InputError(f"scheduler must be threads, local, an address or a distributed.Client, got "
                             f"{type(scheduler).__name__}")
        yield scheduler  # a Client the caller owns
        return
    if scheduler == "local":
        with LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster, set_as_default=False) as client:
            tune_workers(client)
            yield client
        return
    if "://" not in scheduler and ":" not in scheduler:
        raise UnknownNameError(f"scheduler must be threads, local or an address host:port, got {scheduler!r}")
    try:
        client = Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s: {exc}") from None
    with client:
        yield client


class _NoBar:
    """What :func:`_progress_bar` gives when no bar is drawn."""

    def update(self, n: int = 1) -> None:
        pass

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc) -> None:
        return None


def _has_tqdm() -> bool:
    import importlib.util

    return importlib.util.find_spec("tqdm") is not None


def _progress_bar(total: int, progress: bool | None):
    """tqdm's bar (``progress=None``: on a terminal only); without tqdm, the sim extra's, no bar."""
    if progress is False or not _has_tqdm():
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="chunk", desc="atlas", disable=None if progress is None else not progress)


def _execute(blocks, client, workers, bar) -> None:
    """Compute every block, updating ``bar`` as each chunk lands; Ctrl-C cancels what is left."""
    import dask

    parts = list(blocks.to_delayed().ravel())
    if client is None:
        keys = {p.key for p in parts}

        def posttask(key, result, dsk, state, worker_id):
            if key in keys:
                bar.update(1)

        # (start, start_state, pretask, posttask, finish): passed to this call only, no global registration.
        dask.compute(*parts, scheduler="threads", num_workers=workers, callbacks=[(None, None, None, posttask, None)])
        return
    from distributed import as_completed

    futures = client.compute(parts)
    try:
        for future in as_completed(futures, loop=client.loop):
            future.result()
            bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise


def run_atlas(arm, out, samples: int, task: Task | None = None, *, sampler: str | Sampler = "uniform",
              seed: int = 0, chunk_size: int = DEFAULT_CHUNK, scheduler=None, workers: int | None = None,
              overwrite: bool = False, progress: bool | None = None, timeout: float = CONNECT_TIMEOUT,
              **task_fields) -> AtlasRun:
    """Compute the atlas of ``arm`` into the zarr store ``out``, or finish an interrupted one.

    Parameters
    ----------
    arm :
        An arm of the :class:`ftqp.arms.Arm` interface (DH or URDF).
    out : str or path
        The store (a directory). An existing store of the same atlas is resumed;
        one of another atlas is refused unless ``overwrite``.
    samples : int
        Number of configurations (the grid sampler rounds it down to ``k**n``, and needs ``2**n`` at least).
    task : Task, optional
        Measures, fault-set size, task rows...; or give its fields as keywords
        (``measures=..., max_faults=..., rows=...``).
    sampler : {"uniform", "sobol", "grid"}
    seed : int
    chunk_size : int
        Configurations per chunk (part of the atlas's identity: resuming needs the same).
    scheduler : None, "threads", "local", an address, or a distributed.Client
        None runs Dask's threaded scheduler in this process.
    workers : int, optional
        Threads (threaded scheduler) or worker processes ("local").
    progress : bool or None
        Show a progress bar (tqdm, the sim extra: True without it is a MissingExtraError); None shows
        it on a terminal only, when tqdm is installed.
    timeout : float
        Seconds to wait for a scheduler address.

    Returns
    -------
    AtlasRun
    """
    if not (hasattr(arm, "n") and hasattr(arm, "jacobian")):
        raise InputError(f"arm must be an arm (ftqp.models, a DHArm or a URDF arm), got {type(arm).__name__}")
    # Every argument is checked before the store is created: a bad one must leave no half-made atlas.
    if not isinstance(out, (str, os.PathLike)) or not str(out).strip():
        raise InputError(f"out must be the path of the atlas store (a directory), got {out!r}")
    samples = whole_number(samples, "samples", 1)
    chunk_size = whole_number(chunk_size, "chunk_size", 1)
    seed = whole_number(seed, "seed", 0)
    task = (task or Task(**task_fields)).checked(arm)
    sampler = _sampler(sampler)
    count = sample_count(sampler, int(samples), arm.n)
    if workers is not None:
        whole_number(workers, "workers", 1)
    if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and np.isfinite(timeout)
            and timeout > 0):
        raise InputError(f"timeout must be a finite number of seconds above 0, got {timeout!r}")
    if progress and not _has_tqdm():
        raise MissingExtraError("the atlas progress bar needs tqdm, the sim extra (pip install \"ftqp[sim]\"); "
                                "or progress=False (--no-progress)")
    meta = store.metadata(arm, task, sampler.value, int(samples), count, int(seed), int(chunk_size))
    try:
        import dask.array as da
    except ImportError as exc:  # pragma: no cover
        raise store.missing_extra(exc) from None
    with _client(scheduler, workers, timeout) as client:
        path = store.prepare(out, meta, arm.n, overwrite)
        missing = store.missing_chunks(path)
        t0 = time.perf_counter()
        if missing.size:
            blocks = da.from_array(missing, chunks=1).map_blocks(
                _block, dtype=missing.dtype, path=str(path), arm=arm, task=task, sampler=sampler,
                samples=int(samples), seed=int(seed), chunk_size=int(chunk_size), count=count)
            with _progress_bar(int(missing.size), progress) as bar:
                _execute(blocks, client, workers, bar)
        seconds = time.perf_counter() - t0
    return AtlasRun(path=path, chunks=store.n_chunks(meta), computed=int(missing.size), configurations=count,
                    seconds=seconds)

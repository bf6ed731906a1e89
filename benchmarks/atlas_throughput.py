"""Throughput of ``ftqp.atlas.run_atlas`` end to end into zarr, and the memory of a large atlas.

The workload of issue 13's target: Panda, 6-row task (base frame), all 7 single
faults, relative manipulability plus the closed-form jump and zero-jump flag,
uniform samples, chunks of 32768 configurations, written to a zarr store on local
disk. Measured:

- configurations/s on a ``LocalCluster`` of 1 and of 2 worker processes (one
  thread each) and on the threaded scheduler with 1 and 2 threads, median of
  ``--repeats`` runs taken in turns (so that the machine's load hits all alike),
  each into a fresh store (cluster start-up excluded, store creation included);
- the per-chunk cost of each stage in one process (sampling, Jacobians, the
  null-space kernel, the other measures, the write; the former LAPACK kernel and a
  Cholesky projector for comparison) and the scheduling overhead per chunk, which
  the scaling model of docs/atlas.md uses;
- the machine's own 2-process scaling of the chunk computation (plain processes, no
  Dask, no store) before and after, the ceiling the load leaves for the 2-worker ratio;
- with ``--large N``: one atlas of N configurations on ``scheduler="local"`` with 2
  workers, its wall time (cluster start-up included) and the peak resident memory of
  the whole process tree (sampled every 0.2 s).

Writes ``benchmarks/results/atlas_throughput.json``.

    python -m benchmarks.atlas_throughput [--configs 1000000] [--repeats 3] [--chunk 32768] [--large 10000000]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ftqp import models
from ftqp._output import atomic_write_text
from ftqp.atlas import Task, compute_chunk, run_atlas, sample
from ftqp.atlas import store as atlas_store
from ftqp.atlas.kernels import null_space_qr
from ftqp.atlas.run import DEFAULT_CHUNK, tune_workers
from ftqp.atlas.sampling import Sampler

OUT = Path(__file__).resolve().parent / "results" / "atlas_throughput.json"
TASK = {"rows": "full", "max_faults": 1, "measures": ("relative_manipulability", "jump")}


def _tree_rss() -> int:
    import psutil

    me = psutil.Process()
    total = 0
    for p in [me, *me.children(recursive=True)]:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


class PeakMemory:
    """Peak resident memory (bytes) of this process and its children while in the block."""

    def __init__(self, period: float = 0.2):
        self.period, self.peak, self._stop = period, 0, threading.Event()

    def __enter__(self):
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()
        return self

    def _poll(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, _tree_rss())
            self._stop.wait(self.period)

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def _cpu_seconds(client) -> float:
    """CPU seconds used so far by the worker processes of ``client``, or by this process (None)."""
    if client is None:
        return time.process_time()
    return float(sum(client.run(time.process_time).values()))


def _one_run(arm, configs: int, client, workers=None, chunk=DEFAULT_CHUNK) -> tuple[float, float]:
    """Configurations per wall second and CPU microseconds per configuration of one atlas."""
    root = Path(tempfile.mkdtemp(prefix="ftqp-atlas-bench-"))
    try:
        cpu = _cpu_seconds(client)
        run = run_atlas(arm, root / "a.zarr", configs, scheduler=client, workers=workers, progress=False,
                        chunk_size=chunk, **TASK)
        return configs / run.seconds, (_cpu_seconds(client) - cpu) / configs * 1e6
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _projector(J):
    """The alternative measured for the record: ``sqrt(1 - P_kk)``, ``P = J^T (J J^T)^-1 J`` by Cholesky."""
    L = np.linalg.cholesky(J @ np.swapaxes(J, 1, 2))
    Y = np.linalg.inv(L) @ J
    return np.sqrt(np.maximum(1.0 - np.einsum("cik,cik->ck", Y, Y), 0.0))


def _median_time(f, repeats):
    """Median CPU seconds of ``f()``: CPU time, unlike wall time, is not stretched by other users' load."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        f()
        times.append(time.process_time() - t0)
    return float(np.median(times))


def chunk_costs(arm, chunk: int = DEFAULT_CHUNK, repeats: int = 5) -> dict:
    """Median seconds per chunk of each stage, in this process, one thread.

    ``compute`` is what a task computes (sampling, Jacobians, measures); ``jacobian``
    and ``null_space`` are its two kernels; ``lapack_qr`` (numpy's complete QR, the
    former kernel) and ``projector`` (Cholesky) are alternatives timed on the same
    Jacobians; ``write`` is the chunk's zarr arrays, Parquet part and flag.
    """
    task = Task(**TASK).checked(arm)
    root = Path(tempfile.mkdtemp(prefix="ftqp-atlas-bench-"))
    try:
        count = chunk * repeats
        meta = atlas_store.metadata(arm, task, "uniform", count, count, 0, chunk)
        path = atlas_store.prepare(root / "a.zarr", meta, arm.n, overwrite=False)
        q = sample(Sampler.UNIFORM, arm, count, 0, 0, chunk)
        J = arm.jacobian(q, rows=TASK["rows"])
        rel = np.linalg.norm(null_space_qr(J)[1], axis=2)
        out = {"chunk": chunk,
               "sample_s": _median_time(lambda: sample(Sampler.UNIFORM, arm, count, 0, 0, chunk), repeats),
               "jacobian_s": _median_time(lambda: arm.pose_and_jacobian(q, "base", TASK["rows"]), repeats),
               "null_space_s": _median_time(lambda: null_space_qr(J), repeats),
               "lapack_qr_s": _median_time(lambda: np.linalg.qr(np.swapaxes(J, 1, 2), mode="complete"), repeats),
               "projector_s": _median_time(lambda: _projector(J), repeats),
               "projector_max_error": float(np.abs(_projector(J) - rel).max())}
        compute, write = [], []
        for i in range(repeats):
            t0 = time.process_time()
            q, values = compute_chunk(arm, task, Sampler.UNIFORM, count, 0, chunk, count, i)
            t1 = time.process_time()
            atlas_store.write_chunk(path, i, q, values)
            compute.append(t1 - t0)
            write.append(time.process_time() - t1)
        out.update(compute_s=float(np.median(compute)), write_s=float(np.median(write)))
        out["other_measures_s"] = out["compute_s"] - out["sample_s"] - out["jacobian_s"] - out["null_space_s"]
        return out
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _compute_worker(barrier, results, chunks: int) -> None:
    """One process of :func:`machine_scaling`: compute ``chunks`` chunks after the others are ready."""
    arm = models.panda()
    task = Task(**TASK).checked(arm)
    count = DEFAULT_CHUNK * (chunks + 1)
    compute_chunk(arm, task, Sampler.UNIFORM, count, 0, DEFAULT_CHUNK, count, chunks)  # warm-up
    barrier.wait()
    t0 = time.perf_counter()
    for i in range(chunks):
        compute_chunk(arm, task, Sampler.UNIFORM, count, 0, DEFAULT_CHUNK, count, i)
    results.put((t0, time.perf_counter()))


def machine_scaling(repeats: int = 3, chunks: int = 8) -> dict:
    """How much 2 plain processes computing chunks (no Dask, no store) gain over 1, right now.

    The ceiling that the load leaves for any 2-worker speedup: on an idle 2-core machine
    about 2x; when other users saturate the cores, about 1x.
    """
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    ratios = []
    for _ in range(repeats):
        rates = {}
        for n in (1, 2):
            barrier, results = ctx.Barrier(n), ctx.Queue()
            procs = [ctx.Process(target=_compute_worker, args=(barrier, results, chunks)) for _ in range(n)]
            for proc in procs:
                proc.start()
            spans = [results.get() for _ in procs]
            for proc in procs:
                proc.join()
            rates[n] = n * chunks / (max(t1 for _, t1 in spans) - min(t0 for t0, _ in spans))
        ratios.append(rates[2] / rates[1])
    return {"ratios": ratios, "median": float(np.median(ratios))}


def idle_worker_cpu(seconds: float = 5.0) -> float:
    """CPU seconds per second an idle ``LocalCluster`` worker uses (event loop, heartbeats, memory monitor)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster, set_as_default=False) as client:
        time.sleep(1.0)
        before = _cpu_seconds(client)
        time.sleep(seconds)
        return (_cpu_seconds(client) - before) / seconds


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK)
    p.add_argument("--large", type=int, default=0, help="also one atlas of this many configurations on 2 workers")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    from distributed import Client, LocalCluster

    arm = models.panda()
    result = {"configs": args.configs, "repeats": args.repeats, "chunk": args.chunk,
              "task": {k: list(v) if isinstance(v, tuple) else v for k, v in TASK.items()},
              "cpus": os.cpu_count(), "load_average_before": os.getloadavg()}
    result["machine_scaling_before"] = machine_scaling()
    print("2 plain processes / 1, before:", result["machine_scaling_before"], flush=True)
    result["per_chunk"] = chunk_costs(arm, args.chunk)
    print("per chunk:", {k: round(v, 4) for k, v in result["per_chunk"].items()}, flush=True)
    names = ("local_1_untuned", "local_1", "local_2", "threads_1", "threads_2")
    runs: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}
    # The clusters stay up and the set-ups take turns, so that a change of load hits them alike.
    # "untuned": distributed's default MALLOC_TRIM_THRESHOLD_ without ftqp's tune_workers.
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c1, \
            Client(c1, set_as_default=False) as one, \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c2, \
            Client(c2, set_as_default=False) as two, \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c0, \
            Client(c0, set_as_default=False) as untuned:
        tune_workers(one)
        tune_workers(two)
        setups = {"local_1_untuned": (untuned, None), "local_1": (one, None), "local_2": (two, None),
                  "threads_1": (None, 1), "threads_2": (None, 2)}
        for client, workers in setups.values():  # imports and first allocations out of the timings
            _one_run(arm, 2 * args.chunk, client, workers=workers, chunk=args.chunk)
        for _ in range(args.repeats):
            for name, (client, workers) in setups.items():
                rate, us = _one_run(arm, args.configs, client, workers=workers, chunk=args.chunk)
                runs[name].append(rate)
                cpu[name].append(us)
            print({k: f"{v[-1]:,.0f}" for k, v in runs.items()}, flush=True)
    # The best repeat is the one least slowed by other users: under load it is the closest to an idle machine.
    rates = {k: {"median": float(np.median(runs[k])), "best": float(np.max(runs[k])), "runs": runs[k],
                 "cpu_us_per_config": float(np.median(cpu[k]))} for k in names}
    result["rates"] = rates
    result["speedup_2_over_1"] = rates["local_2"]["median"] / rates["local_1"]["median"]
    result["speedup_2_over_1_best"] = rates["local_2"]["best"] / rates["local_1"]["best"]
    result["speedup_threads_2_over_1"] = rates["threads_2"]["median"] / rates["threads_1"]["median"]
    result["speedup_tuned_over_untuned"] = rates["local_1"]["median"] / rates["local_1_untuned"]["median"]
    # What a task costs beyond its compute and write (scheduling, serialisation, store set-up), in CPU time.
    per = result["per_chunk"]
    result["overhead_cpu_per_chunk_s"] = {
        k: rates[k]["cpu_us_per_config"] * 1e-6 * args.chunk - (per["compute_s"] + per["write_s"])
        for k in ("local_1", "local_2", "threads_1")}
    for k, v in rates.items():
        print(f"{k}: {v['median']:,.0f} configurations/s (median of {args.repeats}), "
              f"{v['cpu_us_per_config']:.2f} CPU us per configuration", flush=True)
    print(f"2 workers / 1 worker: {result['speedup_2_over_1']:.2f}x (best repeats "
          f"{result['speedup_2_over_1_best']:.2f}x); threads 2 / 1: "
          f"{result['speedup_threads_2_over_1']:.2f}x; tuned / untuned: {result['speedup_tuned_over_untuned']:.2f}x; "
          f"overhead per chunk (CPU s) {result['overhead_cpu_per_chunk_s']}", flush=True)
    if args.large:
        root = Path(tempfile.mkdtemp(prefix="ftqp-atlas-bench-"))
        try:
            with PeakMemory() as mem:
                t0 = time.perf_counter()
                run = run_atlas(arm, root / "large.zarr", args.large, scheduler="local", workers=2, progress=False,
                                chunk_size=args.chunk, **TASK)
                wall = time.perf_counter() - t0
            size = sum(f.stat().st_size for f in (root / "large.zarr").rglob("*") if f.is_file())
            result["large"] = {"configs": args.large, "seconds": wall, "rate": args.large / run.seconds,
                               "peak_rss_bytes": mem.peak, "store_bytes": size}
            print(f"large: {args.large} configurations in {wall:.0f} s, peak RSS {mem.peak / 2**30:.2f} GiB, "
                  f"store {size / 2**30:.2f} GiB", flush=True)
        finally:
            shutil.rmtree(root, ignore_errors=True)
    result["machine_scaling_after"] = machine_scaling()
    print("2 plain processes / 1, after:", result["machine_scaling_after"], flush=True)
    result["idle_worker_cpu_per_s"] = idle_worker_cpu()
    result["load_average_after"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

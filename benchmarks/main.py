"""The whole benchmark run: throughput, overhead, solver comparison, simulation, report."""

from __future__ import annotations

import argparse
import datetime
import importlib
import importlib.util
import sys
import time
from pathlib import Path

from ftqp._output import check_output_dir
from ftqp.backends import registry
from ftqp.commands import bench as bench_command
from ftqp.errors import FtqpError, InputError

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
TIME_LIMIT_US = 1e5
"""Time a failed solve counts for in the shifted geometric mean (0.1 s), as qpbenchmark counts failures."""

add_arguments = bench_command.add_arguments


def _simulation(quick: bool):
    """Rows of ``benchmarks/bench_simulation.py`` (the simulation's own benchmark), if it exists."""
    if importlib.util.find_spec("benchmarks.bench_simulation") is None:
        return None
    module = importlib.import_module("benchmarks.bench_simulation")
    return module.run(quick=quick) if hasattr(module, "run") else None


def run(args: argparse.Namespace) -> Path:
    """Run the parts of the benchmark ``args`` asks for and write the report; return its path."""
    from . import closed_form_throughput, overhead, problems, report
    from . import run as solver_run

    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M")
    t0 = time.perf_counter()
    quick = bool(args.quick)
    repeats = args.repeats if args.repeats is not None else (1 if quick else 3)
    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    arms = getattr(args, "arms", None)  # loaded by `ftqp bench`, else from --arm here: errors before any output
    if arms is None:
        arms = bench_command.load_arms(getattr(args, "arm", None), getattr(args, "tip", None))
    out_dir = args.out or (DEFAULT_OUT / "quick" if quick else DEFAULT_OUT)
    check_output_dir(out_dir)
    skip = set(args.skip)
    time_limit = getattr(args, "time_limit", bench_command.TIME_LIMIT_S)
    _, available = solver_run.api()
    solvers = list(available()) if args.solvers is None else [registry.check(s) for s in args.solvers]

    def say(msg):
        if not args.no_progress:
            print(f"[bench] {msg}", file=sys.stderr, flush=True)

    probs = problems.generate(problems.QUICK if quick else problems.FULL, arms=arms)  # its errors before any timing
    throughput = None if "throughput" in skip else (say("closed-form throughput"),
                                                    closed_form_throughput.measure(quick))[1]
    over = None if "overhead" in skip else (say("overhead of ftqp.solve"), overhead.measure(quick))[1]
    rows, summary = [], []
    if "solvers" not in skip:
        # --quick compares ftqp's default setting only, to stay under a minute.
        settings = ("polished",) if quick else ("default", "polished", "raw")
        say(f"solver comparison: {len(solvers)} backends x {len(probs)} problems x {len(settings)} settings "
            "x cold/warm")
        rows = solver_run.run_solvers(probs, solvers, settings=settings, repeats=repeats,
                                      progress=not args.no_progress, time_limit_s=time_limit)
        summary = solver_run.summarise(rows, TIME_LIMIT_US)
    sim = None if "simulation" in skip else _simulation(quick)
    command = "ftqp bench" + (" --quick" if quick else "") + ("" if args.solvers is None else
                                                               " --solvers " + " ".join(solvers))
    if arms is not None:
        command += " --arm " + " ".join(args.arm) + ("" if args.tip is None else f" --tip {args.tip}")
    if time_limit != bench_command.TIME_LIMIT_S:
        command += f" --time-limit {time_limit:g}"
    path = report.write_report(
        Path(out_dir),
        command=command,
        duration_s=time.perf_counter() - t0,
        problems=probs,
        rows=rows,
        summary=summary,
        solvers=solvers if "solvers" not in skip else [],
        repeats=repeats,
        throughput=throughput,
        overhead=over,
        simulation=sim,
        time_limit_us=TIME_LIMIT_US,
        started=started,
    )
    say(f"report: {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__))
    args = parser.parse_args(argv)
    try:
        path = run(args)
    except FtqpError as exc:
        print(f"python -m benchmarks: error: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0

"""``ftqp atlas``: a fault-tolerance atlas of an arm into a zarr store, and ``ftqp atlas show STORE``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .. import models
from ..atlas.measures import MEASURES
from .arguments import numbers

DEFAULT_THRESHOLDS = (0.1, 0.2, 0.3)


def _names(text: str) -> list[str]:
    return [v for v in text.replace(" ", "").split(",") if v]


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "atlas",
        help="fault-tolerance atlas over configurations x fault sets (Dask, zarr); `atlas show STORE` reports one",
        description="Compute fault-tolerance measures of an arm over sampled configurations and every fault set of "
        "1..R locked joints, on Dask, into a zarr store (docs/atlas.md); rerun the same command to resume an "
        "interrupted run. `ftqp atlas show STORE` prints a store's summary table and writes its plots (its options: "
        "`ftqp atlas show --help`). Joints are numbered 1..n. Needs the atlas extra.",
        usage="%(prog)s ARM --samples N --out STORE [options]\n       %(prog)s show STORE [options]",
    )
    p.add_argument("arm", metavar="ARM", help=models.ARM_HELP)
    # A store given in ARM's place is refused with a message that says where it goes (run()).
    p.add_argument("store", nargs="?", help=argparse.SUPPRESS)
    p.add_argument("--samples", type=int, metavar="N", help="number of configurations")
    p.add_argument("--faults", type=int, default=1, metavar="R", help="fault sets of 1..R locked joints (default 1)")
    p.add_argument("--measures", type=_names, default=["relative_manipulability", "jump"], metavar="NAME,...",
                   help=f"comma-separated, from {', '.join(MEASURES)} (default relative_manipulability,jump)")
    p.add_argument("--out", metavar="STORE", help="the zarr store to write (a directory)")
    p.add_argument("--rows", default="full", help="task rows: xy, xyz, full or comma-separated indices 0..5 "
                   "(default full)")
    p.add_argument("--frame", choices=("base", "ee"), default="base",
                   help="frame of the Jacobian (default base)")
    p.add_argument("--sampler", choices=("uniform", "sobol", "grid"), default="uniform",
                   help="how configurations are drawn within the joint limits (default uniform)")
    p.add_argument("--seed", type=int, default=0, help="seed of the uniform and sobol samplers (default 0)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="C",
                   help="configurations per chunk (default 32768)")
    p.add_argument("--direction", type=numbers, metavar="V1,...",
                   help="nominal task-velocity direction (default: worst case)")
    p.add_argument("--speed", type=float, default=1.0, help="nominal task speed (m/s, rad/s; default 1)")
    p.add_argument("--qd-max", type=numbers, metavar="V",
                   help="velocity limits of velocity_limits (rad/s; default the arm's)")
    p.add_argument("--scheduler", default=None, metavar="WHERE",
                   help="threads (default), local (a LocalCluster of --workers processes) or a scheduler address")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="threads or worker processes")
    p.add_argument("--timeout", type=float, default=5.0, metavar="SECONDS",
                   help="seconds to wait for a scheduler address (default 5)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing store of a different atlas")
    p.add_argument("--tip", metavar="FRAME", help="end-effector frame of a urdf:PATH arm (a link of the URDF)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def nested_parser(name: str) -> argparse.ArgumentParser:
    """The parser of ``ftqp atlas show`` (:data:`ftqp.cli.NESTED`)."""
    if name != "show":  # pragma: no cover - ftqp.cli.NESTED names show only
        raise ValueError(f"no subcommand atlas {name}")
    p = argparse.ArgumentParser(
        prog="ftqp atlas show",
        description="Report an atlas store that `ftqp atlas` wrote (docs/atlas.md): per fault set the tolerance "
        "measure's minimum, mean and the fraction of configurations at or above each threshold, the worst case "
        "over the fault sets of each size, and with --plots the workspace map and histograms. A store still "
        "being computed is reported over its finished chunks. Joints are numbered 1..n. Needs the atlas extra.",
    )
    p.add_argument("store", metavar="STORE", help="the zarr store to report")
    p.add_argument("--thresholds", type=numbers, default=list(DEFAULT_THRESHOLDS), metavar="T1,...",
                   help="thresholds on the tolerance measure (default 0.1,0.2,0.3)")
    p.add_argument("--plots", metavar="DIR", help="write workspace.png, histograms.png, fractions.png here")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.set_defaults(_run=_show, command="atlas show")
    return p


def _arm(args):
    return models.load(args.arm, args.tip)


def _rows(text: str):
    from ..errors import InputError

    if "," in text or text.isdigit():
        try:
            return tuple(int(r) for r in text.split(","))
        except ValueError:
            raise InputError(f"--rows must be xy, xyz, full or indices 0..5, got {text!r}") from None
    return text


def _compute(args) -> int:
    from ..errors import InputError

    if not args.out or args.samples is None:
        raise InputError("give --samples N and --out STORE (or `ftqp atlas show STORE`)")
    _check_run_options(args)
    arm = _arm(args)
    qd_max = None
    if args.qd_max is not None:
        if len(args.qd_max) not in (1, arm.n):
            raise InputError(f"--qd-max needs 1 or {arm.n} numbers, got {len(args.qd_max)}")
        if not all(math.isfinite(v) and v > 0 for v in args.qd_max):
            raise InputError(f"--qd-max must be positive, finite rad/s, got {args.qd_max}")
        qd_max = tuple(args.qd_max) * (arm.n if len(args.qd_max) == 1 else 1)
    try:
        run = _run(arm, args, qd_max)
    except KeyboardInterrupt:
        # The chunks written so far are complete (their done flags are set); the rest are redone by a rerun.
        left = _missing(args.out)
        print(f"ftqp atlas: interrupted{left}; rerun the same command to finish", file=sys.stderr)
        return 130
    rate = run.configurations * run.computed / max(run.chunks, 1) / run.seconds if run.computed else 0.0
    print(f"{run.path}: {run.configurations} configurations, {run.chunks} chunks, {run.computed} computed now"
          + (f" in {run.seconds:.1f} s ({rate:,.0f} configurations/s)" if run.computed else " (already complete)"))
    return 0


def _check_run_options(args) -> None:
    """Refuse the scheduler options Dask would reject with a traceback, before any store is written."""
    from ..errors import InputError

    if args.chunk_size is not None and args.chunk_size < 1:
        raise InputError(f"--chunk-size must be at least 1, got {args.chunk_size}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise InputError(f"--timeout must be a positive number of seconds, got {args.timeout:g}")


def _plots_dir(text: str) -> Path:
    """``--plots DIR``, checked before the report is computed; the folder is made when the plots are written."""
    from .._output import check_output_dir
    from ..errors import InputError

    try:
        return check_output_dir(text)
    except InputError as exc:
        raise InputError(f"--plots: {exc}") from None


def _missing(out) -> str:
    from ..atlas import open_atlas
    from ..errors import FtqpError

    try:
        atlas = open_atlas(out)
    except FtqpError:
        return ""
    return f", {atlas.missing.size} of {atlas.group['done'].shape[0]} chunks left"


def _run(arm, args, qd_max):
    from ..atlas import run_atlas
    from ..atlas.run import DEFAULT_CHUNK

    return run_atlas(
        arm, args.out, args.samples, sampler=args.sampler, seed=args.seed,
        chunk_size=DEFAULT_CHUNK if args.chunk_size is None else args.chunk_size,
        scheduler=args.scheduler, workers=args.workers,
        overwrite=args.overwrite, progress=False if args.no_progress else None, timeout=args.timeout,
        rows=_rows(args.rows), frame=args.frame, max_faults=args.faults, measures=tuple(args.measures),
        direction=None if args.direction is None else tuple(args.direction), speed=args.speed, qd_max=qd_max,
    )


def _show(args) -> int:
    from ..atlas import open_atlas
    from ..atlas.report import fault_table, plot_atlas, worst_fractions
    from ..errors import InputError

    if not all(math.isfinite(t) for t in args.thresholds):
        raise InputError(f"--thresholds must be finite numbers, got {args.thresholds}")
    atlas = open_atlas(args.store)
    plots_dir = _plots_dir(args.plots) if args.plots else None
    meta = atlas.meta
    name, configs, table = fault_table(atlas, args.thresholds)
    fractions = worst_fractions(atlas, args.thresholds)
    plots = [str(p) for p in plot_atlas(atlas, plots_dir)] if plots_dir else []
    if args.json:
        print(json.dumps({
            "store": str(atlas.path), "arm": meta["arm"]["name"], "configurations": configs,
            "missing_chunks": int(atlas.missing.size), "measure": name, "thresholds": args.thresholds,
            "faults": [{"locked": list(r.fault), "min": r.minimum, "mean": r.mean, "above": list(r.above),
                        "zero_jump": r.zero_jump, "within_limits": r.within_limits} for r in table],
            "worst_above": {str(k): v.tolist() for k, v in fractions.items()}, "plots": plots,
        }))
        return 0
    task = meta["task"]
    print(f"{atlas.path}: {meta['arm']['name']} ({meta['arm']['n']} joints), rows {task['rows']}, "
          f"{configs} of {meta['sampling']['count']} configurations computed "
          f"({meta['sampling']['sampler']}, seed {meta['sampling']['seed']}), ftqp {meta['ftqp_version']}")
    if atlas.missing.size:
        print(f"  {atlas.missing.size} chunks missing: rerun the same `ftqp atlas` command to finish")
    heads = [f">={t:g}" for t in args.thresholds]
    extra = [h for h, r in (("zero jump", table[0].zero_jump), ("in limits", table[0].within_limits)) if r is not None]
    width = max(len("locked"), *(len(",".join(map(str, r.fault))) for r in table))
    print(f"\n{name.replace('_', ' ')} per fault set (fraction of configurations at or above each threshold)")
    print(f"{'locked':<{width}}  {'min':>7}  {'mean':>7}  " + "  ".join(f"{h:>7}" for h in heads + extra))
    for r in table:
        cells = [f"{a:7.3f}" for a in r.above]
        cells += [f"{v:7.3f}" for v in (r.zero_jump, r.within_limits) if v is not None]
        print(f"{','.join(map(str, r.fault)):<{width}}  {r.minimum:7.4f}  {r.mean:7.4f}  " + "  ".join(cells))
    print("\nworst case over every fault set of a size: fraction of configurations at or above")
    for k, frac in fractions.items():
        print(f"  {k} locked: " + "  ".join(f"{h} {v:.3f}" for h, v in zip(heads, frac, strict=True)))
    for path in plots:
        print(f"wrote {path}")
    return 0


def run(args) -> int:
    from ..errors import InputError

    if args.arm == "show":
        raise InputError("`show` goes right after `atlas`: ftqp atlas show STORE [options]")
    if args.store is not None:
        raise InputError(f"unexpected argument {args.store!r}: the store goes after --out")
    return _compute(args)


__all__ = ["add_parser", "nested_parser", "run"]

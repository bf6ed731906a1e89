"""``ftqp bench``: solver comparison, closed-form throughput and overhead, written up as a report.

The benchmark suite is the ``benchmarks/`` folder of a source checkout; it is not
installed with the package. ``ftqp bench`` runs it when the current directory is
such a checkout (or when ftqp is installed editable from one), and otherwise says
in one line how to run it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from .. import models
from ..errors import InputError

TIME_LIMIT_S = 10.0
"""Default of ``--time-limit``: seconds per problem and backend before the solver comparison gives up on it."""

SKIPPABLE = ("throughput", "overhead", "solvers", "simulation")
"""Parts of the benchmark that ``--skip`` can leave out."""

NOT_A_CHECKOUT = (
    "the benchmark suite is not installed with ftqp: run `ftqp bench` (or `python -m benchmarks`) "
    "from the root of a source checkout, after `pip install -e .` there"
)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds above 0, got {text}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The benchmark's options (shared by ``ftqp bench`` and ``python -m benchmarks``)."""
    p.add_argument("--quick", action="store_true",
                   help="a small problem set, one timed call each, ftqp's default (polished) setting only "
                   "(under a minute)")
    p.add_argument("--out", type=Path, default=None,
                   help="directory for REPORT.md, results.csv.gz and the plot (default: benchmarks/results of "
                   "the checkout in the current directory, or ./ftqp-bench; with --quick, a 'quick' "
                   "subdirectory of it)")
    p.add_argument("--solvers", nargs="+", metavar="NAME", default=None,
                   help="backends to compare (names of ftqp.solvers(); default all)")
    p.add_argument("--repeats", type=_positive_int, default=None,
                   help="timed calls per problem (default 3; 1 with --quick)")
    p.add_argument("--time-limit", type=_positive_seconds, default=TIME_LIMIT_S, metavar="SECONDS",
                   help="wall time a backend may take on one problem of the solver comparison before it counts as a "
                   f"timeout (a failure) and its process is restarted (default {TIME_LIMIT_S:g}; a guard against "
                   "runaway solvers: raise it on a loaded machine)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--skip", nargs="+", default=(), choices=SKIPPABLE, help="parts to leave out")
    p.add_argument("--arm", nargs="+", metavar="ARM", default=None,
                   help="the arms of the solver comparison's robot and near_singular families (default: panda "
                   "iiwa7 pa10), each " + models.ARM_HELP + "; a joint without position limits is drawn from "
                   "[-pi, pi]. The throughput and overhead parts stay on the Panda, where their targets are set")
    p.add_argument("--tip", metavar="FRAME", help="end-effector frame of the urdf:PATH arms (a link of the URDF)")
    return p


def load_arms(specs, tip: str | None) -> list | None:
    """The arms of ``--arm`` (None without it), each through :func:`ftqp.models.load`; ``--tip`` goes to urdf:PATH ones.

    Raises
    ------
    ftqp.errors.InputError
        ``--tip`` without a urdf:PATH arm, or a urdf:PATH arm without ``--tip``.
    ftqp.errors.UnknownNameError
        An unknown arm; the message lists the known ones.
    """
    if specs is None:
        if tip is not None:
            raise InputError("--tip is for urdf:PATH arms, and no --arm was given")
        return None
    urdf = [spec.startswith(models.URDF_PREFIX) for spec in specs]
    if tip is not None and not any(urdf):
        raise InputError(f"--tip is for urdf:PATH arms; none of {', '.join(specs)} is one")
    return [models.load(spec, tip if is_urdf else None) for spec, is_urdf in zip(specs, urdf, strict=True)]


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "bench",
        help="benchmark the QP backends, the closed form and ftqp's overhead (from a source checkout)",
        description="Every backend of ftqp.solvers() on the benchmark's problem families (paper arms, Panda, "
        "iiwa7, PA-10 or the arms of --arm, DH or URDF, planar snakes of 20 and 100 joints; fault sets of 1-3 joints; "
        "three limit regimes), cold and "
        "warm: success rate, time (median, p95, shifted geometric mean), accuracy. Also closed_form_batch against a "
        "pinv loop and ftqp.solve against DAQP called directly. Writes REPORT.md, results.csv.gz and a plot. "
        "Fault sets in the report number joints 1..n, as in the paper. The suite is the benchmarks/ folder of a "
        "source checkout, not part of the installed package: run it from the checkout's root.",
    )
    return add_arguments(p)


def suite_root() -> Path | None:
    """The checkout whose ``benchmarks/`` suite ``ftqp bench`` runs, or None.

    The current directory when it holds the suite, else the source tree of an
    editable install of ftqp.
    """
    here = Path.cwd()
    if (here / "benchmarks" / "main.py").is_file():
        return here
    source = Path(__file__).resolve().parents[2]
    if (source / "benchmarks" / "main.py").is_file() and (source / "pyproject.toml").is_file():
        return source
    return None


def load_suite():
    """Import ``benchmarks.main`` from the checkout of :func:`suite_root`; InputError outside a checkout."""
    root = suite_root()
    if root is None:
        raise InputError(NOT_A_CHECKOUT)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    module = importlib.import_module("benchmarks.main")
    if Path(module.__file__).resolve().parents[1] != root.resolve():
        raise InputError(f"a module named 'benchmarks' outside {root} shadows the suite: {module.__file__}")
    return module


def default_out(root: Path, quick: bool) -> Path:
    """Where the report goes without ``--out``: under the current directory, never into site-packages."""
    here = Path.cwd().resolve()
    base = root / "benchmarks" / "results" if root.resolve() == here else here / "ftqp-bench"
    return base / "quick" if quick else base


def run(args) -> int:
    suite = load_suite()
    from .._output import check_output_dir
    from ..backends import registry

    for name in args.solvers or ():
        registry.check(name)
    args.arms = load_arms(args.arm, args.tip)  # a bad --arm is one line, before the output directory is made
    root = suite_root()
    args.out = check_output_dir(args.out if args.out is not None else default_out(root, args.quick))
    print(suite.run(args))
    return 0

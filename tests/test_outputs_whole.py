"""Outputs whole or absent: every writer of ftqp and of its benchmark suite, interrupted and out of disk.

Two parts:

- :data:`SITES` names every place in ``ftqp/`` and ``benchmarks/`` that writes to
  disk directly (``open`` for writing, ``write_text``, ``savefig``, ``np.save*``,
  ``json.dump``, ``mkdir``, ``os.replace``, ``pq.write_table``, zarr groups opened
  for writing, ...), with how it stays whole. Everything else writes through the
  helpers of ``ftqp/_output.py``. :func:`test_every_direct_write_is_accounted_for`
  scans the source, so a new direct write without an entry fails it.
- :data:`WRITERS`: every public function and command that writes, each run once
  whole, then with its underlying writer broken after part of its output
  (``KeyboardInterrupt``, ``OSError(ENOSPC)``) and into unwritable places
  (``/sys``, under a regular file). Afterwards its output is the previous one byte
  for byte, or absent with no folder left behind; no temporary file remains; a
  command prints one line (``ftqp CMD: error: ...``, exit 1; ``ftqp CMD:
  interrupted``, exit 130) and a function raises a typed one-line error.
  :func:`test_every_writing_site_has_a_writer_test` ties the two: each site names
  the writers of :data:`WRITERS` that exercise it.
"""

from __future__ import annotations

import ast
import errno
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import ftqp
from ftqp import errors
from ftqp.cli import main

ROOT = Path(__file__).resolve().parents[1]

# ---------------------------------------------------------------------------------------------------------------
# The direct writes in the source.

WRITE_ATTRS = {"write_text", "write_bytes", "savefig", "to_zarr", "to_parquet", "to_csv", "write_table", "mkdir",
               "makedirs", "create_array", "create_group"}
MODULE_CALLS = {("os", "replace"), ("os", "rename"), ("os", "open"), ("os", "fdopen"), ("os", "makedirs"),
                ("json", "dump"), ("np", "save"), ("np", "savez"), ("np", "savez_compressed"), ("np", "savetxt"),
                ("shutil", "copyfile"), ("shutil", "copy"), ("shutil", "copy2"), ("shutil", "copytree"),
                ("shutil", "move"), ("tempfile", "mkdtemp"), ("tempfile", "TemporaryDirectory"),
                ("tempfile", "NamedTemporaryFile"), ("tempfile", "mkstemp"), ("gzip", "open")}


HELPER_CALLS = {"atomic_write", "atomic_write_text", "atomic_savefig", "output_dir", "staged_files",
                "staged_output_dir"}
"""The writing helpers of ftqp/_output.py: a new writer built on them needs an entry as well."""


def _writes(call: ast.Call) -> str | None:
    """The name of the write primitive or writing helper ``call`` is, or None."""
    f = call.func
    name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
    if name in HELPER_CALLS:
        return name
    if isinstance(f, ast.Name) and f.id == "open":
        mode = call.args[1] if len(call.args) > 1 else next((k.value for k in call.keywords if k.arg == "mode"), None)
        return "open" if isinstance(mode, ast.Constant) and set(str(mode.value)) & set("wax+") else None
    if isinstance(f, ast.Attribute):
        if isinstance(f.value, ast.Name) and (f.value.id, f.attr) in MODULE_CALLS:
            return f"{f.value.id}.{f.attr}"
        if f.attr == "open_group":
            mode = next((k.value for k in call.keywords if k.arg == "mode"), None)
            return "open_group" if isinstance(mode, ast.Constant) and mode.value != "r" else None
        if f.attr in WRITE_ATTRS:
            return f.attr
    return None


def _visit(node: ast.AST, rel: str, where: str, found: set[str]) -> None:
    for child in ast.iter_child_nodes(node):
        inner = where
        if isinstance(child, (ast.FunctionDef, ast.ClassDef)):
            inner = f"{where}.{child.name}" if where else child.name
        if isinstance(child, ast.Call) and (kind := _writes(child)):
            found.add(f"{rel}::{where or '<module>'}: {kind}")
        _visit(child, rel, inner, found)


def scan() -> set[str]:
    """Every direct write as ``path::function: primitive`` (one entry per function and primitive)."""
    found: set[str] = set()
    for path in sorted([*ROOT.glob("ftqp/**/*.py"), *ROOT.glob("benchmarks/*.py")]):
        _visit(ast.parse(path.read_text()), path.relative_to(ROOT).as_posix(), "", found)
    return found


HELPERS = "the shared helpers of ftqp/_output.py"
STAGED = "into a temporary path of _output.staged_files, renamed into place with the set"
SCRIPT = ("a benchmark script's result (python -m benchmarks.*, a developer's command, run by hand: its writes "
          "go through the helpers; its long runs are not part of the test suite)")
SCRIPT_DIR = ("a benchmark script's results folder, made after the run and just before its atomic writes "
              "(python -m benchmarks.*: a developer's command, rerun rather than resumed)")

SITES: dict[str, tuple[str, tuple[str, ...]]] = {
    # site: (why it is whole or absent, the WRITERS that exercise it)
    "ftqp/_output.py::check_output_dir: tempfile.NamedTemporaryFile": (
        "a probe file, removed at once", ("bench", "save_result", "atlas show --plots")),
    "ftqp/_output.py::_check_creatable: mkdir": (
        "a probe: the folders it makes are removed at once", ("bench", "simulate", "save_result")),
    "ftqp/_output.py::output_dir: mkdir": (HELPERS, ("bench", "save_result", "save_plots", "atlas show --plots")),
    "ftqp/_output.py::atomic_write: os.open": (HELPERS, ("save_result", "write_json", "save_plots", "atlas")),
    "ftqp/_output.py::atomic_write: os.fdopen": (HELPERS, ("save_result", "write_json", "save_plots", "atlas")),
    "ftqp/_output.py::atomic_write: os.replace": (HELPERS, ("save_result", "write_json", "save_plots", "atlas")),
    "ftqp/_output.py::staged_files: os.replace": (HELPERS, ("bench", "atlas show --plots")),
    "ftqp/_output.py::atomic_savefig: savefig": (HELPERS, ("save_plots", "simulate")),
    "ftqp/_output.py::staged_output_dir: mkdir": (HELPERS, ("simulate",)),
    "ftqp/_output.py::_replace_dir: tempfile.mkdtemp": (HELPERS, ("simulate",)),
    "ftqp/_output.py::_replace_dir: os.replace": (HELPERS, ("simulate",)),
    "ftqp/simulation/io.py::write_json: json.dump": ("through atomic_write", ("write_json", "save_result")),
    "ftqp/simulation/io.py::_save_result.npz: np.savez_compressed": ("through atomic_write", ("save_result",)),
    "ftqp/simulation/io.py::_save_result.write_csv: np.savetxt": (
        "into an in-memory buffer that atomic_write's file receives", ("save_result",)),
    "ftqp/atlas/store.py::_create: open_group": (
        "a sibling folder, renamed into place whole or removed", ("atlas",)),
    "ftqp/atlas/store.py::_create: create_array": ("in _create's sibling folder", ("atlas",)),
    "ftqp/atlas/store.py::_create: create_group": ("in _create's sibling folder", ("atlas",)),
    "ftqp/atlas/store.py::_create: os.replace": ("_create's rename into place", ("atlas",)),
    "ftqp/atlas/store.py::write_chunk: open_group": (
        "zarr writes each chunk file atomically; the chunk's done flag is set last, so an interrupted chunk is "
        "computed again by the rerun", ("atlas",)),
    "ftqp/atlas/store.py::write_chunk: write_table": ("through atomic_write", ("atlas",)),
    "ftqp/atlas/report.py::plot_atlas: savefig": (STAGED, ("atlas show --plots",)),
    "ftqp/qp/problem.py::QPProblem.save: open": (
        "its own temporary file and rename (ftqp/qp/ is frozen for the mutation figures; the same scheme as "
        "atomic_write)", ("QPProblem.save",)),
    "ftqp/qp/problem.py::QPProblem.save: np.savez": ("into QPProblem.save's temporary file", ("QPProblem.save",)),
    "ftqp/qp/problem.py::QPProblem.save: os.replace": ("QPProblem.save's rename", ("QPProblem.save",)),
    "ftqp/backends/base.py::_enter_descriptors: os.open": ("opens os.devnull to silence a solver: no output", ()),
    "benchmarks/report.py::write_csv: open": (STAGED, ("bench",)),
    "benchmarks/report.py::plot_time_vs_joints: savefig": (STAGED, ("bench",)),
    "benchmarks/report.py::_write_report: write_text": (STAGED, ("bench",)),
    "benchmarks/report.py::write_report: output_dir": (HELPERS, ("bench",)),
    "benchmarks/report.py::write_report: staged_files": (HELPERS, ("bench",)),
    "ftqp/_output.py::atomic_savefig: atomic_write": (HELPERS, ("save_plots", "save_figure", "simulate")),
    "ftqp/_output.py::atomic_write_text: atomic_write": (HELPERS, ()),
    "ftqp/atlas/report.py::plot_atlas: output_dir": (HELPERS, ("atlas show --plots",)),
    "ftqp/atlas/report.py::plot_atlas: staged_files": (HELPERS, ("atlas show --plots",)),
    "ftqp/atlas/store.py::prepare: output_dir": (
        "the store's missing parent folders, removed if the store is not created", ("atlas",)),
    "ftqp/atlas/store.py::write_chunk: atomic_write": (HELPERS, ("atlas",)),
    "ftqp/commands/simulate.py::run: staged_output_dir": (HELPERS, ("simulate",)),
    "ftqp/simulation/io.py::_save_result: atomic_write": (HELPERS, ("save_result", "simulate")),
    "ftqp/simulation/io.py::save_result: output_dir": (HELPERS, ("save_result",)),
    "ftqp/simulation/io.py::save_result: staged_files": (HELPERS, ("save_result", "simulate")),
    "ftqp/simulation/io.py::write_json: atomic_write": (HELPERS, ("write_json", "save_result", "simulate")),
    "ftqp/simulation/plots.py::save_figure: atomic_savefig": (HELPERS, ("save_figure", "simulate")),
    "ftqp/simulation/plots.py::save_figure: staged_files": (HELPERS, ("save_figure", "simulate")),
    "ftqp/simulation/plots.py::save_plots: atomic_savefig": (HELPERS, ("save_plots", "simulate")),
    "ftqp/simulation/plots.py::save_plots: output_dir": (HELPERS, ("save_plots",)),
    "ftqp/simulation/plots.py::save_plots: staged_files": (HELPERS, ("save_plots", "simulate")),
    "benchmarks/atlas_optimum.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/atlas_throughput.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/controller_report.py::plot: atomic_savefig": (SCRIPT, ()),
    "benchmarks/controller_report.py::write_report: atomic_write_text": (SCRIPT, ()),
    "benchmarks/controllers.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/docs_runs.py::_copy: atomic_write": (SCRIPT, ()),
    "benchmarks/docs_runs.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/jacobian_throughput.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/mpc_panda.py::figure: atomic_savefig": (SCRIPT, ()),
    "benchmarks/mpc_panda.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/mpc_speed.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/overhead.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/qp_batch.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/qp_batch.py::plot: atomic_savefig": (SCRIPT, ()),
    "benchmarks/qpbenchmark_crosscheck.py::main: atomic_write_text": (SCRIPT, ()),
    "benchmarks/atlas_throughput.py::_one_run: tempfile.mkdtemp": ("a scratch store, removed", ()),
    "benchmarks/atlas_throughput.py::chunk_costs: tempfile.mkdtemp": ("a scratch store, removed", ()),
    "benchmarks/atlas_throughput.py::main: tempfile.mkdtemp": ("a scratch store, removed", ()),
    "benchmarks/atlas_throughput.py::main: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/atlas_optimum.py::main: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/qp_batch.py::main: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/mpc_speed.py::main: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/controllers.py::main: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/controller_report.py::write_report: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/bench_simulation.py::figures: mkdir": (SCRIPT_DIR, ()),
    "benchmarks/docs_runs.py::rerun: mkdir": ("docs/runs of the checkout, which exists", ()),
    "benchmarks/docs_runs.py::rerun: tempfile.TemporaryDirectory": ("a scratch folder, removed", ()),
    "benchmarks/qpbenchmark_set.py::main: mkdir": ("the results folder qpbenchmark itself writes into", ()),
}


def test_every_direct_write_is_accounted_for():
    found = scan()
    assert found - SITES.keys() == set(), ("direct writes without an entry in SITES: write through ftqp/_output.py's "
                                           "helpers, or add the site with how it stays whole")
    assert SITES.keys() - found == set(), "SITES entries that the source no longer has"


def test_every_writing_site_has_a_writer_test():
    for site, (why, writers) in SITES.items():
        assert why, site
        assert set(writers) <= WRITERS.keys(), (site, set(writers) - WRITERS.keys())
    public = {w for _, writers in SITES.values() for w in writers}
    assert public == WRITERS.keys(), f"WRITERS that no site names: {WRITERS.keys() - public}"


# ---------------------------------------------------------------------------------------------------------------
# The writers, whole and broken.

SIM = ["simulate", "--scenario", "panda-limits", "--dt", "0.01", "--quiet", "--overwrite"]
BENCH = ["bench", "--quick", "--solvers", "daqp", "--skip", "throughput", "overhead", "simulation", "--no-progress",
         "--time-limit", "1e-6"]
ATLAS = ["--samples", "40", "--chunk-size", "16", "--rows", "xy", "--no-progress", "--workers", "1"]


@dataclass(frozen=True)
class Writer:
    """One public writer: how to run it into ``target``, and the call that writes its bytes."""

    run: Callable[[Path], object]
    target: str
    breaks: tuple[str, str]
    """(module or class, attribute) of the underlying writer, broken after part of its output."""
    at: int = 1
    """The call of ``breaks`` that fails: a later one fails mid-set, after whole files of the set."""
    command: str | None = None
    """``ftqp CMD`` for a command (exit codes and one-line messages), None for a function."""
    resumable: bool = False
    """An atlas store: after a failure absent or finished by a rerun, not the previous store."""
    extra: str | None = None
    """The optional dependency the writer needs (its tests skip without it)."""
    folders: bool = True
    """Whether it creates the folders of its target (file writers ask for an existing folder)."""

    def new_place(self, root: Path) -> Path:
        return root / "new" / "sub" / self.target if self.folders else root / self.target


def _problem():
    return ftqp.build(np.eye(2, 3), np.ones(3), [1], limits=ftqp.Limits(dqd_max=0.1))


def _sim_result():
    from ftqp.simulation import run_scenario, scenarios

    return run_scenario(scenarios.paper(dt=0.05), "compensate", progress=False)


def _write_json(target: Path):
    from ftqp.simulation import io

    return io.write_json(target, {"a": [1.0, 2.0]})


def _save_result(target: Path):
    from ftqp.simulation import io

    return io.save_result(_sim_result(), target, "paper")


def _save_plots(target: Path):
    from ftqp.simulation.plots import save_plots

    return save_plots(_sim_result(), target)


def _save_figure(target: Path):
    from matplotlib.figure import Figure

    from ftqp.simulation.plots import save_figure

    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    return save_figure(fig, target)


def _bench(target: Path) -> int:
    from ftqp.commands.bench import suite_root

    assert suite_root() is not None, "the tests run from a checkout, which has the benchmark suite"
    return main([*BENCH, "--out", str(target)])


def _atlas_show(target: Path) -> int:
    return main(["atlas", "show", str(_store()), "--plots", str(target)])


_STORE: list[Path] = []


def _store() -> Path:
    """One small store for the report's writers, made once."""
    if not _STORE:
        import atexit
        import shutil
        import tempfile

        folder = Path(tempfile.mkdtemp(prefix="ftqp-outputs-"))
        atexit.register(shutil.rmtree, folder, True)
        assert main(["atlas", "paper_planar5", "--out", str(folder / "s.zarr"), *ATLAS]) == 0
        _STORE.append(folder / "s.zarr")
    return _STORE[0]


WRITERS: dict[str, Writer] = {
    "QPProblem.save": Writer(lambda t: _problem().save(t), "fault.npz", ("numpy", "savez"), folders=False),
    "write_json": Writer(_write_json, "metrics.json", ("json", "dump"), folders=False),
    "save_result": Writer(_save_result, "run", ("numpy", "savez_compressed")),
    "save_plots": Writer(_save_plots, "plots", ("matplotlib.figure.Figure", "savefig"), at=3, extra="matplotlib"),
    "save_figure": Writer(_save_figure, "figure", ("matplotlib.figure.Figure", "savefig"), at=2,
                          extra="matplotlib", folders=False),
    "simulate": Writer(lambda t: main([*SIM, "--out", str(t)]), "run", ("matplotlib.figure.Figure", "savefig"),
                       at=2, command="ftqp simulate", extra="matplotlib"),
    "bench": Writer(_bench, "bench", ("matplotlib.figure.Figure", "savefig"), command="ftqp bench",
                    extra="matplotlib"),
    "atlas": Writer(lambda t: main(["atlas", "paper_planar5", "--out", str(t), *ATLAS]), "a.zarr",
                    ("pyarrow.parquet", "write_table"), at=2, command="ftqp atlas", resumable=True, extra="zarr"),
    "atlas show --plots": Writer(_atlas_show, "plots", ("matplotlib.figure.Figure", "savefig"), at=2,
                                 command="ftqp atlas show", extra="zarr"),
}

ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _tree(root: Path) -> dict[str, object]:
    """Every file (its bytes) and folder under ``root``: temporary files and empty folders show."""
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else "<dir>")
            for p in sorted(root.rglob("*"))}


def _resolve(dotted: str):
    import importlib

    module, _, name = dotted.rpartition(".")
    try:
        return importlib.import_module(dotted)
    except ImportError:
        return getattr(importlib.import_module(module), name)


def _break(monkeypatch, writer: Writer, exc: BaseException) -> list:
    """Make the ``writer.at``-th call of its underlying writer write part of its output, then raise ``exc``."""
    owner = _resolve(writer.breaks[0])
    real = getattr(owner, writer.breaks[1])
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        if len(calls) != writer.at:
            return real(*args, **kwargs)
        dest = next(a for a in args if hasattr(a, "write") or isinstance(a, (str, os.PathLike)))
        if hasattr(dest, "write"):
            try:
                dest.write(b"partial output")
            except TypeError:
                dest.write("partial output")
        else:
            Path(dest).write_bytes(b"partial output")
        raise exc

    monkeypatch.setattr(owner, writer.breaks[1], broken)
    return calls


@pytest.fixture(params=sorted(WRITERS))
def writer(request):
    w = WRITERS[request.param]
    if w.extra:
        pytest.importorskip(w.extra)
    return w


@pytest.fixture
def whole(writer, tmp_path_factory):
    """The writer's output written whole once, in a folder of its own."""
    folder = tmp_path_factory.mktemp("whole")
    result = writer.run(folder / writer.target)
    assert result in (None, 0) or isinstance(result, (Path, dict, list)), result
    assert any(folder.iterdir())
    assert not [p for p in folder.rglob("*") if ".tmp" in p.name or ".partial" in p.name]
    return folder


def _check_failure(writer, capsys, run, kind: str):
    """Run the writer expecting the failure ``kind`` (interrupt, error); its message is one line."""
    capsys.readouterr()
    if writer.command is None:
        if kind == "interrupt":
            with pytest.raises(KeyboardInterrupt):
                run()
            return
        with pytest.raises(errors.FtqpError) as info:
            run()
        assert "\n" not in str(info.value), str(info.value)
        return info.value
    code = run()
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    if kind == "interrupt":
        assert code == 130 and err.startswith(f"{writer.command}: interrupted"), err
    else:
        assert code == 1 and err.startswith(f"{writer.command}: error: "), err
    return err


@pytest.mark.parametrize("failure", ["interrupt", "disk full"])
def test_a_failure_mid_write_leaves_nothing_in_a_new_place(writer, failure, tmp_path, monkeypatch, capsys):
    """Into a new place: afterwards absent, no empty folder, no temporary file (an atlas store: resumable)."""
    calls = _break(monkeypatch, writer, KeyboardInterrupt() if failure == "interrupt" else ENOSPC)
    message = _check_failure(writer, capsys, lambda: writer.run(writer.new_place(tmp_path)),
                             "interrupt" if failure == "interrupt" else "error")
    assert len(calls) >= writer.at, "the underlying writer was not reached"
    if failure != "interrupt":
        assert "No space left on device" in str(message) or "disk is full" in str(message), message
    if not writer.resumable:
        assert _tree(tmp_path) == {}
        return
    # An atlas store: its finished chunks are kept for the rerun, which completes it.
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".")]
    monkeypatch.undo()
    assert writer.run(writer.new_place(tmp_path)) == 0
    from ftqp.atlas import open_atlas

    assert open_atlas(writer.new_place(tmp_path)).complete


@pytest.mark.parametrize("failure", ["interrupt", "disk full"])
def test_a_failure_mid_write_keeps_the_previous_output_whole(writer, whole, failure, tmp_path, monkeypatch, capsys):
    """Over a previous output: afterwards byte for byte the previous one, no temporary file beside it."""
    import shutil

    if writer.resumable:
        # A complete store is not written again; the interrupted store's rerun is the other test's.
        assert _tree(whole)
        return
    shutil.copytree(whole, tmp_path, dirs_exist_ok=True)
    before = _tree(tmp_path)
    calls = _break(monkeypatch, writer, KeyboardInterrupt() if failure == "interrupt" else ENOSPC)
    _check_failure(writer, capsys, lambda: writer.run(tmp_path / writer.target),
                   "interrupt" if failure == "interrupt" else "error")
    assert len(calls) >= writer.at
    assert _tree(tmp_path) == before


def _unwritable_places(tmp_path: Path) -> list[Path]:
    blocker = tmp_path / "a file"
    blocker.write_text("in the way")
    places = [blocker / "out"]
    sys_dir = Path("/sys/ftqp-test")
    try:  # /sys refuses new entries, to root as well; elsewhere a read-only folder does
        sys_dir.mkdir()
    except OSError:
        places.append(sys_dir / "out")
    else:  # pragma: no cover - a writable /sys: the other place still tests
        sys_dir.rmdir()
    return places


def test_an_unwritable_place_is_one_typed_line_and_creates_nothing(writer, tmp_path, capsys):
    for place in _unwritable_places(tmp_path):
        before = _tree(tmp_path)
        _check_failure(writer, capsys, lambda place=place: writer.run(place / writer.target), "error")
        assert _tree(tmp_path) == before and not place.exists()

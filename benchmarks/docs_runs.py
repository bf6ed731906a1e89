"""The runs that README.md and docs/simulation.md quote, their figures, and the tables drawn from them.

    python -m benchmarks.docs_runs            # rerun every command below, then rewrite the tables
    python -m benchmarks.docs_runs --tables   # rewrite the tables from the committed metrics only

Each run is the exact ``ftqp simulate`` command quoted beside its numbers or its
figure. Its ``metrics.json`` is committed as ``docs/runs/NAME.json`` and the figures
the docs show are copied to ``docs/img``. The tables of docs/simulation.md between
``<!-- generated: NAME -->`` and ``<!-- end generated -->`` are rendered from those
files; tests/test_docs_runs.py checks that the docs hold exactly that.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

from ftqp._output import atomic_write, atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RUNS_DIR = ROOT / "docs" / "runs"
DOCS = ROOT / "docs" / "simulation.md"

RUNS: dict[str, list[str]] = {
    "paper": ["--scenario", "paper"],
    "paper-restart": ["--scenario", "paper", "--controller", "restart"],
    "paper-feedback": ["--scenario", "paper", "--feedback", "1"],
    "paper-resolved": ["--scenario", "paper", "--nominal", "resolved"],
    "paper-resolved-restart": ["--scenario", "paper", "--nominal", "resolved", "--controller", "restart"],
    "paper-resolved-feedback": ["--scenario", "paper", "--nominal", "resolved", "--feedback", "1"],
    "panda": ["--scenario", "panda-limits", "--controller", "all"],
    "two-faults": ["--lock", "3@50", "--lock", "1@70", "--feedback", "0.5", "--dt", "0.01"],
}
"""Name -> the arguments of ``ftqp simulate`` (README.md and docs/simulation.md quote these commands)."""

FIGURES = {
    "paper": {"ee_velocity.png": "paper_ee_velocity.png", "joint_angles.png": "paper_joint_angles.png"},
    "panda": {"comparison.png": "panda_comparison.png"},
}
"""Name -> {figure of the run: file in docs/img}."""

CASE_III_ROWS = [
    ("paper", "joint (paper)", "compensate"),
    ("paper-restart", "joint (paper)", "restart"),
    ("paper-feedback", "joint, K = 1/s", "compensate"),
    ("paper-resolved", "resolved", "compensate"),
    ("paper-resolved-restart", "resolved", "restart"),
    ("paper-resolved-feedback", "resolved, K = 1/s", "compensate"),
]


def command(name: str) -> str:
    return "ftqp simulate " + " ".join(RUNS[name])


def load(name: str) -> dict:
    return json.loads((RUNS_DIR / f"{name}.json").read_text())


def _g(x: float, digits: int = 2) -> str:
    return f"{x:.{digits}g}"


def case_iii_table() -> str:
    lines = ["| nominal | controller | jump at 50 s (m/s) | max velocity error (m/s) | final position error (mm) | "
             "min sigma(J_H) (m/rad) | command |", "|---|---|---|---|---|---|---|"]
    for name, nominal, controller in CASE_III_ROWS:
        m = load(name)
        lines.append(f"| {nominal} | {controller} | {_g(m['max_jump_norm'], 1)} | {_g(m['max_velocity_error'])} | "
                     f"{_g(1e3 * m['final_position_error'], 3)} | {_g(m['min_sigma_reduced'])} | "
                     f"`{command(name)}` |")
    return "\n".join(lines) + "\n"


def panda_table() -> str:
    runs = load("panda")["controllers"]
    lines = ["| controller | limit-breaking samples | worst excess | max velocity error (m/s) | "
             "RMS / final position error (mm) | controller time (s) |", "|---|---|---|---|---|---|"]
    for name, m in runs.items():
        kinds = [f"{k} {v['steps']}" for k, v in m["violations"].items() if v["steps"]]
        worst = max(m["violations"].items(), key=lambda kv: kv[1]["worst_relative"])
        excess = (f"{worst[0]}, joint {worst[1]['worst_joint']}: +{100 * worst[1]['worst_relative']:.3g} %"
                  if m["limit_violations"] else "none")
        count = f"{m['limit_violations']}" + (f" ({', '.join(kinds)})" if kinds else "")
        lines.append(f"| {name} | {count} | {excess} | {_g(m['max_velocity_error'])} | "
                     f"{_g(1e3 * m['rms_position_error'], 3)} / {_g(1e3 * m['final_position_error'], 3)} | "
                     f"{_g(m['controller_time_s'])} |")
    return "\n".join(lines) + "\n"


def two_faults_table() -> str:
    m = load("two-faults")
    lines = ["| fault | jump (m/s) |", "|---|---|"]
    lines += [f"| joint {f['joint']} at {f['time']:g} s | {_g(f['jump_norm'], 1)} |" for f in m["faults"]]
    lines.append(f"| max velocity error after the first fault | {_g(m['max_velocity_error'], 3)} m/s |")
    lines.append(f"| min sigma(J_H) | {_g(m['min_sigma_reduced'])} m/rad at {m['time_of_min_sigma_reduced']:g} s |")
    return "\n".join(lines) + "\n"


TABLES = {"case-iii": case_iii_table, "panda": panda_table, "two-faults": two_faults_table}
"""Generated blocks of docs/simulation.md by marker name."""


def render(text: str) -> str:
    """``text`` with every generated block replaced by its table."""
    for name, table in TABLES.items():
        pattern = re.compile(rf"(<!-- generated: {name} -->\n).*?(<!-- end generated -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"docs/simulation.md has no block <!-- generated: {name} -->")
        rendered = table()
        text = pattern.sub(lambda m, rendered=rendered: m.group(1) + rendered + m.group(2), text)
    return text


def _copy(src: Path, dst: Path) -> None:
    data = src.read_bytes()
    atomic_write(dst, lambda f: f.write(data), binary=True)


def rerun(names) -> None:
    from ftqp.cli import main

    RUNS_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            out = Path(tmp) / name
            if main(["simulate", *RUNS[name], "--quiet", "--out", str(out)]) != 0:
                raise SystemExit(f"{command(name)} failed")
            _copy(out / "metrics.json", RUNS_DIR / f"{name}.json")
            for src, dst in FIGURES.get(name, {}).items():
                _copy(out / src, ROOT / "docs" / "img" / dst)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.docs_runs", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tables", action="store_true", help="only rewrite the tables from docs/runs/*.json")
    p.add_argument("--only", nargs="+", choices=sorted(RUNS), help="rerun these runs only")
    args = p.parse_args(argv)
    if not args.tables:
        rerun(args.only or list(RUNS))
    atomic_write_text(DOCS, render(DOCS.read_text()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

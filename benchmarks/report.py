"""The benchmark's outputs: a Markdown report, a CSV of the raw rows and a plot.

The report states what qpbenchmark reports state: the machine, the package
and solver versions, the solver settings, the tolerances of the success
criterion, then the results.
"""

from __future__ import annotations

import csv
import gzip
import importlib.metadata
import io
import math
import os
import platform
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ftqp._output import output_dir, staged_files

from . import metrics

PACKAGES = ("ftqp", "numpy", "scipy", "qpsolvers", "casadi", "daqp", "osqp", "proxsuite", "clarabel", "piqp",
            "highspy", "quadprog", "matplotlib")


def machine() -> dict[str, str]:
    """Platform, CPU model, logical cores and Python version."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "logical cores": str(os.cpu_count()),
        "python": platform.python_version(),
    }


def versions(packages: Iterable[str] = PACKAGES) -> dict[str, str]:
    """Installed versions of the packages (``"not installed"`` otherwise)."""
    out = {}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def backend_info(names: Iterable[str]) -> list[dict[str, str]]:
    """Version and settings of each backend, as ftqp configures it."""
    from ftqp.backends import registry

    rows = []
    for name in names:
        backend = registry.get(name)
        try:
            version = backend.version()
        except Exception as exc:  # a backend's version probe must not stop the report
            version = f"unknown ({type(exc).__name__})"
        settings = ", ".join(f"{k}={v}" for k, v in sorted(getattr(backend, "settings", {}).items())) or "defaults"
        rows.append({"backend": name, "version": version, "warm start": str(bool(backend.warm_start)),
                     "settings": settings})
    return rows


def _fmt(x, digits: int = 3) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf"
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.{digits - 1}e}"
        return f"{x:.{digits}g}"
    return str(x)


def table(rows: list[dict], columns: list[str], headers: list[str] | None = None) -> str:
    """A Markdown table of ``rows`` (dicts) with the given columns."""
    headers = headers or columns
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row.get(c, "")) for c in columns) + " |")
    return "\n".join(lines)


CSV_NAME = "results.csv.gz"
"""The raw rows, gzipped: a full run has 17,520 of them (``pandas.read_csv`` reads the file as it is)."""


def _csv_value(v):
    # Six significant digits: timings and residuals need no more, and the file stays small.
    return f"{v:.6g}" if isinstance(v, float) else v


def write_csv(rows: list[dict], path: Path) -> None:
    """The raw rows, one per (solver, setting, start, problem); private columns (``_...``) left out.

    Gzipped when ``path`` ends in ``.gz``, with no file name or time in the header, so that the same rows
    give the same bytes.
    """
    with open(path, "wb") as raw:
        if path.suffix == ".gz":
            with gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz:
                _write_rows(rows, io.TextIOWrapper(gz, newline=""))
        else:
            _write_rows(rows, io.TextIOWrapper(raw, newline=""))


def _write_rows(rows: list[dict], f: io.TextIOWrapper) -> None:
    if rows:
        columns = [k for k in rows[0] if not k.startswith("_")]
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: _csv_value(v) for k, v in row.items()} for row in rows)
    f.flush()
    f.detach()  # the caller closes the binary stream


def plot_time_vs_joints(rows: list[dict], path: Path, setting: str = "polished", start: str = "cold") -> None:
    """Median time per solve against the number of joints, one line per backend, log-log axes."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    sel = [r for r in rows if r["setting"] == setting and r["start"] == start]
    solvers = sorted({r["solver"] for r in sel})
    ns = sorted({r["n"] for r in sel})
    fig = Figure(figsize=(8.5, 5.2), dpi=110)
    ax = fig.subplots()
    # Ten distinct hues (tab10, not tab20's light/dark pairs); a CasADi plugin is dashed beside its namesake.
    markers = "osD^v<>phX*P"
    cmap = colormaps["tab10"]
    medians, lowest, highest = {}, np.inf, 0.0
    for i, solver in enumerate(solvers):
        ys = [np.median([r["time_us"] for r in sel if r["solver"] == solver and r["n"] == n]) for n in ns]
        medians[solver] = ys[-1]
        lowest, highest = min(lowest, min(ys)), max(highest, max(ys))
        ax.plot(ns, ys, marker=markers[i % len(markers)], color=cmap(i % 10), lw=1.6, ms=5, label=solver,
                ls="--" if solver.startswith("casadi:") else "-")
    # The legend in the order of the lines at the right edge, slowest first, so it reads like the plot.
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda k: -medians[labels[k]])
    ax.legend([handles[k] for k in order], [labels[k] for k in order], loc="center left",
              bbox_to_anchor=(1.01, 0.5), frameon=False, fontsize=9)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(ns)
    ax.set_xticklabels([str(n) for n in ns])
    ax.minorticks_off()
    ax.set_xticks(ns)
    if highest > 0:
        # Whole decades around the data, so that the fastest line sits above the lowest labelled tick.
        low, high = np.floor(np.log10(lowest)), np.ceil(np.log10(highest))
        ax.set_ylim(10.0**low, 10.0 ** max(high, low + 1))  # one decade at least: every time equal, on a decade
    by_n = {n: list(dict.fromkeys(r["family"] for r in sel if r["n"] == n)) for n in ns}
    ax.set_xlabel("number of joints n (" + "; ".join(f"{n}: {', '.join(f)}" for n, f in by_n.items()) + ")",
                  fontsize=8)
    ax.set_ylabel("median time per ftqp.solve call (µs)")
    ax.set_title(f"Lexicographic QP, every fault size and limit regime ({setting}, {start} start)")
    ax.grid(True, which="major", alpha=0.35)
    fig.tight_layout()
    fig.savefig(path)


def _by(rows, key):
    out: dict = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def _solver_tables(rows: list[dict], summary: list[dict]) -> list[str]:
    parts = []
    for setting in ("default", "polished", "raw"):
        for start in ("cold", "warm"):
            sel = sorted(
                (s for s in summary if s["setting"] == setting and s["start"] == start), key=lambda s: s["sgm"]
            )
            if not sel:
                continue
            parts.append(f"### {setting}, {start} start\n")
            parts.append(
                table(
                    sel,
                    ["solver", "problems", "success_rate", "sgm", "median_us", "p95_us", "median_error", "max_error"],
                    ["solver", "problems", "success (%)", "shifted geo. mean (1 = best)", "median (µs)", "p95 (µs)",
                     "median error (rad/s)", "max error (rad/s)"],
                )
            )
            parts.append("")
    return parts


def _regime_table(rows: list[dict], setting: str, start: str) -> str:
    sel = [r for r in rows if r["setting"] == setting and r["start"] == start]
    regimes = ("none", "some", "many")
    out = []
    for solver, rs in sorted(_by(sel, "solver").items()):
        row = {"solver": solver}
        for reg in regimes:
            g = [r for r in rs if r["regime"] == reg]
            row[f"{reg}_success"] = 100.0 * np.mean([r["success"] for r in g]) if g else float("nan")
            row[f"{reg}_median"] = float(np.median([r["time_us"] for r in g])) if g else float("nan")
        out.append(row)
    cols = ["solver"] + [f"{reg}_{k}" for reg in regimes for k in ("success", "median")]
    heads = ["solver"] + [f"{reg}: {k}" + (" (%)" if k == "success" else " (µs)") for reg in regimes
                          for k in ("success", "median")]
    return table(out, cols, heads)


def _family_table(rows: list[dict], setting: str, start: str) -> str:
    sel = [r for r in rows if r["setting"] == setting and r["start"] == start]
    families = list(dict.fromkeys(r["family"] for r in sel))
    out = []
    for solver, rs in sorted(_by(sel, "solver").items()):
        row = {"solver": solver}
        for fam in families:
            row[fam] = float(np.median([r["time_us"] for r in rs if r["family"] == fam]))
        out.append(row)
    return table(out, ["solver", *families], ["solver (median µs)", *families])


def _failures(rows: list[dict], limit: int = 25) -> str:
    bad = [r for r in rows if not r["success"]]
    if not bad:
        return "Every solve succeeded.\n"
    counts = {}
    for r in bad:
        key = (r["solver"], r["setting"])
        counts[key] = counts.get(key, 0) + 1
    lines = [f"{len(bad)} of {len(rows)} solves failed. By backend and setting: "
             + ", ".join(f"{s} ({st}): {c}" for (s, st), c in sorted(counts.items())) + ".", ""]
    worst = sorted(bad, key=lambda r: (r["setting"] != "polished", r["solver"], r["problem"]))[:limit]
    lines.append(f"The first {len(worst)} (polished setting first):\n")
    lines.append(table(worst, ["solver", "setting", "start", "problem", "status", "primal_residual",
                               "dual_residual_1", "dual_residual_2", "error"],
                       ["solver", "setting", "start", "problem", "status", "primal res.", "stage-1 dual res.",
                        "stage-2 dual res.", "error (rad/s)"]))
    return "\n".join(lines) + "\n"


def targets_table(throughput: dict | None, overhead: dict | None) -> list[dict]:
    """One row per target of the issue: what it asks, what was measured, whether it holds."""
    rows = []
    if throughput:
        rows.append({"target": "closed_form_batch, 7-joint arm, 3-row task: >= 1,000,000 single-fault mappings/s",
                     "measured": f"{throughput['batch_rate']:,.0f} /s", "met": throughput["rate_ok"]})
        rows.append({"target": "closed_form_batch >= 20x the per-fault np.linalg.pinv loop",
                     "measured": f"{throughput['speedup']:.0f}x ({throughput['pinv_loop_rate']:,.0f} /s for the loop)",
                     "met": throughput["speedup_ok"]})
    if overhead:
        rows.append({"target": "ftqp.solve(solver='daqp'), Panda single fault, active limits: <= 1.5x the two "
                               "stages on daqp.solve directly",
                     "measured": f"{overhead['solve_vs_daqp_direct']:.2f}x ({overhead['solve_daqp_us']:.0f} µs vs "
                                 f"{overhead['direct_daqp_us']:.0f} µs)",
                     "met": overhead["solve_vs_daqp_direct_ok"]})
        if "solve_vs_pipeline" in overhead:
            rows.append({"target": "ftqp.solve(solver='daqp') no slower than qpsolvers solve_ls + solve_qp on DAQP",
                         "measured": f"{overhead['solve_vs_pipeline']:.2f}x ({overhead['solve_daqp_us']:.0f} µs vs "
                                     f"{overhead['pipeline_us']:.0f} µs)",
                         "met": overhead["solve_vs_pipeline_ok"]})
        rows.append({"target": "fast path (no limit active): <= 2x ftqp.closed_form",
                     "measured": f"{overhead['fast_path_vs_closed_form']:.2f}x ({overhead['fast_path_us']:.0f} µs vs "
                                 f"{overhead['closed_form_us']:.0f} µs)",
                     "met": overhead["fast_path_vs_closed_form_ok"]})
        limit = overhead.get("panda_7_single_faults_target_ms", 1.0)
        rows.append({"target": f"all 7 single faults of the Panda, active limits, lexicographic DAQP: < {limit:g} ms "
                               "in total",
                     "measured": f"{overhead['panda_7_single_faults_ms']:.2f} ms",
                     "met": overhead["panda_7_single_faults_ok"]})
    return rows


def write_report(
    out_dir: Path,
    *,
    command: str,
    duration_s: float,
    problems: list,
    rows: list[dict],
    summary: list[dict],
    solvers: list[str],
    repeats: int,
    throughput: dict | None,
    overhead: dict | None,
    simulation: list[dict] | None,
    time_limit_us: float,
    started: str,
) -> Path:
    """Write ``REPORT.md``, ``results.csv.gz`` and ``time_vs_joints.png`` into ``out_dir`` (all three or none).

    The folder is created if missing, and removed again if a failure leaves it empty.
    """
    # Each file is written under a temporary name and the set renamed into place at the end: an interrupted
    # or failed write leaves the previous report whole, not a new table beside an old text.
    with output_dir(out_dir) as out, staged_files(out, (CSV_NAME, "time_vs_joints.png", "REPORT.md")) as parts:
        return _write_report(out, parts, command=command, duration_s=duration_s, problems=problems, rows=rows,
                             summary=summary, solvers=solvers, repeats=repeats, throughput=throughput,
                             overhead=overhead, simulation=simulation, time_limit_us=time_limit_us, started=started)


def _write_report(out_dir: Path, parts: dict[str, Path], *, command, duration_s, problems, rows, summary, solvers,
                  repeats, throughput, overhead, simulation, time_limit_us, started) -> Path:
    from .problems import REGIMES, SOME_FRACTION, TIGHT_MANY, TIGHT_SOME, WIDE

    write_csv(rows, parts[CSV_NAME])
    if rows:
        plot_time_vs_joints(rows, parts["time_vs_joints.png"])

    md = ["# ftqp solver benchmark", ""]
    md.append(f"Generated by `{command}` on {started} UTC in {duration_s:.0f} s. Raw rows: "
              f"[{CSV_NAME}]({CSV_NAME}).\n")
    md.append("## Targets\n")
    md.append(table(targets_table(throughput, overhead), ["target", "measured", "met"]))
    md.append("")

    md.append("## Machine\n")
    md.append(table([{"property": k, "value": v} for k, v in machine().items()], ["property", "value"]))
    md.append("\nTimes are wall-clock (`time.perf_counter`) medians; the machine's other work adds noise, ratios "
              "are measured in the same run. The overhead timings run with the garbage collector off, as `timeit` "
              "does.\n")
    md.append("## Versions\n")
    md.append(table([{"package": k, "version": v} for k, v in versions().items()], ["package", "version"]))
    md.append("")
    if solvers:
        md.append("### Backends and their settings\n")
        md.append(table(backend_info(solvers), ["backend", "version", "warm start", "settings"]))
        md.append("")

    md.append("## Method\n")
    fam_counts = _by([{"family": p.family, "regime": p.regime, "active": p.closed_form_active} for p in problems],
                     "family")
    md.append(
        f"{len(problems)} problems: one locked-joint fault of one arm at one configuration, with joint limits "
        "(docs/qp.md), solved by the lexicographic QP (`ftqp.solve(..., fast_path=False)`, so every backend "
        f"solves it even when no limit is active). Limit regimes: `none` (dqd_max bound {WIDE}x max|u_cf|, where u_cf "
        f"is the closed form), `some` (a dqd_max bound of {TIGHT_SOME}x max|u_cf| on {SOME_FRACTION:.0%} of the cases, "
        f"{WIDE}x on the others), `many` ({TIGHT_MANY}x on every joint). Velocity limits are the arm's own where it "
        "has them, widened where the closed form would break them.\n"
    )
    counts = []
    for fam, ps in fam_counts.items():
        row = {"family": fam, "problems": len(ps)}
        for reg in REGIMES:
            g = [p for p in ps if p["regime"] == reg]
            row[reg] = f"{len(g)} ({sum(p['active'] for p in g)} active)"
        counts.append(row)
    md.append(table(counts, ["family", "problems", *REGIMES],
                    ["family", "problems", *(f"{r} (limits active)" for r in REGIMES)]))
    md.append("")
    tol = metrics.TOLERANCES
    md.append(
        "**Success** (as in qpbenchmark): the solver returned an answer, it satisfies the bounds (primal residual "
        f"<= {tol['primal']:g}, relative to max(1, |bound|)), and the KKT conditions of both lexicographic stages "
        f"hold (dual residuals <= {tol['dual']:g}, relative), checked independently of the solver by "
        "`benchmarks.metrics.check` (stage-1 projected gradient; stage-2 stationarity with multipliers fitted by "
        f"bounded least squares; bounds within {tol['active']:g} count as touched), and ftqp's certificate "
        "(`ftqp.qp.kkt.certify`: each multiplier measured along the direction its joint alone moves the end "
        "effector, docs/qp.md), which catches the wrong faces of ill-conditioned J_H that raw residuals accept.\n\n"
        "**Accuracy**: max |u - u_ref| (rad/s), u_ref the closed form (Eq. 56) when no limit is active, otherwise "
        "the successful polished answer (of any backend) with the smallest KKT residuals.\n\n"
        f"**Time**: median of {repeats} calls after one untimed set-up call (CasADi builds its solver there); "
        "`warm`: `initvals` is the answer to the same fault one control period (1 ms) earlier. "
        f"**Shifted geometric mean**: exp(mean(log(t + {metrics.SHIFT:g}))) - {metrics.SHIFT:g} with t in µs, "
        f"failures counted at the time limit {time_limit_us:g} µs, divided by the best backend's (qpbenchmark's "
        "shgeom, shift 10). Settings: `default` is `ftqp.solve` as it is by default (the solver's answer polished "
        "by ftqp's active-set method, and ftqp's own active-set solve when the solver fails or cannot be "
        "certified); `polished` is the same with `strict=True` (the backend as it is, no fallback); `raw` is "
        "`polish=False, strict=True` (the solver's own answer, clipped into the box).\n"
    )

    if throughput:
        md.append("## Closed-form throughput\n")
        md.append(
            f"Every single fault of {throughput['mappings'] // 7:,} random Panda configurations (3-row task, "
            f"{throughput['mappings']:,} mappings), on the same data in the same run:\n"
        )
        md.append(table([
            {"method": "closed_form_batch (one call)", "rate": throughput["batch_rate"],
             "per": f"{throughput['batch_ns_per_mapping']:.0f} ns"},
            {"method": "np.linalg.pinv per fault", "rate": throughput["pinv_loop_rate"],
             "per": f"{throughput['pinv_us_per_mapping']:.1f} µs"},
            {"method": "ftqp.closed_form per fault", "rate": throughput["closed_form_rate"],
             "per": f"{1e6 / throughput['closed_form_rate']:.1f} µs"},
        ], ["method", "rate", "per"], ["method", "mappings / s", "per mapping"]))
        md.append(f"\nLargest difference between the batch and the pinv loop: {throughput['max_difference']:.1e} "
                  f"rad/s; members on the SVD route: {throughput['svd_route_members']}.\n")

    if overhead:
        md.append("## Overhead of ftqp.solve\n")
        md.append(table([
            {"what": "ftqp.solve(solver='daqp'), active limits", "us": overhead["solve_daqp_us"]},
            {"what": "the same two stages on daqp.solve directly", "us": overhead["direct_daqp_us"]},
            *([{"what": "qpsolvers solve_ls + solve_qp on DAQP", "us": overhead["pipeline_us"]}]
              if "pipeline_us" in overhead else []),
            {"what": "ftqp.solve, no limit active (fast path)", "us": overhead["fast_path_us"]},
            {"what": "ftqp.closed_form", "us": overhead["closed_form_us"]},
            {"what": "all 7 single faults, active limits (total)", "us": overhead["panda_7_single_faults_ms"] * 1e3},
        ], ["what", "us"], ["Panda, medians", "time (µs)"]))
        md.append(
            f"\n{overhead['cases_active']} faults with active limits, {overhead['cases_free']} without; largest "
            f"difference between ftqp.solve and the direct stages: {overhead['max_difference_solve_vs_direct']:.1e} "
            "rad/s (ftqp polishes, the direct stages do not). Judged by the success test of the solver comparison "
            f"(bounds and KKT of both stages): ftqp.solve {overhead.get('success_solve', '?')} of "
            f"{overhead['cases_active']}, the direct stages {overhead.get('success_direct', '?')} of "
            f"{overhead['cases_active']} (DAQP regularises stage 1's singular Hessian, eps_prox, and stops at its "
            "tolerances)"
            + (f", the qpsolvers pipeline {overhead['success_pipeline']} of {overhead['cases_active']} (its jump "
               f"{overhead['max_jump_excess_pipeline_mps']:.1e} m/s above ftqp's at most)"
               if "success_pipeline" in overhead else "")
            + ". Where ftqp.solve's time goes "
            f"(cProfile, {overhead['profile_calls']} calls on one fault, cumulative):\n"
        )
        md.append("```\n" + overhead["profile"] + "\n```\n")

    if rows:
        md.append("## Solver comparison\n")
        md.append("![time per solve against the number of joints](time_vs_joints.png)\n")
        md.extend(_solver_tables(rows, summary))
        md.append("### By limit regime (polished, cold start)\n")
        md.append(_regime_table(rows, "polished", "cold"))
        md.append("\n### Median time by family (polished, cold start)\n")
        md.append(_family_table(rows, "polished", "cold"))
        md.append("\n### Failures\n")
        md.append(_failures(rows))

    if simulation:
        md.append("## Simulation\n")
        columns = list(dict.fromkeys(k for r in simulation for k in r))
        md.append(table(simulation, columns))
        md.append("")

    # The qpbenchmark cross-check is measured by its own command (benchmarks/qpbenchmark_crosscheck.py); a
    # rewritten report keeps its section.
    crosscheck = out_dir / "qpbenchmark" / "CROSSCHECK.md"
    if crosscheck.is_file():
        md.append(crosscheck.read_text().rstrip("\n") + "\n")

    parts["REPORT.md"].write_text("\n".join(md) + "\n")
    return out_dir / "REPORT.md"

"""REPORT.md and plots of the controller benchmark (:mod:`benchmarks.controllers`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftqp._output import atomic_savefig, atomic_write_text

KINDS = ("velocity", "acceleration", "position")
LIMIT_AWARE = ("qp", "mpc", "oracle")
TIE = 0.005
"""Relative difference in integrated velocity error within which two runs are reported as a tie."""
TARGET_N10_MS = 1.0
TARGET_N150_MS = 5.0
HEADLINE = "mpc hpipm N=150 preview plan"
"""The configuration the report leads with (:data:`benchmarks.controllers.HEADLINE`)."""


def _table(header: list[str], rows: list[list]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
        ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]


def _fmt(x, unit_scale=1.0, digits=3) -> str:
    if x is None:
        return "never"
    return f"{x * unit_scale:.{digits}g}"


def _by(data: dict) -> dict[tuple[str, str], dict]:
    return {(r["scenario"], r["controller"]): r for r in data["rows"]}


def limit_bound(data: dict) -> list[str]:
    """Scenarios where the paper's compensation breaks a limit: the limits bind on any limit-aware controller."""
    by = _by(data)
    return [c["name"] for c in data["cases"] if by.get((c["name"], "compensate"), {}).get("limit_violations", 0) > 0]


def greedy_bound(data: dict) -> list[str]:
    """Scenarios where the greedy qp is limit-bound: a position or braking bound holds one of its healthy joints
    on some step after the fault (``bound_steps``, :class:`benchmarks.controller_oracle.BoundQP`)."""
    by = _by(data)
    return [c["name"] for c in data["cases"] if by.get((c["name"], "qp"), {}).get("bound_steps", 0) > 0]


def _compare(by: dict, scenarios: list[str], lab: str) -> dict:
    """mpc run ``lab`` against the greedy qp on ``scenarios``: lower, tied (within :data:`TIE`), later recoveries."""
    pairs = [(by[s, "qp"], by[s, lab]) for s in scenarios if (s, lab) in by and "error" not in by[s, lab]]
    rel = [m["integrated_velocity_error_m"] / q["integrated_velocity_error_m"] - 1 if q["integrated_velocity_error_m"]
           else 0.0 for q, m in pairs]
    lower = sum(m["integrated_velocity_error_m"] < q["integrated_velocity_error_m"] for q, m in pairs)
    later = [(q["scenario"], None if m["recovery_s"] is None else m["recovery_s"] - (q["recovery_s"] or 0.0))
             for q, m in pairs if not _no_later(m["recovery_s"], q["recovery_s"])]
    return {"n": len(pairs), "lower": lower, "tied": sum(abs(r) <= TIE for r in rel),
            "clearly_lower": sum(r < -TIE for r in rel), "later": [s for s, _ in later], "later_by": later}


def targets(data: dict) -> dict:
    """The issue's targets, measured: on the scenarios where the greedy qp is limit-bound (``mpc``) and, as
    before, where the paper's compensation breaks a limit (``mpc_all``)."""
    by = _by(data)
    names = [c["name"] for c in data["cases"]]
    aware = [lab for lab in data["controllers"] if lab.split()[0] in LIMIT_AWARE]
    bad = [(s, c) for (s, c), r in by.items() if c in aware and (r.get("error") or r["limit_violations"])]
    bound, greedy = limit_bound(data), greedy_bound(data)
    out = {"violations": bad, "limit_bound": bound, "greedy_bound": greedy, "mpc": {}, "mpc_all": {}}
    for lab in [c for c in data["controllers"] if c.startswith("mpc") and any(f"N={n}" in c for n in (50, 150))]:
        out["mpc"][lab] = _compare(by, greedy, lab)
        out["mpc_all"][lab] = _compare(by, bound, lab)
    if "oracle" in data["controllers"]:
        out["oracle"] = _compare(by, names, "oracle")
    out["names"] = names
    return out


def _no_later(mpc: float | None, qp: float | None) -> bool:
    if mpc is None:
        return qp is None
    return qp is None or mpc <= qp + 1e-12


def _summary_rows(data: dict) -> list[list]:
    rows = []
    for lab in data["controllers"]:
        rs = [r for r in data["rows"] if r["controller"] == lab and "error" not in r]
        errors = sum(1 for r in data["rows"] if r["controller"] == lab and "error" in r)
        if not rs:
            continue
        viol = []
        for k in KINDS:
            steps = sum(r["violations"].get(k, {}).get("steps", 0) for r in rs)
            worst = max(r["violations"].get(k, {}).get("worst_excess", 0.0) for r in rs)
            viol.append(f"{steps} / {worst:.2g}" if steps else "0")
        integ = np.array([r["integrated_velocity_error_m"] for r in rs]) * 1e3
        rec = [r["recovery_s"] for r in rs]
        recovered = [x for x in rec if x is not None]
        step = np.array([r.get("solve_ms_median", r["step_ms_median"]) for r in rs])
        p95 = max(r.get("solve_ms_p95", r["step_ms_p95"]) for r in rs)
        mx = max(r.get("solve_ms_max", r["step_ms_max"]) for r in rs)
        cpu = [r["solve_cpu_ms_median"] for r in rs if "solve_cpu_ms_median" in r]
        rows.append([lab, len(rs), *viol, f"{np.median(integ):.3g}", f"{len(recovered)}/{len(rs)}",
                     f"{np.median(recovered) * 1e3:.0f}" if recovered else "-",
                     f"{max(r['max_position_error_m'] for r in rs) * 1e3:.3g}",
                     f"{np.median(step):.3g} / {p95:.3g} / {mx:.3g}",
                     f"{np.median(cpu):.3g}" if cpu else "", sum(r["failures"] for r in rs) + errors])
    return rows


def _scenario_rows(data: dict, cols: list[str]) -> list[list]:
    by = _by(data)
    bound = set(limit_bound(data))
    rows = []
    for c in data["cases"]:
        q = by.get((c["name"], "qp"), {})
        held = f"{q['bound_steps']} ({', '.join(map(str, q['bound_joints']))})" if q.get("bound_steps") else "0"
        row = [c["name"], "yes" if c["name"] in bound else "no", held if "bound_steps" in q else "-"]
        for lab in cols:
            r = by.get((c["name"], lab))
            if r is None or "error" in r:
                row.append("-" if r is None else "error")
                continue
            row.append(f"{r['integrated_velocity_error_m'] * 1e3:.3g} / {_fmt(r['recovery_s'], 1e3, 3)}")
        rows.append(row)
    return rows


def plot(data: dict, out: Path) -> list[str]:
    """Integrated velocity error of qp against mpc per scenario (filled: the greedy qp is limit-bound)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = _by(data)
    bound = set(greedy_bound(data))
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    for lab, marker in (("mpc hpipm N=150", "v"), ("mpc hpipm N=150 ramp", "o"), (HEADLINE, "s")):
        for filled in (True, False):
            pts = [(by[c, "qp"]["integrated_velocity_error_m"], by[c, lab]["integrated_velocity_error_m"])
                   for c in (x["name"] for x in data["cases"])
                   if (c, lab) in by and "error" not in by[c, lab] and (c in bound) == filled]
            if pts:
                x, y = np.array(pts).T * 1e3
                ax.scatter(x, y, marker=marker, facecolors=None if filled else "none",
                           edgecolors=f"C{'vos'.index(marker)}", color=f"C{'vos'.index(marker)}",
                           label=f"{lab}, {'greedy qp limit-bound' if filled else 'not limit-bound'}")
    lim = ax.get_xlim()[1], ax.get_ylim()[1]
    top = max(lim)
    ax.plot([0, top], [0, top], "k--", lw=0.8, label="equal")
    ax.set_xlabel("greedy qp: integrated end-effector velocity error (mm)")
    ax.set_ylabel("mpc: integrated end-effector velocity error (mm)")
    ax.set_title("Per scenario, mpc against the greedy qp (below the line: mpc better)", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    name = "integrated_error.png"
    atomic_savefig(fig, out / name, dpi=110)
    plt.close(fig)
    return [name]


def write_report(data: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    figures = plot(data, out)
    t = targets(data)
    n_cases = len(data["cases"])
    lines = ["# Controller benchmark", "",
             f"Generated by `python -m benchmarks.controllers{' --quick' if data['quick'] else ''}` "
             f"({data['wall_s'] / 60:.1f} min on the 2-core machine; on a loaded machine wall times are inflated, "
             "the processor-time column is the solver's own work). Scenarios: "
             f"{n_cases}, dt = {data['dt'] * 1e3:g} ms, a {data['duration']:g} s Cartesian straight line at "
             f"{data['peak_speed']:g} m/s peak, the first fault at its middle with a joint "
             f"{data['margin']:g} rad (0.5x to 2x) from a position limit moving towards it "
             "(benchmarks/controller_scenarios.py). Recovered: the end-effector velocity error stays below "
             f"{data['recovery_tol'] * 1e3:g} mm/s for good. The issue's target is about the scenarios where the "
             "*greedy qp is limit-bound*: its own position or braking bounds shape its answer (a bound of that "
             "kind holds one of its healthy joints on some step after the fault); the previous report counted "
             "the scenarios where the paper's compensation breaks a limit, which are all of them, and both are "
             "reported.", "", "## Arms and limits", ""]
    lines += [f"- **{a}**: {note}" for a, note in data["arms"].items()]
    lines += ["", "## Targets", ""]
    missed = ", ".join(f"{c} on {s}" for s, c in t["violations"])
    lines.append(f"- mpc and greedy qp without limit violation (or error) on every scenario: "
                 f"{'met' if not missed else 'missed: ' + missed}.")
    lines.append(f"- Scenarios where the greedy qp is limit-bound (a position or braking bound holds one of its "
                 f"healthy joints on some step after the fault): {len(t['greedy_bound'])} of {n_cases} "
                 f"({', '.join(t['greedy_bound']) or 'none'}). The paper's compensation breaks a limit on "
                 f"{len(t['limit_bound'])} of {n_cases}.")
    if HEADLINE in t["mpc"]:
        lines.append(f"- Headline, chosen before the run ({HEADLINE}: the task plan of StepState.preview as the target "
                     "over the longest horizon within the speed target, with the Jacobian along the plan; "
                     "docs/simulation.md says why). "
                     + _target_line(HEADLINE, t["mpc"][HEADLINE], "greedy-limit-bound").removeprefix(f"- {HEADLINE}: "))
    for key, where in (("mpc", "greedy-limit-bound"), ("mpc_all", "compensation-breaking")):
        for lab, v in t[key].items():
            lines.append(_target_line(lab, v, where))
    lines += _speed_lines(data)
    lines += ["", "## Reading", "", *_headroom(t), *_reading(data)]
    lines += ["", "## Per controller", "",
              "Violations: samples over a limit / worst excess (rad/s, rad/s^2, rad). Integrated error: "
              "median over scenarios of the integral of the end-effector velocity error from the first fault (mm). "
              "Step time: mpc, the conic solve (CasADi call); others, the whole controller call; medians per "
              "scenario, their median / worst p95 / worst max (ms).", ""]
    lines += _table(["controller", "runs", "velocity", "acceleration", "position", "integrated error (mm)",
                     "recovered", "median recovery (ms)", "largest position error (mm)",
                     "step time median / p95 / max (ms)", "solve processor time, median (ms)", "failures"],
                    _summary_rows(data))
    cols = [c for c in ("compensate", "qp", "mpc hpipm N=10", "mpc hpipm N=50", "mpc hpipm N=150",
                        "mpc hpipm N=50 norm", "mpc hpipm N=150 norm", "mpc hpipm N=50 ramp", "mpc hpipm N=150 ramp",
                        "mpc hpipm N=50 preview", "mpc hpipm N=150 preview", "mpc hpipm N=50 preview plan",
                        HEADLINE, "oracle", "mpc hpipm N=50 plan")
            if c in data["controllers"]]
    lines += ["", "## Per scenario", "", "Integrated velocity error (mm) / time to recover (ms). Greedy bound: the "
              "greedy qp's steps held by a position or braking bound (its joints, 1-based); compensation breaks: "
              "the paper's compensation breaks a limit.", ""]
    lines += _table(["scenario", "compensation breaks", "greedy bound", *cols], _scenario_rows(data, cols))
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    lines += ["", "Rerun: `python -m benchmarks.controllers` (`--quick`: 4 scenarios; `--all-plugins`: also OSQP "
              "on the staged layout at N = 50 and 150 on every fourth scenario, slow; `--report-only`: this "
              "report again from results.json).", ""]
    atomic_write_text(out / "REPORT.md", "\n".join(lines))


def _target_line(lab: str, v: dict, where: str) -> str:
    share = v["lower"] / v["n"] if v["n"] else float("nan")
    later = ", ".join(f"{sc} ({'never recovers' if d is None else f'+{d * 1e3:.0f} ms'})" for sc, d in v["later_by"])
    verdict = "met" if v["n"] and share >= 0.8 else "missed"
    return (f"- {lab}: integrated velocity error below the greedy qp's on {v['lower']} of {v['n']} {where} "
            f"scenarios ({share:.0%}; target >= 80 %: {verdict}; lower by more than {TIE:.1%}: "
            f"{v['clearly_lower']}, within {TIE:.1%}: {v['tied']}); recovers no later on every one: "
            f"{'yes' if not v['later'] else 'no, later on ' + later}.")


def _reading(data: dict) -> list[str]:
    """How far the mpc runs are from the greedy qp's, relative, on the compensation-breaking scenarios."""
    by = _by(data)
    bound = limit_bound(data)
    out = []
    for lab in [c for c in data["controllers"] if c.startswith("mpc")]:
        d = [by[s, lab]["integrated_velocity_error_m"] / by[s, "qp"]["integrated_velocity_error_m"] - 1
             for s in bound if (s, lab) in by and "error" not in by[s, lab]
             and by[s, "qp"]["integrated_velocity_error_m"] > 0]
        if d:
            out.append(f"- {lab}: integrated velocity error relative to the greedy qp's, median {np.median(d):+.2%}, "
                       f"from {min(d):+.1%} to {max(d):+.1%} over {len(d)} scenarios.")
    return out


def _headroom(t: dict) -> list[str]:
    """What a perfect preview of the reference gains over the greedy qp (the most any plan could)."""
    v = t.get("oracle")
    if not v:
        return []
    return [f"- oracle (mpc over the rest of the run with the healthy run's future velocity as its target, "
            f"benchmarks/controller_oracle.py): integrated velocity error below the greedy qp's by more than "
            f"{TIE:.1%} on {v['clearly_lower']} of {v['n']} scenarios, within {TIE:.1%} on {v['tied']}."]


def _speed_lines(data: dict) -> list[str]:
    out = []
    for lab, target in (("mpc hpipm N=10", TARGET_N10_MS), ("mpc qpoases N=10", TARGET_N10_MS),
                        ("mpc hpipm N=150", TARGET_N150_MS), (HEADLINE, TARGET_N150_MS),
                        ("mpc osqp N=150", TARGET_N150_MS)):
        rs = [r for r in data["rows"] if r["controller"] == lab and "solve_ms_median" in r]
        if not rs:
            continue
        wall = float(np.median([r["solve_ms_median"] for r in rs]))
        cpu = float(np.median([r["solve_cpu_ms_median"] for r in rs]))
        verdict = "met" if wall < target else ("met in processor time only" if cpu < target else "missed")
        out.append(f"- Speed, {lab}: median solve {wall:.3g} ms wall, {cpu:.3g} ms processor time "
                   f"(target < {target:g} ms: {verdict}).")
    return out


__all__ = ["greedy_bound", "limit_bound", "plot", "targets", "write_report"]

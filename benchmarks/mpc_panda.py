"""The mpc controller on ``panda-limits``: the table of docs/simulation.md and the README's comparison figure.

Runs the greedy qp (without and with the position feedback K = 20 1/s) and the mpc controller (qpOASES dense
at N = 1 and 10, hpipm staged at N = 10, 50 and 150, and N = 50 with the Jacobian along the plan, all with the
task plan over the horizon as their target, the default; and qpOASES N = 10 and hpipm N = 150 with the target
held over the horizon, as without a plan) on the
``panda-limits`` scenario (dt = 1 ms), writes docs/runs/mpc-panda.json, renders its table into
docs/simulation.md and draws docs/img/mpc_panda.png.

    python -m benchmarks.mpc_panda
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ftqp._output import atomic_savefig, atomic_write_text
from ftqp.controllers import MPCController
from ftqp.simulation import scenarios, simulate

ROOT = Path(__file__).resolve().parents[1]

RUNS = (
    ("greedy qp", "qp", 0.0),
    ("greedy qp, feedback 20", "qp", 20.0),
    ("mpc qpoases N=1", dict(horizon=1, plugin="qpoases"), 0.0),
    ("mpc qpoases N=10 (default)", dict(horizon=10, plugin="qpoases"), 0.0),
    ("mpc hpipm N=10", dict(horizon=10, plugin="hpipm"), 0.0),
    ("mpc hpipm N=50", dict(horizon=50, plugin="hpipm"), 0.0),
    ("mpc hpipm N=150", dict(horizon=150, plugin="hpipm"), 0.0),
    ("mpc hpipm N=50, Jacobian along the plan", dict(horizon=50, plugin="hpipm", jacobian="plan"), 0.0),
    ("mpc qpoases N=10, target held", dict(horizon=10, plugin="qpoases", target="held"), 0.0),
    ("mpc hpipm N=150, target held", dict(horizon=150, plugin="hpipm", target="held"), 0.0),
)
"""Label, controller (name or MPCController arguments), simulate's feedback gain (1/s)."""

FIGURE_RUNS = ("greedy qp", "greedy qp, feedback 20", "mpc qpoases N=10 (default)", "mpc hpipm N=150")


def run() -> tuple[dict, dict]:
    sc = scenarios.get_scenario("panda-limits")
    rows, results = {}, {}
    for label, ctrl, feedback in RUNS:
        controller = MPCController(**ctrl) if isinstance(ctrl, dict) else ctrl
        tic = time.perf_counter()
        res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=controller, dt=sc.dt,
                       nominal=sc.nominal, feedback=feedback)
        m, x = res.metrics, res.extra
        row = {"limit_violations": m.limit_violations, "rms_position_error_mm": m.rms_position_error * 1e3,
               "final_position_error_mm": m.final_position_error * 1e3,
               "max_position_error_mm": m.max_position_error * 1e3, "rms_velocity_error_m_s": m.rms_velocity_error,
               "wall_s": time.perf_counter() - tic}
        if "mpc_solves" in x:
            row.update(solve_ms_median=x["mpc_solve_ms_median"], solve_ms_p95=x["mpc_solve_ms_p95"],
                       solve_ms_max=x["mpc_solve_ms_max"], solve_cpu_ms_median=x["mpc_solve_cpu_ms_median"],
                       fallbacks=x["mpc_fallbacks"])
        rows[label] = row
        results[label] = res
        print(label, {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    return rows, results


DOC = ROOT / "docs" / "simulation.md"
MARK = "<!-- generated: mpc-panda -->\n", "<!-- end generated -->"


def table(rows: dict) -> str:
    """docs/simulation.md's table of the runs (the block between :data:`MARK`)."""
    out = ["| run | limit violations | RMS / final / max position error (mm) | RMS velocity error (m/s) "
           "| solve per step, median / p95 (ms) | processor time per solve, median (ms) |", "|---|---|---|---|---|---|"]
    for label, r in rows.items():
        solve = f"{r['solve_ms_median']:.2g} / {r['solve_ms_p95']:.2g}" if "solve_ms_median" in r else ""
        cpu = f"{r['solve_cpu_ms_median']:.2g}" if "solve_cpu_ms_median" in r else ""
        out.append(f"| {label} | {r['limit_violations']} | {r['rms_position_error_mm']:.2f} / "
                   f"{r['final_position_error_mm']:.2f} / {r['max_position_error_mm']:.2f} | "
                   f"{r['rms_velocity_error_m_s']:.3f} | {solve} | {cpu} |")
    return "\n".join(out) + "\n"


def render(text: str, rows: dict) -> str:
    """``text`` with the block between :data:`MARK` replaced by :func:`table`."""
    head, rest = text.split(MARK[0], 1)
    _, tail = rest.split(MARK[1], 1)
    return head + MARK[0] + table(rows) + MARK[1] + tail


def figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.6), sharex=True)
    t_fault = None
    for i, label in enumerate(FIGURE_RUNS):
        res = results[label]
        first = res.fault_records[0].step
        t_fault = res.t[first]
        verr = np.linalg.norm(res.xd_actual - res.xd_actual_healthy, axis=1)
        perr = np.linalg.norm(res.x - res.x_ref, axis=1)
        style = {"color": f"C{i}", "lw": 1.4, "ls": "-" if "mpc" in label else "--"}
        top.plot(res.t, verr, label=label, **style)
        bottom.plot(res.t, perr * 1e3, **style)
    for ax in (top, bottom):
        ax.axvline(t_fault, color="k", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
        ax.set_xlim(t_fault - 0.05, res.t[-1])  # before the fault every run is the healthy arm's
    top.text(t_fault, top.get_ylim()[1] * 0.92, " joint 2 locks", fontsize=8, va="top")
    top.set_ylabel("end-effector velocity error (m/s)")
    bottom.set_ylabel("position error (mm)")
    bottom.set_xlabel("time (s)")
    top.set_title("Panda with its limits (panda-limits): greedy qp against mpc, no limit violated", fontsize=10)
    top.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def main() -> int:
    rows, results = run()
    atomic_write_text(ROOT / "docs" / "runs" / "mpc-panda.json", json.dumps(rows, indent=1) + "\n")
    figure(results, ROOT / "docs" / "img" / "mpc_panda.png")
    atomic_write_text(DOC, render(DOC.read_text(), rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

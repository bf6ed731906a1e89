"""Where an mpc step's time goes on hpipm: the conic call against Python's building, per horizon and setting.

One controller-benchmark scenario (the first, Panda) is run once per horizon N = 10, 50, 150 with the mpc
controller's defaults; every fifth plan after the fault is recorded (its data and warm start) and solved
again, in the same process, by:

- ``default``: the staged layout as the controller builds it (known start eliminated, only the tracked
  joints' positions) on hpipm with ``mpc_plugins.HPIPM_OPTIONS``;
- ``balance``: the same layout, hpipm's "balance" mode (the previous setting);
- ``all positions``: every healthy joint's position kept in the states, default settings;
- ``all positions, balance``: both, the layout and setting before this benchmark's changes (but for the
  eliminated start).

Per variant: processor time of the conic call (median, ms), the part HPIPM reports as its own solver
time, the iterations, and the plan's objective against the default's (the QP's own cost). Per horizon:
the processor time of building the plan's data in Python (``_horizon`` and the layout's ``data``).

    python -m benchmarks.mpc_speed          # about a minute; writes benchmarks/results/mpc_speed/REPORT.md
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ftqp._output import atomic_write_text
from ftqp.controllers import MPCController, MPCWeights
from ftqp.controllers.mpc import BRAKE_CHORDS
from ftqp.controllers.mpc_layouts import StagedLayout
from ftqp.controllers.mpc_plugins import HPIPM_OPTIONS, plugin_options
from ftqp.simulation import simulate

from . import controller_scenarios as cs

OUT = Path(__file__).resolve().parent / "results" / "mpc_speed"
HORIZONS = (10, 50, 150)
BALANCE = {"mode": "balance", "warm_start": 0, "iter_max": 100}


def _record(case, N: int) -> tuple[MPCController, list, dict]:
    """Run the scenario at horizon N; every fifth plan's (Horizon, warm start), and the build times."""
    ctrl = MPCController(horizon=N, plugin="hpipm", weights=MPCWeights(feedback=0.0))
    plans, build = [], {"horizon": [], "data": []}
    horizon, solve = ctrl._horizon, ctrl._solve

    def timed_horizon(step, idx, guess):
        tic = time.process_time()
        hz = horizon(step, idx, guess)
        build["horizon"].append(time.process_time() - tic)
        return hz

    def recording_solve(hz, guess):
        if ctrl.solves % 5 == 0:
            plans.append((hz, guess))
        layout, _ = ctrl._built(hz)
        tic = time.process_time()
        layout.data(hz, np.tile(hz.v_prev, (hz.N, 1)) if guess is None else guess)
        build["data"].append(time.process_time() - tic)
        return solve(hz, guess)

    ctrl._horizon, ctrl._solve = timed_horizon, recording_solve
    simulate(case.arm, case.trajectory, case.q0, case.faults, controller=ctrl, dt=cs.DT, nominal="resolved")
    return ctrl, plans, build


def _variant(plans, tracked_only: bool, hpipm: dict) -> dict:
    import casadi as ca

    cpu, own, iters, costs, failures = [], [], [], [], 0
    solvers: dict = {}
    for hz, guess in plans:
        tracked = hz.tracked_joints if tracked_only else tuple(range(hz.nh))
        key = (hz.nh, tracked)
        if key not in solvers:
            layout = StagedLayout(hz.N, hz.nh, hz.dt, BRAKE_CHORDS, tracked)
            options = plugin_options("hpipm", False, layout.options)
            options["hpipm"] = dict(hpipm)
            solvers[key] = layout, ca.conic("mpc_speed", "hpipm", {"h": layout.sp_h, "a": layout.sp_a}, options)
        layout, solver = solvers[key]
        d = layout.data(hz, np.tile(hz.v_prev, (hz.N, 1)) if guess is None else guess)
        tic = time.process_time()
        out = solver(h=d.H, g=d.g, a=d.A, lba=d.lba, uba=d.uba, lbx=d.lbx, ubx=d.ubx, x0=d.x0)
        cpu.append(time.process_time() - tic)
        stats = solver.stats()
        failures += not stats["success"]
        own.append(stats["t_proc_solver"])
        iters.append(stats["iter_count"])
        costs.append(float(out["cost"]))
    return {"cpu_ms": 1e3 * float(np.median(cpu)), "hpipm_ms": 1e3 * float(np.median(own)),
            "iters_median": float(np.median(iters)), "iters_max": int(max(iters)), "failures": failures,
            "costs": costs}


def run() -> dict:
    case = cs.cases(quick=True)[0]
    out = {"scenario": case.name, "hpipm_options": HPIPM_OPTIONS, "horizons": {}}
    for N in HORIZONS:
        ctrl, plans, build = _record(case, N)
        variants = {"default": _variant(plans, True, HPIPM_OPTIONS), "balance": _variant(plans, True, BALANCE),
                    "all positions": _variant(plans, False, HPIPM_OPTIONS),
                    "all positions, balance": _variant(plans, False, BALANCE)}
        ref = np.asarray(variants["default"]["costs"])
        for v in variants.values():
            v["cost_vs_default_max"] = float(np.max(np.asarray(v.pop("costs")) - ref))
        out["horizons"][str(N)] = {
            "plans": len(plans), "tracked": sorted({len(hz.tracked_joints) for hz, _ in plans}),
            "healthy": plans[0][0].nh, "run_solve_cpu_ms": 1e3 * float(np.median(ctrl.solve_cpu_times)),
            "build_horizon_ms": 1e3 * float(np.median(build["horizon"])),
            "build_data_ms": 1e3 * float(np.median(build["data"])), "variants": variants}
        print(f"N={N}: " + ", ".join(f"{k} {v['cpu_ms']:.2f} ms" for k, v in variants.items()), flush=True)
    return out


def report(data: dict) -> str:
    lines = ["# mpc speed on hpipm", "",
             f"Generated by `python -m benchmarks.mpc_speed` on scenario `{data['scenario']}` (every fifth plan "
             "after the fault, solved again in the same process; processor time, medians). hpipm settings: "
             f"`{data['hpipm_options']}`.", "",
             "| N | variant | conic call (ms) | HPIPM's own (ms) | iterations median / max | failures "
             "| objective - default's, max |",
             "|---|---|---|---|---|---|---|"]
    for N, h in data["horizons"].items():
        for name, v in h["variants"].items():
            lines.append(f"| {N} | {name} | {v['cpu_ms']:.2f} | {v['hpipm_ms']:.2f} | {v['iters_median']:.0f} / "
                         f"{v['iters_max']} | {v['failures']} | {v['cost_vs_default_max']:.1e} |")
    lines += ["", "| N | plans | healthy joints | tracked joints | in the run: conic call (ms) | building: "
              "`_horizon` (ms) | building: layout `data` (ms) |", "|---|---|---|---|---|---|---|"]
    for N, h in data["horizons"].items():
        lines.append(f"| {N} | {h['plans']} | {h['healthy']} | {', '.join(map(str, h['tracked']))} | "
                     f"{h['run_solve_cpu_ms']:.2f} | {h['build_horizon_ms']:.2f} | {h['build_data_ms']:.2f} |")
    lines += ["", "The conic call is CasADi's: converting the inputs, HPIPM's solve, the answer back; "
              "\"HPIPM's own\" is the part CasADi times as the solver. A negative objective difference is a "
              "plan with a lower cost than the default's.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.mpc_speed", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=OUT, help=f"output folder (default {OUT})")
    args = p.parse_args(argv)
    data = run()
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "results.json", json.dumps(data, indent=1))
    atomic_write_text(args.out / "REPORT.md", report(data))
    print(f"wrote {args.out / 'REPORT.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

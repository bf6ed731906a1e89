"""Controller benchmark: compensate, restart, greedy qp and mpc on faults near a position limit.

Scenarios (:mod:`benchmarks.controller_scenarios`): Panda, iiwa 7, PA-10 and the UR5 from URDF, dt = 1 ms,
one- and two-joint faults while a joint moves fast towards a position limit (20 scenarios; quick: 4).
Controllers: compensate (the paper), restart, qp (the greedy limit-aware QP with braking; it also counts the
steps on which a position or braking bound holds it, :class:`benchmarks.controller_oracle.BoundQP`), mpc on
hpipm (staged layout) at N = 10, 50, 150 with the target held and the Jacobian frozen, at N = 50 and 150 with
the stages weighted by their inverse error (``norm``, the integrated error's norm rather than its square) and
with the target extrapolated along its last change (``ramp``), at N = 50 and 150 targeting the task plan over
the horizon (``preview``: the planned end-effector velocity of ``StepState.preview``, the controller's default),
with the Jacobian frozen and along the plan (``preview plan``, the headline configuration), at N = 50 on every
fourth scenario along the plan and with the position feedback K = 20 1/s (the others have K = 0, as the qp
controller has no feedback); ``oracle``, mpc over the rest of the run given the healthy run's future
end-effector velocity (what no causal controller measures: what planning could gain at most,
:class:`benchmarks.controller_oracle.PreviewMPC`);
and mpc on a second plugin: qpOASES (dense) at N = 10 on every scenario and DAQP (dense) at N = 50 on every
fourth. No second plugin runs at N = 150: the dense layout's 900 variables cost qpOASES and DAQP seconds per
solve, and OSQP on the staged layout took 1.4 s of processor time per solve at N = 50 and stopped at its
iteration cap on 3 of 20 (``--all-plugins`` adds OSQP at N = 50 and 150 on every fourth scenario anyway).

Writes benchmarks/results/controllers/{results.json, REPORT.md, *.png}.

    python -m benchmarks.controllers            # 20 scenarios (56 min under heavy load)
    python -m benchmarks.controllers --quick    # 4 scenarios
    python -m benchmarks.controllers --report-only   # REPORT.md and the plot again from results.json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftqp._output import atomic_write_text
from ftqp.controllers import MPCController, MPCWeights
from ftqp.errors import FtqpError
from ftqp.simulation import simulate

from . import controller_report
from . import controller_scenarios as cs
from .controller_oracle import BoundQP, PreviewMPC

OUT = Path(__file__).resolve().parent / "results" / "controllers"

RECOVERY_TOL = 0.01
"""End-effector velocity error (m/s) below which a run counts as recovered, once it stays below."""

HEADLINE = controller_report.HEADLINE
"""The configuration the report leads with, chosen before the run (docs/simulation.md says why): the task plan
as the target over the longest horizon within the speed target, the Jacobian along the plan over its 150 ms."""

NORM_FLOOR = 1e-3
"""``MPCWeights.norm_floor`` of the "norm" mpc runs (m/s): a tenth of :data:`RECOVERY_TOL`."""


@dataclass(frozen=True)
class Spec:
    """A controller of the benchmark."""

    label: str
    kind: str
    horizon: int = 0
    plugin: str = ""
    jacobian: str = "frozen"
    every: int = 1
    """Run on every ``every``-th scenario only."""
    feedback: float = 0.0
    """The mpc controller's task-space feedback gain K (1/s); 0 as the greedy qp's (``simulate``'s default)."""
    norm_floor: float | None = None
    """``MPCWeights.norm_floor``: stage weights ``1 / |error|`` along the previous plan (None: plain squares)."""
    target: str = "held"
    """``MPCController.target``: the target held over the horizon, extrapolated along its last change, or the task
    plan's (``"preview"``)."""

    def make(self, case: cs.Case | None = None):
        if self.kind == "qp":
            return BoundQP()  # the greedy qp controller; it also counts its position- and braking-bound steps
        if self.kind == "oracle":
            reference, first = _healthy_reference(case)
            return PreviewMPC(horizon=len(reference) - first, plugin=self.plugin, reference=reference)
        if self.kind != "mpc":
            return self.kind
        return MPCController(horizon=self.horizon, plugin=self.plugin, jacobian=self.jacobian, target=self.target,
                             weights=MPCWeights(feedback=self.feedback, norm_floor=self.norm_floor))


def _healthy_reference(case: cs.Case) -> tuple[np.ndarray, int]:
    """The healthy run's end-effector velocity per step (m/s) and the first fault's step."""
    res = simulate(case.arm, case.trajectory, case.q0, (), controller="compensate", dt=cs.DT, nominal="resolved")
    return res.xd_actual, round(case.faults[0].time / cs.DT)


def specs(quick: bool, all_plugins: bool) -> list[Spec]:
    out = [Spec("compensate", "compensate"), Spec("restart", "restart"), Spec("qp", "qp"),
           Spec("mpc hpipm N=10", "mpc", 10, "hpipm"), Spec("mpc hpipm N=50", "mpc", 50, "hpipm"),
           Spec("mpc hpipm N=150", "mpc", 150, "hpipm"),
           Spec("mpc hpipm N=50 norm", "mpc", 50, "hpipm", norm_floor=NORM_FLOOR),
           Spec("mpc hpipm N=150 norm", "mpc", 150, "hpipm", norm_floor=NORM_FLOOR),
           Spec("mpc hpipm N=50 ramp", "mpc", 50, "hpipm", target="ramp"),
           Spec("mpc hpipm N=150 ramp", "mpc", 150, "hpipm", target="ramp"),
           Spec("mpc hpipm N=50 preview", "mpc", 50, "hpipm", target="preview"),
           Spec("mpc hpipm N=150 preview", "mpc", 150, "hpipm", target="preview"),
           Spec("mpc hpipm N=50 preview plan", "mpc", 50, "hpipm", "plan", target="preview"),
           Spec(HEADLINE, "mpc", 150, "hpipm", "plan", target="preview"),
           Spec("oracle", "oracle", plugin="hpipm"),
           Spec("mpc hpipm N=50 plan", "mpc", 50, "hpipm", "plan", every=4),
           Spec("mpc hpipm N=50 K=20", "mpc", 50, "hpipm", feedback=20.0, every=4),
           Spec("mpc qpoases N=10", "mpc", 10, "qpoases"),
           Spec("mpc daqp N=50", "mpc", 50, "daqp", every=4)]
    if all_plugins:
        out += [Spec("mpc osqp N=50", "mpc", 50, "osqp", every=4), Spec("mpc osqp N=150", "mpc", 150, "osqp", every=4)]
    return out


def _recovery(t: np.ndarray, err: np.ndarray, t_fault: float) -> float | None:
    """Time from the first fault until the velocity error stays below :data:`RECOVERY_TOL` (s); None: never."""
    bad = np.flatnonzero(err > RECOVERY_TOL)
    if bad.size == 0:
        return 0.0
    if bad[-1] == err.size - 1:
        return None
    return float(t[bad[-1] + 1] - t_fault)


def run_one(case: cs.Case, spec: Spec) -> dict:
    """One controller on one scenario: the benchmark's metrics."""
    ctrl = spec.make(case)
    tic = time.perf_counter()
    try:
        res = simulate(case.arm, case.trajectory, case.q0, case.faults, controller=ctrl, dt=cs.DT,
                       nominal="resolved")
    except FtqpError as exc:
        return {"scenario": case.name, "controller": spec.label, "error": f"{type(exc).__name__}: {exc}"}
    wall = time.perf_counter() - tic
    m = res.metrics
    first = res.fault_records[0].step
    err = np.linalg.norm(res.xd_actual - res.xd_actual_healthy, axis=1)[first:]
    t = res.t[first:]
    calls = res.controller_time[first:] * 1e3
    row = {
        "scenario": case.name, "arm": case.arm_name, "controller": spec.label,
        "integrated_velocity_error_m": float(np.sum(err) * cs.DT),
        "recovery_s": _recovery(t, err, float(res.t[first])),
        "max_position_error_m": m.max_position_error,
        "violations": {k: {"steps": v.steps, "worst_excess": v.worst_excess} for k, v in m.violations.items()},
        "limit_violations": m.limit_violations,
        "step_ms_median": float(np.median(calls)), "step_ms_p95": float(np.percentile(calls, 95)),
        "step_ms_max": float(calls.max()), "wall_s": wall,
    }
    x = res.extra
    if "mpc_solves" in x:
        solve = np.asarray(ctrl.solve_times) * 1e3
        cpu = np.asarray(ctrl.solve_cpu_times) * 1e3
        row.update(failures=x["mpc_fallbacks"], last_failure=x["mpc_last_failure"],
                   solve_ms_median=float(np.median(solve)), solve_ms_p95=float(np.percentile(solve, 95)),
                   solve_ms_max=float(solve.max()), solve_cpu_ms_median=float(np.median(cpu)),
                   previewed=x.get("mpc_previewed", 0))
    elif "qp_fallbacks" in x:
        row.update(failures=x["qp_fallbacks"], last_failure=x["qp_last_failure"])
        if "bound_steps" in x:
            row.update(bound_steps=x["bound_steps"], bound_joints=[j + 1 for j in x["bound_joints"]])
    else:
        row.update(failures=0)
    return row


def run(quick: bool = False, all_plugins: bool = False, progress: bool = True, search: bool = False) -> dict:
    tic = time.perf_counter()
    cases = cs.cases(quick, search=search)
    rows = []
    for i, case in enumerate(cases):
        for spec in specs(quick, all_plugins):
            if i % spec.every:
                continue
            rows.append(run_one(case, spec))
            if progress:
                r = rows[-1]
                print(f"{case.name:28s} {spec.label:20s} "
                      + (r["error"] if "error" in r else
                         f"int err {r['integrated_velocity_error_m'] * 1e3:8.3f} mm  viol {r['limit_violations']:4d}  "
                         f"step {r['step_ms_median']:7.3f} ms  fail {r['failures']}"), flush=True)
    arms = cs.arms()
    return {
        "quick": quick, "dt": cs.DT, "duration": cs.DURATION, "peak_speed": cs.PEAK_SPEED, "margin": cs.MARGIN,
        "recovery_tol": RECOVERY_TOL, "wall_s": time.perf_counter() - tic,
        "arms": {name: note for name, (_, note) in arms.items()},
        "cases": [{"name": c.name, "arm": c.arm_name, "joint": c.joint + 1, "distance": c.distance,
                   "speed": c.speed, "locked": [f.joint + 1 for f in c.faults], "seed": c.seed} for c in cases],
        "controllers": [s.label for s in specs(quick, all_plugins)],
        "rows": rows,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.controllers", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="4 scenarios (Panda and iiwa 7)")
    p.add_argument("--all-plugins", action="store_true",
                   help="also OSQP (staged) at N = 50 and 150, on every fourth scenario (slow)")
    p.add_argument("--search", action="store_true", help="search the scenarios' seeds again instead of the recorded")
    p.add_argument("--report-only", action="store_true", help="rewrite REPORT.md and the plot from results.json")
    p.add_argument("--out", type=Path, default=OUT, help=f"output folder (default {OUT})")
    args = p.parse_args(argv)
    if args.report_only:
        data = json.loads((args.out / "results.json").read_text())
    else:
        data = run(args.quick, args.all_plugins, search=args.search)
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out / "results.json", json.dumps(data, indent=1))
    from .controller_report import write_report

    write_report(data, args.out)
    print(f"wrote {args.out / 'REPORT.md'} ({data['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

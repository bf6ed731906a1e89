"""``ftqp simulate``: fault-recovery simulation (case study III and beyond), with metrics and plots."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

from .. import models
from ..errors import InputError
from ..simulation.metrics import LIMIT_TOL
from .arguments import numbers

CONTROLLER_CHOICES = ("compensate", "mpc", "qp", "restart", "all")


def _vector3(text: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z in metres, got {text!r}") from None
    if len(values) != 3 or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z in metres, got {text!r}")
    return np.array(values)


def _numbers(text: str) -> np.ndarray:
    return np.array(numbers(text))


def have_matplotlib() -> bool:
    """Whether the plots can be drawn (matplotlib, the sim extra, is installed)."""
    return importlib.util.find_spec("matplotlib") is not None


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "simulate",
        help="simulate a fault along a trajectory (the paper's case study III, a Panda with limits)",
        description="A healthy and a faulty arm follow the same end-effector reference; joints of the "
        "faulty arm lock on a schedule and a controller (compensate: the paper's Eq. 56 every step; "
        "restart: Eq. 68; qp: the limit-aware QP; mpc: a receding-horizon plan within the limits) "
        "keeps the healthy arm's end-effector velocity. Writes "
        "DIR/metrics.json, DIR/metadata.json, the time series (NPZ, CSV) and, with the sim extra (matplotlib), "
        "plots (PNG, SVG). Joints are numbered 1..n, as in the paper (the Python API is 0-based).",
    )
    p.add_argument("--scenario", default="paper", choices=("paper", "panda-limits"),
                   help="built-in scenario (default paper: case study III)")
    p.add_argument("--arm", help="replace the scenario's arm by " + models.ARM_HELP + "; it then starts at its "
                   "default pose and moves 0.18 m in the x-y plane, unless --q0, --start or --goal say otherwise")
    p.add_argument("--tip", metavar="FRAME", help="end-effector frame of a urdf:PATH arm (a link of the URDF)")
    p.add_argument("--q0", type=_numbers, metavar="Q1,...",
                   help="initial configuration (deg; m for prismatic joints): the pose of --arm, and the initial "
                   "guess of the inverse kinematics of --start")
    p.add_argument("--trajectory", choices=("joint", "line"),
                   help="joint: quintic in joint space between IK solutions (jtraj); line: straight line with a "
                   "quintic time law")
    p.add_argument("--start", type=_vector3, metavar="X,Y,Z", help="start position of the end effector (m)")
    p.add_argument("--goal", type=_vector3, metavar="X,Y,Z", help="goal position of the end effector (m)")
    p.add_argument("--duration", type=float, help="duration of the motion (s)")
    p.add_argument("--lock", action="append", metavar="J@T", default=None,
                   help="joint J (1-based) locks at time T (s); repeat for several faults; replaces the "
                   "scenario's faults")
    p.add_argument("--no-fault", action="store_true", help="run without any fault")
    p.add_argument("--controller", default="compensate", choices=CONTROLLER_CHOICES,
                   help="fault controller (default compensate); 'all' runs compensate, qp and restart and draws a "
                   "comparison (not mpc: a plan costs 10 to 1000 times a qp step, see docs/simulation.md; run "
                   "--controller mpc on its own)")
    p.add_argument("--solver", help="QP backend of the qp controller (see ftqp.solvers()), or CasADi conic plugin "
                   "of the mpc controller (default qpoases; hpipm solves the plan in OCP structure)")
    p.add_argument("--horizon", type=int, metavar="N", help="steps planned by the mpc controller (default 10)")
    p.add_argument("--dt", type=float, help="time step (s); default 0.001")
    p.add_argument("--feedback", type=float, default=0.0, metavar="K",
                   help="task-space feedback gain K (1/s): xd_ref + K (x_ref - x); default 0")
    p.add_argument("--nominal", choices=("resolved", "joint"),
                   help="healthy controller: resolved-rate, or the joint reference fed forward (the paper's "
                   "literal reading; joint trajectories only). Default: the scenario's")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory, written whole or not at all "
                   "(default ./ftqp-simulate-SCENARIO)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--no-csv", action="store_true", help="save the time series as NPZ only")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    return p


def build_scenario(args):
    """The scenario that the options describe."""
    from ..simulation import scenarios
    from ..simulation.ik import ik_position
    from ..simulation.schedule import parse_lock
    from ..simulation.trajectories import CartesianLine, JointQuintic

    base = scenarios.get_scenario(args.scenario)
    sc = base
    custom = any(v is not None for v in (args.arm, args.trajectory, args.start, args.goal, args.duration, args.q0))
    if custom:
        arm = models.load(args.arm, args.tip) if args.arm else base.arm
        same_arm = args.arm is None or arm.name == base.arm.name
        q_given = None if args.q0 is None else _radians(arm, args.q0)
        if same_arm:
            guess, start, goal = (base.q0 if q_given is None else q_given), base.trajectory.start, base.trajectory.end
            if q_given is not None and args.start is None:
                start = arm.position(q_given)
        else:
            guess, start, goal = scenarios.arm_motion(arm, q_given)
        start = start if args.start is None else args.start
        goal = goal if args.goal is None else args.goal
        duration = base.trajectory.duration if args.duration is None else args.duration
        kind = args.trajectory or ("joint" if isinstance(base.trajectory, JointQuintic) else "line")
        q0 = ik_position(arm, start, guess)
        if kind == "joint":
            traj = JointQuintic(arm, q0, ik_position(arm, goal, q0), duration)
        else:
            traj = CartesianLine(start, goal, duration)
        nominal = base.nominal if kind == "joint" else "resolved"
        sc = base.with_(name=f"{base.name}-custom", arm=arm, trajectory=traj, q0=q0, nominal=nominal,
                        description=f"{arm.name}: {kind} trajectory {_xyz(start)} -> {_xyz(goal)} m in {duration:g} s",
                        settings={"based_on": base.name, "trajectory": kind, "start_m": list(map(float, start)),
                                  "goal_m": list(map(float, goal)), "duration_s": duration,
                                  "q_start_deg": np.rad2deg(q0).tolist()})
    if args.no_fault:
        sc = sc.with_(faults=())
    elif args.lock:
        sc = sc.with_(faults=tuple(parse_lock(text) for text in args.lock))
    if args.dt is not None:
        sc = sc.with_(dt=args.dt)
    if args.nominal is not None:
        sc = sc.with_(nominal=args.nominal)
    return sc


def _xyz(v) -> str:
    """A point in metres as the paper prints one, to the millimetre."""
    return "[" + ", ".join(f"{float(x):.3f}" for x in v) + "]"


def _radians(arm, values: np.ndarray) -> np.ndarray:
    """``--q0`` in the arm's units: degrees for revolute joints, metres for prismatic ones, to radians."""
    if values.shape != (arm.n,):
        raise InputError(f"--q0 needs {arm.n} numbers for arm {arm.name!r}, got {values.shape[0]}")
    if not np.all(np.isfinite(values)):
        raise InputError("--q0 must be finite")
    prismatic = np.array([t == "P" for t in arm.joint_types])
    return np.where(prismatic, values, np.deg2rad(values))


def _limits_line(m) -> str:
    if not m.violations:
        return "  limit violations: none possible (the arm stores no limits)"
    if m.limit_violations == 0:
        return f"  limit violations: none (no limit exceeded by more than {LIMIT_TOL:g} relative)"
    kinds = [f"{kind} on {v.steps} (worst: joint {v.worst_joint}, {_percent(v.worst_relative)} over its limit)"
             for kind, v in m.violations.items() if v.steps]
    return f"  limit violations on {m.limit_violations} samples: " + "; ".join(kinds)


def _percent(x: float) -> str:
    return f"{100 * x:.3g} %"


def _summary(res, scenario: str) -> str:
    m = res.metrics
    lines = [f"scenario {scenario}, controller {res.controller}, dt {res.dt:g} s, {m.steps} steps"]
    if not m.faults:
        lines.append("  no fault: the faulty arm is the healthy arm")
    for f in m.faults:
        lines.append(f"  joint {f['joint']} locks at {f['time']:g} s: jump {f['jump_norm']:.3g} m/s")
    if m.faults:
        lines.append(f"  max EE velocity error after the fault {m.max_velocity_error:.3g} m/s "
                     f"(RMS {m.rms_velocity_error:.3g})")
    lines += [
        f"  position error RMS {m.rms_position_error:.3g} m, final {m.final_position_error:.3g} m",
        _limits_line(m),
    ]
    if m.faults:
        lines.append(f"  smallest sigma(J_H) {m.min_sigma_reduced:.3g} m/rad at {m.time_of_min_sigma_reduced:g} s; "
                     f"controller time {m.controller_time_s:.3g} s")
    if res.extra.get("mpc_solves") is not None:
        x = res.extra
        lines.append(f"  mpc: horizon {x['mpc_horizon']}, casadi:{x['mpc_plugin']}, solve "
                     f"{x['mpc_solve_ms_median'] or 0:.3g} ms median, {x['mpc_solve_ms_p95'] or 0:.3g} ms p95")
    if res.extra.get("mpc_relaxed"):
        lines.append(f"  note: on {res.extra['mpc_relaxed']} steps the mpc plan left out its terminal braking rows "
                     "(infeasible with them; step 0 kept the braking limit)")
    if res.extra.get("mpc_fallbacks"):
        lines.append(f"  warning: the mpc plan failed on {res.extra['mpc_fallbacks']} steps (last: "
                     f"{res.extra['mpc_last_failure']}); the greedy qp controller commanded those steps")
    if res.extra.get("qp_fallbacks"):
        lines.append(f"  warning: the QP failed on {res.extra['qp_fallbacks']} steps (last: "
                     f"{res.extra['qp_last_failure']}); those steps commanded the clipped closed form")
    return "\n".join(lines)


def run(args) -> int:
    from .._output import check_new_output_dir, staged_output_dir
    from ..controllers import make_controller
    from ..simulation import io, run_scenario
    from ..simulation.schedule import check_schedule
    from ..simulation.simulate import check_dt, check_feedback

    sc = build_scenario(args)
    # Reject bad input before anything is created on disk.
    check_dt(sc.dt, sc.trajectory.duration)
    check_schedule(sc.faults, sc.arm.n, sc.trajectory.duration, sc.dt)
    check_feedback(args.feedback, sc.dt)
    if args.horizon is not None and args.controller != "mpc":
        raise InputError("--horizon is an option of --controller mpc")
    if args.controller == "mpc":
        make_controller("mpc", sc.arm, args.solver, args.horizon)  # rejects a bad horizon or plugin
    elif args.solver is not None:
        make_controller("qp", sc.arm, args.solver)  # rejects an unknown solver name
    out = check_new_output_dir(args.out or Path(f"ftqp-simulate-{args.scenario}"), args.overwrite)
    plots = not args.no_plots and have_matplotlib()
    if not args.no_plots and not plots:
        # The data and metrics are the results; the figures are the sim extra's. Say so (after the checks
        # above: a refused run prints its error alone) and go on.
        print("ftqp simulate: note: no plots, matplotlib is not installed (pip install 'ftqp[sim]'; "
              "--no-plots silences this)", file=sys.stderr)
    controllers = ["compensate", "qp", "restart"] if args.controller == "all" else [args.controller]
    steps = round(sc.trajectory.duration / sc.dt) + 1
    results = []
    # The whole set is written into a temporary sibling and renamed into place at the end: a failure,
    # a full disk or Ctrl-C leaves the previous folder (or none) as it was.
    with staged_output_dir(out, args.overwrite) as stage:
        for name in controllers:
            # The qp controller costs several times compensate's per step: a bar when a run takes over a second.
            slow = steps > (10_000 if name not in ("qp", "mpc") else 2_000)
            ctrl = make_controller(name, sc.arm, args.solver, args.horizon) if name == "mpc" else name
            res = run_scenario(sc, ctrl, dt=sc.dt, feedback=args.feedback,
                               solver=None if name == "mpc" else args.solver,
                               progress=None if slow and not args.quiet else False)
            target = stage if len(controllers) == 1 else stage / name
            settings = {"description": sc.description, **sc.settings, "solver": args.solver,
                        "command": "ftqp " + " ".join(sys.argv[1:])}
            io.save_result(res, target, sc.name, settings, csv_file=not args.no_csv)
            if plots:
                from ..simulation.plots import save_plots

                save_plots(res, target)
            results.append(res)
            if not args.quiet:
                print(_summary(res, sc.name))
        if len(results) > 1:
            summary = {r.controller: io.metrics_dict(r, sc.name) for r in results}
            io.write_json(stage / "metrics.json", {"scenario": sc.name, "controllers": summary})
            if plots:
                from ..simulation.plots import plot_comparison, save_figure

                save_figure(plot_comparison(results), stage / "comparison")
    if not args.quiet:
        print(f"results in {out}/" + ("" if len(results) == 1 else " (one folder per controller)"))
    return 0

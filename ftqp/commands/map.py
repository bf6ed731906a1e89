"""``ftqp map``: one fault of an arm (DH, URDF robot or URDF file), by the limit-aware QP and the closed form."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from .. import models, paper
from ..closed_form import closed_form
from ..errors import InputError, LimitsError
from ..kinematics import ROW_SETS
from ..limits import Limits
from ..qp import build
from ..qp.solve import solve_problem
from .arguments import numbers

DEFAULT_DT = 0.001
"""Control period of ``--limits arm`` (s) when ``--dt`` is not given."""

PAPER_ARMS = {"paper_planar5": "xy", "paper_spatial5": "xyz"}
"""The paper's arms and their task rows; without ``--q``/``--qd`` they take Table II / VII's state."""


def _joint(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a joint is a whole number 1..n, got {text!r}") from None


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "map",
        help="map one fault of an arm (built-in, a URDF robot or a URDF file) with the limit-aware QP",
        description="Lock joints of an arm at a configuration and map the fault: the limit-aware QP "
        "(docs/qp.md) beside the paper's closed form (Eq. 56). Joints are numbered 1..n, as in the "
        "paper. The paper's arms default to the configuration and velocities of Tables II and VII.",
    )
    p.add_argument("arm", help=models.ARM_HELP)
    p.add_argument("--tip", metavar="FRAME", help="end-effector frame of a urdf:PATH arm (a link of the URDF)")
    p.add_argument("--q", type=numbers, metavar="Q1,...", help="joint positions (deg; m for prismatic joints)")
    p.add_argument("--qd", type=numbers, metavar="QD1,...",
                   help="joint velocities before the fault (rad/s; m/s for prismatic joints)")
    p.add_argument("--lock", type=_joint, action="append", required=True, metavar="J",
                   help="joint that locks (1-based); repeat for several")
    p.add_argument("--rows", default=None,
                   help="task rows: xy, xyz, angular, full or comma-separated indices 0..5 (0-2 linear, 3-5 "
                   "angular; default: xy for the planar paper arm, xyz otherwise)")
    p.add_argument("--frame", choices=("base", "ee"), default=None,
                   help="frame of the Jacobian (default ee for the paper's arms, as the paper does; base otherwise)")
    lim = p.add_argument_group("limits (any combination; a single number applies to every joint)")
    lim.add_argument("--limits", choices=("arm",), help="the arm's own stored limits (velocity; velocity change "
                     "at the fault dqd_max = qdd_max dt; position one step dt ahead; braking towards position limits)")
    lim.add_argument("--qd-max", type=numbers, metavar="V", help="velocity limit after the fault (rad/s)")
    lim.add_argument("--dqd-max", type=numbers, metavar="V",
                     help="largest change of a healthy joint's velocity at the fault instant (rad/s)")
    lim.add_argument("--dt", type=float, default=None, help="control period of --limits arm: dqd_max = qdd_max dt, "
                     f"position limits one step ahead (s, default {DEFAULT_DT})")
    p.add_argument("--solver", default="daqp", help="QP backend (default daqp; see `ftqp solvers`)")
    p.add_argument("--method", choices=("lexicographic", "weighted"), default="lexicographic",
                   help="lexicographic: the exact two-stage QP (smallest jump, then smallest correction); "
                   "weighted: one QP, jump + lam * correction, biased by O(lam) (docs/qp.md)")
    p.add_argument("--lam", type=float, default=None, help="weight of the weighted method")
    p.add_argument("--no-fast-path", action="store_true", help="always solve the QP")
    p.add_argument("--verbose", action="store_true", help="let the solver print")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    return p


def _per_joint(values: list[float] | None, n: int, name: str) -> np.ndarray | None:
    if values is None:
        return None
    if len(values) == 1:
        return np.full(n, values[0])
    if len(values) != n:
        raise InputError(f"--{name} needs 1 or {n} numbers (one per joint), got {len(values)}")
    return np.array(values)


def _state(arm, args) -> tuple[np.ndarray, np.ndarray, str, str]:
    """Joint positions (rad), velocities, rows and frame for the run."""
    paper_arm = arm.name in PAPER_ARMS
    if args.q is None and not paper_arm:
        raise InputError(f"--q is needed for arm {arm.name!r} ({arm.n} joints, degrees)")
    if args.qd is None and not paper_arm:
        raise InputError(f"--qd is needed for arm {arm.name!r} ({arm.n} joint velocities, rad/s)")
    q_deg = np.array(paper.Q_DEG if args.q is None else args.q, dtype=float)
    qd = np.array(paper.QD if args.qd is None else args.qd, dtype=float)
    for name, v in (("q", q_deg), ("qd", qd)):
        if v.shape != (arm.n,):
            raise InputError(f"--{name} needs {arm.n} numbers for arm {arm.name!r}, got {v.shape[0]}")
    prismatic = np.array([t == "P" for t in arm.joint_types])
    q = np.where(prismatic, q_deg, np.deg2rad(q_deg))
    rows = PAPER_ARMS.get(arm.name, "xyz") if args.rows is None else args.rows
    if "," in rows or rows.isdigit():
        try:
            rows = [int(r) for r in rows.split(",")]
        except ValueError:
            raise InputError(f"--rows must be xy, xyz, full or indices 0..5, got {args.rows!r}") from None
    frame = args.frame or ("ee" if paper_arm else "base")
    return q, qd, rows, frame


def _limits(arm, args, q: np.ndarray) -> Limits | None:
    n = arm.n
    qd_max = _per_joint(args.qd_max, n, "qd-max")
    dqd_max = _per_joint(args.dqd_max, n, "dqd-max")
    if args.limits == "arm":
        own = Limits.from_arm(arm, q=q if arm.q_min is not None or arm.q_max is not None else None,
                              dt=DEFAULT_DT if args.dt is None else args.dt)
        if qd_max is None and dqd_max is None:
            return own
        # Explicit limits tighten the arm's own ones.
        qd_max = own.qd_max if qd_max is None else np.minimum(qd_max, own.qd_max)
        dqd_max = own.dqd_max if dqd_max is None else np.minimum(dqd_max, own.dqd_max)
        return Limits(qd_min=-qd_max, qd_max=qd_max, dqd_max=dqd_max, q=own.q,
                      q_min=own.q_min if own.q is not None else None,
                      q_max=own.q_max if own.q is not None else None, dt=own.dt if own.q is not None else None,
                      qdd_max=own.qdd_max if own.braking else None)
    if qd_max is None and dqd_max is None:
        return None
    return Limits(qd_max=qd_max, dqd_max=dqd_max)


def report(args) -> dict:
    """Everything ``ftqp map`` prints, as plain data (joints 1-based)."""
    arm = models.load(args.arm, args.tip)
    q, qd, rows, frame = _state(arm, args)
    for name, v in (("q", q), ("qd", qd)):
        if not np.all(np.isfinite(v)):
            given = ",".join(f"{x:g}" for x in getattr(args, name))
            raise InputError(f"--{name} must be finite (no NaN or inf), got {given}")
    if args.json and args.verbose:
        raise InputError("--verbose prints the solver's log on stdout, which would break --json: use one")
    locked = [k - 1 for k in args.lock]
    for k in args.lock:
        if not 1 <= k <= arm.n:
            raise InputError(f"--lock {k}: arm {arm.name!r} has joints 1..{arm.n}")
    repeated = sorted({k for k in args.lock if args.lock.count(k) > 1})
    if repeated:
        raise InputError(f"--lock: joint(s) {repeated} given more than once")
    for name, values in (("qd-max", args.qd_max), ("dqd-max", args.dqd_max)):
        if values is not None and not all(v > 0 for v in values):
            raise LimitsError(f"--{name} must be positive (rad/s), got {values}")
    if args.dt is not None and args.limits != "arm":
        raise InputError("--dt is the control period of --limits arm; without --limits arm it has no effect")
    if args.dt is not None and not (np.isfinite(args.dt) and args.dt > 0):
        raise LimitsError(f"--dt must be a positive number of seconds, got {args.dt}")
    J = arm.jacobian(q, frame=frame, rows=rows)
    limits = _limits(arm, args, q)
    t0 = time.perf_counter()
    problem = build(J, qd, locked, limits, method=args.method, lam=args.lam)
    build_time = time.perf_counter() - t0
    res = solve_problem(problem, solver=args.solver, fast_path=not args.no_fast_path, verbose=args.verbose)
    cf = closed_form(J, qd, locked)
    joints = []
    lb_full, ub_full = np.full(arm.n, np.nan), np.full(arm.n, np.nan)
    lb_full[list(problem.healthy)] = problem.lb
    ub_full[list(problem.healthy)] = problem.ub
    for k in range(arm.n):
        joints.append(
            {
                "joint": k + 1,
                "state": "locked" if k in locked else "healthy",
                "qd_before": float(qd[k]),
                "u": float(res.u[k]),
                "qd_after": float(res.qd_after[k]),
                "qd_after_closed_form": float(cf.qd_after[k]),
                # null: no bound (locked joint, or an infinite bound), so that --json stays strict JSON.
                "u_min": _finite_or_none(lb_full[k]),
                "u_max": _finite_or_none(ub_full[k]),
                "active": res.active[k],
            }
        )
    return {
        "arm": arm.name,
        "q_deg": np.rad2deg(q).tolist(),
        "rows": rows,
        "frame": frame,
        "locked": [k + 1 for k in sorted(set(locked))],
        "limits": repr(limits) if limits is not None else None,
        "solver": res.solver,
        "method": res.method,
        "status": str(res.status),
        "answered_by": res.answered_by,
        "attempts": [{"by": a.by, "outcome": a.outcome} for a in res.attempts],
        "fast_path": res.fast_path,
        "iterations": list(res.iterations),
        "stages": [{"name": st.name, "status": str(st.status), "iterations": st.iterations,
                    "solver_called": st.solver_called} for st in res.stages],
        "build_time_s": build_time,
        "solve_time_s": res.solve_time,
        "joints": joints,
        "jump": res.jump.tolist(),
        "jump_norm": res.jump_norm,
        "closed_form_jump_norm": cf.jump_norm,
        "conflicts": [_conflict(c) for c in res.conflicts],
        "max_difference_from_closed_form": float(np.max(np.abs(res.qd_after - cf.qd_after))),
    }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _conflict(c) -> dict:
    """A limit conflict settled by the priority policy (docs/qp.md), joints 1-based, ranges in rad/s."""
    return {"joint": c.joint + 1, "kept": c.kept, "yielded": c.yielded,
            "kept_range": [_finite_or_none(v) for v in c.kept_range],
            "yielded_range": [_finite_or_none(v) for v in c.yielded_range], "qd_after": c.qd_after}


def _bounds_text(joint: dict) -> tuple[str, str]:
    """The bounds of a joint for the table: "-" for a locked joint, "-inf"/"inf" where a healthy one has none."""
    if joint["state"] == "locked":
        return "-", "-"
    lo, hi = joint["u_min"], joint["u_max"]
    return ("-inf" if lo is None else _fmt(lo)), ("inf" if hi is None else _fmt(hi))


def jump_text(rows, jump: list[float]) -> str:
    """The jump with its units: m/s for linear rows (indices 0-2), rad/s for angular ones (3-5)."""
    indices = ROW_SETS[rows] if isinstance(rows, str) else tuple(rows)
    units = ["m/s" if i < 3 else "rad/s" for i in indices]
    values = [f"{v:+.6f}" for v in jump]
    if len(set(units)) == 1:
        return f"jump ({units[0]}): [{', '.join(values)}]"
    return f"jump: [{', '.join(f'{v} {u}' for v, u in zip(values, units, strict=True))}]"


def stages_text(stages: list[dict]) -> str:
    """Each stage's solver iterations, or why there are none to report."""
    if not stages:
        return "no QP solved (fast path)"
    words = []
    for st in stages:
        if not st["solver_called"]:
            words.append(f"{st['name']} {st['status']}")
        elif st["iterations"] is None:
            words.append(f"{st['name']} (iterations not reported by the solver)")
        else:
            words.append(f"{st['name']} {st['iterations']} iterations")
    return ", ".join(words)


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not np.isfinite(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:+.6f}"


def _print(data: dict) -> None:
    print(f"{data['arm']}: joints {', '.join(map(str, data['locked']))} locked; q = "
          f"[{', '.join(f'{v:.2f}' for v in data['q_deg'])}] deg; rows {data['rows']}, frame {data['frame']}")
    print(f"limits: {data['limits'] or 'none'}; solver {data['solver']}, {data['method']}: {data['status']}")
    header = ("joint", "state", "qd before", "u", "qd after", "closed form", "u min", "u max", "active")
    print("  ".join(f"{h:>11}" for h in header))
    for j in data["joints"]:
        cells = (str(j["joint"]), j["state"], _fmt(j["qd_before"]), _fmt(j["u"]), _fmt(j["qd_after"]),
                 _fmt(j["qd_after_closed_form"]), *_bounds_text(j), j["active"] or "")
        print("  ".join(f"{c:>11}" for c in cells))
    print(jump_text(data["rows"], data["jump"]))
    print(f"jump norm: {data['jump_norm']:.6g}  (closed form, no limits: {data['closed_form_jump_norm']:.6g})")
    for c in data["conflicts"]:
        print(f"limit conflict, joint {c['joint']}: the {c['yielded']} limit yields to the {c['kept']} limit; "
              f"qd_after = {c['qd_after']:.6g} rad/s")
    print(f"build {data['build_time_s'] * 1e6:.0f} us, solve {data['solve_time_s'] * 1e6:.0f} us, "
          f"{stages_text(data['stages'])}")


def run(args) -> int:
    data = report(args)
    if args.json:
        print(json.dumps(data, indent=2, allow_nan=False))
    else:
        _print(data)
    return 0

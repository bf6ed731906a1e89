"""What a simulation run achieved: tracking, jumps and limit violations."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from ..kinematics import DHArm
    from .results import SimulationResult

LIMIT_TOL = 1e-9
"""Relative excess over a limit below which a sample does not count as a violation."""


@dataclass(frozen=True)
class LimitViolation:
    """Violations of one kind of limit by the faulty arm.

    ``steps``: samples at which some joint exceeds the limit by more than
    :data:`LIMIT_TOL` relative; ``worst_excess``: the largest excess, in the
    limit's units (rad/s, rad/s^2, rad); ``worst_relative``: the largest excess
    divided by the limit (for positions, by the width of the range);
    ``worst_joint``: the joint of the worst excess, 1-based (0 when none).
    """

    steps: int
    worst_excess: float
    worst_relative: float
    worst_joint: int


@dataclass(frozen=True)
class Metrics:
    """What the run achieved (see :func:`compute_metrics`)."""

    steps: int
    faults: list[dict[str, Any]]
    max_jump_norm: float
    max_velocity_error: float
    rms_velocity_error: float
    max_commanded_velocity_error: float
    rms_position_error: float
    final_position_error: float
    max_position_error: float
    healthy_final_position_error: float
    limit_violations: int
    worst_limit_excess: float
    violations: dict[str, LimitViolation]
    healthy_limit_violations: int
    min_sigma_reduced: float
    time_of_min_sigma_reduced: float
    controller_time_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def limit_violations(arm: DHArm, q, qd, dt, exempt_acc) -> tuple[dict[str, LimitViolation], int]:
    """Per-kind limit violations of a run's samples, and the number of samples with any violation.

    ``exempt_acc`` (boolean, shape of ``qd``) marks samples whose acceleration
    does not count: a locked joint's stop at its fault instant is the fault.
    """
    kinds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if arm.qd_max is not None:
        excess = np.abs(qd) - arm.qd_max
        kinds["velocity"] = (excess, excess / arm.qd_max)
    if arm.qdd_max is not None:
        # The arm starts at rest.
        qdd = np.diff(qd, axis=0, prepend=np.zeros((1, qd.shape[1]))) / dt
        excess = np.where(exempt_acc, -np.inf, np.abs(qdd) - arm.qdd_max)
        kinds["acceleration"] = (excess, excess / arm.qdd_max)
    if arm.q_min is not None and arm.q_max is not None:
        excess = np.maximum(q - arm.q_max, arm.q_min - q)
        # A continuous joint (infinite range) is never over: its -inf / inf is no violation.
        span = np.where(np.isfinite(arm.q_max - arm.q_min), arm.q_max - arm.q_min, np.inf)
        rel = np.where(np.isinf(span), -np.inf, excess / np.where(np.isinf(span), 1.0, span))
        kinds["position"] = (excess, rel)
    out = {}
    any_bad = np.zeros(q.shape[0], dtype=bool)
    for kind, (excess, rel) in kinds.items():
        bad = rel > LIMIT_TOL
        any_bad |= bad.any(axis=1)
        worst = np.unravel_index(int(np.argmax(rel)), rel.shape)
        out[kind] = LimitViolation(
            steps=int(np.any(bad, axis=1).sum()),
            worst_excess=float(max(excess[worst], 0.0)),
            worst_relative=float(max(rel[worst], 0.0)),
            worst_joint=int(worst[1]) + 1 if bad.any() else 0,
        )
    return out, int(any_bad.sum())


def compute_metrics(res: SimulationResult) -> Metrics:
    """Metrics of a run.

    - ``max_jump_norm``: largest jump norm over the fault instants (m/s).
    - ``max_velocity_error``, ``rms_velocity_error``: ``||v - v_healthy||``
      from the first fault on (m/s), with ``v`` the realised end-effector
      velocity over each step, ``(x_{k+1} - x_k) / dt``: how well the faulty
      arm keeps the healthy arm's end-effector velocity (the paper's Fig. 6).
      ``max_commanded_velocity_error`` is the same for ``xd = J qd``, which
      ignores what happens within a step (large near singularities).
    - ``rms_position_error``, ``final_position_error``,
      ``max_position_error``: ``||x - x_ref||`` over the whole run and at its
      end (m).
    - ``limit_violations``: samples at which any limit is exceeded;
      ``worst_limit_excess``: the largest relative excess over any limit
      (0.1 = 10 % over); ``violations``: the details per kind.
    - ``min_sigma_reduced``: smallest singular value of the faulty arm's
      reduced Jacobian after the first fault (m/rad), and when it happens.
    - ``controller_time_s``: time spent in the faulty arm's controller (s).
    """
    if not all(hasattr(res, a) for a in ("locked_mask", "fault_records", "xd_actual", "q_final_healthy")):
        raise InputError(f"res must be a SimulationResult (from simulate), got {type(res).__name__}")
    exempt = np.zeros_like(res.locked_mask)
    for rec in res.fault_records:
        exempt[rec.step, rec.joint] = True
    first = res.fault_records[0].step if res.fault_records else res.steps
    verr_cmd = np.linalg.norm(res.xd - res.xd_healthy, axis=1)[first:]
    verr = np.linalg.norm(res.xd_actual - res.xd_actual_healthy, axis=1)[first:]
    perr = np.linalg.norm(res.x - res.x_ref, axis=1)
    x_end = res.arm.position(res.q_final)
    x_end_h = res.arm.position(res.q_final_healthy)
    x_ref_end = res.trajectory.reference(res.t[-1] + res.dt)[0]
    viol, any_viol = limit_violations(res.arm, res.q, res.qd, res.dt, exempt)
    _, healthy_viol = limit_violations(res.arm, res.q_healthy, res.qd_healthy, res.dt, np.zeros_like(exempt))
    sig = res.sigma_min_reduced[first:]
    k_sig = int(np.argmin(sig)) + first if sig.size else 0
    return Metrics(
        steps=res.steps,
        faults=[
            {"joint": r.joint + 1, "time": r.time, "step": r.step, "t_step": float(res.t[r.step]),
             "jump_norm": r.jump_norm}
            for r in res.fault_records
        ],
        max_jump_norm=max((r.jump_norm for r in res.fault_records), default=0.0),
        max_velocity_error=float(verr.max()) if verr.size else 0.0,
        rms_velocity_error=float(np.sqrt(np.mean(verr**2))) if verr.size else 0.0,
        max_commanded_velocity_error=float(verr_cmd.max()) if verr_cmd.size else 0.0,
        rms_position_error=float(np.sqrt(np.mean(perr**2))),
        final_position_error=float(np.linalg.norm(x_end - x_ref_end)),
        max_position_error=float(perr.max()),
        healthy_final_position_error=float(np.linalg.norm(x_end_h - x_ref_end)),
        limit_violations=any_viol,
        worst_limit_excess=max((v.worst_relative for v in viol.values()), default=0.0),
        violations=viol,
        healthy_limit_violations=healthy_viol,
        min_sigma_reduced=float(sig.min()) if sig.size else float("nan"),
        time_of_min_sigma_reduced=float(res.t[k_sig]) if sig.size else float("nan"),
        controller_time_s=float(res.controller_time.sum()),
    )


__all__ = ["LIMIT_TOL", "LimitViolation", "Metrics", "compute_metrics", "limit_violations"]

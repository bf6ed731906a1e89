"""Two benchmark-only controllers that say why mpc ties the greedy qp (docs/simulation.md, the controller benchmark).

- :class:`BoundQP`: the greedy qp controller, unchanged, that also counts the steps on which a position or
  braking bound of ``ftqp.Limits`` holds one of its healthy joints (the greedy qp's own "limit-bound" steps:
  the command of a healthy joint sits on the tightest end of its bounds, and that end is the position or
  braking limit's).
- :class:`PreviewMPC`: the mpc controller given what no causal controller has, the reference's future: stage k
  of its plan at time t targets the healthy run's end-effector velocity at ``t + k dt`` (held after the run's
  end), over a horizon covering the rest of the run, with the Jacobian along its previous plan. It does not
  foresee a second fault. Its integrated velocity error says how much planning with a perfect preview gains
  over the greedy qp: when it gains nothing, no horizon can.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ftqp.controllers import MPCController, MPCWeights, QPController

BOUND_TOL = 1e-9
"""How close (rad/s) to a bound a command counts as held by it."""


@dataclass
class BoundQP(QPController):
    """The greedy qp controller, counting the steps on which a position or braking bound holds a healthy joint."""

    bound_steps: int = 0
    bound_joints: set = field(default_factory=set)

    def reset(self) -> None:
        super().reset()
        self.bound_steps, self.bound_joints = 0, set()

    def command(self, step):
        qd = super().command(step)
        if step.limits is not None and step.fault.locked:
            held = held_by_position(step.limits.kinds(step.qd_nom), qd, list(step.fault.healthy))
            if held:
                self.bound_steps += 1
                self.bound_joints.update(held)
        return qd

    def extra(self) -> dict:
        return {**super().extra(), "bound_steps": self.bound_steps, "bound_joints": sorted(self.bound_joints)}


def held_by_position(kinds: dict, qd: np.ndarray, healthy: list[int]) -> list[int]:
    """Healthy joints (0-based) whose command ``qd`` is held by a position or braking bound (its tightest end).

    ``kinds`` is ``ftqp.Limits.kinds``: each kind's interval ``(lo, hi)`` on the command (rad/s).
    """
    held = []
    for j in healthy:
        lo = max(float(k[0][j]) for k in kinds.values())
        hi = min(float(k[1][j]) for k in kinds.values())
        for name in ("position", "braking"):
            if name not in kinds:
                continue
            k_lo, k_hi = float(kinds[name][0][j]), float(kinds[name][1][j])
            on_hi = qd[j] >= hi - BOUND_TOL and k_hi <= hi + BOUND_TOL
            on_lo = qd[j] <= lo + BOUND_TOL and k_lo >= lo - BOUND_TOL
            if on_hi or on_lo:
                held.append(j)
                break
    return held


@dataclass
class PreviewMPC(MPCController):
    """mpc with a preview of the reference: stage k targets ``reference[t/dt + k]`` (m/s), the healthy run's.

    ``reference`` is the healthy run's end-effector velocity per step of the run (shape (steps, m)).
    """

    reference: np.ndarray | None = None
    name = "preview"

    def __post_init__(self) -> None:
        self.jacobian = "plan"
        self.target = "held"  # its own reference replaces the targets: no task plan handed by the loop
        self.weights = MPCWeights(feedback=0.0)
        super().__post_init__()

    def _targets(self, step) -> np.ndarray:
        if self.reference is None:
            return super()._targets(step)
        first = round(step.t / step.dt)
        rows = np.minimum(first + np.arange(self.horizon), len(self.reference) - 1)
        return self.reference[rows]


__all__ = ["BOUND_TOL", "BoundQP", "PreviewMPC", "held_by_position"]

"""The limit-aware fault controller: :func:`ftqp.solve` on the nominal command, every step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import qp as _qp
from ..backends import registry
from ..backends.base import Backend
from ..errors import SolverError
from ..qp.problem import check_method
from .base import Controller, StepState
from .mapping import _map_fault


@dataclass
class QPController(Controller):
    """The limit-aware QP (:func:`ftqp.solve`) on the nominal command, warm-started by its previous answer.

    At each step it solves the fault of ``step.fault`` for the nominal command
    ``step.qd_nom`` within ``step.limits``, the arm's :class:`ftqp.Limits` for
    that step: velocity, acceleration from the previous command
    (``|qd - qd_prev| <= qdd_max dt``), position one step ahead and braking
    (``|qd| <= sqrt(2 qdd_max d)`` towards a position limit ``d`` away). Where
    those limits conflict, :data:`ftqp.limits.PRIORITY` settles it (the
    acceleration limit never yields) and the step is counted.

    The acceleration limit is measured from what the joints are actually doing
    (``qd_prev``), not from the nominal command: after the fault instant the
    nominal command keeps asking the locked joint to move, so ``dqd_max``
    (which bounds ``qd_after - qd_nom``) would forbid any lasting compensation.

    When the solver fails (:class:`ftqp.errors.SolverError`), the step
    commands the closed-form answer clipped into the bounds, which keeps every
    limit but is not optimal, and :attr:`fallbacks` counts it.

    Attributes
    ----------
    statuses : dict
        Steps per :attr:`ftqp.QPResult.status`.
    conflict_steps : int
        Steps at which some limits conflicted; ``conflicts`` counts them per
        ``"<yielded> yields to <kept>"``.
    """

    solver: str = "daqp"
    method: str = "lexicographic"
    fallbacks: int = 0
    last_failure: str = ""
    conflict_steps: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    conflicts: dict[str, int] = field(default_factory=dict)
    _initvals: np.ndarray | None = None
    name = "qp"

    def __post_init__(self) -> None:
        if not isinstance(self.solver, Backend):  # a backend instance is used as it is, as ftqp.solve does
            self.solver = registry.check(self.solver)
        check_method(self.method, None)

    def reset(self) -> None:
        self.fallbacks, self.last_failure, self.conflict_steps = 0, "", 0
        self.statuses, self.conflicts = {}, {}
        self._initvals = None

    def extra(self) -> dict:
        return {"qp_statuses": dict(self.statuses), "qp_bound_conflicts": self.conflict_steps,
                "qp_conflicts": dict(self.conflicts), "solver": self.solver, "qp_fallbacks": self.fallbacks,
                "qp_last_failure": self.last_failure}

    def command(self, step: StepState) -> np.ndarray:
        locked = list(step.fault.locked)
        try:
            res = _qp.solve(step.J, step.qd_nom, locked, step.limits, solver=self.solver, method=self.method,
                            initvals=self._initvals)
        except SolverError as exc:
            return self._fallback(step, exc)
        self._initvals = res.u
        self._count(self.statuses, str(res.status))
        if res.conflicts:
            self.conflict_steps += 1
            for c in res.conflicts:
                self._count(self.conflicts, f"{c.yielded} yields to {c.kept}")
        return np.asarray(res.qd_after, dtype=float)

    def _fallback(self, step: StepState, exc: SolverError) -> np.ndarray:
        """A failed solve must not stop the robot: the closed form clipped into the bounds (not optimal), counted."""
        self.fallbacks += 1
        self.last_failure = str(exc)
        self._initvals = None
        qd = _map_fault(step.J, step.qd_nom, step.fault.locked, "compensate")
        if step.limits is not None:
            healthy = list(step.fault.healthy)
            lb, ub = step.limits.bounds(step.qd_nom, healthy)
            qd[healthy] = np.clip(qd[healthy], step.qd_nom[healthy] + lb, step.qd_nom[healthy] + ub)
        qd[list(step.fault.locked)] = 0.0
        return qd

    @staticmethod
    def _count(table: dict[str, int], key: str) -> None:
        table[key] = table.get(key, 0) + 1


__all__ = ["QPController"]

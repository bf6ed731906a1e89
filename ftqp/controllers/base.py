"""The fault-controller interface: what a controller gets at each step and what it returns.

A fault controller turns the faulty arm's nominal command into the command it
applies once some joint has locked. :func:`ftqp.simulation.simulate` calls it
once per step from the first fault on, with a :class:`StepState`, and applies
the joint velocities it returns (the locked joints' entries are set to 0).

Write one by subclassing :class:`Controller` and implementing
:meth:`Controller.command`; keep state between steps on ``self`` and clear it
in :meth:`Controller.reset`. A controller that plans ahead sets
:attr:`Controller.preview_steps` and reads the task plan over its horizon from
:attr:`StepState.preview` (a :class:`Preview`). See ``docs/simulation.md`` for an example.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..fault import Fault
from ..limits import Limits

if TYPE_CHECKING:
    from ..kinematics import DHArm


@dataclass(frozen=True)
class Preview:
    """The task plan at the present step and over the next ``N`` steps: what a controller tracking a planned
    trajectory knows of the future, and nothing else (no future state, no future fault).

    Row ``i`` (``i = 0 .. N``) is the plan at ``t + i dt``: row 0 the present, row ``i`` the plan at the start
    of the ``i``-th step ahead. It comes from the trajectory (``Trajectory.reference``), which holds still after
    its end.

    Attributes
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Times ``t + i dt`` (s).
    position : numpy.ndarray, shape (N + 1, 3)
        The planned end-effector position ``x_ref`` at those times (m, base frame).
    velocity : numpy.ndarray, shape (N + 1, 3)
        The planned end-effector velocity ``xd_ref`` at those times (m/s, base frame).
    """

    t: np.ndarray
    position: np.ndarray = field(repr=False)
    velocity: np.ndarray = field(repr=False)

    @property
    def steps(self) -> int:
        """``N``: the steps ahead of the present that the preview covers."""
        return self.t.shape[0] - 1


@dataclass(frozen=True)
class StepState:
    """What a fault controller sees at one step ``t = k dt`` of the faulty arm.

    Attributes
    ----------
    J : numpy.ndarray, shape (m, n)
        Jacobian of the faulty arm at ``q`` (position rows in the base frame, m/rad).
    qd_nom : numpy.ndarray, shape (n,)
        The nominal (healthy) controller's command at ``q`` (rad/s); it does
        not know about the fault, so its locked entries are usually not zero.
    fault : ftqp.Fault
        The joints locked at this step (0-based ``fault.locked``, ``fault.healthy``).
    q : numpy.ndarray, shape (n,)
        Configuration of the faulty arm (rad).
    qd_prev : numpy.ndarray, shape (n,)
        The command applied over the previous step (rad/s; zero at ``t = 0``).
    dt : float
        Step (s): the command is held for ``dt``.
    t : float
        Time (s).
    arm : ftqp.DHArm
        The arm, with its stored limits (``qd_max``, ``qdd_max``, ``q_min``, ``q_max``).
    limits : ftqp.Limits or None
        The arm's limits for this step (built on first use):
        ``Limits.from_arm(arm, q=q, dt=dt, qd_prev=qd_prev)``, that is velocity,
        acceleration from ``qd_prev``, position one step ahead and braking, as
        far as the arm stores them; None for an arm without limits.
    preview : Preview or None
        The task plan at ``t, t + dt, .., t + N dt`` with ``N`` the controller's
        :attr:`Controller.preview_steps`; None when the controller asks for none or
        the caller has no plan.

    The arrays are the loop's own: read them, do not write into them.
    """

    J: np.ndarray = field(repr=False)
    qd_nom: np.ndarray = field(repr=False)
    fault: Fault
    q: np.ndarray = field(repr=False)
    qd_prev: np.ndarray = field(repr=False)
    dt: float
    t: float
    arm: DHArm | None = field(repr=False, default=None)
    preview: Preview | None = field(repr=False, default=None)

    @cached_property
    def limits(self) -> Limits | None:
        arm = self.arm
        if arm is None or all(getattr(arm, k, None) is None for k in ("qd_max", "qdd_max", "q_min", "q_max")):
            return None
        has_position = arm.q_min is not None or arm.q_max is not None
        return Limits.from_arm(arm, q=self.q if has_position else None, dt=self.dt, qd_prev=self.qd_prev)

    @property
    def locked(self) -> tuple[int, ...]:
        """0-based locked joints (``fault.locked``)."""
        return self.fault.locked


class Controller(ABC):
    """A fault controller: the faulty arm's command once some joint has locked.

    Subclasses set :attr:`name` and implement :meth:`command`; a controller
    that keeps state between steps (a warm start, counters) clears it in
    :meth:`reset`, which :func:`ftqp.simulation.simulate` calls before a run.

    The loop may evaluate a command that is not applied: at a later fault, the
    command "before" the new lock is computed on a deep copy of the controller
    (``copy.deepcopy``), so that it has no side effect on the run. A
    controller must therefore be deep-copyable.

    A controller that plans ahead sets :attr:`preview_steps` to the steps of the
    task plan it wants to see: the loop then hands it :attr:`StepState.preview`.
    """

    name: str = ""
    preview_steps: int = 0
    """Steps ahead of the task plan wanted in :attr:`StepState.preview` (0: no preview, the loop builds none)."""

    def reset(self) -> None:
        """Forget the state of a previous run (default: nothing to forget)."""
        return None

    @abstractmethod
    def command(self, step: StepState) -> np.ndarray:
        """Joint velocities to apply over the next step (rad/s, shape (n,)).

        The locked joints' entries are ignored (set to 0 by the loop).
        """

    def extra(self) -> dict:
        """Run-level information for :attr:`SimulationResult.extra` (default: none)."""
        return {}


__all__ = ["Controller", "Preview", "StepState"]

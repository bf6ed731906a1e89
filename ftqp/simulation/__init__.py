"""Fault-recovery simulation: the paper's case study III and limit-aware controllers.

A healthy arm and a faulty arm follow the same end-effector reference; joints
of the faulty arm lock on a schedule, and a fault controller (``compensate``,
the paper's Eq. 56 every step; ``restart``, Eq. 68; ``qp``, :func:`ftqp.solve`
with the arm's limits) keeps the healthy arm's end-effector velocity as well as
it can. See ``docs/simulation.md``.

>>> from ftqp.simulation import scenarios, simulate
>>> sc = scenarios.paper(dt=0.05)
>>> res = simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, dt=sc.dt, nominal=sc.nominal)
>>> res.metrics.steps
2001
"""

from ..controllers import CONTROLLERS, Controller, StepState, map_fault
from ..errors import InputError
from .ik import ik_position
from .metrics import LimitViolation, Metrics, compute_metrics
from .results import FaultRecord, SimulationResult
from .scenarios import SCENARIOS, Scenario, get_scenario
from .schedule import Lock, parse_lock
from .simulate import simulate
from .trajectories import CartesianLine, JointQuintic, Trajectory, quintic_time_law


def run_scenario(scenario: Scenario, controller: str = "compensate", **kwargs) -> SimulationResult:
    """Simulate a :class:`Scenario` with one controller (keyword arguments go to :func:`simulate`)."""
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario must be a Scenario (get_scenario(name)), got {scenario!r}")
    kwargs.setdefault("dt", scenario.dt)
    kwargs.setdefault("nominal", scenario.nominal)
    return simulate(scenario.arm, scenario.trajectory, scenario.q0, scenario.faults, controller=controller,
                    **kwargs)


__all__ = [
    "CONTROLLERS",
    "SCENARIOS",
    "CartesianLine",
    "Controller",
    "FaultRecord",
    "JointQuintic",
    "LimitViolation",
    "Lock",
    "Metrics",
    "Scenario",
    "SimulationResult",
    "StepState",
    "Trajectory",
    "compute_metrics",
    "get_scenario",
    "ik_position",
    "map_fault",
    "parse_lock",
    "quintic_time_law",
    "run_scenario",
    "simulate",
]

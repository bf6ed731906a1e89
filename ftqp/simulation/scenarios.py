"""Built-in simulation scenarios.

- ``paper``: case study III of the paper (Sec. 8-9, Fig. 2-6). The spatial
  5-DOF arm of Table VI moves its end effector from
  ``x_s = [1.150, -0.134, 0.034]`` m to ``x_d = [0.781, 0.509, 0.280]`` m in
  100 s along a joint-space quintic (the paper's Fig. 3 comes from "a
  trajectory design function in Matlab Robotics Toolbox", read here as
  ``jtraj``); joint 3 locks at 50 s. The
  paper does not print its joint trajectory, so the end configurations are
  found by inverse kinematics (:func:`paper_end_configurations`).
- ``panda-limits``: beyond the paper. The Franka Panda, with its published
  velocity, acceleration and position limits, moves its flange 0.15 m forward
  and 0.30 m sideways in 1.5 s along a straight line from the usual "ready"
  pose; its shoulder joint 2 locks at 0.75 s, at peak speed. The closed-form
  compensation then asks for up to 1.4 times joint 4's velocity limit and for
  velocity steps far beyond ``qdd_max dt``; the ``qp`` controller keeps every
  limit and pays in tracking.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

import ftqp
from ftqp.errors import UnknownNameError

from .ik import ik_position
from .schedule import Lock
from .trajectories import CartesianLine, JointQuintic, Trajectory

PAPER_START = (1.150, -0.134, 0.034)
"""``x_s`` of case study III (m)."""
PAPER_END = (0.781, 0.509, 0.280)
"""``x_d`` of case study III (m)."""
PAPER_TABLE_VII_Q_DEG = (10.0, 70.0, 25.0, 65.0, 0.0)
"""The configuration of Table VII and Fig. 2 (deg), the initial guess of the inverse kinematics."""

PANDA_READY = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
"""The Panda's usual "ready" pose (rad), as in franka_ros and the Robotics Toolbox's ``qr``."""
PANDA_DISPLACEMENT = (0.15, 0.30, 0.0)
"""Flange displacement of the ``panda-limits`` scenario (m)."""


@dataclass(frozen=True)
class Scenario:
    """Everything :func:`ftqp.simulation.simulate` needs, with a name and a description.

    Attributes
    ----------
    name : str
    arm : ftqp.DHArm
    trajectory : Trajectory
    q0 : numpy.ndarray
        Initial configuration (rad).
    faults : tuple of Lock
    dt : float
        Default step (s).
    nominal : str
        Default healthy controller (``"resolved"`` or ``"joint"``).
    description : str
    settings : dict
        How the scenario was built (for the metadata file).
    """

    name: str
    arm: ftqp.DHArm
    trajectory: Trajectory
    q0: np.ndarray
    faults: tuple[Lock, ...]
    dt: float
    nominal: str
    description: str
    settings: dict[str, Any] = field(default_factory=dict)

    def with_(self, **changes) -> Scenario:
        """A copy with some fields replaced."""
        return replace(self, **changes)

ARM_POSES_DEG: dict[str, tuple[float, ...]] = {
    "paper_planar5": PAPER_TABLE_VII_Q_DEG,
    "paper_spatial5": PAPER_TABLE_VII_Q_DEG,
    "panda": tuple(float(np.rad2deg(v)) for v in PANDA_READY),
    "iiwa7": (0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0),
    "pa10": (0.0, 30.0, 0.0, 90.0, 0.0, 60.0, 0.0),
    "puma560": (0.0, -30.0, -60.0, 0.0, 30.0, 0.0),
    "ur5_dh": (-105.0, -90.0, -15.0, 0.0, -90.0, 90.0),
    "ur10_dh": (-105.0, -90.0, -15.0, 0.0, -90.0, 90.0),
    "panda_urdf": tuple(float(np.rad2deg(v)) for v in PANDA_READY),
    "ur5": (-105.0, -90.0, -15.0, 0.0, -90.0, 90.0),
    "ur10": (-105.0, -90.0, -15.0, 0.0, -90.0, 90.0),
    "iiwa14": (0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0),
    "jaco2": (270.0, 150.0, 60.0, 270.0, 120.0, 0.0),  # inside the ranges of joints 2, 3 and 5
    "gen3": (0.0, 15.0, 180.0, -130.0, 0.0, 55.0, 90.0),  # Kinova's "Home" position
    "gen3_dh": (0.0, 15.0, 180.0, -130.0, 0.0, 55.0, 90.0),
}
"""A default pose of every built-in arm (deg), away from singularities and joint limits."""

ARM_DISPLACEMENT = (-0.10, 0.15, 0.0)
"""End-effector displacement of the default motion of an arm (m): in the x-y plane, so that planar arms make it too."""


def arm_motion(arm: ftqp.DHArm, q_pose=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The default motion of a built-in arm: its pose (rad), start and goal of the end effector (m).

    The start is the end effector at the pose (``q_pose``, rad, else
    :data:`ARM_POSES_DEG`, else the middle of the joint ranges), the goal
    :data:`ARM_DISPLACEMENT` away from it.
    """
    if q_pose is None and arm.name in ARM_POSES_DEG:
        q_pose = np.deg2rad(ARM_POSES_DEG[arm.name])
    elif q_pose is None:
        # An arm without a stored pose (a URDF robot, say): the middle of its joint ranges.
        lo, hi = getattr(arm, "q_min", None), getattr(arm, "q_max", None)
        if lo is None or hi is None:
            q_pose = np.full(arm.n, 0.3)
        else:  # a continuous joint has no middle: 0.3 rad, as a joint without limits
            bounded = np.isfinite(lo) & np.isfinite(hi)
            q_pose = np.where(bounded, (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)) / 2, 0.3)
    q = np.asarray(q_pose, dtype=float)
    start = arm.position(q)
    return q, start, start + np.array(ARM_DISPLACEMENT)


def paper_end_configurations(arm: ftqp.DHArm | None = None) -> tuple[np.ndarray, np.ndarray]:
    """End configurations of case study III by position inverse kinematics (rad).

    Both solves start from the configuration of Table VII (the one Fig. 2
    draws beside the trajectory) as the initial guess. Damped least squares
    moves little from its guess on a redundant arm, so both ends are the
    configurations nearest (in the iteration's sense) to the one the paper
    shows, and the joint-space quintic between them stays in one region of
    the workspace. The results reach ``x_s`` and ``x_d`` to ``1e-10`` m.
    """
    arm = ftqp.models.paper_spatial5() if arm is None else arm
    guess = np.deg2rad(PAPER_TABLE_VII_Q_DEG)
    return ik_position(arm, PAPER_START, guess), ik_position(arm, PAPER_END, guess)


def paper(dt: float = 1e-3, nominal: str = "joint") -> Scenario:
    """Case study III (see the module docstring)."""
    arm = ftqp.models.paper_spatial5()
    q_s, q_d = paper_end_configurations(arm)
    return Scenario(
        name="paper",
        arm=arm,
        trajectory=JointQuintic(arm, q_s, q_d, 100.0),
        q0=q_s,
        faults=(Lock(2, 50.0),),
        dt=dt,
        nominal=nominal,
        description="Case study III of Abdi et al. (2012): spatial 5-DOF arm, x_s -> x_d in 100 s "
        "along a joint-space quintic, joint 3 locks at 50 s",
        settings={
            "x_s": list(PAPER_START),
            "x_d": list(PAPER_END),
            "q_start_deg": np.rad2deg(q_s).tolist(),
            "q_end_deg": np.rad2deg(q_d).tolist(),
            "ik_initial_guess_deg": list(PAPER_TABLE_VII_Q_DEG),
            "trajectory": "joint quintic (jtraj)",
        },
    )


def panda_limits(dt: float = 1e-3, nominal: str = "resolved") -> Scenario:
    """The Panda with its real limits and a fault that the closed form cannot absorb within them."""
    arm = ftqp.models.panda()
    q0 = np.array(PANDA_READY)
    p0 = arm.position(q0)
    p1 = p0 + np.array(PANDA_DISPLACEMENT)
    return Scenario(
        name="panda-limits",
        arm=arm,
        trajectory=CartesianLine(p0, p1, 1.5),
        q0=q0,
        faults=(Lock(1, 0.75),),
        dt=dt,
        nominal=nominal,
        description="Franka Panda with its velocity, acceleration and position limits: the flange moves "
        "0.15 m forward and 0.30 m sideways in 1.5 s, joint 2 locks at 0.75 s (peak speed)",
        settings={
            "q_ready": list(PANDA_READY),
            "displacement_m": list(PANDA_DISPLACEMENT),
            "trajectory": "Cartesian straight line, quintic time law",
        },
    )


SCENARIOS = {"paper": paper, "panda-limits": panda_limits}
"""Built-in scenarios by name."""


def get_scenario(name: str, **kwargs) -> Scenario:
    """A built-in scenario by name (a key of :data:`SCENARIOS`)."""
    try:
        factory = SCENARIOS[name]
    except (KeyError, TypeError):
        raise UnknownNameError(f"unknown scenario {name!r}; built-in: {sorted(SCENARIOS)}") from None
    return factory(**kwargs)


def custom(
    arm: ftqp.DHArm,
    trajectory: Trajectory,
    q0,
    faults=(),
    dt: float = 1e-3,
    nominal: str = "resolved",
    name: str = "custom",
) -> Scenario:
    """A scenario from parts."""
    return Scenario(
        name=name, arm=arm, trajectory=trajectory, q0=np.asarray(q0, dtype=float), faults=tuple(faults),
        dt=dt, nominal=nominal, description=f"{arm.name or 'arm'} on a user trajectory",
    )


__all__ = [
    "ARM_DISPLACEMENT",
    "ARM_POSES_DEG",
    "PAPER_END",
    "PAPER_START",
    "SCENARIOS",
    "Scenario",
    "arm_motion",
    "custom",
    "get_scenario",
    "panda_limits",
    "paper",
    "paper_end_configurations",
]

"""Reference trajectories for the simulation: where the end effector should be, and how fast.

Two kinds, both with zero velocity and acceleration at the ends:

- :class:`JointQuintic`: a quintic polynomial in joint space between two
  configurations, like the Robotics Toolbox's ``jtraj`` that the paper's
  Fig. 3 comes from. The end-effector reference is the forward kinematics of
  the joint reference, ``x_ref = p(q_ref)``, ``xd_ref = J(q_ref) qd_ref``.
- :class:`CartesianLine`: a straight line between two end-effector positions,
  travelled with the quintic time law ``s(t) = 10 tau^3 - 15 tau^4 + 6 tau^5``.

Units: seconds, metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import ftqp
from ftqp._validation import as_float_array, check_arm
from ftqp.errors import InputError, ShapeError


def quintic_time_law(t, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic blend ``s(tau)`` on ``[0, 1]``, ``tau = t / duration``, and its time derivatives.

    ``s(0) = 0``, ``s(1) = 1`` and the first two derivatives vanish at both ends
    (the rest-to-rest polynomial of ``jtraj``). Times outside ``[0, duration]``
    are clamped: the reference holds still before and after.

    Returns
    -------
    s, sd, sdd : numpy.ndarray
        ``s`` (dimensionless), ``ds/dt`` (1/s), ``d2s/dt2`` (1/s^2).

    Raises
    ------
    ftqp.errors.InputError
        ``t`` not finite real times, or ``duration`` not a positive finite number of seconds.
    """
    duration = _duration(duration)
    tau = np.clip(as_float_array(t, "t") / duration, 0.0, 1.0)
    s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
    return s, sd, sdd


def _duration(duration) -> float:
    try:
        if isinstance(duration, (str, bytes)):  # float("1") would read it
            raise TypeError
        value = float(duration)
    except (TypeError, ValueError):
        raise InputError(f"duration must be a number of seconds, got {duration!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"duration must be positive and finite, got {duration!r} s")
    return value


def _point(value, name: str, length: int) -> np.ndarray:
    arr = as_float_array(value, name)  # complex, non-numeric and non-finite values refused
    if arr.shape != (length,):
        raise ShapeError(f"{name} must have shape ({length},), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Trajectory:
    """Base of the reference trajectories: a duration and the end-effector reference.

    Subclasses implement :meth:`reference`; :meth:`joint_reference` returns
    ``None`` unless the trajectory is defined in joint space.
    """

    duration: float

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position (m) and velocity (m/s) at time(s) ``t``, shapes ``(..., 3)``."""
        raise NotImplementedError

    def joint_reference(self, t) -> tuple[np.ndarray, np.ndarray] | None:
        """Joint positions (rad) and velocities (rad/s) at ``t``, or ``None`` for task-space paths."""
        return None

    @property
    def start(self) -> np.ndarray:
        """End-effector position at ``t = 0`` (m)."""
        return self.reference(0.0)[0]

    @property
    def end(self) -> np.ndarray:
        """End-effector position at ``t = duration`` (m)."""
        return self.reference(self.duration)[0]


@dataclass(frozen=True)
class CartesianLine(Trajectory):
    """A straight end-effector path from ``p0`` to ``p1`` with the quintic time law.

    Parameters
    ----------
    p0, p1 : array_like, shape (3,)
        Start and end positions (m).
    duration : float
        Travel time (s).
    """

    p0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p1: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __init__(self, p0, p1, duration: float):
        object.__setattr__(self, "duration", _duration(duration))
        object.__setattr__(self, "p0", _point(p0, "p0", 3))
        object.__setattr__(self, "p1", _point(p1, "p1", 3))

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        s, sd, _ = quintic_time_law(t, self.duration)
        delta = self.p1 - self.p0
        return self.p0 + s[..., None] * delta, sd[..., None] * delta


@dataclass(frozen=True)
class JointQuintic(Trajectory):
    """A rest-to-rest quintic from ``q0`` to ``q1`` in joint space (``jtraj``).

    Parameters
    ----------
    arm : ftqp.DHArm
        The arm whose forward kinematics turns the joint reference into the
        end-effector reference.
    q0, q1 : array_like, shape (n,)
        Start and end configurations (rad).
    duration : float
        Travel time (s).
    """

    arm: ftqp.DHArm | None = None
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q1: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __init__(self, arm: ftqp.DHArm, q0, q1, duration: float):
        check_arm(arm)
        object.__setattr__(self, "duration", _duration(duration))
        object.__setattr__(self, "arm", arm)
        object.__setattr__(self, "q0", _point(q0, "q0", arm.n))
        object.__setattr__(self, "q1", _point(q1, "q1", arm.n))

    def joint_reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        s, sd, _ = quintic_time_law(t, self.duration)
        delta = self.q1 - self.q0
        return self.q0 + s[..., None] * delta, sd[..., None] * delta

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        q, qd = self.joint_reference(t)
        J = self.arm.jacobian(q, rows="xyz")
        return self.arm.position(q), np.einsum("...ij,...j->...i", J, qd)


__all__ = ["CartesianLine", "JointQuintic", "Trajectory", "quintic_time_law"]

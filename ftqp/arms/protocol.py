"""The arm interface: what every part of ftqp asks of a robot model.

:class:`ftqp.DHArm` (a Denavit-Hartenberg table) and
:class:`ftqp.arms.urdf.URDFArm` (a URDF through Pinocchio) both implement it, so
the mapping, the QP, the simulator, the scenarios and the command line take
either kind.

Frames (the same for both kinds; docs/models.md gives Pinocchio's names):

- ``"base"``: the end-effector velocity ``(v, omega)`` of the tip frame's
  origin, both expressed in the arm's base frame (paper Eq. 5);
- ``"ee"``: the same velocity with both parts rotated into the tip frame
  (paper Eq. 59 and 63).

Units: lengths in metres, angles in radians, velocities in rad/s (m/s for
prismatic joints).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from .._validation import check_arm


@runtime_checkable
class Arm(Protocol):
    """A serial chain of ``n`` one-degree-of-freedom joints from a base frame to a tip frame.

    Attributes
    ----------
    n : int
        Number of joints.
    name : str
        A label for reports.
    joint_names : tuple of str
        One name per joint, in chain order (joint ``k`` of the API is
        ``joint_names[k]``, 0-based).
    q_min, q_max : numpy.ndarray of shape (n,) or None
        Position limits (rad or m); ``-inf``/``inf`` where a joint has none
        (a continuous joint).
    qd_max : numpy.ndarray of shape (n,) or None
        Symmetric velocity limits (rad/s or m/s).
    qdd_max : numpy.ndarray of shape (n,) or None
        Symmetric acceleration limits (rad/s^2 or m/s^2), where known.
    """

    n: int
    name: str
    joint_names: tuple[str, ...]
    q_min: np.ndarray | None
    q_max: np.ndarray | None
    qd_max: np.ndarray | None
    qdd_max: np.ndarray | None

    def fk(self, q) -> np.ndarray:
        """Pose of the tip frame in the base frame, shape ``(..., 4, 4)`` for ``q`` of shape ``(..., n)``."""
        ...

    def jacobian(self, q, frame: str = "base", rows: str | Sequence[int] = "full") -> np.ndarray:
        """Geometric Jacobian, linear rows first, shape ``(..., len(rows), n)``."""
        ...

    def pose_and_jacobian(
        self, q, frame: str = "base", rows: str | Sequence[int] = "full"
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(fk(q), jacobian(q, frame, rows))`` from one pass over the chain."""
        ...


DEFAULT_RANGE = np.pi
"""Half-range (rad) of a joint without stored position limits, or with infinite ones: ``[-pi, pi]``."""


def joint_box(arm) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint positions (rad or m) to draw configurations from: the arm's limits, else ``[-pi, pi]``.

    A joint that has no stored limit, or an infinite one (a continuous joint
    turns without limit), is given ``[-pi, pi]``: one turn, every orientation of
    the joint once. Random configurations of the tests, the benchmark's problem
    families and the atlas's samplers are drawn from this box.
    """
    check_arm(arm, needs=("n",))
    n = arm.n
    lo = getattr(arm, "q_min", None)
    hi = getattr(arm, "q_max", None)
    lo = np.full(n, -DEFAULT_RANGE) if lo is None else np.asarray(lo, dtype=float)
    hi = np.full(n, DEFAULT_RANGE) if hi is None else np.asarray(hi, dtype=float)
    return np.where(np.isfinite(lo), lo, -DEFAULT_RANGE), np.where(np.isfinite(hi), hi, DEFAULT_RANGE)


__all__ = ["DEFAULT_RANGE", "Arm", "joint_box"]

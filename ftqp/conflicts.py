"""The priority policy that settles conflicting joint limits (docs/qp.md, section 1, "Bounds that conflict").

Each kind of limit is an interval on a joint's command after the fault,
``qd_after``. When the intervals of two kinds do not meet, the kind of lower
:data:`PRIORITY` yields: the joint gets the one command of the higher-priority
interval nearest to it, and a :class:`BoundConflict` records what happened.
The two actuator limits (acceleration and ``dqd``) never yield; when they
exclude each other, :func:`raise_infeasible` raises
:class:`~ftqp.errors.InfeasibleBoundsError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InfeasibleBoundsError

PRIORITY = ("acceleration", "dqd", "position", "braking", "velocity")
"""Kinds of limit, highest priority first. Acceleration and ``dqd`` are actuator limits of equal rank."""

_ACTUATOR = 2
"""The first ``_ACTUATOR`` kinds of :data:`PRIORITY` never yield: a conflict between them is infeasible."""


@dataclass(frozen=True)
class BoundConflict:
    """Two limits of one joint that cannot both hold, and how the priority policy settled it.

    Attributes
    ----------
    joint : int
        0-based joint.
    kept, yielded : str
        The limit that held and the one that gave way (names of :data:`PRIORITY`).
    kept_range : tuple of float
        ``(lo, hi)`` on ``qd_after`` allowed by the limits of higher priority (rad/s).
    yielded_range : tuple of float
        ``(lo, hi)`` on ``qd_after`` that the yielded limit asked for (rad/s).
    qd_after : float
        The only command left to the joint: the end of ``kept_range`` nearest
        ``yielded_range`` (rad/s).
    """

    joint: int
    kept: str
    yielded: str
    kept_range: tuple[float, float]
    yielded_range: tuple[float, float]
    qd_after: float

    def __str__(self) -> str:
        lo, hi = self.yielded_range
        klo, khi = self.kept_range
        return (f"joint {self.joint + 1}: the {self.yielded} limit [{lo:.6g}, {hi:.6g}] rad/s yields to the "
                f"{self.kept} limit [{klo:.6g}, {khi:.6g}] rad/s; qd_after = {self.qd_after:.6g} rad/s")


def settle(kinds: dict[str, tuple[float, float]], joint: int):
    """One joint's interval on ``qd_after`` by :data:`PRIORITY`, the conflicts met, and an infeasible clash.

    ``kinds`` maps each kind that is on to its ``(lo, hi)`` on ``qd_after``;
    ``joint`` (0-based) names the joint in the conflicts.
    Returns ``(lo, hi, conflicts, clash)``: ``clash`` is empty, or the two
    actuator limits ``((name, (lo, hi)), (name, (lo, hi)))`` that exclude each other.
    """
    lo, hi = -np.inf, np.inf
    src_lo = src_hi = ""  # pragma: no mutate (equivalent: a name is read only once its lo or hi is finite)
    found = []
    for rank, name in enumerate(PRIORITY):
        if name not in kinds:
            continue
        k_lo, k_hi = kinds[name]
        below = k_hi < lo
        if below or k_lo > hi:
            kept = src_lo if below else src_hi
            if rank < _ACTUATOR:
                return lo, hi, found, ((kept, (lo, hi)), (name, (k_lo, k_hi)))
            value = lo if below else hi
            found.append(BoundConflict(joint=joint, kept=kept, yielded=name, kept_range=(lo, hi),
                                       yielded_range=(k_lo, k_hi), qd_after=value))
            lo = hi = value
            src_lo = src_hi = kept
            continue
        if k_lo > lo:
            lo, src_lo = k_lo, name
        if k_hi < hi:
            hi, src_hi = k_hi, name
    return lo, hi, found, ()


def raise_infeasible(clashes, qd: np.ndarray) -> None:
    """Raise InfeasibleBoundsError for joints whose actuator limits exclude each other."""
    parts, lower, upper = [], [], []
    for k, ((a, (a_lo, a_hi)), (b, (b_lo, b_hi))) in clashes:
        parts.append(f"joint {k + 1}: the {a} limit needs {a_lo:.6g} <= qd_after <= {a_hi:.6g} rad/s but the {b} "
                     f"limit needs {b_lo:.6g} <= qd_after <= {b_hi:.6g} rad/s (qd before the fault {qd[k]:.6g} rad/s)")
        lower.append(max(a_lo, b_lo) - qd[k])
        upper.append(min(a_hi, b_hi) - qd[k])
    raise InfeasibleBoundsError(
        "the joint limits cannot all hold after the fault (joints numbered 1..n; acceleration and dqd_max are "
        "actuator limits, which never yield): " + "; ".join(parts),
        joints=[k for k, _ in clashes], lower=np.array(lower), upper=np.array(upper),
    )


__all__ = ["PRIORITY", "BoundConflict", "raise_infeasible", "settle"]

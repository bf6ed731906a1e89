"""The fault schedule of a simulation: which joint locks when."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from ..errors import InputError, JointIndexError


@dataclass(frozen=True)
class Lock:
    """Joint ``joint`` (0-based) locks at time ``time`` (s) and keeps its angle from then on."""

    joint: int
    time: float

    def __post_init__(self) -> None:
        # The joint's range depends on the arm: simulate() checks it (check_schedule); the types are checked here.
        j, t = self.joint, self.time
        if isinstance(j, (bool, np.bool_)) or not isinstance(j, Integral) or j < 0:
            raise JointIndexError(f"a lock's joint must be a 0-based joint index (a whole number >= 0), got {j!r}")
        if isinstance(t, (bool, np.bool_)) or not isinstance(t, Real) or not np.isfinite(t):
            raise InputError(f"a lock's time must be a finite number of seconds, got {t!r}")
        object.__setattr__(self, "joint", int(j))
        object.__setattr__(self, "time", float(t))

    def __str__(self) -> str:
        return f"joint {self.joint + 1} (1-based) at {self.time:g} s"


def parse_lock(text: str) -> Lock:
    """Parse the command line's ``J@T`` (1-based joint ``J``, time ``T`` in seconds) into a :class:`Lock`."""
    joint, sep, when = str(text).partition("@")
    if not sep:
        raise InputError(f"a lock is written J@T (1-based joint @ seconds), got {text!r}")
    try:
        j, t = int(joint), float(when)
    except ValueError:
        raise InputError(f"a lock is written J@T with an integer joint and a time in s, got {text!r}") from None
    if j < 1:
        raise JointIndexError(f"a lock's joint is 1-based on the command line (J@T, J >= 1), got {text!r}")
    return Lock(j - 1, t)


def check_schedule(locks: Sequence[Lock], n: int, duration: float, dt: float) -> tuple[Lock, ...]:
    """Validate a fault schedule and sort it by time.

    Raises
    ------
    JointIndexError
        A joint out of range, or one that locks twice.
    InputError
        A time outside ``[0, duration]``, or a schedule that would lock every joint.
    """
    out = []
    for lock in locks:
        if not isinstance(lock, Lock):
            raise InputError(f"faults must be Lock(joint, time) items, got {lock!r}")
        j = lock.joint
        if isinstance(j, bool) or not isinstance(j, Integral) or not 0 <= j < n:
            raise JointIndexError(
                f"fault joint {j + 1 if isinstance(j, Integral) else j!r} (1-based) is out of range "
                f"for an arm of {n} joints (1..{n}; 0..{n - 1} in the Python API)"
            )
        if not isinstance(lock.time, Real) or not np.isfinite(lock.time):
            raise InputError(f"fault time must be a finite number of seconds, got {lock.time!r}")
        if not 0.0 <= lock.time <= duration:
            raise InputError(f"fault of {lock} is outside the run, which lasts 0..{duration:g} s")
        out.append(Lock(int(j), float(lock.time)))
    joints = [lock.joint for lock in out]
    if len(set(joints)) != len(joints):
        raise JointIndexError(f"a joint cannot lock twice: {[j + 1 for j in joints]} (1-based)")
    if len(out) >= n:
        raise InputError(f"the schedule locks all {n} joints: no healthy joint would be left")
    return tuple(sorted(out, key=lambda lk: lk.time))


def locks_by_step(schedule: Sequence[Lock], dt: float, steps: int) -> dict[int, list[Lock]]:
    """The locks of a checked schedule by the step at which they act: the first sample ``k dt >= time``."""
    out: dict[int, list[Lock]] = {}
    for lock in schedule:
        k = int(np.ceil(lock.time / dt - 1e-9))
        out.setdefault(min(k, steps - 1), []).append(lock)
    return out


__all__ = ["Lock", "check_schedule", "locks_by_step", "parse_lock"]

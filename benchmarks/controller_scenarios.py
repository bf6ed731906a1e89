"""The controller benchmark's scenarios: a fault while a joint moves fast towards a position limit.

Each scenario is built from a seed, reproducibly:

1. a random configuration between 30 % and 70 % of each joint's range and a
   Cartesian straight line of the end effector (quintic time law, peak speed
   :data:`PEAK_SPEED`) in a random direction;
2. the healthy arm's resolved-rate run (no fault) says which joint moves
   fastest at the fault time (half the motion, the peak speed);
3. that joint's start is shifted so that, at the fault, it is
   :data:`MARGIN` from the limit it moves towards, and the healthy run is
   repeated with it;
4. the seed is kept when the healthy run stays within every position,
   velocity and acceleration limit up to the fault and the joint still approaches its limit
   there at a third of its velocity limit or more; else the next seed is tried.

The faults lock the one or two other joints moving fastest at the fault time
(the second 20 ms after the first), so that the healthy joints, the one near
its limit among them, must take over their motion. The search for two-joint
faults starts again from seed 0, so the first motions also get a two-joint
fault.

Limits: the Panda's are Franka's published ones. KUKA publishes no
acceleration limit for the iiwa 7, nor Universal Robots for the UR5, and no
velocity or acceleration limit of the PA-10 was found (``ftqp.models``
docstrings): the benchmark assumes :data:`ASSUMED_QDD_MAX` for every such
joint and the PA-10 simulator setting of 180 deg/s (Choreonoid) as its velocity
limit, and the report says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import ftqp
from ftqp.simulation import Lock, simulate
from ftqp.simulation.trajectories import CartesianLine

DT = 1e-3
"""Control period (s)."""

DURATION = 0.5
"""Length of the motion (s); the first fault is at its middle."""

PEAK_SPEED = 0.6
"""Peak end-effector speed of the motion (m/s)."""

MARGIN = 0.15
"""Distance of the fast joint from its limit at the first fault (rad)."""

ASSUMED_QDD_MAX = 10.0
"""Acceleration limit assumed where none is published (rad/s^2)."""

PA10_ASSUMED_QD_MAX = np.pi
"""PA-10 velocity limit assumed (rad/s): Choreonoid's PA10.body setting, 180 deg/s, not a specification."""

SECOND_FAULT_DELAY = 0.02
"""Time between the first and the second lock of a two-joint fault (s)."""


def arms() -> dict[str, tuple[object, str]]:
    """The benchmark's arms by name, each with a note on where its limits come from."""
    panda = ftqp.models.panda()
    iiwa = ftqp.models.iiwa7()
    iiwa.qdd_max = np.full(iiwa.n, ASSUMED_QDD_MAX)
    pa10 = ftqp.models.pa10()
    pa10.qd_max = np.full(pa10.n, PA10_ASSUMED_QD_MAX)
    pa10.qdd_max = np.full(pa10.n, ASSUMED_QDD_MAX)
    ur5 = ftqp.models.robot("ur5", qdd_max=ASSUMED_QDD_MAX)
    assumed = f"acceleration {ASSUMED_QDD_MAX:g} rad/s^2 assumed"
    return {
        "panda": (panda, "Franka's published position, velocity and acceleration limits"),
        "iiwa7": (iiwa, f"KUKA's published position and velocity limits; {assumed}"),
        "pa10": (pa10, f"Choreonoid's position ranges; velocity 180 deg/s (simulator setting) and {assumed}"),
        "ur5": (ur5, f"URDF arm (ftqp.models.robot('ur5')): the data sheet's ranges and 180 deg/s; {assumed}"),
    }


@dataclass(frozen=True)
class Case:
    """One benchmark scenario."""

    name: str
    arm_name: str
    arm: object
    trajectory: CartesianLine
    q0: np.ndarray
    faults: tuple[Lock, ...]
    joint: int
    """The joint (0-based) that moves fast towards its limit at the first fault."""
    distance: float
    """Its distance from that limit at the first fault (rad)."""
    speed: float
    """Its speed towards the limit there, as a fraction of its velocity limit."""
    seed: int


def _healthy_run(arm, traj, q0):
    res = simulate(arm, traj, q0, (), controller="compensate", dt=DT, nominal="resolved")
    return res.q_healthy, res.qd_healthy


def _finite_range(arm) -> tuple[np.ndarray, np.ndarray]:
    return np.clip(arm.q_min, -2 * np.pi, 0), np.clip(arm.q_max, 0, 2 * np.pi)


def _try_seed(arm_name: str, arm, seed: int, n_locked: int) -> Case | None:
    rng = np.random.default_rng(seed)
    lo, hi = _finite_range(arm)
    q0 = lo + (hi - lo) * rng.uniform(0.3, 0.7, arm.n)
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    p0 = arm.position(q0)
    traj = CartesianLine(p0, p0 + PEAK_SPEED * DURATION / 1.875 * direction, DURATION)
    k_f = round(DURATION / 2 / DT)
    q, qd = _healthy_run(arm, traj, q0)
    j = int(np.argmax(np.abs(qd[k_f]) / arm.qd_max))
    toward_upper = qd[k_f, j] > 0
    limit = arm.q_max[j] if toward_upper else arm.q_min[j]
    q0 = q0.copy()
    q0[j] += (limit - (MARGIN if toward_upper else -MARGIN)) - q[k_f, j]
    if not (arm.q_min[j] < q0[j] < arm.q_max[j]):
        return None
    p0 = arm.position(q0)  # the same motion from where the shifted start puts the end effector
    traj = CartesianLine(p0, p0 + PEAK_SPEED * DURATION / 1.875 * direction, DURATION)
    q, qd = _healthy_run(arm, traj, q0)
    inside = np.all((q[:k_f + 1] > arm.q_min) & (q[:k_f + 1] < arm.q_max))
    slow_enough = np.all(np.abs(qd[:k_f + 1]) <= arm.qd_max)
    qdd = np.diff(qd[:k_f + 1], axis=0, prepend=np.zeros((1, arm.n))) / DT
    slow_enough &= np.all(np.abs(qdd) <= arm.qdd_max)
    toward = qd[k_f, j] * (1 if toward_upper else -1) / arm.qd_max[j]
    distance = abs(limit - q[k_f, j])
    if not (inside and slow_enough and toward >= 1 / 3 and 0.5 * MARGIN <= distance <= 2 * MARGIN):
        return None
    others = [i for i in np.argsort(-np.abs(qd[k_f]) / arm.qd_max) if i != j][:n_locked]
    t_f = k_f * DT
    faults = tuple(Lock(int(i), t_f + s * SECOND_FAULT_DELAY) for s, i in enumerate(others))
    side = "max" if toward_upper else "min"
    locks = "+".join(str(int(i) + 1) for i in others)
    return Case(f"{arm_name}-s{seed}-j{j + 1}{side}-lock{locks}", arm_name, arm, traj, q0, faults, j,
                float(distance), float(toward), seed)


SEEDS = {
    "panda": ((28, 1), (31, 1), (38, 1), (28, 2), (31, 2)),
    "iiwa7": ((11, 1), (73, 1), (139, 1), (11, 2), (73, 2)),
    "pa10": ((2, 1), (58, 1), (76, 1), (2, 2), (58, 2)),
    "ur5": ((24, 1), (25, 1), (36, 1), (24, 2), (25, 2)),
}
"""Seeds that :func:`cases` found, per arm: ``{arm: ((seed, n_locked), ...)}`` (``cases(search=True)`` finds them
again); each is checked again when used."""


def cases(quick: bool = False, search: bool = False) -> list[Case]:
    """The scenarios: per arm three one-joint and two two-joint faults (quick: one of each, Panda and iiwa 7)."""
    plan = {"panda": (1, 1), "iiwa7": (1, 1)} if quick else {a: (3, 2) for a in ("panda", "iiwa7", "pa10", "ur5")}
    out = []
    for arm_name, (arm, _) in arms().items():
        if arm_name not in plan:
            continue
        want = {1: plan[arm_name][0], 2: plan[arm_name][1]}
        recorded = [] if search else SEEDS.get(arm_name, ())
        found = [c for c in (_try_seed(arm_name, arm, s, k) for s, k in recorded if want.get(k)) if c is not None]
        chosen = []
        for n_locked in (1, 2):
            mine = [c for c in found if len(c.faults) == n_locked][:want[n_locked]]
            seed = 0 if not mine else max(c.seed for c in mine) + 1
            while len(mine) < want[n_locked]:
                case = _try_seed(arm_name, arm, seed, n_locked)
                seed += 1
                if case is not None:
                    mine.append(case)
                if seed > 2000:
                    raise RuntimeError(f"no scenario found for {arm_name}")
            chosen += mine
        out += chosen
    return out


__all__ = ["ASSUMED_QDD_MAX", "DT", "DURATION", "MARGIN", "PEAK_SPEED", "SEEDS", "Case", "arms", "cases"]

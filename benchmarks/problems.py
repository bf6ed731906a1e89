"""Problem families of the solver comparison.

A problem is one locked-joint fault of one arm at one configuration, with
joint limits calibrated against its closed-form correction ``u_cf`` so that a
chosen number of bounds is active at the optimum:

- ``none``: every bound is at least 1.5x wider than ``u_cf`` needs; the QP's
  answer must be the closed form (Eq. 56).
- ``some``: about 30% of the cases have a dqd_max bound at 0.7x ``max|u_cf|``
  (at least one active bound), the others are as ``none``.
- ``many``: the dqd_max bound is 0.3x ``max|u_cf|`` on every joint, which
  clips most of the healthy joints.

Families: the paper's planar and spatial arms at the paper's configuration
(Tables II and VII, end-effector frame, rows xy and xyz), every fault set of
sizes 1-3; the robot arms (the Panda, iiwa7 and PA-10 by default, or any arms,
DH or URDF: ``ftqp bench --arm``; base frame, rows xyz) and planar snakes of 20
and 100 joints (rows xy) at random configurations within their joint ranges,
random fault sets of sizes 1-3; ``near_singular``: the same robot arms (rows
xyz or all six) near singular configurations, where robots really go and
conditioning is hardest, with ``cond(J_H)`` log-uniform in 1e4..1e8
(:func:`near_singular`). A joint without position limits (a continuous joint)
is drawn from ``[-pi, pi]`` (:func:`ftqp.arms.joint_box`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import brentq, minimize

import ftqp
from ftqp import Limits, models
from ftqp.arms import joint_box
from ftqp.errors import InputError

PAPER_Q = np.deg2rad([10.0, 70.0, 25.0, 65.0, 0.0])
"""The paper's configuration (Tables II and VII), rad."""

PAPER_QD = np.array([0.05, 0.40, 0.20, 0.10, 0.30])
"""The paper's joint velocities before the fault (Tables II and VII), rad/s."""

REGIMES = ("none", "some", "many")
SOME_FRACTION = 0.3
"""Share of the ``some`` regime's cases that get an active dqd_max bound."""

WIDE, TIGHT_SOME, TIGHT_MANY = 1.5, 0.7, 0.3
"""dqd_max bounds as multiples of ``max|u_cf|`` (see the module docstring)."""

DT = 1e-3
"""Control period (s): the warm start solves the same fault one period earlier."""

NEAR_SINGULAR_COND = (1e4, 1e8)
"""Range of ``cond(J_H)`` of the ``near_singular`` family (log-uniform)."""

NEAR_SINGULAR_TRIES = 100
"""Fault sets and starts tried for one near-singular configuration before giving up on an arm."""

ROBOT_ARMS = ("panda", "iiwa7", "pa10")
"""The robot families' arms without ``ftqp bench --arm``."""


@dataclass(frozen=True)
class Problem:
    """One fault with limits, and everything a solver result is judged against.

    Attributes
    ----------
    name : str
        ``family/configuration/locked (1-based)/regime``.
    family, arm : str
    J, J_prev : numpy.ndarray, shape (m, n)
        Jacobians at the configuration and one control period earlier (the
        warm start's problem).
    qd : numpy.ndarray, shape (n,)
        Joint velocities before the fault (rad/s).
    locked : tuple of int
        0-based locked joints.
    regime : {"none", "some", "many"}
    limits : ftqp.limits.Limits
    u_closed : numpy.ndarray, shape (n,)
        Closed-form correction (Eq. 56), zero on the locked joints.
    """

    name: str
    family: str
    arm: str
    J: np.ndarray = field(repr=False)
    J_prev: np.ndarray = field(repr=False)
    qd: np.ndarray = field(repr=False)
    locked: tuple[int, ...]
    regime: str
    limits: Limits = field(repr=False)
    u_closed: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        return self.J.shape[1]

    @property
    def m(self) -> int:
        return self.J.shape[0]

    @property
    def r(self) -> int:
        return len(self.locked)

    @cached_property
    def healthy(self) -> np.ndarray:
        return np.setdiff1d(np.arange(self.n), self.locked)

    @cached_property
    def J_H(self) -> np.ndarray:
        """Reduced Jacobian (Eq. 9), shape (m, n - r)."""
        return self.J[:, self.healthy]

    @cached_property
    def b(self) -> np.ndarray:
        """Lost contribution ``J[:, S] qd[S]``, shape (m,)."""
        S = list(self.locked)
        return self.J[:, S] @ self.qd[S]

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``lb <= u_H <= ub`` on the healthy joints (rad/s)."""
        return self.limits.bounds(self.qd, self.healthy)

    @cached_property
    def closed_form_active(self) -> bool:
        """Whether the closed form breaks a bound, so that some limit is active at the optimum."""
        lb, ub = self.bounds
        u = self.u_closed[self.healthy]
        return bool(np.any(u < lb) or np.any(u > ub))


def snake(n: int) -> ftqp.DHArm:
    """A planar snake of ``n`` revolute joints and total length 1 m."""
    return ftqp.DHArm(a=np.full(n, 1.0 / n), alpha=np.zeros(n), d=np.zeros(n), name=f"snake{n}")


def _make(family, arm_name, tag, J, J_prev, qd, locked, regime, qd_max, rng) -> Problem | None:
    cf = ftqp.closed_form(J, qd, locked)
    u = cf.u
    healthy = np.setdiff1d(np.arange(J.shape[1]), locked)
    u_max = float(np.abs(u[healthy]).max())
    if u_max == 0.0:
        return None  # nothing to correct: every regime would be "none"
    if regime == "none" or (regime == "some" and rng.random() >= SOME_FRACTION):
        factor = WIDE
    else:
        factor = TIGHT_SOME if regime == "some" else TIGHT_MANY
    # Velocity limits: the arm's own where it has them, widened where the
    # closed form would otherwise break them, so that the dqd_max bound alone
    # sets the regime.
    v_max = np.full(J.shape[1], np.inf) if qd_max is None else np.asarray(qd_max, dtype=float)
    v_max = np.maximum(v_max, WIDE * np.abs(qd + u))
    limits = Limits(qd_max=v_max, dqd_max=np.full(J.shape[1], factor * u_max))
    one_based = ",".join(str(k + 1) for k in locked)
    return Problem(
        name=f"{family}/{tag}/lock {one_based}/{regime}",
        family=family,
        arm=arm_name,
        J=J,
        J_prev=J_prev,
        qd=qd,
        locked=tuple(int(k) for k in locked),
        regime=regime,
        limits=limits,
        u_closed=u,
    )


def _paper_family(family, arm, rows, sizes, regimes, rng):
    J = arm.jacobian(PAPER_Q, frame="ee", rows=rows)
    J_prev = arm.jacobian(PAPER_Q - PAPER_QD * DT, frame="ee", rows=rows)
    out = []
    for r in sizes:
        for locked in itertools.combinations(range(arm.n), r):
            for regime in regimes:
                p = _make(family, arm.name, "paper", J, J_prev, PAPER_QD, list(locked), regime, None, rng)
                if p is not None:
                    out.append(p)
    return out


def _random_family(family, arm, rows, configs, sizes, regimes, rng):
    n = arm.n
    q_min, q_max = joint_box(arm)
    qd_max = getattr(arm, "qd_max", None)
    v = np.full(n, 1.0) if qd_max is None else np.asarray(qd_max)
    out = []
    for c in range(configs):
        centre, half = (q_min + q_max) / 2, 0.9 * (q_max - q_min) / 2
        q = rng.uniform(centre - half, centre + half)
        qd = rng.uniform(-0.5 * v, 0.5 * v)
        J = arm.jacobian(q, rows=rows)
        J_prev = arm.jacobian(q - qd * DT, rows=rows)
        for r in sizes:
            locked = sorted(rng.choice(n, size=r, replace=False).tolist())
            for regime in regimes:
                p = _make(family, arm.name, f"c{c}", J, J_prev, qd, locked, regime, qd_max, rng)
                if p is not None:
                    out.append(p)
    return out


def _inv_cond(A: np.ndarray) -> float:
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def near_singular(rng, arm: ftqp.DHArm, rows, healthy, cond: float) -> np.ndarray | None:
    """A configuration ``q`` (rad) where ``cond(J_H(q))`` is ``cond`` (to 1e-6 relative), or None.

    A singular configuration ``q_s`` is found by minimising ``(sigma_min /
    sigma_max)^2`` of ``J_H`` (BFGS) from a random start ``q_0`` within the
    joint ranges; then ``q = q_s + e (q_0 - q_s)``, with ``e`` in (0, 1) found
    by Brent's method on ``log cond``. None when ``q_s`` is not singular
    enough or ``q_0`` not regular enough to bracket ``cond``.
    """
    healthy = list(healthy)

    def jh(q):
        return arm.jacobian(q, rows=rows)[:, healthy]

    q0 = rng.uniform(*joint_box(arm))
    qs = minimize(lambda q: _inv_cond(jh(q)) ** 2, q0, method="BFGS", options={"gtol": 1e-14}).x

    def gap(e):
        return -np.log(max(_inv_cond(jh(qs + e * (q0 - qs))), 1e-300)) - np.log(cond)

    if gap(0.0) <= 0.0 or gap(1.0) >= 0.0:
        return None
    e = brentq(gap, 0.0, 1.0, xtol=1e-15, rtol=1e-12)
    return qs + e * (q0 - qs)


def _near_singular_family(arms, configs, sizes, regimes, rng):
    out = []
    lo, hi = np.log10(NEAR_SINGULAR_COND)
    for arm in arms:
        name = arm.name
        qd_max = getattr(arm, "qd_max", None)
        v = np.full(arm.n, 1.0) if qd_max is None else np.asarray(qd_max)
        for c in range(configs):
            rows = ("xyz", "full")[c % 2]
            for r in sizes:
                q = None
                for _ in range(NEAR_SINGULAR_TRIES):
                    locked = sorted(rng.choice(arm.n, size=r, replace=False).tolist())
                    healthy = [k for k in range(arm.n) if k not in locked]
                    q = near_singular(rng, arm, rows, healthy, 10.0 ** rng.uniform(lo, hi))
                    if q is not None:
                        break
                else:
                    raise InputError(f"near_singular: no configuration of arm {name!r} with {r} locked joints and "
                                     f"rows {rows} reaches cond(J_H) in {NEAR_SINGULAR_COND} "
                                     f"({NEAR_SINGULAR_TRIES} tries)")
                qd = rng.uniform(-0.5 * v, 0.5 * v)
                J = arm.jacobian(q, rows=rows)
                J_prev = arm.jacobian(q - qd * DT, rows=rows)
                for regime in regimes:
                    p = _make("near_singular", name, f"{name}_s{c}{rows}", J, J_prev, qd, locked, regime, qd_max, rng)
                    if p is not None:
                        out.append(p)
    return out


@dataclass(frozen=True)
class Sizes:
    """How many problems of each family (see :func:`generate`)."""

    robot_configs: int
    snake20_configs: int
    snake100_configs: int
    fault_sizes: tuple[int, ...] = (1, 2, 3)
    paper_fault_sizes: tuple[int, ...] = (1, 2, 3)
    near_singular_configs: int = 0


FULL = Sizes(robot_configs=8, snake20_configs=5, snake100_configs=3, near_singular_configs=4)
QUICK = Sizes(robot_configs=2, snake20_configs=1, snake100_configs=1, paper_fault_sizes=(1,), near_singular_configs=1)
TINY = Sizes(robot_configs=1, snake20_configs=0, snake100_configs=0, fault_sizes=(1,), paper_fault_sizes=(1,))


def generate(sizes: Sizes = FULL, seed: int = 2012, regimes=REGIMES, families=None, arms=None) -> list[Problem]:
    """Every problem of the benchmark, reproducibly from ``seed``.

    Parameters
    ----------
    sizes : Sizes
        :data:`FULL`, :data:`QUICK` or :data:`TINY` (the tests').
    seed : int
    regimes : sequence of str
        Subset of :data:`REGIMES`.
    families : sequence of str, optional
        Subset of ``paper_planar5, paper_spatial5``, the robot arms' names,
        ``snake20, snake100, near_singular``; default all.
    arms : sequence of ftqp.arms.Arm, optional
        The robot families' arms (DH or URDF), one family each, named after
        the arm; default :data:`ROBOT_ARMS`. ``near_singular`` uses the same arms.

    Raises
    ------
    ftqp.errors.InputError
        Two families of one name (an arm named like another arm or family), or
        an unknown family.
    """
    rng = np.random.default_rng(seed)
    arms = [models.get(name) for name in ROBOT_ARMS] if arms is None else list(arms)
    builders = {
        "paper_planar5": lambda: _paper_family(
            "paper_planar5", models.paper_planar5(), "xy", sizes.paper_fault_sizes, regimes, rng
        ),
        "paper_spatial5": lambda: _paper_family(
            "paper_spatial5", models.paper_spatial5(), "xyz", sizes.paper_fault_sizes, regimes, rng
        ),
    }
    fixed = {"paper_planar5", "paper_spatial5", "snake20", "snake100", "near_singular"}
    names = [arm.name for arm in arms]
    clash = sorted({nm for nm in names if nm in fixed or names.count(nm) > 1})
    if clash:
        raise InputError(f"a problem family of each arm, named after it: {', '.join(map(repr, clash))} "
                         "would name two families")
    for arm in arms:
        builders[arm.name] = lambda arm=arm: _random_family(
            arm.name, arm, "xyz", sizes.robot_configs, sizes.fault_sizes, regimes, rng
        )
    for n, configs in ((20, sizes.snake20_configs), (100, sizes.snake100_configs)):
        builders[f"snake{n}"] = lambda n=n, configs=configs: _random_family(
            f"snake{n}", snake(n), "xy", configs, sizes.fault_sizes, regimes, rng
        )
    builders["near_singular"] = lambda: _near_singular_family(
        arms, sizes.near_singular_configs, sizes.fault_sizes, regimes, rng
    )
    chosen = list(builders) if families is None else list(families)
    unknown = [f for f in chosen if f not in builders]
    if unknown:
        raise InputError(f"unknown problem families {unknown}; families: {', '.join(builders)}")
    problems = []
    for name in chosen:
        problems.extend(builders[name]())
    return problems

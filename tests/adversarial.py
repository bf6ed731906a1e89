"""Adversarial generators for the trust campaign (docs/testing.md, "The adversarial campaign").

Each family aims at one way a certificate could accept a wrong answer, or a
solver could fail on a feasible problem, that tests/cases.py's families do not
reach. Every case is a :class:`tests.cases.Case` (a whole-arm problem as a
caller gives it to :func:`ftqp.solve`, with its own box computed from the
definitions in docs/qp.md), so tests/campaign.py judges it against
tests/reference.py as it judges the other cases.

Families:

- ``very_ill``: ``J_H = U diag(s) V^T``, cond(J_H) log-uniform in 1e8..1e12;
- ``scaled``: ``J``, ``qd`` and the limits each scaled by its own factor,
  log-uniform in 1e-8..1e8, so that ``||b||``, the box and ``J`` have
  unrelated sizes (the box need not contain the closed form's scale);
- ``units``: rows and columns of ``J`` scaled by factors in 1e-4..1e4 (metres
  and millimetres, radians and prismatic joints mixed), cond up to 1e8;
- ``weak``: bounds exactly at the unconstrained optimum's entries (a joint
  at its bound with a zero multiplier), some of them with ``lb == ub`` there;
- ``fixed``: some healthy joints with ``qd_min == qd_max`` (a zero-width
  box, ``lb == ub``), some of them at ``u = 0`` (``qd_min = qd_max = qd``);
- ``one_healthy``: every joint locked but one;
- ``snake``: planar snakes of 50..200 joints (xy or xy + orientation rows),
  one to three locked, ``dqd_max`` active.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .campaign import BOUND_RTOL, JUMP_RTOL, NORM_RTOL
from .cases import Case, _interleave, _log_uniform, _pinv_solve, _with_condition

FAMILIES = ("very_ill", "scaled", "units", "weak", "fixed", "one_healthy", "snake")
VERY_ILL_COND = (8.0, 12.0)
"""log10 of cond(J_H) of the ``very_ill`` family."""
SCALES = (-8.0, 8.0)
"""log10 of the independent factors of ``J``, ``qd`` and the limits in the ``scaled`` family."""
SNAKE_JOINTS = (50, 200)


def _locked_part(rng, J_H: np.ndarray, k: int) -> tuple[np.ndarray, tuple[int, ...]]:
    m = J_H.shape[0]
    J_L = rng.standard_normal((m, k)) * float(np.linalg.norm(J_H, 2) / np.sqrt(m))
    return _interleave(rng, J_H, J_L)


def _box_around(rng, u_cf: np.ndarray, n: int, healthy: list[int], qd: np.ndarray) -> dict:
    """Velocity or dqd limits that cut the closed form on some joints (sizes of ``|u_cf|``)."""
    s = np.abs(u_cf) + 0.1 * float(np.max(np.abs(u_cf), initial=0.0)) + 1e-300
    wide = 10.0 * (float(np.max(s)) + float(np.max(np.abs(qd))))
    lo, hi = np.full(n, -wide), np.full(n, wide)
    lo[healthy] = -s * rng.uniform(0.05, 1.2, s.shape)
    hi[healthy] = s * rng.uniform(0.05, 1.2, s.shape)
    if rng.random() < 0.5:
        return {"qd_min": qd + lo, "qd_max": qd + hi}
    return {"dqd_max": np.maximum(-lo, hi)}


def _very_ill(rng, seed: int, cond_range: tuple[float, float] = VERY_ILL_COND) -> Case:
    m = int(rng.integers(2, 7))
    h = int(rng.integers(2, 8))
    J_H = _with_condition(rng, m, h, _log_uniform(rng, *cond_range)) * _log_uniform(rng, -1.0, 1.0)
    J, locked = _locked_part(rng, J_H, int(rng.integers(1, 3)))
    qd = rng.standard_normal(J.shape[1])
    healthy = [k for k in range(J.shape[1]) if k not in locked]
    u_cf = _pinv_solve(J_H, J[:, list(locked)] @ qd[list(locked)])
    return Case("very_ill", "velocity", seed, J, qd, locked, _box_around(rng, u_cf, J.shape[1], healthy, qd))


def _scaled(rng, seed: int) -> Case:
    m = int(rng.integers(2, 7))
    n = int(rng.integers(m + 1, 10))
    cj, cq, cl = (_log_uniform(rng, *SCALES) for _ in range(3))
    J = rng.standard_normal((m, n)) * cj
    qd = rng.standard_normal(n) * cq
    locked = tuple(sorted(int(k) for k in rng.choice(n, int(rng.integers(1, 3)), replace=False)))
    lim = {"dqd_max": cl * rng.uniform(0.05, 1.5, n)}
    if rng.random() < 0.5:
        lim["qd_max"] = qd + cl * rng.uniform(0.05, 1.5, n)
        lim["qd_min"] = qd - cl * rng.uniform(0.05, 1.5, n)
    return Case("scaled", "mixed", seed, J, qd, locked, lim, scale=cq)


def _units(rng, seed: int) -> Case:
    m = int(rng.integers(2, 7))
    n = int(rng.integers(m + 1, 10))
    rows = 10.0 ** rng.uniform(-4.0, 4.0, m)
    cols = 10.0 ** rng.uniform(-4.0, 4.0, n)
    for _ in range(20):
        J = rows[:, None] * rng.standard_normal((m, n)) * cols
        s = np.linalg.svd(J, compute_uv=False)
        if s[-1] > 1e-8 * s[0]:
            break
    qd = rng.standard_normal(n) / cols
    locked = tuple(sorted(int(k) for k in rng.choice(n, int(rng.integers(1, 3)), replace=False)))
    healthy = [k for k in range(n) if k not in locked]
    u_cf = _pinv_solve(J[:, healthy], J[:, list(locked)] @ qd[list(locked)])
    return Case("units", "velocity", seed, J, qd, locked, _box_around(rng, u_cf, n, healthy, qd))


def _weak(rng, seed: int) -> Case:
    """Bounds at the unconstrained optimum's entries: active with a zero multiplier (degenerate)."""
    m = int(rng.integers(2, 7))
    h = int(rng.integers(1, 8))
    J_H = rng.standard_normal((m, h))
    if rng.random() < 0.3 and h > 1:
        J_H[:, int(rng.integers(h))] = J_H[:, int(rng.integers(h))]
    J, locked = _locked_part(rng, J_H, int(rng.integers(1, 3)))
    n = J.shape[1]
    qd = rng.standard_normal(n)
    healthy = [k for k in range(n) if k not in locked]
    u_cf = _pinv_solve(J_H, J[:, list(locked)] @ qd[list(locked)])
    s = np.abs(u_cf) + 0.5
    lo, hi = u_cf - s * rng.uniform(0.1, 1.0, h), u_cf + s * rng.uniform(0.1, 1.0, h)
    pick = rng.random(h) < 0.6
    side = rng.random(h) < 0.5
    lo = np.where(pick & side, u_cf, lo)
    hi = np.where(pick & ~side, u_cf, hi)
    both = rng.random(h) < 0.15
    lo, hi = np.where(both, u_cf, lo), np.where(both, u_cf, hi)
    # Some cut the closed form by a little on another joint, so that the weak bound meets a strong one.
    if rng.random() < 0.5:
        k = int(rng.integers(h))
        lo[k], hi[k] = (lo[k], u_cf[k] - 0.1 * s[k]) if u_cf[k] - 0.1 * s[k] >= lo[k] else (lo[k], hi[k])
    wide = 10.0 * (float(np.max(np.abs(u_cf))) + 1.0)
    dqd_lo, dqd_hi = np.full(n, -wide), np.full(n, wide)
    dqd_lo[healthy], dqd_hi[healthy] = lo, hi
    # u bounds as velocity limits: qd_after = qd + u; the case's box rounds qd + lo - qd as ftqp does.
    return Case("weak", "velocity", seed, J, qd, locked, {"qd_min": qd + dqd_lo, "qd_max": qd + dqd_hi})


def _fixed(rng, seed: int) -> Case:
    m = int(rng.integers(2, 7))
    n = int(rng.integers(m + 1, 10))
    J = rng.standard_normal((m, n))
    qd = rng.standard_normal(n)
    locked = tuple(sorted(int(k) for k in rng.choice(n, int(rng.integers(1, 3)), replace=False)))
    healthy = [k for k in range(n) if k not in locked]
    u_cf = _pinv_solve(J[:, healthy], J[:, list(locked)] @ qd[list(locked)])
    lim = _box_around(rng, u_cf, n, healthy, qd)
    if "qd_min" not in lim:
        lim = {"qd_min": qd - lim["dqd_max"], "qd_max": qd + lim["dqd_max"]}
    frozen = [k for k in healthy if rng.random() < 0.4]
    for k in frozen:
        at = qd[k] if rng.random() < 0.5 else rng.uniform(lim["qd_min"][k], lim["qd_max"][k])
        lim["qd_min"][k] = lim["qd_max"][k] = at
    return Case("fixed", "velocity", seed, J, qd, locked, lim)


def _one_healthy(rng, seed: int) -> Case:
    m = int(rng.integers(1, 7))
    n = int(rng.integers(2, 9))
    J = rng.standard_normal((m, n))
    qd = rng.standard_normal(n)
    keep = int(rng.integers(n))
    locked = tuple(k for k in range(n) if k != keep)
    u_cf = _pinv_solve(J[:, [keep]], J[:, list(locked)] @ qd[list(locked)])
    return Case("one_healthy", "velocity", seed, J, qd, locked, _box_around(rng, u_cf, n, [keep], qd))


def _snake(rng, seed: int) -> Case:
    n = int(rng.integers(SNAKE_JOINTS[0], SNAKE_JOINTS[1] + 1))
    q = rng.uniform(-0.6, 0.6, n)
    J = _planar_jacobian(q, rng.uniform(0.5, 1.5, n) / n, orientation=bool(rng.random() < 0.5))
    qd = rng.standard_normal(n)
    locked = tuple(sorted(int(k) for k in rng.choice(n, int(rng.integers(1, 4)), replace=False)))
    healthy = [k for k in range(n) if k not in locked]
    u_cf = _pinv_solve(J[:, healthy], J[:, list(locked)] @ qd[list(locked)])
    d = np.full(n, 10.0)
    d[healthy] = (np.abs(u_cf) + 0.1 * np.max(np.abs(u_cf))) * rng.uniform(0.1, 1.2, len(healthy))
    return Case("snake", "jump", seed, J, qd, locked, {"dqd_max": d})


def _planar_jacobian(q: np.ndarray, lengths: np.ndarray, orientation: bool) -> np.ndarray:
    """Jacobian of a planar chain's tip (x, y[, theta]) by its definition: joint k moves the links after it."""
    angles = np.cumsum(q)
    x = np.cumsum((lengths * np.cos(angles))[::-1])[::-1]
    y = np.cumsum((lengths * np.sin(angles))[::-1])[::-1]
    J = np.vstack([-y, x])
    return np.vstack([J, np.ones(len(q))]) if orientation else J


_MAKERS = {
    "very_ill": _very_ill,
    "scaled": _scaled,
    "units": _units,
    "weak": _weak,
    "fixed": _fixed,
    "one_healthy": _one_healthy,
    "snake": _snake,
}


def make_case(seed: int, family: str | None = None, cond_range: tuple[float, float] | None = None) -> Case:
    """The adversarial case of ``seed`` (family drawn from the seed unless given); ``cond_range``, log10 of
    cond(J_H), replaces :data:`VERY_ILL_COND` for the ``very_ill`` family."""
    rng = np.random.default_rng([20261216, seed])
    family = family or str(rng.choice(FAMILIES))
    if cond_range is not None and family == "very_ill":
        return _very_ill(rng, seed, cond_range)
    return _MAKERS[family](rng, seed)


__all__ = ["FAMILIES", "make_case"]


# Verdicts --------------------------------------------------------------------

EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class Judgement:
    """How an answer ``u`` compares with the reference's, in the certificate's own tolerances (docs/qp.md §2)."""

    jump_excess: float
    """``(||A u - b|| - reference jump) / ||b||``."""
    jump_tol: float
    """``JUMP_RTOL`` plus the rounding of a jump, ``64 max(m, h) eps ||A||_F max|u|`` (both answers), per ``||b||``."""
    norm_excess: float
    """``(||u|| - reference norm) / reference norm`` (0 unless the jumps are within ``jump_tol``)."""
    norm_tol: float
    """``NORM_RTOL`` plus what the jump's rounding leaves undetermined (rounding / ``sigma_min``), per norm."""
    bound_violation: float

    @property
    def wrong_jump(self) -> bool:
        return self.jump_excess > self.jump_tol

    @property
    def wrong_norm(self) -> bool:
        return self.norm_excess > self.norm_tol

    @property
    def wrong(self) -> bool:
        return self.wrong_jump or self.wrong_norm or self.bound_violation > BOUND_RTOL


def _long_jump(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> float:
    """``||A x - b||`` evaluated in ``numpy.longdouble``."""
    r = A.astype(np.longdouble) @ x.astype(np.longdouble) - b.astype(np.longdouble)
    return float(np.sqrt(np.sum(r * r)))


def judge(A: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, u: np.ndarray, ref) -> Judgement:
    """Compare ``u`` (h,) with the reference optimum ``ref`` (tests/reference.py) of ``A``, ``b``, the box.

    The norms are compared only where the reference's jump is no larger than ``u``'s beyond the rounding
    of a residual evaluated in extended precision (a reference on a worse stage-1 point may well have a
    smaller norm; the reference's BVLS, and at cond 1e10 its brute force, can stop a little above the
    optimal jump).
    """
    m, h = A.shape
    b_norm = max(float(np.linalg.norm(b)), 1e-300)
    size = max(float(np.max(np.abs(u), initial=0.0)), float(np.max(np.abs(ref.u), initial=0.0)))
    rounding = 64 * max(m, h) * EPS * float(np.linalg.norm(A)) * size
    jump_tol = JUMP_RTOL + rounding / b_norm
    jump = float(np.linalg.norm(A @ u - b))
    # Which of two stage-1 points has the smaller jump, told by residuals in extended precision (x86's 80-bit
    # long double where numpy has it): their rounding, not the double one's, decides the tie.
    jumps = [_long_jump(A, b, x) for x in (u, ref.u)]
    eps_long = float(np.finfo(np.longdouble).eps)
    terms = max(float(np.linalg.norm(np.abs(A) @ np.abs(x) + np.abs(b))) for x in (u, ref.u))
    evaluation = max(m, h) * eps_long * terms
    jump_excess = (jump - ref.jump) / b_norm
    s = np.linalg.svd(A, compute_uv=False) if A.size else np.zeros(0)
    kept = s[s > max(m, h) * EPS * s[0]] if s.size else s
    sigma = float(kept[-1]) if kept.size else 1.0
    ref_norm = max(ref.norm, 1e-300)
    norm_tol = NORM_RTOL + rounding / sigma / ref_norm
    norm_excess = 0.0
    if jump_excess <= jump_tol and jumps[1] <= jumps[0] + evaluation:
        norm_excess = (float(np.linalg.norm(u)) - ref.norm) / ref_norm
    ends = np.abs(np.r_[lb, ub])
    box = max(size, float(np.max(ends[np.isfinite(ends)], initial=0.0)))
    viol = float(np.max(np.r_[lb - u, u - ub], initial=0.0)) / max(box, 1e-300)
    return Judgement(jump_excess, jump_tol, norm_excess, norm_tol, viol)

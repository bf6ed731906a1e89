"""Optimally fault-tolerant configurations: the largest worst-case relative manipulability.

The worst case over single faults, ``min_k rel_k(q)`` with ``rel_k = ||z_k||`` (the
rows of an orthonormal null-space basis ``Z`` of ``J``; ``rel_k^2 = 1 - P_kk`` with
``P = pinv(J) J``), is at most ``sqrt((n - m) / n)`` because ``trace(P) = m``, i.e.
``sum_k ||z_k||^2 = n - m`` (Roberts & Maciejewski); configurations that reach it are
*optimally fault tolerant*. Spatial arms generally do not reach it within their joint
limits (Roberts, Yu & Maciejewski, T-RO 2008), so the bound is reported beside the
best configuration found.

The search (docs/atlas.md):

1. a scrambled Sobol' sample of the joint box, evaluated in vectorised chunks;
2. from the ``starts`` best samples at once, a projected gradient ascent (Adam
   steps) of a soft minimum of ``rel_k^2`` (smooth, unlike ``rel_k`` at 0), its
   gradients by central differences over the whole batch in one Jacobian call;
3. from the ``refine`` best distinct ascents, SLSQP on the epigraph form (maximise
   ``t`` subject to ``rel_k(q)^2 >= t``, ``q`` within the joint limits);
4. a first-order check of the result: the smallest convex combination of the
   gradients of the active ``rel_k^2``, projected on the directions the joint
   limits leave free (zero at a local maximum of the max-min problem).

An optional floor on the manipulability ``sqrt(det(J J^T))`` keeps the search away
from singularities, where relative manipulability is a ratio of two vanishing
determinants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, nnls

from .._validation import check_arm, count, joint_indices, number
from ..arms import joint_box
from ..errors import InputError
from .kernels import null_space_qr
from .sampling import Sampler, sample

CHUNK = 1 << 14
STEP = 1e-6
"""Central-difference step (rad or m) of the gradients of ``rel_k^2``."""
ACTIVE = 1e-6
"""Faults whose ``rel_k`` is within this of the worst case count as active."""


@dataclass(frozen=True)
class OptimumResult:
    """The most fault-tolerant configuration found.

    Attributes
    ----------
    q : numpy.ndarray, shape (n,)
        The configuration (rad or m), within the joint limits.
    worst : float
        ``min_k`` relative manipulability over the considered single faults at ``q``.
    per_fault : numpy.ndarray, shape (n,)
        Relative manipulability of each single fault at ``q`` (joint k 0-based), all joints.
    bound : float
        ``sqrt((n - m) / n)``, or ``min(1, sqrt((n - m) / len(faults)))`` for a subset of faults.
    sampled : float
        The best worst case among the samples, before refinement.
    samples : int
    faults : tuple of int
        The joints (0-based) whose faults the worst case is taken over.
    active : tuple of int
        The faults within :data:`ACTIVE` of the worst case at ``q``.
    manipulability : float
        ``sqrt(det(J J^T))`` at ``q`` (task units).
    stationarity : float
        The KKT residual: ``min ||sum_k lambda_k grad rel_k^2||`` over convex weights of the
        active faults (with the joint-limit and manipulability-floor multipliers), over
        ``max_k ||grad rel_k^2||``; zero at a local maximum.
    """

    q: np.ndarray
    worst: float
    per_fault: np.ndarray
    bound: float
    sampled: float
    samples: int
    faults: tuple[int, ...]
    active: tuple[int, ...]
    manipulability: float
    stationarity: float


class _Problem:
    """``rel_k(q)^2`` of the considered faults (and the manipulability margin), with gradients.

    The functions of a configuration are the columns ``rel_k^2`` of the faults, then,
    with a manipulability floor ``mu > 0``, the margin ``h = sqrt(det(J J^T)) / mu - 1``
    (feasible where ``h >= 0``).
    """

    def __init__(self, arm, rows, frame, faults, floor: float):
        self.arm, self.rows, self.frame = arm, rows, frame
        self.faults = np.asarray(faults, dtype=int)
        self.floor = float(floor)
        self.lo, self.hi = joint_box(arm)

    def per_fault(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``rel_k^2`` of every joint (C, n), 0 where ``J`` is singular, and ``sqrt(det(J J^T))`` (C,)."""
        J = self.arm.jacobian(np.atleast_2d(q), frame=self.frame, rows=self.rows)
        diag, Z = null_space_qr(J)
        manip = np.prod(np.abs(diag), axis=1)
        out = np.einsum("cnd,cnd->cn", Z, Z)
        out[~(manip > 0)] = 0.0
        return out, manip

    def functions(self, q: np.ndarray) -> np.ndarray:
        r, manip = self.per_fault(q)
        r = r[:, self.faults]
        return np.column_stack([r, manip / self.floor - 1.0]) if self.floor > 0 else r

    def value(self, q: np.ndarray) -> np.ndarray:
        """The worst ``rel_k^2`` (C,); below -1 where the manipulability is under the floor."""
        f = self.functions(q)
        F = self.faults.size
        if self.floor <= 0:
            return f.min(axis=1)
        return np.where(f[:, F] >= 0.0, f[:, :F].min(axis=1), -1.0 + np.minimum(f[:, F], 0.0))

    def gradients(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The functions (C, K) and their gradients (C, n, K), by central differences in one batch."""
        C, n = q.shape
        E = STEP * np.eye(n)
        f = self.functions(np.concatenate([q, (q[:, None, :] + E).reshape(-1, n),
                                           (q[:, None, :] - E).reshape(-1, n)]))
        plus, minus = f[C:C + C * n].reshape(C, n, -1), f[C + C * n:].reshape(C, n, -1)
        return f[:C], (plus - minus) / (2 * STEP)


def _sampled(problem: _Problem, arm, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Worst ``rel_k^2`` of every Sobol' sample (see :meth:`_Problem.value`), and the samples."""
    qs, worst = [], []
    for start in range(0, samples, CHUNK):
        q = sample(Sampler.SOBOL, arm, samples, seed, start, min(start + CHUNK, samples))
        qs.append(q)
        worst.append(problem.value(q))
    return np.concatenate(worst), np.concatenate(qs)


def _ascend(problem: _Problem, q: np.ndarray, iterations: int, rate: float = 0.02) -> np.ndarray:
    """Projected Adam ascent of the soft minimum of ``rel_k^2`` from every row of ``q`` at once.

    Below the manipulability floor, the margin's gradient is added with a large weight.
    """
    F = problem.faults.size
    m1, m2 = np.zeros_like(q), np.zeros_like(q)
    for it in range(1, iterations + 1):
        f, g = problem.gradients(q)
        r = f[:, :F]
        # The soft minimum sharpens as the ascent goes (beta on rel^2, which lies in [0, 1]).
        beta = 50.0 + 3.0 * it
        w = np.exp(-beta * (r - r.min(axis=1, keepdims=True)))
        grad = np.einsum("cf,cjf->cj", w / w.sum(axis=1, keepdims=True), g[:, :, :F])
        if problem.floor > 0:
            grad += 10.0 * (f[:, F] < 0.0)[:, None] * g[:, :, F]
        m1 = 0.9 * m1 + 0.1 * grad
        m2 = 0.999 * m2 + 0.001 * grad**2
        step = rate * 0.995**it * (m1 / (1 - 0.9**it)) / (np.sqrt(m2 / (1 - 0.999**it)) + 1e-12)
        q = np.clip(q + step, problem.lo, problem.hi)
    return q


def _polish(problem: _Problem, q0: np.ndarray) -> np.ndarray:
    """SLSQP on the epigraph form: maximise ``t`` with ``rel_k(q)^2 >= t`` (and ``h(q) >= 0``) inside the limits."""
    n, F = q0.size, problem.faults.size
    lift = np.zeros(problem.functions(q0).shape[1])
    lift[:F] = 1.0  # t enters the fault rows only

    def constraints(x):
        return problem.functions(x[:n])[0] - lift * x[n]

    def jacobian(x):
        _, g = problem.gradients(x[None, :n])
        return np.hstack([g[0].T, -lift[:, None]])

    start = problem.value(q0)[0]
    x0 = np.append(q0, max(start, 0.0))
    res = minimize(lambda x: -x[n], x0, jac=lambda x: -np.eye(n + 1)[n], method="SLSQP",
                   bounds=[*zip(problem.lo, problem.hi, strict=True), (0.0, 1.0)],
                   constraints=[{"type": "ineq", "fun": constraints, "jac": jacobian}],
                   options={"maxiter": 500, "ftol": 1e-15})
    q = np.clip(res.x[:n], problem.lo, problem.hi)
    return q if problem.value(q)[0] >= start else q0


def _stationarity(problem: _Problem, q: np.ndarray, active: np.ndarray) -> float:
    """The first-order (KKT) residual of the max-min problem at ``q``, relative to the gradients.

    At a local maximum some convex combination ``c = sum_k lambda_k grad rel_k^2`` of the
    active faults' gradients, plus ``nu grad h`` (``nu >= 0``) if the manipulability floor
    is active, vanishes on the joints inside their limits and points out of the box on
    the others (``c_j <= 0`` at a lower limit, ``>= 0`` at an upper one): non-negative
    least squares over the multipliers.
    """
    f, g = problem.gradients(q[None])
    F = problem.faults.size
    grads = g[0][:, active]  # (n, active)
    extra = g[0][:, F:F + 1] if problem.floor > 0 and f[0, F] <= ACTIVE else np.zeros((q.size, 0))
    span = problem.hi - problem.lo
    side = np.where(q <= problem.lo + 1e-9 * span, 1.0, np.where(q >= problem.hi - 1e-9 * span, -1.0, 0.0))
    limits = np.flatnonzero(side)
    S = np.zeros((q.size, limits.size))
    S[limits, np.arange(limits.size)] = side[limits]  # c_j + side_j mu_j = 0, mu_j >= 0
    weight = 1e3  # the row sum(lambda) = 1, weighted to hold closely
    A = np.vstack([np.hstack([grads, extra, S]),
                   np.concatenate([weight * np.ones(grads.shape[1]), np.zeros(extra.shape[1] + limits.size)])])
    rhs = np.zeros(A.shape[0])
    rhs[-1] = weight
    x, _ = nnls(A, rhs)
    residual = np.linalg.norm(A[:-1] @ x)
    return float(residual / max(np.linalg.norm(grads, axis=0).max(), np.finfo(float).tiny))


def optimal_configuration(arm, rows="full", frame: str = "base", samples: int = 200_000, refine: int = 12,
                          seed: int = 0, starts: int = 500, iterations: int = 300, faults=None,
                          min_manipulability: float = 0.0) -> OptimumResult:
    """Search the joint box of ``arm`` for the configuration of largest worst-case relative manipulability.

    Parameters
    ----------
    arm :
        An arm of the :class:`ftqp.arms.Arm` interface.
    rows, frame :
        The task (as ``arm.jacobian``).
    samples : int
        Size of the Sobol' sample.
    refine : int
        Number of the best distinct ascents refined by SLSQP.
    seed : int
        Seed of the Sobol' scrambling.
    starts : int
        Number of the best samples ascended at once (step 2 of the module's search).
    iterations : int
        Ascent steps.
    faults : sequence of int, optional
        Joints (0-based) whose single faults count; all by default.
    min_manipulability : float
        Only configurations with ``sqrt(det(J J^T))`` at least this count (task units).
        Relative manipulability is a ratio of two determinants that both vanish at a
        singularity, and some arms reach their largest worst case only in that limit
        (docs/atlas.md); a floor keeps the answer away from it.
    """
    check_arm(arm)
    samples, refine = count(samples, "samples", 1), count(refine, "refine", 0)
    starts, iterations = count(starts, "starts", 1), count(iterations, "iterations", 0)
    seed = count(seed, "seed", 0)
    n = arm.n
    faults = tuple(range(n)) if faults is None else joint_indices(faults, n, allow_all=True)
    if not faults:
        raise InputError(f"faults must be joints 0..{n - 1}, got none")
    min_manipulability = number(min_manipulability, "min_manipulability", minimum=0)
    problem = _Problem(arm, rows, frame, faults, min_manipulability)
    worst, Q = _sampled(problem, arm, int(samples), seed)
    best = np.argsort(worst)[::-1][:max(int(starts), int(refine), 1)]
    q = _ascend(problem, Q[best], int(iterations))
    ascended = problem.value(q)
    picked: list[int] = []
    for i in np.argsort(ascended)[::-1]:  # distinct values: ascents that met at one optimum are polished once
        if all(abs(ascended[i] - ascended[j]) > 1e-9 for j in picked):
            picked.append(int(i))
        if len(picked) >= refine:
            break
    # The best sample stays a candidate: refinement never reports less than the sampling found.
    candidates = [_polish(problem, q[i]) for i in picked] + [Q[best[0]]]
    q_best = max(candidates, key=lambda x: problem.value(x)[0])
    squares, manip = problem.per_fault(q_best)
    per_fault = np.sqrt(squares[0])
    value = float(per_fault[list(faults)].min())
    active = np.flatnonzero(per_fault[list(faults)] <= value + ACTIVE)
    m = arm.jacobian(q_best, frame=frame, rows=rows).shape[0]
    bound = np.sqrt((n - m) / n) if len(faults) == n else min(1.0, np.sqrt((n - m) / len(faults)))
    return OptimumResult(q=q_best, worst=value, per_fault=per_fault, bound=float(bound),
                         sampled=float(np.sqrt(max(worst[best[0]], 0.0))), samples=int(samples), faults=faults,
                         active=tuple(int(faults[k]) for k in active), manipulability=float(manip[0]),
                         stationarity=_stationarity(problem, q_best, active))


__all__ = ["OptimumResult", "optimal_configuration"]

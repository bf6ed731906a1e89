"""One call of :func:`ftqp.qp.solve.solve_problem`: its normalised problem, its backend calls, its records.

:class:`Run` holds the problem in the units of :mod:`.scaling` and calls the
backend; :func:`make_result`, :func:`stage1_record` and :func:`stage2_record`
turn normalised answers back into physical units (exactly: powers of two) and
into the :class:`~ftqp.qp.result.QPResult` and
:class:`~ftqp.qp.result.StageResult` the caller reads, whose arrays are formed
when first read.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..backends.base import Backend, iterations_of, status_of
from ..closed_form import safe_norm
from ..errors import SolverError
from . import activeset
from .multipliers import _amax, _amin
from .problem import QPProblem
from .result import Attempt, QPResult, StageResult, Status
from .scaling import Scaling

_ACTIVE_NAMES = {-1: "lower", 0: None, 1: "upper"}

SETTLED = "settled by the certificate of stage 1's point (no solver call)"
"""Stage 2's status when stage 1's certified point is already the lexicographic optimum."""

HIERARCHICAL = "solved with stage 1 in one hierarchical call, then certified (no solver call of its own)"
"""Stage 2's status when the backend solved both stages in one call (:meth:`DAQPBackend.solve_lexicographic`)."""

FAR_BOUND = 1e9
"""Bounds beyond ``FAR_BOUND`` times the problem's velocity scale on the side away from 0 reach backends as infinite.

Some solvers fail on very wide finite bounds; the certificate enforces every bound as given.
"""


@dataclass
class Run:
    """One call of :func:`solve_problem`: the problem, normalised, and what the call asked for."""

    prob: QPProblem
    scaling: Scaling
    J: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    backend: Backend
    u0: np.ndarray | None
    polish: bool
    strict: bool
    verbose: bool
    time_limit: float | None
    t1: float

    def backend_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lb, ub = self.lb, self.ub
        if lb.size and _amin(lb) < -FAR_BOUND:
            lb = np.where(lb < -FAR_BOUND, -np.inf, lb)
        if ub.size and _amax(ub) > FAR_BOUND:
            ub = np.where(ub > FAR_BOUND, np.inf, ub)
        return lb, ub

    def call(self, problem, initvals, stage: str, attempts: list[Attempt]):
        """The backend's answer to a normalised ``problem``, or None (recorded in ``attempts``) when it failed."""
        t = time.perf_counter()
        out = self.backend.solve(problem, initvals=initvals, verbose=self.verbose, time_limit=self.time_limit)
        elapsed = time.perf_counter() - t
        status = status_of(out)
        if out.found and out.x is not None and np.shape(out.x) != problem.q.shape:
            status = f"an answer of shape {np.shape(out.x)} for {problem.q.shape[0]} variables"
        elif out.found and out.x is not None and not np.isfinite(out.x).all():
            status = f"a non-finite answer ({status})"
        elif out.found and out.x is not None:
            return out, elapsed
        attempts.append(Attempt(self.backend.name, f"failed on {stage}: {status}"))
        if self.strict:
            raise SolverError(
                f"{self.backend.name} failed on {stage}: {status}",
                problem=problem, solver=self.backend.name, status=status, solution=out,
            )
        return None, elapsed

    # Physical units from normalised ones (exact: powers of two).
    def u(self, u_n: np.ndarray) -> np.ndarray:
        return u_n * self.scaling.velocity

    def w(self, w_n: np.ndarray) -> np.ndarray:
        return w_n * (self.scaling.jacobian * self.scaling.velocity)


def make_result(run: Run, u_H, act, status: Status, stages, attempts, answered_by: str, fast: bool = False):
    prob = run.prob
    # Every path hands over a point inside the box (clipped in normalised units, and the scalings are exact).
    healthy, locked = prob.index
    u = np.zeros(prob.n)
    u[healthy] = u_H
    qd_after = prob.qd + u
    qd_after[locked] = 0.0
    jump = prob.J_H.dot(u_H) - prob.b
    active: list = [None] * prob.n
    for k, a in zip(prob.healthy, act.tolist(), strict=True):
        active[k] = _ACTIVE_NAMES[a]
    return QPResult(
        u=u,
        qd_after=qd_after,
        jump=jump,
        jump_norm=safe_norm(jump),
        active=active,
        solver=run.backend.name,
        status=status,
        fast_path=fast,
        method=prob.method,
        build_time=prob.build_time,
        solve_time=time.perf_counter() - run.t1,
        stages=tuple(stages),
        problem=prob,
        attempts=tuple(attempts),
        answered_by=answered_by,
    )


def _stage1_arrays(run: Run, out, point: activeset.Certified | None, u_n) -> tuple:
    """``(x_solver, x, y, z_box)`` of stage 1 (or the weighted QP) in physical units."""
    h = run.J.shape[1]
    u = run.u(u_n if point is None else point.u)
    x = np.concatenate([u, run.prob.J_H.dot(u) - run.prob.b])
    x_solver = None
    if out is not None:
        x_solver = np.concatenate([run.u(out.x[:h]), run.w(out.x[h:])])
    z_box = None
    if point is not None:
        factor = run.scaling.jacobian * run.scaling.jacobian * run.scaling.velocity
        with np.errstate(over="ignore", invalid="ignore"):  # beyond the float range for a Jacobian of 1e155
            z_box = point.z1 * factor
    return x_solver, x, x[h:] if point is not None else None, z_box


def stage1_record(run: Run, name: str, out, elapsed, point: activeset.Certified | None, u_n) -> StageResult:
    """Stage 1 (or the weighted QP): the backend's answer and ftqp's point (arrays formed when first read)."""
    prob = run.prob
    return StageResult(
        name=name,
        _problem=lambda: prob.stage1,
        found=out is not None,
        status=status_of(out) if out is not None else "not called",
        iterations=iterations_of(out) if out is not None else None,
        solve_time=elapsed,
        _arrays=partial(_stage1_arrays, run, out, point, u_n),
        polished=point is not None,
        steps=0 if point is None else point.steps,
        dual_violation=0.0 if point is None else point.dual_violation,
        solver_called=out is not None,
    )


def _stage2_arrays(run: Run, out, point: activeset.Certified | None, u_n) -> tuple:
    """``(x_solver, x, y, z_box)`` of stage 2 in physical units."""
    s = run.scaling
    certified = point is not None and point.lexicographic
    return (
        run.u(out.x) if out is not None else None,
        run.u(u_n if point is None else point.u),
        point.nu * (s.velocity / s.jacobian) if certified else None,
        point.z2 * s.velocity if certified else None,
    )


def stage2_record(run: Run, out, elapsed, point: activeset.Certified | None, u_n,
                   settled: str = SETTLED) -> StageResult:
    """Stage 2; ``out is None`` when no solver call of its own was needed (arrays formed when first read)."""
    arrays = partial(_stage2_arrays, run, out, point, u_n)
    return StageResult(
        name="stage2",
        _problem=lambda: run.prob.stage2(arrays()[1]),
        found=True,
        status=status_of(out) if out is not None else settled,
        iterations=iterations_of(out) if out is not None else 0,
        solve_time=elapsed,
        _arrays=arrays,
        polished=point is not None and point.lexicographic,
        steps=0 if point is None else point.steps,
        dual_violation=0.0 if point is None else point.dual_violation,
        solver_called=out is not None,
    )

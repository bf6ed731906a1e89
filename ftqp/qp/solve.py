"""Solving the limit-aware QP: the fast path, the backend, the certificate and the fallback (docs/qp.md).

:func:`solve` is ``solve_problem(build(...))``. :func:`solve_problem` takes one
of three named paths: :func:`_fast_path` (the closed form inside the box),
:func:`_lexicographic` and :func:`_weighted`. Each normalises the problem by
powers of two (:mod:`.scaling`), asks the backend, and certifies the answer by
ftqp's active-set method (:mod:`.activeset`), which polishes it from the
backend's active set; when the backend fails or its answer cannot be
certified, ftqp's active-set method answers from a cold start (unless
``strict=True``). Every try is recorded on the result (``attempts``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._validation import brief
from ..backends import registry
from ..backends.base import Backend, status_of
from ..errors import InputError, ShapeError
from ..limits import Limits
from . import activeset, kkt
from .linalg import Face
from .problem import QPProblem, build, stage1_problem, stage2_problem
from .records import HIERARCHICAL, SETTLED, Run, make_result, stage1_record, stage2_record
from .result import Attempt, QPResult, Status
from .scaling import Scaling


def _inside(u: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> bool:
    """Whether ``lb <= u <= ub`` holds everywhere (False where ``u`` is NaN)."""
    # On Python booleans: a numpy reduction costs more than the comparisons at these sizes.
    return False not in ((u >= lb) & (u <= ub)).tolist()


def _finite(x: np.ndarray) -> bool:
    """Whether every entry of ``x`` is finite (a sum of squares beyond 1e308 counts as not: then no answer)."""
    return math.isfinite(float(x.dot(x)))

def _check_time_limit(time_limit) -> float | None:
    if time_limit is None:
        return None
    try:
        seconds = float(time_limit)
    except (TypeError, ValueError):
        raise InputError(f"time_limit must be a number of seconds, got {time_limit!r}") from None
    if not seconds > 0.0 or seconds == float("inf"):
        raise InputError(f"time_limit must be positive and finite (s), got {time_limit!r}")
    return seconds


def _fast_path(run: Run) -> QPResult | None:
    """The closed form ``pinv(J_H) b`` (Eq. 56), when it lies within the bounds: the exact lexicographic optimum."""
    u_n = Face(run.J, 0.0).solve(run.b)
    if _inside(u_n, run.lb, run.ub):
        u = run.u(u_n)
        return make_result(run, u, run.prob.active(u), Status.OPTIMAL, (), (), "closed form", fast=True)
    return None


def _fallback(run: Run, attempts: list[Attempt], stages: list, lam: float = 0.0) -> QPResult:
    """ftqp's active-set method from the clipped closed form: the last resort, which certifies or says it cannot."""
    x0, act0 = activeset.cold_start(run.J, run.b, run.lb, run.ub, lam)
    point = activeset.solve(run.J, run.b, run.lb, run.ub, act0, x0, lam=lam, norms=run.scaling.norms)
    if point is None:
        attempts.append(Attempt("ftqp", f"not certified after {activeset.max_steps(run.J.shape[1])} steps"))
        return make_result(run, run.u(x0), act0, Status.UNCERTIFIED, stages, attempts, "ftqp")
    attempts.append(Attempt("ftqp", "certified"))
    name = "weighted" if lam else "stage1"
    stages = [stage1_record(run, name, None, 0.0, point, point.u)]
    if not lam:
        stages.append(stage2_record(run, None, 0.0, point, point.u))
    return make_result(run, run.u(point.u), point.active, Status.OPTIMAL, stages, attempts, "ftqp")


def _polish(run: Run, x_n, z_box, lam: float = 0.0) -> activeset.Certified | None:
    """ftqp's active-set steps from a backend's answer (few under ``strict``, else as many as it takes)."""
    # Under strict, the few steps allowed need the best guess; otherwise the method gets there from any guess.
    act = activeset.guess_active(x_n, run.lb, run.ub, z_box if run.strict else None)
    steps = activeset.POLISH_STEPS if run.strict else None
    return activeset.solve(run.J, run.b, run.lb, run.ub, act, x_n, lam=lam, steps=steps, norms=run.scaling.norms)


def _raw_verdict(run: Run, u_n) -> Status:
    """The status of an unpolished answer: optimal only if the certificate holds for it as it is."""
    verdict = kkt.certify_unchecked(run.J, run.b, run.lb, run.ub, u_n)
    return Status.OPTIMAL if verdict.certified else Status.UNCERTIFIED


def _hierarchical(run: Run, attempts: list[Attempt]) -> QPResult | None:
    """Both stages in one backend call, polished and certified; None when the call failed or did not certify."""
    lb, ub = run.backend_bounds()
    t = time.perf_counter()
    out = run.backend.solve_lexicographic(run.J, run.b, lb, ub, verbose=run.verbose, time_limit=run.time_limit)
    elapsed = time.perf_counter() - t
    if not out.found or out.x is None or not _finite(out.x):
        attempts.append(Attempt(run.backend.name, f"failed on both stages in one call: {status_of(out)}"))
        return None
    x = out.x[: run.J.shape[1]]
    point = _polish(run, x, None)
    if point is None:
        attempts.append(Attempt(run.backend.name, "not certified (both stages in one call)"))
        return None
    attempts.append(Attempt(run.backend.name, "certified"))
    stages = (stage1_record(run, "stage1", out, elapsed, point, x),
              stage2_record(run, None, 0.0, point, x, HIERARCHICAL))
    return make_result(run, run.u(point.u), point.active, Status.OPTIMAL, stages, attempts, run.backend.name)


def _lexicographic(run: Run) -> QPResult:
    """Stage 1 on the backend; its answer polished and certified for both stages, or stage 2 on the backend too.

    A backend that solves both stages in one call (``solve_lexicographic``) is asked that first, when polishing.
    """
    h = run.J.shape[1]
    attempts: list[Attempt] = []
    if run.polish and getattr(run.backend, "solve_lexicographic", None) is not None:
        result = _hierarchical(run, attempts)
        if result is not None:
            return result
    lb, ub = run.backend_bounds()
    init1 = None if run.u0 is None else np.concatenate([run.u0, run.J.dot(run.u0) - run.b])
    out1, el1 = run.call(stage1_problem(run.J, run.b, lb, ub), init1, "stage 1", attempts)
    if out1 is not None:
        x1 = out1.x[:h]
        point = _polish(run, x1, out1.z_box) if run.polish else None
        if point is not None:
            attempts.append(Attempt(run.backend.name, "certified"))
            stages = (stage1_record(run, "stage1", out1, el1, point, x1), stage2_record(run, None, 0.0, point, x1))
            return make_result(run, run.u(point.u), point.active, Status.OPTIMAL, stages, attempts, run.backend.name)
        result = _two_stages(run, out1, el1, attempts)
        if result is not None:
            return result
    return _fallback(run, attempts, [])


def _two_stages(run: Run, out1, el1, attempts: list[Attempt]) -> QPResult | None:
    """Stage 2 on the backend too (``polish=False``, or a polished stage 1 that ``strict`` could not certify)."""
    h = run.J.shape[1]
    u1 = np.minimum(np.maximum(out1.x[:h], run.lb), run.ub)
    init2 = u1 if run.backend.warm_start else None
    lb, ub = run.backend_bounds()
    out2, el2 = run.call(stage2_problem(run.J, lb, ub, u1), init2, "stage 2", attempts)
    if out2 is None:
        return None
    u2 = np.minimum(np.maximum(out2.x, run.lb), run.ub)
    point = _polish(run, u2, out2.z_box) if run.polish else None
    status = Status.OPTIMAL if point is not None else _raw_verdict(run, u2)
    if status is Status.UNCERTIFIED and not run.strict:
        attempts.append(Attempt(run.backend.name, "not certified"))
        return None
    attempts.append(Attempt(run.backend.name, "certified" if status is Status.OPTIMAL else "not certified"))
    u_n = u2 if point is None else point.u
    act = point.active if point is not None else activeset.guess_active(u2, run.lb, run.ub)
    stages = (stage1_record(run, "stage1", out1, el1, None, u1), stage2_record(run, out2, el2, point, u2))
    return make_result(run, run.u(u_n), act, status, stages, attempts, run.backend.name)


def _weighted(run: Run) -> QPResult:
    """The weighted QP on the backend, polished and certified; the fallback when it fails."""
    h = run.J.shape[1]
    attempts: list[Attempt] = []
    lam = run.prob.lam / run.scaling.jacobian / run.scaling.jacobian
    lb, ub = run.backend_bounds()
    init = None if run.u0 is None else np.concatenate([run.u0, run.J.dot(run.u0) - run.b])
    out, el = run.call(stage1_problem(run.J, run.b, lb, ub, lam), init, "the weighted QP", attempts)
    if out is not None:
        x = np.minimum(np.maximum(out.x[:h], run.lb), run.ub)
        point = _polish(run, x, out.z_box, lam) if run.polish else None
        if point is not None:
            attempts.append(Attempt(run.backend.name, "certified"))
            stages = (stage1_record(run, "weighted", out, el, point, x),)
            return make_result(run, run.u(point.u), point.active, Status.OPTIMAL, stages, attempts, run.backend.name)
        attempts.append(Attempt(run.backend.name, "not certified"))
        if run.strict:
            stages = (stage1_record(run, "weighted", out, el, None, x),)
            act = activeset.guess_active(x, run.lb, run.ub)
            return make_result(run, run.u(x), act, Status.UNCERTIFIED, stages, attempts, run.backend.name)
    return _fallback(run, attempts, [], lam)


def solve(
    J,
    qd,
    locked,
    limits: Limits | None = None,
    *,
    solver: str | Backend = "daqp",
    method: str = "lexicographic",
    lam: float | None = None,
    fast_path: bool = True,
    polish: bool = True,
    strict: bool = False,
    verbose: bool = False,
    initvals=None,
    time_limit: float | None = None,
) -> QPResult:
    """Map a locked-joint fault to healthy-joint velocities within the joint limits.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Jacobian at the fault instant.
    qd : array_like, shape (n,)
        Joint velocities just before the fault (rad/s).
    locked : sequence of int
        0-based indices of the joints that lock.
    limits : ftqp.Limits, optional
        Joint limits of the whole arm (none: unbounded, the closed form).
    solver : str or Backend
        A name of :func:`ftqp.solvers` (or any backend name of the registry).
    method : {"lexicographic", "weighted"}
        Exact two-stage QP (default) or one QP with ``lam/2 ||u||^2`` added.
    lam : float, optional
        Weight of the weighted method (default ``ftqp.qp.DEFAULT_LAM``).
    fast_path : bool
        Lexicographic only: if the closed form ``pinv(J_H) b`` (Eq. 56) lies
        within the bounds it is the exact optimum; return it without a QP.
        ``False`` always asks the backend.
    polish : bool
        Polish the backend's answer: ftqp's active-set method, started from the
        backend's active set, solves and certifies it exactly. ``False`` takes
        the backend's answers of both stages as they are; they are labelled
        optimal only if they pass the certificate.
    strict : bool
        Take the backend as it is, for benchmarking it: no fallback. A backend
        failure raises :class:`~ftqp.errors.SolverError`, polishing takes at
        most ``activeset.POLISH_STEPS`` steps, and an answer that cannot be
        certified comes back with ``Status.UNCERTIFIED``. By default a failure
        or an uncertified answer falls back to ftqp's own active-set method,
        so that every feasible problem gets a certified answer.
    verbose : bool
        Let the solver print.
    initvals : array_like, shape (n,), optional
        Warm start, a previous correction ``u`` (for example the last answer of a
        simulation); used by solvers that support it.
    time_limit : float, optional
        Seconds that each solver call may take, for the solvers that support a
        time limit (docs/qp.md lists them); None: no limit.

    Returns
    -------
    QPResult
        ``status`` is ``Status.OPTIMAL`` only for a certified answer
        (docs/qp.md, "What certified means"); ``attempts`` and ``answered_by``
        say how it was found.

    Raises
    ------
    ftqp.errors.LimitsError, ftqp.errors.InfeasibleBoundsError
        Malformed limits, or limits that cannot all hold (joints named 1-based).
    ftqp.errors.UnknownNameError
        Unknown solver or method; the message lists the available ones.
    ftqp.errors.SolverError
        Only with ``strict=True``: the solver failed; carries the problem and its output.
    """
    backend = registry.get(solver)
    prob = build(J, qd, locked, limits, method=method, lam=lam)
    return solve_problem(
        prob, solver=backend, fast_path=fast_path, polish=polish, strict=strict, verbose=verbose,
        initvals=initvals, time_limit=time_limit,
    )


def solve_problem(
    prob: QPProblem,
    *,
    solver: str | Backend = "daqp",
    fast_path: bool = True,
    polish: bool = True,
    strict: bool = False,
    verbose: bool = False,
    initvals=None,
    time_limit: float | None = None,
) -> QPResult:
    """Solve a problem made by :func:`ftqp.build` (or loaded by :meth:`QPProblem.load`).

    Same options and result as :func:`solve`, whose second half this is.
    """
    if not isinstance(prob, QPProblem):
        raise InputError(f"prob must be a QPProblem (from ftqp.build or QPProblem.load), got {type(prob).__name__}")
    backend = registry.get(solver)
    t1 = time.perf_counter()
    time_limit = _check_time_limit(time_limit)
    scaling = Scaling.of(prob.J_H, prob.b, prob.lb, prob.ub)
    J, b, lb, ub = scaling.problem(prob.J_H, prob.b, prob.lb, prob.ub)
    run = Run(prob, scaling, J, b, lb, ub, backend, _warm_start(prob, initvals, backend, scaling), polish,
               strict, verbose, time_limit, t1)
    if prob.method == "weighted":
        return _weighted(run)
    if fast_path:
        result = _fast_path(run)
        if result is not None:
            return result
    return _lexicographic(run)


def _warm_start(prob: QPProblem, initvals, backend: Backend, scaling: Scaling) -> np.ndarray | None:
    """``initvals`` (length n, physical units) on the healthy joints, normalised; None if the backend takes none."""
    if initvals is None:
        return None
    # Checked for every backend, so that a bad warm start is an error wherever it is passed.
    try:
        u0 = np.asarray(initvals)
        usable = not np.iscomplexobj(u0) and u0.shape == (prob.n,) and np.isfinite(u0.astype(float)).all()
    except (TypeError, ValueError):  # ragged sequences, strings
        raise ShapeError(f"initvals must be a finite real vector of length {prob.n}, got {brief(initvals)}") from None
    if not usable:
        raise ShapeError(f"initvals must be a finite real vector of length {prob.n}, got shape {u0.shape}")
    if not backend.warm_start:
        return None
    return u0.astype(float)[list(prob.healthy)] / scaling.velocity


__all__ = ["SETTLED", "solve", "solve_problem"]

"""Adapters for the solvers that qpsolvers finds installed.

One adapter class, :class:`QPSolversBackend`, parameterised by the qpsolvers
solver name, with the settings of :data:`SETTINGS`. DAQP, the solver of the
hot path, also has :class:`~.daqp_backend.DAQPBackend`, which calls ``daqp.solve`` directly:
going through ``qpsolvers.solve_problem`` costs more per call than DAQP itself
needs for a small problem (docs/qp.md, section 5, gives the figures).

The formulation (:mod:`ftqp.qp`) leaves the residual variable ``w`` free with
infinite bounds; each adapter passes what its solver accepts.
"""

from __future__ import annotations

import importlib.metadata
import sys
import time
from typing import Any

import numpy as np

from .base import Backend, make_solution, quiet_warnings, silenced, status_of
from .rows import reduce_equalities, relax_far_bounds, within_bounds

SETTINGS: dict[str, dict[str, Any]] = {
    # Dual active-set: exact on its active set. Its default primal_tol (1e-6) lets
    # bounds be violated by 1e-6, above the 1e-8 the tests require; eps_prox < 0
    # (the default) regularises the singular Hessian of stage 1 automatically.
    "daqp": {"primal_tol": 1e-10, "iter_limit": 2000},
    # ADMM: tolerances of 1e-6 and OSQP's own polishing find the active set, and ftqp's
    # polishing then makes the answer exact; tighter tolerances made OSQP stop at its
    # iteration cap on many ill-conditioned stage-1 QPs (docs/qp.md, section 5).
    "osqp": {
        "eps_abs": 1e-6,
        "eps_rel": 1e-6,
        "polishing": True,
        "max_iter": 200_000,
        "adaptive_rho": True,
        "scaling": 10,
        # A failure is reported through the result's status (OSQP warns that this default will change).
        "raise_error": False,
    },
    # Proximal augmented Lagrangian: eps_abs 1e-9 and no relative criterion. The iteration
    # cap bounds the time of a call, for ProxQP has no time limit (it can run for seconds
    # on a small stage 1 and fail anyway).
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 1000},
    # Interior points: their default tolerances (1e-8). Tighter ones made them stop short
    # ("AlmostSolved", iteration limits) on ill-conditioned stage-1 QPs; polishing makes
    # the answer exact once the active set is right (docs/qp.md, section 5).
    "clarabel": {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8, "max_iter": 500},
    "piqp": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 500},
    # HiGHS's QP solver is an active-set method. Its defaults (feasibility tolerances 1e-7)
    # find the active set; tightening them to 1e-10 makes it report failure on the
    # paper's cases, so they stay, and polishing supplies the accuracy. The iteration cap
    # turns the cycling it can fall into (see NEEDS_POSITIVE_DEFINITE) into a reported
    # failure instead of a hang.
    "highs": {"qp_iteration_limit": 10_000},
    # Goldfarb-Idnani dual active set; needs a positive-definite P (see QPSolversBackend.solve).
    "quadprog": {},
}
"""Per-solver settings passed to ``qpsolvers.solve_problem`` (keyword arguments).

Chosen for the agreement tests of ``tests/test_qp_backends.py``; docs/qp.md says why.
"""

WARM_START = frozenset({"daqp", "osqp", "proxqp", "highs"})
"""Solvers whose qpsolvers interface uses ``initvals``."""

NEEDS_POSITIVE_DEFINITE: dict[str, float] = {
    "quadprog": 1e-12,
    # PIQP's interior point stops at its iteration limit on many stage-1 QPs with the singular P.
    "piqp": 1e-9,
    # HiGHS stops at its iteration limit on stage 1's singular P = diag(0, I); a smaller eps leaves
    # more failures, and even 1e-4 leaves some, which is why "highs" stays in registry.EXCLUDED
    # (docs/qp.md, section 5, gives the counts).
    "highs": 1e-4,
}
"""Solvers that need a positive-definite P, and the relative ``eps`` added to a singular P's diagonal.

Stage 1 of the lexicographic QP has ``P = diag(0, I)``. The regularisation
biases the solver's answer by about ``eps * ||u||`` (towards the least-norm
stage-1 minimiser); ftqp's polishing, which solves the KKT system of the
unregularised problem on the solver's active set, removes that bias. With
``polish=False`` the bias stays.
"""

_PACKAGES = {
    "daqp": "daqp",
    "osqp": "osqp",
    "proxqp": "proxsuite",
    "clarabel": "clarabel",
    "piqp": "piqp",
    "highs": "highspy",
    "quadprog": "quadprog",
}


def _package_version(solver: str) -> str:
    try:
        return importlib.metadata.version(_PACKAGES.get(solver, solver))
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _vector(value) -> np.ndarray | None:
    """A solver's multipliers as a float array (Clarabel, for one, returns lists)."""
    return None if value is None else np.asarray(value, dtype=float).ravel()


TIME_LIMIT_OPTION: dict[str, str] = {
    "daqp": "time_limit",
    "osqp": "time_limit",
    "clarabel": "time_limit",
    "highs": "time_limit",
}
"""The setting, per solver, that caps one call's time in seconds (ProxQP, PIQP and quadprog have none)."""


SPARSE = frozenset({"clarabel", "highs", "osqp"})
"""Solvers that qpsolvers hands CSC matrices: ftqp converts first, so that qpsolvers has nothing to warn about."""

PRINTS_FROM_C = frozenset({"highs"})
"""Solvers that print from C whatever their settings say: their calls silence file descriptors 1 and 2."""


LARGEST_ENTRY: dict[str, float] = {"proxqp": 1e30}
"""Solvers that never return on problems with larger entries (ProxQP's preconditioner): reported as failed."""


def _largest_entry(problem) -> float:
    arrays = [problem.P, problem.q, problem.G, problem.h, problem.A, problem.b]
    big = 0.0
    for a in arrays:
        if a is None:
            continue
        data = a.data if hasattr(a, "tocsc") else np.asarray(a)
        if data.size:
            big = max(big, float(np.max(np.abs(data))))
    return big


def _sparse(problem):
    from qpsolvers import Problem
    from scipy import sparse

    def csc(matrix):
        return matrix if matrix is None or sparse.issparse(matrix) else sparse.csc_matrix(matrix)

    return Problem(csc(problem.P), problem.q, csc(problem.G), problem.h, csc(problem.A), problem.b, problem.lb,
                   problem.ub)


def _quiet(solver: str) -> None:
    """qpsolvers' adapter of ``solver`` warns when its solver fails: quiet in silenced calls (base.quiet_warnings)."""
    module = sys.modules.get(f"qpsolvers.solvers.{solver}_")
    if module is not None:
        quiet_warnings(module)


def _solver_errors() -> tuple[type[BaseException], ...]:
    """What a solver raises on a problem it cannot handle (any other exception is the caller's and propagates)."""
    from qpsolvers.exceptions import QPError

    return (QPError, ValueError)


def _finish(solution, status_ok: str = "solved"):
    """qpsolvers' Solution with ftqp's extras: the solver's status and iteration count."""
    x = solution.x
    found = bool(solution.found) and x is not None and bool(np.all(np.isfinite(x)))
    extras = dict(getattr(solution, "extras", {}) or {})
    iterations = None
    info = extras.get("info")
    for attr in ("iter", "iterations", "iters"):
        if info is not None and hasattr(info, attr):
            iterations = int(getattr(info, attr))
            break
    if iterations is None and "iterations" in extras:
        iterations = int(np.asarray(extras["iterations"]).ravel()[0])
    status = status_ok if found else "failed"
    if info is not None and hasattr(info, "status"):
        status = str(info.status)
    elif "status" in extras:  # Clarabel's SolverStatus
        status = str(extras["status"])
    extras.update(status=status, iterations=iterations)
    solution.extras = extras
    solution.found = found
    solution.x = None if x is None else np.asarray(x, dtype=float)
    solution.y, solution.z, solution.z_box = _vector(solution.y), _vector(solution.z), _vector(solution.z_box)
    return solution


class QPSolversBackend(Backend):
    """Any solver that qpsolvers supports, through ``qpsolvers.solve_problem``.

    Parameters
    ----------
    solver : str
        qpsolvers name (``"osqp"``, ``"proxqp"``, ...).
    **overrides :
        Settings that replace or extend :data:`SETTINGS` for this solver.
    """

    def __init__(self, solver: str, **overrides: Any):
        self.solver = solver
        self.name = solver
        self.settings = {**SETTINGS.get(solver, {}), **overrides}
        self.warm_start = solver in WARM_START

    @classmethod
    def installed(cls) -> list[str]:
        """The qpsolvers names of the solvers installed here that ftqp has settings for."""
        import qpsolvers

        return [s for s in qpsolvers.available_solvers if s in SETTINGS]

    def version(self) -> str:
        return _package_version(self.solver)

    def solve(self, problem, *, initvals=None, verbose: bool = False, time_limit: float | None = None):
        """Solve ``problem``; on a failure with equality rows, once more with orthonormal rows.

        Bounds beyond :data:`.rows.FAR_BOUND` go to the solver as infinite
        (the original problem is solved when the answer violates them).

        The retry replaces ``A x = b`` by independent orthonormal rows with the
        same solution set (:func:`.rows.independent_rows`): stage 2 with a
        skinny, rank-deficient or ill-conditioned ``J_H`` makes some solvers
        report a feasible QP infeasible. ``extras["attempts"]`` lists the
        status of each attempt.
        """
        settings = self.settings
        if time_limit is not None and self.solver in TIME_LIMIT_OPTION:
            settings = {**settings, TIME_LIMIT_OPTION[self.solver]: float(time_limit)}
        init = initvals if self.warm_start else None
        start = time.perf_counter()
        limit = LARGEST_ENTRY.get(self.solver)
        if limit is not None and not _largest_entry(problem) <= limit:
            status = f"not attempted: entries beyond {limit:g}, where {self.solver} does not return"
            return make_solution(problem, None, False, status)
        relaxed, far = relax_far_bounds(problem)
        out = self._attempt(relaxed, init, verbose, settings)
        if far and out.found and not within_bounds(problem, out.x):
            relaxed = problem
            out = self._attempt(problem, init, verbose, settings)
        attempts = [status_of(out)]
        in_time = time_limit is None or time.perf_counter() - start < time_limit
        if not out.found and problem.A is not None and problem.A.shape[0] and in_time:
            reduced, back = reduce_equalities(relaxed, orthonormal=True)
            if back is not None:
                out = self._attempt(reduced, init, verbose, settings)
                attempts.append(status_of(out))
                if out.y is not None and len(out.y):
                    out.y = back @ out.y
        out.problem = problem
        out.extras["attempts"] = attempts
        return out

    def _attempt(self, problem, init, verbose: bool, settings: dict[str, Any]):
        from qpsolvers import solve_problem

        original = problem
        box = None
        if self.solver in NEEDS_POSITIVE_DEFINITE:
            problem = self._positive_definite(problem, NEEDS_POSITIVE_DEFINITE[self.solver])
            if self.solver == "quadprog":
                problem, box = self._finite_box(problem)
        if self.solver in SPARSE:
            problem = _sparse(problem)
        _quiet(self.solver)
        # HiGHS prints its banner from C on creation, before any option applies.
        with silenced(not verbose, descriptors=self.solver in PRINTS_FROM_C):
            try:
                solution = solve_problem(problem, solver=self.solver, initvals=init, verbose=verbose, **settings)
            except _solver_errors() as exc:
                return make_solution(original, None, False, f"{type(exc).__name__}: {exc}", raw=exc)
        out = _finish(solution)
        if box is not None and out.z is not None and len(out.z):
            # Rows -x <= -lb then x <= ub: their multipliers are z_box's negative and positive parts.
            lo, hi = box
            nlo = int(lo.sum())
            z_box = np.zeros(lo.shape[0])
            z_box[lo] -= out.z[:nlo]
            z_box[hi] += out.z[nlo:]
            out.z_box, out.z = z_box, np.zeros(0)
        return out

    @staticmethod
    def _positive_definite(problem, rel_eps: float):
        from qpsolvers import Problem

        P = np.array(problem.P, dtype=float)
        d = np.diag(P)
        if np.min(d) > 0:
            return problem
        eps = rel_eps * max(1.0, float(np.max(np.abs(d))))
        P[np.diag_indices_from(P)] += eps
        return Problem(P, problem.q, problem.G, problem.h, problem.A, problem.b, problem.lb, problem.ub)

    @staticmethod
    def _finite_box(problem):
        """Turn the finite box entries into rows of G: quadprog does so itself, and inf rows break it.

        Returns the new problem and the masks ``(lo, hi)`` of the finite bounds, to map
        the multipliers of G back onto the box.
        """
        from qpsolvers import Problem

        lb, ub = problem.lb, problem.ub
        if lb is None or problem.G is not None:
            return problem, None
        n = lb.shape[0]
        eye = np.eye(n)
        lo, hi = np.isfinite(lb), np.isfinite(ub)
        G = np.vstack([-eye[lo], eye[hi]])
        h = np.concatenate([-lb[lo], ub[hi]])
        return Problem(problem.P, problem.q, G, h, problem.A, problem.b, None, None), (lo, hi)


__all__ = ["NEEDS_POSITIVE_DEFINITE", "SETTINGS", "TIME_LIMIT_OPTION", "WARM_START", "QPSolversBackend"]

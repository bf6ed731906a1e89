"""DAQP through its own API, the backend of the hot path.

Going through ``qpsolvers.solve_problem`` costs more per call than DAQP itself
needs for a small problem (docs/qp.md, section 5), so :class:`DAQPBackend`
calls ``daqp.solve(H, f, A, bupper, blower, sense)`` directly.

When the first attempt fails, two repairs are tried, each only when it
applies, before the failure is reported:

1. the equality rows are replaced by orthonormal, independent ones with the
   same solution set (:func:`.rows.independent_rows`): stage 2 with a skinny,
   rank-deficient or ill-conditioned ``J_H``, whose rows DAQP rejects as
   "initial active set overdetermined";
2. proximal-point iterations (``eps_prox`` of :data:`PROXIMAL`) instead of
   DAQP's automatic regularisation of a singular Hessian, which can report a
   feasible stage 1 infeasible (docs/qp.md gives the measured rates).

The first attempt is DAQP with :data:`SETTINGS`, so the hot path is unchanged;
``extras["attempts"]`` lists the status of every attempt.

:meth:`DAQPBackend.solve_lexicographic` solves both stages in one call of
DAQP's hierarchical mode (``break_points``).
"""

from __future__ import annotations

import importlib.metadata
from ctypes import c_int
from typing import Any

import numpy as np

from .base import DAQP_EXIT_FLAGS, Backend, make_solution
from .rows import independent_rows

SETTINGS: dict[str, Any] = {"primal_tol": 1e-10, "iter_limit": 2000}
"""DAQP's settings. Its default primal_tol (1e-6) lets bounds be violated by 1e-6, above the 1e-8 the tests
require; eps_prox < 0 (the default) regularises the singular Hessian of stage 1 automatically."""

PROXIMAL: dict[str, Any] = {"eps_prox": 1e-5, "eta_prox": 1e-14, "iter_limit": 100_000}
"""Settings of the retry with proximal-point iterations (a fixed step ``eps_prox`` and a tight stopping test)."""

_TIME_LIMIT = -7


class DAQPBackend(Backend):
    """DAQP through its own API, ``daqp.solve(H, f, A, bupper, blower, sense)``.

    Same answer as ``QPSolversBackend("daqp")`` with less overhead. The box
    comes first in ``bupper``/``blower`` (DAQP's simple bounds), then the
    equality rows (``sense = 5``). Infinite bounds become DAQP's ``1e30``.
    Warm start: ``primal_start``. Thread-safe: each call has its own DAQP
    workspace.

    Parameters
    ----------
    **overrides :
        Settings that replace or extend :data:`SETTINGS`.
    """

    name = "daqp"
    settings = SETTINGS
    warm_start = True

    def __init__(self, **overrides: Any):
        self.settings = {**SETTINGS, **overrides}
        self._sense: dict[tuple[int, int, int], np.ndarray] = {}
        self._levels: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

    @classmethod
    def available(cls) -> bool:
        try:
            import daqp  # noqa: F401
        except ImportError:
            return False
        return True

    def version(self) -> str:
        try:
            return importlib.metadata.version("daqp")
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    def solve_lexicographic(self, J_H, b, lb, ub, *, verbose: bool = False, time_limit: float | None = None):
        """Both stages in one call of DAQP's hierarchical mode, in the variables ``x = (u, w)``.

        Level 0 (hard): ``lb <= u <= ub`` and ``J_H u - w = b``; level 1
        (soft): ``w = 0``; then DAQP's own objective ``min ||x||``. DAQP
        normalises every row and weighs each soft row's residual by its norm;
        the soft rows here are unit vectors, so level 1 minimises ``||w||^2``,
        the jump itself (soft rows ``J_H u = b`` would minimise
        ``sum_i (r_i / ||j_i||)^2`` instead: docs/qp.md, "DAQP's hierarchical
        mode"). The soft weight ``rho_soft`` (1e-6, relative to normalised
        rows; pass normalised data, :mod:`ftqp.qp.scaling`) leaves a bias that
        polishing removes. Returns a ``qpsolvers.Solution`` with ``x = (u,
        w)`` and no multipliers.
        """
        import daqp

        m, h = J_H.shape
        rows, w_upper, w_lower, zeros, sense, levels = self._hierarchy(h, m)
        rows = rows.copy()
        rows[:m, :h] = J_H
        # Simple bounds (u, then the free w), the equalities J_H u - w = b, the soft rows w = 0.
        bupper = np.concatenate((np.minimum(ub, 1e30), w_upper, b, zeros))
        blower = np.concatenate((np.maximum(lb, -1e30), w_lower, b, zeros))
        settings = self.settings if time_limit is None else {**self.settings, "time_limit": float(time_limit)}
        x, _fval, exitflag, info = daqp.solve(None, None, rows, bupper, blower, sense.copy(), levels, **settings)
        found = exitflag > 0
        return make_solution(None, np.asarray(x) if found else None, found,
                             DAQP_EXIT_FLAGS.get(int(exitflag), f"exitflag {exitflag}"), int(info["iterations"]),
                             raw=(exitflag, info))

    def _hierarchy(self, h: int, m: int):
        """The constant parts of :meth:`solve_lexicographic`'s problem for a shape, built once.

        Rows ``[[0, -I], [0, I]]`` (``J_H`` goes in the zero block), the
        ``w`` box (DAQP's infinity), the soft rows' zeros, senses
        (equalities for ``J_H u - w = b``) and break points ``[h + 2m, h + 3m]``.
        """
        cached = self._levels.get((h, m))
        if cached is None:
            rows = np.zeros((2 * m, h + m))
            rows[:m, h:] = -np.eye(m)
            rows[m:, h:] = np.eye(m)
            sense = np.zeros(h + 3 * m, dtype=c_int)
            sense[h + m : h + 2 * m] = 5
            levels = np.array([h + 2 * m, h + 3 * m], dtype=c_int)
            cached = (rows, np.full(m, 1e30), np.full(m, -1e30), np.zeros(m), sense, levels)
            if len(self._levels) < 256:
                self._levels[(h, m)] = cached
        return cached

    def _sense_for(self, nb: int, ni: int, ne: int) -> np.ndarray:
        key = (nb, ni, ne)
        sense = self._sense.get(key)
        if sense is None:
            sense = np.zeros(nb + ni + ne, dtype=c_int)
            sense[nb + ni :] = 5
            self._sense[key] = sense
        return sense

    def solve(self, problem, *, initvals=None, verbose: bool = False, time_limit: float | None = None):
        P, q, A, b = problem.P, problem.q, problem.A, problem.b
        settings = self.settings if time_limit is None else {**self.settings, "time_limit": float(time_limit)}
        # daqp.solve wants writable buffers: copy read-only inputs.
        if not P.flags.writeable:
            P = P.copy()
        if not q.flags.writeable:
            q = q.copy()
        if initvals is not None:
            initvals = np.ascontiguousarray(initvals, dtype=float)
        x, exitflag, info, back = self._attempt(problem, P, q, A, b, initvals, settings)
        attempts = [int(exitflag)]
        if exitflag <= 0 and exitflag != _TIME_LIMIT and A is not None and A.shape[0]:
            A_used, b_used, reduced = independent_rows(np.asarray(A, dtype=float), np.asarray(b, dtype=float), True)
            if reduced is not None:
                A, b = A_used, b_used
                x, exitflag, info, back = self._attempt(problem, P, q, A, b, initvals, settings, reduced)
                attempts.append(int(exitflag))
        if exitflag <= 0 and exitflag != _TIME_LIMIT and "eps_prox" not in self.settings:
            x, exitflag, info, back = self._attempt(problem, P, q, A, b, initvals, {**settings, **PROXIMAL}, back)
            attempts.append(int(exitflag))
        return self._solution(problem, x, exitflag, info, back, attempts)

    def _attempt(self, problem, P, q, A, b, initvals, settings, back=None):
        """One call of ``daqp.solve``: ``(x, exitflag, info, back)``."""
        import daqp

        G, h, lb, ub = problem.G, problem.h, problem.lb, problem.ub
        nx = q.shape[0]
        nb = 0 if lb is None and ub is None else nx
        ni = 0 if G is None else G.shape[0]
        ne = 0 if A is None else A.shape[0]
        if ni and ne:
            rows = np.vstack([G, A])
        elif ni:
            rows = G
        elif ne:
            rows = A
        else:
            rows = np.zeros((0, nx))
        bupper = np.empty(nb + ni + ne)
        blower = np.empty(nb + ni + ne)
        if nb:
            bupper[:nb] = np.inf if ub is None else ub
            blower[:nb] = -np.inf if lb is None else lb
        if ni:
            bupper[nb : nb + ni] = h
            blower[nb : nb + ni] = -np.inf
        if ne:
            bupper[nb + ni :] = b
            blower[nb + ni :] = b
        # DAQP's infinity is 1e30 (np.clip does the same with several times the call overhead).
        np.minimum(bupper, 1e30, out=bupper)
        np.maximum(bupper, -1e30, out=bupper)
        np.minimum(blower, 1e30, out=blower)
        np.maximum(blower, -1e30, out=blower)
        # Copied per call: the C solver gets it as its working array of constraint states, and the
        # cache must not depend on DAQP leaving it untouched.
        sense = self._sense_for(nb, ni, ne).copy()
        # DAQP prints nothing (tests/test_qp_backends.py checks it), so no silencing is needed.
        x, _fval, exitflag, info = daqp.solve(P, q, rows, bupper, blower, sense, primal_start=initvals, **settings)
        info["_sizes"] = (nb, ni)
        return x, exitflag, info, back

    @staticmethod
    def _solution(problem, x, exitflag, info, back, attempts):
        found = exitflag > 0
        nb, ni = info.pop("_sizes")
        lam = info["lam"]
        y = lam[nb + ni :] if found else None
        if found and back is not None:
            y = back @ y
        return make_solution(
            problem,
            np.asarray(x) if found else None,
            found,
            DAQP_EXIT_FLAGS.get(int(exitflag), f"exitflag {exitflag}"),
            int(info.get("iterations", 0)),
            y=y,
            z=lam[nb : nb + ni] if found else None,
            z_box=lam[:nb] if found else None,
            raw=(exitflag, info),
            attempts=[DAQP_EXIT_FLAGS.get(a, f"exitflag {a}") for a in attempts],
        )


__all__ = ["PROXIMAL", "SETTINGS", "DAQPBackend"]

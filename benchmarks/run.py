"""The solver comparison: every backend on every problem, cold and warm, timed and judged.

For each backend and problem:

1. one untimed call (CasADi builds its solver object for the shape here;
   every backend loads its code paths);
2. ``cold``: ``repeats`` timed calls of ``ftqp.solve(..., fast_path=False)``
   without an initial guess; the median counts;
3. ``warm``: the same fault one control period earlier (``Problem.J_prev``) is
   solved untimed, and its answer is the ``initvals`` of ``repeats`` timed
   calls; backends without warm start ignore it (``Backend.warm_start``).

``fast_path=False`` makes every backend solve the QP even when no limit is
active, so that the comparison is between solvers; the fast path itself is
measured in :mod:`benchmarks.overhead`. Times are wall-clock around the
``ftqp.solve`` call (validation, building, both stages, polishing): what a
user of ftqp pays. Each answer is judged by :func:`benchmarks.metrics.check`
and compared with the closed form (no limit active) or with the best
successful answer of any backend (limits active).

Three settings, as qpbenchmark compares solver settings: ``default`` (what
``ftqp.solve`` does by default: the solver's answer polished by ftqp's
active-set method, with the fallback when the solver fails or cannot be
certified), ``polished`` (the same with ``strict=True``: the backend as it is,
no fallback) and ``raw`` (``polish=False, strict=True``: the solver's own
answer, clipped into the box).
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable, Iterable

import numpy as np

import ftqp

from . import metrics
from .problems import Problem

SETTINGS = {
    "default": {},
    "polished": {"polish": True, "strict": True},
    "raw": {"polish": False, "strict": True},
}
"""Keyword arguments of ``ftqp.solve`` per setting name."""

STARTS = ("cold", "warm")


def api() -> tuple[Callable, Callable[[], list[str]]]:
    """``ftqp.solve`` and ``ftqp.solvers``: the public API that the benchmark measures."""
    return ftqp.solve, ftqp.solvers


def _timed(solve, problem: Problem, J, solver, kwargs, initvals, repeats: int):
    """Median wall time (s) of ``repeats`` calls, the last result and the error if the solver failed."""
    times, res, err = [], None, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        try:
            res = solve(J, problem.qd, problem.locked, problem.limits, solver=solver, fast_path=False,
                        initvals=initvals, **kwargs)
        except ftqp.errors.FtqpError as exc:  # a failed solve is a result
            res, err = None, exc
        except Exception as exc:  # so is a crash: the report names it, the run goes on
            res, err = None, exc
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), res, err


def _row(problem: Problem, solver: str, setting: str, start: str, t: float, res, err) -> dict:
    lb, ub = problem.bounds
    u_H = None if res is None else np.asarray(res.u)[problem.healthy]
    verdict = metrics.check(problem.J_H, problem.b, lb, ub, u_H, found=res is not None)
    return {
        "solver": solver,
        "setting": setting,
        "start": start,
        "problem": problem.name,
        "family": problem.family,
        "n": problem.n,
        "m": problem.m,
        "r": problem.r,
        "regime": problem.regime,
        "limits_active": problem.closed_form_active,
        "time_us": t * 1e6,
        "found": verdict.found,
        "status": (str(res.status) if res is not None else _error_status(err)),
        "success": verdict.success,
        "primal_residual": verdict.primal_residual,
        "dual_residual_1": verdict.dual_residual_1,
        "dual_residual_2": verdict.dual_residual_2,
        "iterations": ("" if res is None else "+".join(str(i) for i in res.iterations)),
        "jump_norm": (float("inf") if res is None else float(res.jump_norm)),
        "_u": u_H,
    }


def _error_status(err: BaseException | None) -> str:
    kind = "error" if isinstance(err, ftqp.errors.FtqpError) else "crash"
    return f"{kind}: {type(err).__name__}: {str(err)[:80]}"


def _solve_one(solve, problem: Problem, solver: str, setting: str, repeats: int) -> list[dict]:
    """The cold and warm rows of one problem (see the module docstring)."""
    kwargs = SETTINGS[setting]
    _timed(solve, problem, problem.J, solver, kwargs, None, 1)  # set-up, untimed
    t, res, err = _timed(solve, problem, problem.J, solver, kwargs, None, repeats)
    rows = [_row(problem, solver, setting, "cold", t, res, err)]
    _, prev, _ = _timed(solve, problem, problem.J_prev, solver, kwargs, None, 1)
    initvals = None if prev is None else prev.u
    t, res, err = _timed(solve, problem, problem.J, solver, kwargs, initvals, repeats)
    rows.append(_row(problem, solver, setting, "warm", t, res, err))
    return rows


def _worker(conn, problems, solver, setting, first, repeats):
    """Child process: solve ``problems[first:]`` in order, sending each problem's rows."""
    # Ctrl-C reaches the whole process group: the parent stops the run and kills this child, which would
    # otherwise print its own traceback beside the parent's one-line message.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    solve, _ = api()
    for i in range(first, len(problems)):
        conn.send((i, _solve_one(solve, problems[i], solver, setting, repeats)))
    conn.close()


def _timeout_rows(problem: Problem, solver: str, setting: str, status: str, time_limit_s: float) -> list[dict]:
    rows = []
    for start in STARTS:
        row = _row(problem, solver, setting, start, time_limit_s, None, None)
        row["status"] = status
        rows.append(row)
    return rows


def run_solvers(
    problems: list[Problem],
    solvers: Iterable[str] | None = None,
    settings: Iterable[str] = ("polished", "raw"),
    repeats: int = 3,
    progress: bool = True,
    time_limit_s: float = 10.0,
    max_timeouts: int = 2,
) -> list[dict]:
    """Solve every problem with every backend and setting, cold and warm.

    Each (backend, setting) runs in a child process, watched by this one: a
    solver that runs away inside its C code (HiGHS through qpsolvers on the
    100-joint snake, for one) cannot be interrupted from Python. A problem
    whose rows take longer than ``time_limit_s`` is recorded as a timeout
    (failure, at the time limit) and the child is restarted at the next
    problem; after ``max_timeouts`` timeouts in one family, the backend's
    remaining problems of that family are recorded as skipped (failures too).

    Returns
    -------
    list of dict
        One row per (solver, setting, start, problem); see :func:`_row` and
        :func:`add_accuracy` (which this calls) for the columns.
    """
    import multiprocessing

    _, available = api()
    solvers = list(available()) if solvers is None else list(solvers)
    jobs = [(s, st) for st in settings for s in solvers]
    bar = _progress(len(jobs) * len(problems), progress)
    ctx = multiprocessing.get_context("fork")
    rows: list[dict] = []
    for solver, setting in jobs:
        timeouts: dict[str, int] = {}
        i = 0
        while i < len(problems):
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(child, problems, solver, setting, i, repeats), daemon=True)
            proc.start()
            child.close()
            try:
                i = _collect(parent, proc, problems, i, solver, setting, timeouts, max_timeouts, time_limit_s, rows,
                             bar)
            finally:  # Ctrl-C as well: no solver process outlives the run
                proc.kill()
                proc.join()
                parent.close()
    bar.close()
    add_accuracy(problems, rows)
    return rows


def _collect(parent, proc, problems, i, solver, setting, timeouts, max_timeouts, time_limit_s, rows, bar) -> int:
    """Receive one child's rows from problem ``i`` on, until it times out, dies or is done; the next problem."""
    while i < len(problems):
        family = problems[i].family
        if timeouts.get(family, 0) >= max_timeouts:
            status = f"skipped: {max_timeouts} timeouts in this family"
            rows.extend(_timeout_rows(problems[i], solver, setting, status, time_limit_s))
            i += 1
            bar.update(1)
            break  # restart the child past the skipped problem
        if parent.poll(time_limit_s):
            try:
                j, new = parent.recv()
            except EOFError:  # the child died: count the problem as a crash and go on
                status = f"crash: the solver process died (exit code {proc.exitcode})"
                rows.extend(_timeout_rows(problems[i], solver, setting, status, time_limit_s))
                i += 1
                bar.update(1)
                break
            rows.extend(new)
            i = j + 1
            bar.update(1)
        else:
            timeouts[family] = timeouts.get(family, 0) + 1
            status = f"timeout: more than {time_limit_s:g} s"
            rows.extend(_timeout_rows(problems[i], solver, setting, status, time_limit_s))
            i += 1
            bar.update(1)
            break
    return i


def add_accuracy(problems: list[Problem], rows: list[dict]) -> None:
    """Add ``error`` (rad/s), ``reference`` and ``jump_excess`` to each row, in place.

    The reference is the closed form (Eq. 56) when no limit is active;
    otherwise the successful answer with the smallest KKT residuals
    (``max(dual_residual_1, dual_residual_2)``), among the polished answers
    of any backend if one succeeded, else among all. Not
    the lexicographically smallest objective: the objective is flat at the
    optimum, so an answer 1e-6 away along a direction that shortens ``u``
    changes ``||J_H u - b||`` by only 1e-12 and would win the comparison.
    """
    by_problem: dict[str, list[dict]] = {}
    for row in rows:
        by_problem.setdefault(row["problem"], []).append(row)
    for problem in problems:
        group = by_problem.get(problem.name, [])
        if problem.closed_form_active:
            # Polished successes are exact KKT points (they agree to rounding); raw ones only pass the
            # tolerances, so they are the reference only when no polished answer succeeded.
            ok = [r for r in group if r["success"] and r["setting"] == "polished"] or [r for r in group if r["success"]]
            best = min(ok, key=lambda r: max(r["dual_residual_1"], r["dual_residual_2"]), default=None)
            ref = None if best is None else best["_u"]
            kind = "best answer"
        else:
            ref = problem.u_closed[problem.healthy]
            kind = "closed form"
        ref_jump = np.nan if ref is None else float(np.linalg.norm(problem.J_H @ ref - problem.b))
        for row in group:
            row["reference"] = kind if ref is not None else "none"
            row["error"] = metrics.accuracy(row["_u"], ref) if ref is not None else float("nan")
            row["jump_excess"] = row["jump_norm"] - ref_jump


def summarise(rows: list[dict], time_limit_us: float = 1e5) -> list[dict]:
    """Per (setting, start, solver): success rate, median and p95 time, normalised SGM, accuracy.

    As in qpbenchmark, a failed solve counts at the time limit in the
    shifted geometric mean (``time_limit_us``, 0.1 s), so a fast solver that
    fails is not ranked as fast; median and p95 are over all solves.
    """
    groups: dict[tuple[str, str], dict[str, list[dict]]] = {}
    for row in rows:
        groups.setdefault((row["setting"], row["start"]), {}).setdefault(row["solver"], []).append(row)
    out = []
    for (setting, start), by_solver in groups.items():
        penalised = {
            s: np.array([r["time_us"] if r["success"] else time_limit_us for r in rs]) for s, rs in by_solver.items()
        }
        sgm = metrics.normalised_sgm(penalised)
        for solver, rs in by_solver.items():
            t = np.array([r["time_us"] for r in rs])
            err = np.array([r["error"] for r in rs if r["found"] and np.isfinite(r["error"])])
            out.append(
                {
                    "setting": setting,
                    "start": start,
                    "solver": solver,
                    "problems": len(rs),
                    "success_rate": 100.0 * np.mean([r["success"] for r in rs]),
                    "median_us": float(np.median(t)),
                    "p95_us": float(np.percentile(t, 95)),
                    "sgm": sgm[solver],
                    "max_error": float(err.max()) if err.size else float("nan"),
                    "median_error": float(np.median(err)) if err.size else float("nan"),
                }
            )
    return out


class _NoBar:
    def update(self, k: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, show: bool):
    if not show:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # the benchmark runs without a progress bar
        return _NoBar()
    return tqdm(total=total, desc="solver comparison", unit="problem", file=sys.stderr, leave=False)

"""What ``ftqp.solve`` costs on top of the solver, and what its fast path costs on top of the closed form.

Three measurements, each a ratio of medians taken in the same run on the same
problems:

1. ``ftqp.solve(solver="daqp")`` on a Panda single fault with active limits,
   against the same two stages written directly against DAQP's own API,
   ``daqp.solve(H, f, A, bupper, blower, sense)``: stage 1
   ``min 1/2 ||w||^2`` subject to ``J_H u - w = b`` and the box, stage 2
   ``min 1/2 ||u||^2`` subject to ``J_H u = J_H u1`` and the box, with the
   settings of ftqp's DAQP backend. The direct version does only what the
   stages need (reduced Jacobian, lost contribution, bounds, two calls);
   ``ftqp.solve`` also validates its input, builds an inspectable problem,
   polishes stage 1's answer on its active set and certifies it by the KKT
   conditions of both stages (then stage 2 needs no DAQP call; otherwise it
   is solved and polished too), and returns a result.
2. The fast path, ``ftqp.solve`` with no limit active, against
   ``ftqp.closed_form`` on the same faults.
3. All 7 single faults of the Panda at one configuration with active limits
   (lexicographic, DAQP): the total time of the 7 calls.
4. ``ftqp.solve`` against what a user would write with qpsolvers instead:
   ``qpsolvers.solve_ls(J_H, b, lb=lb, ub=ub, solver="daqp")`` (which forms
   ``J_H^T J_H``), then ``qpsolvers.solve_qp`` for the least-change stage
   (:class:`Pipeline`), with the agreement of their jumps and the success
   test on both.

Run alone (it writes ``benchmarks/results/overhead.json``)::

    python -m benchmarks.overhead            # 10 configurations, 200 calls per median
    python -m benchmarks.overhead --quick

Wall time on a loaded machine is noisy; instruction counts are not.
``--loop KIND --reps R`` only calls one side (``solve``, ``direct`` or
``pipeline``) R times on each of the 280 single faults of 40 configurations,
for callgrind; the count per solve is the difference of two runs divided by
280 (docs/qp.md, section 5)::

    PYTHONHASHSEED=0 OPENBLAS_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
        python -m benchmarks.overhead --loop solve --reps 1      # and --reps 0

The breakdown of ``ftqp.solve``'s time (cProfile, cumulative, per call) is
part of the result, to say where the time goes.
"""

from __future__ import annotations

import cProfile
import gc
import io
import pstats
import re
import time
from ctypes import c_int
from functools import partial
from pathlib import Path

import numpy as np

import ftqp
from ftqp import models
from ftqp._output import atomic_write_text

from . import metrics
from .problems import TIGHT_MANY, WIDE
from .run import api

TARGETS = {
    "solve_vs_daqp_direct": 1.5,
    "solve_vs_pipeline": 1.0,
    "fast_path_vs_closed_form": 2.0,
    "panda_7_single_faults_ms": 0.5,
}
"""Upper bounds of the issues' targets (ratios; milliseconds; issue 14 for the pipeline and the 7 faults)."""


def _median_time(fn, repeats: int) -> float:
    """Median wall time of ``repeats`` calls, with the garbage collector off while timing, as ``timeit`` does.

    Both sides of every ratio are timed this way; without it, a collection of
    the objects earlier parts of the run left behind lands in some calls.
    """
    fn()  # first call outside the timing: imports, caches
    times = np.empty(repeats)
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(repeats):
            t0 = time.perf_counter()
            fn()
            times[i] = time.perf_counter() - t0
    finally:
        if was_enabled:
            gc.enable()
    return float(np.median(times))


def panda_cases(configs: int, seed: int = 7, active: bool = True):
    """``(J, qd, locked, limits)`` for every single fault of the Panda at random configurations.

    With ``active``, the dqd_max bound is ``TIGHT_MANY * max|u_cf|`` (several
    bounds active); otherwise ``WIDE * max|u_cf|`` (none active), as in
    :mod:`benchmarks.problems`.
    """
    from ftqp import Limits

    arm = models.panda()
    rng = np.random.default_rng(seed)
    cases = []
    q_min, q_max = np.asarray(arm.q_min), np.asarray(arm.q_max)
    for _ in range(configs):
        q = rng.uniform(q_min + 0.05 * (q_max - q_min), q_max - 0.05 * (q_max - q_min))
        qd = rng.uniform(-0.5, 0.5, arm.n) * np.asarray(arm.qd_max)
        J = arm.jacobian(q, rows="xyz")
        for k in range(arm.n):
            u = ftqp.closed_form(J, qd, [k]).u
            factor = TIGHT_MANY if active else WIDE
            dqd_max = np.full(arm.n, factor * np.abs(u).max())
            v_max = np.maximum(np.asarray(arm.qd_max), WIDE * np.abs(qd + u))
            cases.append((J, qd, [k], Limits(qd_max=v_max, dqd_max=dqd_max)))
    return cases


def _fault_data(J, qd, locked, limits):
    """What a user of the bare solvers derives from a fault: healthy joints, ``J_H``, ``b`` (m/s), the box (rad/s)."""
    healthy = [k for k in range(J.shape[1]) if k not in locked]
    lb, ub = limits.bounds(qd, healthy)
    return healthy, J[:, healthy], J[:, locked] @ qd[locked], lb, ub


class DirectDAQP:
    """The two lexicographic stages called on ``daqp.solve`` directly (the baseline of the overhead).

    Written as a careful user would write them: the constant matrices of each
    shape (Hessians, ``-I`` block, constraint senses) are built once and
    reused; per call, only the reduced Jacobian, the lost contribution, the
    bounds and the two right-hand sides are formed.
    """

    BIG = 1e30
    """DAQP's stand-in for an infinite bound."""

    def __init__(self):
        import daqp

        self._daqp = daqp
        # The settings of ftqp's DAQP backend, so that both sides solve to the same tolerances.
        self.settings = dict(ftqp.backends.registry.get("daqp").settings)
        self._shapes: dict[tuple[int, int], tuple] = {}

    def _constants(self, h: int, m: int):
        key = (h, m)
        if key not in self._shapes:
            H1 = np.zeros((h + m, h + m))
            H1[h:, h:] = np.eye(m)
            sense1 = np.zeros(h + 2 * m, dtype=c_int)
            sense1[h + m :] = 5
            sense2 = np.zeros(h + m, dtype=c_int)
            sense2[h:] = 5
            self._shapes[key] = (H1, np.zeros(h + m), sense1, np.eye(h), np.zeros(h), sense2, -np.eye(m))
        return self._shapes[key]

    def __call__(self, J, qd, locked, limits):
        n = J.shape[1]
        healthy, J_H, b, lb, ub = _fault_data(J, qd, locked, limits)
        m, h = J_H.shape
        H1, f1, sense1, H2, f2, sense2, minus_eye = self._constants(h, m)
        big = self.BIG
        # Stage 1: x = (u, w), min 1/2 ||w||^2, J_H u - w = b, lb <= u <= ub.
        A1 = np.hstack([J_H, minus_eye])
        bu1 = np.concatenate([np.minimum(ub, big), np.full(m, big), b])
        bl1 = np.concatenate([np.maximum(lb, -big), np.full(m, -big), b])
        x1, _, flag1, _ = self._daqp.solve(H1.copy(), f1.copy(), A1, bu1, bl1, sense1.copy(), **self.settings)
        if flag1 <= 0:
            raise RuntimeError(f"DAQP stage 1 failed with exit flag {flag1}")
        u1 = np.clip(x1[:h], lb, ub)
        # Stage 2: min 1/2 ||u||^2, J_H u = J_H u1, lb <= u <= ub.
        c = J_H @ u1
        bu2 = np.concatenate([np.minimum(ub, big), c])
        bl2 = np.concatenate([np.maximum(lb, -big), c])
        x2, _, flag2, _ = self._daqp.solve(H2.copy(), f2.copy(), J_H, bu2, bl2, sense2.copy(), **self.settings)
        if flag2 <= 0:
            raise RuntimeError(f"DAQP stage 2 failed with exit flag {flag2}")
        u = np.zeros(n)
        u[healthy] = x2
        return u


class Pipeline:
    """The two stages as a qpsolvers user would write them on DAQP: ``solve_ls``, then ``solve_qp``.

    ``solve_ls`` forms ``J_H^T J_H``, which squares the condition number of
    ``J_H``; the least-change stage is ``min ||u||^2`` subject to ``J_H u =
    J_H u1`` and the box, with ``u1`` clipped into the box.
    """

    def __init__(self):
        import qpsolvers

        self._qpsolvers = qpsolvers

    def __call__(self, J, qd, locked, limits):
        n = J.shape[1]
        healthy, J_H, b, lb, ub = _fault_data(J, qd, locked, limits)
        h = J_H.shape[1]
        u1 = self._qpsolvers.solve_ls(J_H, b, lb=lb, ub=ub, solver="daqp")
        if u1 is None:
            raise RuntimeError("solve_ls on DAQP found no solution")
        u1 = np.clip(u1, lb, ub)
        u2 = self._qpsolvers.solve_qp(np.eye(h), np.zeros(h), A=J_H, b=J_H @ u1, lb=lb, ub=ub, solver="daqp")
        if u2 is None:
            raise RuntimeError("solve_qp on DAQP found no solution")
        u = np.zeros(n)
        u[healthy] = u2
        return u


def _profile(fn, calls: int, top: int = 14) -> str:
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        fn()
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.sort_stats("cumulative").print_stats(top)
    text = buf.getvalue()
    # Paths relative to the checkout and to site-packages: the report should not carry this machine's layout.
    root = str(Path(ftqp.__file__).resolve().parents[1]) + "/"
    text = text.replace(root, "")
    text = re.sub(r"\S*/site-packages/", "", text)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    start = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls")), 0)
    return "\n".join(lines[start:])


def measure(quick: bool = False) -> dict:
    """Run the three measurements; see the module docstring.

    Returns
    -------
    dict
        Times (microseconds), ratios, whether each target holds, the largest
        difference between ``ftqp.solve`` and the direct DAQP stages and the
        pipeline (rad/s), the pipeline's jump minus ftqp's (largest and
        smallest, m/s: positive where ftqp's is smaller), the success test's
        counts, and the cProfile breakdown of ``ftqp.solve``.
    """
    solve, _ = api()
    configs = 3 if quick else 10
    repeats = 30 if quick else 200
    active = panda_cases(configs, active=True)
    free = panda_cases(configs, active=False)
    direct = DirectDAQP()
    pipeline = Pipeline()

    t_solve, t_direct, t_pipeline, diffs, pipe_diffs, pipe_jumps = [], [], [], [], [], []
    ok_solve: list[bool] = []
    ok_direct: list[bool] = []
    ok_pipeline: list[bool] = []
    certified = 0
    for case in active:
        t_solve.append(_median_time(partial(solve, *case, solver="daqp"), repeats))
        t_direct.append(_median_time(partial(direct, *case), repeats))
        t_pipeline.append(_median_time(partial(pipeline, *case), repeats))
        res, u_direct, u_pipe = solve(*case, solver="daqp"), direct(*case), pipeline(*case)
        certified += int(res.certified)
        diffs.append(float(np.abs(res.u - u_direct).max()))
        pipe_diffs.append(float(np.abs(res.u - u_pipe).max()))
        prob, H = res.problem, list(res.problem.healthy)
        pipe_jumps.append(float(np.linalg.norm(prob.J_H @ u_pipe[H] - prob.b)) - res.jump_norm)
        for u, ok in ((res.u, ok_solve), (u_direct, ok_direct), (u_pipe, ok_pipeline)):
            ok.append(metrics.check(prob.J_H, prob.b, prob.lb, prob.ub, u[H]).success)
    t_fast, t_cf, fast_flags = [], [], []
    for J, qd, locked, lim in free:
        t_fast.append(_median_time(partial(solve, J, qd, locked, lim, solver="daqp"), repeats))
        t_cf.append(_median_time(partial(ftqp.closed_form, J, qd, locked), repeats))
        fast_flags.append(bool(solve(J, qd, locked, lim, solver="daqp").fast_path))

    # All 7 single faults of one configuration, one after the other, per configuration.
    totals = []
    for c in range(configs):
        faults = active[7 * c : 7 * c + 7]

        def all_seven(faults=faults):
            for J, qd, locked, lim in faults:
                solve(J, qd, locked, lim, solver="daqp")

        totals.append(_median_time(all_seven, max(repeats // 4, 10)))

    breakdown = _profile(partial(solve, *active[0], solver="daqp"), 200 if quick else 1000)
    ratio_solve = float(np.median(t_solve) / np.median(t_direct))
    ratio_pipeline = float(np.median(t_solve) / np.median(t_pipeline))
    ratio_fast = float(np.median(t_fast) / np.median(t_cf))
    total_ms = float(np.median(totals) * 1e3)
    return {
        "cases_active": len(active),
        "cases_free": len(free),
        "solve_daqp_us": float(np.median(t_solve) * 1e6),
        "direct_daqp_us": float(np.median(t_direct) * 1e6),
        "solve_vs_daqp_direct": ratio_solve,
        "solve_vs_daqp_direct_ok": ratio_solve <= TARGETS["solve_vs_daqp_direct"],
        "max_difference_solve_vs_direct": float(max(diffs)),
        "success_solve": int(sum(ok_solve)),
        "success_direct": int(sum(ok_direct)),
        "certified_solve": certified,
        "pipeline_us": float(np.median(t_pipeline) * 1e6),
        "solve_vs_pipeline": ratio_pipeline,
        "solve_vs_pipeline_ok": ratio_pipeline <= TARGETS["solve_vs_pipeline"],
        "max_difference_solve_vs_pipeline": float(max(pipe_diffs)),
        "max_jump_excess_pipeline_mps": float(max(pipe_jumps)),
        "min_jump_excess_pipeline_mps": float(min(pipe_jumps)),
        "success_pipeline": int(sum(ok_pipeline)),
        "fast_path_us": float(np.median(t_fast) * 1e6),
        "closed_form_us": float(np.median(t_cf) * 1e6),
        "fast_path_taken": all(fast_flags),
        "fast_path_vs_closed_form": ratio_fast,
        "fast_path_vs_closed_form_ok": ratio_fast <= TARGETS["fast_path_vs_closed_form"],
        "panda_7_single_faults_ms": total_ms,
        "panda_7_single_faults_ok": total_ms < TARGETS["panda_7_single_faults_ms"],
        "panda_7_single_faults_target_ms": TARGETS["panda_7_single_faults_ms"],
        "profile_calls": 200 if quick else 1000,
        "profile": breakdown,
    }


LOOP_CONFIGS = 40
"""Configurations of ``--loop`` (7 single faults each, active limits)."""


def loop(kind: str, reps: int) -> int:
    """Call one side ``reps`` times on each of the ``7 * LOOP_CONFIGS`` faults (after 5 warm-up calls); the count."""
    cases = panda_cases(LOOP_CONFIGS, active=True)
    solve, _ = api()
    sides = {"solve": partial(solve, solver="daqp"), "direct": DirectDAQP(), "pipeline": Pipeline()}
    fn = sides[kind]
    for case in cases[:5]:
        fn(*case)
    for _ in range(reps):
        for case in cases:
            fn(*case)
    return reps * len(cases)


def main(argv=None) -> int:
    """Run :func:`measure` alone, print its figures and write ``benchmarks/results/overhead.json``."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m benchmarks.overhead", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 configurations, 30 calls per median")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "overhead.json")
    parser.add_argument("--loop", choices=("solve", "direct", "pipeline"),
                        help="only call this side, --reps times per fault (for an instruction count)")
    parser.add_argument("--reps", type=int, default=1, help="calls per fault with --loop")
    args = parser.parse_args(argv)
    if args.loop is not None:
        loop(args.loop, args.reps)
        return 0
    out = measure(quick=args.quick)
    figures = {k: v for k, v in out.items() if k != "profile"}
    atomic_write_text(args.out, json.dumps(figures, indent=2) + "\n")
    for key, value in figures.items():
        print(f"{key:42s} {value:.4g}" if isinstance(value, float) else f"{key:42s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

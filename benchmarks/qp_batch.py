"""``ftqp.solve_batch`` against a loop of ``ftqp.solve`` and against ``closed_form_batch``, and its cost growth.

Three measurements, each in one run, so that their ratios hold on a loaded machine:

1. Panda single faults at random configurations, 3-row (xyz) and 6-row
   tasks, limits as the solver comparison's ``some`` regime
   (:mod:`benchmarks.problems`): velocity limits, and on about 30 % of the
   problems a ``dqd_max`` of 0.7 ``max|u_cf|`` (an active bound), 1.5
   ``max|u_cf|`` on the others. ``solve_batch`` on the whole stack against
   ``ftqp.solve`` member by member on a subset; their agreement (jump norm
   within 1e-9 ``||b||``, ``u`` within 1e-7 ``max|u|``).
2. The same problems with every ``dqd_max`` at 1.5 ``max|u_cf|`` (no limit
   active): ``solve_batch`` against ``closed_form_batch`` on the same stack,
   with the per-member limits as one ``ftqp.BatchLimits`` of (B, n) arrays
   and as ``B`` ``ftqp.Limits`` objects (their answers bit for bit equal),
   one shared ``Limits``, and none; and how far apart the two answers are,
   in units of what floating point can tell (``cond(J_H) eps ||u||``), the
   most distant members against their exact answer in rational arithmetic.
3. Cost growth: planar snakes of 10..500 joints (xy task, one random locked
   joint, ``dqd_max`` of 0.7 ``max|u_cf|`` on every problem, so that every
   member needs the active-set method): seconds per solve for both, the
   exponents of a power law fitted on a log-log scale (over all n and over
   n >= 100), and a plot.

Timings are medians of calls taken in turns (A, B, A, B, ...). Targets (issue 14): at least 200,000 certified
answers/s and 20x the loop; within 3x of ``closed_form_batch`` with no limit active (per-member limits given as
one ``BatchLimits``; ``closed_form_limits_objects`` says the same of ``B`` ``Limits`` objects).

Run: ``python -m benchmarks.qp_batch`` (about 12 s on a quiet machine, a minute under heavy load) writes
``benchmarks/results/qp_batch.json`` and ``benchmarks/results/qp_batch_snakes.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import ftqp
from ftqp import models
from ftqp._output import atomic_savefig, atomic_write_text

from .problems import SOME_FRACTION, TIGHT_SOME, WIDE, snake

RESULTS = Path(__file__).resolve().parent / "results"
SNAKES = (10, 20, 50, 100, 200, 500)
TARGET_RATE = 2e5
TARGET_SPEEDUP = 20.0
TARGET_CLOSED_FORM = 3.0
JUMP_TOL, U_TOL = 1e-9, 1e-7


def timed_in_turns(fns: dict, repeats: int) -> dict:
    """Median seconds of each callable, called in turns ``repeats`` times after one untimed call each."""
    times: dict = {name: [] for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def stack(arm, rows: str, B: int, active_share: float, seed: int, q_range: float = 0.9):
    """``(J, qd, mask, limits)`` of ``B`` single faults, ``dqd_max`` active on about ``active_share`` of them."""
    rng = np.random.default_rng(seed)
    n = arm.n
    q_min = np.full(n, -np.pi) if arm.q_min is None else np.asarray(arm.q_min)
    q_max = np.full(n, np.pi) if arm.q_max is None else np.asarray(arm.q_max)
    centre, half = (q_min + q_max) / 2, q_range * (q_max - q_min) / 2
    v = np.ones(n) if arm.qd_max is None else np.asarray(arm.qd_max)
    q = rng.uniform(centre - half, centre + half, (B, n))
    qd = rng.uniform(-0.5 * v, 0.5 * v, (B, n))
    J = arm.jacobian(q, rows=rows)
    mask = np.zeros((B, n), dtype=bool)
    mask[np.arange(B), rng.integers(0, n, B)] = True
    u = ftqp.closed_form_batch(J, qd, mask).u
    u_max = np.maximum(np.abs(u).max(axis=1), 1e-12)
    factor = np.where(rng.random(B) < active_share, TIGHT_SOME, WIDE)
    # As benchmarks/problems.py: the arm's velocity limits, widened where the closed form would break them.
    v_max = np.maximum(v, WIDE * np.abs(qd + u))
    limits = [ftqp.Limits(qd_max=v_max[i], dqd_max=np.full(n, factor[i] * u_max[i])) for i in range(B)]
    return J, qd, mask, limits


def _loop(J, qd, mask, limits):
    return [ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), limits[i]) for i in range(J.shape[0])]


def agreement(res, singles, J, mask) -> dict:
    """Largest differences of ``solve_batch``'s members from ``ftqp.solve``'s answers, and the share within targets."""
    jump, du = [], []
    for i, one in enumerate(singles):
        b_norm = float(np.linalg.norm(res.lost_contribution[i]))
        rounding = 64 * np.finfo(float).eps * float(np.linalg.norm(J[i] * ~mask[i])) * float(np.abs(one.u).max())
        jump.append(abs(res.jump_norm[i] - one.jump_norm) / max(b_norm + rounding / JUMP_TOL, 1e-300))
        du.append(float(np.abs(res.u[i] - one.u).max()) / max(float(np.abs(one.u).max()), 1e-300))
    jump, du = np.array(jump), np.array(du)
    return {"max_jump_diff_rel_b": float(jump.max()), "max_u_diff_rel": float(du.max()),
            "agree_share": float(np.mean((jump <= JUMP_TOL) & (du <= U_TOL)))}


def panda(rows: str, B: int, loop_n: int, repeats: int) -> dict:
    """Measurement 1 on one task."""
    J, qd, mask, limits = stack(models.panda(), rows, B, SOME_FRACTION, seed=14)
    sub = slice(0, loop_n)
    t = timed_in_turns({
        "batch": lambda: ftqp.solve_batch(J, qd, mask, limits),
        "loop": lambda: _loop(J[sub], qd[sub], mask[sub], limits[sub]),
    }, repeats)
    res = ftqp.solve_batch(J, qd, mask, limits)
    singles = _loop(J[sub], qd[sub], mask[sub], limits[sub])
    batch_rate = res.certified.sum() / t["batch"]
    loop_rate = loop_n / t["loop"]
    return {"rows": rows, "members": B, "active_share": float(1 - res.fast_path.mean()),
            "certified_share": float(res.certified.mean()), "fell_back": int(res.fell_back.sum()),
            "mean_steps_active": float(res.iterations[~res.fast_path].mean()),
            "batch_per_s": float(batch_rate), "loop_per_s": float(loop_rate), "speedup": float(batch_rate / loop_rate),
            **agreement(res, singles, J[sub], mask[sub])}


def as_arrays(limits: list) -> ftqp.BatchLimits:
    """The stack's per-member ``Limits`` (velocity and ``dqd_max`` limits) as one ``BatchLimits`` of (B, n) arrays."""
    return ftqp.BatchLimits(qd_max=np.stack([lim.qd_max for lim in limits]),
                            dqd_max=np.stack([lim.dqd_max for lim in limits]))


def exact_closed_form(J: np.ndarray, qd: np.ndarray, locked: np.ndarray) -> np.ndarray | None:
    """``pinv(J_H) b`` (Eq. 56) of one member in exact rational arithmetic on its floats, rounded once.

    ``b = J_L qd_L`` exactly, then ``u_H = J_H^T (J_H J_H^T)^{-1} b`` by Gaussian elimination on fractions; None
    unless ``J_H`` (m x h) has full row rank ``m <= h``.
    """
    from fractions import Fraction

    healthy, lost = np.flatnonzero(~locked), np.flatnonzero(locked)
    A = [[Fraction(float(x)) for x in row] for row in J[:, healthy]]
    m, h = len(A), healthy.size
    if m > h:
        return None
    y = [sum((Fraction(float(J[r, k])) * Fraction(float(qd[k])) for k in lost), Fraction(0)) for r in range(m)]
    G = [[sum((a * c for a, c in zip(A[i], A[j], strict=True)), Fraction(0)) for j in range(m)] + [y[i]]
         for i in range(m)]
    for c in range(m):
        pivot = next((r for r in range(c, m) if G[r][c] != 0), None)
        if pivot is None:
            return None
        G[c], G[pivot] = G[pivot], G[c]
        for r in range(m):
            if r != c and G[r][c] != 0:
                f = G[r][c] / G[c][c]
                G[r] = [x - f * z for x, z in zip(G[r], G[c], strict=True)]
    z = [G[i][m] / G[i][i] for i in range(m)]
    u = np.zeros(J.shape[1])
    u[healthy] = [float(sum((A[i][k] * z[i] for i in range(m)), Fraction(0))) for k in range(h)]
    return u


def closed_form_accuracy(res_u, cf_u, J, qd, mask, worst: int = 5) -> dict:
    """How far apart ``solve_batch`` and ``closed_form_batch`` are, in the units of their accuracy.

    ``pinv(J_H) b`` computed in floating point is known to about ``cond(J_H) eps ||u||``: that is how much any
    backward-stable algorithm may be off (tests/test_mutants.py holds the fast path to 10 of it). The largest
    difference is reported as is, relative to ``||u||``, and in units of ``cond(J_H) eps ||u||``; the members
    of the ``worst`` largest ones are also compared with the exact answer (:func:`exact_closed_form`).
    """
    du = np.linalg.norm(res_u - cf_u, axis=1)
    u_norm = np.maximum(np.linalg.norm(cf_u, axis=1), 1e-300)
    h = mask.shape[1] - np.count_nonzero(mask, axis=1)
    cond = np.ones(len(du))
    for k in np.unique(h):  # the singular values of each J_H, its healthy columns gathered
        g = np.flatnonzero(h == k)
        cols = np.argsort(mask[g], axis=1, kind="stable")[:, :k]
        s = np.linalg.svd(np.take_along_axis(J[g], cols[:, None, :], axis=2), compute_uv=False)
        cond[g] = s[:, 0] / np.maximum(s[:, -1], 1e-300)
    unit = cond * np.finfo(float).eps
    scaled = du / (u_norm * unit)
    errors = {"solve_batch": [], "closed_form_batch": []}
    for i in np.lexsort((cond, scaled))[::-1][:worst]:  # where both agree to the bit, the worst conditioned
        exact = exact_closed_form(J[i], qd[i], mask[i])
        if exact is not None:
            for key, u in (("solve_batch", res_u[i]), ("closed_form_batch", cf_u[i])):
                errors[key].append(float(np.linalg.norm(u - exact) / (np.linalg.norm(exact) * unit[i])))
    i = int(np.argmax(du))
    return {"max_u_diff_vs_closed_form": float(du.max()), "max_u_diff_rel_u": float((du / u_norm).max()),
            "max_u_diff_cond_eps": float(scaled.max()), "worst_member": {"u_norm": float(u_norm[i]),
                                                                         "cond_J_H": float(cond[i])},
            "max_cond_J_H": float(cond.max()),
            "exact_error_cond_eps": {key: max(v) if v else None for key, v in errors.items()}}


def no_limit(rows: str, B: int, repeats: int) -> dict:
    """Measurement 2 on one task: per-member limits (``Limits`` objects and one ``BatchLimits``), one shared set
    of limits, and none."""
    arm = models.panda()
    J, qd, mask, limits = stack(arm, rows, B, 0.0, seed=15)
    arrays = as_arrays(limits)
    shared = ftqp.Limits(qd_max=np.full(7, 1e3), dqd_max=1e3)
    t = timed_in_turns({
        "closed_form_batch": lambda: ftqp.closed_form_batch(J, qd, mask),
        "per_member": lambda: ftqp.solve_batch(J, qd, mask, limits),
        "per_member_arrays": lambda: ftqp.solve_batch(J, qd, mask, arrays),
        "shared": lambda: ftqp.solve_batch(J, qd, mask, shared),
        "none": lambda: ftqp.solve_batch(J, qd, mask),
    }, repeats)
    res = ftqp.solve_batch(J, qd, mask, limits)
    same = ftqp.solve_batch(J, qd, mask, arrays)
    cf = ftqp.closed_form_batch(J, qd, mask)
    return {"rows": rows, "members": B, "fast_path_share": float(res.fast_path.mean()),
            "arrays_bit_identical": bool(np.array_equal(res.u, same.u) and np.array_equal(res.active, same.active)),
            **closed_form_accuracy(res.u, cf.u, J, qd, mask),
            "closed_form_per_s": B / t["closed_form_batch"],
            **{f"ratio_{k}": t[k] / t["closed_form_batch"] for k in ("per_member", "per_member_arrays", "shared",
                                                                      "none")}}


def snakes(ns, batch_members: int, loop_members: int, repeats: int) -> dict:
    """Measurement 3: seconds per solve against the number of joints, and the fitted exponents.

    ``batch_members`` per stack (the batch's fixed cost per step is shared by its members), the first
    ``loop_members`` of them through ``ftqp.solve`` (its time varies much from member to member).
    """
    rows = []
    for n in ns:
        B = batch_members
        J, qd, mask, limits = stack(snake(n), "xy", B, 1.0, seed=n)
        k = min(B, loop_members)
        t = timed_in_turns({
            "batch": lambda: ftqp.solve_batch(J, qd, mask, limits),  # noqa: B023 (timed at once)
            "loop": lambda: _loop(J[:k], qd[:k], mask[:k], limits[:k]),  # noqa: B023
        }, repeats)
        res = ftqp.solve_batch(J, qd, mask, limits)
        rows.append({"n": n, "members": B, "loop_members": k, "batch_s": t["batch"] / B, "solve_s": t["loop"] / k,
                     "certified_share": float(res.certified.mean()), "fell_back": int(res.fell_back.sum()),
                     "mean_steps": float(res.iterations.mean()),
                     "mean_active": float(np.abs(res.active).sum(axis=1).mean())})
    long_chains = sum(r["n"] >= 100 for r in rows) >= 2
    return {"rows": rows, "exponents": exponents(rows), "exponents_from_100": exponents(rows, 100) if long_chains
            else None}


def exponents(rows: list, n_min: int = 0) -> dict:
    """Slopes ``k`` of ``log(value) = k log(n) + c``, least squares over the rows with ``n >= n_min``."""
    kept = [r for r in rows if r["n"] >= n_min]
    n = np.log([r["n"] for r in kept])
    return {key: float(np.polyfit(n, np.log([r[key] for r in kept]), 1)[0]) for key in ("batch_s", "solve_s",
                                                                                          "mean_steps")}


def plot(growth: dict, path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot()
    n = np.array([r["n"] for r in growth["rows"]])
    for key, label, style in (("solve_s", "ftqp.solve, one call per problem", "o-"),
                              ("batch_s", "ftqp.solve_batch, per member", "s-")):
        y = np.array([r[key] for r in growth["rows"]])
        ax.loglog(n, y * 1e6, style, label=f"{label} (slope {growth['exponents'][key]:.2f})")
    ax.set_xlabel("joints n (planar snake, xy task, one locked joint)")
    ax.set_ylabel("time per solve (µs)")
    ax.set_title("Limit-aware QP: cost growth (dqd_max active on every problem)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    return path


def markdown(out: dict) -> str:
    lines = ["| task | members | active | batch certified/s | loop of ftqp.solve /s | speedup | fell back | "
             "agreement | max jump diff / ||b|| | max u diff |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["panda"]:
        lines.append(f"| {r['rows']} | {r['members']} | {r['active_share']:.0%} | {r['batch_per_s']:,.0f} | "
                     f"{r['loop_per_s']:,.0f} | {r['speedup']:.0f}x | {r['fell_back']} | {r['agree_share']:.1%} | "
                     f"{r['max_jump_diff_rel_b']:.1e} | {r['max_u_diff_rel']:.1e} |")
    lines += ["", "| task (no limit active) | closed_form_batch /s | solve_batch, one BatchLimits | B Limits objects | "
              "shared limits | no limits | max u diff | / ||u|| | / (cond(J_H) eps ||u||) | exact error (solve_batch, "
              "closed_form_batch) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["no_limit"]:
        exact = r["exact_error_cond_eps"]
        lines.append(f"| {r['rows']} | {r['closed_form_per_s']:,.0f} | {r['ratio_per_member_arrays']:.2f}x | "
                     f"{r['ratio_per_member']:.2f}x | {r['ratio_shared']:.2f}x | {r['ratio_none']:.2f}x | "
                     f"{r['max_u_diff_vs_closed_form']:.1e} | {r['max_u_diff_rel_u']:.1e} | "
                     f"{r['max_u_diff_cond_eps']:.2f} | {_pair(exact)} |")
    lines += ["", "| snake n | ftqp.solve (µs) | solve_batch (µs/member) | mean steps | mean active bounds |",
              "|---|---|---|---|---|"]
    for r in out["snakes"]["rows"]:
        lines.append(f"| {r['n']} | {r['solve_s'] * 1e6:,.0f} | {r['batch_s'] * 1e6:,.1f} | {r['mean_steps']:.1f} | "
                     f"{r['mean_active']:.1f} |")
    for e, over in ((out["snakes"]["exponents"], "all n"), (out["snakes"]["exponents_from_100"], "n >= 100")):
        if e is None:
            continue
        lines.append(f"\nFitted exponents over {over} (time ~ n^k): ftqp.solve {e['solve_s']:.2f}, solve_batch "
                     f"{e['batch_s']:.2f}; active-set steps {e['mean_steps']:.2f}.")
    return "\n".join(lines)


def _pair(exact: dict) -> str:
    return ", ".join("-" if v is None else f"{v:.2f}" for v in exact.values())


def run(quick: bool = False) -> dict:
    B, loop_n, repeats = (4000, 100, 3) if quick else (20000, 400, 5)
    out = {"panda": [panda(rows, B, loop_n, repeats) for rows in ("xyz", "full")],
           "no_limit": [no_limit(rows, B, 3 * repeats) for rows in ("xyz", "full")],  # short calls: more turns
           "snakes": snakes(SNAKES[:4] if quick else SNAKES, 100 if quick else 300, 10 if quick else 30,
                            1 if quick else 3)}
    out["targets"] = {
        "rate": all(r["batch_per_s"] >= TARGET_RATE for r in out["panda"]),
        "speedup": all(r["speedup"] >= TARGET_SPEEDUP for r in out["panda"]),
        "agreement": all(r["agree_share"] == 1.0 for r in out["panda"]),
        "closed_form": all(r["ratio_per_member_arrays"] <= TARGET_CLOSED_FORM for r in out["no_limit"]),
        "closed_form_limits_objects": all(r["ratio_per_member"] <= TARGET_CLOSED_FORM for r in out["no_limit"]),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.qp_batch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller stacks, snakes up to 100 joints")
    parser.add_argument("--out", type=Path, default=RESULTS, help="directory of qp_batch.json and the plot")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    out = run(args.quick)
    out["seconds"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "qp_batch.json", json.dumps(out, indent=1) + "\n")
    plot(out["snakes"], args.out / "qp_batch_snakes.png")
    print(markdown(out))
    print(f"\ntargets: {out['targets']}  ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

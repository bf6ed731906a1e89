"""qpbenchmark's figures beside ``ftqp bench``'s raw ones on the same problems (issue 16).

Reads the results that ``python -m benchmarks.qpbenchmark_set run`` wrote
(``benchmarks/results/qpbenchmark/<sizes>/results.csv``), solves the same
faults with :func:`benchmarks.run.run_solvers` in the ``raw`` setting
(``polish=False``, cold starts, one call each) on the backends qpbenchmark
ran, and writes a Markdown table, ``crosscheck.md``, beside the results::

    FTQP_QPBENCHMARK_SIZES=quick python -m benchmarks.qpbenchmark_crosscheck

Per backend: qpbenchmark's success rate (``high_accuracy``: primal, dual
residuals and duality gap below 1e-9, absolute) on the stage-1 and stage-2
QPs and on both stages of a fault; qpbenchmark's shifted geometric mean of
runtimes (seconds, shift 10, unfound solves at the 10 s limit); the same runtimes
in ftqp's convention (per fault, stage 1 + stage 2, microseconds, shift 10,
failures at 0.1 s); and ``ftqp bench``'s raw success rate and shifted
geometric mean.
"""

from __future__ import annotations

import numpy as np
import pandas

from ftqp._output import atomic_write_text

from . import metrics
from . import run as solver_run
from .main import TIME_LIMIT_US
from .problems import generate
from .qpbenchmark_set import RESULTS, qp_name, sizes_from_environment

SETTINGS = "high_accuracy"
TOLERANCE = 1e-9
"""qpbenchmark's ``high_accuracy`` tolerance on primal and dual residuals and duality gap."""
TIME_LIMIT_S = 10.0
"""qpbenchmark's time limit (the runtime a failure counts for)."""


def _normalised(values: dict[str, np.ndarray], shift: float) -> dict[str, float]:
    sgm = {k: metrics.shifted_geometric_mean(v, shift) for k, v in values.items()}
    best = min(sgm.values())
    return {k: v / best for k, v in sgm.items()}


def qpbenchmark_figures(df: pandas.DataFrame, faults) -> dict[str, dict[str, float]]:
    """Per solver: qpbenchmark's success rates (stage 1, stage 2, both) and shifted geometric means."""
    df = df[df["settings"] == SETTINGS].set_index(["solver", "problem"])
    ok = (
        df["found"]
        & (df["primal_residual"] < TOLERANCE)
        & (df["dual_residual"] < TOLERANCE)
        & (df["duality_gap"] < TOLERANCE)
    )
    solvers = sorted(set(df.index.get_level_values(0)))
    out, sgm_s, sgm_us = {}, {}, {}
    for s in solvers:
        s1 = np.array([bool(ok[(s, qp_name(p, 1))]) for p in faults])
        s2 = np.array([bool(ok[(s, qp_name(p, 2))]) for p in faults])
        t1 = np.array([df.loc[(s, qp_name(p, 1)), "runtime"] for p in faults])
        t2 = np.array([df.loc[(s, qp_name(p, 2)), "runtime"] for p in faults])
        f1 = np.array([bool(df.loc[(s, qp_name(p, 1)), "found"]) for p in faults])
        f2 = np.array([bool(df.loc[(s, qp_name(p, 2)), "found"]) for p in faults])
        # qpbenchmark's report counts a solve at the time limit when nothing was found (not when it was invalid).
        runtimes = np.r_[np.where(f1, t1, TIME_LIMIT_S), np.where(f2, t2, TIME_LIMIT_S)]
        sgm_s[s] = runtimes
        sgm_us[s] = np.where(s1 & s2, (t1 + t2) * 1e6, TIME_LIMIT_US)
        out[s] = {"stage1": 100 * s1.mean(), "stage2": 100 * s2.mean(), "both": 100 * (s1 & s2).mean(),
                  "ok": dict(zip((p.name for p in faults), s1 & s2, strict=True))}
    for s, v in _normalised(sgm_s, 10.0).items():
        out[s]["sgm_s"] = v
    for s, v in _normalised(sgm_us, metrics.SHIFT).items():
        out[s]["sgm_us"] = v
    return out


def table(qpb: dict, ftqp_raw: dict) -> str:
    head = (
        "| backend | qpbenchmark success, stage 1 (%) | stage 2 (%) | both stages (%) "
        "| qpbenchmark shifted geo. mean (s, shift 10) | same runtimes, ftqp's convention (µs, shift 10) "
        "| ftqp bench raw success (%) | ftqp bench raw shifted geo. mean |\n|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for s in sorted(qpb, key=lambda k: ftqp_raw[k]["sgm"]):
        q, f = qpb[s], ftqp_raw[s]
        rows.append(
            f"| {s} | {q['stage1']:.1f} | {q['stage2']:.1f} | {q['both']:.1f} | {q['sgm_s']:.2f} | {q['sgm_us']:.2f} "
            f"| {f['success_rate']:.1f} | {f['sgm']:.2f} |"
        )
    return head + "\n".join(rows) + "\n"


def disagreements(qpb: dict, rows: list[dict], faults) -> str:
    """Faults that one tool counts as solved and the other not, per backend and family."""
    family = {p.name: p.family for p in faults}
    counts: dict[tuple[str, str], list[int]] = {}
    for r in rows:
        q = bool(qpb[r["solver"]]["ok"][r["problem"]])
        if q != bool(r["success"]):
            c = counts.setdefault((r["solver"], family[r["problem"]]), [0, 0])
            c[0 if q else 1] += 1
    lines = ["| backend | family | solved for qpbenchmark only | solved for ftqp bench only |", "|---|---|---|---|"]
    lines += [f"| {s} | {f} | {a} | {b} |" for (s, f), (a, b) in sorted(counts.items())]
    return "\n".join(lines) + "\n"


def main() -> None:
    key, sizes = sizes_from_environment()
    out = RESULTS / key
    df = pandas.read_csv(out / "results.csv")
    faults = generate(sizes)
    qpb = qpbenchmark_figures(df, faults)
    rows = solver_run.run_solvers(faults, list(qpb), settings=("raw",), repeats=1, progress=False)
    rows = [r for r in rows if r["start"] == "cold"]
    ftqp_raw = {r["solver"]: r for r in solver_run.summarise(rows, TIME_LIMIT_US)}
    text = table(qpb, ftqp_raw) + "\n" + disagreements(qpb, rows, faults)
    atomic_write_text(out / "crosscheck.md", text)
    print(text)


if __name__ == "__main__":
    main()

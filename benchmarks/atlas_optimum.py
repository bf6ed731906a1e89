"""Optimally fault-tolerant configurations of the built-in 7-joint arms (docs/atlas.md).

For each arm and task (6-row ``full`` and 3-row ``xyz``, base frame), the largest
worst-case relative manipulability over single faults that
:func:`ftqp.atlas.optimum.optimal_configuration` finds, against the bound
``sqrt((n - m) / n)``, with the configuration (rad and degrees), the active faults
and the first-order (KKT) residual. Each result is checked independently: its
per-fault values are recomputed with ftqp's scalar ``relative_manipulability``
(``scalar_max_difference``). Also:

- the Panda 6-row search with more seeds, and without joint limits (``panda_no_limits``:
  the same DH table on the box [-pi, pi]^7), which tells whether the limits bind;
- iiwa7 and PA-10, 6-row, over the six faults other than the elbow (joint 4), whose
  fault leaves a singular J_H at every configuration;
- with the ``urdf`` extra, URDF arms (``ftqp.models.robot``): Kinova Gen3 and xArm 7;
- an upper bound on the Panda's 6-row worst case from its spherical shoulder
  (:func:`shoulder_bound`);
- where an optimum is near-singular (manipulability under 1 % of the arm's median over
  the joint box), the search again with a floor of 10 % of that median.

Writes ``benchmarks/results/atlas_optimum.json``.

    python -m benchmarks.atlas_optimum [--samples N] [--starts K] [--refine R] [--seeds S]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import ftqp
from ftqp import models
from ftqp._output import atomic_write_text
from ftqp.atlas import Sampler, sample
from ftqp.atlas.kernels import null_space_qr
from ftqp.atlas.optimum import optimal_configuration
from ftqp.errors import FtqpError

OUT = Path(__file__).resolve().parent / "results" / "atlas_optimum.json"
NOT_ELBOW = (0, 1, 2, 4, 5, 6)
URDF_ARMS = ("gen3", "xarm7")
SINGULAR = 1e-2
"""An optimum whose manipulability is below this fraction of the arm's median is near-singular..."""
FLOOR = 0.1
"""...and is searched again with ``min_manipulability`` this fraction of the median."""


def panda_no_limits() -> ftqp.DHArm:
    """The Panda's DH table without its joint limits (every joint on [-pi, pi])."""
    p = models.panda()
    return ftqp.DHArm(p.a, p.alpha, p.d, p.offset, convention=p.convention, base=p.base, tool=p.tool,
                      name="panda_no_limits")


def cases(seeds: int):
    """(label, arm factory, rows, faults or None, seed) of every search."""
    out = [(name, lambda name=name: models.get(name), rows, None, 0)
           for name in ("panda", "iiwa7", "pa10") for rows in ("full", "xyz")]
    out += [("panda", models.panda, "full", None, seed) for seed in range(1, seeds)]
    out += [("panda_no_limits", panda_no_limits, "full", None, 0)]
    out += [(name, lambda name=name: models.get(name), "full", NOT_ELBOW, 0) for name in ("iiwa7", "pa10")]
    try:
        from ftqp.arms.robots import robot

        for name in URDF_ARMS:
            robot(name)
            out += [(name, lambda name=name: robot(name), rows, None, 0) for rows in ("full", "xyz")]
    except FtqpError as exc:  # the urdf extra is missing: DH arms only
        print(f"URDF arms left out: {exc}", flush=True)
    return out


def median_manipulability(arm, rows, count: int = 20_000) -> float:
    """Median ``sqrt(det(J J^T))`` over uniform samples of the joint box (task units)."""
    q = sample(Sampler.UNIFORM, arm, count, 0, 0, count)
    J = arm.jacobian(q, rows=rows)
    return float(np.median(np.sqrt(np.abs(np.linalg.det(J @ np.swapaxes(J, 1, 2))))))


def search(arm, label, rows, faults, seed, floor, median, args) -> dict:
    """One search, its independent check with the scalar measure, as a JSON row (joints 1-based)."""
    t0 = time.perf_counter()
    r = optimal_configuration(arm, rows=rows, samples=args.samples, starts=args.starts, refine=args.refine,
                              seed=seed, faults=faults, min_manipulability=floor)
    seconds = time.perf_counter() - t0
    J = arm.jacobian(r.q, rows=rows)
    scalar = np.array([ftqp.relative_manipulability(J, [k]) for k in range(arm.n)])
    print(f"{label:16} {rows:4} faults {''.join(str(k + 1) for k in r.faults):7} seed {seed} floor "
          f"{floor / median:.1f} x median: worst {r.worst:.6f} (samples {r.sampled:.4f}, bound {r.bound:.4f}), "
          f"active {[k + 1 for k in r.active]}, KKT {r.stationarity:.1e}, manipulability "
          f"{r.manipulability / median:.2g} x median, q = [{', '.join(f'{v:.2f}' for v in np.rad2deg(r.q))}] deg, "
          f"{seconds:.0f} s", flush=True)
    return {"arm": label, "rows": rows, "faults": [k + 1 for k in r.faults], "seed": seed,
            "min_manipulability": floor, "median_manipulability": median, "worst": r.worst, "sampled": r.sampled,
            "bound": r.bound, "q_rad": r.q.tolist(), "q_deg": np.rad2deg(r.q).tolist(),
            "per_fault": r.per_fault.tolist(), "active": [k + 1 for k in r.active], "stationarity": r.stationarity,
            "scalar_max_difference": float(np.abs(scalar - r.per_fault).max()), "manipulability": r.manipulability,
            "samples": r.samples, "starts": args.starts, "refined": args.refine, "seconds": seconds}


def shoulder_bound(arm, grid: int = 120) -> dict:
    """An upper bound on the 6-row worst case of an arm whose joints 1-3 meet at a point (docs/atlas.md).

    With a spherical shoulder the self-motion's distal part ``z_4..z_7 = s b`` has a
    unit direction ``b`` fixed by ``q4, q5, q6``; ``t <= s min_k |b_k|`` and
    ``3 t^2 <= 1 - s^2`` give ``t^2 <= B^2 / (1 + 3 B^2)``, ``B = min_k |b_k|``,
    maximised here over a ``grid^3`` grid of ``q4, q5, q6`` within the limits.
    """
    lo, hi = arm.q_min, arm.q_max
    axes = [np.linspace(lo[j], hi[j], grid) for j in (3, 4, 5)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    best, at, spread = 0.0, None, 0.0
    for start in range(0, G.shape[0], 1 << 16):
        part = G[start:start + (1 << 16)]
        q = np.zeros((part.shape[0], arm.n))
        q[:, 1] = 0.3  # off the shoulder singularity q2 = 0, where joints 1 and 3 align
        q[:, 3:6] = part
        q_moved = q.copy()
        q_moved[:, :3] = (0.7, -0.4, 1.1)  # the direction b must not depend on q1..q3
        (d, Z), (d_moved, Z_moved) = (null_space_qr(arm.jacobian(x)) for x in (q, q_moved))
        # Where J is singular the null space is not a line and rel_k is undefined: left out.
        regular = np.minimum(np.prod(np.abs(d), axis=1), np.prod(np.abs(d_moved), axis=1)) > 1e-9
        b, b_moved = np.abs(Z[regular, 3:, 0]), np.abs(Z_moved[regular, 3:, 0])
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        b_moved /= np.linalg.norm(b_moved, axis=1, keepdims=True)
        spread = max(spread, float(np.abs(b - b_moved).max()))
        part = part[regular]
        B = b.min(axis=1)
        f = np.sqrt(B**2 / (1 + 3 * B**2))
        i = int(np.argmax(f))
        if f[i] > best:
            best, at = float(f[i]), part[i]
    print(f"{arm.name} shoulder bound on a {grid}^3 grid: {best:.4f} at q4..q6 = {np.rad2deg(at).round(2)} deg "
          f"(b independent of q1..q3 to {spread:.1e})", flush=True)
    return {"arm": arm.name, "grid": grid, "bound": best, "q456_deg": np.rad2deg(at).tolist(),
            "direction_spread": spread}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200_000)
    p.add_argument("--starts", type=int, default=500)
    p.add_argument("--refine", type=int, default=12)
    p.add_argument("--seeds", type=int, default=3, help="Panda 6-row searches with seeds 0..S-1")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    rows_out = []
    for label, factory, rows, faults, seed in cases(args.seeds):
        arm = factory()
        median = median_manipulability(arm, rows)
        floor = 0.0
        while True:
            row = search(arm, label, rows, faults, seed, floor, median, args)
            rows_out.append(row)
            # At a near-singular optimum (a ratio of vanishing determinants), search again with a floor.
            if floor or row["manipulability"] >= SINGULAR * median:
                break
            floor = FLOOR * median
    result = {"searches": rows_out, "panda_shoulder_bound": shoulder_bound(models.panda())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""DAQP's hierarchical mode weighs each soft row's residual by the row's norm: a reproducer (docs/qp.md).

``daqp.solve(H, f, A, bupper, blower, sense, break_points)`` with ``H = None``
solves a hierarchy: the rows of the first level hold exactly, each later level
is soft (its violation as small as possible, given the levels above), and
last comes ``min ||x||``. With the task rows ``A x = b`` as a soft level one
expects the least-squares solution ``min ||A x - b||``. DAQP normalises every
constraint row first, so the soft level minimises
``sum_i ((a_i^T x - b_i) / ||a_i||)^2`` instead: the solution of a different
least-squares problem whenever the rows' norms differ.

:func:`minimal` is the smallest case (numpy and daqp only): one variable, rows
``[1]`` and ``[10]``, ``b = (1, 0)``. Least squares gives ``x = 1/101``; DAQP
gives ``x = 1/2``, the minimum of ``(x - 1)^2 + x^2``.

Two ways around it, both measured by :func:`panda` on every single fault of
the Panda at random configurations with active limits:

- rotate the rows by an orthogonal ``Q`` to equal norms first (``Q A x = Q b``
  has the same least-squares objective; :func:`equal_norm_rotation`);
- keep the residual as variables, ``x = (u, w)``: hard rows ``J_H u - w = b``
  and the box, soft rows ``w = 0`` (unit vectors, so no weighting), which is
  what ftqp does (:meth:`ftqp.backends.daqp_backend.DAQPBackend.solve_lexicographic`).

Run from the repository's root::

    python -m benchmarks.daqp_soft_rows            # 120 configurations, 840 faults
    python -m benchmarks.daqp_soft_rows --configs 20
"""

from __future__ import annotations

import argparse
import math
import time
from ctypes import c_int

import numpy as np


def _hierarchical(A, upper, lower, sense, break_points):
    import daqp

    x, _, flag, _info = daqp.solve(None, None, np.ascontiguousarray(A), upper, lower, sense, break_points)
    return np.asarray(x), int(flag)


def minimal() -> dict:
    """One variable, soft rows ``[1] x = 1`` and ``[10] x = 0`` under a hard box ``|x| <= 10``."""
    A, b = np.array([[1.0], [10.0]]), np.array([1.0, 0.0])
    x, flag = _hierarchical(A, np.array([10.0, *b]), np.array([-10.0, *b]), np.zeros(3, dtype=c_int),
                            np.array([1, 3], dtype=c_int))
    # Residual variables: x = (u, w1, w2); hard u - w1 = 1, 10 u - w2 = 0; soft w = 0.
    R = np.array([[1.0, -1.0, 0.0], [10.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    big = 1e30
    upper = np.array([10.0, big, big, *b, 0.0, 0.0])
    lower = np.array([-10.0, -big, -big, *b, 0.0, 0.0])
    sense = np.zeros(7, dtype=c_int)
    sense[3:5] = 5
    x_res, flag_res = _hierarchical(R, upper, lower, sense, np.array([5, 7], dtype=c_int))
    return {"least_squares": float(np.linalg.lstsq(A, b, rcond=None)[0][0]), "soft_rows": float(x[0]),
            "soft_rows_exitflag": flag, "residual_variables": float(x_res[0]), "residual_variables_exitflag": flag_res}


def equal_norm_rotation(A: np.ndarray) -> np.ndarray:
    """An orthogonal ``Q`` with ``Q A``'s rows all of norm ``sqrt(tr(A A^T) / m)`` (Schur-Horn).

    ``m - 1`` plane rotations of the Gram matrix ``A A^T``, each setting one
    more diagonal entry to the mean (the constructive proof, as in Davies and
    Higham, BIT 40, 2000).
    """
    m = A.shape[0]
    G = A @ A.T
    Q = np.eye(m)
    mean = float(np.trace(G)) / m
    todo = set(range(m))
    for _ in range(m - 1):
        d = np.diag(G)
        i = min(todo, key=lambda k: d[k])
        j = max(todo, key=lambda k: d[k])
        if d[j] - d[i] <= 1e-14 * mean:
            break
        # (d_j - mean) t^2 + 2 g t + (d_i - mean) = 0 for t = tan(angle); its roots have opposite signs.
        a, g, c0 = d[j] - mean, G[i, j], d[i] - mean
        q = -(g + math.copysign(math.sqrt(g * g - a * c0), g))
        t = c0 / q
        c = 1.0 / math.sqrt(1.0 + t * t)
        R = np.eye(m)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, c * t, -c * t, c
        G, Q = R @ G @ R.T, R @ Q
        todo.discard(i)
    return Q


def _soft_rows(J, b, lb, ub, Q=None):
    m, h = J.shape
    if Q is not None:
        J, b = Q @ J, Q @ b
    upper = np.concatenate([np.minimum(ub, 1e30), b])
    lower = np.concatenate([np.maximum(lb, -1e30), b])
    return _hierarchical(J, upper, lower, np.zeros(h + m, dtype=c_int), np.array([h, h + m], dtype=c_int))[0]


def _residual_variables(J, b, lb, ub):
    from ftqp.backends import registry

    out = registry.get("daqp").solve_lexicographic(J, b, lb, ub)
    return out.x[: J.shape[1]]


FORMULATIONS = {
    "soft rows J_H u = b": lambda J, b, lb, ub: _soft_rows(J, b, lb, ub),
    "rows rotated to equal norms": lambda J, b, lb, ub: _soft_rows(J, b, lb, ub, equal_norm_rotation(J)),
    "residual variables (ftqp)": _residual_variables,
}


def panda(configs: int = 120, seed: int = 7) -> dict:
    """Each formulation on every single fault of the Panda (xyz rows, active limits), against ftqp's answer.

    Problems normalised as ftqp normalises them (:mod:`ftqp.qp.scaling`).
    ``worse_jump`` counts answers whose jump exceeds ftqp's certified one by
    more than ``1e-6 ||b||``; ``within_1e-5`` those within ``1e-5 (1 +
    max|u|)`` of ftqp's ``u``; ``median_us`` is the median time of one call
    (same run, interleaved).
    """
    import ftqp
    from ftqp.qp.scaling import Scaling

    from .overhead import panda_cases

    rows = {name: {"worse_jump": 0, "within_1e-5": 0, "times": []} for name in FORMULATIONS}
    cases = panda_cases(configs, seed=seed, active=True)
    for case in cases:
        res = ftqp.solve(*case)
        prob = res.problem
        scaling = Scaling.of(prob.J_H, prob.b, prob.lb, prob.ub)
        J, b, lb, ub = scaling.problem(prob.J_H, prob.b, prob.lb, prob.ub)
        u_ref = res.u_healthy / scaling.velocity
        jump_ref = float(np.linalg.norm(J @ u_ref - b))
        for name, solve in FORMULATIONS.items():
            t = time.perf_counter()
            u = solve(J, b, lb, ub)
            rows[name]["times"].append(time.perf_counter() - t)
            u = np.clip(u, lb, ub)
            if np.linalg.norm(J @ u - b) > jump_ref + 1e-6 * np.linalg.norm(b):
                rows[name]["worse_jump"] += 1
            if np.max(np.abs(u - u_ref)) <= 1e-5 * (1.0 + np.max(np.abs(u_ref))):
                rows[name]["within_1e-5"] += 1
    for row in rows.values():
        row["median_us"] = float(np.median(row.pop("times")) * 1e6)
    return {"faults": len(cases), "formulations": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.daqp_soft_rows", description=__doc__.split("\n")[0])
    parser.add_argument("--configs", type=int, default=120, help="Panda configurations (7 faults each)")
    args = parser.parse_args(argv)
    small = minimal()
    print(f"minimal case: least squares x = {small['least_squares']:.6g}; DAQP soft rows x = {small['soft_rows']:.6g}"
          f" (exit flag {small['soft_rows_exitflag']}); residual variables x = {small['residual_variables']:.6g}")
    out = panda(args.configs)
    print(f"Panda, {out['faults']} single faults with active limits (against ftqp's certified answer):")
    print(f"  {'formulation':30s} {'jump worse':>10s} {'u within 1e-5':>14s} {'median us':>10s}")
    for name, row in out["formulations"].items():
        print(f"  {name:30s} {row['worse_jump']:10d} {row['within_1e-5']:14d} {row['median_us']:10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

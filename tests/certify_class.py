"""The class on which kkt.certify once refused optimal answers: ill-conditioned ``J_H``, boxes tiny to wide.

A seeded generator (:func:`make`) and the points offered to :func:`ftqp.qp.kkt.certify` for each problem
(:func:`points`): the brute-force lexicographic optimum (tests/reference.py), which it must accept, every
other feasible face point of the box and the optimum moved by a step of a few sizes, which it may accept
only where :func:`tests.adversarial.judge` finds them optimal too. docs/testing.md quotes the counts of

    python -m tests.certify_class --cases 2000
"""

from __future__ import annotations

import argparse
import itertools
import sys
from dataclasses import dataclass

import numpy as np

from ftqp.qp import kkt

from . import adversarial, reference
from .cases import _with_condition

COND = (0.0, 10.0)
"""log10 of cond(J_H)."""
BOX = (-12.0, 0.0)
"""log10 of a joint's box width over the velocity scale ``||b|| / ||J_H||_F``."""


@dataclass(frozen=True)
class Problem:
    seed: int
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    cond: float
    widths: np.ndarray
    """Each joint's box width over the velocity scale."""


def make(seed: int) -> Problem:
    """One problem: ``m`` in 1..4, ``h`` in 2..6, the box widths of the joints all alike, each its own, or half
    tiny and half wide; some boxes exclude ``u = 0``, some are a point (``lb == ub``)."""
    rng = np.random.default_rng([20261215, seed])
    m, h = int(rng.integers(1, 5)), int(rng.integers(2, 7))
    cond = 10.0 ** rng.uniform(*COND)
    A = _with_condition(rng, m, h, cond) * 10.0 ** rng.uniform(-3, 3)
    b = rng.standard_normal(m)
    b *= 10.0 ** rng.uniform(-3, 3) / np.linalg.norm(b)
    scale = np.linalg.norm(b) / np.linalg.norm(A)
    mode = int(rng.integers(3))
    if mode == 0:
        exponents = np.full(h, rng.uniform(*BOX))
    elif mode == 1:
        exponents = rng.uniform(*BOX, h)
    else:
        exponents = np.where(rng.random(h) < 0.5, rng.uniform(BOX[0], -6, h), rng.uniform(-2, BOX[1], h))
    widths = 10.0**exponents
    lb = -widths * rng.uniform(0.0, 1.0, h) * scale
    ub = lb + widths * scale
    shifted = rng.random(h) < 0.15  # a box that excludes u = 0
    lb[shifted] += widths[shifted] * scale * rng.choice([-3.0, 3.0], int(shifted.sum()))
    ub[shifted] = lb[shifted] + widths[shifted] * scale
    point = rng.random(h) < 0.05
    ub[point] = lb[point]
    return Problem(seed, A, b, lb, ub, cond, widths)


def _faces(p: Problem) -> list[np.ndarray]:
    tol = reference.rank_tol(p.A)
    out = []
    for face in itertools.product(*reference._face_states(p.lb, p.ub)):
        u = reference._face_point(p.A, p.b, p.lb, p.ub, np.array(face), tol)
        if u is not None:
            out.append(u)
    return out


def points(p: Problem, ref) -> list[tuple[str, np.ndarray]]:
    """``(kind, u)``: the optimum (``"optimum"``), the other feasible face points (``"face"``), and the optimum
    moved inside the box along one joint by 1e-2, 1e-4 and 1e-6 of its room (``"moved"``)."""
    out = [("optimum", ref.u)]
    out += [("face", u) for u in _faces(p) if np.abs(u - ref.u).max() > 0]
    rng = np.random.default_rng([7, p.seed])
    for k in range(p.A.shape[1]):
        room = max(ref.u[k] - p.lb[k], p.ub[k] - ref.u[k])
        if room <= 0:
            continue
        sign = 1.0 if p.ub[k] - ref.u[k] >= ref.u[k] - p.lb[k] else -1.0
        for frac in (1e-2, 1e-4, 1e-6):
            u = ref.u.copy()
            u[k] += sign * frac * room * rng.uniform(0.5, 1.0)
            out.append(("moved", np.clip(u, p.lb, p.ub)))
    return out


@dataclass
class Counts:
    problems: int = 0
    optima: int = 0
    false_negatives: int = 0
    accepted_wrong: int = 0
    """Points accepted that the judge finds worse than the optimum (false positives)."""
    offered: int = 0
    accepted: int = 0
    worst_norm_excess: float = 0.0
    """The largest norm excess (relative) of a false positive."""


def run(seeds, certify=kkt.certify, show: int = 0) -> Counts:
    """Offer every point of each problem to ``certify`` and count its false negatives and false positives."""
    c = Counts()
    for seed in seeds:
        p = make(seed)
        ref = reference.brute_force(p.A, p.b, p.lb, p.ub)
        c.problems += 1
        for kind, u in points(p, ref):
            accepted = certify(p.A, p.b, p.lb, p.ub, u).certified
            if kind == "optimum":
                c.optima += 1
                if not accepted:
                    c.false_negatives += 1
                    if show:
                        print(f"seed {seed}: optimum refused (cond {p.cond:.2g}, widths {p.widths.round(14)})")
                continue
            c.offered += 1
            c.accepted += accepted
            j = adversarial.judge(p.A, p.b, p.lb, p.ub, u, ref)
            if accepted and j.wrong:
                c.accepted_wrong += 1
                c.worst_norm_excess = max(c.worst_norm_excess, j.norm_excess)
                if show:
                    print(f"seed {seed}: {kind} accepted, jump excess {j.jump_excess:.3g} (tol {j.jump_tol:.3g}), "
                          f"norm excess {j.norm_excess:.3g} (tol {j.norm_tol:.3g}), cond {p.cond:.2g}")
    return c


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.certify_class", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--start", type=int, default=100_000)
    parser.add_argument("--show", action="store_true", help="print every false negative and false positive")
    args = parser.parse_args(argv)
    c = run(range(args.start, args.start + args.cases), show=args.show)
    print(f"{c.problems} problems: optimum refused {c.false_negatives} of {c.optima}; other points accepted "
          f"{c.accepted} of {c.offered}, of them worse than the optimum {c.accepted_wrong} (norm excess up to "
          f"{c.worst_norm_excess:.3g})")
    return 1 if c.false_negatives or c.accepted_wrong else 0


if __name__ == "__main__":
    sys.exit(main())

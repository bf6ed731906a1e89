"""The adversarial trust campaign: certified answers against the independent reference (docs/testing.md).

Four parts, each over the families of tests/adversarial.py (seeded):

- ``solve``: ``ftqp.solve`` on one backend; an answer labelled optimal whose
  jump or norm is beyond the reference's by more than the certificate's
  tolerance (:func:`tests.adversarial.judge`) is *wrong*, a raised error on
  these feasible problems a *failure*, and with the default settings an
  answer not labelled optimal is *not certified* (a defect too);
- ``batch``: ``ftqp.solve_batch`` on stacks of the same cases (grouped by shape,
  one ``Limits`` per member), judged the same way;
- ``faces``: ``ftqp.qp.kkt.certify`` on every feasible face point of the box
  (``h <= 6``): the certificate may accept only optimal points;
- ``metamorphic``: transformations that leave the answer unchanged or map it
  (:data:`RELATIONS`) must give the same status, and the mapped answer to
  ``1e-9 ||u||`` where the relation is exact in floating point or
  ``cond(J_H) < 1e4``.

On demand, from the repository's root::

    python -m tests.trust_campaign --cases 1400
    python -m tests.trust_campaign --cases 700 --part solve --solver osqp

prints the counts per family and the seeds of every bad case; exit status 1 if any.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

import ftqp
from ftqp.qp import kkt

from . import adversarial, reference
from .campaign import well_conditioned
from .cases import Case, orthogonal

PARTS = ("solve", "batch", "faces", "metamorphic")
FACES_MAX_H = 6
"""Largest number of healthy joints whose faces (3^h) the ``faces`` part enumerates."""
METAMORPHIC_RTOL = 1e-9


@dataclass
class Outcome:
    """One judged answer: ``kind`` is ``"ok"``, ``"wrong"``, ``"failed"``, ``"not certified"`` or ``"warned"``."""

    case: Case
    part: str
    kind: str
    detail: str = ""

    def describe(self) -> str:
        c = self.case
        return f"{self.part}: seed {c.seed} ({c.family}, J_H {c.J_H.shape}): {self.kind} {self.detail}"


_REFERENCES: dict[tuple, reference.Reference] = {}


def _reference(A, b, lb, ub) -> reference.Reference:
    """tests/reference.py's optimum, computed once per problem (the parts share their cases)."""
    key = (A.shape, A.tobytes(), b.tobytes(), lb.tobytes(), ub.tobytes())
    if key not in _REFERENCES:
        _REFERENCES[key] = reference.reference(A, b, lb, ub)
    return _REFERENCES[key]


def _verdict(case: Case, part: str, u: np.ndarray, optimal: bool) -> Outcome:
    A, b = case.J_H, case.b
    lb, ub = case.box()
    j = adversarial.judge(A, b, lb, ub, u, _reference(A, b, lb, ub))
    detail = (f"jump excess {j.jump_excess:.3g} (tol {j.jump_tol:.3g}) ||b||, norm excess {j.norm_excess:.3g} "
              f"(tol {j.norm_tol:.3g}), bounds {j.bound_violation:.3g}")
    if j.bound_violation > adversarial.BOUND_RTOL or (optimal and j.wrong):
        return Outcome(case, part, "wrong", detail)
    return Outcome(case, part, "ok" if optimal else "not certified", detail)


def solve_part(cases: list[Case], **options) -> list[Outcome]:
    """``ftqp.solve(**options)`` on each case, judged against the reference; any warning counts against it."""
    out = []
    for case in cases:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                res = case.solve(**options)
            except ftqp.errors.FtqpError as exc:
                out.append(Outcome(case, "solve", "failed", f"{type(exc).__name__}: {exc}"[:200]))
                continue
        if caught:
            out.append(Outcome(case, "solve", "warned", str(caught[0].message)[:200]))
            continue
        out.append(_verdict(case, "solve", np.asarray(res.u)[case.healthy], res.certified))
    return out


def batch_part(cases: list[Case], **options) -> list[Outcome]:
    """``ftqp.solve_batch`` on the cases grouped by the shape of ``J``, one ``Limits`` per member."""
    groups: dict[tuple[int, int], list[Case]] = collections.defaultdict(list)
    for case in cases:
        groups[case.J.shape].append(case)
    out = []
    for group in groups.values():
        J = np.stack([c.J for c in group])
        qd = np.stack([c.qd for c in group])
        mask = np.zeros(qd.shape, dtype=bool)
        for i, c in enumerate(group):
            mask[i, list(c.locked)] = True
        res = ftqp.solve_batch(J, qd, mask, [c.ftqp_limits() for c in group], **options)
        for i, c in enumerate(group):
            out.append(_verdict(c, "batch", res.u[i][c.healthy], res.status[i] is ftqp.MemberStatus.OPTIMAL))
    return out


def faces_part(cases: list[Case]) -> list[Outcome]:
    """``kkt.certify`` on every feasible face point of each case with ``h <= FACES_MAX_H``: one outcome per face
    it accepts (so ``ok`` counts the accepted faces and ``wrong`` those that are not optimal)."""
    out = []
    for case in cases:
        A, b = case.J_H, case.b
        lb, ub = case.box()
        if A.shape[1] > FACES_MAX_H:
            continue
        tol = reference.rank_tol(A)
        for face in itertools.product(*reference._face_states(lb, ub)):
            u = reference._face_point(A, b, lb, ub, np.array(face), tol)
            if u is not None and kkt.certify(A, b, lb, ub, u).certified:
                o = _verdict(case, "faces", u, True)
                o.detail = f"face {face}: {o.detail}"
                out.append(o)
    return out


# Metamorphic relations ------------------------------------------------------------------------------------


def _insert_joint(case: Case, pos: int, column: np.ndarray, qd: float, entries: dict, locked: bool,
                  add: tuple[str, ...] = ()) -> Case:
    """``case`` with a joint inserted at ``pos``: its column of ``J``, its velocity, and its entry of each limit
    the case has (``entries``, else a copy of joint 0's); the limits in ``add`` are turned on for it alone."""
    n = case.n
    lim = dict(case.limits)
    if "qd_min" in add and "qd_min" not in lim and "qd_max" in lim:
        lim["qd_min"] = -np.asarray(lim["qd_max"], dtype=float) * np.ones(n)  # Limits' default, made explicit
    for key in add:
        if key not in lim:
            lim[key] = np.full(n, -np.inf if key == "qd_min" else np.inf)
    for key, value in lim.items():
        if np.ndim(value) == 1:
            lim[key] = np.insert(np.asarray(value, dtype=float), pos, entries.get(key, np.asarray(value)[0]))
    shifted = [k + (k >= pos) for k in case.locked]
    return replace(case, J=np.insert(case.J, pos, column, axis=1), qd=np.insert(case.qd, pos, qd),
                   locked=tuple(sorted(shifted + ([pos] if locked else []))), limits=lim)


def _pow2_J(case, rng):
    k = int(rng.integers(-60, 61))
    return replace(case, J=case.J * 2.0**k), lambda u: u


def _pow2_qd(case, rng):
    k = int(rng.integers(-60, 61))
    return case.scaled(2.0**k), lambda u: u / 2.0**k


def _scale_J(case, rng):
    return replace(case, J=case.J * 10 ** rng.uniform(-8, 8)), lambda u: u


def _scale_qd(case, rng):
    """None where the box does not scale with ``a`` (velocity limits that differ from ``qd`` by its rounding)."""
    a = 10 ** rng.uniform(-8, 8)
    other = case.scaled(a)
    box, scaled_box = np.concatenate(case.box()), np.concatenate(other.box()) / a
    finite = np.isfinite(box)
    if not np.allclose(scaled_box[finite], box[finite], rtol=1e-12, atol=0):
        return None
    return other, lambda u: u / a


def _zero_row(case, rng):
    return replace(case, J=np.insert(case.J, int(rng.integers(case.J.shape[0] + 1)), 0.0, axis=0)), lambda u: u


def _split_row(case, rng):
    """Row r replaced by four copies of r / 2: the same ``||J_H u - b||``, exactly (powers of two)."""
    r = int(rng.integers(case.J.shape[0]))
    J = np.vstack([case.J, np.tile(case.J[r] / 2, (3, 1))])
    J[r] = case.J[r] / 2
    return replace(case, J=J), lambda u: u


def _rotate(case, rng):
    return case.rotated(orthogonal(rng, case.J.shape[0])), lambda u: u


def _permute(case, rng):
    perm = rng.permutation(case.n)
    return case.permuted(perm), lambda u: u[np.argsort(perm)]


def _idle_locked_joint(case, rng):
    """A locked joint with ``qd = 0`` and any column: it loses nothing."""
    pos = int(rng.integers(case.n + 1))
    column = rng.standard_normal(case.J.shape[0]) * np.linalg.norm(case.J)
    return _insert_joint(case, pos, column, 0.0, {}, locked=True), lambda u: np.delete(u, pos)


def _zero_column(case, rng):
    """A healthy joint that moves nothing (a zero column): its correction is 0 and the others' unchanged."""
    pos = int(rng.integers(case.n + 1))
    lim = {"qd_min": -1.0, "qd_max": 1.0, "dqd_max": 1.0, "q": 0.0, "q_min": -1e9, "q_max": 1e9}
    return (_insert_joint(case, pos, np.zeros(case.J.shape[0]), 0.25, lim, locked=False),
            lambda u: np.delete(u, pos))


def _frozen_joint(case, rng):
    """A healthy joint with a zero-width box at ``u = 0`` (``qd_min = qd_max = qd``): as if it were not there."""
    pos = int(rng.integers(case.n + 1))
    column = rng.standard_normal(case.J.shape[0]) * np.linalg.norm(case.J) / np.sqrt(case.n)
    lim = {"qd_min": 0.7, "qd_max": 0.7, "dqd_max": 1.0, "q": 0.0, "q_min": -1e9, "q_max": 1e9}
    return (_insert_joint(case, pos, column, 0.7, lim, locked=False, add=("qd_min", "qd_max")),
            lambda u: np.delete(u, pos))


RELATIONS: dict[str, tuple[Callable, bool]] = {
    "J times 2^k": (_pow2_J, True),
    "qd and limits times 2^k": (_pow2_qd, True),
    "J times c": (_scale_J, False),
    "qd and limits times a": (_scale_qd, False),
    "a zero task row": (_zero_row, False),
    "a row split in four": (_split_row, False),
    "rows rotated": (_rotate, False),
    "joints permuted": (_permute, False),
    "an idle locked joint": (_idle_locked_joint, True),
    "a zero column": (_zero_column, False),
    "a frozen joint": (_frozen_joint, False),
}
"""name -> (transformation ``(case, rng) -> (case', map from u' back to u)`` or None where it does not apply,
bit for bit in floating point: the same normalised problem, by docs/qp.md §2).

Bit-for-bit relations must hold to ``METAMORPHIC_RTOL`` on every case; the others where ``cond(J_H) < 1e4``
(rounding moves an ill-conditioned optimum by ``cond^2 eps``). Statuses must agree on every case."""


def metamorphic_part(cases: list[Case], **options) -> list[Outcome]:
    out = []
    for case in cases:
        base = case.solve(**options)
        well = well_conditioned(case)
        for index, (name, (relation, exact)) in enumerate(RELATIONS.items()):
            made = relation(case, np.random.default_rng([case.seed, index]))
            if made is None:
                continue
            other, back = made
            try:
                res = other.solve(**options)
            except ftqp.errors.FtqpError as exc:
                out.append(Outcome(case, "metamorphic", "failed", f"{name}: {type(exc).__name__}: {exc}"[:200]))
                continue
            diff = float(np.linalg.norm(back(np.asarray(res.u)) - base.u) / max(np.linalg.norm(base.u), 1e-300))
            detail = f"{name}: status {base.status.value} -> {res.status.value}, |u' - u| / |u| = {diff:.3g}"
            bad = res.status != base.status or ((exact or well) and not diff <= METAMORPHIC_RTOL)
            out.append(Outcome(case, "metamorphic", "wrong" if bad else "ok", detail))
    return out


# The command --------------------------------------------------------------------------------------------------


def cases(count: int, start: int = 0, families=adversarial.FAMILIES) -> list[Case]:
    """``count`` cases from seed ``start``, the families in turn."""
    return [adversarial.make_case(seed, families[seed % len(families)]) for seed in range(start, start + count)]


def table(outcomes: list[Outcome]) -> list[str]:
    kinds = ("ok", "wrong", "failed", "not certified", "warned")
    by_family: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for o in outcomes:
        by_family[o.case.family][o.kind] += 1
        by_family["all"][o.kind] += 1
    lines = [f"{'':14s}" + "".join(f"{k:>15s}" for k in kinds)]
    for family in [*sorted(f for f in by_family if f != "all"), "all"]:
        lines.append(f"{family:14s}" + "".join(f"{by_family[family][k]:15d}" for k in kinds))
    return lines


def run_part(part: str, batch: list[Case], options: dict) -> list[Outcome]:
    if part == "solve":
        return solve_part(batch, **options)
    if part == "batch":
        return batch_part(batch)
    if part == "faces":
        return faces_part(batch)
    return metamorphic_part(batch, **options)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.trust_campaign", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=700, help="cases per part (default 700)")
    parser.add_argument("--start", type=int, default=100_000, help="first seed (default 100000, apart from CI's)")
    parser.add_argument("--part", choices=PARTS, action="append", help="a part (default: all)")
    parser.add_argument("--solver", action="append", help="backends for solve (default: every ftqp.solvers())")
    parser.add_argument("--show", type=int, default=10, help="list this many bad outcomes per part")
    args = parser.parse_args(argv)
    batch = cases(args.cases, args.start)
    seeds = f"seeds {args.start}..{args.start + args.cases - 1}"
    bad_total = 0
    for part in args.part or PARTS:
        solvers = (args.solver or ftqp.solvers()) if part == "solve" else [None]
        for solver in solvers:
            options = {"solver": solver} if solver else {}
            t = time.perf_counter()
            outcomes = run_part(part, batch, options)
            print(f"\n{part}{' on ' + solver if solver else ''}: {len(batch)} cases, {seeds}, "
                  f"{time.perf_counter() - t:.0f} s")
            print("\n".join(table(outcomes)))
            bad = [o for o in outcomes if o.kind != "ok"]
            for o in bad[: args.show]:
                print("  ", o.describe())
            bad_total += len(bad)
    return 1 if bad_total else 0


if __name__ == "__main__":
    sys.exit(main())

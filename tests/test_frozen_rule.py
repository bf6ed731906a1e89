"""A known defect of ftqp's active-set method (docs/qp.md, "Known defect: the frozen-joint rule"), pinned.

22 small degenerate problems (rank-2 three-row ``J_H``, zero-jump corners with noise up to 1e-3, random starts),
found by a seeded search of 1.5 million solves: the method releases a joint that its bound stops at once,
freezes it (its multiplier ignored until a step moves the point) and certifies a point with the optimal jump
but a larger norm than the brute-force optimum (tests/reference.py). Each case is a strict xfail: a fix makes it
pass, which fails the test until the mark is removed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ftqp
from ftqp.qp import activeset

from .reference import brute_force

DATA = np.load(Path(__file__).parent / "data" / "frozen_rule_wrong.npz")
CASES = sorted({int(k.rsplit("_", 1)[1]) for k in DATA.files})


def _case(k: int):
    get = {n: DATA[f"{n}_{k}"] for n in ("J", "b", "lb", "ub", "a0", "x0", "norms")}
    x0 = get["x0"] if get["x0"].size else None
    norms = tuple(get["norms"]) if get["norms"].size else None
    return get["J"], get["b"], get["lb"], get["ub"], get["a0"], x0, norms


@pytest.mark.parametrize("k", CASES)
def test_the_certified_point_has_the_optimal_jump_and_holds_the_box(k):
    J, b, lb, ub, a0, x0, norms = _case(k)
    point = activeset.solve(J, b, lb, ub, a0, x0, norms=norms)
    ref = brute_force(J, b, lb, ub)
    assert point is not None
    assert np.all(point.u >= lb) and np.all(point.u <= ub)
    assert np.linalg.norm(J @ point.u - b) <= np.linalg.norm(J @ ref.u - b) + 1e-9 * np.linalg.norm(b)


@pytest.mark.xfail(strict=True, reason="known defect: the frozen-joint rule certifies a larger norm (docs/qp.md)")
@pytest.mark.parametrize("k", CASES)
def test_the_certified_point_has_the_least_norm(k):
    J, b, lb, ub, a0, x0, norms = _case(k)
    point = activeset.solve(J, b, lb, ub, a0, x0, norms=norms)
    ref = brute_force(J, b, lb, ub)
    assert point is None or np.linalg.norm(point.u) <= np.linalg.norm(ref.u) * (1 + 1e-6)


def _through_solve(k: int, solver: str):
    """Case ``k`` as a fault: its ``b`` is a locked joint's column at 1 rad/s, the healthy joints at rest, so
    ``u`` is the healthy joints' velocity after the fault and its bounds are their velocity limits."""
    J, b, lb, ub, *_ = _case(k)
    h = J.shape[1]
    qd = np.zeros(h + 1)
    qd[h] = 1.0
    far = np.full(h, 1e30)
    limits = ftqp.Limits(qd_min=np.append(np.where(np.isfinite(lb), lb, -far), -2.0),
                         qd_max=np.append(np.where(np.isfinite(ub), ub, far), 2.0))
    res = ftqp.solve(np.hstack([J, b[:, None]]), qd, [h], limits, solver=solver)
    return res, brute_force(J, b, lb, ub)


@pytest.mark.parametrize("k", CASES)
def test_ftqp_solve_on_daqp_gives_the_least_norm_optimum(k):
    """The default path (DAQP's answer, polished) reaches the brute-force optimum on every case."""
    res, ref = _through_solve(k, "daqp")
    assert res.status == "optimal"
    assert np.linalg.norm(res.u[:-1]) <= np.linalg.norm(ref.u) * (1 + 1e-6)
    np.testing.assert_allclose(res.u[:-1], ref.u, rtol=0, atol=1e-6 * (1 + np.abs(ref.u).max()))

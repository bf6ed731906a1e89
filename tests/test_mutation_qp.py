"""Behaviours of ftqp/qp/ (kkt.py, scaling.py) that a mutmut run found untested (docs/testing.md).

The references: the KKT conditions written out entry by entry, brute-force enumeration of the faces of
the box (tests/reference.py), and the definitions of the docstrings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse
from qpsolvers import Problem

from ftqp.qp import kkt
from ftqp.qp.linalg import Face
from ftqp.qp.scaling import Scaling
from tests.reference import brute_force

# ---------------------------------------------------------------- kkt.residuals

_P = np.array([[2.0, 0.5], [0.5, 1.0]])
_Q = np.array([-1.0, 0.5])
_G, _H = np.array([[1.0, 2.0], [-1.0, 0.5]]), np.array([1.0, 0.2])
_A, _B = np.array([[1.0, -1.0]]), np.array([0.2])
_LB, _UB = np.array([-1.0, -0.5]), np.array([0.3, 2.0])


def _primal_by_hand(x, G=None, h=None, A=None, b=None, lb=None, ub=None):
    viol = [0.0]
    for i in range(0 if G is None else G.shape[0]):
        viol.append(sum(G[i, j] * x[j] for j in range(len(x))) - h[i])
    for i in range(0 if A is None else A.shape[0]):
        viol.append(abs(sum(A[i, j] * x[j] for j in range(len(x))) - b[i]))
    for j in range(len(x)):
        if lb is not None:
            viol.append(lb[j] - x[j])
        if ub is not None:
            viol.append(x[j] - ub[j])
    return max(viol)


def _dual_by_hand(x, y, z, z_box):
    grad = [sum(_P[i, j] * x[j] for j in range(2)) + _Q[i] + sum(_G[k, i] * z[k] for k in range(2))
            + _A[0, i] * y[0] + z_box[i] for i in range(2)]
    return max(abs(g) for g in grad)


def test_residuals_are_the_largest_violation_and_the_stationarity_error():
    rng = np.random.default_rng(0)
    problem = Problem(_P, _Q, _G, _H, _A, _B, _LB, _UB)
    worst = {"G": 0, "A": 0, "lb": 0, "ub": 0}
    for i in range(200):
        # Along the null space of A from the feasible (0.2, 0), plus noise: each constraint is the largest in turn.
        x = np.array([0.2, 0.0]) + rng.uniform(-1.0, 0.8) * np.ones(2) + rng.normal(0.0, 0.02 if i % 2 else 0.5, 2)
        y, z, z_box = rng.normal(size=1), rng.uniform(0, 1, 2), rng.normal(size=2)
        primal, dual = kkt.residuals(problem, x, y, z, z_box)
        assert primal == pytest.approx(_primal_by_hand(x, _G, _H, _A, _B, _LB, _UB), abs=1e-15)
        assert dual == pytest.approx(_dual_by_hand(x, y, z, z_box), abs=1e-14)
        terms = {"G": max(_G @ x - _H), "A": abs(_A @ x - _B)[0], "lb": max(_LB - x), "ub": max(x - _UB)}
        worst[max(terms, key=terms.get)] += 1
    assert min(worst.values()) > 5  # each kind of constraint was the largest violation in some draws
    # A feasible point: no violation (not the smallest negative slack).
    assert kkt.residuals(problem, [0.2, 0.0], [0.0], [0.0, 0.0], [0.0, 0.0])[0] == 0.0


def test_residuals_need_the_multipliers_of_the_constraints_there_are():
    x, y, z, zb = np.array([0.1, 0.2]), np.array([0.3]), np.array([0.1, 0.2]), np.array([0.05, -0.1])
    assert kkt.residuals(Problem(_P, _Q, _G, _H), x, z=None)[1] == math.inf
    assert kkt.residuals(Problem(_P, _Q, A=_A, b=_B), x, y=None)[1] == math.inf
    assert kkt.residuals(Problem(_P, _Q, lb=_LB), x)[1] == math.inf
    assert kkt.residuals(Problem(_P, _Q, ub=_UB), x)[1] == math.inf
    # Each constraint with its multiplier, alone.
    g = _P @ x + _Q
    assert kkt.residuals(Problem(_P, _Q), x)[1] == pytest.approx(np.abs(g).max())
    assert kkt.residuals(Problem(_P, _Q, _G, _H), x, z=z)[1] == pytest.approx(np.abs(g + _G.T @ z).max())
    assert kkt.residuals(Problem(_P, _Q, A=_A, b=_B), x, y=y)[1] == pytest.approx(np.abs(g + _A.T @ y).max())
    assert kkt.residuals(Problem(_P, _Q, lb=_LB), x, z_box=zb)[1] == pytest.approx(np.abs(g + zb).max())
    assert kkt.residuals(Problem(_P, _Q, ub=_UB), x, z_box=zb)[1] == pytest.approx(np.abs(g + zb).max())
    # A shorter z_box: the missing entries are zero.
    assert kkt.residuals(Problem(_P, _Q, lb=_LB), x, z_box=zb[:1])[1] == pytest.approx(
        np.abs(g + np.array([zb[0], 0.0])).max())


def test_residuals_take_integer_points_sparse_matrices_and_empty_constraints():
    problem = Problem(_P, _Q, _G, _H, _A, _B, _LB, _UB)
    x, y, z, zb = [0, 1], np.array([0.3]), np.array([0.1, 0.2]), np.array([0.25, -0.75])
    dense = kkt.residuals(problem, x, y, z, zb)
    assert dense[1] == pytest.approx(_dual_by_hand(np.array(x, float), y, z, zb), abs=1e-15)
    sparse = Problem(scipy.sparse.csc_matrix(_P), _Q, scipy.sparse.csc_matrix(_G), _H, scipy.sparse.csc_matrix(_A),
                     _B, _LB, _UB)
    assert kkt.residuals(sparse, x, y, z, zb) == pytest.approx(dense, abs=1e-15)
    empty = Problem(_P, _Q, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    assert kkt.residuals(empty, [0.5, 0.0], np.zeros(0), np.zeros(0)) == pytest.approx(
        (0.0, np.abs(_P @ [0.5, 0] + _Q).max()))


# ---------------------------------------------------------------- kkt.scaled_violation


def _scaled_by_hand(P, q, a, lba, uba, lbx, ubx, x, lam_a, lam_x):
    ax = a @ x
    ps = 1.0 + max([0.0, *np.abs(x), *np.abs(ax)])
    primal = max([0.0, *(lba - ax), *(ax - uba), *(lbx - x), *(x - ubx)])
    terms = [P @ x, q, a.T @ lam_a, lam_x]
    ds = 1.0 + max(float(np.abs(t).max(initial=0.0)) for t in terms)
    dual = float(np.abs(sum(terms)).max(initial=0.0))
    comp = 0.0
    for lam, v, lo, hi in [*zip(lam_a, ax, lba, uba, strict=True), *zip(lam_x, x, lbx, ubx, strict=True)]:
        if lam > 0:
            comp = max(comp, lam * (abs(hi - v) if np.isfinite(hi) else ps))
        elif lam < 0:
            comp = max(comp, -lam * (abs(v - lo) if np.isfinite(lo) else ps))
    return max(primal / ps, dual / ds, comp / (ps * ds))


def test_scaled_violation_of_an_empty_problem_is_zero():
    e = np.zeros(0)
    assert kkt.scaled_violation(np.zeros((0, 0)), e, np.zeros((0, 0)), e, e, e, e, e, e, e) == 0.0


def test_scaled_violation_is_zero_at_a_kkt_point():
    # min 1/2 x^2 - x  s.t.  x <= 0.5, 0 <= x + x <= 3: x = 0.5 with the bound's multiplier 0.5.
    P, q, a = np.array([[1.0]]), np.array([-1.0]), np.array([[2.0]])
    args = (np.array([0.0]), np.array([3.0]), np.array([-np.inf]), np.array([0.5]))
    assert kkt.scaled_violation(P, q, a, *args, np.array([0.5]), np.array([0.0]), np.array([0.5])) == 0.0
    # The multiplier on the wrong bound, or missing: a violation.
    assert kkt.scaled_violation(P, q, a, *args, np.array([0.5]), np.array([0.0]), np.array([0.0])) > 0.1
    assert kkt.scaled_violation(P, q, a, *args, np.array([0.5]), np.array([0.25]), np.array([0.0])) > 0.01


def test_scaled_violation_scales_each_condition_by_its_terms():
    rng = np.random.default_rng(1)
    largest = {"primal": 0, "dual": 0, "comp": 0}
    for trial in range(300):
        n, k = int(rng.integers(1, 4)), int(rng.integers(0, 3))
        P = rng.normal(size=(n, n))
        P = P @ P.T
        q, a, x = rng.normal(size=n), rng.normal(size=(k, n)), rng.normal(size=n) * rng.choice([0.1, 1, 10])
        lbx, ubx = x - rng.exponential(size=n) * (trial % 2), x + rng.exponential(size=n) * (trial % 3 == 0)
        ax = a @ x
        lba = ax - rng.exponential(size=k) + 0.3 * (trial % 7 == 0)  # some rows violate one side
        uba = ax + rng.exponential(size=k) - 0.3 * (trial % 5 == 0)
        lbx[rng.random(n) < 0.3], uba[rng.random(k) < 0.3] = -np.inf, np.inf
        lam_a, lam_x = rng.normal(size=k), rng.normal(size=n)
        lam_x *= rng.random(n) < 0.6
        if trial % 3 == 1:  # a point far outside its bounds with small multipliers: primal dominates
            x_out = 5.0 * rng.standard_normal(n)
            lbx, ubx, lam_a, lam_x = lbx + x_out, ubx + x_out, lam_a * 1e-3, lam_x * 1e-3
            q = -P @ x - a.T @ lam_a - lam_x + rng.normal(size=n) * 1e-3
        got = kkt.scaled_violation(P, q, a, lba, uba, lbx, ubx, x, lam_a, lam_x)
        assert got == pytest.approx(_scaled_by_hand(P, q, a, lba, uba, lbx, ubx, x, lam_a, lam_x), rel=1e-12)
        ps = 1.0 + max([0.0, *np.abs(x), *np.abs(ax)])
        primal = max([0.0, *(lba - ax), *(ax - uba), *(lbx - x), *(x - ubx)]) / ps
        terms = [P @ x, q, a.T @ lam_a, lam_x]
        dual = float(np.abs(sum(terms)).max()) / (1.0 + max(float(np.abs(t).max(initial=0.0)) for t in terms))
        largest["primal" if got == primal else "dual" if got == dual else "comp"] += 1
    assert min(largest.values()) > 10


# ---------------------------------------------------------------- kkt.certify

# ||J||_F = ||b|| = 1.5: both scalings are 1, so normalised and physical units agree.
_J = np.random.default_rng(0).standard_normal((2, 4))
_J *= 1.5 / np.linalg.norm(_J)
_BV = np.array([1.2, -0.9])
_BOX = (np.full(4, -0.3), np.full(4, 0.3))


def _optimum():
    ref = brute_force(_J, _BV, *_BOX)
    assert Scaling.of(_J, _BV, *_BOX) == Scaling(1.0, 1.0, 1.5, 1.5)
    # The premise: joint 1 on its upper bound, joints 2 and 4 on their lower ones, joint 3 free.
    np.testing.assert_allclose(ref.u[[0, 1, 3]], [0.3, -0.3, -0.3], rtol=1e-12)
    assert abs(ref.u[2]) < 0.29
    return ref.u


def _undetermined(u, optimum):
    """How far the jump's rounding leaves u undetermined: ``64 max(m, h) eps ||J||_F max|u| / sigma_min``."""
    rounding = 64 * 4 * np.finfo(float).eps * np.linalg.norm(_J) * max(np.abs(u).max(), np.abs(optimum).max())
    return rounding / np.linalg.svd(_J, compute_uv=False)[-1]


def test_certify_accepts_the_optimum_and_measures_the_distance_to_it():
    u = _optimum()
    verdict = kkt.certify(_J, _BV, *_BOX, u)
    assert verdict.certified and verdict.distance < 1e-15 and 0.0 <= verdict.dual_violation <= 1.0
    scale = 0.3 + 0.6  # max|u*| + min(s_u, the joint's box width): s_u = 1, the width 0.6
    for delta, certified in [(0.5e-7, True), (1.5e-7, False)]:
        moved = u.copy()
        moved[2] += delta  # the free joint: the same face, a point off its optimum
        verdict = kkt.certify(_J, _BV, *_BOX, moved)
        assert verdict.certified is certified
        expected = (delta - _undetermined(moved, u)) / scale
        assert verdict.distance == pytest.approx(expected, rel=1e-9)
        assert verdict.dual_violation <= 1.0  # the optimum's face, read off u


def test_certify_measures_against_the_box_not_the_velocity_scale():
    """Every box 2e-9 wide (normalised): the distance's terms are the optimum's size and that width, so
    the optimum moved by 1e-6 of them is refused (against the velocity scale, 1, it would be 1e-15) and by
    0.5e-7 accepted."""
    lb, ub = np.full(4, -1e-9), np.full(4, 1e-9)
    assert Scaling.of(_J, _BV, lb, ub) == Scaling(1.0, 1.0, 1.5, 1.5)
    ref = brute_force(_J, _BV, lb, ub)
    assert kkt.certify(_J, _BV, lb, ub, ref.u).certified
    scale = np.abs(ref.u).max() + 2e-9
    for joint in range(4):
        for fraction, certified in [(1e-6, False), (0.5e-7, True)]:
            moved = ref.u.copy()
            moved[joint] -= np.sign(moved[joint]) * fraction * scale  # inwards: every joint is on a bound
            verdict = kkt.certify(_J, _BV, lb, ub, moved)
            expected = (fraction * scale - _undetermined(moved, ref.u)) / scale
            assert verdict.certified is certified and verdict.distance == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize(("joint", "side"), [(0, 1.0), (1, -1.0)])
def test_certify_refuses_a_point_outside_the_box_beyond_rtol(joint, side):
    u = _optimum()
    tol = kkt.CERTIFY_RTOL * (0.3 + 0.6)  # rtol (max|u| + min(s_u, the box width))
    inside = u.copy()
    inside[joint] += side * 0.9 * tol  # outside the box, but within the tolerance: still the optimum
    assert kkt.certify(_J, _BV, *_BOX, inside).certified
    outside = u.copy()
    outside[joint] += side * 1.1 * tol
    assert kkt.certify(_J, _BV, *_BOX, outside) == kkt.Verdict(False, math.inf, math.inf)


def test_certify_refuses_a_wrong_face_and_measures_from_the_optimum():
    """Joint 3 held at its upper bound: its multiplier has the wrong sign, so u's face is no optimum's
    (``dual_violation`` inf), and the distance is to the optimum that the steps from it reach."""
    u = _optimum()
    wrong = u.copy()
    wrong[2] = 0.3
    verdict = kkt.certify(_J, _BV, *_BOX, wrong)
    assert not verdict.certified and verdict.dual_violation == math.inf
    assert verdict.distance == pytest.approx((0.3 - u[2] - _undetermined(wrong, u)) / 0.9, rel=1e-9)


def test_certify_refuses_a_jump_above_the_optimum_that_the_distance_allows():
    """An ill-conditioned J_H whose optimum is 1e6 velocity scales: 1e-8 of it along the large singular
    direction is within the distance but raises the jump by 1e-2 ||b||."""
    U, V = np.eye(2), np.array([[0.6, -0.8], [0.8, 0.6]])
    J = U @ np.diag([1.0, 1e-7]) @ V.T
    b = np.array([0.0, 0.1])  # u = pinv(J) b = 1e6 V[:, 1]: no bound active
    lb, ub = np.full(2, -1e7), np.full(2, 1e7)
    u = np.linalg.pinv(J) @ b
    assert kkt.certify(J, b, lb, ub, u).certified
    moved = u + 1e-8 * np.abs(u).max() * V[:, 0]
    verdict = kkt.certify(J, b, lb, ub, moved)
    assert verdict.distance <= kkt.CERTIFY_RTOL and not verdict.certified


def _rounding_over_sigma(J, u, optimum):
    """``64 max(m, h) eps ||J||_F max(|u|, |u*|) / sigma_min``, sigma_min above the rank threshold (normalised)."""
    s = np.linalg.svd(J, compute_uv=False)
    sigma = s[s > max(J.shape) * np.finfo(float).eps * s[0]][-1]
    size = max(np.abs(u).max(), np.abs(optimum).max())
    return 64 * max(J.shape) * np.finfo(float).eps * np.linalg.norm(J) * size / sigma


def test_certify_does_not_count_what_the_rounding_leaves_undetermined():
    """sigma_min = 1e-6 (normalised: s_J = 1, s_u = 0.5; sigma_max 0.95 < 1): along its direction the jump's
    rounding leaves u undetermined by r / sigma_min, which the distance leaves out, and no more."""
    J = np.diag([0.95, 0.95, 1e-6])
    b = np.array([0.5, -0.4, 1e-7])
    lb, ub = np.full(3, -10.0), np.full(3, 10.0)  # no bound active
    assert Scaling.of(J, b, lb, ub) == Scaling(1.0, 0.5, np.linalg.norm(J), np.linalg.norm(b))
    u = np.linalg.solve(J, b)
    assert kkt.certify(J, b, lb, ub, u).certified
    un = u / 0.5
    for factor in (0.5, 3.0, 30.0):
        moved = un.copy()
        undetermined = _rounding_over_sigma(J, moved, un)
        moved[2] += factor * undetermined
        verdict = kkt.certify(J, b, lb, ub, moved * 0.5)
        expected = max(factor - 1.0, 0.0) * undetermined / (np.abs(un).max() + 1.0)
        assert verdict.distance == pytest.approx(expected, rel=1e-6, abs=1e-300), factor
        assert verdict.certified is bool(expected <= kkt.CERTIFY_RTOL), factor


def test_certify_takes_sigma_min_above_the_rank_threshold_only():
    """sigma = 5e-16 is below the rank threshold 2 eps ||J|| (4.4e-16 / ||J|| would keep it): it is zero, not
    a direction that rounding leaves undetermined by r / 5e-16, which would let a point 1e-3 along it (the
    same jump, a larger norm) pass."""
    J, b = np.diag([1.5, 5e-16]), np.array([1.0, 0.0])
    lb, ub = np.full(2, -10.0), np.full(2, 10.0)
    u = np.array([1.0 / 1.5, 0.0])
    assert kkt.certify(J, b, lb, ub, u).certified
    verdict = kkt.certify(J, b, lb, ub, u + np.array([0.0, 1e-3]))
    assert not verdict.certified and verdict.distance == pytest.approx(1e-3 / (1.0 / 1.5 + 1.0), rel=1e-9)


def test_certify_of_a_zero_jacobian_accepts_the_least_norm_point():
    """J_H = 0: every point has the same jump and u* is the point of the box nearest 0 (sigma_min: none)."""
    J, b = np.zeros((2, 2)), np.array([1.0, 2.0])
    lb, ub = np.array([-1.0, 0.5]), np.array([1.0, 2.0])
    verdict = kkt.certify(J, b, lb, ub, np.array([0.0, 0.5]))
    assert verdict.certified and verdict.distance == 0.0
    assert not kkt.certify(J, b, lb, ub, np.array([0.0, 0.6])).certified


def test_certify_measures_a_wide_box_against_the_velocity_scale():
    """A box 1.4 wide (normalised, wider than s_u = 1) around a free joint: the distance's absolute term is 1,
    not the width."""
    lb, ub = np.array([-0.3, -0.3, -0.75, -1.9]), np.array([0.3, 0.3, 0.75, -0.5])
    ref = brute_force(_J, _BV, lb, ub)
    assert Scaling.of(_J, _BV, lb, ub) == Scaling(1.0, 1.0, 1.5, 1.5)
    free = [k for k in range(4) if lb[k] + 0.01 < ref.u[k] < ub[k] - 0.01]
    assert free == [3]  # the premise: the joint of the wide box is free at the optimum
    for k in free:
        moved = ref.u.copy()
        moved[k] += 1e-6
        verdict = kkt.certify(_J, _BV, lb, ub, moved)
        expected = (1e-6 - _rounding_over_sigma(_J, moved, ref.u)) / (np.abs(ref.u).max() + 1.0)
        assert verdict.distance == pytest.approx(expected, rel=1e-6) and not verdict.certified


def test_certify_with_a_box_that_is_the_point_zero():
    """Nothing lost (b = 0) and joint 2 pinned at 0: u* = 0, so that joint's distance term is 0 and any excess on
    it beyond the rounding is infinitely far; u = 0 itself is at distance 0."""
    lb, ub = np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 0.0])
    b = np.zeros(2)
    assert kkt.certify(_CJ, b, lb, ub, np.zeros(3)) == kkt.Verdict(True, 0.0, 0.0)
    # Joint 0 at 1e-14 (well within the tolerance) lets joint 2 leave its box by 0.5e-21 < rtol max|u|.
    off = np.array([1e-14, 0.0, 0.5e-21])
    verdict = kkt.certify(_CJ, b, lb, ub, off)
    assert not verdict.certified and verdict.distance == math.inf
    # Joint 0 alone at 1e-14: within the distance, but with nothing lost any jump is above rtol ||b|| = 0.
    verdict = kkt.certify(_CJ, b, lb, ub, np.array([1e-14, 0.0, 0.0]))
    assert not verdict.certified and verdict.distance == pytest.approx(1e-14, rel=1e-9)


def test_certify_refuses_when_no_optimum_is_certified(monkeypatch):
    """The active-set method ends without a certified point (past its steps): refused, nothing measured."""
    monkeypatch.setattr(kkt.activeset, "solve", lambda *args, **kwargs: None)
    assert kkt.certify(_J, _BV, *_BOX, _optimum()) == kkt.Verdict(False, math.inf, math.inf)


def test_certify_with_nothing_lost_takes_its_scale_from_the_box():
    """b = 0 and a box that excludes u = 0 (joint 1 must move by 0.5 to 0.7): the optimum by brute force."""
    J = np.array([[1.0, 0.5, -0.2], [0.0, 1.0, 0.3]])
    lb, ub = np.array([0.5, -1.0, -1.0]), np.array([0.7, 1.0, 1.0])
    ref = brute_force(J, np.zeros(2), lb, ub)
    for unit in (1.0, 1e-6, 1e6):
        verdict = kkt.certify(J, np.zeros(2), lb * unit, ub * unit, ref.u * unit)
        assert verdict.certified, unit
        off = (ref.u + np.array([0.0, 1e-3, 0.0])) * unit
        assert not kkt.certify(J, np.zeros(2), lb * unit, ub * unit, off).certified


# ---------------------------------------------------------------- scaling.Scaling.of


def test_the_scalings_are_powers_of_two_within_a_factor_two():
    rng = np.random.default_rng(3)
    for _ in range(50):
        J = rng.standard_normal((3, 4)) * 10.0 ** rng.uniform(-5, 5)
        b = rng.standard_normal(3) * 10.0 ** rng.uniform(-5, 5)
        s = Scaling.of(J, b, np.full(4, -1.0), np.full(4, 1.0))
        nJ, nb = np.linalg.norm(J), np.linalg.norm(b)
        assert math.frexp(s.jacobian)[0] == 0.5 and math.frexp(s.velocity)[0] == 0.5
        assert nJ / 2 < s.jacobian <= nJ
        assert nb / s.jacobian / 2 < s.velocity <= nb / s.jacobian
        assert s.jacobian_norm == pytest.approx(nJ, rel=1e-15) and s.b_norm == pytest.approx(nb, rel=1e-15)


def test_small_norms_are_scaled_too():
    s = Scaling.of(np.array([[0.3, 0.0]]), np.array([0.2]), np.full(2, -1.0), np.full(2, 1.0))
    assert (s.jacobian, s.velocity) == (0.25, 0.5)  # 0.2 / 0.25 = 0.8 -> 0.5


def test_a_zero_jacobian_or_nothing_lost():
    box = (np.full(3, -1.0), np.full(3, 1.0))
    assert Scaling.of(np.zeros((2, 3)), np.array([0.0, 0.0]), *box) == Scaling(1.0, 1.0, 0.0, 0.0)
    J = np.ones((2, 3))  # ||J||_F = 2.449 -> 2
    # Nothing lost, no bound forces a move: velocity scale 1.
    assert Scaling.of(J, np.zeros(2), *box).velocity == 1.0
    assert Scaling.of(J, np.zeros(2), np.full(3, -np.inf), np.full(3, np.inf)).velocity == 1.0  # no finite bound
    # Nothing lost: the largest forced move sets the velocity scale, ignoring infinite ends.
    lb, ub = np.array([3.0, -np.inf, -1.0]), np.array([np.inf, -0.5, 1.0])
    assert Scaling.of(J, np.zeros(2), lb, ub).velocity == 2.0  # max(3, 0.5) = 3 -> 2
    assert Scaling.of(J, np.zeros(2), -ub, -lb).velocity == 2.0
    assert Scaling.of(J, np.zeros(2), np.array([-1.0, 0.6, -1.0]), np.full(3, 1.0)).velocity == 0.5
    assert Scaling.of(J, np.zeros(2), np.full(3, -1.0), np.array([1.0, -0.6, 1.0])).velocity == 0.5


# ---------------------------------------------------------------- linalg.Face.dual


@pytest.mark.parametrize(("m", "k"), [(2, 4), (3, 3), (4, 2)])
def test_face_dual_is_the_least_norm_solution_of_the_transposed_system(m, k):
    """``dual(v) = pinv(J_F)^T v`` on both routes: Cholesky (a fat face) and SVD (square, skinny, ill-conditioned)."""
    rng = np.random.default_rng(m * 10 + k)
    J_F = rng.standard_normal((m, k))
    v = rng.standard_normal(k)
    for face in (Face(J_F, scale=np.linalg.norm(J_F)), Face(J_F @ np.diag([1.0] * (k - 1) + [1e-12]))):
        np.testing.assert_allclose(face.dual(v), np.linalg.pinv(face.J).T @ v, rtol=1e-9, atol=1e-12)
    # The premise: a well-conditioned fat face takes the Cholesky route, the others the SVD.
    assert (Face(J_F, scale=np.linalg.norm(J_F)).chol is not None) == (k > m)


_CJ = np.array([[1.0, 0.5, 0.2], [0.0, 1.0, 0.3]])
_CB = np.array([0.3, -0.2])


@pytest.mark.parametrize("args, error, message", [
    ((np.zeros((0, 3)), _CB, -np.ones(3), np.ones(3), np.zeros(3)), "ShapeError",
     "J_H must have at least one row and one column, got shape (0, 3)"),
    ((np.full((2, 3), np.nan), _CB, -np.ones(3), np.ones(3), np.zeros(3)), "NonFiniteError", "J_H contains NaN or inf"),
    ((np.ones(3), _CB, -np.ones(3), np.ones(3), np.zeros(3)), "ShapeError", "J_H must be 2-D, got shape (3,)"),
    ((_CJ, np.zeros(3), -np.ones(3), np.ones(3), np.zeros(3)), "ShapeError", "b must have length 2, got 3"),
    ((_CJ, _CB, -np.ones(3), np.ones(3), np.zeros(2)), "ShapeError", "u must have length 3, got 2"),
    ((_CJ, _CB, np.zeros(2), np.ones(3), np.zeros(3)), "ShapeError", "lb must have shape (3,), got (2,)"),
    ((_CJ, _CB, -np.ones(3), np.zeros(2), np.zeros(3)), "ShapeError", "ub must have shape (3,), got (2,)"),
    ((_CJ, _CB, np.array([0.0, 2.0, 1.0]), np.ones(3), np.zeros(3)), "InputError",  # lb = ub at column 2: valid
     "lb > ub at healthy columns [1] (0-based)"),
    ((_CJ, _CB, -np.ones(3), np.ones(3), np.zeros(3), 0.0), "InputError",
     "rtol must be a positive finite number, got 0.0"),
    ((_CJ, _CB, -np.ones(3), np.ones(3), np.zeros(3), -1e-3), "InputError",
     "rtol must be a positive finite number, got -0.001"),
])
def test_certify_names_a_bad_argument(args, error, message):
    with pytest.raises(Exception) as info:
        kkt.certify(*args)
    assert type(info.value).__name__ == error and str(info.value) == message


def test_certify_takes_a_joint_held_by_equal_bounds():
    # Equal bounds are a valid box (only lb > ub is refused): u_1 = 0.2 is fixed, columns 0 and 2 then solve
    # J u = b exactly (a unique 2 x 2 system), and a point 0.05 away from that optimum is not certified.
    lb, ub = np.array([-2.0, 0.2, -2.0]), np.array([2.0, 0.2, 2.0])
    u = np.empty(3)
    u[1] = 0.2
    u[[0, 2]] = np.linalg.solve(_CJ[:, [0, 2]], _CB - 0.2 * _CJ[:, 1])
    assert np.all(np.abs(u[[0, 2]]) < 2.0)
    assert not kkt.certify(_CJ, _CB, lb, ub, u + np.array([0.05, 0.0, 0.0])).certified

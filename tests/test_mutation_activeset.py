"""ftqp's active-set method (ftqp/qp/activeset.py) on small problems of every kind, from every kind of start.

The references: brute-force enumeration of the faces of the box for the lexicographic QP
(tests/reference.py) and scipy's bounded least squares on the augmented system for the weighted QP.
Written after a mutmut run (docs/testing.md): each start, shape and degeneracy below drives a path of
the method that the campaign reaches but the fast tests did not.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from ftqp.qp import activeset
from tests.reference import brute_force


def _problem(rng, kind: str):
    """A normalised-size problem (||J||_F ~ 1, ||b|| ~ 1) whose box makes bounds active."""
    m, h = int(rng.integers(1, 4)), int(rng.integers(2, 6))
    J = rng.standard_normal((m, h))
    if kind == "rank_deficient" and min(m, h) > 1:
        J = rng.standard_normal((m, 1)) @ rng.standard_normal((1, h))
    if kind == "duplicate":
        J[:, -1] = J[:, 0]
    if kind == "zero_column":
        J[:, -1] = 0.0
    if kind == "ill" and min(m, h) > 1:
        U, _, Vt = np.linalg.svd(J, full_matrices=False)
        J = U @ np.diag(np.logspace(0, -4, min(m, h))) @ Vt
    J /= np.linalg.norm(J)
    b = rng.standard_normal(m)
    b /= np.linalg.norm(b)
    width = rng.uniform(0.05, 0.6, h)
    centre = rng.uniform(-0.3, 0.3, h) if kind != "zero_in_box" else np.zeros(h)
    lb, ub = centre - width, centre + width
    if kind == "one_sided":
        lb[rng.random(h) < 0.5] = -np.inf
        ub[rng.random(h) < 0.5] = np.inf
    if kind == "pinned":
        k = int(rng.integers(h))
        lb[k] = ub[k] = centre[k]
    if kind == "nothing_lost":
        b[:] = 0.0
        lb[0], ub[0] = 0.2, 0.5  # u = 0 is outside the box
    return J, b, lb, ub


KINDS = ["random", "rank_deficient", "duplicate", "zero_column", "ill", "one_sided", "pinned", "nothing_lost",
         "zero_in_box"]


def _starts(rng, J, b, lb, ub):
    """Cold start, the empty face, every bound held, and random faces with random iterates."""
    h = J.shape[1]
    x0, act0 = activeset.cold_start(J, b, lb, ub)
    yield act0, x0
    yield np.zeros(h, dtype=np.int8), None
    yield np.where(np.isfinite(ub), 1, np.where(np.isfinite(lb), -1, 0)).astype(np.int8), None
    for _ in range(2):
        act = rng.integers(-1, 2, h).astype(np.int8)
        act[(act < 0) & ~np.isfinite(lb)] = 0
        act[(act > 0) & ~np.isfinite(ub)] = 0
        u0 = np.clip(rng.uniform(-1, 1, h), lb, ub)
        yield act, u0


def _check_certified(point, J, b, lb, ub, u_ref):
    assert point is not None
    scale = 1.0 + np.abs(u_ref).max()
    np.testing.assert_allclose(point.u, u_ref, rtol=0, atol=1e-8 * scale)
    assert np.all(point.u >= lb) and np.all(point.u <= ub)
    # The active set names the bounds the point sits on; w is the jump; z1 = -J^T w on the held joints.
    np.testing.assert_array_equal(point.u[point.active < 0], lb[point.active < 0])
    np.testing.assert_array_equal(point.u[point.active > 0], ub[point.active > 0])
    np.testing.assert_allclose(point.w, J @ point.u - b, rtol=0, atol=1e-14)
    held = point.active != 0
    np.testing.assert_allclose(point.z1[held], -(J.T @ point.w)[held], rtol=0, atol=1e-14)
    assert np.all(point.z1[~held] == 0.0)
    assert 0.0 <= point.dual_violation <= 1.0
    assert 0 <= point.steps <= activeset.max_steps(J.shape[1])


@pytest.mark.parametrize("kind", KINDS)
def test_the_active_set_method_reaches_the_brute_force_optimum_from_any_start(kind):
    rng = np.random.default_rng(KINDS.index(kind))
    for _ in range(8):
        J, b, lb, ub = _problem(rng, kind)
        u_ref = brute_force(J, b, lb, ub).u
        for act, u0 in _starts(rng, J, b, lb, ub):
            point = activeset.solve(J, b, lb, ub, act, u0)
            _check_certified(point, J, b, lb, ub, u_ref)
            if point.nu is not None and np.any(point.active != 0):
                # Stage 2's multipliers: z2 = -(u + J^T nu) on the held joints, 0 on the free ones.
                held = point.active != 0
                np.testing.assert_allclose(point.z2[held], -(point.u + J.T @ point.nu)[held], rtol=0,
                                           atol=1e-8 * (1 + np.abs(point.nu).max()))


def test_the_certificate_takes_no_step_from_the_optimal_face_and_refuses_others_without_steps():
    rng = np.random.default_rng(40)
    checked = 0
    for _ in range(30):
        J, b, lb, ub = _problem(rng, "random")
        point = activeset.solve(J, b, lb, ub, np.zeros(J.shape[1], dtype=np.int8))
        assert point is not None
        again = activeset.solve(J, b, lb, ub, point.active, point.u, steps=0)
        assert again is not None and again.steps == 0
        np.testing.assert_array_equal(again.u, point.u)
        if point.steps > 0:
            # The empty face was not the optimum's: without steps, no answer.
            assert activeset.solve(J, b, lb, ub, np.zeros(J.shape[1], dtype=np.int8), steps=0) is None
            checked += 1
    assert checked > 10


def _weighted_reference(J, b, lb, ub, lam):
    """BVLS on ``[J; sqrt(lam) I] u = [b; 0]``, pinned joints (lb = ub) substituted (BVLS needs lb < ub)."""
    h = J.shape[1]
    pinned = lb == ub
    u = np.where(pinned, lb, 0.0)
    free = ~pinned
    A = np.vstack([J[:, free], np.sqrt(lam) * np.eye(int(free.sum()))])
    rhs = np.concatenate([b - J[:, pinned] @ lb[pinned], np.zeros(int(free.sum()))])
    u[free] = lsq_linear(A, rhs, bounds=(lb[free], ub[free]), method="bvls", tol=1e-15).x
    assert u.shape == (h,)
    return u


@pytest.mark.parametrize("kind", ["random", "rank_deficient", "one_sided", "pinned", "duplicate"])
def test_the_weighted_qp_equals_bounded_least_squares_on_the_augmented_system(kind):
    """``min 1/2 ||J u - b||^2 + lam/2 ||u||^2`` over the box is BVLS on ``[J; sqrt(lam) I] u = [b; 0]``."""
    rng = np.random.default_rng(50 + len(kind))
    for _ in range(8):
        J, b, lb, ub = _problem(rng, kind)
        h = J.shape[1]
        lam = float(10.0 ** rng.uniform(-4, 0))
        ref = _weighted_reference(J, b, lb, ub, lam)
        x0, act0 = activeset.cold_start(J, b, lb, ub, lam)
        for act, u0 in [(act0, x0), (np.zeros(h, dtype=np.int8), None), (-act0, None)]:
            act = np.where(((act < 0) & ~np.isfinite(lb)) | ((act > 0) & ~np.isfinite(ub)), 0, act).astype(np.int8)
            point = activeset.solve(J, b, lb, ub, act, u0, lam=lam)
            assert point is not None and point.nu is None and point.z2 is None
            np.testing.assert_allclose(point.u, ref, rtol=0, atol=1e-9)
            held = point.active != 0
            g = J.T @ (J @ point.u - b) + lam * point.u  # the weighted gradient: -g on held joints
            np.testing.assert_allclose(point.z1[held], -g[held], rtol=0, atol=1e-14)
            assert np.all(point.z1[~held] == 0.0)
            sign = held & (lb != ub)  # a pinned joint (lb = ub) is held whatever its gradient
            assert np.all(point.active[sign] * g[sign] <= 1e-9)  # a held joint's gradient pushes it out
            assert 0.0 <= point.dual_violation <= 1.0


def test_cold_start_is_the_closed_form_clipped_into_the_box():
    rng = np.random.default_rng(60)
    for _ in range(20):
        J, b, lb, ub = _problem(rng, "random")
        for lam in (0.0, 0.1):
            h = J.shape[1]
            u = np.linalg.lstsq(np.vstack([J, np.sqrt(lam) * np.eye(h)]), np.concatenate([b, np.zeros(h)]),
                                rcond=None)[0]
            x, act = activeset.cold_start(J, b, lb, ub, lam)
            np.testing.assert_allclose(x, np.clip(u, lb, ub), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(act, (u > ub).astype(int) - (u < lb))
            assert act.dtype == np.int8  # the active sets' type (activeset.Certified.active)
    # A point exactly on a bound is not clipped, so it is not held.
    x, act = activeset.cold_start(np.eye(2), np.array([1.0, -1.0]), np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    np.testing.assert_array_equal(x, [1.0, -1.0])
    assert act.tolist() == [0, 0]


def test_guess_active_tolerance_is_relative_to_the_point():
    """Within ``GUESS_RTOL (1 + max|u|)`` of a bound counts as on it; here ``max|u| = 3``."""
    tol = activeset.GUESS_RTOL * 4.0
    lb, ub = np.array([-1.0, -1.0, -5.0]), np.array([1.0, 1.0, 5.0])
    u = np.array([1.0 - 0.9 * tol, -1.0 + 0.9 * tol, 3.0])
    assert activeset.guess_active(u, lb, ub).tolist() == [1, -1, 0]
    u = np.array([1.0 - 1.1 * tol, -1.0 + 1.1 * tol, 3.0])
    act = activeset.guess_active(u, lb, ub)
    assert act.tolist() == [0, 0, 0] and act.dtype == np.int8


def test_guess_active_multipliers_are_relative_to_the_largest():
    """A multiplier counts when above 1e-6 of the largest, whatever their units."""
    lb, ub = np.full(4, -1.0), np.full(4, 1.0)
    u = np.zeros(4)
    for unit in (1e-3, 1.0, 1e3):
        z = np.array([1.0, -2e-6, 0.5e-6, -0.5e-6]) * unit
        assert activeset.guess_active(u, lb, ub, z).tolist() == [1, -1, 0, 0], unit
    # A z_box shorter than u is not the bound multipliers: ignored.
    assert activeset.guess_active(u, lb, ub, np.ones(3)).tolist() == [0, 0, 0, 0]


def test_the_certified_point_names_its_problem_and_leaves_the_callers_arrays_alone():
    """``w = J u - b``, ``steps`` a count, ``lexicographic`` True for both stages and False for the weighted QP,
    ``active`` of int8 (a copy: the caller's guess is not written to)."""
    rng = np.random.default_rng(70)
    for _ in range(10):
        J, b, lb, ub = _problem(rng, "random")
        guess = np.zeros(J.shape[1], dtype=np.int8)
        for lam in (0.0, 0.1):
            point = activeset.solve(J, b, lb, ub, guess, lam=lam)
            assert point.lexicographic is (lam == 0.0)
            np.testing.assert_allclose(point.w, J @ point.u - b, rtol=0, atol=1e-14)
            assert isinstance(point.steps, int) and 0 <= point.steps <= activeset.max_steps(J.shape[1])
            assert point.active.dtype == np.int8
        assert not guess.any()
    # A guess of another integer type is taken as well.
    J, b, lb, ub = _problem(rng, "random")
    point = activeset.solve(J, b, lb, ub, np.zeros(J.shape[1], dtype=np.int64))
    assert point.active.dtype == np.int8
    np.testing.assert_allclose(point.u, brute_force(J, b, lb, ub).u, rtol=0, atol=1e-8)


@pytest.mark.parametrize("copies", [1, 5])
def test_guess_active_on_the_tolerance_and_in_boxes_narrower_than_it(copies):
    """Exactly ``GUESS_RTOL (1 + max|u|)`` from a bound counts as on it, the next float inside does not; a box
    narrower than the tolerance (a pinned joint) holds the nearer bound, ``lb`` on a tie; a point outside the box
    holds the bound it crossed; an infinite bound is never held. Once on Python floats (one copy of the cases,
    up to ``SMALL`` joints) and once on numpy's branch (five copies), with the expected sets worked out by hand."""
    tol = activeset.GUESS_RTOL * (1.0 + 3.0)  # max|u| = 3, the last case
    inf = np.inf
    cases = [  # (lb, ub, u, expected)
        (-1.0, 1.0, 1.0 - tol, 1), (-1.0, 1.0, -1.0 + tol, -1),
        (-1.0, 1.0, np.nextafter(1.0 - tol, 0.0), 0), (-1.0, 1.0, np.nextafter(-1.0 + tol, 0.0), 0),
        (0.5, 0.5, 0.5, -1), (0.5, 0.5, 0.5 + 0.5 * tol, 1), (0.5, 0.5, 0.5 - 0.5 * tol, -1),
        (0.0, tol, 0.6 * tol, 1), (0.0, tol, 0.4 * tol, -1), (0.0, tol, 0.5 * tol, -1),
        (0.0, tol, 2.0 * tol, 1), (0.0, tol, -tol, -1),
        (-1.0, 1.0, 1.5, 1), (-1.0, 1.0, -1.5, -1),
        (-inf, inf, 2.0, 0), (-inf, 1.0, 1.0, 1), (-1.0, inf, -1.0, -1), (-inf, 1.0, -2.5, 0),
        (-5.0, 5.0, 3.0, 0),
    ] * copies
    lb, ub, u, expected = (np.array(c, dtype=float) for c in zip(*cases, strict=True))
    assert (u.shape[0] <= activeset.SMALL) is (copies == 1)
    act = activeset.guess_active(u, lb, ub)
    assert act.tolist() == expected.astype(int).tolist() and act.dtype == np.int8


def test_guess_active_multipliers_exactly_at_the_threshold_do_not_count():
    """Only a multiplier *above* ``1e-6`` of the largest marks its bound: one of exactly ``1e-6`` times it
    (either sign) leaves its joint free, one the next float beyond marks it."""
    lb, ub = np.full(5, -1.0), np.full(5, 1.0)
    u = np.zeros(5)
    at = 1e-6 * 4.0
    z = np.array([4.0, -at, at, -np.nextafter(at, 1.0), np.nextafter(at, 1.0)])
    assert activeset.guess_active(u, lb, ub, z).tolist() == [1, 0, 0, -1, 1]


@pytest.mark.parametrize("start", ["free", "every_joint_held"])
def test_more_joints_than_the_python_float_branch_against_bvls(start):
    """40 joints (numpy's branch of ``_leaves_box`` and ``guess_active``), 45 rows of full column rank, so that
    stage 1's optimum is unique and is scipy's BVLS solution: the active-set method reaches it, from no joint
    held and from every joint held at its upper bound, with a third of the joints or more at a bound."""
    rng = np.random.default_rng(120)
    for _ in range(4):
        m, h = 45, 40
        J, b = rng.standard_normal((m, h)), 3.0 * rng.standard_normal(m)
        lb, ub = -rng.uniform(0.05, 0.5, h), rng.uniform(0.05, 0.5, h)
        ref = lsq_linear(J, b, bounds=(lb, ub), method="bvls", tol=1e-14).x
        act = np.zeros(h, dtype=np.int8) if start == "free" else np.ones(h, dtype=np.int8)
        point = activeset.solve(J, b, lb, ub, act)
        assert point is not None
        np.testing.assert_allclose(point.u, ref, rtol=0, atol=1e-12)
        assert (point.active != 0).sum() >= h // 3
        assert np.array_equal(point.active, activeset.guess_active(ref, lb, ub))


# ------------------------------------------------- the frozen-joint rule (a zero-length step after a release)

# Rank-2 problems of three rows (normalised, as ``Scaling.problem`` gives them) and starts on which a joint
# released for its multiplier is stopped at once by its own bound: found by a seeded search over small
# degenerate problems with ``solve`` instrumented (docs/testing.md). ``(J, b, lb, ub, act, norms)``.
_FROZEN_RULE_PROBLEMS = [
    (
        np.array([[-0.9423649107310945, -0.8297983004859394, -0.5308562502681472, -0.9999077426252031],
            [0.4944207519133036, 0.5585338176449378, 0.24791360635523102, 0.5184649181146628], [0.2114159570080633,
            0.13107850792411962, 0.13278244492680594, 0.22707411230240426]]),
        np.array([-0.09933792080772585, 1.5192690586826791, 0.20702696240524443]),
        np.array([-2.2934653556954796, -0.43961068481335547, -7.124309173295323, -3.9026503088747333]),
        np.array([5.930914890647229, 7.220938575288426, 6.403378021009069, 5.400194191689281]),
        np.array([-1, 1, -1, 0], dtype=np.int8), (1.9687538550718633, 1.5365242133932346),
    ),
    (
        np.array([[-0.08404086551120936, -0.10689970196600652, 0.019417731774199, -0.07662183721035948,
            0.03475939029509399], [0.48058275196127953, 0.5876856217182288, -0.08770525004101304, 0.36402670062089304,
            -0.07636780969103196], [0.37013930849391785, 0.36730339740775025, 0.016763513928965666,
            0.012510299137728095, 0.38346008816981525]]),
        np.array([-0.7027087942968283, 0.12294352456011026, -0.8292985519998471]),
        np.array([-1.1202566211758105, -1.0391214715294832, -1.2843990503654956, -0.1799165816741864,
            -1.5931202806178615]),
        np.array([0.5711079613276769, 0.5781307468571888, 1.377779409923193, 1.6773268555857404, 0.8416197451662503]),
        np.array([0, 0, 1, 0, -1], dtype=np.int8), (1.080608394341371, 1.0939153752290018),
    ),
    (
        np.array([[0.12302887339486335, 0.22365154348931052, -0.057197468291495246, 0.01739018792298766,
            -0.03934966028978633], [-0.38787174080573117, -0.47881579185290707, 0.19515381681526534,
            -0.019006167590556428, 0.10969886040105675], [-0.6365350408668096, 0.753696332060331, 0.4211439997918087,
            0.21249709963248326, 0.08234374010622625]]),
        np.array([0.002032426760079627, -0.9610323164935799, 0.8707472945186427]),
        np.array([-0.5939686176883078, -1.1271521038168526, -0.6267113750136324, -0.9204903873210881,
            -0.5505608249913425]),
        np.array([1.0109265340996751, 1.368826205941171, 1.3286096894820716, 0.5744461151779023, 0.37907032607434726]),
        np.array([1, 0, 0, 1, 1], dtype=np.int8), (1.304990580224477, 1.296837728867836),
    ),
]


def test_a_release_stopped_at_once_by_its_bound_ends_at_the_brute_force_optimum(monkeypatch):
    """On each problem the method takes a step of length 0 right after a release, blocked by the joint just
    released (the premise, counted by wrapping the sign tests and the step), and still ends, within its step
    limit, at the brute-force optimum (its frozen joint cleared by the next step that moves the point)."""
    seen = {"released": None, "zero_steps": 0}
    stage1, stage2, advance = activeset.stage1, activeset.stage2, activeset._advance

    def tests(test):
        def wrapped(*args):
            out = test(*args)
            seen["released"] = out[0]
            return out
        return wrapped

    def step(x, target, pr, act):
        fraction, blocked = advance(x, target, pr, act)
        if blocked is not None and blocked == seen["released"] and fraction <= 0.0:
            seen["zero_steps"] += 1
        seen["released"] = None
        return fraction, blocked

    monkeypatch.setattr(activeset, "stage1", tests(stage1))
    monkeypatch.setattr(activeset, "stage2", tests(stage2))
    monkeypatch.setattr(activeset, "_advance", step)
    for i, (J, b, lb, ub, act, norms) in enumerate(_FROZEN_RULE_PROBLEMS):
        before = seen["zero_steps"]
        point = activeset.solve(J, b, lb, ub, act, norms=norms)
        assert seen["zero_steps"] > before, i
        assert point is not None and point.steps <= activeset.max_steps(J.shape[1]), i
        ref = brute_force(J, b, lb, ub).u
        np.testing.assert_allclose(point.u, ref, rtol=0, atol=1e-9 * (1.0 + np.abs(ref).max()), err_msg=str(i))

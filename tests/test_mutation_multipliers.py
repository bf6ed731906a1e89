"""The certificate's sign tests (ftqp/qp/multipliers.py) decide faces exactly as the brute force does.

``activeset.solve(..., steps=0)`` on a face is the certificate alone: it returns a point only if the
face's optimum passes both stages' sign tests. The references: brute-force enumeration of the faces of the
box (tests/reference.py) for the lexicographic QP, scipy's BVLS on the augmented system for the weighted QP,
and faces built by hand whose multipliers are known in closed form.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ftqp.qp import activeset, multipliers
from tests.reference import brute_force


def _corner_problem(rng, m: int, h: int, held: int):
    """``b = J u*`` with ``held`` joints of ``u*`` at a bound: the optimum sits on a degenerate face (zero jump,
    more joints at bounds than ``h - m``, so ``J_F`` may leave stage 2's ``nu`` free)."""
    J = rng.standard_normal((m, h))
    J /= np.linalg.norm(J)
    centre, width = rng.uniform(-0.5, 0.5, h), rng.uniform(0.01, 0.3, h)
    lb, ub = centre - width, centre + width
    u = rng.uniform(lb, ub)
    side = rng.integers(0, 2, held)
    u[:held] = np.where(side, ub[:held], lb[:held])
    return J, J @ u, lb, ub


def _random_problem(rng, kind: str):
    m, h = int(rng.integers(1, 4)), int(rng.integers(2, 5))
    J = rng.standard_normal((m, h))
    if kind == "rank_deficient" and min(m, h) > 1:
        J = rng.standard_normal((m, 1)) @ rng.standard_normal((1, h))
    if kind == "duplicate":
        J[:, -1] = J[:, 0]
    if kind == "tiny_column":  # zero up to rounding: zero on every face (ranks relative to the whole J)
        J[:, -1] = 1e-17 * rng.standard_normal(m)
    J /= np.linalg.norm(J)
    centre, width = rng.uniform(-0.3, 0.3, h), rng.uniform(0.05, 0.6, h)
    lb, ub = centre - width, centre + width
    if kind == "pinned":
        lb[0] = ub[0] = centre[0]
    if kind == "reachable":  # zero jump: stage 2 decides every face
        return J, J @ rng.uniform(lb, ub), lb, ub
    b = rng.standard_normal(m)
    return J, b / np.linalg.norm(b), lb, ub


def _problems():
    rng = np.random.default_rng(11)
    for kind in ("random", "rank_deficient", "duplicate", "tiny_column", "pinned", "reachable"):
        for _ in range(12):
            yield kind, _random_problem(rng, kind)
    for m, h, held in ((2, 3, 2), (2, 4, 3), (3, 4, 2), (1, 3, 2)):
        for _ in range(15):
            yield f"corner {m}x{h}", _corner_problem(rng, m, h, held)


def _touching(u, lb, ub):
    """The face of a point: -1 / +1 where it is at its bound (to rounding), 0 elsewhere."""
    tol = 1e-12 * (1.0 + np.abs(u).max())
    return np.where(np.abs(u - lb) <= tol, -1, np.where(np.abs(u - ub) <= tol, 1, 0)).astype(np.int8)


def test_every_face_the_certificate_accepts_is_the_optimum_and_the_optimum_face_is_accepted(monkeypatch):
    """Soundness on all 3^h faces, completeness on the optimum's own face, every kind of degeneracy."""
    shifts = {"asked": 0, "found": 0}
    original = multipliers.sign_feasible_shift

    def counted(*args):
        shifts["asked"] += 1
        delta = original(*args)
        shifts["found"] += delta is not None
        return delta

    monkeypatch.setattr(multipliers, "sign_feasible_shift", counted)
    accepted = 0
    for kind, (J, b, lb, ub) in _problems():
        ref = brute_force(J, b, lb, ub).u
        scale = 1.0 + np.abs(ref).max()
        for face in itertools.product((-1, 0, 1), repeat=J.shape[1]):
            act = np.array(face, dtype=np.int8)
            point = activeset.solve(J, b, lb, ub, act, steps=0)
            if point is not None:
                accepted += 1
                np.testing.assert_allclose(point.u, ref, rtol=0, atol=1e-8 * scale, err_msg=f"{kind} {face}")
                assert 0.0 <= point.dual_violation <= 1.0
                # Stage 2's stationarity, u + J^T nu + z2 = 0, with z2 = 0 on the free joints.
                residual = point.u + J.T @ point.nu + point.z2
                np.testing.assert_allclose(residual, 0.0, atol=1e-9 * (1.0 + np.abs(point.nu).max()))
                assert np.all(point.z2[act == 0] == 0.0)
        own = _touching(ref, lb, ub)
        point = activeset.solve(J, b, lb, ub, own, steps=0)
        assert point is not None, (kind, own.tolist())
    assert accepted > 150
    # The premise: stage 2's linear program over the free part of nu was needed, and found a shift.
    assert shifts["found"] > 20 and shifts["asked"] > shifts["found"]


# ---------------------------------------------------------------- the tolerances, on faces built by hand

_EPS = np.finfo(float).eps


def _check_face(J, b, lb, ub, act, lam=0.0):
    point = activeset.solve(J, b, lb, ub, np.array(act, dtype=np.int8), lam=lam, steps=0)
    return None if point is None else point.dual_violation


@pytest.mark.parametrize("ratio", [0.5, 0.9, 1.1, 1.5])
def test_stage1_tolerance_is_the_jumps_scale_plus_its_rounding(ratio):
    """Joint 2 held at its upper bound -0.2, the target 0.2 + delta lower: releasing it would shrink the jump by
    ``mu = delta`` (along ``d = e_2``; ``j_2 = (0.5, 1, 0)`` also moves the free joint 1). The tolerance is
    ``DUAL_RTOL ||b|| + 64 max(m, h) eps ||J||_F max|u|`` and the violation ``mu / tol``."""
    J = np.array([[1.0, 0.5], [0.0, 1.0], [0.0, 0.0]])
    lb, ub = np.array([-1.0, -1.0]), np.array([1.0, -0.2])
    b0 = np.array([0.2, -0.2, 1.0])
    tol = multipliers.DUAL_RTOL * np.linalg.norm(b0) + 64 * 3 * _EPS * 1.5 * 0.3  # u = (0.3, -0.2)
    b = b0 - np.array([0.0, ratio * tol, 0.0])
    found = _check_face(J, b, lb, ub, [0, 1])
    if ratio < 1:
        assert found == pytest.approx(ratio, rel=1e-4)
    else:
        assert found is None


@pytest.mark.parametrize("ratio", [0.5, 0.9, 1.1, 1.5])
def test_stage1_tolerance_with_nothing_lost_is_the_rounding_of_the_jump(ratio):
    """b = 0: joint 2 held at 0.5 (its lower bound; the right sign), joint 3 at its upper bound ``epsilon``: releasing
    joint 3 would shrink the jump by ``epsilon``, against ``64 max(m, h) eps ||J||_F max|u|`` alone."""
    J = np.eye(3)
    tol = 64 * 3 * _EPS * np.sqrt(3.0) * 0.5
    lb, ub = np.array([-1.0, 0.5, -1.0]), np.array([1.0, 1.0, ratio * tol])
    found = _check_face(J, np.zeros(3), lb, ub, [0, -1, 1])
    if ratio < 1:
        assert found == pytest.approx(ratio, rel=1e-6)
    else:
        assert found is None


@pytest.mark.parametrize(("ratio", "certified"), [(1.2, True), (1.6, False)])
def test_stage2_multipliers_are_measured_along_the_feasible_direction(ratio, certified):
    """Zero jump; joint 2 held at its upper bound 0.3 with ``z_2 = -(u_2 - p_2 u_1)`` of the wrong sign, ``p_2 = 1``
    (``J = [1, 1]``): ``z_2 / sqrt(1 + p_2^2)`` against ``DUAL_RTOL (1 + max|u|)``."""
    J = np.array([[1.0, 1.0]])
    tol = multipliers.DUAL_RTOL * 1.3  # max|u| = 0.3
    z = ratio * tol  # unnormalised: beyond the tolerance either way
    b = np.array([0.6 - z])  # u_1 = b - 0.3, u_2 - u_1 = z
    found = _check_face(J, b, np.array([-1.0, -1.0]), np.array([1.0, 0.3]), [0, 1])
    if certified:
        assert found == pytest.approx(ratio / np.sqrt(2.0), rel=1e-5)
    else:
        assert found is None


@pytest.mark.parametrize("ratio", [0.5, 0.9, 1.1, 1.5])
@pytest.mark.parametrize(("a", "lam", "b1"), [(1.0, 0.5, 0.3), (0.25, 0.05, 0.1)])
def test_weighted_tolerance(ratio, a, lam, b1):
    """``min 1/2 ||J u - b||^2 + lam/2 ||u||^2``, ``J = a I``, with joint 2 held at its upper bound 0.2 and a
    gradient ``g_2 = a (0.2 a - b_2) + 0.2 lam`` that pushes it inwards; tolerance
    ``DUAL_RTOL (||J||_F (||b|| + ||J||_F max|u|) + lam max|u|)`` (below 1e-9 in the second case)."""
    J, c = a * np.eye(2), 0.2
    u1 = a * b1 / (a * a + lam)  # the free joint's optimum
    b2 = (a * a + lam) * c / a  # g_2 = 0 there
    scale, top = a * np.sqrt(2.0), max(abs(u1), c)
    tol = multipliers.DUAL_RTOL * (scale * (np.hypot(b1, b2) + scale * top) + lam * top)
    b = np.array([b1, b2 - ratio * tol / a])
    found = _check_face(J, b, np.array([-1.0, -1.0]), np.array([1.0, c]), [0, 1], lam=lam)
    if ratio < 1:
        assert found == pytest.approx(ratio, rel=1e-4)
    else:
        assert found is None


def test_no_wrong_multiplier_no_violation():
    """An interior optimum, a face whose held joints all have clear right signs, and a pinned joint (held
    whatever its multiplier): a violation of 0."""
    J = np.eye(2)
    box = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert _check_face(J, np.array([0.3, -0.2]), *box, [0, 0]) == 0.0
    assert _check_face(J, np.array([2.0, -3.0]), *box, [1, -1]) == 0.0
    assert _check_face(J, np.array([2.0, -3.0]), *box, [1, -1], lam=0.1) == 0.0
    pinned = (np.array([-1.0, 0.4]), np.array([1.0, 0.4]))  # joint 2 at 0.4, its target -0.2
    assert _check_face(J, np.array([0.3, -0.2]), *pinned, [0, 1]) == 0.0
    assert _check_face(J, np.array([0.3, -0.2]), *pinned, [0, -1]) == 0.0


@pytest.mark.parametrize("ratio", [0.0, 0.5, 0.9])
def test_joints_within_the_stage1_tolerance_are_tested_by_stage2(ratio):
    """Joints 2 and 3 have the same column ``e_2`` and are held at 0.3 (upper bound) and 0.1 (lower bound);
    their stage-1 multipliers, ``+mu`` and ``-mu``, are within the tolerance (``ratio``), so neither is held by
    stage 1. Stage 2 then needs one ``nu_2`` with ``0.3 + nu_2 <= 0 <= 0.1 + nu_2``: none, the face is refused
    (moving both towards 0.2 keeps ``J u`` and shrinks ``||u||``)."""
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    b0 = np.array([0.2, 0.4, 1.0])
    tol = multipliers.DUAL_RTOL * np.linalg.norm(b0) + 64 * 3 * _EPS * np.sqrt(3.0) * 0.3
    lb, ub = np.array([-1.0, -1.0, 0.1]), np.array([1.0, 0.3, 1.0])
    assert _check_face(J, b0 - np.array([0.0, ratio * tol, 0.0]), lb, ub, [0, 1, -1]) is None
    # The premise: with the two joints apart (0.1 and 0.1), the same face is certified.
    assert _check_face(J, b0 - np.array([0.0, 0.2 + ratio * tol, 0.0]), lb, np.array([1.0, 0.1, 1.0]),
                       [0, 1, -1]) is not None


@pytest.mark.parametrize("n", [0, 1, 7, 255, 256, 257, 1000])
def test_masks_are_constant_arrays_of_any_length(n):
    for value in (True, False):
        mask = multipliers._mask(value, n)
        np.testing.assert_array_equal(mask, np.full(n, value))
        assert mask.dtype == bool
        if n <= 256:  # a view of a shared constant: nobody may write to it
            assert not mask.flags.writeable


@pytest.mark.parametrize("n", [1, 2, multipliers.SMALL - 1, multipliers.SMALL, multipliers.SMALL + 1, 100])
def test_reductions_equal_numpys_on_both_sides_of_the_python_float_branch(n):
    """``_amax``, ``_amin``, ``_max_abs`` and ``_all`` equal numpy's ``max``, ``min``, ``max(abs)`` and ``all``,
    on Python floats (up to ``SMALL`` entries) and on numpy's reductions (beyond), with the extreme entry at
    either end and in the middle, negative vectors, and a single False anywhere."""
    rng = np.random.default_rng(n)
    for _ in range(20):
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-5, 6)
        for v in (x, -np.abs(x), np.abs(x), np.roll(x, n // 2)):
            assert multipliers._amax(v) == float(np.max(v)) and isinstance(multipliers._amax(v), float)
            assert multipliers._amin(v) == float(np.min(v)) and isinstance(multipliers._amin(v), float)
            assert multipliers._max_abs(v) == float(np.max(np.abs(v)))
    for k in range(n):
        mask = np.ones(n, dtype=bool)
        assert multipliers._all(mask) is True
        mask[k] = False
        assert multipliers._all(mask) is False
        assert multipliers._all(~mask) is (n == 1)
    assert multipliers._all(np.zeros(0, dtype=bool)) is True


@pytest.mark.parametrize("push", [1.0, -1.0])
@pytest.mark.parametrize("a", [0.2, -0.3])
@pytest.mark.parametrize("gap", [0.05, 0.15])
def test_stage2s_linear_program_beside_a_joint_held_by_stage1(monkeypatch, push, a, gap):
    """Every joint held: joint 1 alone on row 1, pushed beyond its bound (``b_1 = 5 push``: stage 1 holds it);
    joints 2 and 3 share row 2's column, at ``u_2 = a`` (its lower bound) and ``u_3 = a - gap`` (its upper
    bound), with no jump on row 2. The least-norm ``nu`` (0: no free joint) gives one of them the wrong sign
    (``gap < |a|``), and only a shift of ``nu_2`` into ``[-a, gap - a]`` (the linear program) gives both the
    right one. The brute force's optimum is that corner: the certificate accepts it, whatever stage 1's
    joint's stage-2 multiplier."""
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    b = np.array([5.0 * push, 2.0 * a - gap])
    lb, ub = np.array([-1.0, a, -1.0]), np.array([1.0, 1.0, a - gap])
    ref = brute_force(J, b, lb, ub).u
    np.testing.assert_allclose(ref, [push, a, a - gap], rtol=0, atol=1e-12)
    shifts = []
    original = multipliers.sign_feasible_shift
    monkeypatch.setattr(multipliers, "sign_feasible_shift", lambda *args: shifts.append(original(*args)) or shifts[-1])
    point = activeset.solve(J, b, lb, ub, np.array([int(push), -1, 1], dtype=np.int8), steps=0)
    assert point is not None
    np.testing.assert_allclose(point.u, ref, rtol=0, atol=1e-12)
    assert 0.0 <= point.dual_violation <= 1.0
    assert len(shifts) == 1 and shifts[0] is not None  # the premise: the linear program was needed and shifted nu
    np.testing.assert_allclose(point.u + J.T @ point.nu + point.z2, 0.0, atol=1e-9)


# ------------------------------------------ stage 2's reported violation, written out from docs/qp.md


def _near_tolerance_face(rng, m: int, k: int, held: int, rank: int):
    """Zero jump, the last ``k`` joints free (``u_F`` in the row space of ``J_F``: the face's least-norm
    optimum), the first ``held`` at a bound with stage-2 multipliers ``z_i`` set to ``-act_i c_i tol2``:
    ``c_i < 0`` right-signed, ``0 < c_i < 1`` wrong-signed within the tolerance before normalising, larger
    wrong-signed beyond it. ``J`` of rank ``rank``."""
    h = k + held
    J = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, h))
    J /= np.linalg.norm(J)
    J_F = J[:, held:]
    u = np.zeros(h)
    u[held:] = np.linalg.pinv(J_F) @ rng.standard_normal(m)
    u[held:] *= rng.uniform(0.1, 0.5) / max(np.abs(u[held:]).max(), 1e-300)
    nu = -np.linalg.pinv(J_F).T @ u[held:]
    act = np.zeros(h, dtype=np.int8)
    act[:held] = rng.choice(np.array([-1, 1], dtype=np.int8), held)
    tol2 = multipliers.DUAL_RTOL * (1.0 + max(np.abs(u).max(), np.abs(J[:, :held].T @ nu).max()))
    c = rng.choice([rng.uniform(-2.0, -0.1), rng.uniform(0.05, 0.95), rng.uniform(1.05, 6.0)], held)
    u[:held] = -J[:, :held].T @ nu + act[:held] * c * tol2  # z_i = -(u_i + j_i^T nu) = -act_i c_i tol2
    lb, ub = u - rng.uniform(0.2, 0.6, h), u + rng.uniform(0.2, 0.6, h)
    lb[:held] = np.where(act[:held] < 0, u[:held], lb[:held])
    ub[:held] = np.where(act[:held] > 0, u[:held], ub[:held])
    return J, J @ u, lb, ub, act


def _documented_stage2_violation(J, u, act):
    """docs/qp.md, "What certified means", 3: ``z_i = -(u_i + j_i^T nu)`` with the least-norm ``nu`` of
    ``J_F^T nu = -u_F``, wrong-signed part divided by ``sqrt(1 + ||p_i||^2)``, ``p_i = pinv(J_F) j_i``, over
    ``DUAL_RTOL (1 + max|u|)``."""
    free, held = act == 0, act != 0
    J_F, J_A = J[:, free], J[:, held]
    nu = np.linalg.lstsq(J_F.T, -u[free], rcond=None)[0]
    z = -(u[held] + J_A.T @ nu)
    p = np.linalg.pinv(J_F) @ J_A
    wrong = np.maximum(-act[held] * z, 0.0) / np.sqrt(1.0 + (p * p).sum(axis=0))
    return wrong.max() / (multipliers.DUAL_RTOL * (1.0 + np.abs(u).max()))


@pytest.mark.parametrize(("m", "k", "held", "rank"), [(3, 2, 2, 3), (4, 1, 3, 4), (2, 3, 2, 2), (2, 4, 1, 2),
                                                     (3, 3, 2, 1), (3, 4, 2, 2)],
                         ids=["skinny", "skinny-one-free", "fat", "fat-one-held", "rank-1", "rank-2"])
def test_stage2_reports_its_normalised_violation(monkeypatch, m, k, held, rank):
    """``dual_violation`` of an accepted face is the documented value, whichever pass decided it (stage 1 is
    quiet at zero jump); a face whose documented value is below 1 is accepted, and on full-row-rank faces
    (``nu`` unique, no linear program) one above 1 is refused."""
    calls = []
    original = multipliers.sign_feasible_shift
    monkeypatch.setattr(multipliers, "sign_feasible_shift", lambda *a: calls.append(1) or original(*a))
    rng = np.random.default_rng(100 + 10 * m + k + held + rank)
    within_first_pass, accepted = 0, 0
    for _ in range(40):
        J, b, lb, ub, act = _near_tolerance_face(rng, m, k, held, rank)
        asked = len(calls)
        point = activeset.solve(J, b, lb, ub, act, steps=0)
        u = np.where(act < 0, lb, np.where(act > 0, ub, 0.0))
        u[act == 0] = np.linalg.pinv(J[:, act == 0]) @ (b - J[:, act != 0] @ u[act != 0])
        expected = _documented_stage2_violation(J, u, act)
        free_rank = np.linalg.matrix_rank(J[:, act == 0])
        if point is None:
            assert expected > 1.0 - 1e-6 and (len(calls) > asked or free_rank == m or expected > 1.0 + 1e-6)
            continue
        accepted += 1
        np.testing.assert_allclose(point.u, u, rtol=0, atol=1e-12)
        if len(calls) == asked:  # no shift of nu: the value of the least-norm nu
            # atol: the rounding of z (a few eps of u) over tol2
            np.testing.assert_allclose(point.dual_violation, expected, rtol=1e-6, atol=2e-5)
            unnormalised = np.maximum(-act * -(u + J.T @ np.linalg.lstsq(J[:, act == 0].T, -u[act == 0],
                                                                     rcond=None)[0]), 0.0)[act != 0].max()
            within_first_pass += 0.0 < unnormalised <= multipliers.DUAL_RTOL * (1.0 + np.abs(u).max())
        assert point.dual_violation <= 1.0
        if free_rank == m:
            assert expected <= 1.0 + 1e-6
    # The premise: faces decided by the first pass with a wrong sign within the tolerance, and others.
    assert within_first_pass >= 5 and accepted > within_first_pass


def test_solves_stage_records_report_the_normalised_violation():
    """``ftqp.solve`` on faults whose QP is such a face (the locked joint's column ``b``, ``qd = 1`` there,
    velocity limits ``lb``, ``ub`` on joints at rest): where its answer sits on the face built, both stage
    records report the documented value in the normalised units of ``ftqp.qp.scaling``."""
    import ftqp
    from ftqp.qp.scaling import Scaling

    rng = np.random.default_rng(3)
    compared = nonzero = 0
    for m, k, held, rank in [(3, 2, 2, 3), (2, 3, 2, 2), (3, 3, 2, 1)] * 10:
        J_H, b, lb, ub, act = _near_tolerance_face(rng, m, k, held, rank)
        h = J_H.shape[1]
        limits = ftqp.Limits(qd_min=np.append(lb, -2.0), qd_max=np.append(ub, 2.0))
        res = ftqp.solve(np.column_stack([J_H, b]), np.append(np.zeros(h), 1.0), [h], limits, fast_path=False)
        side = {None: 0, "lower": -1, "upper": 1}
        if not np.array_equal([side[a] for a in res.active[:h]], act):
            continue  # a multiplier beyond the tolerance: the optimum is on another face
        s = Scaling.of(res.problem.J_H, res.problem.b, res.problem.lb, res.problem.ub)
        expected = _documented_stage2_violation(res.problem.J_H / s.jacobian, res.u[:h] / s.velocity, act)
        for stage in res.stages:
            assert stage.polished
            np.testing.assert_allclose(stage.dual_violation, expected, rtol=1e-6, atol=2e-5)
        compared += 1
        nonzero += expected > 0.1
    assert compared >= 10 and nonzero >= 5

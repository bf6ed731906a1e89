"""The batched certificate and face solves (ftqp/qp/batch_certificate.py) against independent references.

:func:`check` on a stack that mixes every kind of member and face decides each member as the scalar
certificate (:mod:`ftqp.qp.multipliers`) decides it alone, and asks for the linear program exactly where the
scalar code solves one; :class:`FaceStack` on every route (Gram fat and skinny, SVD) equals numpy's SVD
pseudoinverse, and takes the Gram route exactly where the face's own Gram matrix, inverted by numpy, passes the
conditioning test; :meth:`Members.of` its definitions. Faces built by hand put multipliers at fractions and
multiples of each stage's tolerance. docs/testing.md, "Mutation testing".
"""

from __future__ import annotations

import numpy as np
import pytest

from ftqp.qp import activeset, multipliers
from ftqp.qp.batch_certificate import FaceStack, Members, check
from ftqp.qp.scaling import Scaling

from .test_batch_certificate import _scalar as scalar_certificate

EPS = np.finfo(float).eps


def _problem(rng, kind: str, m: int, n: int):
    J = rng.standard_normal((m, n))
    if kind == "rank_deficient":
        J = np.outer(rng.standard_normal(m), rng.standard_normal(n))
    if kind == "duplicate":
        J[:, -1] = J[:, 0]
    if kind == "tiny_column":  # zero up to rounding: zero on every face
        J[:, -1] = 1e-17 * rng.standard_normal(m)
    centre, width = rng.uniform(-0.3, 0.3, n), rng.uniform(0.05, 0.6, n)
    lb, ub = centre - width, centre + width
    if kind == "pinned":
        lb[0] = ub[0] = centre[0]
    b = rng.standard_normal(m) * np.linalg.norm(J) * 0.5
    if kind == "reachable":  # zero jump: stage 2 decides every face
        b = J @ rng.uniform(lb, ub)
    if kind == "corner":  # zero jump at a point with more joints at bounds than n - m: nu may be free
        u = rng.uniform(lb, ub)
        u[: m + 1] = np.where(rng.integers(0, 2, m + 1), ub[: m + 1], lb[: m + 1])
        b = J @ u
    s = Scaling.of(J, b, lb, ub)
    return (*s.problem(J, b, lb, ub), s.norms)


KINDS = ("random", "rank_deficient", "duplicate", "tiny_column", "pinned", "reachable", "corner")


def _scalar(pr, act, frozen, calls):
    """tests/test_batch_certificate.py's scalar certificate on the face of ``act``, with whether it asked the
    linear program: ``(x, release, violation, lp)``, or None if the face's optimum leaves the box."""
    before = calls[0]
    found = scalar_certificate(pr, act, frozen)
    return None if found is None else (*found, calls[0] > before)


def _faces(rng, lb, ub, count):
    n = lb.shape[0]
    for _ in range(count):
        pick = rng.integers(-1, 2, n)
        act = np.where((pick < 0) & np.isfinite(lb), -1, np.where((pick > 0) & np.isfinite(ub), 1, 0))
        yield act.astype(np.int8)


@pytest.mark.parametrize(("seed", "m", "n"), [(1, 2, 4), (2, 3, 5), (3, 1, 3)])
def test_a_mixed_stack_is_decided_member_by_member_as_the_scalar_certificate(monkeypatch, seed, m, n):
    calls = _counted_linear_program(monkeypatch)
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(60):
        J, b, lb, ub, norms = _problem(rng, KINDS[i % len(KINDS)], m, n)
        pr = activeset._Problem(J, b, lb, ub, 0.0, norms)
        optimum = activeset.solve(J, b, lb, ub, np.zeros(n, dtype=np.int8), norms=norms)
        for k, act in enumerate([optimum.active, *_faces(rng, lb, ub, 4)]):
            frozen = np.zeros(n, dtype=bool)
            if k == 1:  # a frozen held joint: its multiplier is ignored
                frozen[np.flatnonzero(act)[:1]] = True
            found = _scalar(pr, act, frozen, calls)
            if found is not None:
                rows.append((J, b, lb, ub, norms, act, frozen, *found))
    if m > 1:
        # A member with a huge free optimum (cond 1e7, a wide box): the rounding term of its stage-1 tolerance,
        # noise ||J|| max|x|, is 100 times the others' tolerances; theirs must not take it.
        J = np.linalg.svd(rng.standard_normal((m, n)), full_matrices=False)[0] @ np.diag(np.logspace(0, -7, m)) @ \
            np.linalg.svd(rng.standard_normal((m, n)), full_matrices=False)[2]
        b = np.linalg.svd(J)[0][:, -1] * 10.0
        lb, ub = np.full(n, -1e9), np.full(n, 1e9)
        s = Scaling.of(J, b, lb, ub)
        J, b, lb, ub = s.problem(J, b, lb, ub)
        free = np.zeros(n, dtype=np.int8)
        rows.append((J, b, lb, ub, s.norms, free, np.zeros(n, dtype=bool),
                     *_scalar(activeset._Problem(J, b, lb, ub, 0.0, s.norms), free, np.zeros(n, dtype=bool), calls)))
        assert 64 * max(m, n) * EPS * s.norms[0] * np.abs(rows[-1][7]).max() > 100 * 1e-9 * max(r[4][1] for r in rows)
    C = len(rows)
    stack = [np.stack([r[k] for r in rows], axis=-1) for k in range(4)]
    norms = np.array([r[4] for r in rows]).T
    mem = Members.of(*stack, np.ones((n, C), dtype=bool), norms[0], norms[1])
    act = np.stack([r[5] for r in rows], axis=-1)
    frozen = np.stack([r[6] for r in rows], axis=-1)
    x = np.stack([r[7] for r in rows], axis=-1)
    face = FaceStack(mem.J, (act == 0) & ~mem.negligible, mem.scale)
    decision = check(mem, face, x, act, frozen)
    counts = {"certified": 0, "release": 0, "lp": 0, "frozen": 0}
    for i, (*_, release, violation, lp) in enumerate(rows):
        assert decision.undecided[i] == lp, i
        if lp:
            counts["lp"] += 1
            assert not decision.certified[i] and decision.release[i] == -1
            continue
        assert decision.certified[i] == (release is None), i
        if release is None:
            counts["certified"] += 1
            assert decision.release[i] == -1
            assert decision.violation[i] <= 1.0
            np.testing.assert_allclose(decision.violation[i], violation, rtol=1e-6, atol=1e-12)
        else:
            counts["release"] += 1
            assert act[decision.release[i], i] != 0 and not frozen[decision.release[i], i]
            np.testing.assert_allclose(decision.violation[i], violation, rtol=1e-6 if violation < 1e6 else 1e-2)
            counts["frozen"] += frozen[:, i].any()
    assert counts["certified"] >= 50 and counts["release"] >= 50 and counts["frozen"] >= 10, counts


def test_undecided_exactly_where_the_scalar_certificate_needs_its_linear_program(monkeypatch):
    """Degenerate corners (``J_F`` leaves ``nu`` free): the batch hands over exactly the faces on which the
    scalar certificate asks its linear program for a sign-feasible shift."""
    asked = []
    original = multipliers.sign_feasible_shift
    monkeypatch.setattr(multipliers, "sign_feasible_shift", lambda *a: (asked.append(1), original(*a))[1])
    rng = np.random.default_rng(7)
    m, n = 2, 4
    rows = []
    for _ in range(150):
        J, b, lb, ub, norms = _problem(rng, "corner", m, n)
        pr = activeset._Problem(J, b, lb, ub, 0.0, norms)
        for act in _faces(rng, lb, ub, 6):
            calls = [len(asked)]
            found = _scalar(pr, act, np.zeros(n, dtype=bool), [0])
            if found is not None:
                rows.append((J, b, lb, ub, norms, act, found[0], found[1], len(asked) > calls[0]))
    C = len(rows)
    stack = [np.stack([r[k] for r in rows], axis=-1) for k in range(4)]
    norms = np.array([r[4] for r in rows]).T
    mem = Members.of(*stack, np.ones((n, C), dtype=bool), norms[0], norms[1])
    act = np.stack([r[5] for r in rows], axis=-1)
    x = np.stack([r[6] for r in rows], axis=-1)
    decision = check(mem, FaceStack(mem.J, act == 0, mem.scale), x, act, np.zeros((n, C), dtype=bool))
    lp = np.array([r[8] for r in rows])
    np.testing.assert_array_equal(decision.undecided, lp)
    assert 5 <= lp.sum() <= C - 50
    scalar_release = np.array([-1 if r[7] is None else r[7] for r in rows])
    decided = ~lp
    np.testing.assert_array_equal(decision.certified[decided], scalar_release[decided] < 0)


# ---------------------------------------------------------------- Members


def test_members_of_as_defined():
    rng = np.random.default_rng(3)
    m, n, C = 3, 5, 4
    J = rng.standard_normal((m, n, C))
    healthy = np.ones((n, C), dtype=bool)
    healthy[0, 1] = healthy[1, 2] = healthy[2, 2] = False
    healthy[:, 3] = [True, True, False, False, False]
    J *= healthy
    scale = np.sqrt(np.einsum("mnc,mnc->c", J, J))
    h = healthy.sum(axis=0)
    rank_tol = np.maximum(m, h) * EPS * scale
    # Columns just below and just above the rank tolerance.
    J[:, 4, 0] *= 0.99 * rank_tol[0] / np.linalg.norm(J[:, 4, 0])
    J[:, 4, 1] *= 1.01 * rank_tol[1] / np.linalg.norm(J[:, 4, 1])
    lb, ub = -np.ones((n, C)), np.ones((n, C))
    lb[3] = ub[3] = 0.25  # pinned where healthy
    b = rng.standard_normal((m, C))
    mem = Members.of(J, b, lb, ub, healthy, scale, np.linalg.norm(b, axis=0))
    np.testing.assert_array_equal(mem.rank_tol, rank_tol)
    np.testing.assert_array_equal(mem.noise, 64 * np.maximum(m, h) * EPS)
    np.testing.assert_array_equal(mem.pinned, healthy & (np.arange(n) == 3)[:, None])
    want = np.zeros((n, C), dtype=bool)
    want[4, 0] = True
    np.testing.assert_array_equal(mem.negligible, want)
    part = mem.take(np.array([2, 0]))
    for name in ("J", "b", "lb", "ub", "healthy", "scale", "b_norm", "rank_tol", "noise", "pinned", "negligible"):
        np.testing.assert_array_equal(getattr(part, name), getattr(mem, name)[..., [2, 0]], err_msg=name)


# ---------------------------------------------------------------- FaceStack


def _pinv(A, m, k, scale):
    """numpy's SVD pseudoinverse with ftqp's rank threshold ``max(m, k) eps max(sigma_max, scale)``."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s.size == 0:
        return np.zeros(A.shape[::-1]), 0
    keep = s > max(m, k) * EPS * max(s[0], scale)
    return (Vt[keep].T / s[keep]) @ U[:, keep].T, int(keep.sum())


def _faces_of_every_route(seed: int, m: int, n: int, C: int):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((m, n, C))
    free = rng.uniform(size=(n, C)) < rng.uniform(0.1, 1.0, C)
    free[:, :4] = free[:, 8:16] = True  # fat, full
    free[:, 4:8] = np.arange(n)[:, None] < np.arange(4)[None, :]  # k = 0..3 < m: skinny
    for c in range(8, 12):  # rank-deficient fat faces: the SVD
        J[:, :, c] = np.outer(rng.standard_normal(m), rng.standard_normal(n))
    for c in range(12, 16):  # cond about 1e6: the Gram matrix fails the test
        U, _, Vt = np.linalg.svd(J[:, :, c], full_matrices=False)
        J[:, :, c] = (U * np.logspace(0, -6, m)) @ Vt
    J[:, 0, 16:20] = J[:, 1, 16:20]  # duplicate columns on skinny faces: singular G
    free[:, 16:20] = np.arange(n)[:, None] < 2
    scale = np.sqrt(np.einsum("mnc,mnc->c", J, J))
    return J, free, scale


@pytest.mark.parametrize(("m", "n"), [(3, 6), (2, 5), (4, 4)])
def test_face_stack_is_numpys_pseudoinverse_on_every_route(m, n):
    C = 60
    J, free, scale = _faces_of_every_route(m + n, m, n, C)
    face = FaceStack(J, free, scale)
    rng = np.random.default_rng(m)
    r, v = rng.standard_normal((m, C)), rng.standard_normal((n, C))
    routes = set()
    for c in range(C):
        F = free[:, c]
        k = int(F.sum())
        pinv_F, rank = _pinv(J[:, F, c], m, k, scale[c])
        pinv = np.zeros((n, m))
        pinv[F] = pinv_F
        size = 1.0 + np.abs(pinv).max()
        np.testing.assert_allclose(face.pinv_t[:, :, c], pinv.T, rtol=0, atol=1e-9 * size, err_msg=str(c))
        assert face.rank[c] == rank, c
        assert face.full_row_rank[c] == (rank == m), c
        if c < 8 or 8 <= c < 20:  # well-conditioned faces take a Gram route, singular or cond-1e6 ones the SVD
            assert face.svd[c] == (c >= 8), c
        routes.add("svd" if face.svd[c] else "none" if k == 0 else "fat" if k >= m else "skinny")
        P = pinv @ J[:, :, c]
        np.testing.assert_allclose(face.solve(r)[:, c], pinv @ r[:, c], rtol=0, atol=1e-9 * size * 4)
        np.testing.assert_allclose(face.dual(v)[:, c], pinv.T @ v[:, c], rtol=0, atol=1e-9 * size * 4)
        np.testing.assert_allclose(face.compensation_t(J, v)[:, c], P.T @ v[:, c], rtol=0, atol=1e-8 * size ** 2)
        d = np.linalg.norm(J[:, :, c] - J[:, :, c] * F @ P, axis=0) if rank < m else np.zeros(n)
        np.testing.assert_allclose(face.residual_norms(J)[:, c], d, rtol=0, atol=1e-9 * size)
        # Rounding of P at cond 1e6: eps cond^2.
        np.testing.assert_allclose(face.compensation_norms(J)[:, c], np.sqrt(1.0 + (P**2).sum(axis=0)),
                                   rtol=1e-4 if 12 <= c < 16 else 1e-9, err_msg=str(c))
    assert routes == {"svd", "none", "fat", "skinny"}
    part = face.take(np.array([5, 9, 1]))
    for name in ("Jz", "pinv_t"):
        np.testing.assert_array_equal(getattr(part, name), getattr(face, name)[:, :, [5, 9, 1]])
    for name in ("rank", "full_row_rank", "svd"):
        np.testing.assert_array_equal(getattr(part, name), getattr(face, name)[[5, 9, 1]])


def test_solve_refines_an_ill_conditioned_face():
    """At cond 3e11 (SVD route), a large ``r`` nearly in the face's range: the refined solve leaves the residual
    of numpy's least squares (1e-5), not the explicit pseudoinverse's rounding times cond (about 1)."""
    rng = np.random.default_rng(5)
    m, n, C = 4, 3, 6
    J = rng.standard_normal((m, n, C))
    for c in range(C):
        U, _, Vt = np.linalg.svd(J[:, :, c], full_matrices=False)
        J[:, :, c] = (U * np.logspace(0, -11.5, n)) @ Vt
    face = FaceStack(J, np.ones((n, C), dtype=bool), np.sqrt(np.einsum("mnc,mnc->c", J, J)))
    assert face.svd.all()
    r = np.einsum("mnc,nc->mc", J, rng.standard_normal((n, C)) * 1e6) + 1e-4 * rng.standard_normal((m, C))
    u = face.solve(r)
    for c in range(C):
        best = np.linalg.lstsq(J[:, :, c], r[:, c], rcond=None)[0]
        assert np.linalg.norm(J[:, :, c] @ u[:, c] - r[:, c]) <= 1.01 * np.linalg.norm(J[:, :, c] @ best - r[:, c])


def test_compensation_norms_in_blocks_of_members():
    """Long arms: ``P`` (n x n per member) is formed a block of members at a time; every block is right."""
    rng = np.random.default_rng(8)
    m, n, C = 2, 300, 100  # blocks of 4e6 // n^2 = 44 members: three blocks, the last one short
    J = rng.standard_normal((m, n, C))
    free = rng.uniform(size=(n, C)) < 0.5
    face = FaceStack(J, free, np.sqrt(np.einsum("mnc,mnc->c", J, J)))
    got = face.compensation_norms(J)
    for c in (0, 43, 44, 87, 88, 99):
        pinv = np.zeros((n, m))
        pinv[free[:, c]] = np.linalg.pinv(J[:, free[:, c], c])
        P = pinv @ J[:, :, c]
        np.testing.assert_allclose(got[:, c], np.sqrt(1.0 + (P**2).sum(axis=0)), rtol=1e-9, err_msg=str(c))


# ---------------------------------------------------------------- hand-built faces near the tolerances


def _row(J, b, lb, ub, act, frozen, calls):
    """A normalised member and the scalar certificate's answer on the face of ``act`` (None if it leaves the box)."""
    s = Scaling.of(J, b, lb, ub)
    J, b, lb, ub = s.problem(J, b, lb, ub)
    found = _scalar(activeset._Problem(J, b, lb, ub, 0.0, s.norms), act, frozen, calls)
    return None if found is None else (J, b, lb, ub, s.norms, act, frozen, *found)


def _decide(rows):
    """:func:`check` on the stack of ``rows`` (as :func:`_row` gives them)."""
    n, C = rows[0][0].shape[1], len(rows)
    stack = [np.stack([r[k] for r in rows], axis=-1) for k in range(4)]
    norms = np.array([r[4] for r in rows]).T
    mem = Members.of(*stack, np.ones((n, C), dtype=bool), norms[0], norms[1])
    act, frozen, x = (np.stack([r[k] for r in rows], axis=-1) for k in (5, 6, 7))
    return check(mem, FaceStack(mem.J, (act == 0) & ~mem.negligible, mem.scale), x, act, frozen)


def _counted_linear_program(monkeypatch):
    calls = [0]
    original = multipliers.sign_feasible_shift

    def counted(*args):
        calls[0] += 1
        return original(*args)

    monkeypatch.setattr(multipliers, "sign_feasible_shift", counted)
    return calls


def _assert_as_scalar(decision, rows):
    for i, (*_, release, violation, lp) in enumerate(rows):
        assert decision.undecided[i] == lp, i
        if lp:
            assert not decision.certified[i] and decision.release[i] == -1, i
            continue
        assert decision.certified[i] == (release is None), i
        assert decision.release[i] == (-1 if release is None else release), i
        np.testing.assert_allclose(decision.violation[i], violation, rtol=1e-6, atol=1e-12, err_msg=str(i))


def test_a_right_signed_stage1_multiplier_just_inside_the_tolerance_is_not_taken_as_strong(monkeypatch):
    """Two held joints, no free one, a jump ``w``: joint 0's stage-1 multiplier is far beyond the tolerance,
    joint 1's of the right sign at ``c tol1`` for ``c`` from 0.1 to 10 (``j_1`` nearly orthogonal to ``w``).
    Below ``c = 1`` joint 1 is weak, and stage 2 (its bound below zero) asks the linear program; the batch's
    stage-1 shortcut (every held joint strongly right-signed) must leave it as the scalar one does."""
    calls = _counted_linear_program(monkeypatch)
    rows, kinds = [], set()
    for c in np.logspace(-1, 1, 41):
        J = np.array([[1.0, 0.0], [0.0, 1.0]])
        lb, ub = np.array([-0.5, -0.5]), np.array([0.5, 0.5])
        b = np.array([-3.0, 0.0])
        tol1 = 1e-9 * np.linalg.norm(b)  # the rounding term of the tolerance is 1e5 times smaller
        b[1] = lb[1] - c * tol1  # w_1 = c tol1: mu_1 = w_1, right-signed at a lower bound
        row = _row(J, b, lb, ub, np.array([-1, -1], dtype=np.int8), np.zeros(2, dtype=bool), calls)
        rows.append(row)
        kinds.add((row[-1], row[-3] is None))
    assert kinds == {(True, True), (False, True)}, kinds  # the linear program (it finds a shift) below c = 1
    _assert_as_scalar(_decide(rows), rows)


def test_a_jump_below_the_tolerance_reports_stage_2s_violation_alone(monkeypatch):
    """Held joints independent of the free ones (``J_F`` of rank 1 < m) and a jump of ``1e-3 tol1``: stage 1
    decides nothing (its multipliers, of either sign, are at most the jump) and reports no violation, so a face
    whose stage-2 multipliers are all right-signed has violation 0, as the scalar certificate says."""
    calls = _counted_linear_program(monkeypatch)
    rng = np.random.default_rng(12)
    m, n = 2, 3
    rows = []
    for _ in range(40):
        J = rng.standard_normal((m, n))
        x = rng.uniform(-0.5, 0.5, n)
        nu = -J[:, 2] * x[2] / (J[:, 2] @ J[:, 2])  # -pinv(j_2)^T x_2
        z = -(x[:2] + J[:, :2].T @ nu)
        act = np.array([*np.where(z <= 0, -1, 1), 0], dtype=np.int8)  # z <= 0 at a lower bound: right-signed
        lb, ub = x - rng.uniform(0.1, 1, n), x + rng.uniform(0.1, 1, n)
        lb[:2] = np.where(act[:2] < 0, x[:2], lb[:2])
        ub[:2] = np.where(act[:2] > 0, x[:2], ub[:2])
        b = J @ x
        r = rng.standard_normal(m)
        r -= J[:, 2] * (J[:, 2] @ r) / (J[:, 2] @ J[:, 2])  # outside range(J_F): the face's jump
        b += 1e-12 * np.linalg.norm(b) * r / np.linalg.norm(r)
        row = _row(J, b, lb, ub, act, np.zeros(n, dtype=bool), calls)
        if row is not None:
            rows.append(row)
    assert len(rows) >= 30 and all(r[-2] == 0.0 and r[-3] is None and not r[-1] for r in rows)
    decision = _decide(rows)
    _assert_as_scalar(decision, rows)


def test_solve_refines_a_face_near_the_rank_threshold_enough():
    """At cond 10^14.25 (SVD route, every singular value kept) each refinement gains about a factor
    ``1 / (cond eps)``: fewer than :data:`SVD_REFINEMENTS` leave residuals far above numpy's least squares."""
    rng = np.random.default_rng(0)
    m, n, C = 4, 3, 40
    J = rng.standard_normal((m, n, C))
    for c in range(C):
        U, _, Vt = np.linalg.svd(J[:, :, c], full_matrices=False)
        J[:, :, c] = (U * np.logspace(0, -14.25, n)) @ Vt
    face = FaceStack(J, np.ones((n, C), dtype=bool), np.sqrt(np.einsum("mnc,mnc->c", J, J)))
    assert face.svd.all() and (face.rank == n).all()
    r = np.einsum("mnc,nc->mc", J, rng.standard_normal((n, C)) * 1e6) + 1e-4 * rng.standard_normal((m, C))
    u = face.solve(r)
    for c in range(C):
        best = np.linalg.lstsq(J[:, :, c], r[:, c], rcond=None)[0]
        assert np.linalg.norm(J[:, :, c] @ u[:, c] - r[:, c]) <= 1.5 * np.linalg.norm(J[:, :, c] @ best - r[:, c]), c


def test_a_wrong_signed_stage2_multiplier_near_the_tolerance(monkeypatch):
    """Zero jump, joint 2 free, joints 0 and 1 held at their lower bounds with ``j_1 = 4 j_2 + 0.3 v``
    (``||p_1|| ~ 4``): joint 1's stage-2 multiplier wrong-signed at ``c tol2`` for ``c`` from 0.1 to 30. Below
    ``c = 1`` the member is certified on the multiplier itself and reports its value along the feasible
    direction, ``||e_1 - p_1||`` times smaller (as documented); above, that value decides, and beyond the
    tolerance the linear program (``j_1`` has a part outside ``range(J_F)``).
    Every member decides as the scalar certificate, whatever the others in the stack."""
    calls = _counted_linear_program(monkeypatch)
    rng = np.random.default_rng(4)
    rows = []
    for c in np.logspace(-1, 1.5, 36):
        j2 = rng.standard_normal(2)
        v = np.array([-j2[1], j2[0]]) / np.linalg.norm(j2)
        J = np.column_stack([rng.standard_normal(2), 4.0 * j2 + 0.3 * v, j2])
        x = np.array([0.0, 0.0, rng.uniform(-0.5, 0.5)])
        nu = -j2 * x[2] / (j2 @ j2)  # -pinv(j_2)^T x_2
        x[0] = -J[:, 0] @ nu + 0.3  # z_0 = -0.3: right-signed at a lower bound
        x[1] = -J[:, 1] @ nu
        s = Scaling.of(J, J @ x, x - 1, x + 1)
        x[1] -= c * 1e-9 * (s.velocity + np.abs(x).max())  # z_1 = c tol2 in normalised units
        lb, ub = x - 1.0, x + 1.0
        lb[:2] = x[:2]
        row = _row(J, J @ x, lb, ub, np.array([-1, -1, 0], dtype=np.int8), np.zeros(3, dtype=bool), calls)
        assert Scaling.of(J, J @ x, lb, ub).velocity == s.velocity
        rows.append(row)
    inner = [r[-2] for r in rows if r[-3] is None and not r[-1] and r[-2] > 0.1]
    assert len(inner) >= 10 and max(inner) < 1.0
    assert sum(r[-1] for r in rows) >= 5  # the linear program beyond the tolerance
    _assert_as_scalar(_decide(rows), rows)
    _assert_as_scalar(_decide(rows[::-1]), rows[::-1])


def test_faces_take_the_gram_route_by_their_own_gram_matrix():
    """Fat faces (k = 4, 5 >= m = 4) and skinny ones of k = 1, 2, 3 in one block (padded to 3 slots), whose
    columns are small beside the whole Jacobian (``scale^2`` near 1e9): the conditioning test then rests on
    ``tr(G^{-1})`` (the AM-GM bound fails), and each face takes the Gram route exactly when its own Gram matrix
    (``J_F J_F^T`` or ``J_F^T J_F``), inverted by numpy, passes it (``tr(G^{-1}) max(tr G, scale^2) <
    GRAM_COND_LIMIT``), whatever the padding."""
    from ftqp.qp.linalg import GRAM_COND_LIMIT

    rng = np.random.default_rng(9)
    m, n = 4, 5
    spectra = {1: [1.0], 2: [1.0, 0.1], 3: [1.0, 1.0, 0.1], 4: [1.0, 1.0, 1.0, 0.1], 5: [1.0, 1.0, 1.0, 0.1]}
    cases = [(k, f) for k in (2, 3, 4, 5) for f in (0.8, 0.9, 0.95, 1.05, 1.1, 1.25)] + [(1, 0.5)]
    C = len(cases)
    J, free, scale = rng.standard_normal((m, n, C)), np.zeros((n, C), dtype=bool), np.empty(C)
    for c, (k, f) in enumerate(cases):
        lam = np.array(spectra[k])
        Q = np.linalg.qr(rng.standard_normal((m, lam.size)))[0]
        R = np.linalg.qr(rng.standard_normal((k, lam.size)))[0]
        cols = rng.choice(n, k, replace=False)
        free[cols, c] = True
        J[:, cols, c] = Q @ np.diag(np.sqrt(lam)) @ R.T
        scale[c] = np.sqrt(f * GRAM_COND_LIMIT / np.sum(1.0 / lam))
    face = FaceStack(J, free, scale)
    for c, (k, f) in enumerate(cases):
        J_F = J[:, free[:, c], c]
        G = J_F @ J_F.T if k >= m else J_F.T @ J_F
        p = G.shape[0]
        tr, det = np.trace(G), np.linalg.det(G)
        bound = tr * (tr / max(p - 1, 1)) ** (p - 1) / det  # AM-GM: an upper bound on cond(G)
        assert p == 1 or tr / (p * bound) * GRAM_COND_LIMIT < scale[c] ** 2  # fails: the trace of the inverse decides
        gram = np.trace(np.linalg.inv(G)) * max(tr, scale[c] ** 2) < GRAM_COND_LIMIT
        assert gram == (f < 1), c
        assert face.svd[c] == (not gram), (c, k, f)
        pinv, rank = _pinv(J_F, m, k, scale[c])
        assert face.rank[c] == rank == min(m, k)
        np.testing.assert_allclose(face.pinv_t[:, free[:, c], c], pinv.T, rtol=0, atol=1e-9 * np.abs(pinv).max())


def test_compensation_norms_bounds_its_memory_by_the_block():
    """``P`` of a block of members (``4e6 // n^2`` of them, n x n each) is the largest array formed: the peak
    allocation is about two blocks' ``P`` (the product and its square), not the whole stack's."""
    import tracemalloc

    rng = np.random.default_rng(8)
    m, n, C = 2, 300, 100
    J = rng.standard_normal((m, n, C))
    face = FaceStack(J, rng.uniform(size=(n, C)) < 0.5, np.sqrt(np.einsum("mnc,mnc->c", J, J)))
    block_bytes = (4_000_000 // (n * n)) * n * n * 8
    tracemalloc.start()
    try:
        face.compensation_norms(J)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2.5 * block_bytes < C * n * n * 8 * 2, peak

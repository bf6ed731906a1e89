"""The batched active-set method (ftqp/qp/batch_activeset.py) against the scalar one, member by member.

Each member of :func:`batch_activeset.solve` should do what :func:`ftqp.qp.activeset.solve` does on it alone
from the same iterate and active set: the same steps, the same active set, the same certified optimum (and
that optimum the brute force's, tests/reference.py). The path of the method is compared too (steps, start,
step length, blocking joint, target), so a mutant that sends one member on a different path is seen even
where the answer is the same. docs/testing.md, "Mutation testing".
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ftqp.qp import activeset, batch_activeset
from ftqp.qp.activeset import DUAL_RTOL, FEAS_RTOL
from ftqp.qp.batch_certificate import FaceStack, Members
from ftqp.qp.scaling import Scaling
from tests.reference import brute_force


def _member(rng, kind: str, m: int, n: int):
    """One normalised problem ``(J, b, lb, ub, norms)`` whose box cuts the closed form ``pinv(J) b``."""
    J = rng.standard_normal((m, n))
    if kind == "rank_deficient":
        J = rng.standard_normal((m, 1)) @ rng.standard_normal((1, n)) + rng.standard_normal((m, 1)) @ \
            rng.standard_normal((1, n))
    if kind == "duplicate":
        J[:, -1] = J[:, 0]
    if kind == "ill":
        U, _, Vt = np.linalg.svd(J, full_matrices=False)
        J = (U * np.logspace(0, -rng.uniform(3, 6), min(m, n))) @ Vt
    b = rng.standard_normal(m) * 10.0 ** rng.uniform(-2, 2)
    u_cf = np.linalg.pinv(J) @ b
    size = np.abs(u_cf).max()
    lb = -size * rng.uniform(0.05, 1.0, n)
    ub = size * rng.uniform(0.05, 1.0, n)
    if kind == "corner":  # zero jump at a vertex-like point: degenerate faces, stage 2 decides
        u = rng.uniform(lb, ub)
        held = rng.choice(n, size=min(n, m + 1), replace=False)
        u[held] = np.where(rng.integers(0, 2, held.size), ub[held], lb[held])
        b = J @ u
    if kind == "one_sided":
        lb[rng.integers(0, n)] = -np.inf
        ub[rng.integers(0, n)] = np.inf
    if kind == "pinned":
        k = rng.integers(0, n)
        lb[k] = ub[k] = 0.5 * (lb[k] + ub[k])
    s = Scaling.of(J, b, lb, ub)
    return (*s.problem(J, b, lb, ub), s.norms)


KINDS = ("random", "rank_deficient", "duplicate", "ill", "corner", "one_sided", "pinned")


def _stack(seed: int, C: int, m: int, n: int, kinds=KINDS):
    rng = np.random.default_rng(seed)
    probs = [_member(rng, kinds[i % len(kinds)], m, n) for i in range(C)]
    J = np.stack([p[0] for p in probs], axis=-1)
    b, lb, ub = (np.stack([p[k] for p in probs], axis=-1) for k in (1, 2, 3))
    scale = np.array([p[4][0] for p in probs])
    b_norm = np.array([p[4][1] for p in probs])
    mem = Members.of(J, b, lb, ub, np.ones((n, C), dtype=bool), scale, b_norm)
    return mem, probs


def _cold_starts(probs):
    """:func:`ftqp.qp.activeset.cold_start` of every member, stacked (n, C)."""
    starts = [activeset.cold_start(J, b, lb, ub) for J, b, lb, ub, _ in probs]
    return np.stack([s[0] for s in starts], axis=-1), np.stack([s[1] for s in starts], axis=-1)


def _scalar(probs, x0, act0, steps):
    return [activeset.solve(J, b, lb, ub, act0[:, i], x0[:, i], norms=norms, steps=steps)
            for i, (J, b, lb, ub, norms) in enumerate(probs)]


# ---------------------------------------------------------------- solve


@pytest.mark.parametrize(("seed", "m", "n"), [(1, 2, 5), (2, 3, 6), (3, 1, 4), (4, 3, 3)])
def test_every_member_takes_the_scalar_methods_path_to_the_brute_force_optimum(seed, m, n):
    mem, probs = _stack(seed, 42, m, n)
    x0, act0 = _cold_starts(probs)
    out = batch_activeset.solve(mem, x0, act0, 60)
    ref = _scalar(probs, x0, act0, 60)
    compared = 0
    for i, (r, (J, b, lb, ub, _)) in enumerate(zip(ref, probs, strict=True)):
        if out.outcome[i] == batch_activeset.UNDECIDED:  # the scalar certificate's linear program decides
            continue
        compared += 1
        assert out.outcome[i] == batch_activeset.CERTIFIED and r is not None, i
        assert out.steps[i] == r.steps, i
        np.testing.assert_array_equal(out.active[:, i], r.active, err_msg=str(i))
        size = 1.0 + np.abs(r.u).max()
        np.testing.assert_allclose(out.u[:, i], r.u, rtol=0, atol=1e-9 * size, err_msg=str(i))
        assert out.violation[i] <= 1.0
        np.testing.assert_allclose(out.violation[i], r.dual_violation, rtol=1e-6, atol=1e-9)
        if n > 5 or i % 2:  # the brute force's 3^n faces: on half the members of the smaller stacks
            continue
        best = brute_force(J, b, lb, ub)
        assert np.linalg.norm(J @ out.u[:, i] - b) <= best.jump + 1e-9 * (1.0 + np.linalg.norm(b)), i
        np.testing.assert_allclose(out.u[:, i], best.u, rtol=0, atol=1e-7 * size, err_msg=str(i))
    assert compared >= 38
    assert out.active.dtype == np.int8 and out.steps.dtype.kind == "i" and out.outcome.dtype.kind == "i"
    assert (out.steps > 0).sum() >= 15  # the method took steps, not only the start's certificate


def test_members_out_of_steps_are_exhausted_with_their_last_iterate():
    mem, probs = _stack(5, 42, 3, 6)
    x0, act0 = _cold_starts(probs)
    for steps in (0, 1, 2):
        out = batch_activeset.solve(mem, x0, act0, steps)
        ref = _scalar(probs, x0, act0, steps)
        exhausted = np.array([r is None for r in ref]) & (out.outcome != batch_activeset.UNDECIDED)
        assert 0 < exhausted.sum() < len(probs)
        np.testing.assert_array_equal(out.outcome == batch_activeset.EXHAUSTED, exhausted)
        np.testing.assert_array_equal(out.steps[exhausted], steps)
        for i in np.flatnonzero(exhausted):  # a feasible iterate that sits on its held bounds
            lb, ub = probs[i][2], probs[i][3]
            x, a = out.u[:, i], out.active[:, i]
            assert np.all((x >= lb) & (x <= ub))
            np.testing.assert_array_equal(x[a < 0], lb[a < 0])
            np.testing.assert_array_equal(x[a > 0], ub[a > 0])
        for i in np.flatnonzero(out.outcome == batch_activeset.CERTIFIED):
            assert ref[i] is not None and ref[i].steps == out.steps[i] <= steps


@pytest.mark.parametrize(("seed", "member"), [(1027, 2), (1360, 29)])
def test_a_release_stopped_at_once_by_its_bound_freezes_the_joint(seed, member):
    """Rank-deficient faces: a joint released for a rounding multiplier and blocked at once by its bound stays
    held until a step moves the point (``frozen``, as in the scalar method). Without the rule (or with joint 0
    left out of it) one member of each stack cycles between two faces until it runs out of steps; with it
    every member is certified at the scalar method's optimum (in fewer steps on member 2 of the first stack:
    the roundings of the two methods differ)."""
    mem, probs = _stack(seed, 30, 3, 5, kinds=("rank_deficient",))
    x0, act0 = _cold_starts(probs)
    out = batch_activeset.solve(mem, x0, act0, 60)
    ref = _scalar(probs, x0, act0, 60)
    assert out.outcome[member] == batch_activeset.CERTIFIED and out.steps[member] < 10
    for i, r in enumerate(ref):
        if out.outcome[i] == batch_activeset.UNDECIDED:
            continue
        assert out.outcome[i] == batch_activeset.CERTIFIED and r is not None, i
        np.testing.assert_array_equal(out.active[:, i], r.active, err_msg=str(i))
        np.testing.assert_allclose(out.u[:, i], r.u, rtol=0, atol=1e-9 * (1.0 + np.abs(r.u).max()), err_msg=str(i))


# ---------------------------------------------------------------- the start


def _hold_violators_reference(J, b, lb, ub, x, act):
    """The start's rule written out with numpy's pinv: hold every free joint the face's optimum puts outside the
    box beyond ``FEAS_RTOL (1 + max|p|)``, until none is."""
    act, rounds = act.copy(), 0
    while True:
        free = act == 0
        c = np.where(act < 0, lb, np.where(act > 0, ub, 0.0))
        p = c.copy()
        p[free] = np.linalg.pinv(J[:, free]) @ (b - J @ c)
        tol = FEAS_RTOL * (1.0 + np.abs(p).max())
        low, high = free & (p < lb - tol), free & (p > ub + tol)
        act[low], act[high] = -1, 1
        x = np.where(act < 0, lb, np.where(act > 0, ub, np.clip(p, lb, ub)))
        if not (low | high).any():
            return x, act, rounds
        rounds += 1


@pytest.mark.parametrize(("seed", "m", "n"), [(21, 2, 6), (22, 3, 7), (23, 1, 5)])
def test_the_start_holds_violators_until_the_face_optimum_is_inside_the_box(seed, m, n):
    mem, probs = _stack(seed, 30, m, n, kinds=("random", "one_sided", "pinned"))
    x0, act0 = _cold_starts(probs)
    x0_copy, act0_copy = x0.copy(), act0.copy()
    x, act, rounds = batch_activeset.hold_violators(mem, x0, act0)
    np.testing.assert_array_equal(x0, x0_copy)  # the caller's start is not written
    np.testing.assert_array_equal(act0, act0_copy)
    assert act.dtype == np.int8
    for i, (J, b, lb, ub, _) in enumerate(probs):
        x_r, act_r, rounds_r = _hold_violators_reference(J, b, lb, ub, x0[:, i], act0[:, i].astype(np.int8))
        np.testing.assert_array_equal(act[:, i], act_r, err_msg=str(i))
        assert rounds[i] == rounds_r, i
        np.testing.assert_allclose(x[:, i], x_r, rtol=0, atol=1e-11 * (1.0 + np.abs(x_r).max()), err_msg=str(i))
    assert (rounds > 0).sum() >= 10 and (rounds > 1).sum() >= 2


def _row_members(J_row, b, lb, ub):
    """Members sharing the 1 x n Jacobian ``J_row``, with their own ``b`` (C,) and bounds (n, C)."""
    n, C = lb.shape
    J = np.repeat(np.asarray(J_row, dtype=float)[None, :, None], C, axis=2)
    b = np.asarray(b, dtype=float)[None, :]
    return Members.of(J, b, lb, ub, np.ones((n, C), dtype=bool), np.full(C, np.linalg.norm(J_row)), np.abs(b[0]))


def test_the_start_holds_a_joint_a_round_until_every_joint_is_held():
    """``J = [1 1 1]``, ``b = 3``: the face optimum ``(1, 1, 1)`` leaves ``ub_1 = 0.5``; then ``(1.25, 1.25)``
    leaves ``ub_2 = 1.2``; then ``1.3`` leaves ``ub_3 = 1.28``: three rounds, one member alone."""
    lb, ub = np.full((3, 1), -10.0), np.array([[0.5], [1.2], [1.28]])
    mem = _row_members([1.0, 1.0, 1.0], [3.0], lb, ub)
    x, act, rounds = batch_activeset.hold_violators(mem, np.zeros((3, 1)), np.zeros((3, 1), dtype=np.int8))
    np.testing.assert_array_equal(act[:, 0], [1, 1, 1])
    np.testing.assert_array_equal(x[:, 0], ub[:, 0])
    assert rounds[0] == 3


def test_the_start_holds_beyond_each_members_own_tolerance():
    """``p = (s, s, s)`` beyond ``ub_1`` by ``f FEAS_RTOL (1 + s)``: held for ``f = 1.01``, not for ``0.99``, with
    ``s`` (the member's largest ``|p|``) 0.1 or 30 in one stack."""
    s = np.array([0.1, 0.1, 30.0, 30.0])
    f = np.array([1.01, 0.99, 1.01, 0.99])
    lb, ub = np.full((3, 4), -100.0), np.full((3, 4), 100.0)
    ub[0] = s - f * FEAS_RTOL * (1.0 + s)
    mem = _row_members([1.0, 1.0, 1.0], 3.0 * s, lb, ub)
    x, act, rounds = batch_activeset.hold_violators(mem, np.zeros((3, 4)), np.zeros((3, 4), dtype=np.int8))
    np.testing.assert_array_equal(act[0], [1, 0, 1, 0])
    np.testing.assert_array_equal(rounds, [1, 0, 1, 0])
    for i in range(4):
        x_r, act_r, rounds_r = _hold_violators_reference(mem.J[:, :, i], mem.b[:, i], lb[:, i], ub[:, i],
                                                         np.zeros(3), np.zeros(3, dtype=np.int8))
        np.testing.assert_array_equal(act[:, i], act_r)
        assert rounds[i] == rounds_r
        np.testing.assert_allclose(x[:, i], x_r, rtol=0, atol=1e-12)


# ---------------------------------------------------------------- one step, against the scalar functions


def _box(lb, ub):
    return SimpleNamespace(lb=lb, ub=ub)


def test_leaves_box_at_the_tolerance_of_each_member():
    """``FEAS_RTOL (1 + max|p|)`` of each member's own ``p``: beyond it by 1 %, outside; within it by 1 %, not."""
    n = 4
    lb, ub = np.full((n, 6), -0.1), np.full((n, 6), 0.1)
    big = np.array([0.5, 0.5, 40.0, 40.0, 3.0, 3.0])  # members' largest |p|, inside the box
    p = np.zeros((n, 6))
    p[0] = big * np.array([1, 1, 1, 1, -1, -1])
    lb[0] = np.where(p[0] > 0, -1.0, -5.0)
    ub[0] = np.where(p[0] > 0, 50.0, 1.0)
    tol = FEAS_RTOL * (1.0 + big)
    over = np.array([1.01, 0.99, 1.01, 0.99, 1.01, 0.99])
    p[1, :4] = ub[1, :4] + over[:4] * tol[:4]  # above ub, members 0-3
    p[2, 4:] = lb[2, 4:] - over[4:] * tol[4:]  # below lb, members 4-5
    got = batch_activeset._leaves_box(p, _box(lb, ub))
    want = [activeset._leaves_box(p[:, i], _box(lb[:, i], ub[:, i])) for i in range(6)]
    np.testing.assert_array_equal(got, [True, False, True, False, True, False])
    np.testing.assert_array_equal(got, want)


def _iterates(seed: int, C: int, n: int):
    """Members with a feasible ``x`` and a ``p`` that leaves the box in some joints (or none), ties included."""
    rng = np.random.default_rng(seed)
    lb = -rng.uniform(0.1, 2.0, (n, C))
    ub = rng.uniform(0.1, 2.0, (n, C))
    x = rng.uniform(lb, ub)
    p = x + rng.standard_normal((n, C)) * rng.uniform(0.2, 4.0, C)
    p[:, :3] = np.clip(p[:, :3], lb[:, :3], ub[:, :3])  # inside: the whole step
    x[0, 3], p[0, 3] = ub[0, 3], ub[0, 3] + 1.0  # blocked at once: fraction 0
    x[:, 4] = lb[:, 4]
    p[:, 4] = lb[:, 4] - 1.0  # every joint blocks at the same fraction 0
    p[0, 5] = ub[0, 5] + 0.5 * FEAS_RTOL  # outside by less than the tolerance: not blocking
    return lb, ub, x, p


def test_step_into_box_as_the_scalar_step_member_by_member():
    n, C = 5, 40
    lb, ub, x, p = _iterates(3, C, n)
    act = np.zeros((n, C), dtype=np.int8)
    x_b, act_b = x.copy(), act.copy()
    fraction, blocked = batch_activeset._step_into_box(x_b, p, _box(lb, ub), act_b)
    for i in range(C):
        x_s, act_s = x[:, i].copy(), act[:, i].copy()
        frac_s, k = activeset._advance(x_s, p[:, i], _box(lb[:, i], ub[:, i]), act_s)
        assert fraction[i] == frac_s, i
        assert blocked[i] == (-1 if k is None else k), i
        np.testing.assert_array_equal(act_b[:, i], act_s, err_msg=str(i))
        np.testing.assert_allclose(x_b[:, i], x_s, rtol=0, atol=1e-15, err_msg=str(i))
    assert (blocked < 0).sum() >= 3 and (fraction == 0).sum() >= 2 and ((fraction > 0) & (fraction < 1)).sum() > 20


def test_target_as_the_scalar_target_member_by_member():
    """The jump's nearest minimiser while the jump can shrink by more than its tolerance, else ``p``."""
    mem, probs = _stack(31, 40, 2, 5, kinds=("random", "rank_deficient", "duplicate"))
    rng = np.random.default_rng(32)
    n, C = 5, 40
    act = np.where(rng.uniform(size=(n, C)) < 0.3, np.where(rng.uniform(size=(n, C)) < 0.5, -1, 1), 0).astype(np.int8)
    act[:, :2] = 0
    free = act == 0
    c = np.where(act < 0, mem.lb, np.where(act > 0, mem.ub, 0.0))
    x = np.where(free, np.clip(rng.standard_normal((n, C)), mem.lb, mem.ub), c)
    face = FaceStack(mem.J, free & ~mem.negligible, mem.scale)
    p = batch_activeset._face_optimum(mem, face, act, free)
    x[:, 5:8] = p[:, 5:8]  # at the face's optimum: the jump cannot shrink
    got = batch_activeset._target(x, p, face, mem)
    nearer = 0
    for i, (J, b, lb, ub, norms) in enumerate(probs):
        pr = activeset._Problem(J, b, lb, ub, 0.0, norms)
        p_s, face_s = pr.face(act[:, i])
        np.testing.assert_allclose(p[:, i], p_s, rtol=0, atol=1e-10 * (1 + np.abs(p_s).max()), err_msg=str(i))
        want = activeset._target(x[:, i], p[:, i], face_s, pr, act[:, i])
        np.testing.assert_allclose(got[:, i], want, rtol=0, atol=1e-10 * (1 + np.abs(want).max()), err_msg=str(i))
        nearer += not np.array_equal(got[:, i], p[:, i])
    assert 10 <= nearer <= C - 5


def test_step_into_box_blocks_beyond_each_members_own_tolerance():
    """``p`` beyond ``ub`` (or below ``lb``) of joint 1 by ``f FEAS_RTOL (1 + max|p|)``: blocked for ``f = 1.01``,
    not for ``0.99`` (a whole step, clipped), with the member's largest ``|p|`` 0.1 or 30 in one stack."""
    big = np.array([0.1, 0.1, 30.0, 30.0, 0.1, 0.1])
    f = np.array([1.01, 0.99, 1.01, 0.99, 1.01, 0.99])
    lb, ub = np.full((3, 6), -0.05), np.full((3, 6), 0.05)
    lb[2], ub[2] = -100.0, 100.0
    p = np.zeros((3, 6))
    p[2] = big
    tol = FEAS_RTOL * (1.0 + big)
    p[0, :4] = ub[0, :4] + f[:4] * tol[:4]
    p[0, 4:] = lb[0, 4:] - f[4:] * tol[4:]
    x = np.zeros((3, 6))
    act = np.zeros((3, 6), dtype=np.int8)
    fraction, blocked = batch_activeset._step_into_box(x, p, _box(lb, ub), act)
    np.testing.assert_array_equal(blocked, [0, -1, 0, -1, 0, -1])
    np.testing.assert_array_equal(act[0], [1, 0, 1, 0, -1, 0])
    np.testing.assert_array_equal(fraction[[1, 3, 5]], 1.0)
    assert np.all(fraction[[0, 2, 4]] < 1.0)
    np.testing.assert_array_equal(x[0, [1, 3, 5]], [ub[0, 1], ub[0, 3], lb[0, 5]])  # the whole step, clipped
    assert np.all((x >= lb) & (x <= ub))


def test_target_tolerance_of_each_member():
    """``J = [1 0]``, ``b = 0.5``, ``x = (0.5 - delta, x_2)``: the nearest minimiser lowers the jump by ``delta``;
    it is the target where ``delta > FEAS_RTOL (||b|| + ||J||_F max|x|)`` of the member's own ``x``."""
    x2 = np.array([4.0, 1.0, 1.0])
    delta = np.array([2e-10, 2e-10, 1.4e-10])  # tolerances 4.5e-10, 1.5e-10, 1.5e-10
    lb, ub = np.full((2, 3), -10.0), np.full((2, 3), 10.0)
    mem = _row_members([1.0, 0.0], [0.5] * 3, lb, ub)
    x = np.array([0.5 - delta, x2])
    p = np.full((2, 3), 7.0)
    face = FaceStack(mem.J, np.ones((2, 3), dtype=bool), mem.scale)
    got = batch_activeset._target(x, p, face, mem)
    np.testing.assert_array_equal(got[:, 1], [0.5, 1.0])  # the nearest minimiser
    np.testing.assert_array_equal(got[:, [0, 2]], p[:, [0, 2]])
    for i in range(3):
        pr = activeset._Problem(mem.J[:, :, i], mem.b[:, i], lb[:, i], ub[:, i], 0.0, (1.0, 0.5))
        _, face_s = pr.face(np.zeros(2, dtype=np.int8))
        np.testing.assert_array_equal(got[:, i], activeset._target(x[:, i], p[:, i], face_s, pr, np.zeros(2)))


# ---------------------------------------------------------------- the SVD route's last check


def test_unsettled_members_are_those_one_more_refinement_would_improve():
    """On the SVD route, ``x`` off the face's optimum along the row space of ``J_F`` by more than stage 1's
    tolerance ``DUAL_RTOL ||b|| + noise ||J||_F max|x|`` is unsettled; at the optimum, off it by less, or on a
    Gram route, it is not. Members 4-7 have ``sigma_2 = 1e-5``: ``max|x|`` is large and the second term of the
    tolerance is the larger one."""
    rng = np.random.default_rng(41)
    m, n, C = 3, 5, 12
    J = rng.standard_normal((m, n, C))
    b = 10.0 * rng.standard_normal((m, C))
    for c in range(8):  # rank 2 of 3 rows: the SVD route
        U, _, Vt = np.linalg.svd(J[:, :, c], full_matrices=False)
        J[:, :, c] = (U * [1.0, 1.0 if c < 4 else 1e-5, 0.0]) @ Vt
        if c >= 4:  # along sigma_2's direction too: a large x; ||J||_F = 4, not 1
            b[:, c] = U @ [10.0, 10.0, 5.0]
            J[:, :, c] *= 4.0 / np.linalg.norm(J[:, :, c])
    lb, ub = np.full((n, C), -np.inf), np.full((n, C), np.inf)
    mem = Members.of(J, b, lb, ub, np.ones((n, C), dtype=bool), np.sqrt(np.einsum("mnc,mnc->c", J, J)),
                     np.sqrt(np.einsum("mc,mc->c", b, b)))
    face = FaceStack(J, np.ones((n, C), dtype=bool), mem.scale)
    np.testing.assert_array_equal(face.svd, np.arange(C) < 8)
    x = np.stack([np.linalg.pinv(J[:, :, i], rcond=1e-12) @ b[:, i] for i in range(C)], axis=-1)
    tol1 = DUAL_RTOL * mem.b_norm + mem.noise * mem.scale * np.abs(x).max(axis=0)
    assert np.all((mem.noise * mem.scale * np.abs(x).max(axis=0) > DUAL_RTOL * mem.b_norm)[4:8])
    row = np.stack([Vt_row for Vt_row in np.linalg.svd(J.transpose(2, 0, 1))[2][:, 0, :]], axis=-1)  # sigma_1's
    g = np.sqrt(np.einsum("mc,mc->c", *2 * [np.einsum("mnc,nc->mc", J, row)]))  # ||J_F row||
    w_opt = np.sqrt(np.einsum("mc,mc->c", *2 * [np.einsum("mnc,nc->mc", J, x) - b]))
    # Off the optimum along the row space so that the jump is f tol1 above the optimum's.
    f = np.array([0.0, 1e3, 0.8, 1.2] * 3)
    y = x + np.sqrt((w_opt + f * tol1) ** 2 - w_opt**2) / g * row
    got = batch_activeset._unsettled(mem, face, y)
    np.testing.assert_array_equal(got, (np.arange(C) < 8) & (f > 1.0))


def test_face_optimum_holds_its_joints_and_solves_the_free_ones():
    mem, probs = _stack(51, 20, 3, 6, kinds=("random", "pinned"))
    rng = np.random.default_rng(52)
    act = rng.integers(-1, 2, (6, 20)).astype(np.int8)
    free = act == 0
    face = FaceStack(mem.J, free & ~mem.negligible, mem.scale)
    p = batch_activeset._face_optimum(mem, face, act, free)
    for i, (J, b, lb, ub, _) in enumerate(probs):
        a = act[:, i]
        np.testing.assert_array_equal(p[a < 0, i], lb[a < 0])
        np.testing.assert_array_equal(p[a > 0, i], ub[a > 0])
        if a.all():
            continue
        c = np.where(a < 0, lb, np.where(a > 0, ub, 0.0))
        want = np.linalg.pinv(J[:, a == 0]) @ (b - J @ c)
        np.testing.assert_allclose(p[a == 0, i], want, rtol=0, atol=1e-10 * (1 + np.abs(want).max()))

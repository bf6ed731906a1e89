"""ftqp.solve_batch (ftqp/qp/batch_solve.py): every field of every member against ftqp.solve on it alone.

The paths of the call are each taken on purpose: single faults (only the healthy columns go into the
active-set method), mixed numbers of faults, limits given as one ``Limits``, as a list of ``Limits`` of the
right size, as a list with ``None`` and other sizes, and as a ``BatchLimits`` (with an infeasible member and the
fallback); the batch alone (``fallback=False``) and its bounds rule (``_active_within`` against
:meth:`ftqp.QPProblem.active` written out); a closed form exactly on its bounds (the fast path); one-row tasks and
one-joint arms; the result's dtypes and the ``max_steps`` message. docs/testing.md, "Mutation testing".
"""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import MemberStatus
from ftqp.errors import InfeasibleBoundsError, InputError, LimitsError, ShapeError
from ftqp.qp import batch_solve


def _stack(seed: int, B: int, m: int, n: int, faults):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((B, m, n))
    qd = rng.uniform(-1.0, 1.0, (B, n))
    mask = np.zeros((B, n), dtype=bool)
    for i in range(B):
        mask[i, rng.choice(n, size=faults[i % len(faults)], replace=False)] = True
    return rng, J, qd, mask


def _limits_cutting_the_closed_form(rng, J, qd, mask, share=0.8):
    """Per-member ``dqd_max`` below the closed form's largest correction on ``share`` of the members."""
    u = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    factor = np.where(rng.random(len(u)) < share, rng.uniform(0.3, 0.9, len(u)), 1.5)
    return [ftqp.Limits(dqd_max=np.full(J.shape[2], f * max(v, 1e-3))) for f, v in zip(factor, u, strict=True)]


def _codes(active):
    return np.array([-1 if a == "lower" else 1 if a == "upper" else 0 for a in active])


def _assert_as_solve(res, J, qd, mask, limits):
    for i in range(len(res)):
        lim = limits[i] if isinstance(limits, list) else limits
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), lim)
        assert res.status[i] is MemberStatus.OPTIMAL, i
        size = 1e-9 * (1.0 + np.abs(one.u).max())
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=size, err_msg=str(i))
        np.testing.assert_array_equal(res.u[i][mask[i]], 0.0)
        np.testing.assert_array_equal(res.active[i], _codes(one.active), err_msg=str(i))
        np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=size * (1 + np.abs(J[i]).sum()))
        np.testing.assert_allclose(res.jump_norm[i], np.linalg.norm(res.jump[i]), rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(res.lost_contribution[i], J[i][:, mask[i]] @ qd[i][mask[i]], rtol=1e-12,
                                   atol=1e-15)
        np.testing.assert_allclose(res.qd_after[i], np.where(mask[i], 0.0, qd[i] + res.u[i]), rtol=0, atol=1e-15)


@pytest.mark.parametrize(("faults", "label"), [((1,), "single faults"), ((1, 2, 3), "mixed")])
def test_every_field_of_every_member_as_solve(faults, label):
    rng, J, qd, mask = _stack(3, 40, 3, 6, faults)
    limits = _limits_cutting_the_closed_form(rng, J, qd, mask)
    res = ftqp.solve_batch(J, qd, mask, limits)
    _assert_as_solve(res, J, qd, mask, limits)
    assert 20 <= (~res.fast_path).sum() <= 38, label
    assert (res.iterations[~res.fast_path] > 0).sum() >= 10 and (res.iterations[res.fast_path] == 0).all()
    assert not res.fell_back.any()
    assert (np.abs(res.active).sum(axis=1)[~res.fast_path] > 0).all()


def test_limits_lists_with_none_and_other_sizes_and_one_shared_limits():
    rng, J, qd, mask = _stack(4, 24, 2, 5, (1, 2))
    per_member = _limits_cutting_the_closed_form(rng, J, qd, mask)
    lists = [
        [None if i % 3 == 0 else lim for i, lim in enumerate(per_member)],
        # Scalar limits, of no size until Limits.for_joints sizes them.
        [ftqp.Limits(dqd_max=float(lim.dqd_max[0])) for lim in per_member],
    ]
    for limits in lists:
        res = ftqp.solve_batch(J, qd, mask, limits)
        _assert_as_solve(res, J, qd, mask, [lim.for_joints(5) if lim is not None else None for lim in limits])
        assert (~res.fast_path).sum() >= 10
    shared = ftqp.Limits(dqd_max=np.full(5, 0.3), qd_min=np.full(5, -1.1), qd_max=np.full(5, 1.1))
    res = ftqp.solve_batch(J, qd, mask, shared)
    _assert_as_solve(res, J, qd, mask, shared)
    assert 5 <= (~res.fast_path).sum() <= 23


def test_the_batch_alone_keeps_its_last_feasible_iterate():
    """``fallback=False``, no step allowed: members the start does not certify stay ``UNCERTIFIED`` with a feasible
    iterate whose jump, norm and velocities are its own; the others are as ``ftqp.solve``."""
    rng, J, qd, mask = _stack(5, 40, 2, 6, (1, 2))
    limits = _limits_cutting_the_closed_form(rng, J, qd, mask, share=1.0)
    res = ftqp.solve_batch(J, qd, mask, limits, max_steps=0, fallback=False)
    open_ = res.status == MemberStatus.UNCERTIFIED
    assert 3 <= open_.sum() <= 37 and not res.fell_back.any()
    for i in np.flatnonzero(open_):
        lb, ub = -limits[i].dqd_max, limits[i].dqd_max
        assert np.all((res.u[i] >= lb - 1e-12) & (res.u[i] <= ub + 1e-12)), i
        np.testing.assert_allclose(res.jump[i], J[i] @ res.u[i] - res.lost_contribution[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.jump_norm[i], np.linalg.norm(res.jump[i]), rtol=1e-12)
        np.testing.assert_allclose(res.qd_after[i], np.where(mask[i], 0.0, qd[i] + res.u[i]), rtol=0, atol=1e-15)
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), limits[i])
        assert res.jump_norm[i] >= one.jump_norm - 1e-12
    done = ~open_
    sub = np.flatnonzero(done)
    _assert_as_solve(_take(res, sub), J[sub], qd[sub], mask[sub], [limits[i] for i in sub])
    full = ftqp.solve_batch(J, qd, mask, limits, max_steps=0)  # with the fallback: ftqp.solve answers them
    np.testing.assert_array_equal(full.fell_back, open_)
    _assert_as_solve(full, J, qd, mask, limits)


def _take(res, idx):
    return batch_solve.BatchQPResult(**{k: (getattr(res, k)[idx] if isinstance(getattr(res, k), np.ndarray)
                                            else getattr(res, k)) for k in res.__dataclass_fields__})


def test_active_within_is_qpproblem_active_written_out():
    """-1 / +1 where ``u`` is within ``1e-9 (1 + min(|bound|, 1e300))`` of a bound, 0 elsewhere and on locked
    joints (``QPProblem.active``: a joint within both of a point interval's bounds counts 0)."""
    lb = np.array([[-1.0, -1.0, -np.inf, -1e305, -20.0, 0.5, -1.0, -1.0]])  # joint 5: its own bound's tolerance
    ub = np.array([[1.0, 1.0, np.inf, 1e305, 2.0, 0.5, 1.0, 1.0]])
    healthy = np.array([[True] * 7 + [False]])
    tol = 1e-9 * (1.0 + np.minimum(np.abs(np.concatenate([lb, ub])), 1e300))
    cases = [
        (-1.0 + 0.9 * tol[0, 0], 1.0 - 0.9 * tol[1, 1], 0.0, -1e305 + 0.9e-9 * 1e300, 2.0 - 1.1 * tol[1, 4], 0.5,
         1.0, 1.0),
        (-1.0 + 1.1 * tol[0, 0], 1.0 - 1.1 * tol[1, 1], 1e300, 1e305 - 0.9e-9 * 1e300, -20.0 + 0.9 * tol[0, 4], 0.5,
         -1.0, -1.0),
    ]
    u = np.array(cases, dtype=float)
    got = batch_solve._active_within(u, np.repeat(lb, 2, 0), np.repeat(ub, 2, 0), np.repeat(healthy, 2, 0))
    want = np.zeros_like(got)
    for r in range(2):
        for k in range(7):
            t_lo = 1e-9 * (1.0 + min(abs(lb[0, k]), 1e300))
            t_hi = 1e-9 * (1.0 + min(abs(ub[0, k]), 1e300))
            want[r, k] = int(u[r, k] >= ub[0, k] - t_hi) - int(u[r, k] <= lb[0, k] + t_lo)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got, [[-1, 1, 0, -1, 0, 0, 1, 0], [0, 0, 0, 1, -1, 0, -1, 0]])
    u[1, 4] = -20.0 + 0.5 * tol[0, 4]  # within lb's own tolerance, beyond one taken from ub (2): at the bound
    assert batch_solve._active_within(u, np.repeat(lb, 2, 0), np.repeat(ub, 2, 0), np.repeat(healthy, 2, 0))[1, 4] == -1
    assert got.dtype == np.int8


def test_bounds_in_blocks_of_members(monkeypatch):
    """The bounds are computed a block of members at a time: with blocks of 3, ten members (the last block
    short), shared and per-member limits, every member as ``ftqp.solve``."""
    monkeypatch.setattr(batch_solve, "BLOCK", 3)
    rng, J, qd, mask = _stack(6, 10, 2, 5, (1, 2))
    per_member = _limits_cutting_the_closed_form(rng, J, qd, mask)
    shared = ftqp.Limits(dqd_max=np.full(5, 0.3), qd_min=np.full(5, -1.1), qd_max=np.full(5, 1.1))
    for limits in (per_member, shared):
        res = ftqp.solve_batch(J, qd, mask, limits)
        _assert_as_solve(res, J, qd, mask, limits)
        assert (~res.fast_path).sum() >= 3


def test_batch_limits_of_the_wrong_size_are_named():
    _, J, qd, mask = _stack(7, 4, 2, 5, (1,))
    with pytest.raises(LimitsError, match="limits are for 6 joints but J has 5"):
        ftqp.solve_batch(J, qd, mask, ftqp.BatchLimits(dqd_max=np.full((4, 6), 0.3)))
    with pytest.raises(ShapeError, match="limits holds 3 members for 4"):
        ftqp.solve_batch(J, qd, mask, ftqp.BatchLimits(dqd_max=np.full((3, 5), 0.3)))


def test_a_member_limits_of_the_wrong_size_is_named_by_its_index():
    """One per-member ``Limits`` for 6 joints in a stack of 5-joint arms: the error names that member, in one line,
    before any work; the same list with the member sized right solves."""
    rng = np.random.default_rng(3)
    J, qd = rng.standard_normal((3, 3, 5)), rng.standard_normal((3, 5))
    mask = np.zeros((3, 5), dtype=bool)
    mask[:, 1] = True
    limits = [ftqp.Limits(qd_max=np.full(5, 2.0)), None, ftqp.Limits(qd_max=np.full(6, 2.0))]
    with pytest.raises(LimitsError) as err:
        ftqp.solve_batch(J, qd, mask, limits)
    assert str(err.value).startswith("limits[2]: ") and "6 joints" in str(err.value) and "\n" not in str(err.value)
    limits[2] = ftqp.Limits(qd_max=np.full(5, 2.0))
    assert ftqp.solve_batch(J, qd, mask, limits).certified.all()


def test_batch_limits_every_member_as_solve_with_an_infeasible_one_and_the_fallback():
    """A ``BatchLimits`` of (B, n) arrays: each member as ``ftqp.solve`` with ``limits[i]`` (its row as a ``Limits``),
    also when handed to ``ftqp.solve`` (no step allowed); member 2's acceleration and velocity-change limits exclude
    each other on joint 4 (1-based): it alone is ``INFEASIBLE``, with ``ftqp.solve``'s error naming the joint."""
    rng, J, qd, mask = _stack(8, 12, 2, 5, (1, 2))
    mask[2] = [True, False, False, False, False]
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1, keepdims=True)
    qd_prev = qd.copy()
    qd_prev[2, 3] += 1.0
    limits = ftqp.BatchLimits(dqd_max=rng.uniform(0.3, 0.9, (12, 5)) * u_cf, qd_prev=qd_prev, qdd_max=400.0, dt=1e-3)
    assert limits.members == 12
    ok = [i for i in range(12) if i != 2]
    with pytest.raises(InfeasibleBoundsError) as info:
        ftqp.solve(J[2], qd[2], [0], limits[2])
    for steps in (None, 0):
        res = ftqp.solve_batch(J, qd, mask, limits, max_steps=steps)
        assert list(res.infeasible) == [2] and res.infeasible[2].joints == [3]
        assert str(res.infeasible[2]) == str(info.value) and "joint 4" in str(info.value)
        assert "\n" not in str(info.value)
        assert res.status[2] is MemberStatus.INFEASIBLE and np.isnan(res.u[2]).all() and (res.active[2] == 0).all()
        _assert_as_solve(_take(res, ok), J[ok], qd[ok], mask[ok], [limits[i] for i in ok])
        assert (~res.fast_path[ok]).sum() >= 6
        if steps == 0:
            assert res.fell_back[ok].sum() >= 3 and not res.fell_back[2]
    # One row of (n,) options for every member (members None): the same bounds for all, as one shared Limits.
    shared = ftqp.BatchLimits(dqd_max=np.full(5, 0.3), qd_max=np.full(5, 1.1))
    assert shared.members is None
    res = ftqp.solve_batch(J, qd, mask, shared, max_steps=0)
    _assert_as_solve(res, J, qd, mask, ftqp.Limits(dqd_max=np.full(5, 0.3), qd_max=np.full(5, 1.1)))
    assert res.fell_back.sum() >= 3


def test_a_closed_form_on_its_bounds_is_answered_on_the_fast_path():
    """Bounds through the closed form itself (``dqd_max = |u|``, exactly): it lies within them, so it is the answer
    (fast path, no step), every healthy joint on the bound of its sign (``QPProblem.active``'s rule); on half the
    members only joint 1 (0-based) touches its bound, the others keep room."""
    _, J, qd, mask = _stack(9, 16, 2, 5, (1, 2))
    free = ftqp.solve_batch(J, qd, mask)
    u0 = free.u
    assert (np.abs(u0[~mask]) > 1e-3).all()
    room = np.where(np.arange(16)[:, None] % 2 == 1, 2.0, 1.0) * np.ones((1, 5))
    room[:, 1] = 1.0
    limits = [ftqp.Limits(dqd_max=np.where(mask[i], 1.0, np.abs(u0[i]) * room[i])) for i in range(16)]
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.fast_path.all() and (res.iterations == 0).all() and res.certified.all() and not res.fell_back.any()
    np.testing.assert_array_equal(res.u, u0)
    want = np.where(mask | (room > 1.0), 0, np.sign(u0)).astype(np.int8)
    np.testing.assert_array_equal(res.active, want)
    for i in range(16):
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), limits[i])
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=1e-9 * np.abs(one.u).max())


def test_the_result_arrays_have_their_documented_dtypes():
    """``active`` int8, ``iterations`` integers, ``fast_path`` and ``fell_back`` booleans, ``status`` MemberStatus
    objects: without limits, with limits, the batch alone and with the fallback."""
    rng, J, qd, mask = _stack(10, 20, 2, 5, (1, 2))
    limits = _limits_cutting_the_closed_form(rng, J, qd, mask)
    runs = [ftqp.solve_batch(J, qd, mask), ftqp.solve_batch(J, qd, mask, limits),
            ftqp.solve_batch(J, qd, mask, limits, max_steps=0), ftqp.solve_batch(J, qd, mask, limits, max_steps=0,
                                                                               fallback=False)]
    assert runs[2].fell_back.any() and (runs[3].status == MemberStatus.UNCERTIFIED).any()
    for res in runs:
        assert res.active.dtype == np.int8 and res.active.shape == (20, 5)
        assert res.iterations.dtype.kind == "i" and res.fast_path.dtype == bool and res.fell_back.dtype == bool
        assert all(type(s) is MemberStatus for s in res.status) and res.certified.dtype == bool


def test_one_row_tasks_and_one_joint_arms():
    """``m = 1`` (a one-row task) and ``n = 1`` (one joint, healthy) are valid stacks: each member as ``ftqp.solve``;
    a Jacobian with no column is refused by shape first."""
    rng, J, qd, mask = _stack(11, 12, 1, 4, (1, 2))
    limits = _limits_cutting_the_closed_form(rng, J, qd, mask)
    res = ftqp.solve_batch(J, qd, mask, limits)
    _assert_as_solve(res, J, qd, mask, limits)
    assert (~res.fast_path).sum() >= 4
    J1 = rng.standard_normal((6, 2, 1))
    qd1, mask1 = rng.uniform(-1.0, 1.0, (6, 1)), np.zeros((6, 1), dtype=bool)
    lim1 = ftqp.Limits(dqd_max=0.5)
    _assert_as_solve(ftqp.solve_batch(J1, qd1, mask1, lim1), J1, qd1, mask1, lim1)
    with pytest.raises(ShapeError, match=r"^J must have at least one row and one column, got shape \(4, 3, 0\)$"):
        ftqp.solve_batch(np.zeros((4, 3, 0)), np.zeros((4, 0)), np.zeros((4, 0), dtype=bool))


def test_max_steps_is_named_in_its_error():
    _, J, qd, mask = _stack(12, 3, 2, 4, (1,))
    for steps, shown in ((-1, "-1"), (2.5, "2.5"), (True, "True")):
        with pytest.raises(InputError, match=rf"^max_steps must be a whole number of at least 0, got {shown}$"):
            ftqp.solve_batch(J, qd, mask, max_steps=steps)


@pytest.mark.parametrize("faults", [(1,), (1, 2)])
def test_a_stack_where_one_member_alone_needs_the_active_set(faults):
    """One member of four outside its box (the others' closed forms inside): it goes through the active-set method
    alone (with only its healthy columns for a single fault) and is answered as ``ftqp.solve``; so is a stack of
    one."""
    _, J, qd, mask = _stack(13, 4, 2, 5, faults)
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    limits = [ftqp.Limits(dqd_max=np.full(5, (0.5 if i == 1 else 2.0) * u_cf[i])) for i in range(4)]
    res = ftqp.solve_batch(J, qd, mask, limits)
    np.testing.assert_array_equal(res.fast_path, [True, False, True, True])
    assert res.iterations[1] > 0 and not res.fell_back.any()
    _assert_as_solve(res, J, qd, mask, limits)
    one = ftqp.solve_batch(J[1:2], qd[1:2], mask[1:2], limits[1:2])
    assert not one.fast_path[0] and not one.fell_back[0]
    _assert_as_solve(one, J[1:2], qd[1:2], mask[1:2], limits[1:2])


def test_a_jacobian_without_rows_or_columns_is_refused_before_any_work(monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("work started before the inputs were checked")

    monkeypatch.setattr(batch_solve.batch_closed_form, "closed_form", no_work)
    for m, n in ((0, 3), (3, 0), (0, 0)):
        shown = rf"\(4, {m}, {n}\)"
        with pytest.raises(ShapeError, match=rf"^J must have at least one row and one column, got shape {shown}$"):
            ftqp.solve_batch(np.zeros((4, m, n)), np.zeros((4, n)), np.zeros((4, n), dtype=bool))


@pytest.mark.parametrize("faults", [(1,), (1, 2)])
def test_the_active_set_starts_from_the_closed_form_in_its_own_units(faults, monkeypatch):
    """The active-set method gets each member's closed form in the normalised units of its bounds: ``u_cf / lb`` is
    the same ratio before and after the normalisation (velocities scaled by ``2^20``, so the scale is not 1), on the
    healthy columns that go in (all of them, or only the healthy ones for single faults)."""
    seen = []
    real = batch_solve._active_set

    def recording(mem, u_cf, steps):
        seen.append((mem.lb.copy(), u_cf.copy(), mem.healthy.copy()))
        return real(mem, u_cf, steps)

    monkeypatch.setattr(batch_solve, "_active_set", recording)
    rng, J, qd, mask = _stack(14, 12, 2, 5, faults)
    a = 2.0 ** 20
    u = ftqp.closed_form_batch(J, qd * a, mask).u
    limits = [ftqp.Limits(dqd_max=rng.uniform(0.3, 0.9, 5) * np.abs(u[i]).max()) for i in range(12)]
    res = ftqp.solve_batch(J, qd * a, mask, limits)
    rest = np.flatnonzero(~res.fast_path)
    assert len(seen) == 1 and rest.size >= 6
    lb_n, u_n, healthy = seen[0]
    for c, i in enumerate(rest):
        cols = np.flatnonzero(~mask[i])
        lb = -limits[i].dqd_max[cols]
        if len(faults) == 1:  # only the healthy columns went in
            assert healthy[:, c].all() and lb_n.shape[0] == cols.size
            got, got_lb = u_n[:, c], lb_n[:, c]
        else:
            got, got_lb = u_n[cols, c], lb_n[cols, c]
        np.testing.assert_allclose(got / got_lb, u[i, cols] / lb, rtol=1e-12)
        assert np.abs(got_lb).max() < 1e3  # normalised: the bounds are near 1, not 2^20
    _assert_as_solve(res, J, qd * a, mask, limits)


def test_active_within_counts_a_joint_exactly_at_its_tolerance():
    """``QPProblem.active``'s rule is inclusive: ``u`` exactly ``ub - tol`` (or ``lb + tol``), computed as the rule
    computes it, sits on the bound; one step of rounding further in, it does not."""
    lb = np.array([[-1.0, -3.5, -1e305, -0.25]])
    ub = np.array([[2.0, 0.75, 1e305, 4.0]])
    tol_hi = 1e-9 * (1.0 + np.minimum(np.abs(ub), 1e300))
    tol_lo = 1e-9 * (1.0 + np.minimum(np.abs(lb), 1e300))
    at_ub, at_lb = ub - tol_hi, lb + tol_lo
    u = np.concatenate([at_ub, at_lb, np.nextafter(at_ub, -np.inf), np.nextafter(at_lb, np.inf)])
    healthy = np.ones((4, 4), dtype=bool)
    got = batch_solve._active_within(u, np.repeat(lb, 4, 0), np.repeat(ub, 4, 0), healthy)
    np.testing.assert_array_equal(got, [[1] * 4, [-1] * 4, [0] * 4, [0] * 4])


def test_the_bounds_of_a_stack_longer_than_two_blocks():
    """``_bounds`` over ``2 BLOCK + 5`` members (blocks of ``BLOCK``, the last one short): every member's
    ``max(qd_min - qd, -dqd_max) <= u <= min(qd_max - qd, dqd_max)``, 0 on locked joints, per-member, shared and
    none (the whole line)."""
    B, n = 2 * batch_solve.BLOCK + 5, 4
    rng = np.random.default_rng(15)
    qd = rng.uniform(-1.0, 1.0, (B, n))
    mask = rng.random((B, n)) < 0.25
    qd_min, qd_max = -rng.uniform(1.0, 2.0, (B, n)), rng.uniform(1.0, 2.0, (B, n))
    dqd = rng.uniform(0.1, 3.0, (B, n))
    per_member = ftqp.BatchLimits(qd_min=qd_min, qd_max=qd_max, dqd_max=dqd)
    shared = ftqp.Limits(qd_min=qd_min[0], qd_max=qd_max[0], dqd_max=dqd[0])
    for limits, lo, hi, dq in ((per_member, qd_min, qd_max, dqd), (shared, qd_min[0], qd_max[0], dqd[0])):
        lim, data = batch_solve._limits_list(limits, B, n)
        lb, ub, infeasible, conflicts = batch_solve._bounds(lim, data, qd, mask)
        assert not infeasible and not conflicts
        np.testing.assert_array_equal(lb, np.where(mask, 0.0, np.maximum(lo - qd, -dq)))
        np.testing.assert_array_equal(ub, np.where(mask, 0.0, np.minimum(hi - qd, dq)))
    lb, ub, _, _ = batch_solve._bounds(None, None, qd, mask)  # no limits: the whole line, 0 on locked joints
    np.testing.assert_array_equal(lb, np.where(mask, 0.0, -np.inf))
    np.testing.assert_array_equal(ub, np.where(mask, 0.0, np.inf))

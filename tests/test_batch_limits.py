"""ftqp.BatchLimits and the gathering of per-member limits in ftqp.solve_batch: arrays and objects give the same
bounds and answers bit for bit; bad limits get typed errors naming the members and joints."""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import BatchLimits, Limits, MemberStatus, models
from ftqp.batch_limits import stack_bound_data
from ftqp.errors import InfeasibleBoundsError, LimitsError, ShapeError

from .test_qp_batch import assert_agrees_with_solve, panda_stack

N = 7


def bits(a: np.ndarray) -> np.ndarray:
    """The bytes of a float array: equal only when bit for bit equal (NaN included, -0.0 apart from 0.0)."""
    return np.ascontiguousarray(a).view(np.uint64)


def random_options(rng, B: int, n: int = N) -> dict:
    """Every kind of limit on, each option a scalar, an (n,) vector or a (B, n) array at random."""
    def shaped(lo, hi):
        kind = rng.integers(3)
        return float(rng.uniform(lo, hi)) if kind == 0 else rng.uniform(lo, hi, n if kind == 1 else (B, n))

    q = rng.uniform(-1.0, 1.0, (B, n))
    return {"qd_max": shaped(0.5, 2.0), "qd_min": shaped(-2.0, -0.4), "dqd_max": shaped(0.05, 1.0), "q": q,
            "q_min": shaped(-1.3, -1.05), "q_max": shaped(1.05, 1.3), "dt": 0.01,
            "qd_prev": rng.uniform(-0.6, 0.6, (B, n)), "qdd_max": shaped(5.0, 50.0)}


def test_bound_data_is_each_members_limits_bit_for_bit():
    rng = np.random.default_rng(0)
    for trial in range(20):
        B = int(rng.integers(1, 40))
        opts = random_options(rng, B)
        if trial % 3 == 0:  # some kinds off
            opts = {k: v for k, v in opts.items() if k not in ("q", "q_min", "q_max")}
        if trial % 4 == 1:
            opts["braking"] = False
        lim = BatchLimits(**opts)
        assert lim.members == B and lim.n == N and lim.bound_data.shape == (B, 3, N)
        for i in range(B):
            row = {k: v[i] if isinstance(v, np.ndarray) and v.ndim == 2 else v for k, v in opts.items()}
            one = Limits(**row, n=N)
            assert (bits(lim.bound_data[i]) == bits(one.bound_data)).all(), (trial, i)
            assert repr(lim.member(i)) == repr(one)
        np.testing.assert_array_equal(bits(stack_bound_data([lim.member(i) for i in range(B)], N)),
                                      bits(lim.bound_data))


def test_shared_options_fit_any_stack():
    lim = BatchLimits(qd_max=np.linspace(1.0, 2.0, N), dqd_max=0.3)
    assert lim.members is None and lim.bound_data.shape == (1, 3, N)
    assert lim.member(5) is lim.member(0)
    with pytest.raises(LimitsError, match="needs n"):
        BatchLimits(dqd_max=0.3)
    assert BatchLimits(dqd_max=0.3, n=4).bound_data.shape == (1, 3, 4)
    for n in (0, 7.0, True, "7"):
        with pytest.raises(LimitsError, match="n must be a positive number"):
            BatchLimits(dqd_max=np.ones((3, N)), n=n)
    with pytest.raises(LimitsError, match="n=6"):
        BatchLimits(dqd_max=np.ones((3, N)), n=6)


@pytest.mark.parametrize("rows", ["xyz", "full"])
def test_arrays_and_objects_give_the_same_answers_bit_for_bit(rows, monkeypatch):
    """Random Panda stacks with every kind of limit, active on many members, conflicts settled by priority:
    solve_batch on a BatchLimits, on its members as Limits objects (one gather of their bytes), and on the same
    objects checked member by member (the route of lists with entries of any size), all bit for bit."""
    from ftqp.qp import batch_solve

    rng = np.random.default_rng(3 if rows == "xyz" else 4)
    B = 200
    J, qd, mask, _ = panda_stack(rng, B, rows)
    opts = random_options(rng, B)
    opts["qd_prev"] = qd + rng.uniform(-0.05, 0.05, (B, N))  # the acceleration limit reachable from qd
    # On every fifth member a velocity limit that dqd_max cannot reach from qd: settled by priority.
    opts["qd_max"] = np.where(np.arange(B)[:, None] % 5 == 0, np.abs(qd) / 4, np.broadcast_to(opts["qd_max"], (B, N)))
    opts["qd_min"] = np.minimum(opts["qd_min"], -opts["qd_max"])
    arrays = BatchLimits(**opts)
    objects = [arrays.member(i) for i in range(B)]
    answers = [ftqp.solve_batch(J, qd, mask, arrays), ftqp.solve_batch(J, qd, mask, objects)]
    whole = batch_solve.stack_bound_data
    routes = []

    def one_by_one(limits, n):  # the first gather declines, as for an entry of any size
        routes.append(len(routes))
        return None if len(routes) == 1 else whole(limits, n)

    monkeypatch.setattr(batch_solve, "stack_bound_data", one_by_one)
    answers.append(ftqp.solve_batch(J, qd, mask, objects))
    assert routes == [0, 1]
    a = answers[0]
    assert (~a.fast_path).mean() > 0.2 and a.conflicts and a.certified.all()
    for other in answers[1:]:
        for name in ("u", "qd_after", "jump", "jump_norm", "lost_contribution"):
            np.testing.assert_array_equal(bits(getattr(a, name)), bits(getattr(other, name)), err_msg=name)
        for name in ("active", "fast_path", "fell_back", "iterations", "status"):
            np.testing.assert_array_equal(getattr(a, name), getattr(other, name), err_msg=name)
        assert a.conflicts == other.conflicts and a.infeasible.keys() == other.infeasible.keys()
    assert_agrees_with_solve(a, J, qd, mask, objects, members=range(0, B, 10))


def test_an_infeasible_member_is_named_and_does_not_poison_the_rest():
    rng = np.random.default_rng(7)
    B = 12
    J, qd, mask, _ = panda_stack(rng, B, "full")
    qd_prev = qd.copy()
    qd_prev[3, 4] += 1.0  # member 3: the acceleration limit and dqd_max exclude each other on joint 5 (1-based)
    mask[3] = False
    mask[3, 0] = True
    lim = BatchLimits(dqd_max=0.1, qd_prev=qd_prev, qdd_max=100.0, dt=1e-3)
    res = ftqp.solve_batch(J, qd, mask, lim)
    assert res.status[3] is MemberStatus.INFEASIBLE and np.isnan(res.u[3]).all()
    err = res.infeasible[3]
    assert isinstance(err, InfeasibleBoundsError) and err.joints == [4] and "joint 5" in str(err)
    others = [i for i in range(B) if i != 3]
    assert (res.status[others] == MemberStatus.OPTIMAL).all()
    objects = [lim.member(i) for i in range(B)]
    assert_agrees_with_solve(res, J, qd, mask, objects, members=others)
    same = ftqp.solve_batch(J, qd, mask, objects)
    np.testing.assert_array_equal(bits(same.u), bits(res.u))
    assert str(same.infeasible[3]) == str(err)


def test_stack_bound_data_takes_only_limits_sized_for_the_joints():
    a, b = Limits(qd_max=np.ones(N), dqd_max=0.5), Limits(dqd_max=np.full(N, 0.25))
    got = stack_bound_data([a, None, b], N)
    np.testing.assert_array_equal(got, np.stack([a.bound_data, [[-np.inf] * N, [np.inf] * N, [np.inf] * N],
                                                 b.bound_data]))
    assert stack_bound_data([], N).shape == (0, 3, N)
    assert stack_bound_data([a, Limits(dqd_max=0.5)], N) is None  # of any size: sized one by one
    assert stack_bound_data([a, Limits(dqd_max=np.ones(6))], N) is None
    assert stack_bound_data([a, "fast"], N) is None


def test_bad_limit_arrays_raise_typed_errors_naming_members_and_joints():
    B = 6
    good = np.full((B, N), 0.5)
    nan = good.copy()
    nan[4, 2] = np.nan
    with pytest.raises(LimitsError, match=r"dqd_max contains NaN in members \[4\] \(0-based\) at joints \[3\]"):
        BatchLimits(dqd_max=nan)
    neg = good.copy()
    neg[[1, 2], 6] = -1.0
    with pytest.raises(LimitsError, match=r"dqd_max must be positive.*members \[1, 2\].*joints \[7\]"):
        BatchLimits(dqd_max=neg)
    lo = -good.copy()
    lo[5, 0] = 0.6
    with pytest.raises(LimitsError, match=r"velocity .* empty in members \[5\] .* joints \[1\]"):
        BatchLimits(qd_min=lo, qd_max=good)
    with pytest.raises(LimitsError, match="shapes"):
        BatchLimits(qd_max=good, dqd_max=np.ones((B + 1, N)))
    with pytest.raises(LimitsError, match="shapes"):
        BatchLimits(qd_max=good, dqd_max=np.ones(N - 1))
    with pytest.raises(LimitsError, match="shape"):
        BatchLimits(qd_max=np.ones((2, B, N)))
    with pytest.raises(LimitsError, match="real"):
        BatchLimits(qd_max=good + 1j)
    with pytest.raises(LimitsError, match="numeric"):
        BatchLimits(qd_max=[[1.0, 2.0], [1.0]])
    with pytest.raises(LimitsError, match="dt"):
        BatchLimits(q=good, q_min=-1.0, q_max=1.0)
    inf_q = good.copy()
    inf_q[0, 0] = np.inf
    with pytest.raises(LimitsError, match=r"q must be finite.*members \[0\]"):
        BatchLimits(q=inf_q, q_min=-1.0, q_max=1.0, dt=0.01)
    with pytest.raises(LimitsError, match="at least one"):
        BatchLimits()
    arm = models.panda()
    J = arm.jacobian(np.zeros((B, N)), rows="xyz")
    mask = np.zeros((B, N), dtype=bool)
    mask[:, 0] = True
    with pytest.raises(ShapeError, match=f"limits holds {B - 1} members for {B}"):
        ftqp.solve_batch(J, np.zeros((B, N)), mask, BatchLimits(dqd_max=good[1:]))
    with pytest.raises(LimitsError, match="6 joints"):
        ftqp.solve_batch(J, np.zeros((B, N)), mask, BatchLimits(dqd_max=good[:, 1:]))


def test_the_batch_bounds_are_each_members_resolve_bit_for_bit():
    """solve_batch's bounds, in blocks of members across their edges: per member, Limits.resolve's on the healthy
    joints (conflicts settled by priority), 0 on the locked ones; for BatchLimits, Limits objects, one shared
    Limits and none."""
    from ftqp.qp import batch_solve
    from ftqp.qp.batch_linalg import BLOCK

    rng = np.random.default_rng(11)
    B = BLOCK + 37
    opts = random_options(rng, B)
    qd = rng.uniform(-0.8, 0.8, (B, N))
    opts["qd_prev"] = qd + rng.uniform(-0.05, 0.05, (B, N))
    opts["qd_max"] = np.where(np.arange(B)[:, None] % 5 == 0, np.abs(qd) / 4, np.broadcast_to(opts["qd_max"], (B, N)))
    opts["qd_min"] = np.minimum(opts["qd_min"], -opts["qd_max"])
    mask = rng.random((B, N)) < 0.3
    mask[:, 0] &= mask[:, 1:].sum(axis=1) < N - 1  # a healthy joint left
    arrays = BatchLimits(**opts)
    objects = [arrays.member(i) for i in range(B)]
    shared = Limits(qd_max=np.linspace(0.2, 1.0, N), dqd_max=0.3)
    for given, one in ((arrays, objects), (objects, objects), (shared, [shared] * B), (None, [None] * B)):
        limits, data = batch_solve._limits_list(given, B, N)
        lb, ub, infeasible, conflicts = batch_solve._bounds(limits, data, qd, mask)
        assert not infeasible
        for i in range(B):
            healthy = np.flatnonzero(~mask[i])
            if one[i] is None:
                want_lb, want_ub, found = np.full(healthy.size, -np.inf), np.full(healthy.size, np.inf), ()
            else:
                want_lb, want_ub, found = one[i].resolve(qd[i], healthy.tolist())
            assert (bits(lb[i, healthy]) == bits(want_lb)).all() and (bits(ub[i, healthy]) == bits(want_ub)).all()
            assert (lb[i, mask[i]] == 0).all() and (ub[i, mask[i]] == 0).all()
            assert conflicts.get(i, ()) == found
        assert conflicts or given is None or given is shared  # the random limits conflict on some members

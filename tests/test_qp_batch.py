"""ftqp.solve_batch against ftqp.solve and the independent reference (tests/reference.py), member by member."""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import MemberStatus, models
from ftqp.errors import (
    AllJointsLockedError,
    InfeasibleBoundsError,
    InputError,
    LimitsError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
)

from .campaign import well_conditioned
from .cases import make_case
from .reference import BRUTE_FORCE_MAX_H, brute_force, reference

JUMP_TOL = 1e-9
"""Agreement of the jump norms, relative to ``||b||`` (issue 14), beyond the rounding of ``J_H u - b``."""
U_TOL = 1e-7
"""Agreement of ``u`` where the optimum is well determined, relative to ``max|u|``."""


def panda_stack(rng, B: int, rows: str, active_share: float = 0.3):
    """Panda single faults at random configurations, with per-member dqd_max limits active on ``active_share``."""
    arm = models.panda()
    q = rng.uniform(0.9 * arm.q_min, 0.9 * arm.q_max, (B, 7))
    J = arm.jacobian(q, rows=rows)
    qd = rng.uniform(-0.5, 0.5, (B, 7))
    mask = np.zeros((B, 7), dtype=bool)
    mask[np.arange(B), rng.integers(0, 7, B)] = True
    u_max = np.maximum(np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1), 1e-9)
    factor = np.where(rng.random(B) < active_share, 0.7, 1.5)
    limits = [ftqp.Limits(qd_max=arm.qd_max * 3.0, dqd_max=np.full(7, f * u))
              for f, u in zip(factor, u_max, strict=True)]
    return J, qd, mask, limits


def assert_agrees_with_solve(res, J, qd, mask, limits, members=None, u_check=None):
    """Every listed member: jump norm within JUMP_TOL ||b|| of ftqp.solve's, u within U_TOL of it.

    Where ``u_check[i]`` is False (ill-conditioned members, whose answers differ by ``cond(J_H) eps``
    between any two algorithms), only: the jump is not larger than ftqp.solve's by more than that.
    """
    for i in range(len(res)) if members is None else members:
        lim = limits[i] if isinstance(limits, list) else limits
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), lim)
        b_norm = np.linalg.norm(res.lost_contribution[i])
        tol = JUMP_TOL * b_norm + 64 * np.finfo(float).eps * np.linalg.norm(J[i] * ~mask[i]) * np.abs(one.u).max()
        assert res.status[i] is MemberStatus.OPTIMAL, i
        assert res.jump_norm[i] - one.jump_norm <= tol, (i, res.jump_norm[i], one.jump_norm)
        if u_check is None or u_check[i]:
            assert one.jump_norm - res.jump_norm[i] <= tol, (i, res.jump_norm[i], one.jump_norm)
            scale = max(np.abs(one.u).max(), 1e-300)
            assert np.abs(res.u[i] - one.u).max() <= U_TOL * scale, (i, res.u[i], one.u)


@pytest.mark.parametrize("rows", ["xyz", "full"])
def test_panda_single_faults_agree_with_solve(rows):
    rng = np.random.default_rng(14 if rows == "xyz" else 15)
    J, qd, mask, limits = panda_stack(rng, 300, rows)
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all()
    assert not res.fell_back.any()
    # About 30 % of the members have an active limit; the others are answered by the closed form.
    assert 0.15 < 1.0 - res.fast_path.mean() < 0.45
    assert (res.iterations[~res.fast_path] >= 0).all()
    assert_agrees_with_solve(res, J, qd, mask, limits)
    lb = np.array([lim.bounds(qd[i])[0] for i, lim in enumerate(limits)])
    ub = np.array([lim.bounds(qd[i])[1] for i, lim in enumerate(limits)])
    assert (res.u >= lb - 1e-12).all() and (res.u <= ub + 1e-12).all()
    np.testing.assert_allclose(res.jump, np.einsum("bij,bj->bi", J * ~mask[:, None, :], res.u)
                               - res.lost_contribution, atol=1e-14)
    np.testing.assert_array_equal(res.qd_after[mask], 0.0)


def _groups(cases):
    """Cases stacked by (m, n), as the batch needs one shape."""
    out: dict[tuple[int, int], list] = {}
    for c in cases:
        out.setdefault(c.J.shape, []).append(c)
    return out.values()


def _stack(cases):
    J = np.array([c.J for c in cases])
    qd = np.array([c.qd for c in cases])
    mask = np.zeros(qd.shape, dtype=bool)
    for i, c in enumerate(cases):
        mask[i, list(c.locked)] = True
    return J, qd, mask, [c.ftqp_limits() for c in cases]


CAMPAIGN = [make_case(seed) for seed in range(600)]


def test_campaign_against_reference_and_solve():
    """Every family (random, ill-conditioned, rank-deficient, duplicate and zero columns, near-singular arms) and
    regime, velocities of 1e-6..1e3 rad/s: the jump is the reference's, u as ftqp.solve's where well determined."""
    checked = brute = 0
    for cases in _groups(CAMPAIGN):
        J, qd, mask, limits = _stack(cases)
        res = ftqp.solve_batch(J, qd, mask, limits)
        assert res.certified.all()
        for i, c in enumerate(cases):
            lb, ub = c.box()
            u = res.u[i, c.healthy]
            ref = brute_force(c.J_H, c.b, lb, ub) if len(c.healthy) <= BRUTE_FORCE_MAX_H and c.J.shape[0] <= 4 \
                else reference(c.J_H, c.b, lb, ub)
            brute += ref.route == "brute force"
            b_norm = np.linalg.norm(c.b)
            assert np.all(u >= lb - 1e-12 * (1 + np.abs(u))) and np.all(u <= ub + 1e-12 * (1 + np.abs(u)))
            assert np.linalg.norm(c.J_H @ u - c.b) - ref.jump <= 1e-6 * b_norm, (c.seed, c.family)
        u_check = np.array([well_conditioned(c) for c in cases])
        assert_agrees_with_solve(res, J, qd, mask, limits, u_check=u_check)
        checked += len(cases)
    assert checked == len(CAMPAIGN) and brute > 100


@pytest.mark.parametrize("rows", ["xyz", "full"])
def test_badly_scaled_members(rows):
    """Jacobians and velocities of 1e-60..1e60 in one batch: each member as ftqp.solve; those beyond the range
    where the closed form needs no normalisation (ftqp/qp/batch_closed_form.py) among them."""
    rng = np.random.default_rng(3)
    J, qd, mask, _ = panda_stack(rng, 40, rows)
    cj = 10.0 ** rng.uniform(-60, 60, 40)
    cv = 10.0 ** rng.uniform(-60, 60, 40)
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1) * cv
    J, qd = J * cj[:, None, None], qd * cv[:, None]
    limits = [ftqp.Limits(dqd_max=np.full(7, 0.6 * u)) for u in u_cf]
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all() and not res.fast_path.any()
    assert_agrees_with_solve(res, J, qd, mask, limits)
    free = ftqp.solve_batch(J, qd, mask)
    assert ((cj > 1e30) | (cj < 1e-30)).sum() > 10 and free.fast_path.all()
    for i in range(40):
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist())
        np.testing.assert_allclose(free.u[i], one.u, rtol=0, atol=1e-12 * np.abs(one.u).max())
        np.testing.assert_allclose(free.jump_norm[i], one.jump_norm, rtol=0,
                                   atol=1e-9 * np.linalg.norm(free.lost_contribution[i]))


def test_scaling_and_permuting_members_change_nothing():
    rng = np.random.default_rng(4)
    J, qd, mask, limits = panda_stack(rng, 200, "full", active_share=0.6)
    res = ftqp.solve_batch(J, qd, mask, limits)
    perm = rng.permutation(200)
    moved = ftqp.solve_batch(J[perm], qd[perm], mask[perm], [limits[i] for i in perm])
    np.testing.assert_array_equal(moved.u, res.u[perm])
    np.testing.assert_array_equal(moved.status, res.status[perm])
    a = 2.0 ** rng.integers(-40, 40, 200) * rng.uniform(0.5, 2.0, 200)
    scaled_limits = [ftqp.Limits(qd_max=lim.qd_max * s, dqd_max=lim.dqd_max * s)
                     for lim, s in zip(limits, a, strict=True)]
    scaled = ftqp.solve_batch(J * rng.uniform(0.1, 10.0), qd * a[:, None], mask, scaled_limits)
    assert scaled.certified.all()
    np.testing.assert_allclose(scaled.u / a[:, None], res.u, rtol=0, atol=1e-9 * np.abs(res.u).max())


def test_rank_deficient_degenerate_and_fully_active():
    """Duplicate and zero columns, rank-1 Jacobians, every bound active, pinned joints (qd_min = qd_max)."""
    rng = np.random.default_rng(5)
    B, m, n = 120, 3, 6
    J = rng.standard_normal((B, m, n))
    J[0:30, :, 2] = J[0:30, :, 1]                       # duplicate healthy columns
    J[30:60, :, 4] = 0.0                                 # a zero column
    J[60:90] = rng.standard_normal((30, m, 1)) * rng.standard_normal((30, 1, n))  # rank 1
    qd = rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[:, 0] = True
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    tight = np.where(np.arange(B) >= 90, 0.05, 0.5)     # the last 30: every bound active
    limits = [ftqp.Limits(dqd_max=np.full(n, t * u)) for t, u in zip(tight, u_cf, strict=True)]
    pinned = ftqp.Limits(qd_min=qd[5] + 0.1, qd_max=qd[5] + 0.1)   # every healthy joint's u pinned to 0.1
    limits[5] = pinned
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all()
    np.testing.assert_allclose(res.u[5, 1:], 0.1, rtol=1e-15)
    assert (np.abs(res.active[90:, 1:]).sum(axis=1) >= n - 1 - m).all()
    for i in range(B):
        lb, ub = limits[i].bounds(qd[i], list(range(1, n)))
        ref = brute_force(J[i][:, 1:], J[i][:, 0] * qd[i, 0], lb, ub)
        b_norm = np.linalg.norm(res.lost_contribution[i])
        assert abs(res.jump_norm[i] - ref.jump) <= 1e-9 * b_norm, i
        assert abs(np.linalg.norm(res.u[i]) - ref.norm) <= 1e-7 * max(ref.norm, 1e-300), i
    assert_agrees_with_solve(res, J, qd, mask, limits)


def test_shared_limits_none_and_fallback():
    rng = np.random.default_rng(6)
    J, qd, mask, _ = panda_stack(rng, 60, "xyz")
    shared = ftqp.Limits(dqd_max=0.02)
    res = ftqp.solve_batch(J, qd, mask, shared)
    assert res.certified.all()
    assert_agrees_with_solve(res, J, qd, mask, shared)
    free = ftqp.solve_batch(J, qd, mask)
    cf = ftqp.closed_form_batch(J, qd, mask)
    assert free.fast_path.all()
    np.testing.assert_allclose(free.u, cf.u, rtol=0, atol=1e-12 * np.abs(cf.u).max())
    # No step allowed: every member with an active limit is handed to ftqp.solve, and says so.
    forced = ftqp.solve_batch(J, qd, mask, shared, max_steps=0)
    hard = forced.fell_back
    assert hard.any() and (res.iterations[hard] > 0).all() and not forced.fell_back[res.fast_path].any()
    assert forced.certified.all()
    np.testing.assert_allclose(forced.u, res.u, rtol=0, atol=1e-9 * np.abs(res.u).max())
    alone = ftqp.solve_batch(J, qd, mask, shared, max_steps=0, fallback=False)
    assert (alone.status[hard] == MemberStatus.UNCERTIFIED).all() and not alone.fell_back.any()


def test_mixed_limit_entries():
    """A list mixing None (unbounded), scalar-only Limits (sized by the batch) and per-joint ones: each member as
    ftqp.solve with its own entry, in the members' order."""
    rng = np.random.default_rng(9)
    J, qd, mask, limits = panda_stack(rng, 40, "xyz", active_share=0.5)
    for i in range(0, 40, 4):
        limits[i] = None
    for i in range(1, 40, 4):
        limits[i] = ftqp.Limits(dqd_max=0.01)
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all() and res.fast_path[0::4].all() and not res.fast_path[1::4].all()
    assert_agrees_with_solve(res, J, qd, mask, limits)
    assert np.abs(res.u[1::4]).max() <= 0.01 * (1 + 1e-12)


def test_an_infeasible_member_does_not_poison_the_rest():
    rng = np.random.default_rng(7)
    J, qd, mask, limits = panda_stack(rng, 10, "full")
    # Member 3: the acceleration limit and dqd_max exclude each other on joint 5 (1-based).
    qd_prev = qd[3].copy()
    qd_prev[4] += 1.0
    limits[3] = ftqp.Limits(dqd_max=0.1, qd_prev=qd_prev, qdd_max=100.0, dt=1e-3)
    mask[3] = False
    mask[3, 0] = True
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.status[3] is MemberStatus.INFEASIBLE
    assert np.isnan(res.u[3]).all() and np.isnan(res.jump_norm[3])
    err = res.infeasible[3]
    assert isinstance(err, InfeasibleBoundsError) and err.joints == [4] and "joint 5" in str(err)
    with pytest.raises(InfeasibleBoundsError):
        ftqp.solve(J[3], qd[3], [0], limits[3])
    others = [i for i in range(10) if i != 3]
    assert (res.status[others] == MemberStatus.OPTIMAL).all()
    assert_agrees_with_solve(res, J, qd, mask, limits, members=others)


def test_bad_input_raises_typed_errors_before_any_work(monkeypatch):
    rng = np.random.default_rng(8)
    J, qd, mask, limits = panda_stack(rng, 5, "xyz")
    from ftqp.qp import batch_closed_form

    def no_work(*args, **kwargs):
        raise AssertionError("work started before the inputs were checked")

    monkeypatch.setattr(batch_closed_form, "closed_form", no_work)
    bad = J.copy()
    bad[2, 1, 3] = np.nan
    with pytest.raises(NonFiniteError, match=r"members \[2\]"):
        ftqp.solve_batch(bad, qd, mask, limits)
    bad_qd = qd.copy()
    bad_qd[4, 0] = np.inf
    with pytest.raises(NonFiniteError, match=r"qd .* members \[4\]"):
        ftqp.solve_batch(J, bad_qd, mask, limits)
    with pytest.raises(ShapeError, match="mixed shapes"):
        ftqp.solve_batch([J[0], J[1][:2]], qd[:2], mask[:2])
    with pytest.raises(ShapeError, match="shapes disagree"):
        ftqp.solve_batch(J, qd[:, :6], mask, limits)
    with pytest.raises(ShapeError, match="3-D"):
        ftqp.solve_batch(J[0], qd, mask, limits)
    with pytest.raises(ShapeError, match="boolean"):
        ftqp.solve_batch(J, qd, mask.astype(int), limits)
    with pytest.raises(ShapeError, match="4 entries for 5"):
        ftqp.solve_batch(J, qd, mask, limits[:4])
    with pytest.raises(LimitsError, match=r"limits\[1\]"):
        ftqp.solve_batch(J, qd, mask, [limits[0], "fast", *limits[2:]])
    with pytest.raises(LimitsError, match="6 joints"):
        ftqp.solve_batch(J, qd, mask, ftqp.Limits(dqd_max=np.ones(6)))
    all_locked = mask.copy()
    all_locked[1] = True
    with pytest.raises(AllJointsLockedError, match=r"members \[1\]"):
        ftqp.solve_batch(J, qd, all_locked, limits)
    for steps in (-1, 2.5, "10", True):
        with pytest.raises(InputError, match="max_steps") as info:
            ftqp.solve_batch(J, qd, mask, limits, max_steps=steps)
        assert not isinstance(info.value, ShapeError)
    with pytest.raises(UnknownNameError, match="nope"):
        ftqp.solve_batch(J, qd, mask, limits, solver="nope")


def test_an_empty_batch_gives_an_empty_result():
    for limits in (None, [], ftqp.Limits(dqd_max=1.0)):
        res = ftqp.solve_batch(np.zeros((0, 3, 7)), np.zeros((0, 7)), np.zeros((0, 7), dtype=bool), limits)
        assert len(res) == 0 and res.u.shape == (0, 7) and res.jump.shape == (0, 3)


def test_the_benchmark_measures_what_it_says(tmp_path):
    from benchmarks import qp_batch

    out = qp_batch.panda("full", 300, 20, 1)
    assert out["certified_share"] == 1.0 and out["agree_share"] == 1.0 and 0.15 < out["active_share"] < 0.45
    free = qp_batch.no_limit("xyz", 300, 1)
    assert free["fast_path_share"] == 1.0 and free["max_u_diff_vs_closed_form"] < 1e-12
    assert free["arrays_bit_identical"] and all(v <= 10.0 for v in free["exact_error_cond_eps"].values())
    growth = qp_batch.snakes((10, 20), 30, 5, 1)
    assert all(r["certified_share"] == 1.0 for r in growth["rows"])
    assert qp_batch.plot(growth, tmp_path / "snakes.png").stat().st_size > 10_000

"""Behaviours of ftqp.solve_batch (ftqp/qp/batch_solve.py, batch_activeset.py) that a mutmut run found untested.

The reference of every member is ``ftqp.solve`` on it alone (the scalar path, with its own scaling, bounds
and certificate) and the brute force over the faces of the box (tests/reference.py); docs/testing.md,
"Mutation testing".
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

import ftqp
from ftqp import MemberStatus
from ftqp.errors import LimitsError, NonFiniteError, ShapeError
from tests.reference import brute_force


def _random_stack(seed: int, B: int, m: int, n: int):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((B, m, n))
    qd = rng.uniform(-1.0, 1.0, (B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[np.arange(B), rng.integers(0, n, B)] = True
    return rng, J, qd, mask


def _assert_each_as_solve(res, J, qd, mask, limits, atol=1e-9):
    for i in range(len(res)):
        lim = limits[i] if isinstance(limits, list) else limits
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), lim)
        assert res.status[i] is MemberStatus.OPTIMAL, i
        scale = max(np.abs(one.u).max(), 1e-300)
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=atol * scale, err_msg=str(i))
        # The jump to the size of its terms, J_H u and b (where it is 0, its rounding is all that is left).
        terms = math.hypot(*(J[i] * ~mask[i]).ravel()) * np.abs(one.u).max() + math.hypot(*res.lost_contribution[i])
        np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=atol * terms)


# ---------------------------------------------------------------- the normalisation


@pytest.mark.parametrize("exponent", [-600, -480, 480, 600])
def test_jacobians_whose_squares_leave_the_floating_point_range(exponent):
    """``u`` does not change when ``J`` is scaled by ``2^e`` (the bounds are on ``u``), also where ``||J||^2``
    and ``||b||^2`` overflow or underflow; each member as ``ftqp.solve``."""
    _, J, qd, mask = _random_stack(21, 24, 3, 6)
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    limits = [ftqp.Limits(dqd_max=np.full(6, 0.5 * u)) for u in u_cf]
    base = ftqp.solve_batch(J, qd, mask, limits)
    assert base.certified.all() and not base.fast_path.any()
    scaled_J = J * 2.0 ** exponent
    res = ftqp.solve_batch(scaled_J, qd, mask, limits)
    assert res.certified.all() and not res.fast_path.any() and not res.fell_back.any()
    np.testing.assert_allclose(res.u, base.u, rtol=0, atol=1e-9 * np.abs(base.u).max())
    np.testing.assert_allclose(res.jump_norm, base.jump_norm * 2.0 ** exponent, rtol=1e-7)
    _assert_each_as_solve(res, scaled_J, qd, mask, limits)


def test_a_fault_that_loses_nothing_but_whose_limits_push():
    """``b = 0`` (the locked joints were at rest) with bounds that exclude ``u = 0``: the scale of ``u`` comes from
    the bounds; each member is the brute force's optimum."""
    rng, J, qd, mask = _random_stack(22, 16, 3, 6)
    qd[mask] = 0.0
    limits = []
    for i in range(16):
        lo = qd[i] + rng.uniform(0.05, 0.2, 6) * np.where(rng.random(6) < 0.5, 1.0, -1.0)
        lo = np.where(rng.random(6) < 0.5, lo, -np.inf)
        limits.append(ftqp.Limits(qd_min=np.minimum(lo, qd[i] + 0.3), qd_max=np.maximum(lo, qd[i] + 0.3) + 0.2))
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all() and not res.fell_back.any()
    np.testing.assert_array_equal(res.lost_contribution, 0.0)
    for i in range(16):
        H = np.flatnonzero(~mask[i])
        lb, ub = limits[i].bounds(qd[i], H.tolist())
        ref = brute_force(J[i][:, H], np.zeros(3), lb, ub)
        assert res.jump_norm[i] == pytest.approx(ref.jump, abs=1e-12)
        np.testing.assert_allclose(res.u[i, H], ref.u, rtol=0, atol=1e-9)
    _assert_each_as_solve(res, J, qd, mask, limits)


# ---------------------------------------------------------------- limits per member


def test_limits_per_member_of_any_kind():
    """``None`` members, scalar limits sized to the arm, conflicts settled by priority: each member as ftqp.solve."""
    _, J, qd, mask = _random_stack(23, 6, 3, 5)
    qd[3, 2] = 2.0  # above qd_max by more than dqd_max allows: the velocity limit yields
    conflicting = ftqp.Limits(qd_max=1.0, dqd_max=0.3)
    mask[3] = [False, False, False, False, True]
    limits = [None, ftqp.Limits(dqd_max=0.05), None, conflicting, ftqp.Limits(qd_max=0.9), ftqp.Limits(dqd_max=0.1)]
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert res.certified.all()
    one = ftqp.solve(J[3], qd[3], [4], conflicting)
    assert one.conflicts and res.conflicts == {3: one.conflicts}
    assert res.fast_path[0] and res.fast_path[2]
    _assert_each_as_solve(res, J, qd, mask, limits)
    shared = ftqp.solve_batch(J, qd, mask, ftqp.Limits(dqd_max=0.05))
    _assert_each_as_solve(shared, J, qd, mask, ftqp.Limits(dqd_max=0.05))


def test_limits_that_are_not_limits():
    _, J, qd, mask = _random_stack(24, 3, 2, 4)
    with pytest.raises(LimitsError, match=r"^limits must be an ftqp\.Limits, an ftqp\.BatchLimits, None or a "
                                          r"sequence of Limits, got str$"):
        ftqp.solve_batch(J, qd, mask, "dqd_max")
    with pytest.raises(LimitsError, match="got dict"):
        ftqp.solve_batch(J, qd, mask, {"dqd_max": 1.0})
    with pytest.raises(LimitsError, match=r"^limits\[2\] must be an ftqp\.Limits or None, got float$"):
        ftqp.solve_batch(J, qd, mask, [None, ftqp.Limits(dqd_max=1.0), 1.0])


# ---------------------------------------------------------------- input messages


def test_input_errors_name_the_members():
    _, J, qd, mask = _random_stack(25, 14, 2, 4)
    bad = J.copy()
    bad[[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13], 0, 0] = np.nan
    with pytest.raises(NonFiniteError, match=r"^J contains NaN or inf in members \[0, 1, 2, 3, 4, 5, 6, 7, 8, 9\] "
                                             r"and 2 more \(0-based\)$"):
        ftqp.solve_batch(bad, qd, mask)
    bad[:] = J
    bad[[3, 11], 1, 2] = np.inf
    with pytest.raises(NonFiniteError, match=r"^J contains NaN or inf in members \[3, 11\] \(0-based\)$"):
        ftqp.solve_batch(bad, qd, mask)
    with pytest.raises(ShapeError, match=r"^J must be real, got complex values$"):
        ftqp.solve_batch(J * 1j, qd, mask)
    with pytest.raises(ShapeError, match=r"^qd must be 2-D, got shape \(14, 4, 1\)$"):
        ftqp.solve_batch(J, qd[..., None], mask)
    with pytest.raises(ShapeError, match=r"^J must have at least one row and one column, got shape \(14, 0, 4\)$"):
        ftqp.solve_batch(J[:, :0], qd, mask)
    with pytest.raises(ShapeError, match=r"^locked must be a boolean mask of shape \(B, n\), got dtype int64$"):
        ftqp.solve_batch(J, qd, mask.astype(int))
    with pytest.raises(ShapeError, match=r"^shapes disagree: J \(14, 2, 4\), qd \(14, 4\), locked \(14, 3\); "
                                         r"expected \(B, m, n\), \(B, n\), \(B, n\)$"):
        ftqp.solve_batch(J, qd, mask[:, :3])
    with pytest.raises(ShapeError, match=r"shapes disagree: J \(14, 2, 4\), qd \(13, 4\)"):
        ftqp.solve_batch(J, qd[:13], mask)
    with pytest.raises(ShapeError, match=r"shapes disagree: J \(14, 2, 4\), qd \(14, 4\), locked \(13, 4\)"):
        ftqp.solve_batch(J, qd, mask[:13])


# ---------------------------------------------------------------- the result


def test_the_result_of_a_batch_with_an_infeasible_member():
    _, J, qd, mask = _random_stack(26, 5, 3, 5)
    qd_prev = qd[1].copy()
    qd_prev[3] += 1.0
    mask[1] = [True, False, False, False, False]
    limits = [ftqp.Limits(dqd_max=0.05)] * 5
    limits[1] = ftqp.Limits(dqd_max=0.1, qd_prev=qd_prev, qdd_max=100.0, dt=1e-3)
    res = ftqp.solve_batch(J, qd, mask, limits)
    assert list(res.status) == [MemberStatus.OPTIMAL, MemberStatus.INFEASIBLE] + [MemberStatus.OPTIMAL] * 3
    assert str(res.status[1]) == "infeasible" and res.status[0] == "optimal"
    np.testing.assert_array_equal(res.certified, [True, False, True, True, True])
    assert np.isnan(res.u[1]).all() and np.isnan(res.jump[1]).all() and (res.active[1] == 0).all()
    np.testing.assert_array_equal(res.qd_after[1], np.where(mask[1], 0.0, np.nan))
    assert list(res.infeasible) == [1] and res.infeasible[1].joints == [3]
    np.testing.assert_allclose(res.lost_contribution, np.einsum("bij,bj->bi", J, np.where(mask, qd, 0.0)),
                               rtol=1e-15)
    ok = [0, 2, 3, 4]
    np.testing.assert_allclose(res.qd_after[ok], np.where(mask[ok], 0.0, qd[ok] + res.u[ok]), rtol=0, atol=0)
    np.testing.assert_allclose(res.jump_norm[ok], np.linalg.norm(res.jump[ok], axis=1), rtol=1e-15)
    assert res.fallback_members.tolist() == [] and len(res) == 5
    for i in ok:
        one = ftqp.solve(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), limits[i])
        codes = [-1 if a == "lower" else 1 if a == "upper" else 0 for a in one.active]
        np.testing.assert_array_equal(res.active[i], codes)


def test_exactly_ten_members_are_named_without_more():
    _, J, qd, mask = _random_stack(27, 12, 2, 4)
    bad = J.copy()
    bad[2:12, 0, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"^J contains NaN or inf in members \[2, 3, 4, 5, 6, 7, 8, 9, 10, 11\] "
                                             r"\(0-based\)$"):
        ftqp.solve_batch(bad, qd, mask)


def test_shared_limits_that_conflict_or_cannot_hold_on_some_members():
    """One ``Limits`` for all, which cannot hold on member 1 (infeasible) and conflicts on every member (settled by
    priority): each feasible member, after the infeasible one too, as ftqp.solve, with its conflicts."""
    rng, J, qd, mask = _random_stack(28, 6, 3, 5)
    qd_prev = np.array([0.0, 0.0, 0.0, 1.5, 0.0])
    shared = ftqp.Limits(qd_max=1.0, dqd_max=0.3, qd_prev=qd_prev, qdd_max=200.0, dt=1e-3)
    qd[:] = rng.uniform(-0.1, 0.1, (6, 5))
    qd[:, 3] = 1.5   # joint 4 (1-based): the acceleration limit keeps it above qd_max, which yields
    qd[1, 2] = 0.6   # joint 3 of member 1: the acceleration limit and dqd_max exclude each other
    mask[:] = False
    mask[:, 0] = True
    res = ftqp.solve_batch(J, qd, mask, shared)
    assert list(res.infeasible) == [1] and res.infeasible[1].joints == [2]
    with pytest.raises(ftqp.errors.InfeasibleBoundsError):
        ftqp.solve(J[1], qd[1], [0], shared)
    ok = [0, 2, 3, 4, 5]
    assert sorted(res.conflicts) == ok
    for i in ok:
        one = ftqp.solve(J[i], qd[i], [0], shared)
        assert one.conflicts and res.conflicts[i] == one.conflicts
        assert res.status[i] is MemberStatus.OPTIMAL
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=1e-9 * max(np.abs(one.u).max(), 1e-300))


@pytest.mark.parametrize("exponent", [-40, 40])
def test_velocities_and_limits_scaled_by_powers_of_two(exponent):
    """Velocities and limits scaled by ``a = 2^e`` scale ``u`` by ``a``; each member the brute force's optimum,
    answered by the batch itself (no fallback)."""
    rng, J, qd, mask = _random_stack(29, 30, 3, 6)
    a = 2.0 ** exponent
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    limits = [ftqp.Limits(dqd_max=rng.uniform(0.2, 0.8, 6) * u * a) for u in u_cf]
    res = ftqp.solve_batch(J, qd * a, mask, limits)
    assert res.certified.all() and not res.fell_back.any() and not res.fast_path.any()
    for i in range(30):
        H = np.flatnonzero(~mask[i])
        lb, ub = limits[i].bounds(qd[i] * a, H.tolist())
        ref = brute_force(J[i][:, H], J[i][:, mask[i]] @ qd[i, mask[i]], lb / a, ub / a)
        assert res.jump_norm[i] / a == pytest.approx(ref.jump, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(res.u[i, H] / a, ref.u, rtol=0, atol=1e-8 * np.abs(ref.u).max())


def test_the_fallback_uses_the_solver_asked_for_and_reports_its_active_bounds(monkeypatch):
    solve_module = importlib.import_module("ftqp.qp.solve")  # the module; ftqp.qp.solve is also the function
    asked = []
    real = solve_module.solve

    def recording(*args, **kwargs):
        asked.append(kwargs.get("solver"))
        return real(*args, **kwargs)

    monkeypatch.setattr(solve_module, "solve", recording)
    rng, J, qd, mask = _random_stack(30, 8, 3, 6)
    u_cf = np.abs(ftqp.closed_form_batch(J, qd, mask).u).max(axis=1)
    limits = [ftqp.Limits(dqd_max=rng.uniform(0.2, 0.8, 6) * u) for u in u_cf]
    res = ftqp.solve_batch(J, qd, mask, limits, max_steps=0, solver="proxqp")
    assert res.fell_back.sum() == len(asked) > 0 and set(asked) == {"proxqp"}
    assert res.certified.all()
    seen = set()
    for i in np.flatnonzero(res.fell_back):
        one = real(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), limits[i], solver="proxqp")
        codes = [-1 if a == "lower" else 1 if a == "upper" else 0 for a in one.active]
        assert res.active.dtype == np.int8
        np.testing.assert_array_equal(res.active[i], codes)
        seen.update(codes)
    assert seen == {-1, 0, 1}

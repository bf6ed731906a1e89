"""Behaviours of ftqp.closed_form_batch (ftqp/batch.py) that a mutmut run found untested (docs/testing.md,
"Mutation testing"). The reference: ftqp.closed_form member by member (SVD of the compact J_H, safe norms)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import ftqp
from ftqp import batch
from ftqp.errors import AllJointsLockedError, InputError, NonFiniteError, ShapeError


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("exponent", [-600, 0, 600])
def test_jump_norms_whose_squares_leave_the_floating_point_range(m, exponent):
    """Jacobians scaled by 2^e: each member's jump and its norm as ftqp.closed_form gives them, also where the
    squares of the jump overflow or underflow."""
    rng = np.random.default_rng(m)
    B, n = 12, m + 2
    J = rng.standard_normal((B, m, n)) * 2.0 ** exponent
    J[0] = 0.0  # no jump at all
    J[1, :, 1:] = 0.0  # all the jump stays
    qd = rng.uniform(-1.0, 1.0, (B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[:, 0] = True
    mask[2:, 1] = True  # m healthy joints left
    if m > 1:
        mask[7:, 2] = True  # m - 1 healthy joints: the jump stays large
    res = ftqp.closed_form_batch(J, qd, mask)
    for i in range(B):
        one = ftqp.closed_form(J[i], qd[i], np.flatnonzero(mask[i]).tolist())
        b_norm = math.hypot(*one.lost_contribution)
        np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=1e-12 * b_norm)
        assert res.jump_norm[i] == pytest.approx(math.hypot(*res.jump[i]), rel=1e-14, abs=0), i
        assert res.jump_norm[i] == pytest.approx(one.jump_norm, rel=0, abs=1e-12 * b_norm), i
    assert m == 1 or res.jump_norm[7:].min() > 1e-3 * 2.0 ** exponent


def _agrees_with_the_loop(res, J, qd, mask, rtol=None, rel=1e-10):
    """Every field of every member of ``res`` as ``ftqp.closed_form`` gives it for that member alone."""
    for i in range(J.shape[0]):
        one = ftqp.closed_form(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), rtol=rtol)
        scale = max(np.abs(one.u).max(), np.abs(one.lost_contribution).max(), 1e-300)
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=rel * scale, err_msg=str(i))
        np.testing.assert_allclose(res.qd_after[i], one.qd_after, rtol=0, atol=rel * max(scale, np.abs(qd[i]).max()))
        assert (res.qd_after[i][mask[i]] == 0.0).all() and (res.u[i][mask[i]] == 0.0).all(), i
        np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=rel * scale, err_msg=str(i))
        assert res.jump_norm[i] == pytest.approx(one.jump_norm, rel=0, abs=rel * scale), i
        np.testing.assert_allclose(res.lost_contribution[i], one.lost_contribution, rtol=1e-14, atol=0)
        assert res.rank[i] == one.rank and res.n_healthy[i] == len(one.healthy), i
    assert len(res) == J.shape[0]


def _mixed_stack(rng, B: int, m: int, n: int):
    """Well-conditioned members with every fault size, skinny ones (fewer healthy joints than rows) and
    rank-deficient ones (two equal healthy columns and nothing else; on one row, zero healthy columns)."""
    J, qd = rng.standard_normal((B, m, n)), rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    for i in range(B):
        kind = i % 4
        if kind == 0:  # one joint locked
            mask[i, rng.integers(n)] = True
        elif kind == 1:  # fewer healthy joints than rows (or as many, for one row)
            mask[i, rng.choice(n, size=n - max(m - 1, 1), replace=False)] = True
        elif kind == 2 and m > 1:  # two healthy joints with the same column: rank 1
            keep = rng.choice(n, size=2, replace=False)
            mask[i] = True
            mask[i, keep] = False
            J[i, :, keep[1]] = J[i, :, keep[0]]
        elif kind == 2:  # one row: healthy columns of zeros, rank 0
            mask[i, 0] = True
            J[i, :, 1:] = 0.0
        else:  # a random fault
            mask[i, rng.choice(n, size=int(rng.integers(1, n)), replace=False)] = True
    return J, qd, mask


@pytest.mark.parametrize("m", [1, 2, 3])
def test_blocks_of_the_structure_of_arrays_route(monkeypatch, m):
    """Up to 3 rows the stack is solved in blocks of ``CHUNK`` members (here 7, so 30 members make four full
    blocks and a short one): every member of every block as alone."""
    monkeypatch.setattr(batch, "CHUNK", 7)
    rng = np.random.default_rng(40 + m)
    J, qd, mask = _mixed_stack(rng, 30, m, 6)
    res = ftqp.closed_form_batch(J, qd, mask)
    _agrees_with_the_loop(res, J, qd, mask)
    assert res.svd_route.any() and not res.svd_route.all()


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
def test_the_route_of_each_kind_of_member(m):
    """Skinny and rank-deficient members take the SVD; well-conditioned fat ones (``cond(J_H) < 10`` here) the
    right inverse; every field as alone."""
    rng = np.random.default_rng(50 + m)
    n = m + 4
    J, qd, mask = _mixed_stack(rng, 40, m, n)
    res = ftqp.closed_form_batch(J, qd, mask)
    _agrees_with_the_loop(res, J, qd, mask)
    for i in range(40):
        J_H = J[i][:, ~mask[i]]
        s = np.linalg.svd(J_H, compute_uv=False)
        full = J_H.shape[1] >= m and s[-1] > 1e-12 * s[0]
        if not full:
            assert res.svd_route[i] and res.rank_deficient[i] == (res.rank[i] < min(m, J_H.shape[1])), i
        elif s[0] / s[-1] < 10.0:
            assert not res.svd_route[i], i


def test_the_rank_tolerance_of_the_svd_route():
    """``rtol`` given: skinny members (always the SVD) whose singular values are 1 and 1e-3 keep both at
    ``rtol = 1e-4`` and drop the second at ``1e-2``, as ``closed_form(..., rtol=...)``; the default is
    ``max(m, n_H) eps``, which keeps a singular value of 1e-14 and drops one of 1e-17."""
    rng = np.random.default_rng(60)
    B, m, n = 8, 3, 4
    J = np.zeros((B, m, n))
    for i, small in enumerate([1e-3, 1e-3, 1e-14, 1e-17] * 2):
        U, _ = np.linalg.qr(rng.standard_normal((m, m)))
        V, _ = np.linalg.qr(rng.standard_normal((2, 2)))
        J[i][:, :2] = U[:, :2] @ np.diag([1.0, small]) @ V.T
        J[i][:, 2:] = rng.standard_normal((m, 2))
    qd = rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[:, 2:] = True
    for rtol, ranks in ((None, [2, 2, 2, 1]), (1e-4, [2, 2, 1, 1]), (1e-2, [1, 1, 1, 1])):
        res = ftqp.closed_form_batch(J, qd, mask, rtol=rtol)
        assert res.rank.tolist() == ranks * 2, rtol
        assert res.svd_route.all()
        # The kept 1e-3 singular value amplifies b by 1e3; the answer is as accurate as the SVD's.
        _agrees_with_the_loop(res, J, qd, mask, rtol=rtol, rel=1e-9)


def test_many_joints():
    """From 256 joints the locked joints are counted by a reduction: 300 joints, 0 to 299 of them locked."""
    rng = np.random.default_rng(70)
    B, m, n = 4, 2, 300
    J, qd = rng.standard_normal((B, m, n)), rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[1, :150] = True
    mask[2, 1:] = True
    mask[3, rng.choice(n, size=7, replace=False)] = True
    res = ftqp.closed_form_batch(J, qd, mask)
    assert res.n_healthy.tolist() == [300, 150, 1, 293]
    _agrees_with_the_loop(res, J, qd, mask)
    mask[2, 0] = True
    with pytest.raises(AllJointsLockedError) as info:
        ftqp.closed_form_batch(J, qd, mask)
    assert str(info.value) == "members [2] lock every joint: no healthy joint is left"


@pytest.mark.parametrize("m", [2, 4])
def test_entries_near_the_end_of_the_floating_point_range(m):
    """Jacobians with entries beyond ``2^900`` (scaled by ``2^1000``): the SVD route scales them back into the
    range; every member as ``ftqp.closed_form`` gives it, with no NaN."""
    rng = np.random.default_rng(80 + m)
    J, qd, mask = _mixed_stack(rng, 12, m, m + 3)
    J *= 2.0**1000
    qd *= 2.0**-990
    res = ftqp.closed_form_batch(J, qd, mask)
    assert np.isfinite(res.u).all() and np.isfinite(res.jump_norm).all()
    _agrees_with_the_loop(res, J, qd, mask, rel=1e-9)
    assert res.svd_route.all() or m <= 3


@pytest.mark.parametrize(
    ("shapes", "message"),
    [
        (((4, 2, 3), (4, 2), (4, 3)),
         "shapes disagree: J (4, 2, 3), qd (4, 2), locked_mask (4, 3); expected (B, m, n), (B, n), (B, n)"),
        (((4, 2, 3), (4, 3), (3, 3)),
         "shapes disagree: J (4, 2, 3), qd (4, 3), locked_mask (3, 3); expected (B, m, n), (B, n), (B, n)"),
        (((4, 0, 3), (4, 3), (4, 3)), "J must have at least one row and one column, got shape (4, 0, 3)"),
        (((4, 2, 0), (4, 0), (4, 0)), "J must have at least one row and one column, got shape (4, 2, 0)"),
    ],
)
def test_shape_errors_name_the_shapes(shapes, message):
    J, qd, mask = np.ones(shapes[0]), np.ones(shapes[1]), np.zeros(shapes[2], dtype=bool)
    with pytest.raises(ShapeError) as info:
        ftqp.closed_form_batch(J, qd, mask)
    assert str(info.value) == message


def test_members_that_lock_every_joint_are_named_the_first_ten():
    mask = np.zeros((15, 3), dtype=bool)
    mask[[0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 14]] = True
    with pytest.raises(AllJointsLockedError) as info:
        ftqp.closed_form_batch(np.ones((15, 2, 3)), np.ones((15, 3)), mask)
    assert str(info.value) == "members [0, 2, 3, 4, 5, 6, 7, 8, 9, 10] lock every joint: no healthy joint is left"


def test_a_bad_rank_tolerance_is_refused():
    J, qd, mask = np.ones((2, 1, 2)), np.ones((2, 2)), np.array([[True, False], [False, True]])
    with pytest.raises(InputError) as info:
        ftqp.closed_form_batch(J, qd, mask, rtol=1.5)
    assert str(info.value) == "rtol must be in [0, 1) (a fraction of the largest singular value), got 1.5"


@pytest.mark.parametrize("m", [2, 3, 4, 6])
def test_the_right_inverse_takes_exactly_the_members_whose_condition_bound_is_below_the_limit(m):
    """``COND_LIMIT`` bounds ``tr(G) (tr(G) / (m - 1))^(m - 1) / det(G)``, ``G = J_H J_H^T``. Members built from
    their singular values (``J_H = s U diag(sigma) V^T``, ``sigma = (1, ..., 1, e)``) have ``tr(G) = s^2 (m - 1 +
    e^2)`` and ``det(G) = s^(2m) e^2``, so the bound is known by hand and does not depend on the scale ``s``
    (1e-3, 1, 1e3): a member at half or twice the limit takes the right inverse or the SVD accordingly, and
    every member equals ``ftqp.closed_form``'s answer."""
    rng = np.random.default_rng(90 + m)
    n = m + 2
    cases = []
    for target in (0.5e10, 2e10, 1e6, 1e14):
        # bound = (m - 1 + e^2)^m / ((m - 1)^(m - 1) e^2): solve for e^2 by fixed point (e^2 << 1).
        e2 = (m - 1) / target
        for _ in range(5):
            e2 = (m - 1 + e2) ** m / ((m - 1) ** (m - 1) * target)
        for s in (1e-3, 1.0, 1e3):
            cases.append((target, e2, s))
    B = len(cases)
    J, qd = np.zeros((B, m, n)), rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    mask[:, 0] = True
    for i, (_, e2, s) in enumerate(cases):
        U, _ = np.linalg.qr(rng.standard_normal((m, m)))
        V, _ = np.linalg.qr(rng.standard_normal((n - 1, m)))
        J[i, :, 1:] = s * U @ np.diag([1.0] * (m - 1) + [np.sqrt(e2)]) @ V.T
        J[i, :, 0] = s * rng.standard_normal(m)
        tr, det = s**2 * (m - 1 + e2), s ** (2 * m) * e2
        assert tr * (tr / (m - 1)) ** (m - 1) / det == pytest.approx(cases[i][0], rel=1e-9)
    res = ftqp.closed_form_batch(J, qd, mask)
    assert res.svd_route.tolist() == [target >= 1e10 for target, _, _ in cases]
    for i in range(B):
        one = ftqp.closed_form(J[i], qd[i], [0])
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=1e-8 * np.abs(one.u).max())


@pytest.mark.parametrize(
    ("which", "bad", "error", "message"),
    [
        ("J", "nan", NonFiniteError, "J contains NaN or inf"),
        ("qd", "inf", NonFiniteError, "qd contains NaN or inf"),
        ("J", "2-D", ShapeError, "J must be 3-D, got shape (1, 2)"),
        ("qd", "1-D", ShapeError, "qd must be 2-D, got shape (2,)"),
        ("J", "text", ShapeError, "J must be a numeric array, got 'x'"),
        ("qd", "text", ShapeError, "qd must be a numeric array, got 'x'"),
        ("locked_mask", "int", ShapeError, "locked_mask must be a boolean mask of shape (B, n), got dtype int64"),
        ("locked_mask", "text", ShapeError, "locked_mask must be a boolean mask of shape (B, n), got dtype <U1"),
    ],
)
def test_each_bad_argument_is_named(which, bad, error, message):
    """A NaN or inf, a wrong number of dimensions, a non-numeric value or a non-boolean mask: the typed error
    names the argument it is in."""
    args = {"J": np.ones((2, 1, 2)), "qd": np.ones((2, 2)), "locked_mask": np.array([[True, False], [False, True]])}
    value = args[which]
    args[which] = {"nan": np.where(value == 1.0, np.nan, value), "inf": np.where(value == 1.0, np.inf, value),
                   "2-D": value[0], "1-D": value[0], "text": "x", "int": value.astype(np.int64)}[bad]
    with pytest.raises(error) as info:
        ftqp.closed_form_batch(args["J"], args["qd"], args["locked_mask"])
    assert str(info.value) == message


def test_a_member_locking_all_of_256_joints_is_refused():
    """The locked joints are counted in 8 bits up to 255 joints: at 256 (a reduction) a member that locks every
    joint is refused and one that locks 255 of them keeps one healthy joint."""
    B, m, n = 3, 1, 256
    rng = np.random.default_rng(100)
    J, qd = rng.standard_normal((B, m, n)), rng.standard_normal((B, n))
    mask = np.ones((B, n), dtype=bool)
    mask[0, 7] = False
    mask[1, :] = False
    mask[2, 200] = False
    res = ftqp.closed_form_batch(J, qd, mask)
    assert res.n_healthy.tolist() == [1, 256, 1]
    _agrees_with_the_loop(res, J, qd, mask)
    mask[2, 200] = True
    with pytest.raises(AllJointsLockedError) as info:
        ftqp.closed_form_batch(J, qd, mask)
    assert str(info.value) == "members [2] lock every joint: no healthy joint is left"


@pytest.mark.parametrize("m", [2, 4])
def test_the_result_types_and_quiet_floating_point(m):
    """``rank`` and ``n_healthy`` are integers and ``svd_route`` booleans (BatchResult); a jump whose squares
    overflow (Jacobians times ``2^600``) gives no floating-point warning."""
    rng = np.random.default_rng(110 + m)
    J, qd, mask = _mixed_stack(rng, 12, m, m + 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = ftqp.closed_form_batch(J * 2.0**600, qd, mask)
    assert res.rank.dtype.kind == "i" and res.n_healthy.dtype.kind == "i" and res.svd_route.dtype == bool
    assert np.isfinite(res.jump_norm).all() and res.jump_norm.max() > 2.0**600


def test_row_norms_at_the_ends_of_the_range_and_of_no_columns():
    """``row_norms`` against the norms worked out by hand: 1e+-200 entries (squares beyond the range), an
    infinite entry (inf, with no NaN and no warning), rows of zeros, and rows of no entries at all (0)."""
    x = np.array([[np.inf, 1.0], [1e-200, 1e-200], [1e200, -1e200], [0.0, 0.0], [3.0, 4.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        norms = batch.row_norms(x)
        empty = batch.row_norms(np.zeros((2, 0)))
    np.testing.assert_allclose(norms, [np.inf, np.sqrt(2.0) * 1e-200, np.sqrt(2.0) * 1e200, 0.0, 5.0], rtol=1e-15)
    np.testing.assert_array_equal(empty, [0.0, 0.0])

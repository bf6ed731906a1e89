"""``closed_form_batch(..., rtol=...)`` makes the rank decision of ``ftqp.closed_form(..., rtol=...)`` on every
member, whichever route the member takes. The reference: ``ftqp.closed_form`` member by member."""

from __future__ import annotations

import numpy as np
import pytest

import ftqp

EPS = np.finfo(float).eps
RTOLS = [None] + [10.0**-k for k in range(15, 1, -1)]


def _stack(rng, m: int, n: int, per_fault: int):
    """Members whose healthy block ``J_H`` has singular values built explicitly.

    The largest is 1, the smallest ``1 / cond`` with ``cond`` 1 or ``10^(c + 1/2)`` (c = 0..14), the others
    ``10^-(integer + 1/2)`` in between: every ratio to the largest is a factor ``sqrt(10)`` away from each
    power-of-ten ``rtol``, so the rank decision is not a rounding accident. Faults lock 1, 2 or 3 joints
    (three on six rows leave a skinny ``J_H``). Returns ``J``, ``qd``, ``mask`` and the members' ``cond``.
    """
    Js, qds, masks, conds = [], [], [], []
    for n_locked in (1, 2, 3):
        for c in [None, *range(15)]:
            for _ in range(per_fault):
                locked = rng.choice(n, n_locked, replace=False)
                healthy = np.setdiff1d(np.arange(n), locked)
                k = min(m, healthy.size)
                if c is None:
                    s = np.ones(k)
                else:
                    inner = rng.integers(0, c + 1, k - 2) if k > 2 else np.zeros(0, int)
                    s = np.concatenate(([1.0], 10.0 ** -(np.sort(inner) + 0.5), [10.0 ** -(c + 0.5)]))[:k]
                    if k == 1:
                        s = np.ones(1)
                U, _ = np.linalg.qr(rng.standard_normal((m, k)))
                V, _ = np.linalg.qr(rng.standard_normal((healthy.size, k)))
                J = rng.standard_normal((m, n)) * rng.uniform(0.1, 10.0)
                J[:, healthy] = (U * s) @ V.T
                mask = np.zeros(n, dtype=bool)
                mask[locked] = True
                Js.append(J)
                qds.append(rng.uniform(-1.0, 1.0, n))
                masks.append(mask)
                conds.append(s[0] / s[-1])
    return np.array(Js), np.array(qds), np.array(masks), np.array(conds)


@pytest.mark.parametrize("m", [3, 6])
def test_every_member_makes_the_scalar_rank_decision_at_every_rtol(m):
    """Seeded stacks (cond 1 to 3e14, faults of 1-3 joints on a 7-joint arm), ``rtol`` 1e-15 .. 1e-2 and the
    default: each member's rank and rank flag exactly, its ``u`` and jump to ``10 cond eps`` relative, as
    ``ftqp.closed_form`` with the same ``rtol``; members of moderate conditioning do take the right inverse."""
    rng = np.random.default_rng(2026 + m)
    n = 7
    J, qd, mask, conds = _stack(rng, m, n, per_fault=4)
    right_inverse_seen = 0
    for rtol in RTOLS:
        res = ftqp.closed_form_batch(J, qd, mask, rtol=rtol)
        right_inverse_seen += int((~res.svd_route).sum())
        for i in range(J.shape[0]):
            one = ftqp.closed_form(J[i], qd[i], np.flatnonzero(mask[i]).tolist(), rtol=rtol)
            where = f"member {i} cond {conds[i]:.1e} rtol {rtol}"
            assert res.rank[i] == one.rank, where
            assert bool(res.rank_deficient[i]) == one.rank_deficient, where
            # The kept part's conditioning bounds both answers' rounding errors.
            scale = max(np.linalg.norm(one.u), np.linalg.norm(one.lost_contribution))
            tol = 10.0 * conds[i] * EPS * scale
            np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=tol, err_msg=where)
            np.testing.assert_allclose(res.jump[i], one.jump, rtol=0, atol=tol, err_msg=where)
            assert abs(res.jump_norm[i] - one.jump_norm) <= tol, where
    # Without the right-inverse route the test would not test it.
    assert right_inverse_seen > 0


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_a_singular_value_just_below_rtol_is_dropped_on_a_well_conditioned_member(m):
    """``J_H`` with singular values 1 and 1e-4 (cond 1e4, well inside the right inverse's limit): at
    ``rtol = 1e-3`` the small one is dropped, at ``1e-5`` and by default it is kept, as in ``closed_form``."""
    rng = np.random.default_rng(m)
    n = m + 2
    U, _ = np.linalg.qr(rng.standard_normal((m, m)))
    V, _ = np.linalg.qr(rng.standard_normal((n - 1, m)))
    s = np.ones(m)
    s[-1] = 1e-4 if m > 1 else 1.0
    J = np.zeros((1, m, n))
    J[0, :, 1:] = (U * s) @ V.T
    J[0, :, 0] = rng.standard_normal(m)
    qd = rng.uniform(-1.0, 1.0, (1, n))
    mask = np.zeros((1, n), dtype=bool)
    mask[0, 0] = True
    for rtol, rank in ((1e-3, m - 1 if m > 1 else 1), (1e-5, m), (None, m)):
        res = ftqp.closed_form_batch(J, qd, mask, rtol=rtol)
        one = ftqp.closed_form(J[0], qd[0], [0], rtol=rtol)
        assert res.rank[0] == one.rank == rank, rtol
        # The small singular value (m > 1) is 10 rtol away at 1e-5: the right inverse answers; at 1e-3 the SVD.
        assert res.svd_route[0] == (rtol == 1e-3 and m > 1), rtol
        np.testing.assert_allclose(res.u[0], one.u, rtol=0, atol=1e-10 * np.linalg.norm(one.u))
        b_norm = np.linalg.norm(one.lost_contribution)
        assert res.jump_norm[0] == pytest.approx(one.jump_norm, rel=0, abs=1e-10 * b_norm)


def _bound(s: np.ndarray) -> float:
    """The documented bound on ``cond(G)`` of a ``J_z`` with singular values ``s``: ``tr (tr / (m-1))^(m-1) / det``."""
    lam = s**2
    tr = lam.sum()
    return tr * (tr / (len(s) - 1)) ** (len(s) - 1) / np.prod(lam)


def _smallest_for_bound(m: int, target: float) -> float:
    """The smallest singular value ``sigma`` (the others 1) whose bound is ``target``, by bisection on log(sigma)."""
    lo, hi = -20.0, 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        s = np.ones(m)
        s[-1] = 10.0**mid
        lo, hi = (mid, hi) if _bound(s) > target else (lo, mid)
    return 10.0 ** (0.5 * (lo + hi))


@pytest.mark.parametrize("m", [2, 3, 6])
@pytest.mark.parametrize("rtol", [1e-2, 1e-3, 1e-4, 1e-5, 1e-6])
def test_the_right_inverse_keeps_the_members_whose_bound_proves_full_rank_at_rtol(m, rtol):
    """Members built from their singular values (1, ..., 1, sigma), whose bound is known: at 0.5, 0.9, 1.1 and 2
    times ``min(COND_LIMIT, 1 / (2 rtol^2))`` they take the right inverse below it and the SVD above; and
    ``sigma = rtol / 1.1`` (dropped) and ``1.1 rtol`` (kept) have the rank ``closed_form`` gives them."""
    rng = np.random.default_rng(int(-np.log10(rtol)) * 10 + m)
    n = m + 1
    limit = min(ftqp.batch.COND_LIMIT, 0.5 / rtol**2)
    factors = (0.5, 0.9, 1.1, 2.0)
    sigmas = [_smallest_for_bound(m, f * limit) for f in factors] + [rtol / 1.1, 1.1 * rtol]
    J = np.zeros((len(sigmas), m, n))
    for i, sigma in enumerate(sigmas):
        U, _ = np.linalg.qr(rng.standard_normal((m, m)))
        V, _ = np.linalg.qr(rng.standard_normal((m, m)))
        s = np.ones(m)
        s[-1] = sigma
        J[i, :, 1:] = (U * s) @ V.T
        J[i, :, 0] = rng.standard_normal(m)
    qd = rng.uniform(-1.0, 1.0, (len(sigmas), n))
    mask = np.zeros((len(sigmas), n), dtype=bool)
    mask[:, 0] = True
    res = ftqp.closed_form_batch(J, qd, mask, rtol=rtol)
    assert res.svd_route[: len(factors)].tolist() == [f > 1 for f in factors]
    assert res.rank[len(factors) :].tolist() == [m - 1, m]
    for i in range(len(sigmas)):
        one = ftqp.closed_form(J[i], qd[i], [0], rtol=rtol)
        assert res.rank[i] == one.rank, i
        np.testing.assert_allclose(res.u[i], one.u, rtol=0, atol=1e-9 * np.linalg.norm(one.u), err_msg=str(i))

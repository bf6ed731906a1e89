"""ftqp/qp/batch_linalg.py's conditioning test against hand-worked values (docs/testing.md, "Mutation testing").

Diagonal Gram matrices ``diag(d)`` have every quantity of the test in closed form: ``lambda_min = min(d)``,
``tr(G) = sum(d)``, ``det(G) = prod(d)``, ``tr(G^{-1}) = sum(1 / d)``; the AM-GM bound
``cond(G) <= tr(G) (tr(G) / (p - 1))^(p - 1) / det(G)`` is attained (up to a factor ``p``) by
``diag(a, ..., a, eps)``.
"""

from __future__ import annotations

import math

import numpy as np

from ftqp.qp import batch_linalg
from ftqp.qp.linalg import GRAM_COND_LIMIT


def _diagonal_stack(d: list[list[float]], p: int) -> np.ndarray:
    G = np.zeros((p, p, len(d)))
    for c, values in enumerate(d):
        G[np.arange(p), np.arange(p), c] = values
    return G


def _reference(d: list[float], scale: float) -> tuple[float, float, float]:
    """``(lambda_min, the AM-GM lower bound of lambda_min, 1 / tr(G^{-1}))`` of ``diag(d)``, and the right side."""
    p, tr = len(d), math.fsum(d)
    if p == 1:
        am_gm = tr
    else:
        log_bound = math.log(tr) + (p - 1) * math.log(tr / (p - 1)) - math.fsum(map(math.log, d))
        am_gm = tr / (p * math.exp(log_bound))
    return am_gm, 1.0 / math.fsum(1.0 / x for x in d), max(tr, scale * scale)


def _cases(rng, p: int, count: int) -> tuple[list[list[float]], np.ndarray]:
    """Diagonals of three kinds: ``diag(a, ..., a, eps)`` of sizes 1e-3..1e3 and ratios ``eps / a`` across the
    limit; random entries; entries near 1 with ``scale^2 tr(G^{-1})`` near the limit (where the identity border's
    1 per entry counts). Scales 0, or up to 1e6 ``sqrt(tr(G))``."""
    d, scale = [], []
    for c in range(count):
        a = 10.0 ** rng.uniform(-3, 3)
        kind = c % 3
        if kind == 0:
            values = [a] * (p - 1) + [a * p / GRAM_COND_LIMIT * 10.0 ** rng.uniform(-1.0, 1.5)]
        elif kind == 1:
            values = (a * 10.0 ** rng.uniform(-11, 0, p)).tolist()
        else:
            values = (10.0 ** rng.uniform(-0.5, 0.5, p)).tolist()
        d.append(values)
        if kind == 2:
            inv_tr = math.fsum(1.0 / x for x in values)
            scale.append(math.sqrt(GRAM_COND_LIMIT / inv_tr) * 10.0 ** rng.uniform(-0.2, 0.2))
        else:
            scale.append(0.0 if c % 5 == 0 else math.sqrt(math.fsum(values)) * 10.0 ** rng.uniform(-1, 6))
    return d, np.array(scale)


def test_the_am_gm_test_is_sound_and_within_a_factor_p_on_diagonal_matrices():
    """cond_ok admits a member only if lambda_min GRAM_COND_LIMIT > max(tr, scale^2), and every member whose
    hand-worked AM-GM bound admits it by a margin; p = 1..6, sizes 1e-3..1e3."""
    rng = np.random.default_rng(10)
    for p in range(1, 7):
        d, scale = _cases(rng, p, 400)
        tr = np.array([math.fsum(x) for x in d])
        log_det = np.array([math.fsum(map(math.log, x)) for x in d])
        got = batch_linalg.cond_ok(tr, log_det, np.full(len(d), p), scale)
        ref = [_reference(x, s) for x, s in zip(d, scale, strict=True)]
        lam = np.array([min(x) for x in d])
        rhs = np.array([r[2] for r in ref])
        am_gm = np.array([r[0] for r in ref])
        assert not (got & ~(lam * GRAM_COND_LIMIT > rhs)).any(), p
        clear = np.abs(am_gm * GRAM_COND_LIMIT / rhs - 1.0) > 1e-9
        np.testing.assert_array_equal(got[clear], (am_gm * GRAM_COND_LIMIT > rhs)[clear], err_msg=str(p))
        assert got.any() and not got.all()


def test_the_second_test_admits_by_the_trace_of_the_inverse_and_ignores_the_identity_border():
    """well_conditioned on diagonal members whose AM-GM bound fails: admitted iff max(tr, scale^2) tr(G^{-1}) <
    GRAM_COND_LIMIT (hand-worked), the same with the block bordered by the identity, and never one whose
    lambda_min fails the criterion."""
    rng = np.random.default_rng(11)
    for p in range(1, 5):
        d, scale = _cases(rng, p, 400)
        ref = [_reference(x, s) for x, s in zip(d, scale, strict=True)]
        am_gm, inv, rhs = (np.array(col) for col in zip(*ref, strict=True))
        lam = np.array([min(x) for x in d])
        tr = np.array([math.fsum(x) for x in d])
        want = (am_gm * GRAM_COND_LIMIT > rhs) | (rhs / inv < GRAM_COND_LIMIT)
        clear = (np.abs(am_gm * GRAM_COND_LIMIT / rhs - 1.0) > 1e-9) & (np.abs(rhs / inv / GRAM_COND_LIMIT - 1) > 1e-9)
        assert p == 1 or (clear & want & ~(am_gm * GRAM_COND_LIMIT > rhs)).sum() > 20, p
        for border in (0, 1, 3):
            G = _diagonal_stack([x + [1.0] * border for x in d], p + border)
            L, ok, log_det = batch_linalg.cholesky(G)
            assert ok.all()
            extra = (np.full(len(d), border),) if border else ()  # the default: no border
            good = batch_linalg.well_conditioned(L, ok, log_det, np.full(len(d), p), scale, tr, *extra)
            np.testing.assert_array_equal(good[clear], want[clear], err_msg=f"p={p} border={border}")
            assert not (good & ~(lam * GRAM_COND_LIMIT > rhs)).any()


def test_a_zero_trace_fails_quietly():
    """A Gram matrix of zeros (a member whose healthy columns are all zero) fails the test without a
    floating-point warning (log 0, 0 / 0)."""
    tr, log_det, scale = np.zeros(3), np.zeros(3), np.zeros(3)
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        assert not batch_linalg.cond_ok(tr, log_det, np.array([1, 2, 3]), scale).any()
        G = np.zeros((3, 3, 2))
        L, ok, log_det = batch_linalg.cholesky(G)
        assert not ok.any()
        assert not batch_linalg.well_conditioned(L, ok, log_det, np.full(2, 3), np.zeros(2), np.zeros(2)).any()


def test_factors_of_one_and_two_rows():
    """p = 1 and 2: the factor, the solve and the inverse of hand-worked matrices."""
    G = np.empty((2, 2, 2))
    G[:, :, 0] = [[4.0, 2.0], [2.0, 5.0]]   # L = [[2, 0], [1, 2]]
    G[:, :, 1] = [[9.0, -3.0], [-3.0, 2.0]]  # L = [[3, 0], [-1, 1]]
    L, ok, log_det = batch_linalg.cholesky(G)
    np.testing.assert_array_equal(L[:, :, 0], [[2.0, 0.0], [1.0, 2.0]])
    np.testing.assert_array_equal(L[:, :, 1], [[3.0, 0.0], [-1.0, 1.0]])
    assert ok.all()
    np.testing.assert_allclose(log_det, np.log([16.0, 9.0]), rtol=1e-15)
    np.testing.assert_allclose(batch_linalg.inverse(L)[:, :, 0], [[5 / 16, -2 / 16], [-2 / 16, 4 / 16]], rtol=1e-15)
    y = batch_linalg.cholesky_solve(L, np.array([[8.0, 6.0], [12.0, -1.0]]))  # G [1, 2] and G [1, 1]
    np.testing.assert_allclose(y, [[1.0, 1.0], [2.0, 1.0]], rtol=1e-15)
    one = np.full((1, 1, 1), 4.0)
    L1, ok1, log_det1 = batch_linalg.cholesky(one)
    assert L1[0, 0, 0] == 2.0 and ok1[0] and math.isclose(log_det1[0], math.log(4.0))
    assert batch_linalg.triangular_inverse(L1)[0, 0, 0] == 0.5

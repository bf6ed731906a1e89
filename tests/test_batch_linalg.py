"""ftqp/qp/batch_linalg.py: the structure-of-arrays factorisations against numpy, member by member."""

from __future__ import annotations

import numpy as np

from ftqp.qp import batch_closed_form, batch_linalg
from ftqp.qp.linalg import GRAM_COND_LIMIT


def _spd_stack(rng, p: int, C: int, cond: np.ndarray) -> np.ndarray:
    """(p, p, C) symmetric positive definite matrices with the given condition numbers (eigenvalues 1..1/cond)."""
    G = np.empty((p, p, C))
    for c in range(C):
        Q, _ = np.linalg.qr(rng.standard_normal((p, p)))
        lam = np.geomspace(1.0, 1.0 / cond[c], p)
        G[:, :, c] = (Q * lam) @ Q.T
    return G


def test_factor_solve_and_inverse_against_numpy():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 7, 50))
    G = batch_linalg.gram(A, rows=True)
    np.testing.assert_allclose(G.transpose(2, 0, 1), A.transpose(2, 0, 1) @ A.transpose(2, 1, 0), rtol=1e-13)
    L, ok, log_det = batch_linalg.cholesky(G)
    assert ok.all()
    np.testing.assert_allclose(log_det, np.linalg.slogdet(G.transpose(2, 0, 1))[1], rtol=1e-12)
    r = rng.standard_normal((6, 50))
    ref = np.linalg.solve(G.transpose(2, 0, 1), r.T[..., None])[..., 0]
    np.testing.assert_allclose(batch_linalg.cholesky_solve(L, r).T, ref, rtol=1e-10)
    np.testing.assert_allclose(batch_linalg.inverse(L).transpose(2, 0, 1), np.linalg.inv(G.transpose(2, 0, 1)),
                               rtol=1e-10, atol=1e-12)


def test_the_conditioning_test_admits_what_the_am_gm_bound_leaves_out_and_nothing_worse():
    """Condition numbers 1e2..1e12 on 6 x 6 matrices: every admitted member provably has
    lambda_min > tr(G) / GRAM_COND_LIMIT (eigvalsh), members with cond below 1e9 are all admitted (the
    AM-GM bound alone leaves many of them out), and none with cond above 1e10."""
    rng = np.random.default_rng(1)
    cond = 10.0 ** rng.uniform(2, 12, 400)
    G = _spd_stack(rng, 6, 400, cond)
    L, ok, log_det = batch_linalg.cholesky(G)
    tr, p, scale = np.einsum("iic->c", G), np.full(400, 6), np.zeros(400)
    am_gm = ok & batch_linalg.cond_ok(tr, log_det, p, scale)
    good = batch_linalg.well_conditioned(L, ok, log_det, p, scale, tr)
    lam_min = np.linalg.eigvalsh(G.transpose(2, 0, 1))[:, 0]
    assert (lam_min[good] * GRAM_COND_LIMIT > tr[good]).all()
    assert good[cond < 1e9].all() and not good[cond > 1e10].any()
    assert (good & ~am_gm).sum() > 50 and not (am_gm & ~good).any()


def test_bordered_matrices_get_the_verdict_of_their_block():
    """A k x k Gram matrix bordered by the identity (the skinny faces): the same verdict as the block alone."""
    rng = np.random.default_rng(2)
    cond = 10.0 ** rng.uniform(2, 12, 200)
    block = _spd_stack(rng, 4, 200, cond)
    G = np.zeros((6, 6, 200))
    G[:4, :4] = block
    G[4, 4] = G[5, 5] = 1.0
    verdicts = []
    for M, bordered in ((block, 0), (G, 2)):
        L, ok, log_det = batch_linalg.cholesky(M)
        tr = np.einsum("iic->c", block)
        verdicts.append(batch_linalg.well_conditioned(L, ok, log_det, np.full(200, 4), np.zeros(200), tr, bordered))
    np.testing.assert_array_equal(verdicts[0], verdicts[1])
    assert verdicts[0].any() and not verdicts[0].all()


def test_taking_members_keeps_the_layout():
    a = np.arange(6 * 7 * 100, dtype=float).reshape(6, 7, 100)
    cols = np.array([3, 10, 11, 50])
    for idx in (cols, np.isin(np.arange(100), cols)):
        out = batch_linalg.take(a, idx)
        assert out.flags["C_CONTIGUOUS"]
        np.testing.assert_array_equal(out, a[..., cols])


def test_the_soa_closed_form_is_pinv_times_b():
    """Random 6-row faults with one locked column, some near-singular: pinv(J_H) b of numpy."""
    rng = np.random.default_rng(3)
    C = 300
    J = rng.standard_normal((6, 7, C))
    J[:, 1, :50] = J[:, 2, :50] + 1e-3 * rng.standard_normal((6, 50))   # cond(J_H J_H^T) near 1e8..1e10
    healthy = np.ones((7, C), dtype=bool)
    healthy[rng.integers(0, 7, C), np.arange(C)] = False
    J *= healthy
    b = rng.standard_normal((6, C))
    u = batch_closed_form.soa_closed_form(J, b, healthy, np.sqrt(np.einsum("mnc,mnc->c", J, J)))
    ref = np.einsum("cnm,cm->cn", np.linalg.pinv(J.transpose(2, 0, 1)), b.T)
    scale = np.abs(ref).max(axis=1, keepdims=True)
    np.testing.assert_allclose(u.T / scale, ref / scale, rtol=0, atol=1e-9)

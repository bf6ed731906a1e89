"""Behaviours of ftqp/qp/linalg.py (``Face``, ``_well_conditioned``) that a mutmut run found untested.

The references: numpy's SVD and ``matrix_rank``, ridge solutions written from a known SVD
(``J = U diag(s) V^T`` built from orthogonal factors), ``numpy.linalg.eigvalsh``, and the AM-GM bound of
``_well_conditioned``'s docstring evaluated with ``numpy.linalg.slogdet``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg.lapack import dpotrf

from ftqp.qp.linalg import GRAM_COND_LIMIT, Face, _well_conditioned

_EPS = np.finfo(float).eps


def _with_singular_values(rng, m: int, k: int, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(J, U_r, V_r)`` with ``J = U_r diag(s) V_r^T`` for random orthogonal factors."""
    U = np.linalg.qr(rng.standard_normal((m, m)))[0][:, : len(s)]
    V = np.linalg.qr(rng.standard_normal((k, k)))[0][:, : len(s)]
    return (U * np.asarray(s)) @ V.T, U, V


def _ridge(U, s, V, r, lam):
    """``(J^T J + lam I)^{-1} J^T r`` from the SVD: ``V diag(s / (s^2 + lam)) U^T r``."""
    s = np.asarray(s)
    weight = s / (s**2 + lam)
    return V @ ((U.T @ r) * (weight if r.ndim == 1 else weight[:, None]))


# ---------------------------------------------------------------- _well_conditioned


def _spd(rng, p: int, cond: float) -> np.ndarray:
    Q = np.linalg.qr(rng.standard_normal((p, p)))[0]
    lam = np.geomspace(1.0, 1.0 / cond, p) * 10.0 ** rng.uniform(-3, 3)
    return (Q * lam) @ Q.T


def _documented_bound(G: np.ndarray, scale: float) -> float:
    """``lower GRAM_COND_LIMIT / max(tr, scale^2)`` with the docstring's ``lower = tr / (p cond_bound)``,
    ``cond_bound = tr (tr / (p - 1))^(p - 1) / det`` (1 for p = 1): the test is ``> 1``."""
    p, tr = G.shape[0], float(np.trace(G))
    if p == 1:
        lower = tr
    else:
        log_det = np.linalg.slogdet(G)[1]
        lower = tr / (p * math.exp(math.log(tr) + (p - 1) * math.log(tr / (p - 1)) - log_det))
    return lower * GRAM_COND_LIMIT / max(tr, scale * scale)


def test_well_conditioned_is_the_am_gm_bound_and_never_wrong():
    rng = np.random.default_rng(7)
    outcomes = {True: 0, False: 0}
    for trial in range(600):
        p = int(rng.integers(1, 7))
        G = _spd(rng, p, 10.0 ** rng.uniform(0, 12))
        tr = float(np.trace(G))
        scale = [0.0, math.sqrt(tr) * 10.0 ** rng.uniform(-1, 6)][trial % 2]
        L, info = dpotrf(G, lower=1)
        assert info == 0
        ratio = _documented_bound(G, scale)
        if abs(ratio - 1.0) < 1e-6:
            continue  # a tie up to the rounding of the two evaluations
        answer = _well_conditioned(G, L, scale)
        assert answer == (ratio > 1.0), (p, ratio)
        if answer:  # what the Cholesky route relies on
            assert np.linalg.eigvalsh(G).min() > max(tr, scale * scale) / GRAM_COND_LIMIT
        outcomes[answer] += 1
    assert min(outcomes.values()) > 100  # both answers, on both sides of the limit


# ---------------------------------------------------------------- Face: ranks and routes


@pytest.mark.parametrize(("m", "k"), [(2, 5), (3, 3), (5, 2)])
def test_rank_is_numpys_relative_to_the_scale_given(m, k):
    rng = np.random.default_rng(m + 10 * k)
    for r in range(min(m, k) + 1):
        J = rng.standard_normal((m, r)) @ rng.standard_normal((r, k))  # rank r: the rest is rounding
        for unit in (1e-20, 1.0, 1e20):
            face = Face(J * unit)  # scale 0: relative to J_F alone, at any unit
            assert face.rank == np.linalg.matrix_rank(J * unit) == r, (r, unit)
            assert face.full_row_rank == (r == m)
            face = Face(J * unit, scale=np.linalg.norm(J) * unit)
            assert face.rank == r, (r, unit)
            np.testing.assert_allclose(face.solve(np.ones(m) * unit), np.linalg.pinv(J * unit) @ np.ones(m) * unit,
                                       rtol=1e-8, atol=1e-10)
    # Relative to the scale, not to J_F: a column of size 1e-17 next to a reduced Jacobian of size 1.
    tiny = np.full((m, 1), 1e-17)
    assert Face(tiny).rank == 1
    assert Face(tiny, scale=1.0).rank == 0
    np.testing.assert_array_equal(Face(tiny, scale=1.0).solve(np.ones(m)), [0.0])


def test_an_empty_or_zero_face():
    empty = Face(np.zeros((3, 0)), scale=1.0)
    assert (empty.rank, empty.full_row_rank) == (0, False)
    assert empty.solve(np.ones(3)).shape == (0,) and empty.solve(np.ones((3, 2))).shape == (0, 2)
    np.testing.assert_array_equal(empty.dual(np.zeros(0)), np.zeros(3))
    for shape in ((2, 3), (3, 3), (3, 2)):
        zero = Face(np.zeros(shape))  # every singular value is 0, and so is the tolerance
        assert zero.rank == 0
        np.testing.assert_array_equal(zero.solve(np.ones(shape[0])), np.zeros(shape[1]))


def test_the_cholesky_route_has_full_row_rank():
    rng = np.random.default_rng(4)
    J = rng.standard_normal((3, 6))
    face = Face(J, scale=np.linalg.norm(J))
    assert face.chol is not None  # the route under test
    assert (face.rank, face.full_row_rank) == (3, True)


# ---------------------------------------------------------------- Face: the weighted faces (lam > 0)


@pytest.mark.parametrize(("m", "k"), [(3, 5), (5, 3)])
def test_weighted_faces_are_refined_to_near_rounding(m, k):
    """``cond(J_F^T J_F + lam I)`` about 5e9: one Cholesky solve is good to about 1e-7, refined to about 1e-11."""
    rng = np.random.default_rng(m)
    for _ in range(10):
        s = np.geomspace(1.0, 1e-5, min(m, k))
        J, U, V = _with_singular_values(rng, m, k, s)
        r, lam = rng.standard_normal(m), 1e-10
        face = Face(J, lam, np.linalg.norm(J))
        assert face.chol is not None
        ref = _ridge(U, s, V, r, lam)
        assert np.linalg.norm(face.solve(r) - ref) <= 1e-9 * np.linalg.norm(ref)


def test_weighted_faces_that_cholesky_refuses_take_the_svd():
    """``lam`` at the rounding of ``||J_F||^2`` next to a singular value ``1e-9``: ``G + lam I`` may fail Cholesky,
    and the SVD's ridge ``V diag(s / (s^2 + lam)) U^T r`` must then weigh that direction by ``lam`` exactly."""
    svd_route = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        for m, k in ((2, 3), (3, 2), (2, 2)):
            s = [1.0, 1e-9]
            J, U, V = _with_singular_values(rng, m, k, s)
            face = Face(J, 1e-18, np.linalg.norm(J))
            if face.chol is not None:
                continue  # Cholesky succeeded on a Gram matrix of condition 5e17: not this route
            svd_route += 1
            r = rng.standard_normal(m)
            ref = _ridge(U, s, V, r, 1e-18)  # s / (s^2 + lam) = 5e8 along the small direction
            np.testing.assert_allclose(face.solve(r), ref, rtol=1e-5)
            R = rng.standard_normal((m, 2))
            np.testing.assert_allclose(face.solve(R), _ridge(U, s, V, R, 1e-18), rtol=1e-5)
    assert svd_route >= 10


# ---------------------------------------------------------------- Face.solution_dual


def test_solution_dual_is_the_dual_of_the_last_vector_solve():
    """The multipliers' sequence: the face's optimum (a vector), then ``P = pinv(J_F) J_A`` (a matrix), then
    ``solution_dual(u_F) = pinv(J_F)^T u_F``, on both routes."""
    rng = np.random.default_rng(2)
    for m, k in ((2, 5), (3, 3), (4, 2)):
        J = rng.standard_normal((m, k))
        face = Face(J, scale=np.linalg.norm(J))
        u_F = face.solve(rng.standard_normal(m))
        face.solve(rng.standard_normal((m, 3)))
        np.testing.assert_allclose(face.solution_dual(u_F), np.linalg.pinv(J).T @ u_F, rtol=1e-10, atol=1e-13)

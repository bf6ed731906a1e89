"""The hot path's short-vector branches (issue 14) against the numpy code they stand in for, and the references.

Up to ``multipliers.SMALL`` entries, maxima, box tests and the active-set guess are taken on Python floats,
and a face with one free column is factorised without LAPACK's SVD. Each is checked here against the
numpy branch it replaces (forced by setting ``SMALL`` to 0), and the whole solve against brute force and
the KKT certificate, on well-conditioned, ill-conditioned and badly scaled problems.
"""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import Limits
from ftqp._validation import as_float_array
from ftqp.errors import NonFiniteError
from ftqp.qp import activeset, kkt, multipliers
from ftqp.qp.linalg import Face

from .reference import brute_force


def _vectors(rng, count=300):
    for _ in range(count):
        h = int(rng.integers(1, 12))
        scale = 10.0 ** rng.uniform(-8, 8)
        u = rng.standard_normal(h) * scale
        lb = -np.abs(rng.standard_normal(h)) * scale
        ub = np.abs(rng.standard_normal(h)) * scale
        # Entries on, within tolerance of, and beyond a bound; an infinite bound.
        on = rng.random(h) < 0.3
        u[on] = ub[on] * (1 + rng.choice([0.0, 1e-9, -1e-9, 1e-5], on.sum()))
        lb[rng.random(h) < 0.1] = -np.inf
        yield u, lb, ub


def _branches(fn, *args, monkeypatch):
    small = fn(*args)
    with monkeypatch.context() as m:
        m.setattr(multipliers, "SMALL", 0)
        m.setattr(activeset, "SMALL", 0)
        large = fn(*args)
    return small, large


def test_maxima_and_all_equal_numpy(monkeypatch):
    rng = np.random.default_rng(1)
    for u, _, _ in _vectors(rng):
        assert multipliers._amax(u) == float(np.max(u))
        assert multipliers._amin(u) == float(np.min(u))
        assert multipliers._max_abs(u) == float(np.max(np.abs(u)))
        mask = u > 0
        assert multipliers._all(mask) is bool(mask.all())
        assert _branches(multipliers._amax, u, monkeypatch=monkeypatch) == (float(np.max(u)),) * 2
    assert multipliers._all(np.zeros(0, dtype=bool)) is True


def test_guess_active_and_box_test_equal_the_numpy_branch(monkeypatch):
    rng = np.random.default_rng(2)
    for u, lb, ub in _vectors(rng):
        small, large = _branches(activeset.guess_active, u, lb, ub, monkeypatch=monkeypatch)
        assert small.dtype == large.dtype == np.int8
        assert small.tolist() == large.tolist()
        # The reference: the docstring's rule, entry by entry.
        tol = activeset.GUESS_RTOL * (1 + np.max(np.abs(u)))
        rule = [int(x >= h - tol) - int(x <= lo + tol) for x, lo, h in zip(u, lb, ub, strict=True)]
        # Near both bounds (a box narrower than the tolerance): the nearer bound is held.
        rule = [r if not (x >= h - tol and x <= lo + tol) else (1 if h - x < x - lo else -1)
                for r, x, lo, h in zip(rule, u, lb, ub, strict=True)]
        assert small.tolist() == rule
        pr = activeset._Problem(np.ones((1, u.shape[0])), np.ones(1), lb, ub, 0.0)
        small, large = _branches(activeset._leaves_box, u, pr, monkeypatch=monkeypatch)
        tol = activeset.FEAS_RTOL * (1 + np.max(np.abs(u)))
        assert small is large is bool(np.any(lb - u > tol) or np.any(u - ub > tol))


def test_finite_check_of_small_arrays():
    for bad in (np.nan, np.inf, -np.inf):
        J = np.ones((3, 7))
        J[1, 4] = bad
        with pytest.raises(NonFiniteError):
            as_float_array(J, "J", 2)
    # Finite entries whose sum overflows are finite: the entrywise check decides.
    huge = np.full((3, 7), 1.7e308)
    assert as_float_array(huge, "J", 2) is huge
    assert as_float_array(np.zeros(0), "qd", 1).shape == (0,)


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_one_free_column_is_the_pseudo_inverse(m):
    rng = np.random.default_rng(m)
    for norm in (1.0, 1e-6, 1e-14, 1e-17, 0.0, 1e150):
        j = rng.standard_normal((m, 1))
        j *= norm / np.linalg.norm(j) if norm else 0.0
        for scale in (0.0, 1.0):
            face = Face(j, 0.0, scale)
            # The reference: numpy's pinv with the same rank rule (relative to max(||j||, scale)).
            rank = int(np.linalg.norm(j) > max(m, 1) * np.finfo(float).eps * max(np.linalg.norm(j), scale))
            assert face.rank == rank
            pinv = np.linalg.pinv(j) if rank else np.zeros((1, m))
            r, R = rng.standard_normal(m), rng.standard_normal((m, 3))
            tol = 1e-13 * max(1.0, np.abs(pinv).max())
            np.testing.assert_allclose(face.solve(r), pinv @ r, rtol=1e-13, atol=tol)
            np.testing.assert_allclose(face.solve(R), pinv @ R, rtol=1e-13, atol=tol)
            np.testing.assert_allclose(face.dual(np.array([0.3])), pinv.T @ [0.3], rtol=1e-13, atol=tol)
            assert face.full_row_rank is (rank == m)


def _problems(rng, count):
    """Small random faults: well-conditioned, ill-conditioned (singular values to 1e-9) and badly scaled."""
    for _ in range(count):
        m, n = int(rng.integers(1, 4)), int(rng.integers(3, 7))
        U = np.linalg.qr(rng.standard_normal((m, m)))[0]
        V = np.linalg.qr(rng.standard_normal((n, n)))[0][:, :m]
        s = np.geomspace(1.0, 10.0 ** -rng.choice([0, 4, 9]), m)
        J = (U * s) @ V.T * 10.0 ** rng.uniform(-6, 6)
        qd = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3)
        locked = [int(rng.integers(n))]
        u_cf = ftqp.closed_form(J, qd, locked).u
        dqd = np.full(n, rng.uniform(0.05, 0.9) * np.abs(u_cf).max() + 1e-300)
        yield J, qd, locked, Limits(dqd_max=dqd)


def test_solve_is_certified_and_equals_brute_force_and_the_numpy_branch(monkeypatch):
    rng = np.random.default_rng(14)
    for J, qd, locked, limits in _problems(rng, 60):
        res = ftqp.solve(J, qd, locked, limits, solver="daqp")
        assert res.certified
        prob = res.problem
        u_H = res.u[list(prob.healthy)]
        # The benchmark's success test accepts it too (it refused problems 21 and 45, at cond(J_H) 1.4e9).
        assert kkt.certify(prob.J_H, prob.b, prob.lb, prob.ub, u_H).certified
        ref = brute_force(prob.J_H, prob.b, prob.lb, prob.ub)
        assert res.jump_norm <= ref.jump + 1e-9 * (np.linalg.norm(prob.b) + ref.jump)
        # The size of a correction: the reference's, or the velocity scale ||b|| / ||J_H|| if that is ~0.
        scale = np.abs(ref.u).max() + np.linalg.norm(prob.b) / np.linalg.norm(prob.J_H)
        if np.linalg.cond(prob.J_H) < 1e6:
            # Beyond, a jump of 1e-9 ||b|| is within rounding of zero and the minimisers' set is ill-determined.
            assert np.abs(u_H - ref.u).max() <= 1e-6 * scale
        with monkeypatch.context() as m:
            m.setattr(multipliers, "SMALL", 0)
            m.setattr(activeset, "SMALL", 0)
            other = ftqp.solve(J, qd, locked, limits, solver="daqp")
        assert other.certified
        assert np.abs(other.u - res.u).max() <= 1e-9 * scale

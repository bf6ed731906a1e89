"""Behaviours of ftqp/qp/problem.py that a mutmut run found untested (docs/testing.md, "Mutation testing").

The references: the formulation of docs/qp.md (and the module docstring) written out entry by entry, the
rule of ``QPProblem.active`` worked out by hand, and the documented text and file formats.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import ftqp
from ftqp.errors import InputError, LimitsError, NonFiniteError, ShapeError
from ftqp.qp import problem


@pytest.fixture(autouse=True)
def cold_caches(monkeypatch):
    """Empty caches for each test: filled by an earlier test, they would hide what building their entries does."""
    monkeypatch.setattr(problem, "_STAGE1_CACHE", {})
    monkeypatch.setattr(problem, "_INDEX_CACHE", {})


def _fault(m: int, n: int, locked, seed: int = 0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((m, n)), rng.uniform(-1.0, 1.0, n), list(locked)


# ---------------------------------------------------------------- the stages, entry by entry


@pytest.mark.parametrize(("m", "n", "locked"), [(3, 6, [1]), (3, 4, [0]), (4, 3, [2]), (2, 5, [0, 4])])
@pytest.mark.parametrize("method", ["lexicographic", "weighted"])
def test_stage1_is_the_documented_qp_entry_by_entry(m, n, locked, method):
    J, qd, locked = _fault(m, n, locked)
    lim = ftqp.Limits(dqd_max=np.linspace(0.1, 0.4, n))
    lam = 2.5e-3 if method == "weighted" else None
    H = [k for k in range(n) if k not in locked]
    h = len(H)
    lb, ub = lim.bounds(qd, H)
    for _ in range(2):  # built, then from the cached constants
        prob = ftqp.build(J, qd, locked, lim, method=method, lam=lam)
        p1 = prob.stage1
        weight = 0.0 if lam is None else lam
        P = np.zeros((h + m, h + m))
        for i in range(h):
            P[i, i] = weight
        for i in range(h, h + m):
            P[i, i] = 1.0
        A = np.zeros((m, h + m))
        A[:, :h] = J[:, H]
        for i in range(m):
            A[i, h + i] = -1.0
        np.testing.assert_array_equal(p1.P, P)
        np.testing.assert_array_equal(p1.q, np.zeros(h + m))
        np.testing.assert_array_equal(p1.A, A)
        np.testing.assert_allclose(p1.b, J[:, locked] @ qd[locked], rtol=1e-15, atol=0)
        np.testing.assert_array_equal(p1.lb, np.concatenate([lb, np.full(m, -np.inf)]))
        np.testing.assert_array_equal(p1.ub, np.concatenate([ub, np.full(m, np.inf)]))
        assert p1.G is None and p1.h is None
        # The solver may write into what it receives: the next problem must not see it.
        for arr in (p1.P, p1.q, p1.A, p1.lb, p1.ub):
            arr[...] = 7.0


def test_stage1_problem_takes_integer_data_as_floats():
    p1 = problem.stage1_problem(np.array([[1, 2, 3]]), np.array([4]), np.array([-1.0, -1, -1]), np.ones(3))
    assert p1.b.dtype == np.float64 and p1.A.dtype == np.float64
    np.testing.assert_array_equal(p1.b, [4.0])


def test_stage2_is_built_from_u1_clipped_into_the_box():
    J, qd, locked = _fault(2, 4, [3])
    lim = ftqp.Limits(dqd_max=np.array([0.1, 0.2, 0.3, 0.4]))
    prob = ftqp.build(J, qd, locked, lim)
    u1 = [1, -1, 0]  # integers, two of them outside the box
    p2 = prob.stage2(u1)
    np.testing.assert_array_equal(p2.b, prob.J_H @ np.array([0.1, -0.2, 0.0]))
    np.testing.assert_array_equal(p2.P, np.eye(3))
    np.testing.assert_array_equal(p2.A, prob.J_H)
    np.testing.assert_array_equal(p2.lb, prob.lb)
    np.testing.assert_array_equal(p2.ub, prob.ub)


def test_stage2_refuses_what_is_not_a_stage1_answer():
    J, qd, locked = _fault(2, 4, [3])
    prob = ftqp.build(J, qd, locked)
    with pytest.raises(ShapeError, match="u1 must have length 3, got 4"):
        prob.stage2(np.zeros(4))
    with pytest.raises(ShapeError, match="u1"):
        prob.stage2(["a", "b", "c"])
    with pytest.raises(NonFiniteError, match="u1"):
        prob.stage2([0.0, np.nan, 0.0])
    weighted = ftqp.build(J, qd, locked, method="weighted")
    with pytest.raises(InputError, match=r"^stage2 exists only for method='lexicographic'$"):
        weighted.stage2(np.zeros(3))
    assert prob.stages() == 2 and weighted.stages() == 1


# ---------------------------------------------------------------- index arrays


def test_joint_index_is_cached_per_fault_and_read_only():
    H, L = problem.joint_index(6, (1, 4), (0, 2, 3, 5))
    assert H.dtype == np.intp and L.dtype == np.intp
    np.testing.assert_array_equal(H, [0, 2, 3, 5])
    np.testing.assert_array_equal(L, [1, 4])
    with pytest.raises(ValueError):
        H[0] = 1
    again = problem.joint_index(6, (1, 4), (0, 2, 3, 5))
    assert again[0] is H and again[1] is L
    other_H, other_L = problem.joint_index(6, (2,), (0, 1, 3, 4, 5))
    np.testing.assert_array_equal(other_H, [0, 1, 3, 4, 5])
    np.testing.assert_array_equal(other_L, [2])
    prob = ftqp.build(*_fault(3, 6, [1, 4]))
    np.testing.assert_array_equal(prob.index[0], H)
    np.testing.assert_array_equal(prob.full(np.array([1.0, 2.0, 3.0, 4.0])), [1.0, 0.0, 2.0, 3.0, 0.0, 4.0])


# ---------------------------------------------------------------- the bound a joint sits on


def test_active_follows_its_rule():
    """``+1`` where ``u >= ub - rtol (1 + |ub|)``, ``-1`` where ``u <= lb + rtol (1 + |lb|)``, never on an infinite
    bound; the default ``rtol`` is 1e-9."""
    J, qd, _ = _fault(2, 8, [7])
    lb = np.array([0.0, 0.0, 0.0, 0.0, -1e6, -1e6, -np.inf])
    ub = np.array([1.0, 1.0, 1.0, 1.0, 1e6, 1e6, np.inf])
    prob = problem._make(J, qd, (7,), tuple(range(7)), lb, ub, "lexicographic", 0.0)
    tol_1 = 2e-9  # 1e-9 (1 + 1) at ub = 1, 1e-9 (1 + 0) at lb = 0
    tol_big = 1e-9 * (1.0 + 1e6)
    u = np.array([1.0 - 0.9 * tol_1, 1.0 - 1.1 * tol_1, 0.9e-9, 1.1e-9,
                  1e6 - 0.9 * tol_big, -1e6 + 1.1 * tol_big, 1e308])
    np.testing.assert_array_equal(prob.active(u), [1, 0, -1, 0, 1, 0, 0])
    np.testing.assert_array_equal(prob.active(np.array([0.5, 1.0, 0.0, 1.001, 1e6, -1e6, -1e308])),
                                  [0, 1, -1, 1, 1, -1, 0])
    np.testing.assert_array_equal(prob.active(u, rtol=1e-6), [1, 1, -1, -1, 1, -1, 0])


# ---------------------------------------------------------------- text


def test_repr_names_method_size_fault_and_finite_bounds():
    J, qd, locked = _fault(3, 5, [1])
    lim = ftqp.Limits(dqd_max=np.array([0.1, 0.2, np.inf, 0.3, np.inf]))
    assert repr(ftqp.build(J, qd, locked, lim)) == (
        "QPProblem(method='lexicographic', n=5, locked=[1], J_H=3x4, finite bounds=4)")
    assert repr(ftqp.build(J, qd, locked, method="weighted", lam=0.25)) == (
        "QPProblem(method='weighted', n=5, locked=[1], J_H=3x4, finite bounds=0, lam=0.25)")


@pytest.mark.parametrize(("m", "n", "shape"), [(3, 6, "fat"), (3, 4, "square"), (4, 3, "skinny")])
@pytest.mark.parametrize("method", ["lexicographic", "weighted"])
def test_summary_is_the_documented_text(m, n, shape, method):
    J, qd, _ = _fault(m, n, [0])
    lim = ftqp.Limits(dqd_max=np.arange(1, n + 1) * 0.125)
    lam = 0.5 if method == "weighted" else None
    prob = ftqp.build(J, qd, [0], lim, method=method, lam=lam)
    h = n - 1
    b_norm = abs(qd[0]) * np.linalg.norm(J[:, 0])
    head = f"ftqp QP ({method}{', lam=0.5' if lam else ''}): {n} joints, locked [1] (1-based), " \
           f"J_H {m} x {h} ({shape}), ||b|| = {b_norm:.6g}"
    stage1 = "  stage 1: min 1/2||w||^2" + (" + 0.5/2||u||^2" if lam else "") + \
             f"  s.t. J_H u - w = b, lb <= u <= ub   ({h + m} variables, {m} equalities)"
    lines = [head, stage1]
    if not lam:
        lines.append(f"  stage 2: min 1/2||u||^2  s.t. J_H u = J_H u1, lb <= u <= ub   ({h} variables)")
    lines.append("  joint        lb (rad/s)       ub (rad/s)")
    for k in range(1, n):
        d = (k + 1) * 0.125
        lines.append(f"  {k + 1:5d} {-d:16.6g} {d:16.6g}")
    assert prob.summary() == "\n".join(lines)


# ---------------------------------------------------------------- files


def test_save_names_the_file_it_wrote_and_load_rebuilds_the_weighted_problem(tmp_path):
    J, qd, locked = _fault(3, 5, [1, 3])
    prob = ftqp.build(J, qd, locked, ftqp.Limits(dqd_max=np.full(5, 0.2)), method="weighted", lam=0.125)
    path = prob.save(tmp_path / "fault")
    assert path == tmp_path / "fault.npz" and path.is_file()
    assert prob.save(tmp_path / "other.npz") == tmp_path / "other.npz"
    back = ftqp.QPProblem.load(path)
    assert back.method == "weighted" and back.lam == 0.125 and back.locked == (1, 3)
    np.testing.assert_array_equal(back.stage1.P, prob.stage1.P)
    np.testing.assert_array_equal(back.lb, prob.lb)
    with np.load(path) as data:
        assert data["locked"].dtype.kind == "i"


def test_a_problem_with_no_locked_joint_saves_integer_indices(tmp_path):
    prob = ftqp.build(np.eye(2, 3), np.ones(3), [])
    path = prob.save(tmp_path / "none.npz")
    with np.load(path) as data:
        assert data["locked"].dtype.kind == "i" and data["locked"].size == 0
    back = ftqp.QPProblem.load(path)
    assert back.locked == () and back.lam == 0.0 and back.method == "lexicographic"


def test_load_refuses_files_that_save_did_not_write(tmp_path):
    J, qd, locked = _fault(2, 3, [0])
    prob = ftqp.build(J, qd, locked)
    arrays = {"J": J, "qd": qd, "locked": np.array([0]), "lb": prob.lb, "ub": prob.ub, "lam": np.array(0.0)}
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(InputError, match=r"^cannot load a QPProblem from .*missing\.npz: .method is not a file in "
                                         r"the archive.$"):
        ftqp.QPProblem.load(tmp_path / "missing.npz")
    # An object array can only be read by unpickling it, which could run any code: refused.
    np.savez(tmp_path / "pickled.npz", method=np.array(["lexicographic"], dtype=object), **arrays)
    with pytest.raises(InputError, match=r"pickled\.npz"):
        ftqp.QPProblem.load(tmp_path / "pickled.npz")


# ---------------------------------------------------------------- building


def test_build_checks_method_lam_and_limits():
    J, qd, locked = _fault(2, 3, [0])
    assert ftqp.build(J, qd, locked, method="weighted").lam == problem.DEFAULT_LAM == 1e-6
    np.testing.assert_array_equal(np.diag(ftqp.build(J, qd, locked, method="weighted").stage1.P)[:2], 1e-6)
    with pytest.raises(InputError, match=r"^lam is the weight of the weighted method; method='lexicographic' takes no"):
        ftqp.build(J, qd, locked, lam=1e-3)
    with pytest.raises(LimitsError, match=r"limits must be an ftqp\.Limits, got dict"):
        ftqp.build(J, qd, locked, {"dqd_max": 1.0})


def test_build_time_is_the_time_build_took():
    J, qd, locked = _fault(3, 7, [2])
    t0 = time.perf_counter()
    prob = ftqp.build(J, qd, locked, ftqp.Limits(dqd_max=np.full(7, 0.1)))
    elapsed = time.perf_counter() - t0
    assert 0.0 < prob.build_time <= elapsed


def test_the_problem_arrays_are_read_only():
    prob = ftqp.build(*_fault(3, 5, [1]), ftqp.Limits(dqd_max=np.full(5, 0.1)))
    for arr in (prob.lb, prob.ub, *prob.index):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0


def test_stage1_constants_are_built_once_per_shape():
    first = problem._stage1_constants(4, 3, 0.0)
    assert problem._stage1_constants(4, 3, 0.0) is first
    assert problem._stage1_constants(4, 3, 1e-3) is not first
    assert all(not arr.flags.writeable for arr in first)


def test_load_checks_the_bounds_it_reads(tmp_path):
    J, qd, _ = _fault(2, 3, [0])
    base = {"J": J, "qd": qd, "locked": np.array([0]), "method": np.array("lexicographic"), "lam": np.array(0.0)}
    np.savez(tmp_path / "ints.npz", lb=np.array([-1, -2]), ub=np.array([1, 2]), **base)
    back = ftqp.QPProblem.load(tmp_path / "ints.npz")
    assert back.lb.dtype == np.float64 and back.ub.dtype == np.float64
    np.testing.assert_array_equal(back.ub, [1.0, 2.0])
    for lb, ub in ((np.zeros(3), np.ones(2)), (np.zeros(2), np.ones(1))):
        np.savez(tmp_path / "short.npz", lb=lb, ub=ub, **base)
        with pytest.raises(ShapeError, match=r"short\.npz: lb and ub need one entry per healthy joint \(2\), got "):
            ftqp.QPProblem.load(tmp_path / "short.npz")


def test_save_into_a_missing_directory_is_an_output_error(tmp_path):
    prob = ftqp.build(*_fault(2, 3, [0]))
    with pytest.raises(ftqp.errors.OutputError, match=r"^cannot write .*fault\.npz: No such file or directory$"):
        prob.save(tmp_path / "missing" / "fault.npz")


def test_a_lost_contribution_beyond_the_range_is_inf_without_a_warning():
    J = np.full((2, 3), 1e200)
    prob = ftqp.build(J, np.array([1e200, 0.0, 0.0]), [0])
    assert np.isinf(prob.b).all()

"""Bad input on the public entry points: a typed ftqp.errors exception with a one-line message.

Each argument of each entry point is replaced in turn by a family of bad
values (NaN, inf, empty, wrong dimensions, complex, object and string arrays,
ragged sequences, None, dicts...) and each call must raise an
:class:`ftqp.errors.FtqpError` (never a numpy, scipy or solver exception, a
hang or a multi-line message). Values of another numeric type that mean the
same thing (lists, Python and numpy ints, int-valued arrays) must give the
same answer as float arrays.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import ftqp
from ftqp import errors, models

RNG = np.random.default_rng(20261215)
J = RNG.standard_normal((3, 5))
QD = RNG.standard_normal(5)
LOCKED = [1]
LIM = ftqp.Limits(qd_max=1.0, dqd_max=0.3)
MASK = np.zeros((4, 5), dtype=bool)
MASK[:, 1] = True

BAD_ARRAYS = {
    "nan": lambda x: np.where(np.arange(np.size(x)).reshape(np.shape(x)) == 0, np.nan, x),
    "inf": lambda x: np.full(np.shape(x), np.inf),
    "empty": lambda x: np.zeros(0),
    "empty 2-D": lambda x: np.zeros((0, 0)),
    "scalar": lambda x: 1.0,
    "3-D": lambda x: np.zeros((2, 2, 2)),
    "complex": lambda x: np.asarray(x, float) + 1j,
    "complex, zero imaginary part": lambda x: np.asarray(x, float).astype(complex),
    "object array of strings": lambda x: np.full(np.shape(x), "a", dtype=object),
    "string": lambda x: "abc",
    "None": lambda x: None,
    "dict": lambda x: {"a": 1},
    "ragged": lambda x: [[1.0, 2.0], [3.0]],
    "one entry short": lambda x: np.asarray(x, float)[..., :-1],
    "transposed": lambda x: np.asarray(x, float).T,
}
BAD_LOCKED = {
    "out of range": [7], "negative": [-1], "repeated": [1, 1], "a float": [1.5], "a whole float": [1.0],
    "NaN": [np.nan], "a bool": [True], "a string": ["1"], "every joint": [0, 1, 2, 3, 4], "None": None,
    "nested": [[1]], "beyond int64": [2**70], "complex": [1 + 0j], "a dict": {"a": 1},
}

ENTRY_POINTS = {
    "solve": lambda J, qd, locked: ftqp.solve(J, qd, locked, LIM),
    "build": lambda J, qd, locked: ftqp.build(J, qd, locked, LIM),
    "closed_form": lambda J, qd, locked: ftqp.closed_form(J, qd, locked),
    "jump": lambda J, qd, locked: ftqp.jump(J, qd, locked, np.zeros(5)),
    "lost_contribution": ftqp.lost_contribution,
    "restart": ftqp.restart,
    "relative_manipulability": lambda J, qd, locked: ftqp.relative_manipulability(J, locked) + np.sum(qd),
}


def _expect_typed(call) -> errors.FtqpError:
    with pytest.raises(errors.FtqpError) as info:
        call()
    message = str(info.value)
    assert message and "\n" not in message and len(message) < 400, repr(message)
    return info.value


def _bad_cases():
    for name, f in ENTRY_POINTS.items():
        for bad, mk in BAD_ARRAYS.items():
            if name != "relative_manipulability" or bad != "one entry short":
                yield f"{name}: J {bad}", lambda f=f, mk=mk: f(mk(J), QD, LOCKED)
            if name != "relative_manipulability" and bad != "transposed":  # a 1-D qd transposed is itself
                yield f"{name}: qd {bad}", lambda f=f, mk=mk: f(J, mk(QD), LOCKED)
        for bad, locked in BAD_LOCKED.items():
            if bad == "a whole float":
                continue
            yield f"{name}: locked {bad}", lambda f=f, locked=locked: f(J, QD, locked)


@pytest.mark.parametrize("what, call", list(_bad_cases()), ids=lambda v: v if isinstance(v, str) else "")
def test_bad_arrays_and_joint_indices_get_typed_errors(what, call):
    _expect_typed(call)


def _batch_cases():
    Jb, qdb = np.stack([J] * 4), np.stack([QD] * 4)
    for name, f in {"solve_batch": lambda a, b, c: ftqp.solve_batch(a, b, c, LIM),
                    "closed_form_batch": ftqp.closed_form_batch}.items():
        for bad, mk in BAD_ARRAYS.items():
            yield f"{name}: J {bad}", lambda f=f, mk=mk: f(mk(Jb), qdb, MASK)
            yield f"{name}: qd {bad}", lambda f=f, mk=mk: f(Jb, mk(qdb), MASK)
            yield f"{name}: mask {bad}", lambda f=f, mk=mk: f(Jb, qdb, mk(MASK))
        yield f"{name}: mask of ints", lambda f=f: f(Jb, qdb, MASK.astype(int))
        yield f"{name}: mask of indices", lambda f=f: f(Jb, qdb, [1, 1, 1, 1])
        yield f"{name}: every joint locked", lambda f=f: f(Jb, qdb, np.ones((4, 5), dtype=bool))
        yield f"{name}: one problem, not a stack", lambda f=f: f(J, QD, MASK[0])
    for bad in ([LIM] * 3, [LIM, None, "a", LIM], "a", [ftqp.Limits(qd_max=np.ones(6))] * 4):
        yield f"solve_batch: limits {str(bad)[:30]}", lambda bad=bad: ftqp.solve_batch(Jb, qdb, MASK, bad)
    for opt, values in {"max_steps": [-1, 2.5, "a", np.nan], "solver": ["nope", 3]}.items():
        for v in values:
            yield f"solve_batch: {opt}={v!r}", lambda opt=opt, v=v: ftqp.solve_batch(Jb, qdb, MASK, LIM, **{opt: v})


@pytest.mark.parametrize("what, call", list(_batch_cases()), ids=lambda v: v if isinstance(v, str) else "")
def test_bad_batches_get_typed_errors(what, call):
    _expect_typed(call)


def _limits_cases():
    ones = np.ones(5)
    for arg in ("qd_min", "qd_max", "dqd_max", "q", "q_min", "q_max", "qd_prev", "qdd_max", "dt", "n"):
        for bad, mk in BAD_ARRAYS.items():
            if bad in ("None", "scalar", "transposed") or (arg in ("dt", "n") and bad == "one entry short"):
                continue  # None turns a limit off; a scalar is one value for every joint
            base: dict = {"qd_max": ones}
            if arg in ("q", "q_min", "q_max", "dt"):
                base.update(q=0 * ones, q_min=-ones, q_max=ones, dt=0.01)
            if arg in ("qd_prev", "qdd_max"):
                base.update(qd_prev=0 * ones, qdd_max=ones, dt=0.01)
            base[arg] = mk(0.01 if arg in ("dt", "n") else ones)
            if bad == "inf" and arg in ("qd_max", "dqd_max", "q_max", "qdd_max"):
                continue  # inf means no limit
            yield f"Limits({arg}: {bad})", lambda base=base: ftqp.solve(J, QD, LOCKED, ftqp.Limits(**base))
    lim5 = ftqp.Limits(qd_max=ones)
    yield "Limits.bounds: qd too short", lambda: lim5.bounds(np.ones(4))
    yield "Limits.bounds: qd NaN", lambda: lim5.bounds(np.full(5, np.nan))
    yield "Limits.bounds: healthy out of range", lambda: lim5.bounds(ones, [7])
    yield "Limits.bounds: healthy a string", lambda: lim5.bounds(ones, "a")
    yield "Limits.from_arm: a name, not an arm", lambda: ftqp.Limits.from_arm("panda", q=np.zeros(7), dt=0.01)
    yield "Limits.from_arm: q too short", lambda: ftqp.Limits.from_arm(models.panda(), q=np.zeros(6), dt=0.01)
    for v in (-1, 0, "a", np.nan):
        yield f"Limits.from_arm: dt={v!r}", lambda v=v: ftqp.Limits.from_arm(models.panda(), q=np.zeros(7), dt=v)
    yield "solve: limits for 6 joints", lambda: ftqp.solve(J, QD, LOCKED, ftqp.Limits(qd_max=np.ones(6)))
    yield "solve: limits a string", lambda: ftqp.solve(J, QD, LOCKED, "fast")


@pytest.mark.parametrize("what, call", list(_limits_cases()), ids=lambda v: v if isinstance(v, str) else "")
def test_bad_limits_get_typed_errors(what, call):
    _expect_typed(call)


def _other_cases(tmp_path_factory):
    prob = ftqp.build(J, QD, LOCKED, LIM)
    for v in (-1, 0, 2.5, "a", None, np.nan):
        yield f"Fault.of(n={v!r})", lambda v=v: ftqp.Fault.of(v, [0])
        yield f"fault_sets(n={v!r})", lambda v=v: list(ftqp.fault_sets(v, 1))
        if v is not None:  # the default: every size
            yield f"fault_sets(size={v!r})", lambda v=v: list(ftqp.fault_sets(4, v))
            yield f"worst_case_dexterity(r={v!r})", lambda v=v: ftqp.worst_case_dexterity(J, v)
    for bad, locked in BAD_LOCKED.items():
        if bad != "a whole float":
            yield f"Fault.of(locked: {bad})", lambda locked=locked: ftqp.Fault.of(5, locked)
    for v in (None, "a", 3, prob.stage1):
        yield f"solve_problem({type(v).__name__})", lambda v=v: ftqp.solve_problem(v)
    for opt, values in {"solver": ["nope", 3, None], "method": ["x"], "lam": [-1, np.nan, "a", 0],
                        "time_limit": [-1, 0, "a", np.inf, np.nan],
                        "initvals": [np.ones(4), np.full(5, np.nan), "a"]}.items():
        for v in values:
            yield f"solve({opt}={v!r})", lambda opt=opt, v=v: ftqp.solve(J, QD, LOCKED, LIM, **{opt: v})
    for v in (-1, np.nan, "a", 2, np.inf):
        yield f"closed_form(rtol={v!r})", lambda v=v: ftqp.closed_form(J, QD, LOCKED, rtol=v)
        yield f"closed_form_batch(rtol={v!r})", lambda v=v: ftqp.closed_form_batch(J[None], QD[None], MASK[:1], rtol=v)
    folder = tmp_path_factory.mktemp("inputs")
    garbage = folder / "garbage.npz"
    garbage.write_text("not a zip file")
    partial = folder / "partial.npz"
    np.savez(partial, J=J)
    yield "QPProblem.load: a missing file", lambda: ftqp.QPProblem.load(folder / "missing.npz")
    yield "QPProblem.load: not an npz file", lambda: ftqp.QPProblem.load(garbage)
    yield "QPProblem.load: an npz of something else", lambda: ftqp.QPProblem.load(partial)
    yield "QPProblem.save: into a missing folder", lambda: prob.save(folder / "no" / "such" / "p.npz")
    arm = models.panda()
    for bad, mk in BAD_ARRAYS.items():
        if bad == "transposed":
            continue
        yield f"arm.jacobian(q: {bad})", lambda mk=mk: arm.jacobian(mk(np.zeros(7)))
    for v in ("nope", 3, None, "xyzz", [9], [0, 0]):
        yield f"arm.jacobian(rows={v!r})", lambda v=v: arm.jacobian(np.zeros(7), rows=v)
    for v in ("nope", 3, None, ""):
        yield f"models.get({v!r})", lambda v=v: models.get(v)


def _simulation_cases(tmp_path_factory):
    from ftqp.atlas import run_atlas
    from ftqp.controllers import MPCController, MPCWeights
    from ftqp.simulation import JointQuintic, Lock, simulate

    arm = models.panda()
    q0 = np.deg2rad([10, -40, 20, -120, 15, 95, 30])
    path = JointQuintic(arm, q0, q0 + 0.1, 0.05)
    run = {"progress": False}
    for what, args in {"arm a name": ("panda", path, q0, [Lock(1, 0.01)]),
                       "faults a number": (arm, path, q0, 3), "faults None": (arm, path, q0, None),
                       "q0 a string": (arm, path, "a", [Lock(1, 0.01)]),
                       "q0 a column": (arm, path, q0[:, None], [Lock(1, 0.01)]),
                       "q0 NaN": (arm, path, np.full(7, np.nan), [Lock(1, 0.01)])}.items():
        yield f"simulate({what})", lambda args=args: simulate(*args, **run)
    for bad in (dict(velocity=np.nan), dict(feedback=-1.0), dict(velocity="a"), dict(regularisation=np.inf)):
        yield f"MPCWeights({bad})", lambda bad=bad: MPCWeights(**bad)
    for bad in ("nope", 3):
        yield f"MPCController(weights={bad!r})", lambda bad=bad: MPCController(horizon=2, weights=bad)
    folder = tmp_path_factory.mktemp("atlas")
    for k, values in {"samples": [-1, 0, "a", 2.5, np.nan], "chunk_size": [0, "a"], "seed": ["a", -1, 2.5],
                      "max_faults": [0, 8, "a"], "scheduler": ["nope", 3], "workers": [0, "a"]}.items():
        for v in values:
            out = folder / f"{k}-{v}"
            yield f"run_atlas({k}={v!r})", lambda k=k, v=v, out=out: _atlas_leaves_nothing(run_atlas, arm, out, k, v)
    yield "run_atlas(arm a name)", lambda: run_atlas("panda", folder / "name", samples=8, progress=False)


def _atlas_leaves_nothing(run_atlas, arm, out, key, value):
    """A refused argument leaves no store behind (nothing half-written to resume or mistake for an atlas)."""
    try:
        run_atlas(arm, out, **{"samples": 8, "progress": False, key: value})
    finally:
        assert not out.exists(), f"{out} left behind"


@pytest.fixture(scope="module")
def other_cases(tmp_path_factory):
    return list(_other_cases(tmp_path_factory)) + list(_simulation_cases(tmp_path_factory))


def test_other_entry_points_get_typed_errors(other_cases):
    failures = []
    for what, call in other_cases:
        try:
            _expect_typed(call)
        except (Exception, pytest.fail.Exception) as exc:  # collect every failure with its name
            failures.append(f"{what}: {type(exc).__name__}: {str(exc)[:150]}")
    assert not failures, "\n".join(failures)


def test_a_failed_save_leaves_no_file(tmp_path):
    """``QPProblem.save`` writes beside the target and renames: a failure leaves nothing, partial or not."""
    prob = ftqp.build(J, QD, LOCKED, LIM)
    target = tmp_path / "p.npz"
    (tmp_path / "p.npz").mkdir()  # a folder in the way: the rename fails after the data was written
    with pytest.raises(errors.OutputError):
        prob.save(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npz"] and target.is_dir()
    again = ftqp.QPProblem.load(prob.save(tmp_path / "q"))
    assert np.array_equal(again.lb, prob.lb) and again.locked == prob.locked
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".part")]


def test_other_numeric_types_mean_the_same():
    """Lists, ints and int arrays are the float arrays they stand for: the same answers."""
    Ji = np.round(J * 3).astype(int)
    qdi = np.round(QD * 3).astype(int)
    ref = ftqp.solve(Ji.astype(float), qdi.astype(float), LOCKED, LIM)
    for Jv, qdv, locked in ((Ji, qdi, LOCKED), (Ji.tolist(), qdi.tolist(), (1,)), (Ji, qdi, np.array([1])),
                            (Ji, qdi, 1), (Ji.astype(np.float32), qdi, [np.int64(1)])):
        res = ftqp.solve(Jv, qdv, locked, LIM)
        assert np.array_equal(res.u, ref.u) and res.status == ref.status
    cf = ftqp.closed_form(Ji.tolist(), qdi.tolist(), LOCKED)
    assert np.array_equal(cf.u, ftqp.closed_form(Ji.astype(float), qdi.astype(float), LOCKED).u)
    batch = ftqp.solve_batch(np.stack([Ji] * 2).tolist(), np.stack([qdi] * 2).tolist(), MASK[:2].tolist(), LIM)
    assert np.allclose(batch.u, ref.u, rtol=0, atol=1e-12 * np.abs(ref.u).max())

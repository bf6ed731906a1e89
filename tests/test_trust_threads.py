"""Threads: ftqp.solve on every backend, solve_problem, solve_batch, closed_form_batch and run_atlas at once.

Six threads run a shuffled mix of calls on shared problems, ``Limits`` and
``QPProblem`` objects (the caches of ftqp.qp.problem and the CasADi backends'
solvers are shared too), three times in different orders. Every answer must be
bit for bit the serial one (each call's arithmetic does not depend on the
others), nothing may reach file descriptors 1 and 2, no warning may be raised,
and the process's streams and descriptors must be those of before.
"""

from __future__ import annotations

import concurrent.futures
import os
import random
import sys
import warnings

import numpy as np
import pytest

import ftqp
from ftqp import models
from tests import adversarial

BACKENDS = [*ftqp.solvers(), *(s for s in ("casadi:osqp", "casadi:daqp", "casadi:highs", "highs", "proxqp")
                               if s in ftqp.backends.registry.names())]


@pytest.fixture(scope="module")
def tasks():
    cases = [c for c in (adversarial.make_case(seed) for seed in range(28)) if c.n <= 12]
    limits = {id(c): c.ftqp_limits() for c in cases}
    problems = {id(c): ftqp.build(c.J, c.qd, list(c.locked), limits[id(c)]) for c in cases}
    arm = models.panda()
    Q = np.random.default_rng(0).uniform(arm.q_min, arm.q_max, (48, 7))
    arm_limits = ftqp.Limits(qd_max=arm.qd_max, dqd_max=0.05)

    def solve(c, backend):
        return ftqp.solve(c.J, c.qd, list(c.locked), limits[id(c)], solver=backend).u

    def solve_problem(c, backend):
        return ftqp.solve_problem(problems[id(c)], solver=backend).u

    def batch(k):
        J = arm.jacobian(Q[6 * k: 6 * k + 6], rows="xyz")
        mask = np.zeros((6, 7), dtype=bool)
        mask[np.arange(6), (np.arange(6) + k) % 7] = True
        return ftqp.solve_batch(J, np.sin(np.arange(42.0) + k).reshape(6, 7), mask, arm_limits).u

    def closed_forms(k):
        J = arm.jacobian(Q[6 * k: 6 * k + 6])
        mask = np.zeros((6, 7), dtype=bool)
        mask[np.arange(6), (3 * np.arange(6) + k) % 7] = True
        return ftqp.closed_form_batch(J, np.cos(np.arange(42.0) + k).reshape(6, 7), mask).u

    out = []
    for i, c in enumerate(cases):
        out += [(("solve", c.seed, b), solve, (c, b)) for b in BACKENDS]
        out.append((("problem", c.seed), solve_problem, (c, BACKENDS[i % len(BACKENDS)])))
    out += [(("batch", k), batch, (k,)) for k in range(8)]
    out += [(("closed forms", k), closed_forms, (k,)) for k in range(8)]
    return out


def test_threads_give_the_serial_answers_quietly(tasks, capfd):
    serial = {key: f(*args) for key, f, args in tasks}
    streams = (sys.stdout, sys.stderr)
    descriptors = [os.fstat(fd).st_ino for fd in (1, 2)]
    capfd.readouterr()
    diffs = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for rep in range(3):
            order = list(tasks)
            random.Random(rep).shuffle(order)
            with concurrent.futures.ThreadPoolExecutor(6) as pool:
                answers = pool.map(lambda t: (t[0], t[1](*t[2])), order)
                diffs += [key for key, u in answers if not np.array_equal(u, serial[key])]
    assert not diffs, diffs[:10]
    assert [str(w.message) for w in caught] == []
    assert capfd.readouterr() == ("", "")
    assert (sys.stdout, sys.stderr) == streams
    assert [os.fstat(fd).st_ino for fd in (1, 2)] == descriptors


def test_atlases_from_threads_equal_the_serial_one(tmp_path):
    """Two run_atlas calls at once (Dask's threaded scheduler in each) write the atlas a single call writes."""
    from ftqp.atlas import open_atlas, run_atlas

    arm = models.panda()
    options = {"samples": 48, "chunk_size": 16, "progress": False, "workers": 2,
               "measures": ("relative_manipulability", "jump")}
    serial = open_atlas(run_atlas(arm, tmp_path / "serial", **options).path)
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda name: run_atlas(arm, tmp_path / name, **options), ["a", "b"]))
    for run in runs:
        atlas = open_atlas(run.path)
        assert atlas.complete
        for name in ("q", "relative_manipulability", "jump_norm"):
            assert np.array_equal(atlas[name], serial[name], equal_nan=True), name

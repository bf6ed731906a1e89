"""`ftqp bench --arm`: the solver comparison's robot and near_singular families on any arm, DH or URDF.

Continuous joints (no position limits) are drawn from [-pi, pi]; on every named robot every family
gives finite problems, and ftqp.solve's certified answers are the exact lexicographic optimum
(brute force over the faces of the box, tests/reference.py).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import re

import numpy as np
import pytest

import ftqp
from benchmarks import main as bench_main
from benchmarks import problems
from ftqp import models
from ftqp.cli import main
from ftqp.errors import InputError, UnknownNameError

from .reference import BRUTE_FORCE_MAX_H, brute_force, reference

pytest.importorskip("pinocchio")

SIZES = problems.Sizes(robot_configs=1, snake20_configs=0, snake100_configs=0, near_singular_configs=2)
"""One random configuration and two near-singular ones (rows xyz and all six) per fault size 1, 2, 3."""

ARMS = [*sorted(models.ROBOTS), "gen3_dh"]


@pytest.mark.parametrize("name", ARMS)
def test_every_family_works_on_every_named_robot(name):
    arm = models.load(name)
    ps = problems.generate(SIZES, arms=[arm], families=[name, "near_singular"])
    assert {p.family for p in ps} == {name, "near_singular"} and {p.arm for p in ps} == {name}
    assert {p.r for p in ps} == {1, 2, 3} and {p.m for p in ps} == {3, 6}
    lo, hi = np.log10(problems.NEAR_SINGULAR_COND)
    for p in ps:
        assert p.n == arm.n and all(np.isfinite(x).all() for x in (p.J, p.J_prev, p.qd, p.u_closed, *p.bounds))
        if p.family == "near_singular":
            s = np.linalg.svd(p.J_H, compute_uv=False)
            assert lo - 1e-6 <= np.log10(s[0] / s[-1]) <= hi + 1e-6
        res = ftqp.solve(p.J, p.qd, p.locked, p.limits)
        assert res.status is ftqp.Status.OPTIMAL, p.name
        u = np.asarray(res.u)[p.healthy]
        jump, slack = np.linalg.norm(p.J_H @ u - p.b), 1e-12 * (np.linalg.norm(p.b) + 1.0 + np.abs(u).max())
        if len(p.healthy) <= BRUTE_FORCE_MAX_H:
            ref = brute_force(p.J_H, p.b, *p.bounds)
            assert np.abs(u - ref.u).max() <= 1e-9 * (1.0 + np.abs(ref.u).max()), p.name
        else:  # Talos's 8 healthy joints: BVLS and least distance, which can only be above the optimum
            ref = reference(p.J_H, p.b, *p.bounds)
            assert jump < ref.jump - slack or np.linalg.norm(u) <= ref.norm * (1 + 1e-9), p.name
        assert jump <= ref.jump + slack, p.name
    # The limit regimes hold: "none" needs no bound, "many" clips the closed form.
    assert not any(p.closed_form_active for p in ps if p.regime == "none")
    assert all(p.closed_form_active for p in ps if p.regime == "many")


def test_continuous_joints_are_drawn_from_one_turn():
    """gen3's joints 1, 3, 5, 7 have no limits: their draws cover [-pi, pi], the others stay in their limits."""
    arm = models.robot("gen3")
    lo, hi = ftqp.arms.joint_box(arm)
    np.testing.assert_array_equal(lo, [-np.pi, -2.24, -np.pi, -2.57, -np.pi, -2.09, -np.pi])
    np.testing.assert_array_equal(hi, -lo)
    q = np.random.default_rng(3).uniform(lo, hi, (2000, 7))
    assert np.all(np.abs(q[:, ::2]).max(axis=0) > 3.1) and np.all(np.abs(q[:, 1::2]) <= [2.24, 2.57, 2.09])


def test_default_arms_are_the_panda_iiwa7_and_pa10():
    default = problems.generate(problems.TINY, families=["panda", "iiwa7", "pa10"])
    given = problems.generate(problems.TINY, arms=[models.get(n) for n in problems.ROBOT_ARMS],
                              families=["panda", "iiwa7", "pa10"])
    assert [p.name for p in default] == [p.name for p in given]
    assert all(np.array_equal(p.J, q.J) and np.array_equal(p.qd, q.qd) for p, q in zip(default, given, strict=True))


def test_bench_command_on_urdf_arms(tmp_path):
    """`ftqp bench --quick --arm gen3 urdf:PATH --tip tool0`: every solve certified and successful, no NaN.

    The per-problem time limit (a guard against runaway solvers, 10 s by default) is raised: on a loaded machine a
    daqp solve is not a runaway, and a timeout here would be the machine's, not ftqp's."""
    ur5 = models.ROBOTS["ur5"].file()
    out = tmp_path / "bench"
    argv = ["bench", "--quick", "--arm", "gen3", f"urdf:{ur5}", "--tip", "tool0", "--solvers", "daqp", "--skip",
            "throughput", "overhead", "simulation", "--no-progress", "--time-limit", "600", "--out", str(out)]
    assert main(argv) == 0
    urdf_name = models.load(f"urdf:{ur5}", tip="tool0").name
    text = (out / "REPORT.md").read_text()
    assert f"ftqp bench --quick --solvers daqp --arm gen3 urdf:{ur5} --tip tool0" in text
    assert "Every solve succeeded." in text and "--time-limit 600" in text
    with gzip.open(out / "results.csv.gz", "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"gen3", urdf_name, "near_singular", "paper_planar5", "snake20"} <= {r["family"] for r in rows}
    assert {"panda", "iiwa7", "pa10"}.isdisjoint(r["family"] for r in rows)
    assert all(r["success"] == "True" for r in rows)
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("time_us", "primal_residual", "jump_norm"))
    assert (out / "time_vs_joints.png").exists()


@pytest.mark.parametrize(("argv", "error", "message"), [
    (["--arm", "no_such_arm"], UnknownNameError, "unknown arm 'no_such_arm'; built-in arms:"),
    (["--arm", "urdf:arm.urdf"], InputError, "needs the end-effector frame: --tip FRAME"),
    (["--arm", "gen3", "--tip", "tool0"], InputError, "--tip is for urdf:PATH arms"),
    (["--tip", "tool0"], InputError, "--tip is for urdf:PATH arms"),
    (["--arm", "gen3", "gen3"], InputError, "'gen3' would name two families"),
    (["--arm", "paper_planar5"], InputError, "'paper_planar5' would name two families"),
])
def test_bad_arms_are_one_line_and_write_nothing(tmp_path, capsys, argv, error, message):
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--solvers", "daqp", "--no-progress", "--out", str(out), *argv]) != 0
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not any(out.glob("*"))
    args = bench_main.add_arguments(argparse.ArgumentParser()).parse_args(["--quick", "--out", str(out), *argv])
    with pytest.raises(error, match=re.escape(message)):
        bench_main.run(args)

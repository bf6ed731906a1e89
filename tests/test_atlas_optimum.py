"""The optimally fault-tolerant configuration search against the scalar measure and the bound."""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp import models
from ftqp.atlas import Sampler, Task, evaluate, sample
from ftqp.atlas.optimum import optimal_configuration
from ftqp.errors import InputError


@pytest.mark.parametrize(("arm_name", "rows"), [("paper_planar5", "xy"), ("panda", "full")])
def test_refined_optimum_beats_its_samples_and_respects_the_bound(arm_name, rows):
    arm = models.get(arm_name)
    res = optimal_configuration(arm, rows=rows, samples=1024, refine=2, seed=1, starts=32, iterations=150)
    J = arm.jacobian(res.q, rows=rows)
    per_fault = [ftqp.relative_manipulability(J, [k]) for k in range(arm.n)]
    np.testing.assert_allclose(res.per_fault, per_fault, rtol=1e-9, atol=1e-12)
    assert res.worst == pytest.approx(min(per_fault), rel=1e-12)
    m = J.shape[0]
    assert res.bound == pytest.approx(np.sqrt((arm.n - m) / arm.n))
    # sum_k rel_k^2 = n - m (the squared row norms of an orthonormal null-space basis).
    assert np.sum(res.per_fault**2) == pytest.approx(arm.n - m, rel=1e-9)
    assert res.sampled <= res.worst <= res.bound + 1e-12
    if arm.q_min is not None:
        assert np.all(res.q >= arm.q_min) and np.all(res.q <= arm.q_max)
    # No sample of a fresh, larger set beats the refined optimum.
    task = Task(rows=rows, measures=("relative_manipulability",)).checked(arm)
    q = sample(Sampler.UNIFORM, arm, 8000, 5, 0, 8000)
    assert evaluate(arm, q, task)["relative_manipulability"].min(axis=1).max() <= res.worst + 1e-9


def test_planar_arm_reaches_the_bound():
    """A planar 4-joint arm of equal links has optimally fault-tolerant configurations (Roberts & Maciejewski)."""
    arm = ftqp.DHArm(a=[1.0, 1.0, 1.0, 1.0], alpha=np.zeros(4), d=np.zeros(4), name="planar4")
    res = optimal_configuration(arm, rows="xy", samples=1024, refine=2, seed=0, starts=16, iterations=100)
    assert res.worst == pytest.approx(res.bound, abs=1e-6)
    np.testing.assert_allclose(res.per_fault, res.bound, atol=1e-6)


def test_panda_optimum_is_a_kkt_point_with_its_active_faults():
    """The Panda 6-row optimum (docs/atlas.md): a first-order maximum of the max-min problem."""
    arm = models.panda()
    res = optimal_configuration(arm, rows="full", samples=4096, refine=3, seed=0, starts=64, iterations=300)
    assert res.worst == pytest.approx(0.3135472, abs=1e-6)
    assert res.stationarity < 1e-6
    J = arm.jacobian(res.q)
    per_fault = np.array([ftqp.relative_manipulability(J, [k]) for k in range(arm.n)])
    assert set(np.flatnonzero(per_fault <= res.worst + 1e-6)) == set(res.active)
    # Four faults tie at the optimum (joints 3, 5, 6, 7): moving off it lowers one of them.
    assert {2, 4, 5, 6} <= set(res.active)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.clip(res.q + 1e-3 * rng.standard_normal(arm.n), arm.q_min, arm.q_max)
        J = arm.jacobian(q)
        assert min(ftqp.relative_manipulability(J, [k]) for k in range(arm.n)) <= res.worst + 1e-9


def test_subset_of_faults_skips_the_structurally_singular_elbow():
    """iiwa7, 6-row: locking joint 4 always leaves a singular J_H; over the other six faults the optimum is not 0."""
    arm = models.iiwa7()
    res = optimal_configuration(arm, rows="full", samples=2048, refine=2, seed=0, starts=32, iterations=150,
                                faults=[0, 1, 2, 4, 5, 6])
    assert res.faults == (0, 1, 2, 4, 5, 6)
    assert res.per_fault[3] < 1e-10
    J = arm.jacobian(res.q)
    others = [ftqp.relative_manipulability(J, [k]) for k in res.faults]
    assert res.worst == pytest.approx(min(others), rel=1e-9)
    assert 0.1 < res.worst <= res.bound == pytest.approx(np.sqrt(1 / 6))


def test_manipulability_floor_keeps_the_optimum_off_the_singularity():
    """PA-10, 3-row: its largest worst case is approached stretched out (J singular); a floor moves it away."""
    arm = models.pa10()
    rng = np.random.default_rng(0)
    J = arm.jacobian(rng.uniform(arm.q_min, arm.q_max, (2000, arm.n)), rows="xyz")
    floor = 0.1 * np.median(np.sqrt(np.linalg.det(J @ np.swapaxes(J, 1, 2))))
    kw = {"rows": "xyz", "samples": 4096, "refine": 2, "seed": 0, "starts": 32, "iterations": 150}
    free = optimal_configuration(arm, **kw)
    held = optimal_configuration(arm, min_manipulability=floor, **kw)
    J_held = arm.jacobian(held.q, rows="xyz")
    assert held.manipulability == pytest.approx(np.sqrt(np.linalg.det(J_held @ J_held.T)), rel=1e-9)
    assert free.manipulability < floor <= held.manipulability * (1 + 1e-9)
    assert held.worst == pytest.approx(min(ftqp.relative_manipulability(J_held, [k]) for k in range(arm.n)),
                                       rel=1e-9)
    assert 0.0 < held.worst <= free.worst


@pytest.mark.parametrize("bad", [{"faults": [7]}, {"faults": []}, {"min_manipulability": -1.0},
                                 {"min_manipulability": float("nan")}, {"samples": 0},
                                 {"samples": float("nan")}, {"refine": -1}, {"starts": 0}, {"iterations": 2.5}])
def test_bad_search_arguments_are_refused(bad):
    with pytest.raises(InputError):
        optimal_configuration(models.panda(), **{"samples": 64, "starts": 4, "iterations": 2, **bad})


def test_an_arm_given_by_name_is_refused_with_what_to_pass():
    with pytest.raises(InputError, match=r"ftqp\.models\.panda"):
        optimal_configuration("panda", samples=64, starts=4, iterations=2)

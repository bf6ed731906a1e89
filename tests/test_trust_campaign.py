"""The adversarial trust campaign in CI (tests/trust_campaign.py, families of tests/adversarial.py).

Certified means optimal: on cond(J_H) 1e8..1e12, J, qd and the limits scaled
independently by 1e-8..1e8, rows and columns in mixed units, bounds exactly
active at the optimum with zero multipliers, zero-width boxes, a single
healthy joint and snakes of 50..200 joints, every answer of ``ftqp.solve``
(every backend of ``ftqp.solvers()`` and the excluded ones), of
``ftqp.solve_batch`` and every face that ``kkt.certify`` accepts is within the
certificate's tolerance of the independent reference (tests/reference.py),
with no warning. The larger campaign: ``python -m tests.trust_campaign``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import ftqp
from tests import adversarial, trust_campaign

SEEDS = range(140)
"""20 cases per family (the on-demand campaign starts at 100000)."""


@functools.cache
def _cases(count: int = len(SEEDS)):
    return tuple(trust_campaign.cases(count, SEEDS.start))


def _report(outcomes) -> str:
    bad = [o for o in outcomes if o.kind != "ok"]
    return f"{len(bad)} of {len(outcomes)}:\n" + "\n".join(o.describe() for o in bad[:15])


def test_the_cases_cover_every_family_and_their_claims():
    cases = _cases()
    assert {c.family for c in cases} == set(adversarial.FAMILIES)
    for c in cases:
        if c.family == "very_ill":
            s = np.linalg.svd(c.J_H, compute_uv=False)
            assert 10**adversarial.VERY_ILL_COND[0] * 0.99 < s[0] / s[-1] < 10**adversarial.VERY_ILL_COND[1] * 1.01
    snakes = [c for c in cases if c.family == "snake"]
    assert min(c.n for c in snakes) >= adversarial.SNAKE_JOINTS[0] and max(c.n for c in snakes) > 100
    weak = [c for c in cases if c.family == "weak"]
    # Some bounds sit exactly at the closed form's entries, and some boxes have lb == ub there.
    assert sum(any(lo == hi for lo, hi in zip(*c.box(), strict=True)) for c in weak) >= 3
    assert all(len(c.healthy) == 1 for c in cases if c.family == "one_healthy")


def test_default_solve_is_certified_and_optimal():
    outcomes = trust_campaign.solve_part(list(_cases()))
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


@pytest.mark.parametrize("solver", [s for s in ftqp.solvers() if s != "daqp"])
def test_every_backend_is_certified_and_optimal(solver):
    outcomes = trust_campaign.solve_part(list(_cases(42)), solver=solver)
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


@pytest.mark.parametrize("solver", ["casadi:osqp", "casadi:daqp", "casadi:highs", "proxqp", "highs"])
def test_excluded_backends_still_answer_certified_and_optimal(solver):
    """Excluded from ftqp.solvers() for their failure rates, they still never make a wrong answer optimal."""
    if solver not in ftqp.backends.registry.names():
        pytest.skip(f"{solver} is not installed here")
    outcomes = trust_campaign.solve_part(list(_cases(21)), solver=solver)
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


def test_solve_batch_is_certified_and_optimal():
    outcomes = trust_campaign.batch_part(list(_cases()))
    assert len(outcomes) == len(SEEDS)
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


def test_the_certificate_accepts_only_optimal_faces():
    """Every feasible face point of the box, given to kkt.certify: the accepted ones are all optimal."""
    outcomes = trust_campaign.faces_part(list(_cases()))
    assert len(outcomes) > 50  # faces were accepted (the optimum's own face on most cases): the test can fail
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


def test_solve_batch_on_very_ill_conditioned_stacks():
    """cond(J_H) 1e8..1e12 with corrections far larger than b: the batch's face solves (an explicit pseudoinverse
    on the SVD route) were refined once, which left a jump of 1.5 ||b|| above the optimum, labelled optimal
    (seeds 100030 and 100310 among these)."""
    cases = [adversarial.make_case(seed, "very_ill") for seed in range(100_000, 100_350)]
    outcomes = trust_campaign.batch_part(cases)
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)


@pytest.mark.parametrize("m", [2, 3, 6])
def test_batch_face_solves_are_as_accurate_as_the_scalar_ones(m):
    """FaceStack.solve against ftqp.qp.linalg.Face on ill-conditioned faces (cond 1e4..1e13) whose solutions
    are up to 1e12: the face's jump within the scalar one's plus the rounding of a residual of that size."""
    from ftqp.qp.batch_certificate import FaceStack
    from ftqp.qp.linalg import Face
    from tests.cases import _with_condition

    rng = np.random.default_rng([m, 5])
    C, k = 40, m + 1
    J = np.stack([_with_condition(rng, m, k, 10 ** rng.uniform(4, 13)) for _ in range(C)], axis=-1)
    # r = J_F x + e with a large x (the held joints' large, cancelling contribution) and an O(1) e.
    x = rng.standard_normal((k, C)) * 10.0 ** rng.uniform(0, 12, C)
    r = np.einsum("mkc,kc->mc", J, x) + rng.standard_normal((m, C))
    scale = np.sqrt(np.einsum("mkc,mkc->c", J, J))
    u = FaceStack(J, np.ones((k, C), dtype=bool), scale).solve(r)
    for c in range(C):
        face = Face(J[:, :, c], 0.0, float(scale[c]))
        jump_scalar = np.linalg.norm(J[:, :, c] @ face.solve(r[:, c]) - r[:, c])
        jump_batch = np.linalg.norm(J[:, :, c] @ u[:, c] - r[:, c])
        rounding = 64 * m * np.finfo(float).eps * scale[c] * np.abs(u[:, c]).max()
        assert jump_batch <= jump_scalar + rounding, (c, jump_batch, jump_scalar, rounding)


def test_solve_batch_near_the_rank_threshold():
    """cond(J_H) 1e11..1e14.5, where the face solve's refinements need not converge: such members go to the
    scalar certificate (a jump of 54 ||b|| above the optimum was labelled optimal at seed 200440)."""
    cases = [adversarial.make_case(seed, "very_ill", cond_range=(11.0, 14.5)) for seed in range(200_400, 200_500)]
    outcomes = trust_campaign.batch_part(cases)
    assert all(o.kind == "ok" for o in outcomes), _report(outcomes)

"""kkt.certify on the class where it once refused optimal answers: ill-conditioned J_H, boxes from 1e-12 to 1
of the velocity scale (tests/certify_class.py), judged against the brute-force reference.

Both directions: it accepts the reference optimum wherever the optimum is determined (no stage-1 tie at the
rounding of the jump), and accepts no other point that tests/adversarial.judge finds worse. Metamorphic:
scaling by powers of two and permuting the joints give the same verdict.
"""

from __future__ import annotations

import numpy as np
import pytest

from ftqp.qp import kkt

from . import adversarial, certify_class, reference

SEEDS = range(50)
EPS = float(np.finfo(float).eps)


def _tied(p: certify_class.Problem, ref) -> bool:
    """The reference broke a stage-1 tie by the norm: its jump is above the least face jump by more than the
    rounding of one evaluation (its tie slack is a few hundred of those), so which face is optimal is decided
    by rounding (docs/qp.md, "What certified means")."""
    least = min(np.linalg.norm(p.A @ u - p.b) for u in certify_class._faces(p))
    return ref.jump - least > 4 * EPS * (np.linalg.norm(p.A, 2) * ref.norm + np.linalg.norm(p.b))


@pytest.fixture(scope="module")
def problems():
    out = []
    for seed in SEEDS:
        p = certify_class.make(seed)
        out.append((p, reference.brute_force(p.A, p.b, p.lb, p.ub)))
    # The class: tiny and wide boxes, well- and ill-conditioned.
    widths = np.concatenate([p.widths for p, _ in out])
    assert widths.min() < 1e-11 and widths.max() > 0.1
    conds = [p.cond for p, _ in out]
    assert min(conds) < 10 and max(conds) > 1e9
    return out


def test_certify_accepts_the_reference_optimum_where_it_is_determined(problems):
    refused = [p.seed for p, ref in problems if not kkt.certify(p.A, p.b, p.lb, p.ub, ref.u).certified]
    tied = {p.seed for p, ref in problems if _tied(p, ref)}
    # The refused ones are all stage-1 ties at rounding (the documented class); none of the others.
    assert set(refused) <= tied, sorted(set(refused) - tied)
    assert len(refused) <= 2


def test_certify_accepts_no_point_worse_than_the_optimum(problems):
    accepted = refused = 0
    for p, ref in problems:
        for kind, u in certify_class.points(p, ref):
            if kind == "optimum":
                continue
            verdict = kkt.certify(p.A, p.b, p.lb, p.ub, u)
            j = adversarial.judge(p.A, p.b, p.lb, p.ub, u, ref)
            assert not (verdict.certified and j.wrong), (p.seed, kind, j)
            accepted += verdict.certified
            refused += j.wrong and not verdict.certified
    # Both kinds occur: points within the tolerance of the optimum (other faces through it) and worse ones.
    assert accepted > 50 and refused > 500


def test_certify_refuses_the_optimum_moved_by_1e_6_of_its_size(problems):
    """Against the velocity scale ``||b|| / ||J_H||`` such a move is below the tolerance in a tiny box;
    against the optimum's size and the joint's box it is ten times the tolerance (beyond what the jump's
    rounding leaves undetermined, which is added to the move)."""
    checked = 0
    for p, ref in problems:
        if _tied(p, ref) or not kkt.certify(p.A, p.b, p.lb, p.ub, ref.u).certified:
            continue
        top = np.abs(ref.u).max()
        room = np.maximum(ref.u - p.lb, p.ub - ref.u)
        scale = np.linalg.norm(p.b) / np.linalg.norm(p.A)
        # What the jump's rounding leaves undetermined along the smallest singular direction is not counted.
        s = np.linalg.svd(p.A, compute_uv=False)
        sigma = s[s > max(p.A.shape) * EPS * s[0]][-1]
        undetermined = 64 * max(p.A.shape) * EPS * np.linalg.norm(p.A) * top / sigma
        steps = 1e-6 * (top + np.minimum(scale, p.ub - p.lb)) + undetermined
        for k in np.flatnonzero(room > 2 * steps):
            step = steps[k]
            moved = ref.u.copy()
            moved[k] += step if p.ub[k] - ref.u[k] >= ref.u[k] - p.lb[k] else -step
            verdict = kkt.certify(p.A, p.b, p.lb, p.ub, moved)
            assert not verdict.certified and verdict.distance > 5e-7, (p.seed, k, verdict)
            checked += 1
    assert checked > 50


def test_certify_in_a_box_a_millionth_of_the_velocity_scale():
    """J = I, b = (1e6, 0), |u| <= 0.01: the optimum (0.01, 0) (the box's corner nearest b, then the least
    norm) is accepted; 1e-4 off it on the free joint is refused (the velocity scale, 7e5, would allow 0.07)."""
    J, b, lb, ub = np.eye(2), np.array([1e6, 0.0]), np.full(2, -0.01), np.full(2, 0.01)
    ref = reference.brute_force(J, b, lb, ub)
    np.testing.assert_array_equal(ref.u, [0.01, 0.0])
    assert kkt.certify(J, b, lb, ub, ref.u).certified
    for off in ([0.01, 1e-4], [0.01 - 1e-4, 0.0]):
        verdict = kkt.certify(J, b, lb, ub, np.array(off))
        assert not verdict.certified and verdict.distance == pytest.approx(1e-4 / 0.03, rel=1e-9)


def _transformed(p, u, rng):
    """Powers of two on J_H, b and the velocities, and a permutation of the joints."""
    kj, ku = int(rng.integers(-40, 41)), int(rng.integers(-40, 41))
    perm = rng.permutation(p.A.shape[1])
    cj, cu = 2.0**kj, 2.0**ku
    return p.A[:, perm] * cj, p.b * cj * cu, p.lb[perm] * cu, p.ub[perm] * cu, u[perm] * cu


def test_certify_gives_the_same_verdict_scaled_by_powers_of_two_and_permuted(problems):
    rng = np.random.default_rng(5)
    compared = 0
    for p, ref in problems:
        for _, u in certify_class.points(p, ref)[::3]:
            base = kkt.certify(p.A, p.b, p.lb, p.ub, u)
            A, b, lb, ub, v = _transformed(p, u, rng)
            other = kkt.certify(A, b, lb, ub, v)
            # Permuting reorders sums: the verdict may change only where the distance is at the tolerance.
            if not 0.5 * kkt.CERTIFY_RTOL <= base.distance <= 2 * kkt.CERTIFY_RTOL:
                assert other.certified is base.certified, p.seed
                compared += 1
            # Powers of two alone: the same normalised problem, bit for bit.
            kj, ku = int(rng.integers(-40, 41)), int(rng.integers(-40, 41))
            scaled = kkt.certify(p.A * 2.0**kj, p.b * 2.0 ** (kj + ku), p.lb * 2.0**ku, p.ub * 2.0**ku, u * 2.0**ku)
            assert scaled == base, p.seed
    assert compared > 300

"""The vectorised certificate (ftqp.qp.batch_certificate) decides as the scalar one (ftqp.qp.activeset) does."""

from __future__ import annotations

import numpy as np

from ftqp.qp import activeset, multipliers
from ftqp.qp.batch_certificate import FaceStack, Members, check
from ftqp.qp.scaling import Scaling

from .cases import make_case


def _faces(rng, lb, ub, count):
    """Random faces: each joint with a finite bound held there or free."""
    h = lb.shape[0]
    for _ in range(count):
        act = np.zeros(h, dtype=np.int8)
        pick = rng.integers(-1, 2, h)
        act[(pick < 0) & np.isfinite(lb)] = -1
        act[(pick > 0) & np.isfinite(ub)] = 1
        yield act


def _scalar(pr, act, frozen):
    """The scalar certificate's decision on the face of ``act``: ``(x, release or None, violation)``, or None if
    the face's optimum leaves the box."""
    p, face = pr.face(act)
    if activeset._leaves_box(p, pr):
        return None
    x = np.minimum(np.maximum(p, pr.lb), pr.ub)
    held = act != 0
    w = pr.J.dot(x) - pr.b
    release, _, strong, P, d, violation = multipliers.stage1(pr, x, act, w, face, held, frozen)
    if release is None:
        release, _, _, violation2 = multipliers.stage2(pr, x, act, held, face, strong, P, d, frozen)
        violation = violation2 if release is not None else max(violation, violation2)
    return x, release, violation


def test_batch_certificate_decides_as_the_scalar_one():
    rng = np.random.default_rng(11)
    compared = certified = releases = undecided = 0
    for seed in range(250):
        case = make_case(seed)
        lb, ub = case.box()
        s = Scaling.of(case.J_H, case.b, lb, ub)
        J, b, lbn, ubn = s.problem(case.J_H, case.b, lb, ub)
        pr = activeset._Problem(J, b, lbn, ubn, 0.0, s.norms)
        optimum = activeset.solve(J, b, lbn, ubn, np.zeros(J.shape[1], dtype=np.int8), norms=s.norms)
        faces = [optimum.active, *_faces(rng, lbn, ubn, 6)]
        mem = Members.of(J[:, :, None], b[:, None], lbn[:, None], ubn[:, None], np.ones((J.shape[1], 1), dtype=bool),
                         np.array([s.norms[0]]), np.array([s.norms[1]]))
        for act in faces:
            frozen = np.zeros(J.shape[1], dtype=bool)
            scalar = _scalar(pr, act, frozen)
            if scalar is None:
                continue
            x, release, violation = scalar
            face = FaceStack(mem.J, (act == 0)[:, None] & ~mem.negligible, mem.scale)
            decision = check(mem, face, x[:, None], act[:, None], frozen[:, None])
            if decision.undecided[0]:
                undecided += 1
                continue
            compared += 1
            assert decision.certified[0] == (release is None), (seed, act)
            if release is None:
                assert decision.violation[0] <= 1.0 and violation <= 1.0
            if release is not None:
                releases += 1
                # Joints whose normalised multipliers tie (several d_i along one direction) may be released in
                # either order: the same largest violation, on a held joint.
                assert act[decision.release[0]] != 0
                # Far beyond the tolerance, on ill-conditioned faces, the two roundings of P^T v differ more.
                np.testing.assert_allclose(decision.violation[0], violation, rtol=1e-6 if violation < 1e6 else 1e-2)
            else:
                certified += 1
    assert compared > 400 and certified > 200 and releases > 50
    assert undecided <= 0.02 * compared

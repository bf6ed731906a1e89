"""ftqp/qp/batch_closed_form.py at the edges of the floating-point range (docs/testing.md, "Mutation testing").

References: :meth:`ftqp.qp.scaling.Scaling.of` per member for the scalings; numpy's ``pinv`` on moderate members,
and the exact power-of-two scaling of a closed form (``u(alpha J_H, gamma J_L, beta qd) = gamma beta / alpha
u(J_H, J_L, qd)``, the jump and ``b`` by ``gamma beta``) for members whose norms reach 1e-300..1e300.
"""

from __future__ import annotations

import numpy as np
import pytest

import ftqp
from ftqp.errors import InputError
from ftqp.qp import batch_closed_form
from ftqp.qp.scaling import Scaling

FLOAT_ERRORS = {"over": "raise", "invalid": "raise", "divide": "raise"}  # underflow: numpy's default, ignored


def _stack(rng, B: int, m: int, n: int = 7):
    """Random members with 1..n-1 locked joints (fat, square and skinny faces), every second one losing
    nothing (zero velocity on its locked joints)."""
    J = rng.standard_normal((B, m, n))
    qd = rng.standard_normal((B, n))
    mask = np.zeros((B, n), dtype=bool)
    for i in range(B):
        mask[i, rng.choice(n, 1 + i % (n - 1), replace=False)] = True
    qd[1::4] *= ~mask[1::4]
    return J, qd, mask


def _reference(J, qd, mask):
    """``u = pinv(J_H) J_L qd_L``, the jump and ``b`` of each member, by numpy."""
    u, jump, b = np.zeros(qd.shape), np.zeros(J.shape[:2]), np.zeros(J.shape[:2])
    for i in range(len(J)):
        h = ~mask[i]
        b[i] = J[i][:, mask[i]] @ qd[i][mask[i]]
        u[i, h] = np.linalg.pinv(J[i][:, h]) @ b[i]
        jump[i] = J[i][:, h] @ u[i, h] - b[i]
    return u, jump, b


def _unbounded(qd):
    return np.full(qd.shape, -np.inf), np.full(qd.shape, np.inf)


@pytest.mark.parametrize("m", [3, 6])
def test_members_near_the_ends_of_the_range_scale_exactly(m):
    """Healthy columns scaled by alpha, locked ones by gamma, qd by beta (powers of two up to 2^+-1000): the
    closed form is the moderate member's scaled exactly, which matches numpy's pinv; qd_after and the jump
    norms follow; no floating-point exception escapes."""
    rng = np.random.default_rng(20 + m)
    J0, qd0, mask = _stack(rng, 60, m)
    cf0 = batch_closed_form.closed_form(J0, qd0, mask, *_unbounded(qd0))
    u_ref, jump_ref, b_ref = _reference(J0, qd0, mask)
    size = np.abs(b_ref).max(axis=1, keepdims=True) + 1e-300
    np.testing.assert_allclose(cf0.u / size, u_ref / size, rtol=0, atol=1e-10)
    np.testing.assert_allclose(cf0.jump / size, jump_ref / size, rtol=0, atol=1e-12)
    # Exponents of alpha, gamma, beta with b, u and qd within the range; the locked columns may differ from
    # the healthy ones by up to 2^1200.
    choices = np.array([-1000, -900, -600, -450, -300, -150, -100, 0, 100, 150, 300, 450, 600, 900, 1000])
    # First small healthy columns and large lost contributions (u near 2^900: the Gram route's G^{-1} b leaves
    # the range before the normalisation), then random ones.
    exps = [(-150, 600, 150), (-300, 300, 300), (-450, 0, 450), (-100, 900, -100), (-150, 750, 0)] * 2
    while len(exps) < len(J0):
        a, g, be = rng.choice(choices, 3)
        if abs(g + be) <= 1000 and abs(g + be - a) <= 1000 and abs(a - g) <= 1200 and (a, g, be) != (0, 0, 0):
            exps.append((a, g, be))
    a, g, be = (np.array(e) for e in zip(*exps, strict=True))
    alpha, gamma, beta = np.ldexp(1.0, a), np.ldexp(1.0, g), np.ldexp(1.0, be)
    J = J0 * np.where(mask, gamma[:, None], alpha[:, None])[:, None, :]
    qd = qd0 * beta[:, None]
    with np.errstate(**FLOAT_ERRORS):
        cf = batch_closed_form.closed_form(J, qd, mask, *_unbounded(qd))
    np.testing.assert_array_equal(cf.b, cf0.b * (gamma * beta)[:, None])
    np.testing.assert_array_equal(cf.u, cf0.u * (gamma * beta / alpha)[:, None])
    np.testing.assert_array_equal(cf.jump, cf0.jump * (gamma * beta)[:, None])
    np.testing.assert_array_equal(cf.qd_after, np.where(mask, 0.0, qd + cf.u))
    np.testing.assert_allclose(cf.jump_norm, cf0.jump_norm * (gamma * beta), rtol=1e-15)
    assert (cf.jump_norm > 0).sum() > 10 and (cf.b == 0).all(axis=1).sum() > 10


@pytest.mark.parametrize("m", [3, 6])
def test_velocities_after_the_fault_and_jump_norms_of_moderate_members(m):
    rng = np.random.default_rng(30 + m)
    J, qd, mask = _stack(rng, 40, m)
    cf = batch_closed_form.closed_form(J, qd, mask, *_unbounded(qd))
    u_ref, jump_ref, _ = _reference(J, qd, mask)
    np.testing.assert_allclose(cf.qd_after, np.where(mask, 0.0, qd + u_ref), rtol=0, atol=1e-10)
    np.testing.assert_allclose(cf.jump_norm, np.linalg.norm(jump_ref, axis=1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("m", [3, 6])
def test_a_member_with_zero_healthy_columns_gets_no_correction_quietly(m):
    """A member whose healthy columns are all zero: u = 0, the jump is -b (nothing is recovered)."""
    rng = np.random.default_rng(5)
    J, qd, mask = _stack(rng, 4, m)
    J[2] *= mask[2]
    with np.errstate(**FLOAT_ERRORS):
        cf = batch_closed_form.closed_form(J, qd, mask, *_unbounded(qd))
    assert (cf.u[2] == 0).all()
    np.testing.assert_array_equal(cf.jump[2], -cf.b[2])


def _scaled_stack(rng, B: int, n: int = 7):
    """Members of every size 1e-306..1e302 for J_H and 1e-300..1e300 for b, some with J_H or b zero, and
    bounds: some excluding u = 0 (lb > 0 or ub < 0, on healthy and locked joints), some infinite."""
    m = 6
    J = rng.standard_normal((B, m, n)) * 10.0 ** rng.uniform(-306, 302, B)[:, None, None]
    b = rng.standard_normal((B, m)) * 10.0 ** rng.uniform(-300, 300, B)[:, None]
    healthy = rng.random((B, n)) < 0.7
    healthy[:, 0] = True
    J[::7] = 0.0
    b[1::3] = 0.0
    lb = -rng.uniform(0.5, 2.0, (B, n)) * 10.0 ** rng.uniform(-5, 5, B)[:, None]
    ub = -lb
    forcing = rng.random((B, n)) < 0.2
    lb[forcing] = rng.uniform(0.1, 3.0, forcing.sum()) * 10.0 ** rng.uniform(-300, 300, forcing.sum())
    backing = rng.random((B, n)) < 0.2
    ub[backing] = -rng.uniform(0.1, 3.0, backing.sum()) * 10.0 ** rng.uniform(-300, 300, backing.sum())
    lb[rng.random((B, n)) < 0.1] = np.inf    # a bound that excludes every u: skipped, as Scaling.of does
    lb[rng.random((B, n)) < 0.2] = -np.inf
    ub[rng.random((B, n)) < 0.2] = np.inf
    return J, healthy, b, np.minimum(lb, np.inf), ub


def test_scalings_are_those_of_scaling_of_per_member():
    """s_J and s_u equal (powers of two), the norms to rounding, for 400 members across the range."""
    rng = np.random.default_rng(6)
    J, healthy, b, lb, ub = _scaled_stack(rng, 400)
    # Extremes of the clamp of the power of two: ||J_H|| beyond 2^1000 and below 2^-1000, and ||b|| / s_J too.
    J[3] = np.full(J[3].shape, 1e302)
    J[4] = np.full(J[4].shape, 1e-306)
    b[4] = 1.0
    b[5], J[5] = 1e-300, np.ones(J[5].shape) * 1e5
    with np.errstate(over="ignore", under="ignore"):  # as its callers: ||b|| / s_J overflows where u would
        s_J, s_u, nJ, nb = batch_closed_form.scalings(J, healthy, b, lb, ub)
    pushes = 0
    for i in range(len(J)):
        h = healthy[i]
        ref = Scaling.of(J[i][:, h], b[i], lb[i][h], ub[i][h])
        assert (s_J[i], s_u[i]) == (ref.jacobian, ref.velocity), i
        np.testing.assert_allclose([nJ[i], nb[i]], [ref.jacobian_norm, ref.b_norm], rtol=1e-14, atol=0)
        pushes += nb[i] == 0 and ref.velocity != 1.0
    assert pushes > 10
    assert s_J[3] == 2.0**999 and s_J[4] == 2.0**-1001 and s_u[4] == 2.0**999 and s_u[5] == 2.0**-1001


def test_power_of_two_is_that_of_the_scaling_module_per_entry():
    from ftqp.qp.scaling import _power_of_two
    x = np.array([1.0, 0.75, 1.5, 3.0, 1e-310, 1e-300, 1e300, 1.7e308, 2.0**-1000, 2.0**1000])
    np.testing.assert_array_equal(batch_closed_form.power_of_two(x), [_power_of_two(v) for v in x])


BEYOND = ("||J_H|| or the lost contribution ||b|| exceeds the floating-point range (1.8e308); rescale J or qd "
          "(the answer scales with them)")


@pytest.mark.parametrize(("count", "more"), [(10, ""), (11, " and 1 more"), (13, " and 3 more")])
@pytest.mark.parametrize("beyond", ["J_H", "b"])
def test_members_beyond_the_range_are_named(count, more, beyond):
    """solve_batch refuses them by their 0-based indices, the first 10 and how many more; ftqp.solve refuses
    each of them too."""
    rng = np.random.default_rng(7)
    J, qd, mask = _stack(rng, 40, 6)
    qd[:, 0], mask[:, 0] = 1.0, True
    bad = np.sort(rng.choice(40, count, replace=False))
    if beyond == "J_H":
        J[bad] = np.where(mask[bad, None, :], J[bad], 1.5e308)   # every entry finite, ||J_H|| not
        qd[bad] *= ~mask[bad]                                      # b = 0
    else:
        J[bad, :, 0] = 1.5e308                                     # b = J_L qd_L overflows
        qd[bad, 0] = 10.0
    with np.errstate(**FLOAT_ERRORS):
        with pytest.raises(InputError) as info:
            ftqp.solve_batch(J, qd, mask)
    assert str(info.value) == f"members {bad[:10].tolist()}{more} (0-based): {BEYOND}"
    with pytest.raises(InputError):
        ftqp.solve(J[bad[0]], qd[bad[0]], np.flatnonzero(mask[bad[0]]).tolist())

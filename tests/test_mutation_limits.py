"""Behaviours of ftqp.Limits, the conflict policy and the fault model that a mutmut run found untested.

Each test states a rule of docs/qp.md (section 1) or of the docstrings and checks it against
intervals worked out by hand in the test, not against ftqp's own output. docs/testing.md lists the
mutation run these close.
"""

from __future__ import annotations

import re
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import ftqp
from ftqp import fault
from ftqp.errors import InfeasibleBoundsError, LimitsError, ShapeError
from ftqp.limits import PRIORITY, braking_speed

# ---------------------------------------------------------------- the conflict policy (ftqp/conflicts.py)


def _position_dqd_velocity(qd, dqd_max, q_min, q_max, qd_max):
    """One joint: ``dqd`` around ``qd``, position 1 s ahead from q = 0, velocity ``|qd_after| <= qd_max``."""
    return ftqp.Limits(qd_max=[qd_max], dqd_max=[dqd_max], q=[0.0], q_min=[q_min], q_max=[q_max], dt=1.0)


def test_intervals_that_touch_do_not_conflict():
    """dqd [0.5, 1.5] and position [-2, 0.5] meet at 0.5: only the velocity limit [-0.3, 0.3] yields."""
    lim = _position_dqd_velocity(1.0, 0.5, -2.0, 0.5, 0.3)
    lb, ub, conflicts = lim.resolve(np.array([1.0]))
    assert (lb[0], ub[0]) == (-0.5, -0.5)  # qd_after = 0.5
    assert [(c.yielded, c.kept, c.qd_after) for c in conflicts] == [("velocity", "dqd", 0.5)]
    # The mirror image: dqd [-1.5, -0.5] and position [-0.5, 2] meet at -0.5.
    lim = _position_dqd_velocity(-1.0, 0.5, -0.5, 2.0, 0.3)
    lb, ub, conflicts = lim.resolve(np.array([-1.0]))
    assert (lb[0], ub[0]) == (0.5, 0.5)
    assert [(c.yielded, c.kept, c.qd_after) for c in conflicts] == [("velocity", "dqd", -0.5)]


def test_every_limit_that_yields_is_recorded():
    """dqd [0.5, 1.5]; position [-2, 0.2] and velocity [-0.3, 0.3] lie below it: two conflicts, in PRIORITY order."""
    lim = _position_dqd_velocity(1.0, 0.5, -2.0, 0.2, 0.3)
    lb, ub, conflicts = lim.resolve(np.array([1.0]))
    assert (lb[0], ub[0]) == (-0.5, -0.5)
    assert [(c.joint, c.yielded, c.kept) for c in conflicts] == [(0, "position", "dqd"), (0, "velocity", "dqd")]
    assert conflicts[0].yielded_range == (-2.0, 0.2) and conflicts[0].kept_range == (0.5, 1.5)
    assert conflicts[1].kept_range == (0.5, 0.5)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_of_two_limits_that_set_the_same_end_the_higher_priority_one_is_kept(sign):
    """dqd and position both end at 0.5 (or -0.5); the velocity limit that yields yields to dqd, ranked higher."""
    if sign > 0:
        lim = _position_dqd_velocity(1.0, 0.5, 0.5, 3.0, 0.3)  # dqd [0.5, 1.5], position [0.5, 3]
    else:
        lim = _position_dqd_velocity(-1.0, 0.5, -3.0, -0.5, 0.3)  # dqd [-1.5, -0.5], position [-3, -0.5]
    _, _, (c,) = lim.resolve(np.array([sign]))
    assert (c.yielded, c.kept, c.qd_after) == ("velocity", "dqd", 0.5 * sign)
    assert PRIORITY.index("dqd") < PRIORITY.index("position")


def test_conflicts_name_their_joint_among_the_healthy_ones():
    """Joints 1 and 3 (0-based) conflict; asking for healthy joints [1, 2, 3] still names them 1 and 3."""
    qd = np.array([0.0, 1.0, 0.0, -1.0])
    lim = ftqp.Limits(qd_max=0.3, dqd_max=0.5, n=4)
    lb, ub, conflicts = lim.resolve(qd, [1, 2, 3])
    assert [(c.joint, c.yielded, c.kept, c.qd_after) for c in conflicts] == [
        (1, "velocity", "dqd", 0.5), (3, "velocity", "dqd", -0.5)]
    np.testing.assert_array_equal(lb, [-0.5, -0.3, 0.5])
    np.testing.assert_array_equal(ub, [-0.5, 0.3, 0.5])
    # bounds() is resolve() without the records, on the same joints.
    for a, b in zip(lim.bounds(qd, [1, 2, 3]), (lb, ub), strict=True):
        np.testing.assert_array_equal(a, b)


def test_every_infeasible_joint_is_reported():
    """Joints 2 and 4 (1-based) have acceleration and dqd intervals that do not meet: both are named."""
    qd = np.array([0.1, 1.0, 0.1, -1.0])
    qd_prev = np.array([0.1, 0.0, 0.1, 0.0])
    lim = ftqp.Limits(dqd_max=0.2, qd_prev=qd_prev, qdd_max=10.0, dt=0.01)  # acceleration: qd_prev +- 0.1
    with pytest.raises(InfeasibleBoundsError) as info:
        lim.resolve(qd)
    assert info.value.joints == [1, 3]
    # qd_after must lie in [-0.1, 0.1] (acceleration) and in [0.8, 1.2] / [-1.2, -0.8] (dqd).
    np.testing.assert_allclose(info.value.lower, [0.8 - 1.0, -0.1 + 1.0])
    np.testing.assert_allclose(info.value.upper, [0.1 - 1.0, -0.8 + 1.0])
    lead, parts = str(info.value).split(": ", 1)
    assert lead == ("the joint limits cannot all hold after the fault (joints numbered 1..n; acceleration and "
                    "dqd_max are actuator limits, which never yield)")
    assert parts.split("; ") == [
        "joint 2: the acceleration limit needs -0.1 <= qd_after <= 0.1 rad/s but the dqd limit needs "
        "0.8 <= qd_after <= 1.2 rad/s (qd before the fault 1 rad/s)",
        "joint 4: the acceleration limit needs -0.1 <= qd_after <= 0.1 rad/s but the dqd limit needs "
        "-1.2 <= qd_after <= -0.8 rad/s (qd before the fault -1 rad/s)",
    ]


# ---------------------------------------------------------------- Limits: each kind and its data


def test_equal_ends_are_a_range_of_one_point():
    """``qd_min = qd_max`` (and ``q_min = q_max``) is a range of one point, not an empty one."""
    lim = ftqp.Limits(qd_min=[0.3, -1.0], qd_max=[0.3, 1.0])
    lb, ub = lim.bounds(np.array([0.1, 0.0]))
    np.testing.assert_allclose(lb, [0.2, -1.0])
    np.testing.assert_allclose(ub, [0.2, 1.0])
    pos = ftqp.Limits(q=[0.5], q_min=[0.5], q_max=[0.5], dt=0.1)
    np.testing.assert_array_equal(pos.bounds(np.array([0.2])), ([-0.2], [-0.2]))


def test_a_velocity_limit_on_one_side_only():
    """``qd_min`` finite, ``qd_max`` infinite: the lower velocity bound holds, there is no upper one."""
    lim = ftqp.Limits(qd_min=[-0.5, -0.5], qd_max=[np.inf, np.inf])
    qd = np.array([0.2, -0.1])
    lb, ub = lim.bounds(qd)
    np.testing.assert_allclose(lb, -0.5 - qd)
    assert np.all(np.isinf(ub))
    assert "velocity" in lim.kinds()


def test_a_position_limit_on_one_side_only():
    """``q_min`` alone (or ``q_max`` alone) bounds the position one step ahead on that side."""
    dt, q = 0.1, np.array([0.0, 0.2])
    low = ftqp.Limits(q=q, q_min=[-0.05, 0.1], dt=dt)
    lb, ub = low.bounds(np.zeros(2))
    np.testing.assert_allclose(lb, (np.array([-0.05, 0.1]) - q) / dt)
    assert np.all(np.isinf(ub))
    high = ftqp.Limits(q=q, q_max=[0.05, 0.3], dt=dt)
    lb, ub = high.bounds(np.zeros(2))
    np.testing.assert_allclose(ub, (np.array([0.05, 0.3]) - q) / dt)
    assert np.all(np.isinf(lb))


def test_dqd_alone_bounds_only_the_change():
    """With ``dqd_max`` only, no kind bounds qd_after itself (``after_min = -inf``, ``after_max = inf``)."""
    lim = ftqp.Limits(dqd_max=[0.2, 0.3])
    np.testing.assert_array_equal(lim.after_min, [-np.inf, -np.inf])
    np.testing.assert_array_equal(lim.after_max, [np.inf, np.inf])
    np.testing.assert_array_equal(lim.bounds(np.array([5.0, -5.0])), ([-0.2, -0.3], [0.2, 0.3]))


def test_scalar_limits_fit_any_velocity_vector():
    """Scalar-only limits (no ``n``) give each kind as an interval for the ``qd`` they are asked about."""
    lim = ftqp.Limits(qd_max=1.0, dqd_max=0.5)
    qd = np.array([0.1, 0.2, 0.3])
    kinds = lim.kinds(qd)
    np.testing.assert_allclose(kinds["dqd"][0], qd - 0.5)
    np.testing.assert_allclose(kinds["dqd"][1], qd + 0.5)
    np.testing.assert_array_equal(np.broadcast_to(kinds["velocity"][1], 3), [1.0, 1.0, 1.0])


def test_a_joint_without_an_acceleration_limit_has_no_braking_bound():
    """``qdd_max = inf`` on joint 2: no braking bound there, and no NaN or warning on the way; joint 1 brakes."""
    q, q_min, q_max, dt = np.array([0.9, 0.9]), np.array([-1.0, -1.0]), np.array([1.0, 1.0]), 0.01
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lim = ftqp.Limits(q=q, q_min=q_min, q_max=q_max, dt=dt, qd_prev=[0.0, 0.0], qdd_max=[5.0, np.inf])
    lo, hi = lim.kinds()["braking"]
    assert hi[0] == pytest.approx(braking_speed(np.array([0.1]), np.array([5.0]), dt)[0], rel=1e-15)
    assert hi[0] == pytest.approx(max(np.sqrt(2 * 5.0 * 0.1) - 5.0 * dt / 2, min(0.1 / dt, 5.0 * dt)), rel=1e-15)
    assert lo[0] == pytest.approx(-(np.sqrt(2 * 5.0 * 1.9) - 5.0 * dt / 2), rel=1e-15)
    assert (lo[1], hi[1]) == (-np.inf, np.inf)
    # The acceleration limit of joint 2 is infinite too, so only the position limit binds it.
    lb, ub = lim.bounds(np.zeros(2))
    assert ub[1] == pytest.approx(0.1 / dt) and lb[1] == pytest.approx(-1.9 / dt)


def test_the_number_of_joints():
    assert ftqp.Limits(qd_max=1.0, n=1).bounds(np.array([0.5])) == ([-1.5], [0.5])
    with pytest.raises(LimitsError, match=r"^n must be a positive number of joints, got True$"):
        ftqp.Limits(qd_max=1.0, n=True)
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(qd_max=[1.0, 1.0, 1.0], n=4)
    assert str(info.value) == "limit vectors must all have one entry per joint; got lengths {'n': 4, 'qd_max': 3}"


# ---------------------------------------------------------------- Limits: messages name the problem


_VALID = {"qd_min": [-1.0, -1.0], "qd_max": [1.0, 1.0], "dqd_max": [0.5, 0.5], "q": [0.0, 0.0],
          "q_min": [-1.0, -1.0], "q_max": [1.0, 1.0], "dt": 0.01, "qd_prev": [0.0, 0.0], "qdd_max": [5.0, 5.0]}


@pytest.mark.parametrize("name", ["qd_min", "qd_max", "dqd_max", "q", "q_min", "q_max", "qd_prev", "qdd_max"])
def test_nan_is_reported_by_argument_and_joint(name):
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(**{**_VALID, name: [0.5, np.nan]})
    assert str(info.value) == f"{name} contains NaN at joints [2] (1-based)"


@pytest.mark.parametrize("name", ["q", "qd_prev"])
def test_positions_and_the_previous_command_must_be_finite(name):
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(**{**_VALID, name: [np.inf, 0.0]})
    assert str(info.value) == f"{name} must be finite, got inf at joints [1] (1-based)"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "Limits needs at least one of qd_min, qd_max, dqd_max, q_min, q_max, qdd_max"),
        ({"dqd_max": [0.1, 0.0, -0.2]}, "dqd_max must be positive; got [0.0, -0.2] at joints [2, 3] (1-based)"),
        ({"q": [0, 0], "q_min": [1, -1], "q_max": [-1, 1], "dt": 0.01},
         "position (q_min..q_max) range is empty at joints [1] (1-based): min=[1.0], max=[-1.0]"),
        ({"q": [0, 0], "dt": 0.01}, "q is given without q_min or q_max: nothing to enforce"),
        ({"q_min": [-1, -1], "dt": 0.01}, "q_min/q_max need the current positions q (and dt)"),
        ({"q": [0, 0], "q_max": [1, 1]}, "q is given but dt is not: position limits are enforced one step dt ahead"),
        ({"qd_prev": [0, 0], "dt": 0.01}, "qd_prev is given without qdd_max: nothing to enforce"),
        ({"qd_prev": [0, 0], "qdd_max": 1.0},
         "qd_prev and qdd_max need dt: the acceleration limit is |qd_after - qd_prev| <= qdd_max dt"),
        ({"qdd_max": 1.0, "dt": 0.01},
         "qdd_max needs qd_prev and dt (acceleration limit) or q, q_min/q_max and dt (braking)"),
        ({"qd_max": 1.0, "q": [0.0], "q_max": [1.0], "dt": "soon"}, "dt must be a number of seconds, got 'soon'"),
        ({"qd_max": 1.0, "q": [0.0], "q_max": [1.0], "dt": True}, "dt must be a number of seconds, got True"),
        ({"qd_max": 1.0, "q": [0.0], "q_max": [1.0], "dt": np.complex128(0.01)},
         "dt must be a number of seconds, got np.complex128(0.01+0j)"),
        ({"jump_max": 0.1, "dqd_max": 0.1}, "jump_max is the old name of dqd_max: give one of them"),
    ],
)
def test_limit_errors_are_one_line_and_name_the_problem(kwargs, message):
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(**kwargs)
    assert str(info.value) == message


def test_the_old_name_warns_with_the_new_name():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ftqp.Limits(jump_max=0.1)
    (w,) = caught
    assert w.category is FutureWarning
    assert str(w.message) == ("Limits(jump_max=...) is now Limits(dqd_max=...): 'jump' means the end-effector "
                              "velocity jump")


@pytest.mark.parametrize(
    ("kwargs", "kinds"),
    [
        ({"qd_max": [1.0, 2.0]}, ["velocity"]),
        ({"dqd_max": 0.1}, ["dqd"]),
        ({"qd_max": 1.0, "dqd_max": 0.1, "n": 3}, ["dqd", "velocity"]),
        ({"dqd_max": 0.1, "qd_prev": [0.0, 0.0], "qdd_max": 5.0, "dt": 0.01}, ["acceleration", "dqd"]),
        ({"qd_max": 1.0, "dqd_max": 0.1, "q": [0.0, 0.0], "q_min": -1.0, "q_max": 1.0, "dt": 0.01,
          "qd_prev": [0.0, 0.0], "qdd_max": 5.0}, list(PRIORITY)),
        ({"q": [0.0], "q_min": -1.0, "dt": 0.5}, ["position"]),
        ({"qd_max": [np.inf, np.inf]}, []),
    ],
)
def test_repr_lists_the_kinds_that_are_on_in_priority_order(kwargs, kinds):
    lim = ftqp.Limits(**kwargs)
    n = lim.n or "any"
    dt = f", dt={kwargs['dt']} s" if "dt" in kwargs else ""
    assert repr(lim) == f"Limits(n={n}, {', '.join(kinds) or 'none'}{dt})"
    assert kinds == [k for k in PRIORITY if k in lim.kinds(np.zeros(lim.n or 2))]


# ---------------------------------------------------------------- Limits.from_arm


def _arm(n=2, **stored):
    fields = {"n": n, "qd_max": None, "qdd_max": None, "q_min": None, "q_max": None, **stored}
    return SimpleNamespace(**fields)


def test_from_arm_with_only_an_upper_position_limit():
    arm = _arm(q_max=np.array([1.0, 2.0]))
    lim = ftqp.Limits.from_arm(arm, q=np.array([0.5, 0.5]), dt=0.1)
    lb, ub = lim.bounds(np.zeros(2))
    np.testing.assert_allclose(ub, [5.0, 15.0])
    assert np.all(np.isinf(lb)) and lim.dt == 0.1


def test_from_arm_flags_switch_off_what_they_name():
    arm = _arm(qd_max=np.array([1.0, 1.0]), qdd_max=np.array([4.0, 4.0]), q_min=np.array([-1.0, -1.0]),
               q_max=np.array([1.0, 1.0]), name="toy")
    q, qd_prev, dt = np.array([0.9, 0.0]), np.array([0.2, 0.0]), 0.01
    full = ftqp.Limits.from_arm(arm, q=q, dt=dt, qd_prev=qd_prev)
    assert list(full.kinds()) == ["acceleration", "position", "braking", "velocity"]
    no_brake = ftqp.Limits.from_arm(arm, q=q, dt=dt, qd_prev=qd_prev, braking=False)
    assert list(no_brake.kinds()) == ["acceleration", "position", "velocity"]
    # Without the acceleration limit, qd_prev has nothing to bound and is not an error (braking has its own flag).
    no_acc = ftqp.Limits.from_arm(arm, q=q, dt=dt, qd_prev=qd_prev, acceleration=False)
    assert list(no_acc.kinds()) == ["position", "braking", "velocity"]
    assert list(ftqp.Limits.from_arm(arm, q=q, dt=dt, qd_prev=qd_prev, acceleration=False,
                                     braking=False).kinds()) == ["position", "velocity"]
    # dqd_max = qdd_max dt (a float vector), without qd_prev.
    dqd = ftqp.Limits.from_arm(arm, dt=dt, position=False)
    np.testing.assert_allclose(dqd.dqd_max, [0.04, 0.04])
    assert dqd.dqd_max.dtype == np.float64


def test_from_arm_checks_the_sizes_against_the_arm():
    arm = _arm(n=3, qd_max=np.array([1.0, 1.0]))
    with pytest.raises(LimitsError, match=r"got lengths \{'n': 3, 'qd_max': 2\}"):
        ftqp.Limits.from_arm(arm)


@pytest.mark.parametrize(
    ("stored", "kwargs", "missing"),
    [
        ({}, {}, "no velocity limits, no acceleration limits, no position limits"),
        ({"qdd_max": np.ones(2)}, {}, "no velocity limits, no dt for its acceleration limits, no position limits"),
        ({"q_max": np.ones(2)}, {}, "no velocity limits, no acceleration limits, no q for its position limits"),
        ({"q_min": -np.ones(2)}, {"acceleration": False}, "no velocity limits, no q for its position limits"),
        ({"qdd_max": np.ones(2)}, {"position": False}, "no velocity limits, no dt for its acceleration limits"),
        ({"qd_max": np.ones(2)}, {"velocity": False, "acceleration": False, "position": False}, "no velocity limits"),
    ],
)
def test_from_arm_says_which_limits_are_missing(stored, kwargs, missing):
    named = ftqp.Limits.from_arm  # an arm without a name is named '' in the message
    with pytest.raises(LimitsError) as info:
        named(_arm(**stored), **kwargs)
    assert str(info.value) == f"arm '' gives no limits here: {missing}"
    with pytest.raises(LimitsError, match=r"^arm 'toy' gives no limits here"):
        named(_arm(name="toy", **stored), **kwargs)


# ---------------------------------------------------------------- the fault model (ftqp/fault.py)


def test_reduced_jacobian_and_one_based_names():
    J = np.arange(12.0).reshape(2, 6)
    np.testing.assert_array_equal(fault.reduced_jacobian(J, [4, 1]), np.delete(J, [1, 4], axis=1))
    assert ftqp.Fault.of(6, [4, 1]).one_based() == (2, 5)


def test_perturbation_is_the_fault_as_a_change_of_J_and_qd():
    """Eq. 18-19: ``(J + dJ)(qd + dqd) = J_H qd_H``, with ``dqd = -qd`` on the locked joints only."""
    rng = np.random.default_rng(5)
    J, qd = rng.standard_normal((3, 5)), rng.standard_normal(5)
    dJ, dqd = fault.perturbation(J, qd, [1, 3])
    np.testing.assert_array_equal(dqd, [0.0, -qd[1], 0.0, -qd[3], 0.0])
    np.testing.assert_allclose((J + dJ) @ (qd + dqd), J[:, [0, 2, 4]] @ qd[[0, 2, 4]], rtol=1e-14, atol=1e-15)


def test_jump_is_the_change_of_end_effector_velocity():
    rng = np.random.default_rng(6)
    J, qd, u = rng.standard_normal((3, 5)), rng.standard_normal(5), rng.standard_normal(5)
    after = np.where(np.isin(np.arange(5), [0, 2]), 0.0, qd + u)  # locked joints stop
    np.testing.assert_allclose(fault.jump(J, qd, [0, 2], u), J @ after - J @ qd, rtol=1e-13, atol=1e-14)
    with pytest.raises(ShapeError, match=r"^u must have length 5, got 4$"):
        fault.jump(J, qd, [0, 2], u[:4])


def test_fault_input_errors_name_the_argument():
    J = np.ones((2, 4))
    with pytest.raises(ShapeError, match=r"^qd has length 3 but J has 4 columns$"):
        fault.check_inputs(J, [0.1, 0.2, 0.3], [0])
    with pytest.raises(ftqp.errors.NonFiniteError, match=r"^qd contains NaN or inf$"):
        fault.check_inputs(J, [0.1, np.nan, 0.3, 0.4], [0])
    with pytest.raises(ShapeError, match=re.escape("fault set size must be in 1..3 for 4 joints, got 4")):
        list(fault.fault_sets(4, size=4))


# ---------------------------------------------------------------- Limits.bounds and from_arm: their checks


def test_bounds_checks_qd_against_the_limits_size_by_name():
    lim = ftqp.Limits(dqd_max=np.arange(1.0, 6.0))
    with pytest.raises(ShapeError) as info:
        lim.bounds(np.ones(4))
    assert str(info.value) == "qd must have length 5, got 4"
    with pytest.raises(ShapeError) as info:
        lim.bounds(np.ones((5, 1)))
    assert str(info.value) == "qd must be 1-D, got shape (5, 1)"


def test_bounds_of_every_joint_healthy_is_the_default():
    lim = ftqp.Limits(qd_min=-np.arange(1.0, 6.0), qd_max=np.arange(1.0, 6.0))
    qd = np.array([0.5, -0.5, 1.0, 0.0, 2.0])
    for healthy in ([0, 1, 2, 3, 4], np.arange(5), (4, 3, 2, 1, 0)):
        lb, ub = lim.bounds(qd, healthy)
        order = [int(k) for k in healthy]
        np.testing.assert_array_equal(lb, (-np.arange(1.0, 6.0) - qd)[order])
        np.testing.assert_array_equal(ub, (np.arange(1.0, 6.0) - qd)[order])


def test_from_arm_names_what_it_got():
    with pytest.raises(LimitsError) as info:
        ftqp.Limits.from_arm("panda", q=np.zeros(7), dt=0.01)
    assert str(info.value) == "arm must be an arm with stored limits (ftqp.models), got 'panda'"


def test_a_complex_limit_is_named_with_its_values():
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(qd_max=[1 + 2j, 1])
    assert str(info.value) == "qd_max must be real, got complex values [(1+2j), 1]"


def test_a_non_numeric_limit_is_named_with_its_value():
    with pytest.raises(LimitsError) as info:
        ftqp.Limits(qd_max="fast")
    assert str(info.value) == "qd_max must be a number or a numeric vector, got 'fast'"


# ---------------------------------------------------------------- braking_speed's checks (ftqp.limits.braking_speed)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (([1.0, np.nan], 1.0, 0.1), "d contains NaN at joints [2] (1-based)"),
        ((1.0, [1.0, np.nan], 0.1), "qdd_max contains NaN at joints [2] (1-based)"),
        ((1.0, [2.0, np.inf], 0.1), "qdd_max must be finite, got inf at joints [2] (1-based)"),
        ((1.0, None, 0.1), "d and qdd_max must be numbers or vectors of one length, got array(1.), None"),
        ((None, 1.0, 0.1), "d and qdd_max must be numbers or vectors of one length, got None, array(1.)"),
        (([1.0, 2.0], [1.0, 2.0, 3.0], 0.1),
         "d and qdd_max must be numbers or vectors of one length, got array([1., 2.]), array([1., 2., 3.])"),
        (([1.0, 2.0], [1.0], 0.1),
         "d and qdd_max must be numbers or vectors of one length, got array([1., 2.]), array([1.])"),
        (([0.0, -0.5, 0.5, 2.0], 1.0, 0.1), "d must be >= 0 (the distance to the limit), got [-0.5]"),
        ((1.0, [1.0, 0.0, -2.0], 0.1), "qdd_max must be positive; got [0.0, -2.0] at joints [2, 3] (1-based)"),
        ((1.0, 1.0, -0.1), "dt must be a positive finite number of seconds, got -0.1"),
        ((1.0, 1.0, 0), "dt must be a positive finite number of seconds, got 0"),
        ((1.0, 1.0, np.inf), "dt must be a positive finite number of seconds, got inf"),
        ((1.0, 1.0, np.nan), "dt must be a positive finite number of seconds, got nan"),
        ((1.0, 1.0, True), "dt must be a positive finite number of seconds, got True"),
        ((1.0, 1.0, "0.1"), "dt must be a positive finite number of seconds, got '0.1'"),
    ],
)
def test_braking_speed_names_each_bad_argument(args, message):
    """Each bad argument of the public ``braking_speed``: a LimitsError whose one line names it and its value
    (a distance of exactly 0 is allowed, so only the negative one is named)."""
    with pytest.raises(LimitsError) as info:
        braking_speed(*args)
    assert str(info.value) == message


def test_braking_speed_of_numbers_and_vectors_by_hand():
    """``max(sqrt(2 a d) - a dt / 2, min(d / dt, a dt))``: a = 3, dt = 0.1, d = 2 gives sqrt(12) - 0.15; d = 0
    gives 0; d = 0.01 (below one acceleration step) gives d / dt = 0.1; a scalar meets a vector of either."""
    dt = 0.1
    far = np.sqrt(12.0) - 0.15
    assert float(braking_speed(2.0, 3.0, dt)) == pytest.approx(far, rel=1e-15)
    np.testing.assert_allclose(braking_speed([2.0, 0.0, 0.01], 3.0, dt), [far, 0.0, 0.1], rtol=1e-15, atol=0)
    np.testing.assert_allclose(braking_speed(2.0, [3.0, 1.0], dt), [far, max(2.0 - 0.05, 0.1)], rtol=1e-15)

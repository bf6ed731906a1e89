"""The built-in robot models of :mod:`ftqp.models`.

Every model's Jacobian is checked against central finite differences of its own
``fk`` in both frames; every model's pose is checked at a configuration whose
answer is known independently (a hand derivation from the published dimensions,
or a number printed by the Robotics Toolbox for Python's own tests); the paper's
arms reproduce the printed Jacobians of Eq. 59 and Eq. 63.
"""

from __future__ import annotations

import ast

import numpy as np
import pytest

from ftqp import DHArm, models
from ftqp.arms import joint_box
from ftqp.errors import UnknownNameError

FD_STEP = 1e-6
FD_TOL = 1e-6

MODEL_NAMES = sorted(models.MODELS)


def _vee(S: np.ndarray) -> np.ndarray:
    """The vector of the skew-symmetric part of a 3 x 3 matrix."""
    A = 0.5 * (S - S.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def finite_difference_jacobian(arm: DHArm, q: np.ndarray, frame: str = "base", h: float = FD_STEP) -> np.ndarray:
    """The 6 x n geometric Jacobian by central differences of ``arm.fk``.

    Linear rows from the difference of positions; angular rows from the
    difference of rotations, ``omega^ = dR R^T``. For ``frame="ee"`` both are
    rotated into the end-effector frame, ``R^T v`` and ``R^T omega``.
    """
    q = np.asarray(q, dtype=float)
    T = arm.fk(q)
    R = T[:3, :3]
    J = np.empty((6, arm.n))
    for i in range(arm.n):
        step = np.zeros(arm.n)
        step[i] = h
        Tp, Tm = arm.fk(q + step), arm.fk(q - step)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        w = _vee((Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R.T)
        if frame == "ee":
            v, w = R.T @ v, R.T @ w
        J[:, i] = np.concatenate([v, w])
    return J


def _random_configurations(arm: DHArm, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = joint_box(arm)
    return rng.uniform(lo, hi, size=(count, arm.n))


# --- Jacobian against finite differences ------------------------------------


@pytest.mark.parametrize("frame", ["base", "ee"])
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_jacobian_matches_finite_differences(name, frame):
    arm = models.get(name)
    for q in _random_configurations(arm, count=6, seed=sum(map(ord, name + frame))):
        J = arm.jacobian(q, frame=frame, rows="full")
        J_fd = finite_difference_jacobian(arm, q, frame=frame)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=FD_TOL, err_msg=f"{name}, frame={frame}, q={q}")


def test_finite_difference_check_detects_a_wrong_jacobian():
    # The check must be able to fail: a Jacobian with two columns swapped is caught.
    arm = models.panda()
    q = _random_configurations(arm, 1, seed=3)[0]
    J = arm.jacobian(q)
    assert np.max(np.abs(J[:, [1, 0, 2, 3, 4, 5, 6]] - finite_difference_jacobian(arm, q))) > 100 * FD_TOL


# --- independent reference poses --------------------------------------------


def test_panda_flange_at_zero():
    # Franka's table at q = 0: x = 0.0825 - 0.0825 + 0.088, z = 0.333 + 0.316 + 0.384 - 0.107,
    # the flange facing down (x_7 along x_0, z_7 along -z_0).
    T = models.panda().fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


# Robotics Toolbox for Python, tests/test_DHRobot.py, at q = [1, 2, ..., 7] (4 decimals).
RTB_PANDA_Q = np.arange(1.0, 8.0)
RTB_PANDA_FLANGE = np.array(  # test_fkine_all, frame 7 (its d_7 = 0.107 m is our flange)
    [[-0.5236, 0.6902, 0.4994, 0.08575], [0.8287, 0.5487, 0.1106, 0.3132], [-0.1977, 0.4718, -0.8593, 0.5321]]
)
RTB_PANDA_HAND = np.array(  # test_fkine_panda, with RTB's hand tool Tz(0.103) Rz(-pi/4)
    [[-0.8583, 0.1178, 0.4994, 0.1372], [0.1980, 0.9739, 0.1106, 0.3246], [-0.4734, 0.1938, -0.8593, 0.4436]]
)
RTB_PANDA_JACOBE = np.array(  # test_jacobe_panda, same hand tool, end-effector frame, [v; w]
    [
        [0.3058, 0.1315, -0.2364, -0.0323, 0.0018, 0.2095, 0],
        [0.0954, 0.0303, -0.0721, 0.1494, -0.0258, 0.0144, 0],
        [-0.1469, 0.3385, 0.0506, 0.0847, -0.0000, -0.0880, 0],
        [-0.4734, 0.8292, -0.0732, 0.8991, -0.2788, -0.0685, 0],
        [0.1938, 0.4271, 0.7224, 0.3461, -0.0191, 0.9976, 0],
        [-0.8593, -0.3605, 0.6876, -0.2679, -0.9602, 0.0000, 1.0000],
    ]
)


def _panda_with_rtb_hand() -> DHArm:
    p = models.panda()
    c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
    hand = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0.103], [0, 0, 0, 1]])
    return DHArm(p.a, p.alpha, p.d, convention=p.convention, tool=p.tool @ hand)


def test_panda_matches_robotics_toolbox_printed_values():
    np.testing.assert_allclose(models.panda().fk(RTB_PANDA_Q)[:3], RTB_PANDA_FLANGE, atol=6e-5)
    hand = _panda_with_rtb_hand()
    np.testing.assert_allclose(hand.fk(RTB_PANDA_Q)[:3], RTB_PANDA_HAND, atol=6e-5)
    np.testing.assert_allclose(hand.jacobian(RTB_PANDA_Q, frame="ee"), RTB_PANDA_JACOBE, atol=6e-5)


def test_iiwa7_at_zero_is_straight_up_with_kukas_axis_directions():
    arm = models.iiwa7()
    T = arm.fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.34 + 0.4 + 0.4 + 0.126], atol=1e-12)
    # A1..A7 at q = 0: z, y, z, -y, z, y, z (explicit-robotics' table of the iiwa 7's joint directions).
    axes = arm.jacobian(np.zeros(7), rows="angular").T
    expected = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(axes, expected, atol=1e-12)


def test_pa10_at_zero_is_straight_up():
    T = models.pa10().fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.315 + 0.45 + 0.50 + 0.08], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


@pytest.mark.parametrize(("name", "d1", "a2", "a3", "d4", "d5", "d6"), [
    ("ur5_dh", 0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    ("ur10_dh", 0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
])
def test_ur_zero_pose_by_hand(name, d1, a2, a3, d4, d5, d6):
    # At q = 0 the arm lies along -x (a2, a3 < 0); the wrist offsets d4 and d6 point along -y, d5 down;
    # the flange faces -y: its z axis is -y of the base, its x axis +x, its y axis +z.
    T = models.get(name).fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [a2 + a3, -(d4 + d6), d1 - d5], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_gen3_zero_pose_by_hand():
    # q = 0 is straight up (Kinova's "zero" pose): the interface module 1.1873 m above the base, 24.6 mm
    # off along -y (the offsets d2 + d4 = 11.8 + 12.8 mm), facing up with the base's orientation.
    T = models.gen3_dh().fk(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.0, -(0.0118 + 0.0128), 0.2848 + 0.4208 + 0.3143 + 0.1674], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


def test_puma560_zero_pose_by_hand():
    # qz, the "L" pose: reach a2 + a3 along x, the shoulder offset d3 along -y, pedestal d1
    # (26.45 in) plus forearm d4 up; all link frames end up parallel to the base.
    T = models.puma560().fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.4318 + 0.0203, -0.15005, 26.45 * 0.0254 + 0.4318], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    assert models.PUMA560_PEDESTAL == pytest.approx(0.67183)


def test_puma560_manipulability_matches_robotics_toolbox():
    # Robotics Toolbox for Python, tests/test_DHRobot.py, test_yoshi at qn (4 decimals), and
    # test_asada: the arm is singular at qz.
    arm = models.puma560()
    J = arm.jacobian([0, np.pi / 4, np.pi, 0, np.pi / 4, 0])
    assert abs(np.linalg.det(J)) == pytest.approx(0.0786, abs=5e-5)
    assert np.sqrt(np.linalg.det(J[:3] @ J[:3].T)) == pytest.approx(0.111181, abs=5e-5)
    assert np.sqrt(np.linalg.det(J[3:] @ J[3:].T)) == pytest.approx(2.44949, abs=5e-5)
    assert abs(np.linalg.det(arm.jacobian(np.zeros(6)))) < 1e-12


# --- limits ------------------------------------------------------------------

# Which limits each model stores (position, velocity, acceleration), as its docstring says.
STORED_LIMITS = {
    "paper_planar5": (False, False, False),
    "paper_spatial5": (False, False, False),
    "panda": (True, True, True),
    "iiwa7": (True, True, False),
    "pa10": (True, False, False),
    "puma560": (True, False, False),
    "ur5_dh": (True, True, False),
    "ur10_dh": (True, True, False),
    "gen3_dh": (True, True, False),
}


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_limits_have_the_right_length_and_signs(name):
    arm = models.get(name)
    has_q, has_qd, has_qdd = STORED_LIMITS[name]
    assert (arm.q_min is not None, arm.q_max is not None) == (has_q, has_q)
    assert (arm.qd_max is not None, arm.qdd_max is not None) == (has_qd, has_qdd)
    if has_q:
        assert arm.q_min.shape == arm.q_max.shape == (arm.n,)
        assert np.all(arm.q_min < arm.q_max)
        assert np.all(arm.q_min < 0)
        # Only the Panda's elbow (joint 4, 0-based 3) has a range that excludes zero.
        assert np.all(arm.q_max > 0) or (name == "panda" and np.flatnonzero(arm.q_max <= 0).tolist() == [3])
        finite = np.isfinite(arm.q_min) & np.isfinite(arm.q_max)
        # Only the Gen3's joints 1, 3, 5, 7 (0-based 0, 2, 4, 6) turn without limit.
        assert np.all(finite) or (name == "gen3_dh" and np.flatnonzero(~finite).tolist() == [0, 2, 4, 6])
        assert np.all(np.abs(np.r_[arm.q_min[finite], arm.q_max[finite]]) <= 2 * np.pi)
    for lim in (arm.qd_max, arm.qdd_max):
        if lim is not None:
            assert lim.shape == (arm.n,) and np.all(lim > 0)


def test_published_limit_values():
    p = models.panda()
    np.testing.assert_array_equal(p.q_max[[3, 5]], [-0.0698, 3.7525])
    np.testing.assert_array_equal(p.qd_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(p.qdd_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    i = models.iiwa7()
    np.testing.assert_allclose(np.rad2deg(i.q_max), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(np.rad2deg(i.qd_max), [98, 98, 100, 130, 140, 180, 180])
    np.testing.assert_allclose(np.rad2deg(models.pa10().q_max), [177, 94, 174, 137, 255, 165, 255])
    np.testing.assert_allclose(np.rad2deg(models.puma560().q_max), [160, 110, 135, 266, 100, 266])


# --- the paper's arms: Eq. 59 and Eq. 63 --------------------------------------

PAPER_Q = np.deg2rad([10.0, 70.0, 25.0, 65.0, 0.0])  # Tables II and VII
EQ59 = np.array([[0.64, 0.48, 0.16, 0.00, 0.00], [-0.15, 0.27, 0.27, 0.20, 0.08]])
EQ63 = np.array([[0.00, 0.00, 0.16, 0.00, 0.00], [-0.57, -0.15, 0.28, 0.20, 0.08], [-0.64, -0.48, 0.00, 0.00, 0.00]])
EQ59_MISPRINTS = [(1, 1), (1, 2)]
"""Eq. 59 prints 0.27 for J[1, 1] and J[1, 2]; the DH table gives 0.2761, which rounds to 0.28.

Eq. 63 prints 0.28 for the same quantity of the spatial arm (J[1, 2]), which
agrees with the computed value.
"""


def _planar_ee_jacobian(a, q):
    """Eq. 59 by hand: ``J[:, k] = R^T (z x (p - o_k))`` with ``p - o_k = sum_{j>k} a_j e(phi_j)``.

    In the end-effector frame, link j points along angle ``phi_j - phi_n``, with
    ``phi_j = q_1 + ... + q_j``.
    """
    phi = np.cumsum(q)
    rel = phi - phi[-1]
    J = np.zeros((2, len(a)))
    for k in range(len(a)):
        J[0, k] = -np.sum(a[k:] * np.sin(rel[k:]))
        J[1, k] = np.sum(a[k:] * np.cos(rel[k:]))
    return J


def test_eq59_jacobian_of_case_study_one():
    J = models.paper_planar5().jacobian(PAPER_Q, frame="ee", rows="xy")
    np.testing.assert_allclose(J, _planar_ee_jacobian(np.array(models.PAPER_LINK_LENGTHS), PAPER_Q), atol=1e-12)
    printed_ok = np.ones(EQ59.shape, dtype=bool)
    for idx in EQ59_MISPRINTS:
        printed_ok[idx] = False
    np.testing.assert_array_equal(np.round(J, 2)[printed_ok], EQ59[printed_ok])
    for idx in EQ59_MISPRINTS:
        assert EQ59[idx] == 0.27
        # 0.18 cos 65 deg + 0.12 + 0.08
        assert J[idx] == pytest.approx(0.18 * np.cos(np.deg2rad(65)) + 0.20, abs=1e-12)
        assert J[idx] == pytest.approx(0.2761, abs=5e-5)
        assert np.round(J[idx], 2) == 0.28


def test_eq63_jacobian_of_case_study_two():
    J = models.paper_spatial5().jacobian(PAPER_Q, frame="ee", rows="xyz")
    np.testing.assert_array_equal(np.round(J, 2) + 0.0, EQ63)


def test_base_frame_differs_from_ee_frame_for_the_paper_arm():
    # Eq. 59 is in the end-effector frame; in the base frame the same arm gives other numbers.
    arm = models.paper_planar5()
    assert not np.allclose(arm.jacobian(PAPER_Q, rows="xy"), arm.jacobian(PAPER_Q, frame="ee", rows="xy"), atol=0.01)


# --- the registry --------------------------------------------------------------


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_get_returns_a_fresh_model_of_that_name(name):
    a, b = models.get(name), models.get(name)
    assert isinstance(a, DHArm) and a is not b
    assert a.name == name
    np.testing.assert_array_equal(a.fk(np.zeros(a.n)), b.fk(np.zeros(b.n)))


def test_redundancy_of_the_built_in_arms():
    assert {name: models.get(name).n for name in MODEL_NAMES} == {
        "iiwa7": 7,
        "pa10": 7,
        "panda": 7,
        "paper_planar5": 5,
        "paper_spatial5": 5,
        "puma560": 6,
        "ur5_dh": 6,
        "ur10_dh": 6,
        "gen3_dh": 7,
    }


@pytest.mark.parametrize("bad", ["ur5", "Panda", ""])
def test_unknown_model_name(bad):
    with pytest.raises(UnknownNameError, match="built-in arms") as exc:
        models.get(bad)
    # The message lists every name that works, and each of them does.
    listed = ast.literal_eval(str(exc.value).split("built-in arms: ")[1])
    assert sorted(listed) == sorted(models.MODELS)
    assert all(models.get(name).n > 0 for name in listed)

"""The named URDF robots (ftqp.models.robot): every one loads offline, Pinocchio's reduced
models agree with ftqp.Fault, the batched chain agrees with Pinocchio, and the UR arms
agree with their published DH tables."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

import ftqp
from ftqp import models
from ftqp.arms import Arm, joint_box
from ftqp.arms.robots import ROBOTS, RobotSpec
from ftqp.errors import MissingExtraError, UnknownNameError

pin = pytest.importorskip("pinocchio")

AGREEMENT = 1e-12
JOINTS = {"panda_urdf": 7, "ur5": 6, "ur10": 6, "xarm7": 7, "jaco2": 6, "iiwa14": 7, "talos_arm_torso": 9, "gen3": 7}


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def named(request):
    return request.param, models.robot(request.param)


def _configs(arm, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = joint_box(arm)
    return rng.uniform(lo, hi, size=(count, arm.n))


def test_the_list_of_robots_is_the_one_documented():
    assert set(JOINTS) == set(ROBOTS)
    assert max(JOINTS.values()) > 7  # at least one arm with more than 7 joints


def test_every_robot_loads_with_its_limits(named):
    name, arm = named
    assert isinstance(arm, Arm) and arm.name == name
    assert arm.n == JOINTS[name] == len(arm.joint_names)
    for lim in (arm.q_min, arm.q_max, arm.qd_max):
        assert lim.shape == (arm.n,)
    assert np.all(arm.q_min < arm.q_max) and np.all(arm.qd_max > 0) and np.all(np.isfinite(arm.qd_max))


def test_fault_equals_pinocchio_reduced_model_on_every_robot(named):
    """buildReducedModel(locked at q) gives ftqp.reduced_jacobian(J(q), locked), in both frames."""
    name, arm = named
    tip = ROBOTS[name].tip
    faults = [c for r in (1, 2) for c in combinations(range(arm.n), r)]
    for q in _configs(arm, 3, seed=11):
        J = {frame: arm.jacobian(q, frame) for frame in ("base", "ee")}
        for locked in faults:
            fault = ftqp.Fault.of(arm.n, locked)
            ids = [arm.model.getJointId(arm.joint_names[k]) for k in fault.locked]
            red = pin.buildReducedModel(arm.model, ids, arm.pinocchio_q(q))
            keep = np.delete(q, list(fault.locked))
            q_red = np.concatenate([[np.cos(v), np.sin(v)] if c else [v] for v, c in
                                    zip(keep, np.delete(arm.continuous, list(fault.locked)), strict=True)])
            data, frame_id = red.createData(), red.getFrameId(tip)
            for frame, ref in (("ee", pin.LOCAL), ("base", pin.LOCAL_WORLD_ALIGNED)):
                J_red = pin.computeFrameJacobian(red, data, q_red, frame_id, ref)
                if frame == "base":  # Pinocchio's world is the URDF root; ftqp's base may sit below it
                    R = arm.fk(q)[:3, :3] @ np.array(data.oMf[frame_id].rotation).T
                    J_red = np.vstack([R @ J_red[:3], R @ J_red[3:]])
                assert np.abs(J_red - ftqp.reduced_jacobian(J[frame], fault.locked)).max() < AGREEMENT, locked


def test_batched_chain_equals_pinocchio_on_every_robot(named):
    _, arm = named
    Q = _configs(arm, 500, seed=12)
    for frame in ("base", "ee"):
        T_batch, J_batch = arm.pose_and_jacobian(Q, frame)
        for q, T, J in zip(Q, T_batch, J_batch, strict=True):
            T1, J1 = arm.pose_and_jacobian(q, frame)
            assert np.abs(J - J1).max() < AGREEMENT and np.abs(T - T1).max() < AGREEMENT


# --- UR: URDF against the published DH table ----------------------------------

UR_ROUNDING = 5e-11
"""The UR URDFs write pi/2 as 1.57079632679 and pi as 3.14159265359 (off by 5e-12 and 2e-12 rad):
their poses and Jacobians differ from the exact DH table by about that times the reach."""


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_ur_urdf_equals_its_dh_table_up_to_the_urdfs_rounding_of_pi(name):
    """URDF base = the DH base, URDF tool0 = DH frame 6: no constant offset; base_link = base Rz(pi)."""
    dh, urdf = models.get(f"{name}_dh"), models.robot(name)
    Q = np.random.default_rng(13).uniform(-np.pi, np.pi, (10_000, 6))
    exact = ROBOTS[name].file().read_text().replace("1.57079632679", repr(np.pi / 2)).replace(
        "3.14159265359", repr(np.pi))
    restored = models.from_urdf(exact, tip="tool0", base="base")
    for frame in ("base", "ee"):
        T_dh, J_dh = dh.pose_and_jacobian(Q, frame)
        T_u, J_u = urdf.pose_and_jacobian(Q, frame)
        assert AGREEMENT < np.abs(J_u - J_dh).max() < UR_ROUNDING
        assert np.abs(T_u - T_dh).max() < UR_ROUNDING
        T_r, J_r = restored.pose_and_jacobian(Q, frame)
        assert np.abs(J_r - J_dh).max() < AGREEMENT and np.abs(T_r - T_dh).max() < AGREEMENT
    # The data sheet's +-360 deg on every joint, except that ur_description limits the elbow to +-180 deg.
    np.testing.assert_allclose(urdf.q_max, dh.q_max * [1, 1, 0.5, 1, 1, 1], rtol=1e-11)
    np.testing.assert_array_equal(urdf.q_min, -urdf.q_max)
    from_base_link = models.from_urdf(ROBOTS[name].file(), tip="tool0", base="base_link")
    Rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])
    np.testing.assert_allclose(from_base_link.fk(Q[:100]), Rz_pi @ urdf.fk(Q[:100]), atol=UR_ROUNDING)


# --- Kinova Gen3: URDF against the user guide's DH table -----------------------

GEN3_GUIDE = 1e-3
"""The guide's table rounds Kinova's URDF to 0.1 mm and leaves out its 0.35 mm offset along joint 6's axis."""

GEN3_RPY = 5e-5
"""Kinova's URDF writes pi/2 as 1.5708 and pi as 3.1416 (4e-6 and 7e-6 rad long), times the reach of about 1 m."""


def _gen3_full_precision():
    """The guide's table with the URDF's own lengths (m), and the offset d_6 = -0.35 mm that the guide leaves out."""
    d = -np.array([0.15643 + 0.12838, 0.005375 + 0.006375, 2 * 0.21038, 2 * 0.006375, 0.20843 + 0.10593,
                   2 * 0.00017505, 0.10593 + 0.061525])
    guide = models.gen3_dh()
    return ftqp.DHArm(a=guide.a, alpha=guide.alpha, d=d, offset=guide.offset, base=guide.base)


def test_gen3_urdf_equals_the_kinova_dh_table():
    """URDF base_link = the DH base, end_effector_link = DH frame 7: no constant offset, in both frames."""
    guide, urdf, exact = models.gen3_dh(), models.robot("gen3"), _gen3_full_precision()
    text = ROBOTS["gen3"].file().read_text()
    for short, full in (("3.1416 ", repr(np.pi) + " "), ("1.5708 ", repr(np.pi / 2) + " ")):
        text = text.replace(f'"{short}', f'"{full}').replace(f'"-{short}', f'"-{full}')
    restored = models.from_urdf(text, tip="end_effector_link", base="base_link")
    Q = np.random.default_rng(14).uniform(-np.pi, np.pi, (10_000, 7))
    for frame in ("base", "ee"):
        T_u, J_u = urdf.pose_and_jacobian(Q, frame)
        T_g, J_g = guide.pose_and_jacobian(Q, frame)
        assert 1e-4 < np.abs(J_u - J_g).max() < GEN3_GUIDE and np.abs(T_u - T_g).max() < GEN3_GUIDE
        T_x, J_x = exact.pose_and_jacobian(Q, frame)
        assert AGREEMENT < np.abs(J_u - J_x).max() < GEN3_RPY and np.abs(T_u - T_x).max() < GEN3_RPY
        T_r, J_r = restored.pose_and_jacobian(Q, frame)
        assert np.abs(J_r - J_x).max() < AGREEMENT and np.abs(T_r - T_x).max() < AGREEMENT
    for lim in ("q_min", "q_max", "qd_max"):
        np.testing.assert_array_equal(getattr(urdf, lim), getattr(guide, lim))
    assert urdf.continuous == (True, False, True, False, True, False, True)


def test_gen3_urdf_ships_with_its_licence():
    path = ROBOTS["gen3"].file()
    assert ROBOTS["gen3"].installed() and path.parent.name == "data"
    assert "Copyright (c) 2018, Kinova inc." in (path.parent / "LICENSE.ros2_kortex").read_text()
    assert "LICENSE.ros2_kortex" in path.read_text()


# --- names and packages -------------------------------------------------------


@pytest.mark.parametrize("bad", ["ur7", "", None, "panda"])
def test_unknown_robot_lists_the_known_ones(bad):
    with pytest.raises(UnknownNameError) as info:
        models.robot(bad)
    message = str(info.value)
    assert all(name in message for name in ROBOTS) and "\n" not in message


def test_robot_from_a_package_that_is_not_installed(monkeypatch):
    spec = RobotSpec("ghost", "a robot nobody ships", "no-such-distribution-ftqp", "x.urdf", tip="tip")
    monkeypatch.setitem(ROBOTS, "ghost", spec)
    with pytest.raises(MissingExtraError, match=r'no-such-distribution-ftqp.*pip install "ftqp\[urdf\]"'):
        models.robot("ghost")
    assert not spec.installed() and ROBOTS["ur5"].installed()


def test_qdd_max_stored_or_given():
    assert models.robot("panda_urdf").qdd_max.tolist() == list(models.panda().qdd_max)
    assert models.robot("ur5").qdd_max is None
    assert models.robot("ur5", qdd_max=8.0).qdd_max.tolist() == [8.0] * 6


def test_default_pose_of_an_arm_with_continuous_joints_and_no_stored_pose():
    """The middle of each bounded range; 0.3 rad on a continuous joint, which has no middle (and no NaN)."""
    from ftqp.simulation import scenarios

    spec = ROBOTS["gen3"]
    arm = models.from_urdf(spec.file(), tip=spec.tip, base=spec.base, name="gen3_unnamed")
    q, start, goal = scenarios.arm_motion(arm)
    np.testing.assert_array_equal(q, [0.3, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3])
    np.testing.assert_allclose(start, arm.position(q), atol=1e-15)
    np.testing.assert_allclose(goal - start, scenarios.ARM_DISPLACEMENT)

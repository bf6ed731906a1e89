"""Built-in robot models.

Each DH table's function (``panda()``, ``gen3_dh()``, ...) returns a new
:class:`ftqp.DHArm`; its docstring gives where the numbers come from.
:func:`robot` builds a named URDF robot (``robot("gen3")``) and :func:`from_urdf`
an arm from any URDF, both as a :class:`ftqp.arms.URDFArm` through Pinocchio
(the ``urdf`` extra); :func:`load` takes any of these names as ``--arm`` does.
docs/models.md lists them all.
"""

from __future__ import annotations

import functools

import numpy as np

from .arms import robots as _robots
from .arms.robots import ROBOTS as ROBOTS  # re-exported: ftqp.models.ROBOTS, robot, from_urdf
from .arms.urdf import from_urdf as from_urdf
from .errors import UnknownNameError
from .kinematics import DHArm

PAPER_LINK_LENGTHS = (0.45, 0.32, 0.18, 0.12, 0.08)
"""``d_k`` of the paper's Tables I and VI (m), ``a`` in the usual DH notation."""

PAPER_JOINT_OFFSET = 0.05
"""``s_k`` of the paper's Tables I and VI (m), ``d`` in the usual DH notation."""


def paper_planar5() -> DHArm:
    """The 5-DOF planar arm of the paper's case study I (Table I).

    The paper's table names the columns unusually: its ``s_k`` (0.05 m, "joint
    offset") is the standard DH ``d``, its ``d_k`` ("link length") is the DH
    ``a``. Standard DH, all twists zero, revolute joints, no limits. The
    paper's Eq. 59 is ``jacobian(q, frame="ee", rows="xy")`` at Table II's
    configuration.
    """
    return DHArm(
        a=PAPER_LINK_LENGTHS,
        alpha=np.zeros(5),
        d=np.full(5, PAPER_JOINT_OFFSET),
        convention="standard",
        name="paper_planar5",
    )


def paper_spatial5() -> DHArm:
    """The 5-DOF spatial arm of the paper's case studies II and III (Table VI).

    As :func:`paper_planar5`, with a twist of 90 deg on link 2. The paper's
    Eq. 63 is ``jacobian(q, frame="ee", rows="xyz")`` at Table VII's
    configuration.
    """
    return DHArm(
        a=PAPER_LINK_LENGTHS,
        alpha=np.deg2rad([0.0, 90.0, 0.0, 0.0, 0.0]),
        d=np.full(5, PAPER_JOINT_OFFSET),
        convention="standard",
        name="paper_spatial5",
    )


def _translate_z(dz: float) -> np.ndarray:
    """A pure translation of ``dz`` metres along z, as a 4 x 4 transform."""
    T = np.eye(4)
    T[2, 3] = dz
    return T


PANDA_FLANGE = 0.107
"""Distance from the frame of joint 7 to the Panda's flange along z_7 (m).

The "Flange" row (a = 0, d = 0.107 m, alpha = 0, theta = 0) of Franka's DH table.
"""


def panda() -> DHArm:
    """Franka Emika Panda, 7 revolute joints, modified (Craig) DH, frame at the flange.

    Source of every number: Franka Emika, *Robot and interface specifications*,
    page "Control parameters specifications" (the ``frankaemika/docs``
    repository, ``source/control_parameters.rst``):

    - the table "Denavit-Hartenberg parameters" (Craig's convention): rows
      ``a = 0, 0, 0, 0.0825, -0.0825, 0, 0.088`` m, ``d = 0.333, 0, 0.316, 0,
      0.384, 0, 0`` m, ``alpha = 0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2``, and a
      fixed "Flange" row with ``d = 0.107`` m, stored here as the ``tool``
      transform (:data:`PANDA_FLANGE`). No hand: :meth:`DHArm.fk` gives the
      flange frame.
    - the table "Limits for Panda" (``control-parameters-joint-panda.csv``):
      ``q_min``, ``q_max`` (rad), ``qd_max`` (rad/s) and ``qdd_max``
      (rad/s^2). Franka also publishes jerk and torque limits; ftqp does not
      store them.

    The same table (with the flange folded into ``d_7``) is the Robotics
    Toolbox for Python's ``models.DH.Panda``.
    """
    return DHArm(
        a=(0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088),
        alpha=np.array([0.0, -0.5, 0.5, 0.5, -0.5, 0.5, 0.5]) * np.pi,
        d=(0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0),
        convention="modified",
        tool=_translate_z(PANDA_FLANGE),
        q_min=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        q_max=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
        qd_max=(2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),
        qdd_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        name="panda",
    )


def iiwa7() -> DHArm:
    """KUKA LBR iiwa 7 R800, 7 revolute joints, standard DH, frame at the media flange.

    Geometry: ``a = 0``; ``d = 0.34, 0, 0.4, 0, 0.4, 0, 0.126`` m (base to
    A2 axis 340 mm, A2 to A4 400 mm, A4 to A6 400 mm, A6 to flange 126 mm, the
    dimensions of KUKA's iiwa 7 R800 drawings, used by e.g. Robotics Toolbox
    scripts for this arm and by the KUKA Sunrise Toolbox, ``constDhDataOf...``).
    Twists ``alpha = -90, 90, 90, -90, -90, 90, 0`` deg: the +-90 deg pattern
    is chosen so that, at ``q = 0``, the joint axes point as KUKA's do
    (A1, A3, A5, A7 along +z; A2 and A6 along +y; A4 along -y, as tabulated
    in the *explicit-robotics* documentation of the iiwa 7). The commonly
    seen strictly alternating table (``-90, 90, -90, 90, ...``) gives the
    same arm with the sense of A4 reversed.

    Limits: KUKA, *LBR iiwa 7 R800, LBR iiwa 14 R820 Specification* (Spez
    LBR iiwa), axis data of the iiwa 7 R800: ranges +-170, +-120, +-170,
    +-120, +-170, +-120, +-175 deg and maximum speeds 98, 98, 100, 130,
    140, 180, 180 deg/s (as also listed, 1 deg stricter on range, in the
    ``lbr_fri_ros2_stack`` file ``lbr_description/urdf/iiwa7/joint_limits.yaml``).
    KUKA publishes no joint acceleration limits: ``qdd_max`` is None.
    """
    return DHArm(
        a=np.zeros(7),
        alpha=np.deg2rad([-90.0, 90.0, 90.0, -90.0, -90.0, 90.0, 0.0]),
        d=(0.34, 0.0, 0.4, 0.0, 0.4, 0.0, 0.126),
        convention="standard",
        q_min=-np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
        q_max=np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
        qd_max=np.deg2rad([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0]),
        name="iiwa7",
    )


def pa10() -> DHArm:
    """Mitsubishi Heavy Industries PA-10 (7 DOF), 7 revolute joints, standard DH.

    Geometry: ``a = 0``; ``d = 0.315, 0, 0.45, 0, 0.50, 0, 0.08`` m;
    ``alpha = -90, 90, -90, 90, -90, 90, 0`` deg: the PA-10 table of the MAGIKS
    kinematics library (N. Ramezani, ``manipulator_library.py``,
    ``PA10_geometry_settings``). The link offsets agree with Choreonoid's
    PA-10 model (``share/model/PA10/PA10.body``: shoulder axis at
    0.2 + 0.115 m, elbow 0.28 + 0.17 m above it, wrist 0.25 + 0.25 m above
    that, flange 0.08 m further); that model also puts a 2.5 mm lateral offset
    on joint 6, which this DH table omits. Some sources give 0.317 / 0.45 /
    0.48 / 0.07 m instead (the later PA10-7C); these numbers are not used.

    Position limits: Choreonoid's ``PA10.body`` ``jointRange``: +-177, +-94,
    +-174, +-137, +-255, +-165, +-255 deg (MAGIKS lists +-91 deg for joint 2
    and treats joints 5 and 7 as unlimited). No published velocity or
    acceleration limits were found (Choreonoid's uniform 180 deg/s is a
    simulator setting, not a specification): ``qd_max`` and ``qdd_max`` are
    None.
    """
    return DHArm(
        a=np.zeros(7),
        alpha=np.deg2rad([-90.0, 90.0, -90.0, 90.0, -90.0, 90.0, 0.0]),
        d=(0.315, 0.0, 0.45, 0.0, 0.50, 0.0, 0.08),
        convention="standard",
        q_min=-np.deg2rad([177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0]),
        q_max=np.deg2rad([177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0]),
        name="pa10",
    )


INCH = 0.0254
"""One inch in metres."""

PUMA560_PEDESTAL = 26.45 * INCH
"""Height of the Puma 560 shoulder axis above the mounting surface, ``d_1`` (m): 26.45 in = 0.67183 m."""


def puma560() -> DHArm:
    """Unimation Puma 560, 6 revolute joints, standard DH (not redundant: n = 6).

    Kinematic parameters of P. Corke and B. Armstrong-Helouvry, "A search for
    consensus among model parameters reported for the PUMA 560 robot", Proc.
    IEEE ICRA 1994, pp. 1608-1613, as coded in the Robotics Toolbox for
    Python, ``roboticstoolbox/models/DH/Puma560.py``:
    ``d = 26.45 in, 0, 0.15005, 0.4318, 0, 0`` m,
    ``a = 0, 0.4318, 0.0203, 0, 0, 0`` m,
    ``alpha = 90, 0, -90, 90, -90, 0`` deg (Paul's sign of the twists).
    ``d_1`` = 26.45 in (:data:`PUMA560_PEDESTAL`) is the pedestal, "from
    mounting surface to shoulder axis"; the MATLAB toolbox's ``mdl_puma560``
    has ``d_1 = 0`` instead, so its z coordinates are 0.67183 m lower.

    Position limits as in that file: +-160, +-110, +-135, +-266, +-100,
    +-266 deg (its older revisions used the Wang & Chen 1991 limits
    -45..225, -225..45 and -110..170 deg for joints 2-4). No velocity or
    acceleration limits are stored.
    """
    return DHArm(
        a=(0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
        alpha=np.deg2rad([90.0, 0.0, -90.0, 90.0, -90.0, 0.0]),
        d=(PUMA560_PEDESTAL, 0.0, 0.15005, 0.4318, 0.0, 0.0),
        convention="standard",
        q_min=-np.deg2rad([160.0, 110.0, 135.0, 266.0, 100.0, 266.0]),
        q_max=np.deg2rad([160.0, 110.0, 135.0, 266.0, 100.0, 266.0]),
        name="puma560",
    )


def _ur_dh(name: str, d, a, qd_max) -> DHArm:
    return DHArm(
        a=a,
        alpha=np.array([0.5, 0.0, 0.0, 0.5, -0.5, 0.0]) * np.pi,
        d=d,
        convention="standard",
        q_min=np.full(6, -2 * np.pi),
        q_max=np.full(6, 2 * np.pi),
        qd_max=qd_max,
        name=name,
    )


def ur5_dh() -> DHArm:
    """Universal Robots UR5 (CB3), 6 revolute joints, standard DH, frame at the tool flange.

    Geometry: Universal Robots, *DH parameters for calculations of kinematics
    and dynamics* (UR support article): ``d = 0.089159, 0, 0, 0.10915,
    0.09465, 0.0823`` m, ``a = 0, -0.425, -0.39225, 0, 0, 0`` m,
    ``alpha = 90, 0, 0, 90, -90, 0`` deg. The base frame is the UR
    controller's base (the URDF's ``base`` link, ``base_link`` turned by
    Rz(180 deg)) and frame 6 its tool flange (the URDF's ``tool0``);
    :func:`robot` ``("ur5")`` is the same arm from URDF (docs/models.md gives
    their agreement).

    Limits: the UR5 data sheet: every joint +-360 deg, 180 deg/s. No
    acceleration limits are published per joint: ``qdd_max`` is None.
    Not redundant for the full 6-row task (n = 6).
    """
    return _ur_dh("ur5_dh", (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823), (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0),
                  np.full(6, np.pi))


def ur10_dh() -> DHArm:
    """Universal Robots UR10 (CB3), 6 revolute joints, standard DH, frame at the tool flange.

    As :func:`ur5_dh`, with the UR10's table: ``d = 0.1273, 0, 0, 0.163941, 0.1157, 0.0922`` m,
    ``a = 0, -0.612, -0.5723, 0, 0, 0`` m, same twists. Limits from the UR10
    data sheet: +-360 deg; 120 deg/s on base and shoulder, 180 deg/s on the
    elbow and wrists.
    """
    return _ur_dh("ur10_dh", (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922), (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0),
                  np.deg2rad([120.0, 120.0, 180.0, 180.0, 180.0, 180.0]))


GEN3_BASE = np.diag([1.0, -1.0, -1.0, 1.0])
"""Rx(180 deg): the Gen3 table's fixed first row (``alpha = pi``, ``d = 0``), from the base to frame 0."""


def gen3_dh() -> DHArm:
    """Kinova Gen3, 7 revolute joints (spherical wrist), standard DH, frame at the interface module.

    Geometry: Kinova, *KINOVA Gen3 Ultra lightweight robot User Guide*, table
    "Classic DH parameters" of the 7-DoF arm with spherical wrist: a fixed
    first row ``alpha = pi`` (the ``base`` transform :data:`GEN3_BASE`), then
    ``a = 0``, ``alpha = pi/2`` (links 1-6) and ``pi`` (link 7),
    ``d = -(0.1564 + 0.1284), -(0.0054 + 0.0064), -(0.2104 + 0.2104),
    -(0.0064 + 0.0064), -(0.2084 + 0.1059), 0, -(0.1059 + 0.0615)`` m and
    ``theta = q_1, q_2 + pi, ..., q_7 + pi``. The base frame is the URDF's
    ``base_link``, frame 7 its ``end_effector_link`` (the tool interface);
    :func:`robot` ``("gen3")`` is the same arm from Kinova's URDF
    (docs/models.md gives their agreement: the guide rounds to 0.1 mm and
    leaves out a 0.35 mm offset along joint 6's axis).

    Limits: those of Kinova's ``ros2_kortex`` description (the ``gen3``
    URDF): joints 1, 3, 5, 7 turn without limit (``q_min = -inf``,
    ``q_max = inf``), joints 2, 4, 6 within +-2.24, +-2.57, +-2.09 rad;
    ``qd_max`` = 1.3963 rad/s (80 deg/s, joints 1-4) and 1.2218 rad/s
    (70 deg/s, joints 5-7). No acceleration limits: ``qdd_max`` is None.
    """
    free = np.inf
    return DHArm(
        a=np.zeros(7),
        alpha=np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0]) * np.pi,
        d=(-0.2848, -0.0118, -0.4208, -0.0128, -0.3143, 0.0, -0.1674),
        offset=np.array([0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]) * np.pi,
        convention="standard",
        base=GEN3_BASE,
        q_min=(-free, -2.24, -free, -2.57, -free, -2.09, -free),
        q_max=(free, 2.24, free, 2.57, free, 2.09, free),
        qd_max=(1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218),
        name="gen3_dh",
    )


MODELS = {
    "paper_planar5": paper_planar5,
    "paper_spatial5": paper_spatial5,
    "panda": panda,
    "iiwa7": iiwa7,
    "pa10": pa10,
    "puma560": puma560,
    "ur5_dh": ur5_dh,
    "ur10_dh": ur10_dh,
    "gen3_dh": gen3_dh,
}
"""Every built-in model by name."""


@functools.wraps(_robots.robot)
def robot(name: str, *, qdd_max=None):
    # The hint lives here, not in ftqp.arms.robots, so that the arms package never imports this module.
    try:
        return _robots.robot(name, qdd_max=qdd_max)
    except UnknownNameError as error:
        if isinstance(name, str) and name in MODELS:
            raise UnknownNameError(f"{error}; {name!r} is a DH table: models.get({name!r})") from None
        raise


def get(name: str) -> DHArm:
    """A built-in model by name (a key of :data:`MODELS`)."""
    if isinstance(name, str) and name in MODELS:
        return MODELS[name]()
    hint = f" ({name!r} is a URDF robot: models.robot({name!r}))" if isinstance(name, str) and name in ROBOTS else ""
    raise UnknownNameError(f"unknown arm {name!r}{hint}; built-in arms: {sorted(MODELS)}")


URDF_PREFIX = "urdf:"
"""``load("urdf:PATH", tip=FRAME)`` reads the URDF file at PATH."""


def load(spec: str, tip: str | None = None):
    """An arm by what the command line's ``--arm`` takes.

    ``spec`` is a built-in DH arm (a key of :data:`MODELS`), a named URDF robot
    (a key of :data:`ROBOTS`, see :func:`robot`) or ``"urdf:PATH"``, a URDF file
    whose end-effector frame is ``tip``.

    Raises
    ------
    ftqp.errors.UnknownNameError
        ``spec`` is none of these; the message lists the names.
    ftqp.errors.InputError
        ``urdf:PATH`` without ``tip``, or ``tip`` with a named arm.
    """
    from .errors import InputError

    if isinstance(spec, str) and spec.startswith(URDF_PREFIX):
        if not tip:
            raise InputError(f"{spec!r} needs the end-effector frame: --tip FRAME (a link of the URDF)")
        return from_urdf(spec[len(URDF_PREFIX):], tip=tip)
    if tip is not None:
        raise InputError(f"--tip is for urdf:PATH arms; arm {spec!r} has its own end-effector frame")
    if not isinstance(spec, str):
        raise UnknownNameError(f"an arm is named by a string (ftqp models lists them), got {spec!r}")
    if spec in MODELS:
        return MODELS[spec]()
    if spec in ROBOTS:
        return robot(spec)
    raise UnknownNameError(
        f"unknown arm {spec!r}; built-in arms: {', '.join(sorted(MODELS))}; URDF robots: "
        f"{', '.join(sorted(ROBOTS))}; or urdf:PATH --tip FRAME"
    )


ARM_HELP = (
    f"a built-in arm ({', '.join(MODELS)}), a URDF robot ({', '.join(ROBOTS)}; `ftqp models` lists them) "
    "or urdf:PATH with --tip FRAME"
)
"""What ``--arm`` accepts, for the command line's help texts."""


"""Named real robots from URDFs that ship inside PyPI wheels or inside ftqp (nothing is downloaded at run time).

:func:`robot` builds one by name; :data:`ROBOTS` lists them with their source
package, file, base and tip frames. docs/models.md has the table with joint
counts, limits and agreement figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import MissingExtraError, ModelError, UnknownNameError
from .urdf import INSTALL_HINT, URDFArm, from_urdf

_ERD = "cmeel.prefix/share/example-robot-data/robots/"
"""Where example-robot-data's wheel puts its robots, relative to site-packages."""

FTQP = "ftqp"
"""The ``distribution`` of a URDF that ftqp ships itself, in ``ftqp/arms/data/`` (with its licence)."""

_DATA = Path(__file__).parent / "data"


@dataclass(frozen=True)
class RobotSpec:
    """A URDF inside an installed distribution, and the chain ftqp takes from it.

    Attributes
    ----------
    name : str
        The name :func:`robot` takes.
    description : str
        The robot, in words.
    distribution : str
        The PyPI distribution whose wheel ships the URDF, or :data:`FTQP` for one in ``ftqp/arms/data/``.
    path : str
        The file, relative to that distribution's install root (to ``ftqp/arms/data/`` for :data:`FTQP`).
    tip, base : str
        End-effector and base frames (``base=None``: the URDF's root link).
    qdd_max : tuple of float, optional
        Acceleration limits (rad/s^2) from the maker, where published: URDF has none.
    """

    name: str
    description: str
    distribution: str
    path: str
    tip: str
    base: str | None = None
    qdd_max: tuple[float, ...] | None = None

    def file(self) -> Path:
        """The URDF's path, or :class:`~ftqp.errors.MissingExtraError` if its distribution is not installed."""
        import importlib.metadata  # here, not at import time: ftqp's start-up stays short

        if self.distribution == FTQP:
            return _DATA / self.path
        try:
            dist = importlib.metadata.distribution(self.distribution)
        except importlib.metadata.PackageNotFoundError:
            raise MissingExtraError(
                f"robot {self.name!r} needs the {self.distribution} package, which is not installed: {INSTALL_HINT}"
            ) from None
        path = Path(str(dist.locate_file(self.path)))
        if not path.is_file():
            raise ModelError(f"robot {self.name!r}: {self.distribution} does not ship {self.path}")
        return path

    def installed(self) -> bool:
        """Whether the URDF's distribution is installed."""
        import importlib.metadata

        if self.distribution == FTQP:
            return True
        try:
            importlib.metadata.distribution(self.distribution)
        except importlib.metadata.PackageNotFoundError:
            return False
        return True


PANDA_QDD_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka's "Limits for Panda" (rad/s^2), as :func:`ftqp.models.panda` stores them."""

ROBOTS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec("panda_urdf", "Franka Emika Panda, flange frame (the DH panda's frame)", "example-robot-data",
                  _ERD + "panda_description/urdf/panda.urdf", tip="panda_link8", qdd_max=PANDA_QDD_MAX),
        RobotSpec("ur5", "Universal Robots UR5, UR controller's base and tool0 frames", "example-robot-data",
                  _ERD + "ur_description/urdf/ur5_robot.urdf", tip="tool0", base="base"),
        RobotSpec("ur10", "Universal Robots UR10, UR controller's base and tool0 frames", "example-robot-data",
                  _ERD + "ur_description/urdf/ur10_robot.urdf", tip="tool0", base="base"),
        RobotSpec("xarm7", "UFACTORY xArm 7", "example-robot-data",
                  _ERD + "xarm_description/urdf/xarm7.urdf", tip="link_eef", base="link_base"),
        RobotSpec("jaco2", "Kinova Jaco 2 (j2s6s200), 6 joints, three of them continuous", "example-robot-data",
                  _ERD + "kinova_description/robots/kinova.urdf", tip="j2s6s200_end_effector",
                  base="j2s6s200_link_base"),
        RobotSpec("iiwa14", "KUKA LBR iiwa 14 R820, media flange (tool0)", "rtb-data",
                  "rtbdata/xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf", tip="tool0",
                  base="base_link"),
        RobotSpec("talos_arm_torso", "PAL Talos: torso (2 joints) and left arm (7), 9 joints", "example-robot-data",
                  _ERD + "talos_data/robots/talos_reduced.urdf", tip="gripper_left_base_link", base="base_link"),
        RobotSpec("gen3", "Kinova Gen3, 7 joints, spherical wrist, interface module (end_effector_link)", FTQP,
                  "kinova_gen3.urdf", tip="end_effector_link", base="base_link"),
    )
}
"""Every named URDF robot."""


def robot(name: str, *, qdd_max=None) -> URDFArm:
    """A named real robot (a key of :data:`ROBOTS`) as a :class:`~ftqp.arms.urdf.URDFArm`.

    ``qdd_max`` (rad/s^2) replaces the stored acceleration limits, if any.

    Raises
    ------
    ftqp.errors.UnknownNameError
        An unknown name; the message lists the known ones.
    ftqp.errors.MissingExtraError
        Pinocchio or the package that ships the URDF is not installed.
    """
    try:
        spec = ROBOTS[name]
    except (KeyError, TypeError):
        raise UnknownNameError(f"unknown robot {name!r}; named robots: {', '.join(sorted(ROBOTS))}") from None
    return from_urdf(spec.file(), tip=spec.tip, base=spec.base, name=spec.name,
                     qdd_max=spec.qdd_max if qdd_max is None else qdd_max)


__all__ = ["ROBOTS", "RobotSpec", "robot"]

"""Robot arms: the :class:`Arm` interface and its two kinds.

- :class:`ftqp.DHArm` (:mod:`ftqp.kinematics`): a Denavit-Hartenberg table;
- :class:`URDFArm` (:mod:`ftqp.arms.urdf`): a URDF through Pinocchio, the
  ``urdf`` extra (``pip install "ftqp[urdf]"``).
"""

from .protocol import Arm, joint_box
from .urdf import URDFArm, from_urdf

__all__ = ["Arm", "URDFArm", "from_urdf", "joint_box"]

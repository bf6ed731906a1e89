"""Arms from URDF, through Pinocchio: :func:`from_urdf` and :class:`URDFArm`.

Pinocchio reads the URDF, locks every joint that is not on the chain from the
base frame to the tip frame (grippers, other branches, joints above the base)
with ``pinocchio.buildReducedModel``, and gives the limits. The arm's
coordinates are the chain's movable joints in chain order; a joint that mimics
another chain joint (URDF ``<mimic>``) follows it and adds its column to it.

One configuration goes through Pinocchio (``computeJointJacobians``,
``getFrameJacobian``); a stack of configurations goes through the vectorised
:class:`ftqp.arms.chain.ZChain` built from the same reduced model, and the
tests hold the two to 1e-12. Frames: docs/models.md.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import as_float_array, brief
from ..errors import LimitsError, MissingExtraError, ModelError, ShapeError, UnknownNameError
from ..kinematics import FRAMES, ROW_SETS, resolve_rows
from .chain import ZChain

INSTALL_HINT = 'pip install "ftqp[urdf]"'


def pinocchio():
    """The ``pinocchio`` module, or a :class:`~ftqp.errors.MissingExtraError` saying what to install."""
    try:
        import pinocchio as pin
    except ImportError:
        raise MissingExtraError(f"URDF arms need Pinocchio, which is not installed: {INSTALL_HINT}") from None
    return pin


@dataclass(frozen=True)
class _UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    mimic: tuple[str, float, float] | None


def _read(source) -> tuple[str, str]:
    """The URDF text and a label for messages, from a path or a URDF string."""
    if isinstance(source, os.PathLike) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        if not os.fspath(source).strip():
            raise ModelError("URDF path is empty: give a URDF file's path or its XML text")
        path = Path(source)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cannot read URDF file {path}: {exc}") from None
    if isinstance(source, str):
        return source, "the URDF string"
    raise ModelError(f"a URDF source is a path or a URDF string, got {type(source).__name__}")


def _parse(text: str, label: str) -> tuple[list[str], dict[str, _UrdfJoint], str]:
    """Link names, joints and robot name of a URDF, or a :class:`ModelError` naming what is malformed."""
    import xml.etree.ElementTree as ET  # here, not at import time: ftqp's start-up stays short

    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise ModelError(f"malformed URDF XML in {label}: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"{label} is not a URDF: its root element is <{root.tag}>, not <robot>")
    links = [link.get("name", "") for link in root.findall("link")]
    joints = {}
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None or not j.get("name"):
            raise ModelError(f"malformed URDF in {label}: joint {j.get('name')!r} lacks a name, parent or child")
        m = j.find("mimic")
        mimic = None
        if m is not None:
            try:
                mimic = (m.get("joint", ""), float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0)))
            except ValueError:
                raise ModelError(f"malformed URDF in {label}: mimic of joint {j.get('name')!r}") from None
        joints[j.get("name")] = _UrdfJoint(j.get("name"), j.get("type", ""), parent.get("link", ""),
                                           child.get("link", ""), mimic)
    if not links:
        raise ModelError(f"{label} has no <link>")
    return links, joints, root.get("name") or "urdf"


def _root_link(links: list[str], joints: dict[str, _UrdfJoint], label: str) -> str:
    children = {j.child for j in joints.values()}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ModelError(f"{label} must have one root link, found {roots}")
    return roots[0]


def _frame_id(model, name: str, role: str, links: list[str], label: str) -> int:
    if not isinstance(name, str) or not model.existFrame(name):
        shown = ", ".join(links[:25]) + (", ..." if len(links) > 25 else "")
        raise UnknownNameError(f"unknown {role} frame {name!r} in {label}; its links: {shown}")
    return model.getFrameId(name)


def _axis_frame(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit ``axis``: exact for axis-aligned axes."""
    a = axis / np.linalg.norm(axis)
    h = np.zeros(3)
    h[int(np.argmin(np.abs(a)))] = 1.0
    u = h - (h @ a) * a
    u /= np.linalg.norm(u)
    R = np.eye(4)
    R[:3, 0], R[:3, 1], R[:3, 2] = u, np.cross(a, u), a
    return R


def _positive_limit(value, name: str, n: int) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if not np.iscomplexobj(value) else None
    except (TypeError, ValueError):  # not numbers, or neither 1 nor n of them
        arr = None
    if arr is None:
        raise LimitsError(f"{name} needs 1 or {n} positive numbers (one per joint), got {brief(value)}")
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise LimitsError(f"{name} must be positive, got {np.asarray(value).tolist()}")
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


class URDFArm:
    """A serial chain of a URDF, from a base frame to a tip frame (the :class:`ftqp.arms.Arm` interface).

    Build it with :func:`from_urdf` or :func:`ftqp.models.robot`. The
    Pinocchio model of the chain alone is :attr:`model` (every other joint
    locked); :meth:`pinocchio_q` turns an arm configuration into its ``q``.

    Attributes
    ----------
    n, name, joint_names, joint_types, q_min, q_max, qd_max, qdd_max
        As :class:`ftqp.arms.Arm`; ``joint_types`` is one letter per joint,
        ``"R"`` (revolute or continuous) or ``"P"`` (prismatic).
    base_frame, tip_frame : str
        The URDF frames the arm runs between.
    continuous : tuple of bool
        Joints without position limits (URDF ``continuous``).
    """

    def __init__(self, pin, model, base_id: int, tip_id: int, chain: list[int], free: list[int], fold: np.ndarray,
                 shift: np.ndarray, *, name: str, base_frame: str, tip_frame: str, qdd_max=None):
        self._pin = pin
        self.model = model
        self._tip = tip_id
        self._chain = chain
        # Chain joint variables v = fold @ q + shift: mimic joints follow their source.
        self._fold = None if fold.shape[0] == fold.shape[1] and np.array_equal(fold, np.eye(fold.shape[0])) else fold
        self._shift = shift
        self.name = name
        self.base_frame = base_frame
        self.tip_frame = tip_frame
        oMb = model.frames[base_id].placement
        self._bMo = oMb.inverse()
        self._R_bo = np.array(oMb.rotation).T
        joints = [model.joints[j] for j in chain]
        self._idx_q = [jm.idx_q for jm in joints]
        self._idx_v = [jm.idx_v for jm in joints]
        self._two = [jm.nq == 2 for jm in joints]  # continuous joints: (cos, sin) in Pinocchio's q
        self._neutral = np.array(pin.neutral(model))
        self._local = threading.local()  # one pinocchio.Data per thread: Data is scratch space
        self.joint_names = tuple(model.names[chain[k]] for k in free)
        axes = self._axes(joints)
        types = ["P" if prismatic else "R" for prismatic, _ in axes]
        self.joint_types = "".join(types[k] for k in free)
        self.continuous = tuple(self._two[k] for k in free)
        lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
        vel = np.array(model.velocityLimit)
        self.q_min = self._limit([(-np.inf if self._two[k] else lo[self._idx_q[k]]) for k in free])
        self.q_max = self._limit([(np.inf if self._two[k] else hi[self._idx_q[k]]) for k in free])
        qd = [vel[self._idx_v[k]] for k in free]
        self.qd_max = self._limit([v if np.isfinite(v) and v > 0 else np.inf for v in qd])
        if np.any(self.q_min > self.q_max):
            bad = [self.joint_names[k] for k in np.flatnonzero(self.q_min > self.q_max)]
            raise ModelError(f"URDF joints {bad} have lower > upper position limits")
        self.qdd_max = _positive_limit(qdd_max, "qdd_max", self.n)
        self._zchain = self._build_zchain(axes, tip_id)

    @staticmethod
    def _limit(values) -> np.ndarray:
        arr = np.array(values, dtype=float)
        arr.setflags(write=False)
        return arr

    def _axes(self, joints) -> list[tuple[bool, np.ndarray]]:
        """(prismatic, unit axis in the joint frame) of each chain joint, from its motion subspace."""
        pin = self._pin
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, self._neutral)
        out = []
        for j in self._chain:
            S = np.array(data.joints[j].S).ravel()
            angular = np.linalg.norm(S[3:]) > 0
            out.append((not angular, S[3:] if angular else S[:3]))
        return out

    def _build_zchain(self, axes, tip_id: int) -> ZChain:
        P = [np.array(self.model.jointPlacements[j].homogeneous) for j in self._chain]
        Ra = [_axis_frame(axis) for _, axis in axes]
        constants = [np.array(self._bMo.homogeneous) @ P[0] @ Ra[0]]
        for k in range(1, len(P)):
            constants.append(Ra[k - 1].T @ P[k] @ Ra[k])
        constants.append(Ra[-1].T @ np.array(self.model.frames[tip_id].placement.homogeneous))
        return ZChain(constants, [prismatic for prismatic, _ in axes])

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def __repr__(self) -> str:
        return f"URDFArm({self.name!r}, n={self.n}, base={self.base_frame!r}, tip={self.tip_frame!r})"

    # --- configurations ---------------------------------------------------

    def _q(self, q) -> np.ndarray:
        q = as_float_array(q, "q")
        if q.ndim == 0 or q.shape[-1] != self.n:
            raise ShapeError(
                f"q must have {self.n} entries in its last axis (joints {', '.join(self.joint_names)}), "
                f"got shape {q.shape}"
            )
        return q

    def _chain_values(self, q: np.ndarray) -> np.ndarray:
        return q if self._fold is None else q @ self._fold.T + self._shift

    def pinocchio_q(self, q) -> np.ndarray:
        """Pinocchio's configuration vector of :attr:`model` for one arm configuration ``q`` (n,)."""
        q = self._q(q)
        if q.ndim != 1:
            raise ShapeError(f"pinocchio_q takes one configuration of {self.n} joints, got shape {q.shape}")
        v = self._chain_values(q)
        qp = self._neutral.copy()
        for k, i in enumerate(self._idx_q):
            if self._two[k]:
                qp[i], qp[i + 1] = np.cos(v[k]), np.sin(v[k])
            else:
                qp[i] = v[k]
        return qp

    def _data(self):
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data

    # --- kinematics -------------------------------------------------------

    def fk(self, q) -> np.ndarray:
        """Pose of the tip frame in the base frame, shape ``(..., 4, 4)``."""
        q = self._q(q)
        if q.ndim > 1:
            return self._batch(q, ee=False)[0]
        pin, data = self._pin, self._data()
        pin.framesForwardKinematics(self.model, data, self.pinocchio_q(q))
        return np.array((self._bMo * data.oMf[self._tip]).homogeneous)

    def position(self, q) -> np.ndarray:
        """Position of the tip frame's origin (m), shape ``(..., 3)``."""
        return self.fk(q)[..., :3, 3]

    def joint_positions(self, q) -> np.ndarray:
        """Origins of the base, of every chain joint and of the tip, shape ``(..., n_chain + 2, 3)``."""
        q = self._q(q)
        flat = q.reshape(-1, self.n)
        pin, data = self._pin, self._data()
        out = np.empty((flat.shape[0], len(self._chain) + 2, 3))
        for b, qb in enumerate(flat):
            pin.framesForwardKinematics(self.model, data, self.pinocchio_q(qb))
            out[b, 0] = 0.0
            for k, j in enumerate(self._chain):
                out[b, k + 1] = (self._bMo * data.oMi[j]).translation
            out[b, -1] = (self._bMo * data.oMf[self._tip]).translation
        return out.reshape(*q.shape[:-1], len(self._chain) + 2, 3)

    def jacobian(self, q, frame: str = "base", rows: str | Sequence[int] = "full") -> np.ndarray:
        """Geometric Jacobian, linear rows first, shape ``(..., len(rows), n)``.

        ``frame="base"`` is Pinocchio's ``LOCAL_WORLD_ALIGNED`` Jacobian of the
        tip frame rotated into the base frame; ``frame="ee"`` is its ``LOCAL``
        Jacobian. ``rows`` as :meth:`ftqp.DHArm.jacobian`.
        """
        if frame not in FRAMES:
            raise UnknownNameError(f"unknown frame {frame!r}; use one of {FRAMES}")
        idx = resolve_rows(rows)
        q = self._q(q)
        J = self._batch(q, frame == "ee", pose=False)[1] if q.ndim > 1 else self._single(q, frame == "ee")[1]
        return J if idx == ROW_SETS["full"] else J[..., list(idx), :]

    def pose_and_jacobian(
        self, q, frame: str = "base", rows: str | Sequence[int] = "full"
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(fk(q), jacobian(q, frame, rows))``, shapes ``(..., 4, 4)`` and ``(..., len(rows), n)``."""
        if frame not in FRAMES:
            raise UnknownNameError(f"unknown frame {frame!r}; use one of {FRAMES}")
        idx = resolve_rows(rows)
        q = self._q(q)
        if q.ndim > 1:
            T, J = self._batch(q, ee=frame == "ee")
        else:
            T, J = self._single(q, ee=frame == "ee")
        return T, (J if idx == ROW_SETS["full"] else J[..., list(idx), :])

    def _single(self, q: np.ndarray, ee: bool) -> tuple[np.ndarray, np.ndarray]:
        pin, data = self._pin, self._data()
        pin.computeJointJacobians(self.model, data, self.pinocchio_q(q))
        pin.updateFramePlacement(self.model, data, self._tip)
        ref = pin.ReferenceFrame.LOCAL if ee else pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        Jv = np.array(pin.getFrameJacobian(self.model, data, self._tip, ref))[:, self._idx_v]
        if not ee:
            Jv[:3] = self._R_bo @ Jv[:3]
            Jv[3:] = self._R_bo @ Jv[3:]
        J = Jv if self._fold is None else Jv @ self._fold
        return np.array((self._bMo * data.oMf[self._tip]).homogeneous), J

    def _batch(self, q: np.ndarray, ee: bool, pose: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
        flat = self._chain_values(q.reshape(-1, self.n))
        T, J = self._zchain.pose_and_jacobian(flat, ee, pose)
        if self._fold is not None:
            J = J @ self._fold
        return (None if T is None else T.reshape(*q.shape[:-1], 4, 4)), J.reshape(*q.shape[:-1], 6, self.n)


def from_urdf(
    source,
    tip: str,
    base: str | None = None,
    *,
    qdd_max=None,
    name: str | None = None,
) -> URDFArm:
    """An arm from a URDF, between the frames ``base`` and ``tip``.

    Parameters
    ----------
    source : str or os.PathLike
        A path to a URDF file, or the URDF text itself (a string starting with
        ``<``). Meshes are not read.
    tip : str
        The end-effector frame: a link or joint name of the URDF.
    base : str, optional
        The base frame; default the URDF's root link. Joints above it and on
        other branches are locked (their positions do not change the chain).
    qdd_max : float or array_like, optional
        Symmetric acceleration limits (rad/s^2): URDF has none. One number for
        every joint or one per joint.
    name : str, optional
        A label; default the URDF's robot name.

    Raises
    ------
    ftqp.errors.MissingExtraError
        Pinocchio is not installed (``pip install "ftqp[urdf]"``).
    ftqp.errors.ModelError
        A missing file, malformed XML, a tip not downstream of the base, a
        floating joint between base and tip, no movable joint between them, a
        joint type other than revolute, continuous, prismatic or fixed, or a
        mimic joint whose source is off the chain.
    ftqp.errors.UnknownNameError
        ``tip`` or ``base`` is not a frame of the URDF.
    """
    pin = pinocchio()
    text, label = _read(source)
    links, urdf_joints, robot_name = _parse(text, label)
    root = _root_link(links, urdf_joints, label)
    base = root if base is None else base
    try:
        full = pin.buildModelFromXML(text)
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"Pinocchio cannot read {label}: {str(exc).splitlines()[0]}") from None
    base_id = _frame_id(full, base, "base", links, label)
    tip_id = _frame_id(full, tip, "tip", links, label)
    chain = _chain(full, base_id, tip_id, base, tip, label)
    fold, shift, chain_names, free = _mimic_fold(full, chain, urdf_joints, base, tip, label)
    locked = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    reduced_chain = [model.getJointId(nm) for nm in chain_names]
    base_id, tip_id = model.getFrameId(base), model.getFrameId(tip)
    if name is None:
        name = robot_name
    return URDFArm(pin, model, base_id, tip_id, reduced_chain, free, fold, shift, name=name,
                   base_frame=base, tip_frame=tip, qdd_max=qdd_max)


def _chain(model, base_id: int, tip_id: int, base: str, tip: str, label: str) -> list[int]:
    """Pinocchio joint ids from the base frame to the tip frame, or a :class:`ModelError`."""
    base_joint = model.frames[base_id].parentJoint
    tip_joint = model.frames[tip_id].parentJoint
    supports = list(model.supports[tip_joint])
    if base_joint not in supports:
        raise ModelError(f"tip {tip!r} is not downstream of base {base!r} in {label}")
    chain = supports[supports.index(base_joint) + 1:]
    for j in chain:
        jm = model.joints[j]
        if jm.nv != 1:
            kind = jm.shortname()
            if kind in ("JointModelFreeFlyer", "JointModelPlanar"):
                raise ModelError(
                    f"joint {model.names[j]!r} between base {base!r} and tip {tip!r} is a floating base "
                    f"({kind}); fix the arm by passing base= a link below it"
                )
            raise ModelError(f"joint {model.names[j]!r} has {jm.nv} degrees of freedom ({kind}): not a serial joint")
    if not chain:
        raise ModelError(f"no movable joint between base {base!r} and tip {tip!r} in {label}")
    return chain


def _mimic_fold(model, chain, urdf_joints, base, tip, label):
    """``fold`` (m x n), ``shift`` (m,) with chain variables ``v = fold q + shift``, the chain's names and
    the chain positions of the free (not mimic) joints."""
    names = [model.names[j] for j in chain]
    free = [nm for nm in names if urdf_joints.get(nm) is None or urdf_joints[nm].mimic is None]
    if not free:
        raise ModelError(f"no movable joint between base {base!r} and tip {tip!r} in {label} (all mimic)")
    fold = np.zeros((len(names), len(free)))
    shift = np.zeros(len(names))
    for k, nm in enumerate(names):
        joint = urdf_joints.get(nm)
        if joint is None or joint.mimic is None:
            fold[k, free.index(nm)] = 1.0
            continue
        source, multiplier, offset = joint.mimic
        if source not in free:
            raise ModelError(f"joint {nm!r} mimics {source!r}, which is not a free joint of the chain from "
                             f"{base!r} to {tip!r}")
        fold[k, free.index(source)] = multiplier
        shift[k] = offset
    return fold, shift, names, [names.index(nm) for nm in free]


__all__ = ["INSTALL_HINT", "URDFArm", "from_urdf", "pinocchio"]

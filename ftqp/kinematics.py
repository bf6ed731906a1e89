"""Serial-chain kinematics from Denavit-Hartenberg tables.

:class:`DHArm` holds a DH table (standard or modified convention), the joint
types, the base and tool transforms and, optionally, the arm's joint limits. It
computes forward kinematics and the geometric Jacobian (paper Eq. 5-6), in the
base frame or rotated into the end-effector frame, for one configuration or a
stack of configurations at once.

Units: lengths in metres, angles in radians, velocities in rad/s (m/s for
prismatic joints).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._validation import as_float_array, as_vector
from .errors import LimitsError, ShapeError, UnknownNameError

ROW_SETS: dict[str, tuple[int, ...]] = {
    "xy": (0, 1),
    "xyz": (0, 1, 2),
    "full": (0, 1, 2, 3, 4, 5),
    "angular": (3, 4, 5),
}
"""Named row selections of the 6-row geometric Jacobian (linear rows first)."""

FRAMES = ("base", "ee")
CONVENTIONS = ("standard", "modified")


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _transform(value, name: str) -> np.ndarray:
    if value is None:
        return _readonly(np.eye(4))
    T = as_float_array(value, name, ndim=2)
    if T.shape != (4, 4):
        raise ShapeError(f"{name} must be a 4 x 4 homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    # det(R) = +1 too: an orthogonal reflection would mirror the arm.
    rigid = np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
    if not rigid or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ShapeError(f"{name} is not a rigid homogeneous transform")
    return _readonly(T.copy())


def _optional_limit(value, name: str, n: int) -> np.ndarray | None:
    if value is None:
        return None
    return _readonly(as_vector(value, name, n).copy())


def _position_limit(value, name: str, n: int, unbounded: float) -> np.ndarray | None:
    """A position limit that may be ``unbounded`` (-inf for ``q_min``, inf for ``q_max``) on a joint without one."""
    try:
        arr = None if np.iscomplexobj(value) else np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (n,):
        return _optional_limit(value, name, n)  # None, or the one-line error for a malformed limit
    free = arr == unbounded
    as_vector(np.where(free, 0.0, arr), name, n)  # NaN, or the other infinity, is an error
    return _readonly(arr)


def resolve_rows(rows: str | Sequence[int]) -> tuple[int, ...]:
    """Turn a row selection (a name of :data:`ROW_SETS` or indices 0..5) into indices."""
    if isinstance(rows, str):
        try:
            return ROW_SETS[rows]
        except KeyError:
            raise UnknownNameError(
                f"unknown row set {rows!r}; use one of {sorted(ROW_SETS)} or a list of indices 0..5"
            ) from None
    try:
        if any(isinstance(r, (bool, np.bool_)) for r in rows):
            raise TypeError("rows given as booleans")
        idx = [int(r) for r in rows]
    except (TypeError, ValueError):
        raise UnknownNameError(f"rows must be a name or a list of integers 0..5, got {rows!r}") from None
    if not idx or any(r != rr for r, rr in zip(idx, rows, strict=True)):
        raise UnknownNameError(f"rows must be a non-empty list of integers 0..5, got {rows!r}")
    if any(not 0 <= r <= 5 for r in idx) or len(set(idx)) != len(idx):
        raise UnknownNameError(f"row indices must be distinct and in 0..5, got {rows!r}")
    return tuple(idx)


class DHArm:
    """A serial manipulator described by a Denavit-Hartenberg table.

    Parameters
    ----------
    a : array_like, shape (n,)
        Link lengths (m). In the modified convention, row ``i`` holds
        ``a_{i-1}`` as in Craig's tables.
    alpha : array_like, shape (n,)
        Link twists (rad); ``alpha_{i-1}`` in the modified convention.
    d : array_like, shape (n,)
        Link offsets (m). For a prismatic joint, the joint variable is added.
    offset : array_like, shape (n,), optional
        Joint-variable offsets: ``theta_i = q_i + offset_i`` for revolute joints
        (rad), the fixed ``theta_i = offset_i`` for prismatic ones.
    convention : {"standard", "modified"}
        ``"standard"``: ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``, joint ``i``
        turns about ``z_{i-1}``. ``"modified"`` (Craig):
        ``A_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``, joint ``i`` turns about ``z_i``.
    joint_types : str or sequence of {"R", "P"}, optional
        Revolute (default) or prismatic, one letter per joint.
    base, tool : array_like, shape (4, 4), optional
        Fixed transforms before the first link and after the last one.
    q_min, q_max : array_like, shape (n,), optional
        Joint position limits (rad or m); ``-inf`` / ``inf`` for a joint
        that turns without limit (a URDF's continuous joint).
    qd_max : array_like, shape (n,), optional
        Symmetric joint velocity limits (rad/s or m/s).
    qdd_max : array_like, shape (n,), optional
        Symmetric joint acceleration limits (rad/s^2 or m/s^2).
    name : str
        A label for reports.
    joint_names : sequence of str, optional
        One name per joint; default ``"joint1"`` .. ``"jointn"`` (1-based, as
        printed reports number joints).
    """

    def __init__(
        self,
        a,
        alpha,
        d,
        offset=None,
        *,
        convention: str = "standard",
        joint_types: str | Sequence[str] | None = None,
        base=None,
        tool=None,
        q_min=None,
        q_max=None,
        qd_max=None,
        qdd_max=None,
        name: str = "",
        joint_names: Sequence[str] | None = None,
    ):
        a_arr = as_float_array(a, "a", ndim=1)
        alpha_arr = as_float_array(alpha, "alpha", ndim=1)
        d_arr = as_float_array(d, "d", ndim=1)
        n = a_arr.shape[0]
        if n == 0:
            raise ShapeError("a DH table needs at least one joint")
        offset_arr = np.zeros(n) if offset is None else as_float_array(offset, "offset", ndim=1)
        lengths = {"a": n, "alpha": alpha_arr.shape[0], "d": d_arr.shape[0], "offset": offset_arr.shape[0]}
        if len(set(lengths.values())) != 1:
            raise ShapeError(f"DH table columns differ in length: {lengths}")
        if convention not in CONVENTIONS:
            raise UnknownNameError(f"unknown DH convention {convention!r}; use one of {CONVENTIONS}")
        try:
            types = "R" * n if joint_types is None else "".join(joint_types).upper()
        except TypeError:
            raise ShapeError(f"joint_types must be {n} letters R or P, got {joint_types!r}") from None
        if len(types) != n or set(types) - {"R", "P"}:
            raise ShapeError(f"joint_types must be {n} letters R or P, got {joint_types!r}")

        self.a = _readonly(a_arr.copy())
        self.alpha = _readonly(alpha_arr.copy())
        self.d = _readonly(d_arr.copy())
        self.offset = _readonly(offset_arr.copy())
        self.convention = convention
        self.joint_types = types
        self.base = _transform(base, "base")
        self.tool = _transform(tool, "tool")
        self.q_min = _position_limit(q_min, "q_min", n, -np.inf)
        self.q_max = _position_limit(q_max, "q_max", n, np.inf)
        self.qd_max = _optional_limit(qd_max, "qd_max", n)
        self.qdd_max = _optional_limit(qdd_max, "qdd_max", n)
        if self.q_min is not None and self.q_max is not None and np.any(self.q_min > self.q_max):
            bad = np.flatnonzero(self.q_min > self.q_max).tolist()
            raise LimitsError(f"q_min > q_max for joints {bad} (0-based)")
        for lim_name in ("qd_max", "qdd_max"):
            lim = getattr(self, lim_name)
            if lim is not None and np.any(lim <= 0):
                raise LimitsError(f"{lim_name} must be positive")
        self.name = name
        names = tuple(f"joint{k + 1}" for k in range(n)) if joint_names is None else tuple(joint_names)
        if len(names) != n or not all(isinstance(nm, str) for nm in names):
            raise ShapeError(f"joint_names must be {n} strings, got {joint_names!r}")
        self.joint_names = names
        self._prismatic = _readonly(np.array([t == "P" for t in types]))
        self._any_prismatic = bool(self._prismatic.any())
        self._affine = tuple(_readonly(M) for M in self._affine_link_parts())

    def _affine_link_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``C, Mc, Ms, Md`` (each n x 4 x 4) with ``A_i = C + cos(theta) Mc + sin(theta) Ms + q Md``.

        Every DH link transform is affine in ``cos(theta_i)``, ``sin(theta_i)`` and,
        for a prismatic joint, in ``q_i``; precomputing the four parts turns the
        per-call work into three array operations.
        """
        n = self.n
        ca, sa, a, d = np.cos(self.alpha), np.sin(self.alpha), self.a, self.d
        C, Mc, Ms, Md = (np.zeros((n, 4, 4)) for _ in range(4))
        C[:, 3, 3] = 1.0
        if self.convention == "standard":
            # [[ct, -st ca, st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d], [0, 0, 0, 1]]
            Mc[:, 0, 0], Mc[:, 1, 1], Mc[:, 1, 2], Mc[:, 0, 3] = 1.0, ca, -sa, a
            Ms[:, 1, 0], Ms[:, 0, 1], Ms[:, 0, 2], Ms[:, 1, 3] = 1.0, -ca, sa, a
            C[:, 2, 1], C[:, 2, 2], C[:, 2, 3] = sa, ca, d
            Md[:, 2, 3] = 1.0
        else:
            # [[ct, -st, 0, a], [st ca, ct ca, -sa, -sa d], [st sa, ct sa, ca, ca d], [0, 0, 0, 1]]
            Mc[:, 0, 0], Mc[:, 1, 1], Mc[:, 2, 1] = 1.0, ca, sa
            Ms[:, 0, 1], Ms[:, 1, 0], Ms[:, 2, 0] = -1.0, ca, sa
            C[:, 0, 3], C[:, 1, 2], C[:, 2, 2] = a, -sa, ca
            C[:, 1, 3], C[:, 2, 3] = -sa * d, ca * d
            Md[:, 1, 3], Md[:, 2, 3] = -sa, ca
        Md[~self._prismatic] = 0.0
        return C, Mc, Ms, Md

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.a.shape[0]

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"DHArm{label}(n={self.n}, convention={self.convention!r}, joints={self.joint_types!r})"

    def _q(self, q) -> np.ndarray:
        q = as_float_array(q, "q")
        if q.ndim == 0 or q.shape[-1] != self.n:
            raise ShapeError(f"q must have {self.n} entries in its last axis, got shape {q.shape}")
        return q

    def link_transforms(self, q) -> np.ndarray:
        """The DH transform of each link, shape ``(..., n, 4, 4)``."""
        q = self._q(q)
        theta = np.where(self._prismatic, self.offset, q + self.offset) if self._any_prismatic else q + self.offset
        C, Mc, Ms, Md = self._affine
        A = C + np.cos(theta)[..., None, None] * Mc + np.sin(theta)[..., None, None] * Ms
        if self._any_prismatic:
            A += q[..., None, None] * Md
        return A

    def frames(self, q) -> np.ndarray:
        """Frames ``T_0 = base, T_1, ..., T_n`` in the world, shape ``(..., n + 1, 4, 4)``.

        The tool transform is not included; :meth:`fk` applies it.
        """
        A = self.link_transforms(q)
        T = np.empty((*A.shape[:-3], self.n + 1, 4, 4))
        T[..., 0, :, :] = self.base
        for i in range(self.n):
            np.matmul(T[..., i, :, :], A[..., i, :, :], out=T[..., i + 1, :, :])
        return T

    def fk(self, q) -> np.ndarray:
        """Pose of the end effector (tool frame), shape ``(..., 4, 4)``."""
        return self.frames(q)[..., -1, :, :] @ self.tool

    def position(self, q) -> np.ndarray:
        """Position of the end effector (m), shape ``(..., 3)``."""
        return self.fk(q)[..., :3, 3]

    def joint_positions(self, q) -> np.ndarray:
        """Origins of the base, of every link frame and of the tool, shape ``(..., n + 2, 3)``.

        Drawing straight segments between consecutive points sketches the arm.
        """
        T = self.frames(q)
        tip = (T[..., -1, :, :] @ self.tool)[..., None, :3, 3]
        return np.concatenate([T[..., :, :3, 3], tip], axis=-2)

    def jacobian(self, q, frame: str = "base", rows: str | Sequence[int] = "full") -> np.ndarray:
        """Geometric Jacobian (paper Eq. 5), linear rows first.

        Parameters
        ----------
        q : array_like, shape (..., n)
            Joint positions (rad or m).
        frame : {"base", "ee"}
            ``"base"``: velocities expressed in the base (world) frame. ``"ee"``:
            linear and angular rows rotated into the end-effector frame, as the
            paper's Eq. 59 and 63 are.
        rows : str or sequence of int
            ``"xy"``, ``"xyz"``, ``"full"`` (6 rows), ``"angular"`` or row indices
            0..5 of the 6-row Jacobian (0-2 linear, 3-5 angular).

        Returns
        -------
        numpy.ndarray, shape (..., len(rows), n)
            Maps joint velocities (rad/s) to end-effector velocities (m/s, rad/s).
        """
        q = self._q(q)
        if q.ndim > 1:
            return self._batch(q, frame, rows, pose=False)[1]
        return self._single(q, frame, rows)[1]

    def pose_and_jacobian(
        self, q, frame: str = "base", rows: str | Sequence[int] = "full"
    ) -> tuple[np.ndarray, np.ndarray]:
        """End-effector pose and Jacobian from one pass over the chain.

        Returns ``(fk(q), jacobian(q, frame, rows))``, shapes ``(..., 4, 4)`` and
        ``(..., len(rows), n)``, for the cost of one of them: a control loop
        that needs both should call this. A stack of configurations (``q`` of
        2 or more dimensions) goes through the vectorised
        :class:`ftqp.arms.chain.ZChain`, equal to the one-configuration
        products to rounding (tests/test_arms.py).
        """
        q = self._q(q)
        if q.ndim > 1:
            return self._batch(q, frame, rows)
        return self._single(q, frame, rows)

    def _single(self, q: np.ndarray, frame: str, rows) -> tuple[np.ndarray, np.ndarray]:
        """Pose and Jacobian of one validated configuration, from the product of the link transforms."""
        if frame not in FRAMES:
            raise UnknownNameError(f"unknown frame {frame!r}; use one of {FRAMES}")
        idx = resolve_rows(rows)
        T = self.frames(q)
        T_ee = T[..., -1, :, :] @ self.tool
        # Standard DH: joint i moves about z_{i-1}; modified: about z_i.
        axes_frames = T[..., :-1, :, :] if self.convention == "standard" else T[..., 1:, :, :]
        z = axes_frames[..., :3, 2]  # (..., n, 3)
        r = T_ee[..., None, :3, 3] - axes_frames[..., :3, 3]
        J = np.empty((*z.shape[:-2], 6, self.n))
        # z x r, written out: np.cross costs more than the rest of the Jacobian.
        J[..., 0, :] = z[..., 1] * r[..., 2] - z[..., 2] * r[..., 1]
        J[..., 1, :] = z[..., 2] * r[..., 0] - z[..., 0] * r[..., 2]
        J[..., 2, :] = z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]
        J[..., 3:, :] = np.swapaxes(z, -1, -2)
        if self._any_prismatic:
            P = self._prismatic
            J[..., :3, P] = J[..., 3:, P]
            J[..., 3:, P] = 0.0
        if frame == "ee":
            Rt = np.swapaxes(T_ee[..., :3, :3], -1, -2)
            J[..., :3, :] = Rt @ J[..., :3, :]
            J[..., 3:, :] = Rt @ J[..., 3:, :]
        return T_ee, (J if idx == ROW_SETS["full"] else J[..., list(idx), :])

    def _batch(self, q: np.ndarray, frame: str, rows, pose: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
        """Poses and Jacobians of a stack of configurations, by :class:`ftqp.arms.chain.ZChain`."""
        if frame not in FRAMES:
            raise UnknownNameError(f"unknown frame {frame!r}; use one of {FRAMES}")
        idx = resolve_rows(rows)
        chain = self.__dict__.get("_zchain")
        if chain is None:
            # Built on first use; two threads racing here build equal chains, either one is kept.
            from .arms.chain import dh_chain

            chain = dh_chain(self.a, self.alpha, self.d, self.offset, self.convention, self._prismatic,
                             self.base, self.tool)
            self._zchain = chain
        T, J = chain.pose_and_jacobian(q.reshape(-1, self.n), frame == "ee", pose)
        J = J.reshape(*q.shape[:-1], 6, self.n)
        return (None if T is None else T.reshape(*q.shape[:-1], 4, 4),
                J if idx == ROW_SETS["full"] else J[..., list(idx), :])

"""Joint limits of the arm, turned into bounds on the healthy-joint correction ``u`` (docs/qp.md, section 1).

``qd`` is the joints' velocity just before the fault and ``qd_after = qd + u``
the command just after. Each kind of limit is an interval on ``qd_after``
(all per joint, rad/s; ``dt`` in s):

- velocity: ``qd_min <= qd_after <= qd_max``;
- velocity change at the fault instant: ``|qd_after - qd| <= dqd_max``;
- acceleration from the previous command: ``|qd_after - qd_prev| <= qdd_max dt``;
- position one step ahead: ``q_min <= q + qd_after dt <= q_max``;
- braking (viability): towards a position limit ``d`` away, ``|qd_after| <= sqrt(2 qdd_max d)``
  (Flacco et al., ICRA 2015; as pink's ``AccelerationLimit``), so that the
  joint can still stop before its limit at ``qdd_max``. With commands held
  for ``dt`` this continuous-time bound lets the joint overshoot by up to
  about ``|qd| dt / 2``; :func:`braking_speed` takes half an acceleration
  step off it, which makes it sufficient in discrete time (the point of Del
  Prete, RA-L 2018).

They are intersected into ``lb <= u <= ub``. When two of them cannot both
hold on a joint, the one of lower priority yields (:data:`PRIORITY`) and the
outcome is recorded as a :class:`BoundConflict`; only a conflict between the
two actuator limits (acceleration and ``dqd_max``) cannot be resolved, and
raises :class:`~ftqp.errors.InfeasibleBoundsError`.
"""

from __future__ import annotations

import warnings
from numbers import Integral, Real

import numpy as np

from ._validation import as_vector, brief, joint_indices, real_float_copy
from .conflicts import PRIORITY, BoundConflict, raise_infeasible, settle
from .errors import LimitsError


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _one_based(mask: np.ndarray) -> list[int]:
    return (np.flatnonzero(mask) + 1).tolist()


def _values(value, name: str, *, finite: bool = False) -> np.ndarray | None:
    """A float copy of a scalar or 1-D limit, or None; complex, NaN (and inf when ``finite``) -> LimitsError."""
    if value is None:
        return None
    arr = real_float_copy(value, name, LimitsError, "a number or a numeric vector")
    if arr.ndim > 1 or arr.size == 0:
        raise LimitsError(f"{name} must be a number or a non-empty 1-D vector (one entry per joint), "
                          f"got shape {arr.shape}")
    if np.isnan(arr).any():
        raise LimitsError(f"{name} contains NaN at joints {_one_based(np.isnan(np.atleast_1d(arr)))} (1-based)")
    if finite and not np.isfinite(arr).all():
        raise LimitsError(f"{name} must be finite, got inf at joints {_one_based(~np.isfinite(np.atleast_1d(arr)))}"
                          " (1-based)")
    return arr


def _size(vectors: dict[str, np.ndarray | None], n) -> int:
    """The number of joints: from the vectors or ``n``; 0 when every limit is a scalar and ``n`` is not given."""
    lengths = {k: v.shape[0] for k, v in vectors.items() if v is not None and v.ndim == 1}
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 1:
            raise LimitsError(f"n must be a positive number of joints, got {brief(n)}")
        lengths = {"n": int(n), **lengths}
    if not lengths:
        return 0
    if len(set(lengths.values())) != 1:
        raise LimitsError(f"limit vectors must all have one entry per joint; got lengths {lengths}")
    return next(iter(lengths.values()))


def _check_range(lo: np.ndarray, hi: np.ndarray, name: str) -> None:
    bad = (lo > hi) | (lo == np.inf) | (hi == -np.inf)
    if bad.any():
        raise LimitsError(f"{name} range is empty at joints {_one_based(bad)} (1-based): "
                          f"min={lo[bad].tolist()}, max={hi[bad].tolist()}")


def _check_positive(v: np.ndarray, name: str) -> None:
    if (v <= 0).any():
        raise LimitsError(f"{name} must be positive; got {v[v <= 0].tolist()} at joints {_one_based(v <= 0)} (1-based)")


def braking_speed(d: np.ndarray, qdd_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest speed towards a position limit ``d >= 0`` away from which the joint can still stop (rad/s).

    Commands are held for ``dt`` and change by at most ``a dt`` per step
    (``a = qdd_max``). Braking from ``v`` by ``a dt`` per step travels
    ``v (v + a dt) / (2 a) - a dt^2 f (1 - f) / 2`` (``f`` the fractional part
    of ``v / (a dt)``), at most ``v^2 / (2 a) + v dt / 2 + a dt^2 / 8``; that
    is at most ``d`` when ``v <= sqrt(2 a d) - a dt / 2``. A speed below one
    acceleration step stops at once and only needs ``v dt <= d``. The bound
    is the larger of the two sufficient speeds, and tends to pink's
    ``sqrt(2 a d)`` as ``dt -> 0``.

    ``d`` (rad or m, ``>= 0``) and ``qdd_max`` (``> 0``, finite) are numbers or vectors of one length, ``dt`` (s) a
    positive number; anything else is a :class:`ftqp.errors.LimitsError`.
    """
    d, a = _values(d, "d"), _values(qdd_max, "qdd_max", finite=True)
    if d is None or a is None or (d.ndim and a.ndim and d.shape != a.shape):
        raise LimitsError(f"d and qdd_max must be numbers or vectors of one length, got {brief(d)}, {brief(a)}")
    if (d < 0).any():
        raise LimitsError(f"d must be >= 0 (the distance to the limit), got {d[d < 0].tolist()}")
    _check_positive(np.atleast_1d(a), "qdd_max")
    if isinstance(dt, bool) or not isinstance(dt, Real) or not (np.isfinite(dt) and dt > 0):
        raise LimitsError(f"dt must be a positive finite number of seconds, got {brief(dt)}")
    return _braking_speed(d, a, dt)


def _braking_speed(d: np.ndarray, qdd_max: np.ndarray, dt: float) -> np.ndarray:
    """:func:`braking_speed` without its checks (:class:`Limits` checked its arrays)."""
    return np.maximum(np.sqrt(2.0 * qdd_max * d) - 0.5 * qdd_max * dt, np.minimum(d / dt, qdd_max * dt))


def _renamed_jump_max(jump_max, dqd_max):
    """``jump_max``, the old name of ``dqd_max``, still accepted with a FutureWarning ("jump" now means only the
    end-effector velocity jump)."""
    if jump_max is None:
        return dqd_max
    if dqd_max is not None:
        raise LimitsError("jump_max is the old name of dqd_max: give one of them")
    message = "Limits(jump_max=...) is now Limits(dqd_max=...): 'jump' means the end-effector velocity jump"
    warnings.warn(message, FutureWarning, stacklevel=3)  # pragma: no mutate (mutmut's trampolines add frames)
    return jump_max


class Limits:
    """Joint limits of an ``n``-joint arm at one control step (docs/qp.md, section 1).

    Every option is one entry per joint of the arm (locked joints included:
    their entries are not used) or a scalar for every joint. ``inf`` means no
    limit. A kind of limit is on when its data is given.

    Parameters
    ----------
    qd_min, qd_max : array_like or float, optional
        Velocity limits on the command after the fault (rad/s, or m/s for
        prismatic joints). If only ``qd_max`` is given, ``qd_min = -qd_max``.
    dqd_max : array_like or float, optional
        Largest change of a healthy joint's velocity at the fault instant,
        ``|qd_after - qd| <= dqd_max`` (rad/s), typically ``qdd_max * dt``. Positive.
    q : array_like, optional
        Joint positions now (rad). With ``q_min``/``q_max`` and ``dt``, the
        position limits hold one step ahead: ``q_min <= q + qd_after dt <= q_max``.
    q_min, q_max : array_like or float, optional
        Position limits (rad).
    dt : float, optional
        Control period (s), positive.
    qd_prev : array_like, optional
        The previous command (rad/s). With ``qdd_max`` and ``dt``, the
        acceleration limit ``|qd_after - qd_prev| <= qdd_max dt``.
    qdd_max : array_like or float, optional
        Acceleration limits (rad/s^2), positive. Used by the acceleration limit
        (with ``qd_prev``) and by the braking bounds (with the position limits).
    braking : bool
        With ``qdd_max`` and position limits, also bound the speed towards a
        position limit ``d`` away by ``sqrt(2 qdd_max d)`` (default True).
    n : int, optional
        Number of joints. When every limit is a scalar and ``n`` is not
        given, the limits fit an arm of any size (:meth:`for_joints`).

    Raises
    ------
    ftqp.errors.LimitsError
        Vectors of different lengths, complex values, NaN, an empty range
        (``qd_min > qd_max``, ``qd_max = -inf``, ``q_min > q_max``...),
        non-positive ``dqd_max``, ``qdd_max`` or ``dt``, data that turns no
        limit on (``q`` without ``q_min``/``q_max``, ``qd_prev`` without
        ``qdd_max``...), a limit missing its ``dt``, or no limit at all.

    Notes
    -----
    Every kind but ``dqd_max`` bounds ``qd_after`` independently of the
    velocity before the fault; they are intersected once, at construction
    (:attr:`after_min`, :attr:`after_max`), so that :meth:`bounds` costs a few
    vector operations when no limits conflict. :attr:`bound_data` stacks them with
    :attr:`dqd_max`, shape (3, n), so that :func:`ftqp.solve_batch` gathers the
    limits of many members in one copy.
    """

    def __init__(self, qd_min=None, qd_max=None, dqd_max=None, q=None, q_min=None, q_max=None,
                 dt: float | None = None, *, qd_prev=None, qdd_max=None, braking: bool = True, n: int | None = None,
                 jump_max=None):
        dqd_max = _renamed_jump_max(jump_max, dqd_max)
        raw = {
            "qd_min": _values(qd_min, "qd_min"), "qd_max": _values(qd_max, "qd_max"),
            "dqd_max": _values(dqd_max, "dqd_max"), "q": _values(q, "q", finite=True),
            "q_min": _values(q_min, "q_min"), "q_max": _values(q_max, "q_max"),
            "qd_prev": _values(qd_prev, "qd_prev", finite=True), "qdd_max": _values(qdd_max, "qdd_max"),
        }
        if all(v is None for v in raw.values()):
            raise LimitsError("Limits needs at least one of qd_min, qd_max, dqd_max, q_min, q_max, qdd_max")
        self._options = {**raw, "dt": dt, "braking": braking}
        n = _size(raw, n)
        v = {k: a if a is None or a.ndim == 1 else np.full(max(n, 1), float(a)) for k, a in raw.items()}
        dt = self._check_dt(dt)
        self._check_needs(v, dt)
        inf = np.full(max(n, 1), np.inf)
        self.n: int | None = n or None
        self._sized: dict[int, Limits] = {}
        self.dt = dt
        self.qd_max = inf.copy() if v["qd_max"] is None else v["qd_max"]
        self.qd_min = -self.qd_max if v["qd_min"] is None else v["qd_min"]
        _check_range(self.qd_min, self.qd_max, "velocity (qd_min..qd_max)")
        self.dqd_max = inf.copy() if v["dqd_max"] is None else v["dqd_max"]
        _check_positive(self.dqd_max, "dqd_max")
        self.qdd_max = v["qdd_max"]
        if self.qdd_max is not None:
            _check_positive(self.qdd_max, "qdd_max")
        self.q, self.qd_prev = v["q"], v["qd_prev"]
        self.q_min = -inf if v["q_min"] is None else v["q_min"]
        self.q_max = inf.copy() if v["q_max"] is None else v["q_max"]
        _check_range(self.q_min, self.q_max, "position (q_min..q_max)")
        self.braking = bool(braking) and self.qdd_max is not None and self.q is not None
        self._kinds = self._intervals()
        lo, hi = -inf, inf.copy()
        for k_lo, k_hi in self._kinds.values():
            lo, hi = np.maximum(lo, k_lo), np.minimum(hi, k_hi)
        for name in ("qd_min", "qd_max", "dqd_max", "q", "q_min", "q_max", "qd_prev", "qdd_max"):
            if getattr(self, name) is not None:
                _readonly(getattr(self, name))
        self.after_min, self.after_max = _readonly(lo), _readonly(hi)
        self.bound_data = _readonly(np.stack([lo, hi, self.dqd_max]))
        # What ftqp.batch_limits.stack_bound_data joins for many members: bytes join at memory speed, where
        # reading an array's buffer is a Python call per member. Empty for limits of any size (sized first).
        self._bound_bytes = self.bound_data.tobytes() if self.n else b""

    @staticmethod
    def _check_dt(dt) -> float | None:
        if dt is None:
            return None
        try:
            if isinstance(dt, bool) or np.iscomplexobj(dt):
                raise TypeError
            dt = float(dt)
        except (TypeError, ValueError) as exc:
            raise LimitsError(f"dt must be a number of seconds, got {brief(dt)}") from exc
        if not np.isfinite(dt) or dt <= 0:
            raise LimitsError(f"dt must be a positive, finite number of seconds, got {dt}")
        return dt

    @staticmethod
    def _check_needs(v: dict, dt: float | None) -> None:
        """Each piece of data must turn a limit on, and each limit must have what it needs."""
        has_position = v["q_min"] is not None or v["q_max"] is not None
        if v["q"] is not None and not has_position:
            raise LimitsError("q is given without q_min or q_max: nothing to enforce")
        if has_position and v["q"] is None:
            raise LimitsError("q_min/q_max need the current positions q (and dt)")
        if v["q"] is not None and dt is None:
            raise LimitsError("q is given but dt is not: position limits are enforced one step dt ahead")
        if v["qd_prev"] is not None and v["qdd_max"] is None:
            raise LimitsError("qd_prev is given without qdd_max: nothing to enforce")
        if v["qd_prev"] is not None and dt is None:
            raise LimitsError("qd_prev and qdd_max need dt: the acceleration limit is "
                              "|qd_after - qd_prev| <= qdd_max dt")
        if v["qdd_max"] is not None and v["qd_prev"] is None and v["q"] is None:
            raise LimitsError("qdd_max needs qd_prev and dt (acceleration limit) or q, q_min/q_max and dt (braking)")

    def _intervals(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each kind of limit that is on, except ``dqd``, as an interval ``(lo, hi)`` on ``qd_after`` (rad/s)."""
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if self.qd_prev is not None:
            reach = self.qdd_max * self.dt
            out["acceleration"] = (self.qd_prev - reach, self.qd_prev + reach)
        if self.q is not None:
            out["position"] = ((self.q_min - self.q) / self.dt, (self.q_max - self.q) / self.dt)
        if self.braking:
            finite = np.isfinite(self.qdd_max)
            # inf * 0 would be NaN at a joint without an acceleration limit: no braking bound there.
            a = np.where(finite, self.qdd_max, 0.0)  # pragma: no mutate (equivalent: any finite filler)
            brake_lo = np.where(finite, -_braking_speed(np.maximum(self.q - self.q_min, 0.0), a, self.dt), -np.inf)
            brake_hi = np.where(finite, _braking_speed(np.maximum(self.q_max - self.q, 0.0), a, self.dt), np.inf)
            out["braking"] = (brake_lo, brake_hi)
        if np.isfinite(self.qd_min).any() or np.isfinite(self.qd_max).any():
            out["velocity"] = (self.qd_min, self.qd_max)
        return {k: (_readonly(lo), _readonly(hi)) for k, (lo, hi) in out.items()}

    @classmethod
    def from_arm(cls, arm, q=None, dt: float | None = None, *, qd_prev=None, velocity: bool = True,
                 acceleration: bool = True, position: bool = True, braking: bool = True) -> Limits:
        """The limits an arm stores (``arm.qd_max``, ``qdd_max``, ``q_min``, ``q_max``) at one step.

        Parameters
        ----------
        arm : ftqp.arms.Arm
            An arm with stored limits, a DH table or a URDF (for example
            :func:`ftqp.models.panda` or ``ftqp.models.robot("ur5")``); a
            continuous joint's infinite position limits bound nothing.
        q : array_like, shape (n,), optional
            Current positions (rad); with ``dt``, turns on the position limits
            (and, with ``qdd_max``, the braking bounds).
        dt : float, optional
            Control period (s). With ``qdd_max`` and without ``qd_prev``, the
            change at the fault instant is bounded by ``dqd_max = qdd_max dt``.
        qd_prev : array_like, shape (n,), optional
            The previous command (rad/s): the acceleration limit
            ``|qd_after - qd_prev| <= qdd_max dt`` replaces ``dqd_max``.
        velocity, acceleration, position, braking : bool
            Use each kind of limit when the arm has it (``acceleration`` covers
            both uses of ``qdd_max`` dt: ``dqd_max`` and the acceleration limit).

        Raises
        ------
        ftqp.errors.LimitsError
            The arm stores none of the requested limits, or their sizes differ from ``arm.n``.
        """
        if not all(hasattr(arm, a) for a in ("n", "qd_max", "qdd_max", "q_min", "q_max")):
            raise LimitsError(f"arm must be an arm with stored limits (ftqp.models), got {brief(arm)}")
        name = getattr(arm, "name", "")
        qd_max = arm.qd_max if velocity else None
        qdd = arm.qdd_max
        use_position = position and q is not None and (arm.q_min is not None or arm.q_max is not None)
        if q is not None and position and not use_position:
            raise LimitsError(f"arm {name!r} stores no position limits for q")
        use_acc = acceleration and qdd is not None and dt is not None
        use_brake = braking and qdd is not None and use_position
        dqd_max = np.multiply(qdd, cls._check_dt(dt)) if use_acc and qd_prev is None else None
        if qd_max is None and not use_acc and not use_position:
            has_position = arm.q_min is not None or arm.q_max is not None
            missing = ["velocity limits",
                       ("acceleration limits" if qdd is None else "dt for its acceleration limits") if acceleration
                       else None,
                       ("position limits" if not has_position else "q for its position limits") if position else None]
            raise LimitsError(f"arm {name!r} gives no limits here: no " + ", no ".join(m for m in missing if m))
        lim = cls(qd_max=qd_max, dqd_max=dqd_max, q=q if use_position else None,
                  q_min=arm.q_min if use_position else None, q_max=arm.q_max if use_position else None,
                  dt=dt, qd_prev=qd_prev if use_acc else None,
                  qdd_max=qdd if (use_acc and qd_prev is not None) or use_brake else None, braking=braking,
                  n=arm.n)
        return lim

    def for_joints(self, n: int) -> Limits:
        """These limits for an ``n``-joint arm (themselves when their size is already ``n``).

        Limits given as scalars only (``Limits(qd_max=1.0)``) fit any arm; the
        size is taken from the velocities they bound.
        """
        if self.n is not None:
            if self.n != n:
                raise LimitsError(f"limits are for {self.n} joints but the arm has {n}")
            return self
        sized = self._sized.get(n)  # pragma: no mutate (equivalent: a cache; a miss rebuilds the same limits)
        if sized is None:
            sized = self._sized[n] = Limits(**self._options, n=n)
        return sized

    def kinds(self, qd: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each kind of limit that is on, alone, as an interval ``(lo, hi)`` on ``qd_after`` (rad/s, shape (n,)).

        In the order of :data:`PRIORITY`; ``dqd`` needs the velocity ``qd`` before the fault.
        """
        out = dict(self._kinds)
        if qd is not None and np.any(np.isfinite(self.dqd_max)):
            out["dqd"] = (qd - self.dqd_max, qd + self.dqd_max)
        return {k: out[k] for k in PRIORITY if k in out}

    def bounds(self, qd: np.ndarray, healthy=None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``lb <= u <= ub`` on the correction (rad/s), conflicts settled by :data:`PRIORITY`.

        As :meth:`resolve` without the conflict records; ``qd`` and ``healthy`` are checked first
        (``ShapeError``, ``NonFiniteError``, ``JointIndexError``).
        """
        qd = as_vector(qd, "qd", self.n)
        if healthy is not None:
            joint_indices(healthy, qd.shape[0], allow_all=True)
            healthy = [int(k) for k in np.asarray(healthy).ravel()]
        lb, ub, _ = self.resolve(qd, healthy)
        return lb, ub

    def resolve(self, qd: np.ndarray, healthy=None) -> tuple[np.ndarray, np.ndarray, tuple[BoundConflict, ...]]:
        """Bounds on the correction and the conflicts settled on the way.

        Parameters
        ----------
        qd : numpy.ndarray, shape (n,)
            Joint velocities just before the fault (rad/s), already validated.
        healthy : sequence of int, optional
            0-based healthy joints; default every joint.

        Returns
        -------
        lb, ub : numpy.ndarray
            Bounds on ``u`` on the requested joints, ``lb <= ub``; may be infinite.
        conflicts : tuple of BoundConflict
            One per pair of limits that could not both hold, in joint order.

        Raises
        ------
        ftqp.errors.InfeasibleBoundsError
            The acceleration limit and ``dqd_max`` cannot both hold on some
            joint (named 1-based in the message, 0-based in ``joints``).
        """
        if self.n is None:
            return self.for_joints(qd.shape[0]).resolve(qd, healthy)
        if healthy is None:
            lo, hi, dq, v, joints = self.after_min, self.after_max, self.dqd_max, qd, None
        else:
            lo, hi, dq, v, joints = (self.after_min[healthy], self.after_max[healthy], self.dqd_max[healthy],
                                     qd[healthy], healthy)
        lb = lo - v
        np.maximum(lb, -dq, out=lb)
        ub = hi - v
        np.minimum(ub, dq, out=ub)
        bad = lb > ub  # pragma: no mutate (equivalent: settling a joint with lb == ub gives the same bounds)
        if True not in bad.tolist():  # on Python booleans: ndarray.any costs more at these sizes
            return lb, ub, ()
        # Only where the plain intersection is empty does the priority order matter.
        index = range(self.n) if joints is None else joints
        kinds = self.kinds(qd)
        conflicts, infeasible = [], []
        for i in np.flatnonzero(bad):
            k = int(index[i])
            after_lo, after_hi, found, clash = settle({name: (float(lo[k]), float(hi[k]))
                                                        for name, (lo, hi) in kinds.items()}, k)
            if clash:
                infeasible.append((k, clash))
                continue
            lb[i], ub[i] = after_lo - qd[k], after_hi - qd[k]
            conflicts.extend(found)
        if infeasible:
            raise_infeasible(infeasible, qd)
        return lb, ub, tuple(conflicts)

    def __repr__(self) -> str:
        kinds = list(self._kinds)
        if np.any(np.isfinite(self.dqd_max)):
            kinds.insert(1 if "acceleration" in kinds else 0, "dqd")
        dt = f", dt={self.dt} s" if self.dt is not None else ""
        return f"Limits(n={self.n or 'any'}, {', '.join(kinds) or 'none'}{dt})"


__all__ = ["PRIORITY", "BoundConflict", "Limits", "braking_speed"]

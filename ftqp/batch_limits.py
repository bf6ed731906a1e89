"""Joint limits of many members as arrays, validated once: :class:`BatchLimits` (docs/qp.md, section 9).

What ``B`` :class:`ftqp.Limits` objects would hold, in (B, n) arrays: for
:func:`ftqp.solve_batch`, whose members' bounds are then read in a few vector
operations instead of one Python object per member. Every kind of limit is
:class:`~ftqp.Limits`' (velocity, ``dqd_max``, acceleration, position,
braking), its intervals computed by :class:`~ftqp.Limits`' own code on the
arrays; each step is elementwise, so member ``i``'s bounds are bit for bit
those of :meth:`BatchLimits.member` ``(i)``, the :class:`~ftqp.Limits` of its
row.

:func:`stack_bound_data` gathers the same data from ``B`` :class:`~ftqp.Limits` objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import attrgetter

import numpy as np

from ._validation import brief, real_float_copy
from .errors import LimitsError
from .limits import Limits

_OPTIONS = ("qd_min", "qd_max", "dqd_max", "q", "q_min", "q_max", "qd_prev", "qdd_max")


def _where(bad: np.ndarray) -> str:
    """Where ``bad`` holds: members 0-based (as the Python API), joints 1-based (as :class:`Limits`' messages)."""
    if bad.ndim == 0:
        return "at every joint"
    if bad.ndim == 1:
        return f"at joints {(np.flatnonzero(np.atleast_1d(bad)) + 1).tolist()} (1-based)"
    members = np.flatnonzero(bad.any(axis=1))
    joints = np.flatnonzero(bad.any(axis=0)) + 1
    more = f" and {members.size - 10} more" if members.size > 10 else ""
    return f"in members {members[:10].tolist()}{more} (0-based) at joints {joints.tolist()} (1-based)"


def _values(value, name: str, *, finite: bool = False) -> np.ndarray | None:
    """A float copy of a scalar, (n,) or (B, n) limit, or None; complex, NaN (and inf when ``finite``) ->
    LimitsError naming the members and joints."""
    if value is None:
        return None
    arr = real_float_copy(value, name, LimitsError, "a number or a numeric array of one shape")
    if arr.ndim > 2 or arr.size == 0:
        raise LimitsError(f"{name} must be a number, an (n,) vector for every member or a (B, n) array (one row "
                          f"per member), got shape {arr.shape}")
    if np.isnan(arr).any():
        raise LimitsError(f"{name} contains NaN {_where(np.isnan(arr))}")
    if finite and not np.isfinite(arr).all():
        raise LimitsError(f"{name} must be finite, got inf {_where(~np.isfinite(arr))}")
    return arr


def _sizes(raw: dict, n) -> tuple[int | None, int]:
    """``(B, n)``: the members from the (B, n) arrays (None without any) and the joints from every array or ``n``."""
    if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
        raise LimitsError(f"n must be a positive number of joints, got {brief(n)}")
    shapes = {k: v.shape for k, v in raw.items() if v is not None and v.ndim >= 1}
    joints = {shape[-1] for shape in shapes.values()} | ({n} if n is not None else set())
    members = {shape[0] for shape in shapes.values() if len(shape) == 2}
    if len(joints) > 1 or len(members) > 1:
        raise LimitsError(f"limit arrays must all be (B, n) or (n,) for one B and n; got shapes {shapes}"
                          + (f" and n={n}" if n is not None else ""))
    if not joints:
        raise LimitsError("BatchLimits needs n when every limit is a scalar (or use one ftqp.Limits for all members)")
    (size,) = joints
    return (next(iter(members)) if members else None), int(size)


def _check_range(lo: np.ndarray, hi: np.ndarray, name: str) -> None:
    bad = (lo > hi) | (lo == np.inf) | (hi == -np.inf)
    if bad.any():
        raise LimitsError(f"{name} range is empty {_where(bad)}")


def _check_positive(v: np.ndarray, name: str) -> None:
    if (v <= 0).any():
        raise LimitsError(f"{name} must be positive; got {np.unique(v[v <= 0])[:5].tolist()} {_where(v <= 0)}")


class BatchLimits:
    """Joint limits of ``B`` members at one control step, as arrays (docs/qp.md, section 9).

    The options are :class:`ftqp.Limits`' (same units, meaning and
    defaults), each a scalar, an (n,) vector for every member, or a (B, n)
    array, one row per member; ``dt`` and ``braking`` are shared. Validated
    once, for every member at once; ``bound_data`` holds the bounds that
    :func:`ftqp.solve_batch` reads.

    Parameters
    ----------
    qd_min, qd_max, dqd_max, q, q_min, q_max, qd_prev, qdd_max : array_like or float, optional
        As :class:`ftqp.Limits`, shape (), (n,) or (B, n).
    dt : float, optional
        Control period (s), positive.
    braking : bool
        As :class:`ftqp.Limits`.
    n : int, optional
        Number of joints, needed only when every limit is a scalar.

    Attributes
    ----------
    members : int or None
        ``B``, from the (B, n) arrays; None when every option is shared (the limits fit a stack of any size).
    n : int
        Number of joints.
    bound_data : numpy.ndarray, shape (B, 3, n) or (1, 3, n)
        Per member ``after_min``, ``after_max`` and ``dqd_max`` (rad/s), as :attr:`ftqp.Limits.bound_data`.

    Raises
    ------
    ftqp.errors.LimitsError
        What :class:`ftqp.Limits` refuses, in any member (the members and joints named), and arrays of
        different shapes.
    """

    def __init__(self, qd_min=None, qd_max=None, dqd_max=None, q=None, q_min=None, q_max=None,
                 dt: float | None = None, *, qd_prev=None, qdd_max=None, braking: bool = True, n: int | None = None):
        given = dict(zip(_OPTIONS, (qd_min, qd_max, dqd_max, q, q_min, q_max, qd_prev, qdd_max), strict=True))
        raw = {k: _values(v, k, finite=k in ("q", "qd_prev")) for k, v in given.items()}
        if all(v is None for v in raw.values()):
            raise LimitsError("BatchLimits needs at least one of qd_min, qd_max, dqd_max, q_min, q_max, qdd_max")
        self.members, self.n = _sizes(raw, n)
        self.dt = Limits._check_dt(dt)
        Limits._check_needs(raw, self.dt)
        self._raw, self._braking_option, self._cache = raw, braking, {}
        inf = np.full(self.n, np.inf)
        # The attributes Limits' own interval code reads, as Limits.__init__ sets them; scalars stay 0-d arrays,
        # which give each joint the value np.full would.
        self.qd_max = inf if raw["qd_max"] is None else raw["qd_max"]
        self.qd_min = -self.qd_max if raw["qd_min"] is None else raw["qd_min"]
        _check_range(*np.broadcast_arrays(self.qd_min, self.qd_max), "velocity (qd_min..qd_max)")
        self.dqd_max = inf if raw["dqd_max"] is None else raw["dqd_max"]
        _check_positive(self.dqd_max, "dqd_max")
        self.qdd_max = raw["qdd_max"]
        if self.qdd_max is not None:
            _check_positive(self.qdd_max, "qdd_max")
        self.q, self.qd_prev = raw["q"], raw["qd_prev"]
        self.q_min = -inf if raw["q_min"] is None else raw["q_min"]
        self.q_max = inf if raw["q_max"] is None else raw["q_max"]
        _check_range(*np.broadcast_arrays(self.q_min, self.q_max), "position (q_min..q_max)")
        self.braking = bool(braking) and self.qdd_max is not None and self.q is not None
        lo, hi = -inf, inf
        for k_lo, k_hi in Limits._intervals(self).values():  # in Limits.__init__'s order: the same rounding
            lo, hi = np.maximum(lo, k_lo), np.minimum(hi, k_hi)
        rows = 1 if self.members is None else self.members
        self.bound_data = np.stack(np.broadcast_arrays(lo, hi, self.dqd_max), axis=-2).reshape(rows, 3, self.n)
        self.bound_data.setflags(write=False)

    def member(self, i: int) -> Limits:
        """The :class:`ftqp.Limits` of member ``i`` (0-based): its rows of the (B, n) arrays, the shared options."""
        if self.members is not None and not -self.members <= i < self.members:
            raise IndexError(f"member {i} of {self.members}")
        key = 0 if self.members is None else i % self.members
        lim = self._cache.get(key)
        if lim is None:
            rows = {k: v[key] if v is not None and v.ndim == 2 else v for k, v in self._raw.items()}
            lim = self._cache[key] = Limits(**rows, dt=self.dt, braking=self._braking_option, n=self.n)
        return lim

    def __getitem__(self, i: int) -> Limits:
        return self.member(i)

    def __repr__(self) -> str:
        return f"BatchLimits(members={self.members or 'any'}, n={self.n}, {self.member(0)!r})"


_BOUND_BYTES = attrgetter("_bound_bytes")


def stack_bound_data(limits: Sequence[Limits | None], n: int) -> np.ndarray | None:
    """The :attr:`Limits.bound_data` of ``B`` members stacked, shape (B, 3, n): rows ``after_min``, ``after_max``
    and ``dqd_max`` (rad/s) per member, for :func:`ftqp.solve_batch` (docs/qp.md, section 9).

    Entries are :class:`Limits` sized for ``n`` joints, or None (unbounded). A few passes over the entries and
    one copy of their data, no Python work per joint. None when some entry is neither (not a Limits, another
    size, of any size): the caller checks those one by one and sizes them (:meth:`Limits.for_joints`).
    """
    types = set(map(type, limits))
    if not all(t is type(None) or issubclass(t, Limits) for t in types):
        return None
    if type(None) in types:
        unbounded = np.array([np.full(n, -np.inf), np.full(n, np.inf), np.full(n, np.inf)]).tobytes()
        blobs = [unbounded if lim is None else lim._bound_bytes for lim in limits]
    else:
        blobs = list(map(_BOUND_BYTES, limits))
    if set(map(len, blobs)) - {24 * n}:  # float64 (3, n) each
        return None
    return np.frombuffer(b"".join(blobs), dtype=float).reshape(len(blobs), 3, n)


__all__ = ["BatchLimits", "stack_bound_data"]

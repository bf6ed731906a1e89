"""Input checks shared by every public function.

They turn malformed input into an :mod:`ftqp.errors` exception with a message
that names the argument, before numpy gets a chance to fail deep inside.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from numbers import Integral, Real

import numpy as np

from .errors import (
    AllJointsLockedError,
    InputError,
    JointIndexError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
)


def brief(value, limit: int = 80) -> str:
    """A one-line description of ``value`` for an error message: an array's shape and dtype, else a short repr."""
    if isinstance(value, np.ndarray) and value.size > 8:
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def real_float_copy(value, name: str, error: type[Exception], expected: str) -> np.ndarray:
    """A float64 copy of ``value`` (never the caller's array); complex or non-numeric -> ``error``.

    ``expected`` completes "``name`` must be ..." in the message for a value that is not numeric.
    """
    try:
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise error(f"{name} must be real, got complex values {brief(value)}")
        return arr.astype(float)  # pragma: no mutate (equivalent: astype(None) is float64 too); a copy
    except (TypeError, ValueError) as exc:
        if isinstance(exc, error):
            raise
        raise error(f"{name} must be {expected}, got {brief(value)}") from None


def as_float_array(value, name: str, ndim: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array with ``ndim`` dimensions."""
    try:
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise InputError(f"{name} must be real, got complex values")
        if arr.dtype != np.float64:
            arr = arr.astype(float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise ShapeError(f"{name} must be a numeric array, got {brief(value)}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ShapeError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not _all_finite(arr):
        raise NonFiniteError(f"{name} contains NaN or inf")
    return arr


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every entry of a float array is finite."""
    # A small array's sum on Python floats is finite only if every entry is (a NaN or inf propagates; an overflow
    # to inf only sends it to the entrywise check): cheaper than numpy's check at a Jacobian's size.
    if arr.size <= 64 and math.isfinite(sum(arr.ravel().tolist())):
        return True
    return bool(np.isfinite(arr).all())


def as_mask(value, name: str) -> np.ndarray:
    """``value`` as a boolean array (``ShapeError`` for another dtype, or nested sequences of mixed lengths)."""
    try:
        mask = np.asarray(value)
    except ValueError:
        raise ShapeError(f"{name} must be a boolean array of one shape, got sequences of mixed lengths") from None
    if mask.dtype != bool:
        raise ShapeError(f"{name} must be a boolean mask of shape (B, n), got dtype {mask.dtype}")
    return mask


def as_vector(value, name: str, length: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array, optionally of a given length."""
    arr = as_float_array(value, name, ndim=None)
    if arr.ndim == 0:
        raise ShapeError(f"{name} must be 1-D, got a scalar")
    if arr.ndim != 1:
        raise ShapeError(f"{name} must be 1-D, got shape {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise ShapeError(f"{name} must have length {length}, got {arr.shape[0]}")
    return arr


def as_jacobian(J) -> np.ndarray:
    """Return ``J`` as a finite 2-D float array with at least one row and column."""
    arr = as_float_array(J, "J", ndim=2)
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ShapeError(f"J must have at least one row and one column, got shape {arr.shape}")
    return arr


def joint_indices(locked, n: int, *, allow_all: bool = False) -> tuple[int, ...]:
    """Validate 0-based joint indices and return them sorted.

    Parameters
    ----------
    locked : iterable of int
        Joint indices (Python, 0-based).
    n : int
        Number of joints of the arm.
    allow_all : bool
        Accept a set that locks every joint.
    """
    if type(locked) in (list, tuple) and all(type(k) is int for k in locked):
        # The common call (a list of Python ints) skips the ABC checks below, which cost more than the rest.
        out = list(locked)
        if all(0 <= k < n for k in out) and len(set(out)) == len(out) and (allow_all or len(out) < n):
            return tuple(sorted(out))
    if isinstance(locked, (str, bytes)) or not isinstance(locked, Iterable | np.ndarray):
        if isinstance(locked, Integral) and not isinstance(locked, bool):
            locked = [locked]
        else:
            raise JointIndexError(f"locked must be a sequence of joint indices, got {brief(locked)}")
    items = list(np.asarray(locked).ravel()) if isinstance(locked, np.ndarray) else list(locked)
    out = []
    for k in items:
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, Integral | np.integer):
            raise JointIndexError(f"joint indices must be integers, got {brief(k)} in {brief(items)}")
        k = int(k)
        if not 0 <= k < n:
            raise JointIndexError(
                f"joint index {k} out of range for an arm of {n} joints (0-based: 0..{n - 1})"
            )
        out.append(k)
    if len(set(out)) != len(out):
        raise JointIndexError(f"joint indices are repeated: {brief(items)}")
    if not allow_all and len(out) == n:
        raise AllJointsLockedError(
            f"all {n} joints are locked: no healthy joint is left to compensate"
        )
    return tuple(sorted(out))


def count(value, name: str, minimum: int = 0) -> int:
    """``value`` as a whole number of at least ``minimum`` (bools, floats, strings and NaN refused)."""
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise InputError(f"{name} must be a whole number of at least {minimum}, got {brief(value)}")
    return int(value)


def number(value, name: str, *, minimum: float | None = None, positive: bool = False, finite: bool = True) -> float:
    """``value`` as a real number (no bool, string, complex or NaN): ``> 0`` if ``positive``, else ``>= minimum``."""
    ok = isinstance(value, Real) and not isinstance(value, (bool, np.bool_)) and not math.isnan(value)
    if ok and finite:
        ok = math.isfinite(value)
    if ok and positive:
        ok = value > 0
    if ok and minimum is not None:
        ok = value >= minimum
    if not ok:
        want = "a positive" if positive else "a" if minimum is None else f"a >= {minimum:g}"
        raise InputError(f"{name} must be {want} {'finite ' if finite else ''}number, got {brief(value)}")
    return float(value)


def as_bounds(value, name: str, length: int) -> np.ndarray:
    """``value`` as a float vector of ``length`` (a scalar is broadcast) with no NaN; +-inf means no bound."""
    try:
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise InputError(f"{name} must be real, got complex values")
        arr = np.broadcast_to(arr.astype(float), (length,)) if arr.ndim == 0 else arr.astype(float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise ShapeError(f"{name} must be a numeric array, got {brief(value)}") from exc
    if arr.shape != (length,):
        raise ShapeError(f"{name} must have shape ({length},), got {arr.shape}")
    if np.isnan(arr).any():
        raise NonFiniteError(f"{name} contains NaN")
    return arr


def check_arm(arm, name: str = "arm", needs: tuple[str, ...] = ("n", "jacobian", "pose_and_jacobian")) -> None:
    """Refuse what is not an arm of the :class:`ftqp.arms.Arm` interface (a name, a number, a dict).

    ``needs`` are the attributes the caller uses; ``n`` must be a positive whole number.
    """
    n = getattr(arm, "n", None)
    if not all(hasattr(arm, a) for a in needs) or isinstance(n, bool) or not isinstance(n, Integral) or n < 1:
        raise InputError(f"{name} must be an arm of the ftqp.arms.Arm interface (e.g. ftqp.models.panda()), "
                         f"got {brief(arm)}")


def choice(value, name: str, choices) -> str:
    """``value`` if it is one of the strings ``choices``, else an UnknownNameError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise UnknownNameError(f"unknown {name} {brief(value)}; use one of {', '.join(map(str, choices))}")
    return value

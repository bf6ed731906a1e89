"""The limit-aware QP for a stack of faults in one call: :func:`solve_batch` (docs/qp.md, "Many problems at once").

Member ``i`` is the problem ``ftqp.solve(J[i], qd[i], locked_i, limits_i)``
builds: stage 1 ``min ||J_H u - b||`` over the box ``lb <= u <= ub``, then
stage 2 the least ``||u||`` among its minimisers. The steps:

1. validate every input before any work (typed errors of :mod:`ftqp.errors`);
2. the bounds of every member from its :class:`~ftqp.Limits`, vectorised; a
   member whose limits cannot all hold gets the status ``INFEASIBLE`` and
   its error, the others go on;
3. map every member in closed form as :func:`ftqp.solve` does on its problem
   normalised by powers of two (:mod:`ftqp.qp.batch_closed_form`); a member
   whose closed form lies within its bounds is answered (the fast path of
   :func:`ftqp.solve`);
4. the others, normalised, run ftqp's active-set method together
   (:mod:`ftqp.qp.batch_activeset`), from the closed form clipped into the
   box with the joints that leave it held, each answer certified by ftqp's
   certificate (:mod:`ftqp.qp.batch_certificate`);
5. a member that is not certified within ``max_steps`` steps, or whose
   certificate needs the scalar code's linear program, is handed to
   :func:`ftqp.solve` (``fell_back``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from .._validation import as_mask, count
from ..backends import registry
from ..batch import row_norms
from ..batch_limits import BatchLimits, stack_bound_data
from ..errors import AllJointsLockedError, InfeasibleBoundsError, LimitsError, NonFiniteError, ShapeError
from ..limits import Limits
from . import activeset, batch_activeset, batch_closed_form
from .batch_certificate import Members, take
from .batch_closed_form import scalings as _scalings
from .batch_linalg import BLOCK
from .result import Status


class MemberStatus(str, Enum):
    """What :func:`solve_batch` says of one member's answer (a ``str``: ``res.status == "optimal"`` works).

    ``OPTIMAL`` and ``UNCERTIFIED`` mean what :class:`ftqp.Status` means;
    ``INFEASIBLE``: the member's limits cannot all hold (its ``u`` is NaN;
    :attr:`BatchQPResult.infeasible` holds the error naming the joints).
    """

    OPTIMAL = "optimal"
    UNCERTIFIED = "uncertified"
    INFEASIBLE = "infeasible"

    def __str__(self) -> str:
        return self.value


@dataclass
class BatchQPResult:
    """The limit-aware mappings of a stack of faults (:func:`solve_batch`); member ``i`` along the first axis.

    Attributes
    ----------
    u : numpy.ndarray, shape (B, n)
        Corrections of the healthy joints' velocities (rad/s), 0 on locked joints, NaN for infeasible members.
    qd_after : numpy.ndarray, shape (B, n)
        Joint velocities after each fault (rad/s): ``qd + u`` on healthy joints, 0 on locked ones.
    jump : numpy.ndarray, shape (B, m)
        End-effector velocity jumps ``J_H u_H - b`` (Eq. 23).
    jump_norm : numpy.ndarray, shape (B,)
    lost_contribution : numpy.ndarray, shape (B, m)
        ``b = J_L qd_L``, what the locked joints no longer produce.
    status : numpy.ndarray of MemberStatus, shape (B,)
    active : numpy.ndarray of int8, shape (B, n)
        -1 / +1 where a joint sits on its lower / upper bound, 0 elsewhere (and on locked joints).
    fast_path : numpy.ndarray of bool, shape (B,)
        Members whose closed form (Eq. 56) lies within the bounds: answered without an active-set step.
    fell_back : numpy.ndarray of bool, shape (B,)
        Members answered by :func:`ftqp.solve` instead of the batch.
    iterations : numpy.ndarray of int, shape (B,)
        Face solves in the batch after the closed form: the rounds of the start and the active-set steps (0 on
        the fast path).
    infeasible : dict of int to ftqp.errors.InfeasibleBoundsError
        Per infeasible member, the error that :func:`ftqp.solve` would raise (joints named in it).
    conflicts : dict of int to tuple of ftqp.limits.BoundConflict
        Per member whose limits conflicted and were settled by priority (:meth:`ftqp.Limits.resolve`).
    """

    u: np.ndarray
    qd_after: np.ndarray
    jump: np.ndarray
    jump_norm: np.ndarray
    lost_contribution: np.ndarray
    status: np.ndarray
    active: np.ndarray
    fast_path: np.ndarray
    fell_back: np.ndarray
    iterations: np.ndarray
    infeasible: dict = field(default_factory=dict)
    conflicts: dict = field(default_factory=dict)

    @property
    def certified(self) -> np.ndarray:
        """Members whose answer is certified optimal, shape (B,)."""
        return self.status == MemberStatus.OPTIMAL

    @property
    def fallback_members(self) -> np.ndarray:
        """Indices of the members answered by :func:`ftqp.solve`."""
        return np.flatnonzero(self.fell_back)

    def __len__(self) -> int:
        return self.u.shape[0]


# Validation ---------------------------------------------------------------------------------------------


def _members(mask: np.ndarray, limit: int = 10) -> str:
    rows = np.flatnonzero(mask)
    more = f" and {rows.size - limit} more" if rows.size > limit else ""
    return f"{rows[:limit].tolist()}{more}"


def _float_stack(value, name: str, ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise ShapeError(f"{name} must be real, got complex values")
        arr = arr.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ShapeError):
            raise
        raise ShapeError(f"{name} must be a numeric array of one shape (members of mixed shapes cannot stack)") \
            from None
    if arr.ndim != ndim:
        raise ShapeError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.isfinite(arr).all():  # one pass over the stack; the members are named only when one is bad
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        raise NonFiniteError(f"{name} contains NaN or inf in members {_members(bad)} (0-based)")
    return arr


def _check_inputs(J, qd, locked) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    J = _float_stack(J, "J", 3)
    qd = _float_stack(qd, "qd", 2)
    mask = as_mask(locked, "locked")
    B, m, n = J.shape
    if qd.shape != (B, n) or mask.shape != (B, n):
        raise ShapeError(f"shapes disagree: J {J.shape}, qd {qd.shape}, locked {mask.shape}; "
                         "expected (B, m, n), (B, n), (B, n)")
    if m == 0 or n == 0:
        raise ShapeError(f"J must have at least one row and one column, got shape {J.shape}")
    all_locked = mask.all(axis=1)
    if all_locked.any():
        raise AllJointsLockedError(f"members {_members(all_locked)} lock every joint: no healthy joint is left")
    return J, qd, mask


def _limits_list(limits, B: int, n: int):
    """``None``, one shared :class:`Limits` (sized to ``n``), a :class:`BatchLimits` or one entry per member,
    checked; for the last two, also the members' bounds data (B, 3, n) (:func:`ftqp.limits.stack_bound_data`)."""
    if limits is None:
        return None, None
    if isinstance(limits, Limits):
        return limits.for_joints(n), None
    if isinstance(limits, BatchLimits):
        if limits.n != n:
            raise LimitsError(f"limits are for {limits.n} joints but J has {n}")
        if limits.members not in (None, B):
            raise ShapeError(f"limits holds {limits.members} members for {B}")
        return limits, np.broadcast_to(limits.bound_data, (B, 3, n))
    if not isinstance(limits, Sequence) or isinstance(limits, str):
        raise LimitsError("limits must be an ftqp.Limits, an ftqp.BatchLimits, None or a sequence of Limits, got "
                          f"{type(limits).__name__}")
    if len(limits) != B:
        raise ShapeError(f"limits has {len(limits)} entries for {B} members")
    data = stack_bound_data(limits, n)
    if data is not None:  # every entry a Limits sized for these joints, or None: nothing to check one by one
        return limits, data
    out = list(limits)
    for i, lim in enumerate(out):
        if lim is None:
            continue
        if not isinstance(lim, Limits):
            raise LimitsError(f"limits[{i}] must be an ftqp.Limits or None, got {type(lim).__name__}")
        if lim.n != n:
            try:
                out[i] = lim.for_joints(n)
            except LimitsError as err:  # name the member: the message alone does not say which one
                raise LimitsError(f"limits[{i}]: {err}") from None
    return out, stack_bound_data(out, n)  # every entry now sized for these joints, or None


# Bounds -------------------------------------------------------------------------------------------------


def _bounds(limits, data, qd: np.ndarray, mask: np.ndarray):
    """``lb, ub`` (B, n) on ``u`` (0 on locked joints), infeasible members' errors and settled conflicts.

    As :meth:`ftqp.Limits.resolve`, vectorised: ``max(after_min - qd, -dqd_max) <= u <= min(after_max - qd,
    dqd_max)``; only members where that interval is empty go through ``resolve`` (priorities, errors).
    """
    B, n = qd.shape
    lb, ub = np.empty((B, n)), np.empty((B, n))
    conflicting = np.zeros(B, dtype=bool)
    shared = limits is None or isinstance(limits, Limits)
    if limits is None:
        lo, hi, dq = np.full(n, -np.inf), np.full(n, np.inf), np.full(n, np.inf)
    elif shared:
        lo, hi, dq = limits.after_min, limits.after_max, limits.dqd_max
    else:
        lo, hi, dq = data[:, 0], data[:, 1], data[:, 2]
    neg = np.negative(dq) if shared else np.empty((min(B, BLOCK), n))
    # In blocks of members: the temporaries stay in cache, where whole-stack ones would cost a pass over memory each.
    for start in range(0, B, BLOCK):
        k = slice(start, start + BLOCK)
        low, up, locked = lb[k], ub[k], mask[k]
        lo_k, hi_k, dq_k = (lo, hi, dq) if shared else (lo[k], hi[k], dq[k])
        neg_k = neg if shared else np.negative(dq_k, out=neg[:low.shape[0]])
        np.subtract(lo_k, qd[k], out=low)
        np.maximum(low, neg_k, out=low)
        np.subtract(hi_k, qd[k], out=up)
        np.minimum(up, dq_k, out=up)
        np.copyto(low, 0.0, where=locked)
        np.copyto(up, 0.0, where=locked)
        empty = low > up
        if empty.any():
            conflicting[k] = empty.any(axis=1)
    infeasible, conflicts = {}, {}
    for i in np.flatnonzero(conflicting).tolist():
        lim = limits if isinstance(limits, Limits) else limits[i]
        healthy = np.flatnonzero(~mask[i])
        try:
            lb_i, ub_i, found = lim.resolve(qd[i], healthy.tolist())
        except InfeasibleBoundsError as exc:
            infeasible[i] = exc
            lb[i], ub[i] = 0.0, 0.0
            continue
        lb[i, healthy], ub[i, healthy] = lb_i, ub_i
        if found:
            conflicts[i] = found
    return lb, ub, infeasible, conflicts


# The call -----------------------------------------------------------------------------------------------


def solve_batch(J, qd, locked, limits=None, *, max_steps: int | None = None, fallback: bool = True,
                solver: str = "daqp") -> BatchQPResult:
    """The lexicographic limit-aware QP of ``B`` faults at once (docs/qp.md, "Many problems at once").

    Parameters
    ----------
    J : array_like, shape (B, m, n)
        Jacobians at the fault instants.
    qd : array_like, shape (B, n)
        Joint velocities just before each fault (rad/s).
    locked : array_like of bool, shape (B, n)
        True on each member's locked joints; every member keeps a healthy joint.
    limits : ftqp.Limits, ftqp.BatchLimits, or a sequence of B ftqp.Limits or None, optional
        One set of limits for every member, or one per member: a :class:`~ftqp.BatchLimits` of (B, n)
        arrays (validated once, read in a few vector operations), or B ``Limits`` objects (None: unbounded),
        equivalent bit for bit.
    max_steps : int, optional
        Active-set steps allowed in the batch, after the start, before a member
        falls back (default ``ftqp.qp.activeset.max_steps(n)``).
    fallback : bool
        Hand the members that the batch does not certify to :func:`ftqp.solve`
        (default). ``False`` leaves them ``UNCERTIFIED`` with the batch's last
        iterate (to measure the batch alone).
    solver : str
        The backend of the fallback's :func:`ftqp.solve`.

    Returns
    -------
    BatchQPResult
        Member ``i`` as ``ftqp.solve(J[i], qd[i], flatnonzero(locked[i]), limits_i)`` gives it.

    Raises
    ------
    ftqp.errors.ShapeError, ftqp.errors.NonFiniteError, ftqp.errors.AllJointsLockedError
        Inputs of the wrong shape or mixed shapes, NaN or inf (the members are named), a member with no
        healthy joint; before any work.
    ftqp.errors.LimitsError
        Limits that are not ``ftqp.Limits`` or ``ftqp.BatchLimits``, or sized for another number of joints
        (a ``BatchLimits`` for another number of members: ``ShapeError``).
    ftqp.errors.InputError
        ``max_steps`` that is not a whole number of at least 0.
    ftqp.errors.UnknownNameError
        A ``solver`` that :func:`ftqp.solve` would refuse; before any work.
    """
    J, qd, mask = _check_inputs(J, qd, locked)
    B, _, n = J.shape
    steps = activeset.max_steps(n) if max_steps is None else count(max_steps, "max_steps")
    solver = registry.check(solver)
    limits, data = _limits_list(limits, B, n)
    lb, ub, infeasible, conflicts = _bounds(limits, data, qd, mask)
    healthy = ~mask
    cf = batch_closed_form.closed_form(J, qd, mask, lb, ub)
    u, jump, b = cf.u, cf.jump, cf.b
    bad = np.zeros(B, dtype=bool)
    bad[list(infeasible)] = True
    inside = ~bad if limits is None else ((u >= lb) & (u <= ub)).all(axis=1) & ~bad
    act = np.zeros((B, n), dtype=np.int8) if limits is None else _active_within(u, lb, ub, healthy)
    iterations = np.zeros(B, dtype=int)
    certified = np.ones(B, dtype=bool)
    fell_back = np.zeros(B, dtype=bool)
    rest = np.flatnonzero(~inside & ~bad)
    if rest.size:
        found = _limited(J, b, u, lb, ub, mask, rest, cf.soa, steps)
        u[rest], act[rest], iterations[rest] = found.u, found.active, found.steps
        certified[rest] = found.outcome == batch_activeset.CERTIFIED
        jump[rest] = np.einsum("cmn,cn->cm", J[rest], u[rest]) - b[rest]  # u is 0 on the locked joints
    if fallback and rest.size:
        for i in rest[~certified[rest]].tolist():
            lim = limits if limits is None or isinstance(limits, Limits) else limits[i]
            res = _solve_one(J[i], qd[i], np.flatnonzero(mask[i]), lim, solver)
            u[i], act[i], jump[i] = res.u, _active_codes(res.active), res.jump
            certified[i] = res.status is Status.OPTIMAL
            fell_back[i] = True
    status = np.empty(B, dtype=object)
    status.fill(MemberStatus.OPTIMAL)  # np.full would store the enum's str value
    status[~certified] = MemberStatus.UNCERTIFIED
    status[bad] = MemberStatus.INFEASIBLE
    u[bad], jump[bad], act[bad] = np.nan, np.nan, 0
    qd_after, jump_norm = cf.qd_after, cf.jump_norm
    redo = np.flatnonzero(~inside | bad)
    qd_after[redo] = np.where(mask[redo], 0.0, qd[redo] + u[redo])
    jump_norm[redo] = _jump_norms(jump[redo])
    return BatchQPResult(u=u, qd_after=qd_after, jump=jump, jump_norm=jump_norm, lost_contribution=b, status=status,
                         active=act, fast_path=inside, fell_back=fell_back, iterations=iterations,
                         infeasible=infeasible, conflicts=conflicts)


def _jump_norms(jump: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # squares beyond the range: computed again by row_norms
        return row_norms(jump)


def _limited(J, b, u, lb, ub, mask, rest, soa, steps) -> batch_activeset.Outcome:
    """The members ``rest`` through the active-set method, normalised; ``u`` and ``active`` of the outcome (C, n)
    in the units given.

    When every one of them has the same number ``h < n`` of healthy joints (a stack of single faults), only
    their healthy columns go in: each step's arrays are ``h / n`` of the size, and a face's Gram matrix is
    bordered by the held joints alone.
    """
    h = mask.shape[1] - np.count_nonzero(mask[rest], axis=1)
    cols = np.argsort(mask[rest], axis=1, kind="stable")[:, :h[0]] if (h == h[0]).all() and h[0] < mask.shape[1] \
        else None

    def inward(x):  # (C, n) -> (C, h) on the healthy columns
        return x if cols is None else np.take_along_axis(x, cols, axis=1)

    J_r = J[rest] if cols is None else np.take_along_axis(J[rest], cols[:, None, :], axis=2)
    healthy = ~inward(mask[rest])
    lb_r, ub_r, b_r = inward(lb[rest]), inward(ub[rest]), b[rest]
    s_J, s_u, nJ, nb = _scalings(J_r, healthy, b_r, lb_r, ub_r)
    if soa is not None and cols is None:
        Jn = take(soa, rest) / s_J
    else:
        Jn = batch_closed_form.soa(J_r, healthy) / s_J
    mem = Members.of(Jn, b_r.T / (s_J * s_u), lb_r.T / s_u, ub_r.T / s_u, healthy.T, nJ / s_J, nb / (s_J * s_u))
    found = _active_set(mem, inward(u[rest]).T / s_u, steps)
    x, act = (found.u * s_u).T, found.active.T
    if cols is not None:
        x, act = np.zeros(mask[rest].shape), np.zeros(mask[rest].shape, dtype=np.int8)
        np.put_along_axis(x, cols, (found.u * s_u).T, axis=1)
        np.put_along_axis(act, cols, found.active.T, axis=1)
    found.u, found.active = x, act
    return found


def _active_set(mem: Members, u_cf: np.ndarray, steps: int) -> batch_activeset.Outcome:
    """ftqp's active-set method on the members ``mem`` from their closed form ``u_cf`` (n, C), clipped into the
    box with the joints it clips held (as :func:`ftqp.qp.activeset.cold_start`), then the joints that each new
    face's optimum puts outside the box (:func:`~ftqp.qp.batch_activeset.hold_violators`)."""
    x0 = np.minimum(np.maximum(u_cf, mem.lb), mem.ub)
    act0 = (u_cf > mem.ub).astype(np.int8) - (u_cf < mem.lb)
    x0, act0, rounds = batch_activeset.hold_violators(mem, x0, act0)
    found = batch_activeset.solve(mem, x0, act0, steps)
    found.steps += rounds
    return found


def _solve_one(J, qd, locked, limits, solver):
    from .solve import solve

    return solve(J, qd, locked.tolist(), limits, solver=solver)


def _active_codes(active: list) -> list[int]:
    """-1 / +1 / 0 of :attr:`ftqp.QPResult.active` (``"lower"``, ``"upper"``, ``None``), for a row of ``act``."""
    return [-1 if a == "lower" else 1 if a == "upper" else 0 for a in active]


def _active_within(u, lb, ub, healthy, rtol: float = 1e-9) -> np.ndarray:
    """:meth:`ftqp.QPProblem.active` per member: which bound each healthy joint sits on, within
    ``rtol (1 + min(|bound|, 1e300))``."""
    t = np.abs(ub)
    np.minimum(t, 1e300, out=t)
    t += 1.0
    t *= rtol
    np.subtract(ub, t, out=t)
    act = (u >= t).view(np.int8)
    np.abs(lb, out=t)
    np.minimum(t, 1e300, out=t)
    t += 1.0
    t *= rtol
    t += lb
    act -= (u <= t).view(np.int8)
    act *= healthy
    return act


__all__ = ["BatchQPResult", "MemberStatus", "solve_batch"]

"""ftqp's active-set method (:func:`ftqp.qp.activeset.solve`) on a stack of problems, all advancing together.

Each step does for every running member what one step of the scalar method
does for one problem: solve the face (:class:`~ftqp.qp.batch_certificate.FaceStack`);
if the face's optimum leaves the box, step towards it (or towards the jump's
nearest minimiser) and hold the joint that blocks; otherwise check the
certificate (:func:`~ftqp.qp.batch_certificate.check`) and release the joint
whose multiplier is most wrong, or stop: certified. Members that stop drop
out of the stack, so a step costs in proportion to the members still running.

Normalised units (:mod:`ftqp.qp.scaling`) and the layout of
:mod:`ftqp.qp.batch_certificate` (members along the last axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .activeset import DUAL_RTOL, FEAS_RTOL
from .batch_certificate import FaceStack, Members, check, mat_t_vec, mat_vec, take

CERTIFIED, UNDECIDED, EXHAUSTED = 0, 1, 2
"""Outcomes of a member: certified, needs the scalar certificate's linear program, out of steps."""


@dataclass
class Outcome:
    """What :func:`solve` found for each member (arrays of shape (C,) or (n, C)).

    Attributes
    ----------
    u : numpy.ndarray, shape (n, C)
        The certified optimum (normalised units), or the last iterate of a member not certified.
    active : numpy.ndarray of int8, shape (n, C)
    outcome : numpy.ndarray of int
        :data:`CERTIFIED`, :data:`UNDECIDED` or :data:`EXHAUSTED`.
    steps : numpy.ndarray of int
        Active-set steps taken (as ``Certified.steps``).
    violation : numpy.ndarray
        The certificate's ``dual_violation`` (certified members).
    """

    u: np.ndarray
    active: np.ndarray
    outcome: np.ndarray
    steps: np.ndarray
    violation: np.ndarray


def _face_optimum(mem: Members, face: FaceStack, act: np.ndarray, free: np.ndarray) -> np.ndarray:
    """The optimum on each face: held joints at their bounds, free ones ``pinv(J_F) (b - J_A c_A)``."""
    c = np.where(act < 0, mem.lb, np.where(act > 0, mem.ub, 0.0))
    return np.where(free, face.solve(mem.b - mat_vec(mem.J, c)), c)


def _leaves_box(p: np.ndarray, mem: Members) -> np.ndarray:
    """Whether a joint of ``p`` is outside its bounds beyond ``FEAS_RTOL (1 + max|p|)``, per member."""
    tol = FEAS_RTOL * (1.0 + np.abs(p).max(axis=0))
    return ((mem.lb - p).max(axis=0) > tol) | ((p - mem.ub).max(axis=0) > tol)


def _target(x, p, face: FaceStack, mem: Members) -> np.ndarray:
    """:func:`ftqp.qp.activeset._target` per member: the jump's nearest minimiser while the jump can shrink, else
    the face's least-norm optimum ``p``."""
    r = mem.b - mat_vec(mem.J, x)
    near = x + face.solve(r)  # zero on the joints that the face holds
    w_x = np.sqrt(np.einsum("mc,mc->c", r, r))
    w = mat_vec(mem.J, near) - mem.b
    w_near = np.sqrt(np.einsum("mc,mc->c", w, w))
    use = w_near < w_x - FEAS_RTOL * (mem.b_norm + mem.scale * np.abs(x).max(axis=0))
    return np.where(use, near, p)


def _step_into_box(x, p, mem: Members, act) -> tuple[np.ndarray, np.ndarray]:
    """From ``x`` towards ``p`` as far as the box allows, holding the joint that blocks, per member (in place).

    Returns the fraction of the step taken and the joint that blocked (-1 where ``p`` is inside the box: there
    ``x`` moves to ``p``).
    """
    cols = np.arange(x.shape[1])
    tol = FEAS_RTOL * (1.0 + np.abs(p).max(axis=0))
    low = p < mem.lb - tol
    high = p > mem.ub + tol
    step = p - x
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(low, (mem.lb - x) / step, np.where(high, (mem.ub - x) / step, np.inf))
    k = np.argmin(t, axis=0)
    blocked = low[k, cols] | high[k, cols]
    fraction = np.where(blocked, np.clip(t[k, cols], 0.0, 1.0), 1.0)
    x += fraction * step
    c = cols[blocked]
    kb = k[blocked]
    is_low = low[kb, c]
    act[kb, c] = np.where(is_low, -1, 1)
    x[kb, c] = np.where(is_low, mem.lb[kb, c], mem.ub[kb, c])
    np.minimum(np.maximum(x, mem.lb), mem.ub, out=x)
    return fraction, np.where(blocked, k, -1)


def hold_violators(mem: Members, x0: np.ndarray, act0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A start closer to the optimum: hold at once every free joint that the face's optimum puts outside the
    box (the cold start's rule), and repeat on the new face until its optimum is inside the box.

    Each round holds at least one more joint, so there are at most ``h`` of them. The method proper holds one
    blocking joint per step; on long chains with many active bounds this start saves most of those steps. A
    joint held here that the optimum does not hold is released by the certificate. Returns a feasible ``x``
    on the held bounds, the active set, and the rounds each member took.
    """
    x, act = x0.copy(), act0.astype(np.int8, copy=True)
    rounds = np.zeros(x.shape[1], dtype=int)
    todo = np.arange(x.shape[1])
    for _ in range(x.shape[0] + 1):  # a round that holds no joint ends a member
        if not todo.size:
            break
        sub = mem.take(todo)
        a = take(act, todo)
        free = sub.healthy & (a == 0)
        p = _face_optimum(sub, FaceStack(sub.J, free & ~sub.negligible, sub.scale), a, free)
        tol = FEAS_RTOL * (1.0 + np.abs(p).max(axis=0))
        low, high = free & (p < sub.lb - tol), free & (p > sub.ub + tol)
        a[low], a[high] = -1, 1
        act[:, todo] = a
        x[:, todo] = np.where(a < 0, sub.lb, np.where(a > 0, sub.ub, np.minimum(np.maximum(p, sub.lb), sub.ub)))
        moved = (low | high).any(axis=0)
        rounds[todo[moved]] += 1
        todo = todo[moved]
    return x, act, rounds


def _unsettled(mem: Members, face: FaceStack, x: np.ndarray) -> np.ndarray:
    """Members on the SVD route whose ``x`` is not yet their face's optimum: one more refinement step,
    ``x_F - pinv(J_F) w``, would lower the jump by more than stage 1's tolerance. Near cond(J_F) = 1/eps the
    refinements of :meth:`FaceStack.solve` need not converge; the scalar certificate decides those members
    (a jump of 54 ||b|| above the optimum was labelled optimal at cond 1e14, tests/test_trust_campaign.py)."""
    out = np.zeros(x.shape[1], dtype=bool)
    S = np.flatnonzero(face.svd)
    if S.size:
        w_S = mat_vec(mem.J[:, :, S], x[:, S]) - mem.b[:, S]
        after = w_S - mat_vec(face.Jz[:, :, S], mat_t_vec(face.pinv_t[:, :, S], w_S))
        tol1 = DUAL_RTOL * mem.b_norm[S] + mem.noise[S] * mem.scale[S] * np.abs(x[:, S]).max(axis=0)
        out[S] = np.sqrt(np.einsum("mc,mc->c", w_S, w_S)) - np.sqrt(np.einsum("mc,mc->c", after, after)) > tol1
    return out


def solve(mem: Members, x0: np.ndarray, act0: np.ndarray, max_steps: int) -> Outcome:
    """The certified optimum of each member, by active-set steps from the feasible ``x0`` (n, C) holding ``act0``.

    As :func:`ftqp.qp.activeset.solve` with ``u0 = x0``, member by member; a
    member still running after ``max_steps`` steps is :data:`EXHAUSTED`.
    """
    n, C = x0.shape
    out = Outcome(x0.copy(), act0.astype(np.int8), np.full(C, EXHAUSTED), np.zeros(C, dtype=int), np.zeros(C))
    idx = np.arange(C)
    x, act = x0.copy(), act0.astype(np.int8, copy=True)
    frozen = np.zeros((n, C), dtype=bool)
    released = np.full(C, -1)
    for step in range(max_steps + 1):
        if idx.size == 0:
            break
        free = mem.healthy & (act == 0)
        face = FaceStack(mem.J, free & ~mem.negligible, mem.scale)
        p = _face_optimum(mem, face, act, free)
        leave = _leaves_box(p, mem)
        keep = np.ones(idx.size, dtype=bool)
        L = np.flatnonzero(leave)
        if L.size:
            mem_L, x_L, act_L = mem.take(L), take(x, L), take(act, L)
            target = _target(x_L, take(p, L), face.take(L), mem_L)
            fraction, blocked = _step_into_box(x_L, target, mem_L, act_L)
            x[:, L], act[:, L] = x_L, act_L
            stuck = (blocked >= 0) & (blocked == released[L]) & (fraction <= 0.0)
            frozen[blocked[stuck], L[stuck]] = True
            frozen[:, L[~stuck & (fraction > 0.0)]] = False
            released[L] = -1
        K = np.flatnonzero(~leave)
        if K.size:
            mem_K = mem.take(K)
            x_K = np.minimum(np.maximum(take(p, K), mem_K.lb), mem_K.ub)
            x[:, K] = x_K
            face_K = face.take(K)
            decision = check(mem_K, face_K, x_K, take(act, K), take(frozen, K))
            unsettled = _unsettled(mem_K, face_K, x_K)
            decision.undecided |= unsettled
            decision.certified &= ~unsettled
            decision.release[unsettled] = -1
            rel = decision.release >= 0
            R = K[rel]
            act[decision.release[rel], R] = 0
            released[R] = decision.release[rel]
            stop = decision.certified | decision.undecided
            S = K[stop]
            out.outcome[idx[S]] = np.where(decision.certified[stop], CERTIFIED, UNDECIDED)
            out.steps[idx[S]] = step
            out.violation[idx[S]] = decision.violation[stop]
            keep[S] = False
        out.u[:, idx], out.active[:, idx] = x, act
        if not keep.all():
            idx, released = idx[keep], released[keep]
            x, act, frozen = take(x, keep), take(act, keep), take(frozen, keep)
            mem = mem.take(keep)
    out.steps[idx] = max_steps
    return out


__all__ = ["CERTIFIED", "EXHAUSTED", "UNDECIDED", "Outcome", "solve"]

"""The simulation loop: a healthy arm and a faulty arm follow the same reference.

The paper's case study III (Sec. 8-9) runs the closed-form mapping along a
whole trajectory. This module generalises it. At every step ``t_k = k dt``:

1. The *nominal* (healthy) controller is resolved-rate control,

       xd_cmd = xd_ref(t) + K (x_ref(t) - x)
       qd_nom = pinv(J) xd_cmd + (I - pinv(J) J) qd_pref(t),

   where ``qd_pref`` is the joint reference velocity of a joint-space
   trajectory (so that the healthy arm follows ``jtraj`` exactly, as in the
   paper's Fig. 3) and zero for a Cartesian path. Whenever ``J`` has full row
   rank, ``J qd_nom = xd_cmd``. With ``nominal="joint"`` the nominal command
   is the joint reference velocity ``qd_ref(t)`` itself, fed forward without
   looking at the end effector (plus ``pinv(J) K (x_ref - x)`` with feedback):
   the literal reading of the paper (see ``docs/simulation.md``).
2. The healthy arm applies ``qd_nom`` computed at its own configuration.
3. The faulty arm computes ``qd_nom`` at *its* configuration (the healthy
   controller does not know about the fault); once a joint has locked, the
   fault controller (:mod:`ftqp.controllers`) turns it into the command.
4. Both arms integrate ``q <- q + qd dt`` (the command is held for one step);
   a locked joint keeps its angle exactly.

A controller that plans ahead (``Controller.preview_steps = N``) also gets the
task plan at ``t, t + dt, .., t + N dt`` (``StepState.preview``): the
trajectory's ``x_ref`` and ``xd_ref``, sampled once before the run, and
nothing else of the future.

The *jump* at a fault instant is the change in commanded end-effector
velocity that the new lock causes at that instant: ``J (qd_after - qd_before)``
with ``qd_before`` the command without the new lock, evaluated at the same
state (on a copy of the controller, so that it has no side effect). For
``compensate`` and a first fault it is exactly
``ftqp.closed_form(J, qd_nom, locked).jump`` (Eq. 57).
"""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from numbers import Real

import numpy as np

from .._validation import brief
from ..controllers import Controller, Preview, StepState, make_controller
from ..controllers.mapping import _pinv_solve as pinv_solve
from ..errors import InputError, MissingExtraError, ShapeError, UnknownNameError
from ..fault import Fault
from ..kinematics import DHArm
from .results import Recorder, SimulationResult
from .schedule import Lock, check_schedule, locks_by_step
from .trajectories import Trajectory

NOMINALS = ("resolved", "joint")


def check_dt(dt, duration: float) -> float:
    """Validate the step ``dt`` (s): a positive number no longer than the run."""
    if isinstance(dt, bool) or not isinstance(dt, Real) or not np.isfinite(dt) or dt <= 0:
        raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
    if dt > duration:
        raise InputError(f"dt = {dt:g} s is longer than the run ({duration:g} s)")
    return float(dt)


def check_feedback(feedback, dt: float) -> float:
    """Validate the task-space gain ``K`` (1/s): finite, non-negative, and ``K dt < 2`` (stable Euler loop)."""
    if isinstance(feedback, bool) or not isinstance(feedback, Real) or not np.isfinite(feedback) or feedback < 0:
        raise InputError(f"feedback gain must be a non-negative number (1/s), got {feedback!r}")
    if feedback * dt >= 2.0:
        raise InputError(f"feedback K = {feedback:g} 1/s with dt = {dt:g} s is unstable: need K dt < 2")
    return float(feedback)


@dataclass(frozen=True)
class _Run:
    """A run's validated settings and its reference, sampled at every step."""

    arm: DHArm
    trajectory: Trajectory
    q0: np.ndarray
    schedule: tuple[Lock, ...]
    dt: float
    feedback: float
    nominal: str
    t: np.ndarray
    x_ref: np.ndarray
    xd_ref: np.ndarray
    qd_pref: np.ndarray
    locks: dict[int, list[Lock]]

    @property
    def steps(self) -> int:
        return self.t.shape[0]


def _prepare(arm, trajectory, q0, faults, dt, feedback, nominal) -> _Run:
    """Validate the settings and sample the reference (raises before any step runs)."""
    if not isinstance(trajectory, Trajectory):
        raise InputError(f"trajectory must be an ftqp.simulation Trajectory, got {type(trajectory).__name__}")
    if not (hasattr(arm, "n") and hasattr(arm, "jacobian")):
        raise InputError(f"arm must be an arm (ftqp.models, a DHArm or a URDF arm), got {type(arm).__name__}")
    n, duration = arm.n, trajectory.duration
    dt = check_dt(dt, duration)
    if isinstance(faults, (str, bytes)) or not isinstance(faults, Iterable):
        raise InputError(f"faults must be a sequence of Lock(joint, time) items, got {brief(faults)}")
    schedule = check_schedule(faults, n, duration, dt)
    given = q0
    try:
        q0 = None if np.iscomplexobj(q0) else np.asarray(q0, dtype=float)
    except (TypeError, ValueError):
        q0 = None
    if q0 is None or q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise InputError(f"q0 must be {n} finite joint positions (rad), got {brief(given)}")
    feedback = check_feedback(feedback, dt)
    if nominal not in NOMINALS:
        raise UnknownNameError(f"unknown nominal controller {nominal!r}; use one of {NOMINALS}")
    has_joint_ref = trajectory.joint_reference(0.0) is not None
    if nominal == "joint" and not has_joint_ref:
        raise InputError('nominal="joint" needs a joint-space trajectory (JointQuintic)')
    steps = round(duration / dt) + 1
    t = np.arange(steps) * dt
    x_ref, xd_ref = trajectory.reference(t)
    # In the null space of J only (resolved) or as the whole command ("joint").
    qd_pref = trajectory.joint_reference(t)[1] if has_joint_ref else np.zeros((steps, n))
    return _Run(arm, trajectory, q0, schedule, dt, feedback, nominal, t, x_ref, xd_ref, qd_pref,
                locks_by_step(schedule, dt, steps))


def _controller(controller, arm: DHArm, solver: str | None) -> Controller:
    if isinstance(controller, str):
        return make_controller(controller, arm, solver)
    if not isinstance(controller, Controller):
        raise InputError(f"controller must be a name or an ftqp.controllers.Controller, got {controller!r}")
    return controller


def _plan(run: _Run, ctrl: Controller) -> Callable[[int], Preview | None]:
    """``preview(k)``: the task plan at steps ``k .. k + N`` (``N = ctrl.preview_steps``), or None for N = 0.

    The trajectory is sampled once, ``N`` steps beyond the run (it holds still after its end); each
    preview is a read-only view of those samples.
    """
    N = getattr(ctrl, "preview_steps", 0)
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
        raise InputError(f"controller {ctrl.name or type(ctrl).__name__!r}: preview_steps must be a number of "
                         f"steps >= 0, got {N!r}")
    if N == 0:
        return lambda k: None
    t = np.arange(run.steps + N) * run.dt
    x, xd = run.trajectory.reference(t)
    for a in (t, x, xd):
        a.flags.writeable = False
    return lambda k: Preview(t=t[k:k + N + 1], position=x[k:k + N + 1], velocity=xd[k:k + N + 1])


def _nominal(run: _Run, q: np.ndarray, k: int, same: bool):
    """Both arms' end-effector positions, Jacobians and nominal commands at step ``k`` (2 rows each).

    Until the first fault both arms are the same arm (``same``): it is computed once.
    """
    one = q[:1] if same else q
    T_ee, J = run.arm.pose_and_jacobian(one, rows="xyz")
    p = T_ee[:, :3, 3]
    pref = run.qd_pref[k]
    if run.nominal == "joint":
        if run.feedback:
            qd_nom = pref + pinv_solve(J, run.feedback * (run.x_ref[k] - p))
        else:
            qd_nom = np.tile(pref, (one.shape[0], 1))
    else:
        xd_cmd = run.xd_ref[k] + run.feedback * (run.x_ref[k] - p)
        qd_nom = pref + pinv_solve(J, xd_cmd - J @ pref)
    if same:
        p, J, qd_nom = (np.concatenate([a, a]) for a in (p, J, qd_nom))
    return p, J, qd_nom


def _command(ctrl: Controller, step: StepState) -> np.ndarray:
    """The controller's command, checked, as a fresh array with 0 on the locked joints."""
    qd = np.array(ctrl.command(step), dtype=float)
    if qd.shape != step.qd_nom.shape or not np.all(np.isfinite(qd)):
        raise ShapeError(f"controller {ctrl.name or type(ctrl).__name__!r} must return {step.qd_nom.shape[0]} "
                         f"finite joint velocities, got {qd!r} at t = {step.t:g} s")
    qd[list(step.fault.locked)] = 0.0
    return qd


def _counterfactual(ctrl: Controller, step: StepState) -> np.ndarray:
    """The command "before" a new lock: the nominal one before any fault, else the controller's on a copy."""
    if not step.fault.locked:
        return step.qd_nom.copy()
    return _command(copy.deepcopy(ctrl), step)


@contextmanager
def _progress(show: bool | None, steps: int, name: str, callback: Callable[[int, int], None] | None):
    """A function ``tick(k)`` to call after step ``k``: a tqdm bar on stderr and/or ``callback`` every 1,000 steps.

    ``show`` follows tqdm's ``disable`` convention: True draws the bar, False
    does not, None draws it only when stderr is a terminal (and tqdm is installed).
    """
    bar = None
    if show is not False:
        try:
            from tqdm import tqdm
        except ImportError:
            if show:
                raise MissingExtraError("the progress bar needs tqdm: pip install 'ftqp[sim]'") from None
        else:
            bar = tqdm(total=steps, file=sys.stderr, unit="step", desc=f"simulate {name}", leave=False,
                       disable=None if show is None else False)

    def tick(k: int) -> None:
        if (k + 1) % 1000 == 0:
            if bar is not None:
                bar.update(1000)
            if callback is not None:
                callback(k + 1, steps)

    try:
        yield tick
        if bar is not None:
            bar.update(steps - bar.n)
    finally:
        if bar is not None:
            bar.close()


def simulate(
    arm: DHArm,
    trajectory: Trajectory,
    q0,
    faults: Sequence[Lock] = (),
    *,
    controller: str | Controller = "compensate",
    dt: float = 1e-3,
    feedback: float = 0.0,
    nominal: str = "resolved",
    solver: str | None = None,
    progress: bool | None = None,
    progress_callback: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run the healthy and the faulty arm along ``trajectory``.

    Parameters
    ----------
    arm : ftqp.DHArm
    trajectory : Trajectory
        Reference; its duration is the run's length.
    q0 : array_like, shape (n,)
        Initial configuration of both arms (rad). Its end-effector position
        should be ``trajectory.start`` (see :func:`ftqp.simulation.ik_position`).
    faults : sequence of Lock
        The fault schedule (0-based joints, seconds).
    controller : {"compensate", "mpc", "qp", "restart"} or ftqp.controllers.Controller
        The faulty arm's controller once a joint has locked; it is
        :meth:`~ftqp.controllers.Controller.reset` before the run. A controller with
        ``preview_steps = N > 0`` (the mpc controller: its horizon) gets the task plan at
        ``t .. t + N dt`` in ``StepState.preview`` (:class:`ftqp.controllers.Preview`).
    dt : float
        Step (s).
    feedback : float
        Task-space gain ``K`` (1/s) of ``xd_ref + K (x_ref - x)``; 0 for
        pure feedforward.
    nominal : {"resolved", "joint"}
        The healthy controller: resolved-rate (default) or, for joint-space
        trajectories only, the joint reference velocity fed forward.
    solver : str, optional
        Backend of the qp controller, or CasADi conic plugin of the mpc controller.
    progress : bool, optional
        Show a tqdm bar on stderr: True always, False never; None (the default)
        for runs of more than 5,000 steps when stderr is a terminal (tqdm's
        ``disable=None`` convention).
    progress_callback : callable, optional
        Called as ``f(done, total)`` every 1,000 steps.

    Returns
    -------
    SimulationResult
    """
    run = _prepare(arm, trajectory, q0, faults, dt, feedback, nominal)
    ctrl = _controller(controller, arm, solver)
    ctrl.reset()
    preview = _plan(run, ctrl)
    n, dt = arm.n, run.dt
    log = Recorder(run.steps, n)
    q = np.stack([run.q0, run.q0])  # [0] healthy, [1] faulty
    qd_prev = np.zeros(n)
    locked: tuple[int, ...] = ()
    show = (None if run.steps > 5000 else False) if progress is None else progress
    with _progress(show, run.steps, ctrl.name, progress_callback) as tick:
        for k in range(run.steps):
            p, J, qd_nom = _nominal(run, q, k, same=not locked)
            new = run.locks.get(k)
            plan = preview(k) if locked or new is not None else None  # the controller runs from the first fault
            step = StepState(J=J[1], qd_nom=qd_nom[1], fault=Fault(n, locked), q=q[1], qd_prev=qd_prev,
                             dt=dt, t=float(run.t[k]), arm=arm, preview=plan)
            if new is not None:
                before = _counterfactual(ctrl, step)
                locked = tuple(sorted(locked + tuple(lock.joint for lock in new)))
                step = replace(step, fault=Fault(n, locked))
            qd_f = qd_nom[1]
            if locked:
                tic = time.perf_counter()
                qd_f = _command(ctrl, step)
                log.controller_time[k] = time.perf_counter() - tic
            if new is not None:
                log.faults(new, k, q[1], J[1], locked, before, qd_f)
            log.step(k, q, p, J, qd_nom[0], qd_f, locked)
            qd_prev = qd_f
            q = q + log.qd[k] * dt
            tick(k)
    return log.result(
        q_final=q, arm=arm, trajectory=trajectory, controller=ctrl.name, dt=dt, feedback=run.feedback,
        nominal=nominal, faults=run.schedule, t=run.t, x_ref=run.x_ref, xd_ref=run.xd_ref, extra=ctrl.extra(),
    )


__all__ = ["NOMINALS", "check_dt", "check_feedback", "simulate"]

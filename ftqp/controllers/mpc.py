"""A receding-horizon fault controller: a QP over N steps on a CasADi conic plugin (docs/simulation.md).

At every step it plans the healthy joints' velocities ``v_0 .. v_{N-1}`` over
the next ``N`` control periods (states: positions and velocities; controls:
the velocity increments ``v_k - v_{k-1} = qdd_k dt``), applies ``v_0`` and
plans again at the next step. The plan is laid out dense (condensed, any
plugin) or staged (OCP structure, for hpipm), :mod:`.mpc_layouts`. The
formulation, its weights and its limits are in ``docs/simulation.md``
(section "The mpc controller").
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..backends import registry
from ..errors import InfeasibleBoundsError, InputError, SolverError
from .base import Controller, StepState
from .mpc_layouts import LAYOUTS, Horizon, reachable
from .mpc_plugins import TOLERANCES, available_plugins, check_options, check_plugin, pick_layout, plugin_options
from .qp import QPController

FEASIBILITY_TOL = 1e-7
"""Largest excess over a bound (rad/s or rad) accepted in a plan; a worse answer counts as a solver failure."""

BRAKE_CHORDS = 6
"""Terminal braking rows per joint: chords of the braking travel up to the plan's fastest final speed (Eq. M5)."""

TARGETS = ("preview", "held", "ramp")
"""The target over the horizon (Eq. M2): the task plan's (``"preview"``: stage k targets the planned end-effector
velocity at ``t + k dt`` plus the feedback on the plan's position error, from :attr:`StepState.preview`; this
step's held when the step carries no preview), this step's held (``"held"``), or extrapolated along its change
over the last step (``"ramp"``: stage k targets ``x_t + k (x_t - x_{t-1})``, from past commands only);
docs/simulation.md."""

JACOBIANS = ("frozen", "plan")
"""Where the horizon's Jacobians are evaluated: at the current configuration for every stage (``"frozen"``), or
stage k at the configuration the previous plan, shifted by one step, reaches at k (``"plan"``, docs/simulation.md)."""


@dataclass(frozen=True)
class MPCWeights:
    """Weights of the mpc objective (docs/simulation.md, Eq. M2).

    Attributes
    ----------
    velocity : float
        On the end-effector velocity error ``|J_H v_k - xd_k|^2`` at every step of the horizon ((m/s)^-2).
    feedback : float
        Task-space position feedback gain ``K`` (1/s). Without a preview the target velocity is
        ``xd_k = J qd_nom + K e`` with ``e`` the end-effector lag the controller has accumulated
        since the fault, ``e = sum dt J (qd_nom - qd)``; with one (``target="preview"``) it is
        ``xd_k = xd_plan(t + k dt) + K (1 - K dt)^k (x_plan(t) - x)``, the plan's velocity plus the
        feedback on the measured position error against the plan, decaying along the horizon as the
        error would if the plan were followed (Eq. M2p).
    regularisation : float
        On ``|v_k - qd_nom_H|^2``, the change from the nominal command ((rad/s)^-2); small, so that
        with N = 1 and no limit active the plan is the paper's minimum-change compensation (Eq. 56).
    norm_floor : float or None
        None: the squares of the errors are summed (Eq. M2). A speed ``f`` (m/s): stage k's velocity term is
        weighted by ``1 / max(r_k, f)`` (scaled to mean 1), ``r_k`` the error of the previous plan (shifted) at
        k, so that the objective approximates the sum of the errors' norms, the benchmark's integrated
        velocity error (one reweighting per step, docs/simulation.md).

    Raises
    ------
    ftqp.errors.InputError
        A weight that is negative or not finite, or a ``norm_floor`` that is not a positive number.
    """

    velocity: float = 1.0
    feedback: float = 20.0
    regularisation: float = 1e-9
    norm_floor: float | None = None

    def __post_init__(self) -> None:
        numbers = (int, float, np.floating, np.integer)
        for name in ("velocity", "feedback", "regularisation"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers) or not (np.isfinite(value) and value >= 0):
                raise InputError(f"MPCWeights.{name} must be a finite number >= 0, got {value!r}")
        f = self.norm_floor
        if f is not None and (isinstance(f, bool) or not isinstance(f, numbers) or not (np.isfinite(f) and f > 0)):
            raise InputError(f"MPCWeights.norm_floor must be None or a positive speed (m/s), got {f!r}")


@dataclass
class MPCController(Controller):
    """Receding-horizon control of the healthy joints over ``horizon`` steps (docs/simulation.md, Eq. M1-M5).

    Parameters
    ----------
    horizon : int
        N, the number of control periods planned (>= 1).
    plugin : str
        CasADi conic plugin (:func:`available_plugins`; default qpoases).
    layout : {"dense", "staged"} or None
        The QP's layout (:mod:`ftqp.controllers.mpc_layouts`); None: staged for hpipm and OSQP, dense otherwise.
    jacobian : {"frozen", "plan"}
        The horizon's Jacobians (:data:`JACOBIANS`).
    target : {"preview", "held", "ramp"}
        The target velocity over the horizon (:data:`TARGETS`): by default the task plan of
        :attr:`StepState.preview` (the simulation loop hands ``horizon`` steps of it), held without one.
    weights : MPCWeights
        Objective weights.
    options : dict or None
        CasADi options merged over ftqp's settings for the plugin (:func:`.mpc_plugins.plugin_options`), e.g.
        ``{"hpipm": {"iter_max": 30}}``.
    fallback_solver : str
        Backend of the greedy :class:`QPController` that commands a step on which the plan fails.
    verbose : bool
        Let the plugin print.

    Raises
    ------
    ftqp.errors.InputError
        A horizon that is not a positive integer, an unknown layout or Jacobian mode, the dense layout on hpipm,
        or ``options`` the plugin rejects (the message names the option; CasADi's suggestions for an unknown one).
    ftqp.errors.UnknownNameError
        A plugin that is not available here (the message lists those that are).
    ftqp.errors.InfeasibleBoundsError
        From :meth:`command`, at the first step after a fault: a healthy joint already outside its position
        limits (no plan can keep them).

    Attributes
    ----------
    solves : int
        Steps commanded by the plan.
    previewed : int
        Steps whose plan targeted the task plan of :attr:`StepState.preview` (Eq. M2p).
    relaxed : int
        Steps whose plan had to leave out the terminal braking rows (M5), without which it was feasible (step 0
        keeps ``ftqp.Limits``' braking either way).
    fallbacks : int
        Steps on which the plan failed (solver failure, or an answer outside the bounds by more than
        :data:`FEASIBILITY_TOL`) and the greedy qp controller commanded instead; ``last_failure`` says why.
    solve_times : list of float
        Wall time of each conic solve (s), CasADi's interface included.
    solve_cpu_times : list of float
        Processor time of each conic solve (s): on a loaded machine, the part of the wall time spent solving.
    """

    horizon: int = 10
    plugin: str = "qpoases"
    layout: str | None = None
    jacobian: str = "frozen"
    target: str = "preview"
    weights: MPCWeights = field(default_factory=MPCWeights)
    options: dict | None = None
    fallback_solver: str = "daqp"
    verbose: bool = False
    solves: int = 0
    previewed: int = 0
    relaxed: int = 0
    fallbacks: int = 0
    last_failure: str = ""
    solve_times: list[float] = field(default_factory=list)
    solve_cpu_times: list[float] = field(default_factory=list)
    name = "mpc"

    def __post_init__(self) -> None:
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
            raise InputError(f"horizon must be a positive number of steps, got {h!r}")
        self.horizon = int(h)
        check_plugin(self.plugin)
        self.layout = pick_layout(self.plugin, self.layout)
        if not isinstance(self.weights, MPCWeights):
            raise InputError(f"weights must be an MPCWeights, got {type(self.weights).__name__}")
        if self.jacobian not in JACOBIANS:
            raise InputError(f"unknown mpc jacobian mode {self.jacobian!r}; use one of {JACOBIANS}")
        if self.target not in TARGETS:
            raise InputError(f"unknown mpc target mode {self.target!r}; use one of {TARGETS}")
        if self.options is not None and not isinstance(self.options, dict):
            raise InputError(f"options must be a dict of CasADi options or None, got {self.options!r}")
        check_options(self.plugin, self.layout, self.verbose, self.options)
        self.fallback_solver = registry.check(self.fallback_solver)
        self._solvers: dict[tuple, object] = {}
        self._layouts: dict[tuple, object] = {}
        self._greedy = QPController(solver=self.fallback_solver)
        self.reset()

    @property
    def preview_steps(self) -> int:
        """Steps of the task plan the loop hands in :attr:`StepState.preview`: the horizon for
        ``target="preview"``, else none."""
        return self.horizon if self.target == "preview" else 0

    def __deepcopy__(self, memo):
        # The built CasADi solvers and layouts are shared, not copied: a copy only evaluates a command.
        clone = copy.copy(self)
        for key, value in self.__dict__.items():
            if key not in ("_solvers", "_layouts"):
                setattr(clone, key, copy.deepcopy(value, memo))
        return clone

    def reset(self) -> None:
        self.solves, self.previewed, self.relaxed, self.fallbacks, self.last_failure = 0, 0, 0, 0, ""
        self.solve_times, self.solve_cpu_times = [], []
        self._greedy.reset()
        self._plan: np.ndarray | None = None
        self._plan_joints: tuple[int, ...] = ()
        self._lag = None
        self._last_target: np.ndarray | None = None
        self._checked = False

    def extra(self) -> dict:
        times = np.asarray(self.solve_times) * 1e3
        return {"mpc_horizon": self.horizon, "mpc_plugin": self.plugin, "mpc_layout": self.layout,
                "mpc_jacobian": self.jacobian, "mpc_target": self.target, "mpc_solves": self.solves,
                "mpc_previewed": self.previewed,
                "mpc_relaxed": self.relaxed,
                "mpc_fallbacks": self.fallbacks, "mpc_last_failure": self.last_failure,
                "mpc_solve_ms_median": float(np.median(times)) if times.size else None,
                "mpc_solve_ms_p95": float(np.percentile(times, 95)) if times.size else None,
                "mpc_solve_ms_max": float(times.max()) if times.size else None,
                "mpc_solve_cpu_ms_median": float(np.median(self.solve_cpu_times)) * 1e3 if times.size else None}

    def command(self, step: StepState) -> np.ndarray:
        healthy = tuple(step.fault.healthy)
        if not self._checked:
            self._check_start(step, healthy)
            self._checked = True
        if self._lag is None:
            self._lag = np.zeros(step.J.shape[0])
        idx = list(healthy)
        guess = self._guess(step, healthy)
        hz = self._horizon(step, idx, guess)
        timed = len(self.solve_times)
        try:
            try:
                v = self._solve(hz, guess)
            except SolverError:
                if not hz.has_stop.any():
                    raise
                # The braking rows (M5) are sufficient, not necessary: near the edge of what ftqp.Limits lets
                # step 0 do they can leave no plan. Without them the plan still keeps (M3)-(M4).
                v = self._solve(replace(hz, has_stop=np.zeros_like(hz.has_stop)), guess)
                self.relaxed += 1
        except SolverError as exc:
            self.fallbacks += 1
            self.last_failure = str(exc)
            self._plan = None
            qd = self._greedy.command(step)
        else:
            self.solves += 1
            self._plan, self._plan_joints = v, healthy
            qd = np.zeros_like(step.qd_nom)
            # Solvers meet bounds to their tolerance: the move applied is put exactly inside step 0's limits.
            qd[idx] = np.clip(v[0], hz.lbv[0], hz.ubv[0])
        if len(self.solve_times) > timed + 1:  # one entry per step: a retry's time adds to the first try's
            self.solve_times[timed:] = [sum(self.solve_times[timed:])]
            self.solve_cpu_times[timed:] = [sum(self.solve_cpu_times[timed:])]
        qd[list(step.fault.locked)] = 0.0
        self._lag = self._lag + step.dt * (step.J @ (step.qd_nom - qd))
        return qd

    def _guess(self, step: StepState, healthy: tuple[int, ...]) -> np.ndarray | None:
        """The previous plan shifted by one step (its last velocity held), or None after a fault or a failure."""
        if self._plan is None or self._plan_joints != healthy or self._plan.shape[0] != self.horizon:
            return None
        return np.vstack([self._plan[1:], self._plan[-1:]])

    @staticmethod
    def _check_start(step: StepState, healthy: tuple[int, ...]) -> None:
        """A healthy joint past a position limit at the first faulty step: no plan can keep the limits."""
        arm = step.arm
        if arm is None or (arm.q_min is None and arm.q_max is None):
            return
        idx = list(healthy)
        q = step.q[idx]
        lo = np.full(len(idx), -np.inf) if arm.q_min is None else np.asarray(arm.q_min, dtype=float)[idx]
        hi = np.full(len(idx), np.inf) if arm.q_max is None else np.asarray(arm.q_max, dtype=float)[idx]
        bad = (q < lo - FEASIBILITY_TOL) | (q > hi + FEASIBILITY_TOL)
        if bad.any():
            joints = [idx[i] for i in np.flatnonzero(bad)]
            raise InfeasibleBoundsError(
                f"mpc: limits infeasible at the start (t = {step.t:g} s): joints {[j + 1 for j in joints]} "
                f"(1-based) are outside their position limits", joints, lo[bad], hi[bad])

    def _jacobians(self, step: StepState, idx: list[int], guess: np.ndarray | None) -> np.ndarray:
        """The healthy columns of the Jacobian at each stage, shape (N, m, n_H)."""
        J_H = step.J[:, idx]
        if self.jacobian == "frozen" or guess is None or step.arm is None:
            return np.broadcast_to(J_H, (self.horizon, *J_H.shape))
        # Stage k at q_k = q + dt sum_{j<k} v_j along the shifted previous plan; stage 0 is the current one.
        Q = np.repeat(step.q[None], self.horizon, axis=0)
        Q[1:, idx] += step.dt * np.cumsum(guess[:-1], axis=0)
        _, J = step.arm.pose_and_jacobian(Q[1:], rows="xyz")
        rows = step.J.shape[0]
        return np.concatenate([J_H[None], J[:, :rows][:, :, idx]])

    def _targets(self, step: StepState) -> np.ndarray:
        """The target end-effector velocity (Eq. M2): ``x_t = J qd_nom + K e``, held (shape (m,)) or, with
        ``target="ramp"``, ``x_t + k (x_t - x_{t-1})`` at stage k (shape (N, m)); with ``target="preview"`` and
        a preview, the plan's (Eq. M2p, shape (N, m)).

        A subclass may return any one target per stage."""
        if self.target == "preview" and step.preview is not None:
            self._last_target = None
            self.previewed += 1
            return self._plan_targets(step)
        x = step.J @ step.qd_nom + self.weights.feedback * self._lag
        last, self._last_target = self._last_target, x
        if self.target == "held" or last is None or last.shape != x.shape:
            return x
        return x[None] + np.arange(self.horizon)[:, None] * (x - last)[None]

    def _plan_targets(self, step: StepState) -> np.ndarray:
        """Eq. M2p: stage k targets ``xd_plan(t + k dt) + K (1 - K dt)^k (x_plan(t) - x)`` (m/s, shape (N, m)).

        ``x`` is the end effector's measured position (the arm's forward kinematics at ``q``; without an arm,
        the plan minus the lag ``e``). A preview shorter than the horizon is held at its last row.
        """
        plan, N, K = step.preview, self.horizon, self.weights.feedback
        rows = np.minimum(np.arange(N), plan.steps)
        m = step.J.shape[0]
        velocity = plan.velocity[rows, :m]
        if K == 0.0:
            return velocity
        if step.arm is None:
            error = self._lag
        else:
            error = plan.position[0, :m] - np.asarray(step.arm.position(step.q), dtype=float)[:m]
        decay = max(1.0 - K * step.dt, 0.0) ** np.arange(N)
        return velocity + K * decay[:, None] * error[None]

    def _stage_weights(self, Js: np.ndarray, target: np.ndarray, guess: np.ndarray | None) -> np.ndarray:
        """Per-stage factors on the velocity term (Eq. M2), shape (N,): ones, or with ``weights.norm_floor``
        ``1 / max(|J_k g_k - target_k|, floor)`` along the shifted previous plan ``g``, scaled to mean 1."""
        floor = self.weights.norm_floor
        if floor is None or guess is None:
            return np.ones(Js.shape[0])
        r = np.linalg.norm(np.einsum("kmi,ki->km", Js, guess) - target, axis=1)
        s = 1.0 / np.maximum(r, floor)
        return s / s.mean()

    def _horizon(self, step: StepState, idx: list[int], guess: np.ndarray | None) -> Horizon:
        """The plan's data at this step (Eq. M2-M5)."""
        N, dt, w = self.horizon, step.dt, self.weights
        nh = len(idx)
        qd_nom_H = step.qd_nom[idx]
        target = np.broadcast_to(self._targets(step), (N, step.J.shape[0]))
        Js = self._jacobians(step, idx, guess)
        # Eq. M2: stage k costs w_v |J_k v_k - target|^2 + w_r |v_k - qd_nom_H|^2, times 2 for 1/2 v'Hv + g'v.
        stage = w.velocity * self._stage_weights(Js, target, guess)[:, None]
        JtJ = np.einsum("kmi,kmj->kij", Js, Js)
        blocks = 2.0 * (stage[:, :, None] * 0.5 * (JtJ + JtJ.transpose(0, 2, 1)) + w.regularisation * np.eye(nh))
        grads = -2.0 * (stage * np.einsum("kmi,km->ki", Js, target) + w.regularisation * qd_nom_H)
        arm = step.arm
        inf = np.full(nh, np.inf)

        def stored(name, default):
            value = None if arm is None else getattr(arm, name, None)
            return default.copy() if value is None else np.broadcast_to(np.asarray(value, dtype=float), (arm.n,))[idx]

        qd_max, qdd_max = stored("qd_max", inf), stored("qdd_max", inf)
        q_min, q_max = stored("q_min", -inf), stored("q_max", inf)
        lbv, ubv = np.tile(-qd_max, (N, 1)), np.tile(qd_max, (N, 1))  # Eq. M4, velocity
        if step.limits is not None:  # Eq. M3, step 0: velocity, acceleration, position and braking (ftqp.Limits)
            lb, ub = step.limits.bounds(step.qd_nom, idx)
            lbv[0] = np.maximum(lbv[0], qd_nom_H + lb)
            ubv[0] = np.minimum(ubv[0], qd_nom_H + ub)
        # Eq. M5: braking from v by qdd_max dt per step travels at most T(v) = v^2/(2 a) + |v| dt/2 + a dt^2/8
        # (a = qdd_max, limits.braking_speed). T is convex: its chords between the speeds 0, V/m, .., V lie above
        # it, and q_N + s_i v <= q_max - b_i for every chord i keeps q_N + T(v) <= q_max while |v| <= V. V is
        # the fastest the plan can go at its last step: step 0's bound plus N - 1 acceleration steps, <= qd_max.
        reach = qdd_max * dt
        gain = (N - 1) * reach if N > 1 else np.zeros(nh)  # no inf * 0 without acceleration limits
        fastest = np.minimum(np.maximum(np.abs(lbv[0]), np.abs(ubv[0])) + gain, qd_max)
        has_stop = np.isfinite(fastest) & np.isfinite(qdd_max)
        a = np.where(has_stop, qdd_max, 1.0)
        nodes = np.linspace(0.0, 1.0, BRAKE_CHORDS + 1)[:, None] * np.where(has_stop, fastest, 0.0)
        lo_v, hi_v = nodes[:-1], nodes[1:]
        brake = (lo_v + hi_v) / (2 * a) + dt / 2  # s_i; kept finite where a joint has no stop (its rows are free)
        margin = a * dt**2 / 8 - lo_v * hi_v / (2 * a)  # b_i = T(v_i) - s_i v_i
        q = step.q[idx]
        lo, hi = q_min - q, q_max - q
        return Horizon(blocks, grads, lbv, ubv, reach, lo, hi, margin, brake, has_stop,
                       step.qd_prev[idx].astype(float), dt,
                       reachable(lbv[0], ubv[0], reach, qd_max, a, has_stop, lo, hi, N, dt))

    def _built(self, hz: Horizon):
        """The layout and conic solver for this shape, period and set of tracked joints, built on first use."""
        tracked = hz.tracked_joints if self.layout == "staged" else ()
        key = (hz.N, hz.nh, hz.dt, tracked)
        layout = self._layouts.get(key)
        if layout is None:
            make = LAYOUTS[self.layout]
            layout = self._layouts[key] = (make(hz.N, hz.nh, hz.dt, BRAKE_CHORDS, tracked) if self.layout == "staged"
                                           else make(hz.N, hz.nh, hz.dt, BRAKE_CHORDS))
        shape = (hz.N, hz.nh, tracked)
        solver = self._solvers.get(shape)
        if solver is None:
            import casadi as ca

            from ..backends.base import silenced

            structure = getattr(layout, "options", None)
            try:
                with silenced(not self.verbose):
                    solver = ca.conic("ftqp_mpc", self.plugin, {"h": layout.sp_h, "a": layout.sp_a},
                                      plugin_options(self.plugin, self.verbose, structure, self.options))
            except RuntimeError as exc:
                raise InputError(f"casadi:{self.plugin} rejects the mpc controller's options: "
                                 f"{str(exc).strip().splitlines()[-1]}") from None
            self._solvers[shape] = solver
        return layout, solver

    def _solve(self, hz: Horizon, guess: np.ndarray | None) -> np.ndarray:
        """The plan's velocities, shape (N, n_H), warm-started from ``guess`` (else the previous command held).

        Raises SolverError when the plugin fails or its answer is outside the bounds.
        """
        from ..backends.base import silenced

        layout, solver = self._built(hz)
        start = np.tile(hz.v_prev, (hz.N, 1)) if guess is None else guess
        data = layout.data(hz, start)
        tic, cpu = time.perf_counter(), time.process_time()
        try:
            with silenced(not self.verbose):
                out = solver(h=data.H, g=data.g, a=data.A, lba=data.lba, uba=data.uba, lbx=data.lbx,
                             ubx=data.ubx, x0=data.x0)
        except RuntimeError as exc:
            raise SolverError(f"casadi:{self.plugin} failed on the mpc plan: {str(exc).splitlines()[0]}",
                              solver=self.plugin) from None
        self.solve_times.append(time.perf_counter() - tic)
        self.solve_cpu_times.append(time.process_time() - cpu)
        stats = solver.stats()
        x = np.asarray(out["x"], dtype=float).ravel()
        if not stats.get("success", False):
            raise SolverError(f"casadi:{self.plugin} reports {stats.get('return_status', 'failure')!r} on the mpc "
                              "plan", solver=self.plugin, status=str(stats.get("return_status", "")))
        excess = data.excess(x) if np.all(np.isfinite(x)) else np.inf
        if excess > TOLERANCES.get(self.plugin, FEASIBILITY_TOL):
            raise SolverError(f"casadi:{self.plugin} returned a plan outside its bounds by {excess:.3g}",
                              solver=self.plugin, status="infeasible answer")
        return layout.velocities(x)


__all__ = ["BRAKE_CHORDS", "FEASIBILITY_TOL", "JACOBIANS", "TARGETS", "MPCController", "MPCWeights",
           "available_plugins"]

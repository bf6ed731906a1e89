"""Fault controllers: what the faulty arm commands once some joint has locked.

- :class:`CompensateController` (``"compensate"``): the paper's mapping, Eq. 56, every step;
- :class:`RestartController` (``"restart"``): the re-resolution of Eq. 68;
- :class:`QPController` (``"qp"``): the limit-aware QP, :func:`ftqp.solve`;
- :class:`MPCController` (``"mpc"``): receding-horizon planning of the recovery on a CasADi conic plugin.

Each implements the :class:`Controller` interface (:mod:`ftqp.controllers.base`),
which a user implements to prototype a controller of their own and run it
through :func:`ftqp.simulation.simulate` (see ``docs/simulation.md``).
"""

from __future__ import annotations

from .._validation import check_arm
from ..backends.registry import check as check_solver
from ..errors import UnknownNameError
from .base import Controller, Preview, StepState
from .mapping import CompensateController, RestartController, map_fault, pinv_solve
from .mpc import MPCController, MPCWeights
from .qp import QPController

CONTROLLERS = ("compensate", "mpc", "qp", "restart")
"""Names of the built-in controllers (:func:`make_controller`)."""


def make_controller(name: str, arm, solver: str | None = None, horizon: int | None = None) -> Controller:
    """A built-in fault controller by name (one of :data:`CONTROLLERS`) for ``arm``.

    ``solver`` is the backend of ``"qp"`` or the CasADi conic plugin of ``"mpc"``
    (``"qpoases"`` or ``"casadi:qpoases"``); ``horizon`` the steps of ``"mpc"`` (default 10).

    Raises
    ------
    ftqp.errors.UnknownNameError
        Unknown controller, or (for ``"qp"``) a solver that does not run here
        (:func:`ftqp.backends.registry.check`).
    """
    check_arm(arm)
    if solver is not None and not isinstance(solver, str):
        raise UnknownNameError(f"solver must be a name (a string), got {solver!r}")
    if name == "compensate":
        return CompensateController()
    if name == "restart":
        return RestartController()
    if name == "qp":
        if solver is not None:
            check_solver(solver)
        return QPController(solver=solver or "daqp")
    if name == "mpc":
        plugin = "qpoases" if solver is None else solver.removeprefix("casadi:")
        return MPCController(horizon=10 if horizon is None else horizon, plugin=plugin)
    raise UnknownNameError(f"unknown controller {name!r}; use one of {CONTROLLERS}")


__all__ = [
    "CONTROLLERS",
    "CompensateController",
    "Controller",
    "MPCController",
    "MPCWeights",
    "Preview",
    "QPController",
    "RestartController",
    "StepState",
    "make_controller",
    "map_fault",
    "pinv_solve",
]

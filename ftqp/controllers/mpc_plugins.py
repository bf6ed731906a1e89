"""The CasADi conic plugins of the mpc controller: which load, which layout each takes, their options."""

from __future__ import annotations

import copy

from ..errors import InputError, UnknownNameError

STRUCTURED = ("hpipm",)
"""Plugins that need the staged (OCP) layout: they factorise stage by stage (Riccati recursion)."""

SPARSE = ("osqp",)
"""Dense-or-sparse plugins that take the staged layout by default (its matrices are sparse, the dense ones are not)."""

HPIPM_OPTIONS = {"mode": "speed_abs", "res_m_max": 1e-9, "mu0": 1.0, "warm_start": 0, "iter_max": 100}
"""HPIPM's settings (``casadi.conic(..., {"hpipm": ...})``), chosen on recorded plans (docs/simulation.md, "Speed").

"speed_abs" skips iterative refinement and stops on the duality measure alone; held to ``1e-9`` there (its
default is ``1e-8``) its plans' objective is within ``1e-6`` of the "balance" mode's (lower on most) for a third
less processor time at N = 150; at ``1e-10`` some plans without the braking rows (M5) stall at the iteration
cap. ``mu0 = 1`` (the objective's scale, (m/s)^2) saves an iteration. A primal warm start
(``warm_start = 1``) saves none: an interior-point method restarts from the central path."""

TOLERANCES = {"osqp": 1e-5}
"""Largest excess over a bound (rad/s or rad) accepted in a plan from a plugin that meets bounds only to
its stopping tolerance (OSQP's ``eps_abs``); the others are held to ``mpc.FEASIBILITY_TOL``. The move applied
is clipped into step 0's bounds either way."""


def available_plugins() -> list[str]:
    """The CasADi conic plugins the mpc controller can use here: ftqp's CasADi plugins and hpipm, those that load."""
    from ..backends.casadi_backend import PLUGINS, _has_conic

    return [p for p in (*PLUGINS, *STRUCTURED) if _has_conic(p)]


def check_plugin(plugin: str) -> None:
    """Raise :class:`ftqp.errors.UnknownNameError` (listing the available plugins) for one that is not here."""
    plugins = available_plugins()
    if plugin not in plugins:
        raise UnknownNameError(f"unknown or unavailable CasADi conic plugin {plugin!r} for the mpc "
                               f"controller; available here: {', '.join(plugins) or 'none'}")


def pick_layout(plugin: str, layout: str | None) -> str:
    """The layout for ``plugin``: ``layout`` if given (checked), else staged for hpipm and OSQP, dense otherwise."""
    if layout is None:
        return "staged" if plugin in STRUCTURED or plugin in SPARSE else "dense"
    if layout not in ("dense", "staged"):
        raise InputError(f"unknown mpc layout {layout!r}; use 'dense' or 'staged'")
    if layout == "dense" and plugin in STRUCTURED:
        raise InputError(f"casadi:{plugin} needs the staged (OCP) layout, not the dense one")
    return layout


def plugin_options(plugin: str, verbose: bool, structure: dict | None = None, extra: dict | None = None) -> dict:
    """Options of ``casadi.conic`` for ``plugin``.

    ``structure`` is the staged layout's N/nx/nu/ng (None: dense); ``extra`` is merged over ftqp's settings
    (nested dictionaries key by key), e.g. ``{"hpipm": {"iter_max": 30}}``.
    """
    from ..backends import casadi_backend as cb

    options = {**cb._COMMON_OPTIONS, **copy.deepcopy(cb.PLUGIN_SETTINGS.get(plugin, {}))}
    if plugin == "qpoases":
        # The regularisation makes the dense layout's H positive definite; the staged one has no cost on p, u.
        options["hessian_type"] = "posdef" if structure is None else "semidef"
        # From its default start (every bound at its lower end) qpOASES stops on a wrong working set when
        # H is as ill-conditioned as the small regularisation makes it (off by a whole qdd_max dt at N = 1).
        options["initialStatusBounds"] = "inactive"
    if plugin == "osqp":
        options["osqp"]["polish"] = False  # CasADi's OSQP interface prints a polishing notice from C otherwise
    if plugin == "hpipm":
        options.update(structure)
        options["hpipm"] = dict(HPIPM_OPTIONS)
        options["inf"] = 1e8
    if verbose:
        for key, value in cb._VERBOSE_OPTIONS.get(plugin, {}).items():
            options[key] = {**options.get(key, {}), **value} if isinstance(value, dict) else value
        options["verbose"] = True
    return _merge(options, extra or {})


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


__all__ = ["HPIPM_OPTIONS", "SPARSE", "STRUCTURED", "TOLERANCES", "available_plugins", "check_plugin", "pick_layout",
           "plugin_options"]

"""The CasADi conic plugins of the mpc controller: which load, which layout each takes, their options."""

from __future__ import annotations

import copy
import re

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


STRUCTURE_OPTIONS = ("N", "nx", "nu", "ng")
"""hpipm's options that describe the staged layout's shape: ftqp sets them, a caller's value would contradict it."""


def check_options(plugin: str, layout: str, verbose: bool, options: dict | None) -> None:
    """Raise :class:`ftqp.errors.InputError` naming the first of ``options`` that ``casadi:plugin`` rejects.

    The options are tried on a one-joint, one-step probe of ``layout`` (the shape does not matter to them);
    when the plugin rejects them, each option is tried alone to name the culprit.
    """
    if not options:
        return
    taken = sorted(set(options) & set(STRUCTURE_OPTIONS)) if plugin in STRUCTURED else []
    if taken:
        raise InputError(f"mpc options may not set {', '.join(taken)}: casadi:{plugin}'s staged layout shape, "
                         f"which ftqp sets")
    reason = _rejection(plugin, layout, verbose, options)
    if reason is None:
        return
    for path, value in _leaves(options):
        alone = _rejection(plugin, layout, verbose, _nested(path, value))
        if alone is not None:
            raise InputError(f"casadi:{plugin} rejects the mpc option {'.'.join(path)}={value!r}: {alone}")
    raise InputError(f"casadi:{plugin} rejects the mpc controller's options: {reason}")


def _rejection(plugin: str, layout: str, verbose: bool, options: dict) -> str | None:
    """Why ``casadi.conic`` rejects ``options`` on a probe of ``layout``, in one line; None if it accepts them."""
    import casadi as ca

    from ..backends.base import silenced
    from .mpc_layouts import LAYOUTS

    probe = LAYOUTS[layout](1, 1, 1e-3, 1)
    try:
        with silenced(not verbose):
            ca.conic("ftqp_mpc_probe", plugin, {"h": probe.sp_h, "a": probe.sp_a},
                     plugin_options(plugin, verbose, getattr(probe, "options", None), options))
    except RuntimeError as exc:
        return _one_line(str(exc))
    return None


def _one_line(message: str) -> str:
    """CasADi's error message without its source locations and assertion text; its suggestions kept."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    suggestions = [m.group(1) for line in lines if (m := re.match(r'> "([^"]+)"', line))]
    unknown = next((m.group(1) for line in lines if (m := re.search(r"Unknown option: (\S+)", line))), None)
    if unknown is not None:
        hint = f"; did you mean one of {', '.join(suggestions)}?" if suggestions else ""
        return f"unknown option {unknown!r}{hint}"
    text = [line for line in lines if not line.startswith(("Assertion", "Use print_options"))]
    return re.sub(r"^\S*\.cpp:\d+:\s*", "", (text or lines or ["rejected"])[-1])


def _leaves(options: dict, path: tuple[str, ...] = ()):
    for key, value in options.items():
        if isinstance(value, dict) and value:
            yield from _leaves(value, (*path, str(key)))
        else:
            yield (*path, str(key)), value


def _nested(path: tuple[str, ...], value):
    for key in reversed(path):
        value = {key: value}
    return value


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


__all__ = ["HPIPM_OPTIONS", "SPARSE", "STRUCTURED", "STRUCTURE_OPTIONS", "TOLERANCES", "available_plugins",
           "check_options", "check_plugin", "pick_layout", "plugin_options"]

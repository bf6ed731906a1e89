"""Backend names, as :func:`ftqp.solve` accepts them, and which ones are listed by default.

- ``"daqp"``: DAQP through its own API (:class:`~.daqp_backend.DAQPBackend`);
- every other solver that qpsolvers finds installed and that ftqp has settings
  for, by its qpsolvers name (``"osqp"``, ``"proxqp"``, ``"clarabel"``,
  ``"piqp"``, ``"highs"``, ``"quadprog"``);
- ``"qpsolvers:daqp"``: DAQP through qpsolvers, to measure the overhead;
- CasADi's ``conic`` plugins, ``"casadi:<plugin>"``, when
  ``ftqp/backends/casadi_backend.py`` provides ``casadi_backends()``.

:func:`solvers` lists the backends that import on this machine and are not in
:data:`EXCLUDED`: the ones that pass the agreement tests
(``tests/test_qp_backends.py``). docs/qp.md gives the measured errors.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable

from ..errors import UnknownNameError
from .base import Backend

EXCLUDED: dict[str, str] = {
    "casadi:osqp": "OSQP through CasADi stops at its iteration limit on 16 of 300 no-limit and 9 of 300 active-limit "
    "problems of the agreement suite (5.3 % and 3 %, above the 5 % allowed; docs/qp.md section 5).",
    "proxqp": "ProxQP stops at its iteration limit on 56 of 300 active-limit and 65 of 300 no-limit problems of "
    "the agreement suite (19-22 %; tests/agreement.py, docs/qp.md section 5), and runs for seconds on some.",
    "casadi:proxqp": "ProxQP through CasADi stops at its iteration limit on 23 of 100 active-limit and 27 of 100 "
    "no-limit problems of the agreement suite (23-27 %; docs/qp.md section 5).",
    "casadi:daqp": "DAQP through CasADi (proximal iterations) stops at its iteration limit on 54 of 300 active-limit "
    "and 75 of 300 no-limit problems of the agreement suite (18-25 %; docs/qp.md section 5).",
    "highs": "HiGHS's QP solver (through qpsolvers) aborts the interpreter (SIGABRT) on 1 of the first 84 "
    "active-limit problems of the agreement suite, and the regularisation of P = diag(0, I) that it needs leaves "
    "72 of 80 unpolished no-limit answers off (docs/qp.md section 5).",
    "casadi:highs": "HiGHS's QP solver through CasADi stops at its iteration limit, or reports Optimal for an "
    "answer that fails ftqp's KKT check, on 37 of 300 active-limit problems of the agreement suite without "
    "polishing (12 %), 19 of 300 with (6 %; docs/qp.md section 5).",
}
"""Backends that run here but fail the agreement tests, with the measured error (docs/qp.md)."""

_INSTANCES: dict[str, Backend] = {}
_FACTORIES: dict[str, Callable[[], Backend]] | None = None
_CASADI_ERROR: str | None = None


def _factories() -> dict[str, Callable[[], Backend]]:
    global _FACTORIES, _CASADI_ERROR
    if _FACTORIES is not None:
        return _FACTORIES
    from .daqp_backend import DAQPBackend
    from .qpsolvers_backend import QPSolversBackend

    factories: dict[str, Callable[[], Backend]] = {}
    if DAQPBackend.available():
        factories["daqp"] = DAQPBackend
    for name in QPSolversBackend.installed():
        if name != "daqp":
            factories[name] = lambda name=name: QPSolversBackend(name)
    if "daqp" in QPSolversBackend.installed():
        factories["qpsolvers:daqp"] = lambda: _renamed(QPSolversBackend("daqp"), "qpsolvers:daqp")
    if importlib.util.find_spec("ftqp.backends.casadi_backend") is not None:
        try:
            module = importlib.import_module("ftqp.backends.casadi_backend")
            for name, backend in module.casadi_backends().items():
                factories[name] = lambda backend=backend: backend
        except Exception as exc:  # CasADi missing or broken: its backends are simply not offered
            _CASADI_ERROR = f"{type(exc).__name__}: {exc}"
    _FACTORIES = factories
    return factories


def _renamed(backend: Backend, name: str) -> Backend:
    backend.name = name
    return backend


def names() -> list[str]:
    """Every backend that can run here, excluded ones included."""
    return list(_factories())


def solvers() -> list[str]:
    """Names accepted by :func:`ftqp.solve` that work here and pass the accuracy tests.

    Backends of :data:`EXCLUDED` and the overhead probe ``"qpsolvers:daqp"``
    are left out; :func:`get` still accepts them.
    """
    return [n for n in _factories() if n not in EXCLUDED and n != "qpsolvers:daqp"]


OPTIONAL: dict[str, str] = {
    "clarabel": "solvers",
    "piqp": "solvers",
    "highs": "highs",
    "quadprog": "gpl",
}
"""Backends that ftqp has settings for but installs only with an extra: name -> the extra."""


def missing() -> list[str]:
    """Backends of :data:`OPTIONAL` that are not installed here."""
    have = _factories()
    return [n for n in OPTIONAL if n not in have]


def check(solver: str) -> str:
    """``solver`` if :func:`get` accepts it; the one rule for solver names in Python and on every command.

    Every backend that runs here is accepted by name, excluded ones included
    (:func:`solvers` lists the recommended ones).

    Raises
    ------
    ftqp.errors.UnknownNameError
        "not installed" with the extra to install, for a backend of :data:`OPTIONAL`
        that is missing; "unknown solver" with the available names otherwise.
    """
    factories = _factories()
    if isinstance(solver, str) and solver in factories:
        return solver
    if isinstance(solver, str) and solver in OPTIONAL:
        raise UnknownNameError(f"solver {solver!r} is not installed: pip install 'ftqp[{OPTIONAL[solver]}]'")
    hint = ""
    if isinstance(solver, str) and solver.startswith("casadi:") and _CASADI_ERROR:
        hint = f" (CasADi backends unavailable: {_CASADI_ERROR})"
    raise UnknownNameError(f"unknown solver {solver!r}; available: {names()}{hint}")


def get(solver) -> Backend:
    """The backend of a name (one shared instance per name), or ``solver`` itself if it is a Backend.

    Raises
    ------
    ftqp.errors.UnknownNameError
        Unknown name; the message lists the available ones.
    """
    if isinstance(solver, Backend):
        return solver
    try:
        backend = _INSTANCES.get(solver)
    except TypeError:  # unhashable: no name; check() says so
        backend = None
    if backend is not None:
        return backend
    backend = _factories()[check(solver)]()
    _INSTANCES[solver] = backend
    return backend


__all__ = ["EXCLUDED", "OPTIONAL", "check", "get", "missing", "names", "solvers"]

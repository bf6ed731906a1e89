"""What every solver adapter provides.

A backend takes a ``qpsolvers.Problem``

    minimise    1/2 x^T P x + q^T x
    subject to  G x <= h,  A x = b,  lb <= x <= ub

and returns a ``qpsolvers.Solution`` (:func:`make_solution`). Multipliers follow the qpsolvers convention:
the dual residual is ``P x + q + G^T z + A^T y + z_box = 0``, with
``z_box < 0`` where a lower bound is active and ``z_box > 0`` where an upper
bound is active.
"""

from __future__ import annotations

import abc
import contextlib
import os
import sys
import threading
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np
from qpsolvers import Solution

DAQP_EXIT_FLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial active set overdetermined",
    -7: "time limit",
}
"""DAQP exit flags (https://darnstrom.github.io/daqp/parameters), for the DAQP and casadi:daqp adapters."""


def make_solution(
    problem,
    x: np.ndarray | None,
    found: bool,
    status: str,
    iterations: int | None = None,
    *,
    y: np.ndarray | None = None,
    z: np.ndarray | None = None,
    z_box: np.ndarray | None = None,
    **extras: Any,
) -> Solution:
    """A ``qpsolvers.Solution`` as every backend returns it.

    ``extras["status"]`` is the solver's own status, in its own words, and
    ``extras["iterations"]`` its iteration count (None where it reports none);
    any further keyword (``raw``, the solver's raw output, for one) goes into
    ``extras`` too.
    """
    return Solution(
        problem=problem,
        extras={"status": status, "iterations": iterations, **extras},
        found=bool(found),
        x=x,
        y=y,
        z=z,
        z_box=z_box,
    )


def status_of(solution: Solution) -> str:
    """The solver's status of a backend's answer (``extras["status"]``)."""
    return str(solution.extras.get("status", "unknown"))


def iterations_of(solution: Solution) -> int | None:
    """The solver's iteration count of a backend's answer, where it reports one."""
    return solution.extras.get("iterations")


class Backend(abc.ABC):
    """A QP solver adapter.

    Subclasses set :attr:`name` and :attr:`settings` (documented, chosen for the
    accuracy that the agreement tests demand) and implement :meth:`solve`.
    """

    name: str = ""
    settings: ClassVar[dict[str, Any]] = {}
    warm_start: bool = False
    """Whether :meth:`solve` uses ``initvals``."""

    @abc.abstractmethod
    def solve(
        self,
        problem,
        *,
        initvals: np.ndarray | None = None,
        verbose: bool = False,
        time_limit: float | None = None,
    ) -> Solution:
        """Solve ``problem`` (a ``qpsolvers.Problem``).

        Parameters
        ----------
        problem : qpsolvers.Problem
        initvals : numpy.ndarray, optional
            Initial guess of ``x``, used where :attr:`warm_start` is True.
        verbose : bool
            Let the solver print its log.
        time_limit : float, optional
            Seconds that the solver may spend on this call, passed to the
            solvers that support one (docs/qp.md lists them); None: no limit.

        Returns
        -------
        qpsolvers.Solution
            ``found`` is the solver's success; ``extras`` holds ``"status"``
            (the solver's words) and ``"iterations"`` (:func:`make_solution`).
            A failure of the solver is reported here, never raised; only
            invalid input and the caller's own exceptions propagate.
        """

    @classmethod
    def available(cls) -> bool:
        """Whether this backend can run on this machine."""
        return True

    def version(self) -> str:
        """The solver's version string."""
        return "unknown"


_LOCK = threading.Lock()
"""Guards the two reference counts below and the swaps they control."""

_THREAD = threading.local()
"""``depth``: how many :func:`silenced` blocks the current thread is inside."""

_streams_users = 0
_streams_saved: tuple[Any, Any] | None = None
_fd_users = 0
_fd_saved: list[tuple[int, int]] = []
_fd_sink: int | None = None


class _ThreadFilter:
    """Stands in for ``sys.stdout``/``sys.stderr`` while some thread is silenced.

    Writes from a silenced thread are dropped; every other thread's writes go
    to the stream that was there before, unchanged.
    """

    def __init__(self, target):
        self._target = target

    def write(self, text):
        if getattr(_THREAD, "depth", 0):
            return len(text)
        return self._target.write(text)

    def flush(self):
        if not getattr(_THREAD, "depth", 0):
            self._target.flush()

    def __getattr__(self, name):
        return getattr(self._target, name)


class _ThreadQuietWarnings:
    """Stands in for the ``warnings`` module in a solver adapter's namespace (qpsolvers' ``solvers.osqp_``...).

    ``warn`` from a thread inside :func:`silenced` is dropped: the solver's
    failure reaches the caller as a status, and a warning would leak it as
    output or, under ``-W error``, as an exception from inside the adapter.
    Any other thread's warning goes to ``warnings.warn`` unchanged (one more
    stack level, so that it names the same caller). The process's warning
    filters are never touched.
    """

    def __init__(self, module):
        self._module = module

    def warn(self, message, category=None, stacklevel=1, source=None, **kwargs):
        if getattr(_THREAD, "depth", 0):
            return
        self._module.warn(message, category, stacklevel + 1, source, **kwargs)

    def __getattr__(self, name):
        return getattr(self._module, name)


def quiet_warnings(module) -> None:
    """Make ``module``'s ``warnings.warn`` calls quiet in silenced threads (:class:`_ThreadQuietWarnings`)."""
    import warnings

    with _LOCK:
        if getattr(module, "warnings", None) is warnings:
            module.warnings = _ThreadQuietWarnings(warnings)


def _flush_c_streams() -> None:
    """Flush the C library's stdio buffers (where printf output waits)."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None).fflush(None)


def _enter_streams() -> None:
    global _streams_users, _streams_saved
    with _LOCK:
        if _streams_users == 0:
            _streams_saved = (sys.stdout, sys.stderr)
            sys.stdout = _ThreadFilter(sys.stdout) if sys.stdout is not None else None
            sys.stderr = _ThreadFilter(sys.stderr) if sys.stderr is not None else None
        _streams_users += 1


def _leave_streams() -> None:
    global _streams_users, _streams_saved
    with _LOCK:
        _streams_users -= 1
        if _streams_users == 0 and _streams_saved is not None:
            # Put the caller's streams back unless the caller replaced ours meanwhile.
            if isinstance(sys.stdout, _ThreadFilter):
                sys.stdout = _streams_saved[0]
            if isinstance(sys.stderr, _ThreadFilter):
                sys.stderr = _streams_saved[1]
            _streams_saved = None


def _enter_descriptors() -> None:
    global _fd_users, _fd_sink
    with _LOCK:
        if _fd_users == 0:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(AttributeError, OSError, ValueError):
                    stream.flush()
            _flush_c_streams()
            try:
                _fd_sink = os.open(os.devnull, os.O_WRONLY)
                for fd in (1, 2):
                    copy = os.dup(fd)
                    _fd_saved.append((fd, copy))
                    os.dup2(_fd_sink, fd)
            except OSError:
                pass
        _fd_users += 1


def _leave_descriptors() -> None:
    global _fd_users, _fd_sink
    with _LOCK:
        _fd_users -= 1
        if _fd_users == 0:
            # Output that C code buffered while silenced must reach /dev/null,
            # not the restored descriptors.
            _flush_c_streams()
            while _fd_saved:
                fd, copy = _fd_saved.pop()
                os.dup2(copy, fd)
                os.close(copy)
            if _fd_sink is not None:
                os.close(_fd_sink)
                _fd_sink = None


@contextlib.contextmanager
def silenced(active: bool = True, *, descriptors: bool = False) -> Iterator[None]:
    """Drop what the current thread writes to ``sys.stdout``/``sys.stderr``; optionally fds 1 and 2 too.

    Python-level output (CasADi's plugins print through ``sys.stdout``, the
    qpOASES banner among them) is filtered per thread: while any thread is
    inside ``silenced()``, ``sys.stdout`` and ``sys.stderr`` are wrappers that
    drop the silenced threads' writes and pass every other thread's writes to
    the original streams, which come back when the last silenced block ends.

    ``descriptors=True`` also points file descriptors 1 and 2 at /dev/null,
    for solvers that print from C straight to the process's descriptors
    (HiGHS's banner). That is process-wide: other threads' C-level output is
    lost meanwhile. The swap is reference-counted under a lock, so that
    overlapping blocks from several threads restore the descriptors exactly
    once, when the last one ends. Use it only where a solver offers no quiet
    setting. Does nothing when ``active`` is False.
    """
    if not active:
        yield
        return
    _THREAD.depth = getattr(_THREAD, "depth", 0) + 1
    _enter_streams()
    if descriptors:
        _enter_descriptors()
    try:
        yield
    finally:
        if descriptors:
            _leave_descriptors()
        _leave_streams()
        _THREAD.depth -= 1

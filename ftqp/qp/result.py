"""Result dataclasses of the limit-aware QP, which can check themselves (as qpsolvers' ``Solution``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from . import kkt
from .problem import QPProblem


class Status(str, Enum):
    """What :func:`ftqp.solve` can say of its answer (a ``str``: ``res.status == "optimal"`` works).

    ``OPTIMAL``: certified, the lexicographic (or weighted) optimum to the
    tolerances of docs/qp.md, relative to the problem's own scale.
    ``UNCERTIFIED``: an answer within the bounds that could not be certified
    (only with ``strict=True`` or ``polish=False``; the default path falls back
    until it certifies).
    """

    OPTIMAL = "optimal"
    UNCERTIFIED = "uncertified"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Attempt:
    """One try of :func:`ftqp.solve` at an answer, in the order they were made.

    Attributes
    ----------
    by : str
        A backend name, or ``"ftqp"`` for ftqp's own active-set method (docs/qp.md).
    outcome : str
        ``"certified"``, or what went wrong (the solver's words, or why the certificate failed).
    """

    by: str
    outcome: str


@dataclass
class StageResult:
    """One QP of :func:`ftqp.solve` (stage 1 or 2 of the lexicographic method, or the weighted QP).

    Attributes
    ----------
    name : str
        ``"stage1"``, ``"stage2"`` or ``"weighted"``.
    problem : qpsolvers.Problem
        The stage's QP in physical units (the solver received it normalised by powers of two, docs/qp.md).
    found, status, iterations, solve_time :
        What the solver reported (``solve_time`` in s, the solver call only).
    x_solver : numpy.ndarray
        The solver's primal answer, before polishing.
    x : numpy.ndarray
        The stage's answer after polishing (``(u, w)`` for stage 1 and the
        weighted QP, ``u`` for stage 2).
    y, z_box : numpy.ndarray or None
        Multipliers of the equality rows and of the bounds at ``x`` (qpsolvers
        convention: ``P x + q + A^T y + z_box = 0``); the polished ones when
        polishing succeeded, otherwise the solver's.
    polished : bool
        Whether ``x`` is ftqp's certified point (otherwise the solver's answer clipped into the box).
    steps : int
        Active-set steps that ftqp took from the solver's answer.
    dual_violation : float
        The certificate's largest normalised wrong-sign multiplier over its tolerance (at most 1 when polished).
    solver_called : bool
        False for a stage 2 settled by the certificate of stage 1's point (no solver call).
    """

    name: str
    _problem: Any = field(repr=False)
    found: bool
    status: str
    iterations: int | None
    solve_time: float
    _arrays: Any = field(repr=False)
    polished: bool = False
    steps: int = 0
    dual_violation: float = 0.0
    solver_called: bool = True

    # The arrays are formed on first access (``_arrays`` is a callable until then): most callers read u alone.
    def _values(self) -> tuple:
        if callable(self._arrays):
            self._arrays = self._arrays()
        return self._arrays

    @property
    def x_solver(self) -> np.ndarray | None:
        return self._values()[0]

    @property
    def x(self) -> np.ndarray:
        return self._values()[1]

    @property
    def y(self) -> np.ndarray | None:
        return self._values()[2]

    @property
    def z_box(self) -> np.ndarray | None:
        return self._values()[3]

    @property
    def problem(self):
        """The stage's ``qpsolvers.Problem``, in physical units (built on first access)."""
        if callable(self._problem):
            self._problem = self._problem()
        return self._problem

    @property
    def primal_residual(self) -> float:
        """Largest violation of the equality rows and the bounds at :attr:`x` (:func:`ftqp.qp.kkt.residuals`)."""
        return kkt.residuals(self.problem, self.x, self.y, None, self.z_box)[0]

    @property
    def dual_residual(self) -> float:
        """``||P x + q + A^T y + z_box||_inf`` at :attr:`x` (inf when multipliers are missing)."""
        return kkt.residuals(self.problem, self.x, self.y, None, self.z_box)[1]


@dataclass
class QPResult:
    """The limit-aware mapping of one fault (:func:`ftqp.solve`).

    Attributes
    ----------
    u : numpy.ndarray, shape (n,)
        Correction of the healthy joints' velocities (rad/s), zero on locked joints.
    qd_after : numpy.ndarray, shape (n,)
        Joint velocities after the fault: ``qd + u`` on healthy joints, 0 on locked ones.
    jump : numpy.ndarray, shape (m,)
        End-effector velocity jump ``J_H u_H - b`` (Eq. 23).
    jump_norm : float
    active : list of {"lower", "upper", None}, length n
        The bound each joint sits on (None for free and for locked joints).
    solver : str
        Name of the backend asked for (also when the fast path or a fallback answered without it).
    status : Status
        ``Status.OPTIMAL`` (certified) or ``Status.UNCERTIFIED`` (docs/qp.md says what each guarantees).
    fast_path : bool
        Whether the closed form (within the bounds) answered without a QP.
    method : {"lexicographic", "weighted"}
    build_time, solve_time : float
        Validation, bounds and problem building (s; through :func:`ftqp.solve`;
        about 0 through ``solve_problem``, whose problem was built before);
        fast path, solver calls and polishing (s).
    stages : tuple of StageResult
        The QPs solved, empty on the fast path.
    problem : QPProblem
        The problem that was built.
    attempts : tuple of Attempt
        What was tried, in order: the backend, then any fallback (empty on the fast path).
    answered_by : str
        Who produced the answer: the backend's name, ``"ftqp"`` (ftqp's active-set
        method, after the backend failed or could not be certified) or
        ``"closed form"`` (the fast path).
    """

    u: np.ndarray
    qd_after: np.ndarray
    jump: np.ndarray
    jump_norm: float
    active: list
    solver: str
    status: Status
    fast_path: bool
    method: str
    build_time: float
    solve_time: float
    stages: tuple[StageResult, ...] = ()
    problem: QPProblem | None = field(default=None, repr=False)
    attempts: tuple[Attempt, ...] = ()
    answered_by: str = ""

    @property
    def certified(self) -> bool:
        """Whether the answer is certified optimal (``status is Status.OPTIMAL``)."""
        return self.status is Status.OPTIMAL

    @property
    def fallback(self) -> bool:
        """Whether the backend asked for did not produce the answer (ftqp's active-set method did)."""
        return self.answered_by == "ftqp"

    @property
    def iterations(self) -> tuple[int | None, ...]:
        """Solver iterations per stage, where the solver reports them."""
        return tuple(s.iterations for s in self.stages)

    @property
    def polished(self) -> bool:
        """Every stage's answer is ftqp's certified point (True on the fast path, which is exact)."""
        return all(s.polished for s in self.stages)

    @property
    def primal_residuals(self) -> tuple[float, ...]:
        """:attr:`StageResult.primal_residual` of each stage."""
        return tuple(s.primal_residual for s in self.stages)

    @property
    def dual_residuals(self) -> tuple[float, ...]:
        """:attr:`StageResult.dual_residual` of each stage."""
        return tuple(s.dual_residual for s in self.stages)

    @property
    def u_healthy(self) -> np.ndarray:
        """The correction on the healthy joints only."""
        return self.u[list(self.problem.healthy)] if self.problem is not None else self.u

    @property
    def locked(self) -> tuple[int, ...]:
        return self.problem.locked if self.problem is not None else ()

    @property
    def healthy(self) -> tuple[int, ...]:
        return self.problem.healthy if self.problem is not None else ()

    @property
    def conflicts(self) -> tuple:
        """Limits that could not all hold, and which one yielded (:attr:`QPProblem.conflicts`)."""
        return self.problem.conflicts if self.problem is not None else ()


__all__ = ["Attempt", "QPResult", "StageResult", "Status"]

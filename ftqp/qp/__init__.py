"""The limit-aware QP (docs/qp.md): build it, solve it, certify the answer.

- :mod:`.problem`: :func:`build` and :class:`QPProblem` (each stage's ``qpsolvers.Problem``);
- :mod:`.scaling`: the problem normalised by powers of two, so that answers do not depend on units;
- :mod:`.activeset`: ftqp's exact active-set method and its certificate (polishing and fallback);
- :mod:`.kkt`: KKT residuals of any QP, and the certificate of a fault's answer;
- :mod:`.linalg`: the small least-squares solves on a face of the box;
- :mod:`.solve`: :func:`solve` and :func:`solve_problem`, one named function per path;
- :mod:`.batch_solve`: :func:`solve_batch`, many problems in one call (:mod:`.batch_activeset`,
  :mod:`.batch_certificate`: the active-set method and the certificate over a stack);
- :mod:`.result`: :class:`QPResult`, :class:`StageResult`, :class:`Status`, :class:`Attempt`.
"""

from .batch_solve import BatchQPResult, MemberStatus, solve_batch
from .problem import DEFAULT_LAM, METHODS, QPProblem, build
from .result import Attempt, QPResult, StageResult, Status
from .solve import solve, solve_problem

__all__ = [
    "DEFAULT_LAM",
    "METHODS",
    "Attempt",
    "BatchQPResult",
    "MemberStatus",
    "QPProblem",
    "QPResult",
    "StageResult",
    "Status",
    "build",
    "solve",
    "solve_batch",
    "solve_problem",
]

"""ftqp: fault-tolerant velocity mapping for redundant serial manipulators.

The pipeline: a robot model (:class:`DHArm`, :mod:`ftqp.models`) gives the
Jacobian; a fault (:class:`Fault`) locks some joints; the mapping, in closed
form (:func:`closed_form`, :func:`closed_form_batch`) or as a limit-aware QP
(:func:`solve`), computes the healthy-joint velocities that make the
end-effector velocity jump as small as possible.

Joint indices in the Python API are 0-based; the command line and printed
reports number joints 1..n as the paper does.
"""

from . import errors, models
from .backends.registry import solvers
from .batch import BatchResult, closed_form_batch
from .batch_limits import BatchLimits
from .closed_form import (
    ZERO_JUMP_CONDITIONS,
    MappingResult,
    closed_form,
    joint_contributions,
    map_all_faults,
    restart,
    single_fault_matrices,
    solve_pinv,
)
from .fault import Fault, fault_sets, jump, lost_contribution, perturbation, reduced_jacobian
from .kinematics import DHArm
from .limits import Limits
from .measures import relative_manipulability, worst_case_dexterity
from .qp import BatchQPResult, MemberStatus, QPProblem, QPResult, Status, build, solve, solve_batch, solve_problem

__version__ = "0.1.0"

__all__ = [
    "ZERO_JUMP_CONDITIONS",
    "BatchLimits",
    "BatchQPResult",
    "BatchResult",
    "DHArm",
    "Fault",
    "Limits",
    "MappingResult",
    "MemberStatus",
    "QPProblem",
    "QPResult",
    "Status",
    "__version__",
    "build",
    "closed_form",
    "closed_form_batch",
    "errors",
    "fault_sets",
    "joint_contributions",
    "jump",
    "lost_contribution",
    "map_all_faults",
    "models",
    "perturbation",
    "reduced_jacobian",
    "relative_manipulability",
    "restart",
    "single_fault_matrices",
    "solve",
    "solve_batch",
    "solve_pinv",
    "solve_problem",
    "solvers",
    "worst_case_dexterity",
]

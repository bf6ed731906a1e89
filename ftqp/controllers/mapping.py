"""The closed-form fault controllers: the paper's mapping (Eq. 56) and the re-resolution (Eq. 68)."""

from __future__ import annotations

import numpy as np

from .._validation import as_float_array, choice
from ..closed_form import STRATEGIES, pinv_kernel
from ..errors import ShapeError
from ..fault import check_inputs
from .base import Controller, StepState


def pinv_solve(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``pinv(A) y`` for one matrix or over the leading axis of a stack ``A (B, m, n)``, ``y (B, m)``.

    :func:`ftqp.solve_pinv` over a stack, with the same rank tolerance; the inputs are checked (finite, matching
    shapes: :class:`ftqp.errors.InputError`).
    """
    A = as_float_array(A, "A")
    if A.ndim not in (2, 3) or 0 in A.shape:
        raise ShapeError(f"A must be a matrix (m, n) or a stack of them (B, m, n), got shape {A.shape}")
    y = as_float_array(y, "y", ndim=A.ndim - 1)
    if y.shape != A.shape[:-1]:
        raise ShapeError(f"y must have shape {A.shape[:-1]} for A of shape {A.shape}, got {y.shape}")
    return _pinv_solve(A, y)


def _pinv_solve(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    if A.ndim == 2:
        return pinv_kernel(A, y)[0]
    return np.stack([pinv_kernel(A[i], y[i])[0] for i in range(A.shape[0])])


def map_fault(J: np.ndarray, qd: np.ndarray, locked, strategy: str = "compensate") -> np.ndarray:
    """Joint velocities after the fault, as ``ftqp.closed_form(J, qd, locked, strategy).qd_after``.

    A lean version for a control loop (no result record); ``locked`` is a sequence of 0-based joint indices.
    The inputs are checked as :func:`ftqp.closed_form` checks them. The tests compare it with
    :func:`ftqp.closed_form`.
    """
    J, qd, fault = check_inputs(J, qd, locked)
    return _map_fault(J, qd, fault.locked, choice(strategy, "strategy", STRATEGIES))


def _map_fault(J: np.ndarray, qd: np.ndarray, locked, strategy: str) -> np.ndarray:
    """:func:`map_fault` without the checks, for ftqp's own controllers (the simulation checked the step)."""
    locked_mask = np.zeros(qd.shape[0], dtype=bool)
    locked_mask[list(locked)] = True
    healthy = ~locked_mask
    J_H = J[:, healthy]
    out = np.zeros_like(qd)
    if strategy == "compensate":
        b = J[:, locked_mask] @ qd[locked_mask]  # lost contribution
        out[healthy] = qd[healthy] + _pinv_solve(J_H, b)
    else:
        out[healthy] = _pinv_solve(J_H, J @ qd)
    return out


class CompensateController(Controller):
    """The paper's closed-form mapping (Eq. 56) of the nominal command, every step.

    ``qd_H = qd_nom_H + pinv(J_H) b`` with the lost contribution ``b = J_S qd_nom_S``.
    """

    name = "compensate"

    def command(self, step: StepState) -> np.ndarray:
        return _map_fault(step.J, step.qd_nom, step.fault.locked, "compensate")


class RestartController(Controller):
    """The re-resolution of Eq. 68: ``qd_H = pinv(J_H) J qd_nom``."""

    name = "restart"

    def command(self, step: StepState) -> np.ndarray:
        return _map_fault(step.J, step.qd_nom, step.fault.locked, "restart")


__all__ = ["CompensateController", "RestartController", "map_fault", "pinv_solve"]

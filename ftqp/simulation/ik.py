"""Position inverse kinematics by damped least squares.

Case study III gives only end-effector positions; the joint configurations
that reach them are found here. The iteration (Levenberg-Marquardt style,
Wampler 1986; Nakamura and Hanafusa 1986)

    dq = J^T (J J^T + lambda^2 I)^{-1} (x_target - p(q))

is robust near singularities, and for a redundant arm it stays near the
initial guess, so the guess selects the branch (elbow up or down, ...).
"""

from __future__ import annotations

import numpy as np

import ftqp
from ftqp._validation import as_vector, check_arm, count, number
from ftqp.errors import ConvergenceError


def ik_position(
    arm: ftqp.DHArm,
    target,
    q0=None,
    *,
    tol: float = 1e-10,
    max_iter: int = 500,
    damping: float = 1e-2,
    max_step: float = 0.3,
    respect_limits: bool = True,
) -> np.ndarray:
    """A configuration whose end effector is at ``target``.

    Parameters
    ----------
    arm : ftqp.DHArm
    target : array_like, shape (3,)
        End-effector position (m), in the base frame.
    q0 : array_like, shape (n,), optional
        Initial guess (rad); default zeros (clipped into the joint limits).
    tol : float
        Position error (m) at which the iteration stops.
    max_iter : int
        Iterations before giving up.
    damping : float
        ``lambda`` of the damped least squares (m).
    max_step : float
        Largest joint step per iteration (rad), which keeps the iteration on
        the branch of the initial guess.
    respect_limits : bool
        Clip every iterate into the arm's position limits, when it has them.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Joint positions (rad) with ``||p(q) - target|| <= tol``.

    Raises
    ------
    ConvergenceError
        When the error does not fall below ``tol``, for instance because the
        target is out of reach. The message gives the remaining error and the
        arm's reach.
    """
    check_arm(arm)
    x = as_vector(target, "target", 3)  # m
    q = np.zeros(arm.n) if q0 is None else as_vector(q0, "q0", arm.n).copy()  # rad
    tol, max_step = number(tol, "tol", positive=True), number(max_step, "max_step", positive=True)
    damping, max_iter = number(damping, "damping", minimum=0), count(max_iter, "max_iter", 1)
    lo = arm.q_min if respect_limits and arm.q_min is not None else np.full(arm.n, -np.inf)
    hi = arm.q_max if respect_limits and arm.q_max is not None else np.full(arm.n, np.inf)
    q = np.clip(q, lo, hi)
    lam2 = damping**2
    err = np.inf
    best = (np.inf, q)
    for _ in range(max_iter):
        e = x - arm.position(q)
        err = float(np.linalg.norm(e))
        if err < best[0]:
            best = (err, q.copy())
        if err <= tol:
            return q
        J = arm.jacobian(q, rows="xyz")
        # Damping fades as the error shrinks, so the last iterations converge quadratically.
        lam = lam2 * min(1.0, err / 1e-3)
        dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(3), e)
        step = np.max(np.abs(dq))
        if step > max_step:
            dq *= max_step / step
        q = np.clip(q + dq, lo, hi)
    reach, base = _reach(arm, q)
    raise ConvergenceError(
        f"inverse kinematics did not converge to [{', '.join(f'{v:.4f}' for v in x)}] m: the closest point found is "
        f"{best[0]:.3g} m away after {max_iter} iterations (target is "
        f"{np.linalg.norm(x - base):.3g} m from the base; no point farther than {reach:.3g} m is reachable). "
        "The target may be out of reach or outside the joint limits; try another initial guess "
        "(q0; --q0 on the command line)."
    )


def _reach(arm, q: np.ndarray) -> tuple[float, np.ndarray]:
    """An upper bound on the end effector's distance from the first joint (m), and the base's origin."""
    if isinstance(arm, ftqp.DHArm):
        # Every link at full stretch.
        return float(np.sum(np.hypot(arm.a, arm.d)) + np.linalg.norm(arm.tool[:3, 3])), arm.base[:3, 3]
    # Revolute joints keep the distances between consecutive joint origins: their sum bounds the reach
    # (a prismatic joint's is taken at q).
    pts = arm.joint_positions(q)
    return float(np.sum(np.linalg.norm(np.diff(pts[1:], axis=0), axis=1))), np.zeros(3)


__all__ = ["ik_position"]

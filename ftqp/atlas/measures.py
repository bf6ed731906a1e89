"""Fault-tolerance measures of a chunk of configurations, for every fault set at once.

The measures (docs/atlas.md gives the equations and their sources):

- ``relative_manipulability``: ``sqrt(det(J_H J_H^T) / det(J J^T))`` per fault set.
  With ``N = I - pinv(J) J = Z Z^T`` (``Z`` an orthonormal basis of the null space
  of ``J``), the matrix determinant lemma gives ``det(J_H J_H^T) / det(J J^T) =
  det(N_SS) = det(Z_S Z_S^T)``: one QR of ``J^T`` per configuration (:mod:`ftqp.atlas.kernels`) serves every
  fault set.
- ``dexterity``: ``sigma_m(J_H)`` per fault set; its minimum over the sets of one
  size is the worst-case dexterity.
- ``jump``: the closed-form jump norm ``||(J_H pinv(J_H) - I) b||`` (Eq. 57) at the
  nominal task velocity ``xd = speed * direction`` (``qd = pinv(J) xd``), or, with no
  direction, its worst case over task velocities of that speed; and the zero-jump
  flag.
- ``velocity_limits``: the largest task speed at which the compensated joint
  velocities ``qd + u`` (Eq. 56) stay within ``qd_max``, and whether the nominal
  speed does.
- ``manipulability``: ``sqrt(det(J J^T))`` before the fault and ``sqrt(det(J_H J_H^T))``
  after it.

Everything is vectorised over the chunk; the only Python loops run over fault-set
sizes and task-space directions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Integral, Real

import numpy as np

from .._validation import as_float_array, brief, check_arm
from ..batch import closed_form_batch
from ..closed_form import ZERO_TOL
from ..errors import InputError, LimitsError, ShapeError, UnknownNameError
from ..fault import fault_sets
from .kernels import null_space_qr

MEASURES: dict[str, str] = {
    "relative_manipulability": "sqrt(det(J_H J_H^T) / det(J J^T)) per fault set (1 = no loss, 0 = rank lost)",
    "dexterity": "sigma_m(J_H), the smallest task-space singular value left, per fault set",
    "jump": "closed-form end-effector velocity jump norm ||(J_H pinv(J_H) - I) b|| (Eq. 57) at the nominal "
    "task velocity, or its worst case over task velocities of that speed; zero-jump flag",
    "velocity_limits": "largest task speed at which the compensated velocities qd + u (Eq. 56) stay within "
    "qd_max; whether the nominal task speed does",
    "manipulability": "sqrt(det(J J^T)) before the fault, sqrt(det(J_H J_H^T)) after it",
}
"""Every measure by name, with its one-line definition (stored in the atlas metadata)."""

OUTPUTS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "relative_manipulability": (("relative_manipulability", "fault", "f8"),),
    "dexterity": (("dexterity", "fault", "f8"),),
    "jump": (("jump_norm", "fault", "f8"), ("zero_jump", "fault", "bool")),
    "velocity_limits": (("max_task_speed", "fault", "f8"), ("within_limits", "fault", "bool")),
    "manipulability": (("manipulability", "config", "f8"), ("post_manipulability", "fault", "f8")),
}
"""Arrays each measure writes: ``(name, "config" | "fault", dtype)``; "fault" arrays are (N, F)."""

CERTIFY = 1e-9
"""Lower bound on ``sigma_m(J_H) / sigma_1(J_H)`` above which ``J_H`` certainly has
full row rank at any rank tolerance ftqp uses, so the jump is zero without a mapping."""

SUBBATCH = 1 << 16
"""Largest stack handed to :func:`ftqp.closed_form_batch` in one call (bounds memory)."""


@dataclass(frozen=True)
class Task:
    """What the measures are computed for.

    Attributes
    ----------
    rows, frame :
        Task rows and frame of ``arm.jacobian``.
    max_faults : int
        Fault sets of every size 1..max_faults.
    measures : tuple of str
        Keys of :data:`MEASURES`.
    direction : tuple of float or None
        Nominal task-velocity direction (normalised); None for the worst case over directions.
    speed : float
        Nominal task speed (m/s for position rows, rad/s for angular ones).
    qd_max : tuple of float or None
        Joint velocity limits of ``velocity_limits`` (rad/s); None takes the arm's.
    """

    rows: str | tuple[int, ...] = "full"
    frame: str = "base"
    max_faults: int = 1
    measures: tuple[str, ...] = ("relative_manipulability",)
    direction: tuple[float, ...] | None = None
    speed: float = 1.0
    qd_max: tuple[float, ...] | None = None
    fault_sets: tuple[tuple[int, ...], ...] = field(default=(), compare=False)

    def checked(self, arm) -> Task:
        """This task validated against ``arm``, with its fault sets filled in."""
        n = arm.n
        unknown = [m for m in self.measures if m not in MEASURES]
        if unknown or not self.measures:
            raise UnknownNameError(f"unknown measures {unknown}; choose from {sorted(MEASURES)}")
        if isinstance(self.max_faults, bool) or not isinstance(self.max_faults, Integral) \
                or not 1 <= self.max_faults <= n - 1:
            raise InputError(f"the fault-set size must be in 1..{n - 1} for {n} joints, got {self.max_faults}")
        if isinstance(self.speed, bool) or not isinstance(self.speed, Real) or not np.isfinite(self.speed) \
                or self.speed <= 0:
            raise InputError(f"the task speed must be positive, got {self.speed}")
        m = arm.jacobian(np.zeros(n), frame=self.frame, rows=self.rows).shape[0]
        if m >= n:
            raise InputError(f"arm {arm.name!r} has {n} joints for {m} task rows: it is not redundant")
        direction = self.direction
        if direction is not None:
            d = np.asarray(direction, dtype=float)
            if d.shape != (m,) or not np.isfinite(d).all() or not np.any(d):
                raise InputError(f"the task direction must be {m} finite numbers, not all zero; got {direction}")
            direction = tuple((d / np.linalg.norm(d)).tolist())
        qd_max = self.qd_max if self.qd_max is not None else getattr(arm, "qd_max", None)
        if "velocity_limits" in self.measures:
            if qd_max is None:
                raise LimitsError(f"arm {arm.name!r} stores no velocity limits: give qd_max for velocity_limits")
            qd_max = np.broadcast_to(np.asarray(qd_max, dtype=float), (n,))
            if not np.all(qd_max > 0):
                raise LimitsError("qd_max must be positive")
            qd_max = tuple(qd_max.tolist())
        else:
            qd_max = None
        ordered = tuple(m for m in MEASURES if m in self.measures)
        return Task(
            rows=self.rows if isinstance(self.rows, str) else tuple(int(r) for r in self.rows),
            frame=self.frame,
            max_faults=int(self.max_faults),
            measures=ordered,
            direction=direction,
            speed=float(self.speed),
            qd_max=qd_max,
            fault_sets=tuple(fault_sets(n, max_size=self.max_faults)),
        )

    def outputs(self) -> tuple[tuple[str, str, str], ...]:
        """Every array the task writes, in a fixed order."""
        return tuple(out for name in self.measures for out in OUTPUTS[name])


def _positions_and_jacobians(arm, q, task):
    T, J = arm.pose_and_jacobian(q, task.frame, task.rows)  # the ftqp.arms.Arm interface
    return T[..., :3, 3], J


def _by_size(task: Task) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``(size, columns, locked index array)`` for each fault-set size; columns index the F axis."""
    out = []
    sizes = np.array([len(S) for S in task.fault_sets])
    for k in range(1, task.max_faults + 1):
        cols = np.flatnonzero(sizes == k)
        out.append((k, cols, np.array([task.fault_sets[c] for c in cols], dtype=int)))
    return out


def _relative(Z: np.ndarray, task: Task) -> np.ndarray:
    """``sqrt(det(Z_S Z_S^T))`` for every fault set, shape (C, F)."""
    C, _, d = Z.shape
    rel = np.zeros((C, len(task.fault_sets)))
    for k, cols, locked in _by_size(task):
        if k > d:
            continue  # J_H is skinny: det(J_H J_H^T) = 0
        Z_S = Z[:, locked, :]  # (C, F_k, k, d)
        if k == 1:
            rel[:, cols] = np.sqrt(np.einsum("cfkd,cfkd->cf", Z_S, Z_S))
        else:
            # The product of singular values, not sqrt(det(gram)), keeps its accuracy near zero.
            rel[:, cols] = np.prod(np.linalg.svd(Z_S, compute_uv=False), axis=-1)
    return rel


def _dexterity(J: np.ndarray, task: Task) -> np.ndarray:
    """``sigma_m(J_H)`` for every fault set, shape (C, F); 0 for a skinny ``J_H``."""
    C, m, n = J.shape
    out = np.zeros((C, len(task.fault_sets)))
    for k, cols, locked in _by_size(task):
        if n - k < m:
            continue
        healthy = np.array([[j for j in range(n) if j not in set(S)] for S in locked])
        J_H = J[:, :, healthy]  # (C, m, F_k, n - k)
        out[:, cols] = np.linalg.svd(np.moveaxis(J_H, 2, 1), compute_uv=False)[..., m - 1]
    return out


def _masks(task: Task, n: int) -> np.ndarray:
    mask = np.zeros((len(task.fault_sets), n), dtype=bool)
    for f, S in enumerate(task.fault_sets):
        mask[f, list(S)] = True
    return mask


def _mappings(J, qd, members, mask):
    """``closed_form_batch`` of the flat members ``(config, fault)``, in sub-batches.

    Returns jump (M, m), jump_norm (M,), qd_after (M, n), rank (M,) and ``||b||`` (M,).
    """
    c, f = members
    m, n = J.shape[1:]
    jump, norm = np.empty((c.size, m)), np.empty(c.size)
    after, rank, b = np.empty((c.size, n)), np.empty(c.size, dtype=int), np.empty(c.size)
    for s in range(0, c.size, SUBBATCH):
        part = slice(s, s + SUBBATCH)
        res = closed_form_batch(J[c[part]], qd[c[part]], mask[f[part]])
        jump[part], norm[part], after[part] = res.jump, res.jump_norm, res.qd_after
        rank[part], b[part] = res.rank, np.linalg.norm(res.lost_contribution, axis=1)
    return jump, norm, after, rank, b


def evaluate(arm, q: np.ndarray, task: Task) -> dict[str, np.ndarray]:
    """Every array of ``task.outputs()`` (and ``position``) for the configurations ``q`` (C, n).

    ``task`` must come from :meth:`Task.checked`. Values on a singular ``J``
    (where relative manipulability is undefined) are NaN.
    """
    check_arm(arm)
    if not isinstance(task, Task):
        raise InputError(f"task must be a Task (Task(...).checked(arm)), got {brief(task)}")
    q = as_float_array(q, "q", ndim=2)
    if q.shape[1] != arm.n:
        raise ShapeError(f"q must have shape (C, {arm.n}) for an arm of {arm.n} joints, got {q.shape}")
    position, J = _positions_and_jacobians(arm, q, task)
    m = J.shape[1]
    diag, Z = null_space_qr(J)
    manip = np.prod(np.abs(diag), axis=1)
    fro = np.sqrt(np.einsum("cij,cij->c", J, J))
    # sigma_m = det / (sigma_1 ... sigma_(m-1)) and, by the AM-GM inequality on the squares,
    # sigma_1 ... sigma_(m-1) <= (||J||_F^2 / (m - 1))^((m-1)/2): with sigma_1 <= ||J||_F, a lower
    # bound on 1 / cond(J).
    inv_cond = manip / (fro * (fro / np.sqrt(max(m - 1, 1))) ** (m - 1))
    singular = ~(inv_cond > m * np.finfo(float).eps)
    rel = _relative(Z, task)
    out: dict[str, np.ndarray] = {"position": position}
    want = set(task.measures)
    if "relative_manipulability" in want:
        out["relative_manipulability"] = rel
    if "manipulability" in want:
        out["manipulability"] = manip
        out["post_manipulability"] = manip[:, None] * rel
    if "dexterity" in want:
        out["dexterity"] = _dexterity(J, task)
    if want & {"jump", "velocity_limits"}:
        full_rank = (rel * inv_cond[:, None] > CERTIFY) & ~singular[:, None]
        out.update(_jump_and_limits(J, singular, full_rank, task, fro))
    for name, _, _ in task.outputs():
        if out[name].dtype == float:
            out[name][singular] = np.nan
    return out


def _directions(task: Task, m: int) -> np.ndarray:
    """Unit task velocities whose mappings are computed: the nominal one, or the m axes."""
    return np.eye(m) if task.direction is None else np.asarray(task.direction)[None, :]


def _pinv(J, singular):
    """``pinv(J) = Q_1 R_1^-T`` from ``J^T = Q_1 R_1``, shape (C, n, m); meaningless where ``singular``."""
    m = J.shape[1]
    Q1, R1 = np.linalg.qr(np.swapaxes(J, 1, 2))
    return Q1 @ np.linalg.inv(np.swapaxes(R1, 1, 2) + singular[:, None, None] * np.eye(m))


def _jump_and_limits(J, singular, full_rank, task: Task, fro) -> dict[str, np.ndarray]:
    C, m, n = J.shape
    F = len(task.fault_sets)
    mask = _masks(task, n)
    dirs = _directions(task, m)
    want = set(task.measures)
    out: dict[str, np.ndarray] = {}
    # Mappings are needed for every member when limits are checked, else only off the certified ones.
    todo = np.ones((C, F), dtype=bool) if "velocity_limits" in want else ~full_rank
    members = np.nonzero(todo)
    if "velocity_limits" not in want and members[0].size == 0:
        return {"jump_norm": np.zeros((C, F)), "zero_jump": np.ones((C, F), dtype=bool)}
    # Only the configurations with members are resolved; ``local`` renumbers the members to them.
    configs, local_c = np.unique(members[0], return_inverse=True)
    local = (local_c, members[1])
    J_m, fro_m = J[configs], fro[configs]
    pinv = _pinv(J_m, singular[configs])
    # jumps[:, :, i] and after[:, :, i]: the mapping of the unit task velocity dirs[i].
    size = local_c.size
    jumps, after = np.zeros((size, m, dirs.shape[0])), np.zeros((size, n, dirs.shape[0]))
    rank, b_norm = np.full(size, m), np.zeros(size)
    for i, xd in enumerate(dirs):
        jumps[:, :, i], _, after[:, :, i], rank, b_i = _mappings(J_m, pinv @ xd, local, mask)
        b_norm = np.maximum(b_norm, b_i)
    if "jump" in want:
        # Linear in the task velocity: the norm at unit speed, or the spectral norm over directions.
        unit = np.linalg.norm(jumps[:, :, 0], axis=1) if dirs.shape[0] == 1 else np.linalg.norm(
            jumps, ord=2, axis=(1, 2))
        # closed_form's zero tests are relative to ||J||_F ||qd||; over directions ||qd|| <= ||pinv(J)||_2.
        qd_norm = (np.linalg.norm(pinv @ dirs[0], axis=1) if task.direction is not None
                   else np.linalg.norm(pinv, ord=2, axis=(1, 2)))[local_c]
        tol = ZERO_TOL * np.maximum(fro_m[local_c] * task.speed * qd_norm, np.finfo(float).tiny)
        jump_norm = np.zeros((C, F))
        jump_norm[members] = task.speed * unit
        jump_norm[full_rank] = 0.0
        flag = np.ones((C, F), dtype=bool)
        flag[members] = (rank == m) | (task.speed * b_norm <= tol) | (task.speed * unit <= tol) | full_rank[members]
        out["jump_norm"], out["zero_jump"] = jump_norm, flag
    if "velocity_limits" in want:
        qd_max = np.asarray(task.qd_max)
        # Worst case over unit directions of |K_k xd| is the norm of row k of K.
        rates = np.abs(after[:, :, 0]) if dirs.shape[0] == 1 else np.linalg.norm(after, axis=2)
        with np.errstate(divide="ignore"):
            speed = np.min(np.where(rates > 0, qd_max / np.where(rates > 0, rates, 1.0), np.inf), axis=1)
        max_speed = np.empty((C, F))
        max_speed[members] = speed
        out["max_task_speed"] = max_speed
        out["within_limits"] = max_speed >= task.speed
    return out

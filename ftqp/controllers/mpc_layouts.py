"""The mpc plan as a conic QP, in two layouts: dense (condensed) and staged (OCP structure) (docs/simulation.md).

Both layouts state the same problem (Eq. M1-M5) from one :class:`Horizon`:

- :class:`DenseLayout`: the states are eliminated and the variables are the
  planned velocities ``(v_0, .., v_{N-1})``; any CasADi conic plugin solves it.
- :class:`StagedLayout`: the variables are ordered ``[x_0 u_0 x_1 u_1 .. x_N]``
  with the states ``x_k = (p_k, w_k)`` (position change ``p_k = q_k - q`` and
  the velocity ``w_k = v_{k-1}`` commanded over the previous period) and the
  controls ``u_k = v_k - v_{k-1}`` (velocity increments, ``qdd dt``); the
  constraint rows are the dynamics ``x_{k+1} = A x_k + B u_k`` of every stage
  followed by that stage's general rows, which is the form CasADi's hpipm
  plugin takes (its options ``N``, ``nx``, ``nu``, ``ng``). Every limit is a
  box on a state or a control except the terminal braking rows. Sparse plugins
  (OSQP) also run on it.

A layout's sparsity depends only on ``(N, n_H)`` and its constraint matrix only
on ``dt`` and the braking coefficients, so it is built once per fault and kept;
each step only fills the Hessian blocks, the gradient, the bounds and the
``n_H`` braking coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BIG = 1e8
"""Stand-in for an infinite bound (rad/s, rad): some conic plugins reject inf."""


@dataclass
class Horizon:
    """The plan's data at one step, shared by the layouts (docs/simulation.md, Eq. M2-M5).

    Attributes
    ----------
    blocks : numpy.ndarray, shape (N, n_H, n_H)
        Hessian of stage k's cost in ``v_k`` (the ``H`` of ``1/2 v'Hv + g'v``).
    grads : numpy.ndarray, shape (N, n_H)
        Gradient of stage k's cost in ``v_k``.
    lbv, ubv : numpy.ndarray, shape (N, n_H)
        Velocity bounds (rad/s): step 0 from ``ftqp.Limits`` (Eq. M3), the others ``+-qd_max`` (Eq. M4).
    reach : numpy.ndarray, shape (n_H,)
        ``qdd_max dt`` (rad/s), the largest velocity change per step after step 0 (Eq. M4).
    lo, hi : numpy.ndarray, shape (n_H,)
        Position range relative to the current configuration, ``q_min - q`` and ``q_max - q`` (rad).
    margin : numpy.ndarray, shape (m, n_H)
        ``b_i`` (rad), what terminal row i keeps free of the range (Eq. M5).
    brake : numpy.ndarray, shape (m, n_H)
        ``s_i`` (s), the slope of terminal row i: ``q_min + b_i <= q_N + s_i v_{N-1} <= q_max - b_i`` (Eq. M5).
    has_stop : numpy.ndarray of bool, shape (n_H,)
        Joints with finite velocity and acceleration limits (the others have no terminal row bound).
    v_prev : numpy.ndarray, shape (n_H,)
        The velocity commanded over the previous step (rad/s).
    dt : float
        Control period (s).
    tracked : numpy.ndarray of bool, shape (n_H,), or None
        Joints whose position rows (M4, M5) some plan within the velocity and acceleration bounds can reach;
        the others' are inactive for every plan, and the staged layout leaves their positions out (None: all).
    """

    blocks: np.ndarray
    grads: np.ndarray
    lbv: np.ndarray
    ubv: np.ndarray
    reach: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    margin: np.ndarray
    brake: np.ndarray
    has_stop: np.ndarray
    v_prev: np.ndarray
    dt: float
    tracked: np.ndarray | None = None

    @property
    def N(self) -> int:
        return self.grads.shape[0]

    @property
    def nh(self) -> int:
        return self.grads.shape[1]

    @property
    def tracked_joints(self) -> tuple[int, ...]:
        """Indices (into the healthy joints) of :attr:`tracked`."""
        return tuple(range(self.nh)) if self.tracked is None else tuple(np.flatnonzero(self.tracked).tolist())


@dataclass
class ConicData:
    """A QP ``min 1/2 x'Hx + g'x, lbx <= x <= ubx, lba <= A x <= uba``: CasADi's H and A, numpy's vectors.

    ``A_sparse`` is A as a ``scipy.sparse.csc_matrix`` (the same numbers), to check an answer.
    """

    H: object
    g: np.ndarray
    A: object
    A_sparse: object
    lba: np.ndarray
    uba: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray

    def excess(self, x: np.ndarray) -> float:
        """Largest violation of a bound or a row by ``x`` (rad/s or rad)."""
        ax = self.A_sparse @ x
        return max(float(np.max(self.lbx - x, initial=0)), float(np.max(x - self.ubx, initial=0)),
                   float(np.max(self.lba - ax, initial=0)), float(np.max(ax - self.uba, initial=0)))


def _finite(v: np.ndarray) -> np.ndarray:
    return np.clip(v, -BIG, BIG)


class _Layout:
    """What both layouts share: the sparsity, the matrix values, the CasADi matrices.

    ``A`` is built with a placeholder 1 where the terminal rows multiply ``v_{N-1}`` (rows ``brake_rows``,
    columns ``brake_cols``, in the order of ``Horizon.brake.ravel()``); :meth:`matrices` writes the braking
    slopes there (Eq. M5).
    """

    name = ""

    def __init__(self, N: int, nh: int, A: np.ndarray, sp_h, brake_rows: np.ndarray, brake_cols: np.ndarray):
        import casadi as ca
        from scipy import sparse

        self.N, self.nh = N, nh
        csc = sparse.csc_matrix(A)
        csc.sort_indices()  # CasADi's order: column by column, rows ascending
        self._csc = csc
        rows = csc.indices
        cols = np.repeat(np.arange(csc.shape[1]), np.diff(csc.indptr))
        self.sp_a = ca.Sparsity.triplet(A.shape[0], A.shape[1], rows.tolist(), cols.tolist())
        position = {(int(r), int(c)): k for k, (r, c) in enumerate(zip(rows, cols, strict=True))}
        self._brake = np.array([position[int(r), int(c)] for r, c in zip(brake_rows, brake_cols, strict=True)],
                               dtype=int)
        self.sp_h = sp_h

    @property
    def nx(self) -> int:
        return self._csc.shape[1]

    def matrices(self, brake: np.ndarray):
        """A with the braking slopes ``brake``: CasADi's and scipy's (kept while the slopes stay the same)."""
        import casadi as ca
        from scipy import sparse

        key = brake.tobytes()
        if getattr(self, "_key", None) != key:
            values = self._csc.data.copy()
            values[self._brake] = brake.ravel()
            self._matrices = ca.DM(self.sp_a, values), sparse.csc_matrix(
                (values, self._csc.indices, self._csc.indptr), shape=self._csc.shape)
            self._key = key
        return self._matrices

    def _hessian(self, values: np.ndarray):
        import casadi as ca

        return ca.DM(self.sp_h, values)


class DenseLayout(_Layout):
    """Variables ``(v_0, .., v_{N-1})``; rows: acceleration, position, terminal braking (Eq. M3-M5)."""

    name = "dense"

    def __init__(self, N: int, nh: int, dt: float, chords: int):
        eye = np.eye(nh)
        acc = np.zeros(((N - 1) * nh, N * nh))  # Eq. M4: v_k - v_{k-1}, k >= 1
        for k in range(1, N):
            acc[(k - 1) * nh:k * nh, (k - 1) * nh:(k + 1) * nh] = np.hstack([-eye, eye])
        pos = dt * np.kron(np.tril(np.ones((N, N))), eye)[nh:]  # Eq. M4: q_{k+1} - q, k >= 1
        term = dt * np.kron(np.ones((1, N)), eye)  # Eq. M5: q_N - q + s_i v_{N-1}, one row group per chord i
        term[:, (N - 1) * nh:] += np.eye(nh)  # placeholder for s_i
        import casadi as ca

        A = np.vstack([acc, pos, *[term] * chords])
        j = np.arange(chords * nh)
        super().__init__(N, nh, A, ca.Sparsity.dense(N * nh, N * nh), A.shape[0] - chords * nh + j,
                         (N - 1) * nh + j % nh)

    def data(self, hz: Horizon, guess: np.ndarray) -> ConicData:
        N, nh = self.N, self.nh
        H = np.zeros((N * nh, N * nh))
        for k in range(N):
            H[k * nh:(k + 1) * nh, k * nh:(k + 1) * nh] = hz.blocks[k]
        term_lo = np.where(hz.has_stop, hz.lo + hz.margin, -np.inf).ravel()
        term_hi = np.where(hz.has_stop, hz.hi - hz.margin, np.inf).ravel()
        lba = np.concatenate([np.tile(-hz.reach, N - 1), np.tile(hz.lo, N - 1), term_lo])
        uba = np.concatenate([np.tile(hz.reach, N - 1), np.tile(hz.hi, N - 1), term_hi])
        lbx, ubx = hz.lbv.ravel(), hz.ubv.ravel()
        return ConicData(self._hessian(H.ravel()), hz.grads.ravel(), *self.matrices(hz.brake), _finite(lba),
                         _finite(uba), _finite(lbx), _finite(ubx), np.clip(guess.ravel(), lbx, ubx))

    def velocities(self, x: np.ndarray) -> np.ndarray:
        return x.reshape(self.N, self.nh)


class StagedLayout(_Layout):
    """Variables ``[u_0 x_1 u_1 .. x_{N-1} u_{N-1} x_N]``, ``x_k = (p_k, w_k)``, ``u_k = v_k - v_{k-1}``.

    ``w_k = v_{k-1}`` is the velocity commanded over the previous period and ``p_k = (q_k - q)_T`` the position
    change of the *tracked* joints ``T`` only, those whose range the plan can reach (``Horizon.tracked``): the
    others' position rows can bind no plan and their positions are left out of the states. The known start
    ``x_0 = (0, v_prev)`` is eliminated (stage 0 has no state): ``p_1 = dt (v_prev + u_0)_T``,
    ``w_1 = v_prev + u_0``, then ``p_{k+1} = p_k + dt (w_k + u_k)_T``, ``w_{k+1} = w_k + u_k``. Boxes: ``u_0``
    within step 0's bounds minus ``v_prev`` (Eq. M3); ``|u_k| <= qdd_max dt`` and ``|w_{k+1}| <= qd_max`` for
    ``k >= 1``; ``p_k`` in range for ``k >= 2`` (Eq. M4). One general row group per braking chord, at stage N:
    ``p_N + s_i w_N`` in range, tracked joints (Eq. M5). The cost of ``v_k`` sits on ``w_{k+1}``.
    """

    name = "staged"

    def __init__(self, N: int, nh: int, dt: float, chords: int, tracked: tuple[int, ...] | None = None):
        tracked = tuple(range(nh)) if tracked is None else tuple(int(j) for j in tracked)
        nt = len(tracked)
        ns = nt + nh
        n = N * (ns + nh)
        A = np.zeros((N * ns + chords * nt, n))
        eye, sel = np.eye(nh), np.eye(nh)[list(tracked)]  # sel @ v = v_T
        for k in range(N):
            r, u = k * ns, self._stage(k, nt, nh) + (ns if k else 0)
            x1 = self._stage(k + 1, nt, nh)
            if k:
                x = self._stage(k, nt, nh)
                A[r:r + nt, x:x + nt] = np.eye(nt)  # p_k
                A[r:r + nt, x + nt:x + ns] = dt * sel  # dt w_k
                A[r + nt:r + ns, x + nt:x + ns] = eye  # w_k
            A[r:r + nt, u:u + nh] = dt * sel  # dt u_k
            A[r:r + nt, x1:x1 + nt] = -np.eye(nt)  # -p_{k+1}
            A[r + nt:r + ns, u:u + nh] = eye  # u_k
            A[r + nt:r + ns, x1 + nt:x1 + ns] = -eye  # -w_{k+1}
        xN = self._stage(N, nt, nh)
        for i in range(chords):  # Eq. M5: p_N + s_i w_N, one row group per chord i
            r = N * ns + i * nt
            A[r:r + nt, xN:xN + nt] = np.eye(nt)
            A[r:r + nt, xN + nt:xN + ns] = sel  # placeholder for s_i
        import casadi as ca

        # Hessian pattern: a dense block on each w_k, k = 1..N, in CasADi's column-major order (a symmetric
        # block's values are then its row-major ravel).
        cols, rows = np.divmod(np.arange(nh * nh), nh)
        w0 = np.array([self._stage(k, nt, nh) + nt for k in range(1, N + 1)])
        h_rows = (w0[:, None] + rows[None, :]).ravel()
        h_cols = (w0[:, None] + cols[None, :]).ravel()
        j = np.arange(chords * nt)
        t = np.array(tracked, dtype=int)
        super().__init__(N, nh, A, ca.Sparsity.triplet(n, n, h_rows.tolist(), h_cols.tolist()), N * ns + j,
                         xN + nt + t[j % nt] if nt else j)
        self.tracked = tracked
        self.options = {"N": N, "nx": [0] + [ns] * N, "nu": [nh] * N + [0], "ng": [0] * N + [chords * nt]}
        self._w = w0[:, None] + np.arange(nh)[None, :]  # index of w_k, k = 1..N
        self._p = w0[:, None] - nt + np.arange(nt)[None, :]  # index of p_k, k = 1..N
        self._u = np.array([0] + [self._stage(k, nt, nh) + ns for k in range(1, N)])[:, None] + np.arange(nh)
        self._gap = N * ns

    @staticmethod
    def _stage(k: int, nt: int, nh: int) -> int:
        """Index of stage k's first variable (stage 0 holds only ``u_0``)."""
        return 0 if k == 0 else nh + (k - 1) * (2 * nh + nt)

    def matrices(self, brake: np.ndarray):
        return super().matrices(brake[:, list(self.tracked)])

    def data(self, hz: Horizon, guess: np.ndarray) -> ConicData:
        nh, t = self.nh, list(self.tracked)
        nt = len(t)
        lbx, ubx = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        g = np.zeros(self.nx)
        g[self._w] = hz.grads
        lbx[self._u[0]], ubx[self._u[0]] = hz.lbv[0] - hz.v_prev, hz.ubv[0] - hz.v_prev
        lbx[self._u[1:]], ubx[self._u[1:]] = -hz.reach, hz.reach
        lbx[self._w], ubx[self._w] = hz.lbv, hz.ubv
        lbx[self._p[1:]], ubx[self._p[1:]] = hz.lo[t], hz.hi[t]
        gap = np.zeros(self._gap)
        gap[:nt] = -hz.dt * hz.v_prev[t]  # stage 0: dt u_0 - p_1 = -dt v_prev, u_0 - w_1 = -v_prev
        gap[nt:nt + nh] = -hz.v_prev
        stop = hz.has_stop[t]
        lba = np.concatenate([gap, np.where(stop, hz.lo[t] + hz.margin[:, t], -np.inf).ravel()])
        uba = np.concatenate([gap, np.where(stop, hz.hi[t] - hz.margin[:, t], np.inf).ravel()])
        return ConicData(self._hessian(hz.blocks.ravel()), g, *self.matrices(hz.brake), _finite(lba),
                         _finite(uba), _finite(lbx), _finite(ubx), self._states(hz, guess))

    def _states(self, hz: Horizon, v: np.ndarray) -> np.ndarray:
        """The variables of the plan ``v`` (N, n_H): positions, previous velocities and increments."""
        x = np.zeros(self.nx)
        x[self._w] = v  # w_k = v_{k-1}, k = 1..N
        x[self._p] = hz.dt * np.cumsum(v, axis=0)[:, list(self.tracked)]
        x[self._u] = np.diff(np.vstack([hz.v_prev, v]), axis=0)
        return x

    def velocities(self, x: np.ndarray) -> np.ndarray:
        return x[self._w]


LAYOUTS = {"dense": DenseLayout, "staged": StagedLayout}
"""The layouts by name (``MPCController(layout=...)``)."""


def reachable(lb0, ub0, reach, qd_max, a, has_stop, lo, hi, N: int, dt: float) -> np.ndarray:
    """Joints whose position rows (M4, M5) a plan within the velocity and acceleration bounds can reach.

    The plan is at most ``s_k = min(qd_max, s_0 + k qdd_max dt)`` fast at step k (``s_0`` step 0's bound), so
    ``|q_N - q| <= dt sum_k s_k``; every braking row (M5) is at most the braking travel ``T(s_{N-1})``
    at ``|v_{N-1}| <= s_{N-1}`` (each chord of the convex ``T``, extended beyond its interval, lies below it).
    A joint farther than their sum from both ends of its range cannot meet either row.
    """
    steps = np.arange(N)[:, None]
    gain = np.where(steps > 0, steps * np.where(steps > 0, reach[None], 0.0), 0.0)  # no inf * 0
    speed = np.minimum(np.maximum(np.abs(lb0), np.abs(ub0))[None] + gain, qd_max)
    travel = dt * speed.sum(axis=0)
    last = speed[-1]
    with np.errstate(invalid="ignore"):
        stop = np.where(has_stop, last**2 / (2 * a) + last * dt / 2 + a * dt**2 / 8, 0.0)
    room = np.minimum(hi, -lo)
    return ~(travel + stop < room * (1 - 1e-9))


__all__ = ["BIG", "LAYOUTS", "ConicData", "DenseLayout", "Horizon", "StagedLayout", "reachable"]

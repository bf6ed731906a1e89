"""ftqp's certificate (:mod:`ftqp.qp.activeset`) for a stack of problems at once, and the face solves it needs.

The scalar certificate, :func:`ftqp.qp.activeset._stage1` and ``_stage2``,
decides for one problem whether a point on a face of the box is the
lexicographic optimum, or which held joint to release. :func:`check` makes
the same decision, with the same formulas and tolerances, for ``C``
problems at once: every array carries the members along its first axis.

Conventions (normalised units, :mod:`ftqp.qp.scaling`): the problems share
``m`` task rows and ``n`` joints; ``J`` is ``(C, m, n)`` with the locked
joints' columns zeroed, ``healthy`` ``(C, n)`` marks the others, and
``act`` ``(C, n)`` holds -1 / +1 on the joints held at their lower / upper
bound, 0 elsewhere (locked joints included). Zeroing a column instead of
deleting it changes nothing: ``pinv`` of a matrix with zero columns has zero
rows there and ``pinv(J_F)`` elsewhere (:mod:`ftqp.batch`).

One case stays with the scalar code: a weakly active joint whose stage-2
multiplier has the wrong sign for the least-norm ``nu`` on a face that
leaves ``nu`` free, where the scalar certificate solves a linear program.
:func:`check` reports such members as undecided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .activeset import DUAL_RTOL
from .linalg import GRAM_COND_LIMIT

_EPS = np.finfo(float).eps


def default_rtol(m: int, h: np.ndarray) -> np.ndarray:
    """:func:`ftqp.closed_form.default_rtol` per member: ``max(m, h) * eps``."""
    return np.maximum(m, h) * _EPS


@dataclass
class Members:
    """The normalised data of ``C`` problems and the per-member constants their checks share.

    As :class:`ftqp.qp.activeset._Problem`: ``scale = ||J_H||_F``, ``b_norm = ||b||``,
    ``rank_tol = default_rtol(m, h) scale`` and ``noise = 64 default_rtol(m, h)``,
    each of shape (C,); ``pinned`` (C, n) marks healthy joints whose interval is a point.
    """

    J: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    healthy: np.ndarray
    scale: np.ndarray
    b_norm: np.ndarray
    rank_tol: np.ndarray
    noise: np.ndarray
    pinned: np.ndarray
    negligible: np.ndarray

    @classmethod
    def of(cls, J, b, lb, ub, healthy, scale, b_norm) -> Members:
        h = np.count_nonzero(healthy, axis=1)
        rtol = default_rtol(J.shape[1], h)
        rank_tol = rtol * scale
        negligible = healthy & (np.sqrt(np.einsum("cmn,cmn->cn", J, J)) <= rank_tol[:, None])
        return cls(J, b, lb, ub, healthy, scale, b_norm, rank_tol, 64.0 * rtol, (lb == ub) & healthy, negligible)

    def take(self, rows: np.ndarray) -> Members:
        """The members ``rows`` (an index or boolean array)."""
        return Members(*(getattr(self, f)[rows] for f in self.__dataclass_fields__))


def _cond_ok(tr: np.ndarray, det: np.ndarray, p: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """:func:`ftqp.qp.linalg._well_conditioned` per member, from the trace and determinant of a p x p Gram matrix."""
    ok = (det > 0.0) & (tr > 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = np.maximum(p - 1, 1)
        log_bound = np.log(tr) + (p - 1) * np.log(tr / q) - np.log(np.where(ok, det, 1.0))
        lower = np.where(p == 1, tr, tr / (p * np.exp(np.minimum(log_bound, 700.0))))
    return ok & (lower * GRAM_COND_LIMIT > np.maximum(tr, scale * scale))


class FaceStack:
    """``pinv(J_F)`` of ``C`` faces, as explicit ``(C, n, m)`` matrices, zero on the rows of non-free joints.

    As :class:`ftqp.qp.linalg.Face`: a face of ``k >= m`` free columns whose
    Gram matrix ``J_F J_F^T`` passes the conditioning test takes the right
    inverse ``J_F^T G^{-1}``; a face of ``k < m`` columns, ``G^{-1} J_F^T``
    with ``G = J_F^T J_F`` (on the zero-padded columns, the identity keeps
    the ``n x n`` matrix invertible); the others the SVD, with ranks decided
    relative to ``max(sigma_max, scale)``. Solves are refined once.
    """

    def __init__(self, J: np.ndarray, free: np.ndarray, scale: np.ndarray):
        C, m, n = J.shape
        self.Jz = Jz = J * free[:, None, :]
        k = np.count_nonzero(free, axis=1)
        self.pinv = pinv = np.zeros((C, n, m))
        self.rank = np.zeros(C, dtype=int)
        done = k == 0
        fat = np.flatnonzero((k >= m) & ~done)
        if fat.size:
            G = Jz[fat] @ Jz[fat].transpose(0, 2, 1)
            ok = _cond_ok(np.trace(G, axis1=1, axis2=2), np.linalg.det(G), np.full(fat.size, m), scale[fat])
            good = fat[ok]
            if good.size:
                pinv[good] = Jz[good].transpose(0, 2, 1) @ np.linalg.inv(G[ok])
                self.rank[good] = m
                done[good] = True
        skinny = np.flatnonzero((k < m) & ~done)
        if skinny.size:
            Js = Jz[skinny]
            M = Js.transpose(0, 2, 1) @ Js
            pad = ~free[skinny]
            M[:, np.arange(n), np.arange(n)] += pad
            tr = np.trace(M, axis1=1, axis2=2) - np.count_nonzero(pad, axis=1)
            ok = _cond_ok(tr, np.linalg.det(M), k[skinny], scale[skinny])
            good = skinny[ok]
            if good.size:
                pinv[good] = np.linalg.inv(M[ok]) @ Js[ok].transpose(0, 2, 1)
                self.rank[good] = k[good]
                done[good] = True
        rest = np.flatnonzero(~done)
        if rest.size:
            self._svd(rest, m, k[rest], scale[rest], free[rest])
        self.full_row_rank = self.rank == m

    def _svd(self, rest: np.ndarray, m: int, k: np.ndarray, scale: np.ndarray, free: np.ndarray) -> None:
        U, s, Vt = np.linalg.svd(self.Jz[rest], full_matrices=False)
        tol = default_rtol(m, k) * np.maximum(s[:, 0], scale)
        keep = s > tol[:, None]
        inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        pinv = (Vt.transpose(0, 2, 1) * inv_s[:, None, :]) @ U.transpose(0, 2, 1)
        self.pinv[rest] = pinv * free[:, :, None]
        self.rank[rest] = np.count_nonzero(keep, axis=1)

    def solve(self, r: np.ndarray) -> np.ndarray:
        """``pinv(J_F) r`` per member, refined once: ``r`` (C, m) -> (C, n), or (C, m, p) -> (C, n, p)."""
        vec = r.ndim == 2
        R = r[:, :, None] if vec else r
        u = self.pinv @ R
        u += self.pinv @ (R - self.Jz @ u)
        return u[:, :, 0] if vec else u

    def dual(self, v: np.ndarray) -> np.ndarray:
        """The least-norm ``nu`` with ``J_F^T nu = v``, ``pinv(J_F)^T v`` per member: (C, n) -> (C, m)."""
        return np.einsum("cnm,cn->cm", self.pinv, v)

    def take(self, rows: np.ndarray) -> FaceStack:
        out = object.__new__(FaceStack)
        out.Jz, out.pinv, out.rank, out.full_row_rank = (self.Jz[rows], self.pinv[rows], self.rank[rows],
                                                          self.full_row_rank[rows])
        return out


@dataclass
class Decision:
    """What :func:`check` decided for each member (arrays of shape (C,)).

    Attributes
    ----------
    release : numpy.ndarray of int
        The held joint to release, -1 for none.
    certified : numpy.ndarray of bool
        No release and not undecided: the point is the certified optimum.
    undecided : numpy.ndarray of bool
        The scalar certificate's linear program is needed (see the module docstring).
    violation : numpy.ndarray
        Largest normalised wrong-sign multiplier over its tolerance (as ``Certified.dual_violation``).
    """

    release: np.ndarray
    certified: np.ndarray
    undecided: np.ndarray
    violation: np.ndarray


def _compensation(face: FaceStack, mem: Members, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P = pinv(J_F) J`` (C, n, n; column i is ``p_i``) and ``d_i = ||j_i - J_F p_i||`` (C, n)."""
    P = face.solve(mem.J)
    D = mem.J - face.Jz @ P
    d = np.sqrt(np.einsum("cmn,cmn->cn", D, D))
    d[face.full_row_rank] = 0.0
    return P, d


def _argmax_release(wrong: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    worst = wrong.max(axis=1)
    release = np.where(worst > tol, np.argmax(wrong, axis=1), -1)
    return release, worst / tol


def _stage1(mem: Members, face: FaceStack, x, act, w, held, frozen):
    """:func:`ftqp.qp.activeset._stage1` per member: ``(release, strong, P, d, violation)``.

    ``P`` and ``d`` are computed for every member here (the scalar code computes them only past its two
    shortcuts; the decisions are the same).
    """
    free = mem.healthy & ~held
    g = np.einsum("cmn,cm->cn", mem.J, w)
    u_max = np.abs(x).max(axis=1)
    tol1 = np.maximum(DUAL_RTOL * mem.b_norm + mem.noise * mem.scale * u_max, 1e-300)
    w_norm = np.sqrt(np.einsum("cm,cm->c", w, w))
    quiet = (w_norm <= tol1) | ~held.any(axis=1)
    signed = np.where(held, act * g, -np.inf).max(axis=1)
    all_strong = ~quiet & (signed < -np.maximum(tol1 * mem.scale, mem.rank_tol * w_norm) * 4.0)
    P, d = _compensation(face, mem, free)
    reduced = g - np.einsum("cjn,cj->cn", P, np.where(free, g, 0.0))
    independent = held & (d > mem.rank_tol[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(independent, reduced / np.where(independent, d, 1.0), 0.0)
    wrong = np.maximum(act * mu, 0.0)
    wrong[~held | frozen | mem.pinned] = 0.0
    release, violation = _argmax_release(wrong, tol1)
    strong = independent & (act * mu < -tol1[:, None])
    decided = quiet | all_strong
    release[decided] = -1
    violation[decided] = 0.0
    strong[quiet] = False
    strong[all_strong] = held[all_strong]
    return release, strong, P, d, violation


def _stage2(mem: Members, face: FaceStack, x, act, held, strong, P, d, frozen):
    """:func:`ftqp.qp.activeset._stage2` per member: ``(release, undecided, violation)``."""
    free = mem.healthy & ~held
    u_F = np.where(free, x, 0.0)
    nu = -face.dual(u_F)
    strong = strong | frozen | mem.pinned
    weak = held & ~strong
    z = -(x + np.einsum("cmn,cm->cn", mem.J, nu))
    tol2 = DUAL_RTOL * (1.0 + np.abs(x).max(axis=1))
    wrong = np.where(weak, np.maximum(-act * z, 0.0), 0.0)
    again = wrong.max(axis=1) > tol2
    undecided = np.zeros(x.shape[0], dtype=bool)
    if again.any():
        # Measured along the feasible direction (e_i - p_i), in the stable form -(u_A - P^T u_F).
        Pa, wa = P[again], weak[again]
        z_a = -(x[again] - np.einsum("cjn,cj->cn", Pa, u_F[again]))
        norm = np.sqrt(1.0 + np.einsum("cjn,cjn->cn", Pa, Pa))
        wrong[again] = np.where(wa, np.maximum(-act[again] * z_a, 0.0) / norm, 0.0)
        lp = (wrong[again].max(axis=1) > tol2[again]) & np.any(wa & (d[again] > mem.rank_tol[again, None]), axis=1)
        undecided[again] = lp
    release, violation = _argmax_release(wrong, tol2)
    return release, undecided, violation


def check(mem: Members, face: FaceStack, x: np.ndarray, act: np.ndarray, frozen: np.ndarray) -> Decision:
    """The certificate of ``x`` on the faces of ``act`` (``x`` their optima, inside the box), per member.

    ``frozen`` (C, n): joints whose multiplier is ignored (released and stopped at once by their bound;
    :func:`ftqp.qp.activeset.solve`).
    """
    held = act != 0
    w = np.einsum("cmn,cn->cm", mem.J, x) - mem.b
    release1, strong, P, d, violation1 = _stage1(mem, face, x, act, w, held, frozen)
    release2, undecided, violation2 = _stage2(mem, face, x, act, held, strong, P, d, frozen)
    first = release1 >= 0
    release = np.where(first, release1, release2)
    undecided &= ~first
    certified = (release < 0) & ~undecided
    return Decision(release, certified, undecided, np.where(first, violation1, np.maximum(violation1, violation2)))


__all__ = ["Decision", "FaceStack", "Members", "check"]

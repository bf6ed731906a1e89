"""Figures of a run (matplotlib, PNG and SVG).

- :func:`plot_joint_angles`: joint angles of the healthy and the faulty arm
  (the paper's Fig. 3 and 4).
- :func:`plot_ee_velocity`: end-effector velocity of both arms, their
  difference and the conditioning of the reduced Jacobian (Fig. 6).
- :func:`plot_snapshots`: the arm at several times, healthy beside faulty
  (Fig. 5): 3-D for spatial arms, 2-D for planar ones.
- :func:`plot_joint_velocities`: joint velocities with the velocity limits.
- :func:`plot_comparison`: several controllers on the same scenario.

Joints are numbered 1..n in every label, as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import MissingExtraError

try:
    from matplotlib import colormaps
    from matplotlib.figure import Figure
except ImportError as exc:  # the sim extra: a typed error that names it, not numpy's or matplotlib's
    raise MissingExtraError(f"ftqp.simulation.plots needs matplotlib, the sim extra (pip install \"ftqp[sim]\"): "
                            f"{exc}") from None

from .._output import atomic_savefig, output_dir, staged_files
from .results import SimulationResult

HEALTHY = "#1f77b4"
FAULTY = "#d62728"
LIMIT = "#555555"


def _subplots(rows, cols, *, figsize, **kwargs):
    """``pyplot.subplots`` without pyplot: a bare Figure leaves the process's matplotlib backend alone."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(rows, cols, **kwargs)


FAULT_STYLES = (":", "-.", (0, (5, 2)), (0, (1, 3)))
"""Line styles of the fault instants: one per fault, so that each has its own legend entry."""


def _fault_lines(ax, res: SimulationResult, label: bool = True) -> None:
    for i, lock in enumerate(res.faults):
        ax.axvline(lock.time, color="k", lw=0.9, ls=FAULT_STYLES[i % len(FAULT_STYLES)],
                   label=f"joint {lock.joint + 1} locks ({lock.time:g} s)" if label else None)


def _legend_outside(ax, **kwargs) -> None:
    """The legend right of the axes, where it covers no curve."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, **kwargs)


def _clip_spikes(ax, values: np.ndarray, reference: np.ndarray, t: np.ndarray, unit: str) -> None:
    """Clip the y range when a few samples dwarf the rest, and say so on the plot.

    The range keeps every sample of ``reference`` and the 99.5th percentile of
    ``|values|``; samples beyond it are clipped, and the largest is named.
    """
    finite = np.abs(values[np.isfinite(values)])
    if finite.size == 0:
        return
    keep = max(float(np.nanmax(np.abs(reference), initial=0.0)), float(np.percentile(finite, 99.5)))
    worst = float(finite.max())
    if keep <= 0 or worst <= 3 * keep:
        return
    ax.set_ylim(-1.3 * keep, 1.3 * keep)
    k = np.unravel_index(int(np.nanargmax(np.abs(values))), values.shape)
    ax.text(0.01, 0.02, f"clipped: the faulty arm reaches {values[k]:.3g} {unit} at {t[k[0]]:g} s",
            transform=ax.transAxes, fontsize=8, color=FAULTY, va="bottom")


def _decimate(res: SimulationResult, max_points: int = 4000) -> np.ndarray:
    """Sample indices for plotting: every sample when few, else evenly spread plus the fault steps."""
    n = res.steps
    if n <= max_points:
        return np.arange(n)
    # Integer arrays throughout: with no fault, an empty list would make the concatenation float.
    steps = np.array([r.step for r in res.fault_records], dtype=int)
    return np.unique(np.concatenate([np.linspace(0, n - 1, max_points).astype(int), steps, np.maximum(steps - 1, 0)]))


def save_figure(fig, stem, formats: Sequence[str] = ("png", "svg"), dpi: int = 110) -> list[Path]:
    """Save ``fig`` as ``stem.png`` / ``stem.svg`` into the existing folder of ``stem``; returns the paths.

    The files are renamed into place together: a failure or Ctrl-C leaves the
    previous ones (or none); an ``OSError`` is an :class:`~ftqp.errors.OutputError`.
    """
    stem = Path(stem)
    names = [f"{stem.name}.{fmt}" for fmt in formats]
    with staged_files(stem.parent, names) as parts:
        for name, fmt in zip(names, formats, strict=True):
            atomic_savefig(fig, parts[name], format=fmt, dpi=dpi)
    return [stem.parent / name for name in names]


def _locks_text(res: SimulationResult) -> str:
    return ", ".join(f"joint {f.joint + 1} locks at {f.time:g} s" for f in res.faults) or "no fault"


def _title(res: SimulationResult) -> str:
    faults = _locks_text(res)
    nominal = "joint reference fed forward" if res.nominal == "joint" else "resolved rate"
    feedback = f", feedback K = {res.feedback:g}/s" if res.feedback else ""
    return f"{res.arm.name or 'arm'}: {faults}; controller {res.controller} ({nominal}{feedback})"


def plot_joint_angles(res: SimulationResult):
    """Joint angles (deg) of the healthy (solid) and faulty (dashed) arm over time."""
    idx = _decimate(res)
    n = res.arm.n
    cols = 2 if n > 3 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = _subplots(rows, cols, figsize=(9, 1.7 * rows + 0.8), sharex=True, squeeze=False)
    t = res.t[idx]
    for j in range(rows * cols):
        ax = axes.flat[j]
        if j >= n:
            ax.axis("off")
            continue
        ax.plot(t, np.rad2deg(res.q_healthy[idx, j]), color=HEALTHY, lw=1.6, label="healthy")
        ax.plot(t, np.rad2deg(res.q[idx, j]), color=FAULTY, lw=1.4, ls="--", label="faulty")
        _fault_lines(ax, res, label=j == 0)
        ax.set_ylabel(f"q{j + 1} (deg)")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle("Joint angles, healthy vs faulty arm\n" + _title(res), fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def plot_ee_velocity(res: SimulationResult):
    """End-effector velocity of both arms, their difference, and sigma_min of the reduced Jacobian."""
    idx = _decimate(res)
    t = res.t[idx]
    vh, vf = res.xd_actual_healthy, res.xd_actual
    fig, axes = _subplots(3, 1, figsize=(10.5, 8), sharex=True, gridspec_kw={"height_ratios": [2, 1.3, 1]})
    ax = axes[0]
    for i, (axis, style) in enumerate(zip("xyz", ["-", "-", "-"], strict=True)):
        ax.plot(t, vh[idx, i], color=f"C{i}", lw=1.8, ls=style, alpha=0.55, label=f"healthy {axis}")
        ax.plot(t, vf[idx, i], color=f"C{i}", lw=1.0, ls="--", label=f"faulty {axis}")
    _fault_lines(ax, res)
    _clip_spikes(ax, vf[idx], vh[idx], t, "m/s")
    ax.set_ylabel("EE velocity (m/s)")
    _legend_outside(ax)
    ax.grid(alpha=0.3)
    ax.set_title("End-effector velocity (realised over each step)")

    ax = axes[1]
    err = np.linalg.norm(vf - vh, axis=1)
    first = res.fault_records[0].step if res.fault_records else res.steps
    err_plot = np.where(np.arange(res.steps) >= first, err, np.nan)[idx]
    ax.plot(t, err_plot, color=FAULTY, lw=1.2, label="|v_faulty - v_healthy|")
    if np.nanmax(np.abs(err_plot), initial=0) > 0:
        ax.set_yscale("log")
    m = res.metrics
    ax.set_ylabel("velocity difference (m/s)")
    ax.set_title(f"Difference after the fault: max {m.max_velocity_error:.3g} m/s; "
                 f"jump at fault instant {m.max_jump_norm:.2g} m/s", fontsize=9)
    _fault_lines(ax, res, label=False)
    ax.grid(alpha=0.3, which="both")

    ax = axes[2]
    ax.plot(t, res.sigma_min_reduced[idx], color="k", lw=1.2)
    ax.set_yscale("log")
    ax.set_ylabel("σ_min(J_H) (m/rad)")
    ax.set_xlabel("time (s)")
    ax.set_title("Smallest singular value of the faulty arm's reduced Jacobian", fontsize=9)
    _fault_lines(ax, res, label=False)
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(_title(res), fontsize=10)
    fig.tight_layout()
    return fig


def plot_joint_velocities(res: SimulationResult):
    """Joint velocities (rad/s) of both arms, with the velocity limits (grey dashes) when the arm has them."""
    idx = _decimate(res)
    t = res.t[idx]
    n = res.arm.n
    cols = 2 if n > 3 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = _subplots(rows, cols, figsize=(9, 1.7 * rows + 0.8), sharex=True, squeeze=False)
    qd_max = res.arm.qd_max
    for j in range(rows * cols):
        ax = axes.flat[j]
        if j >= n:
            ax.axis("off")
            continue
        ax.plot(t, res.qd_healthy[idx, j], color=HEALTHY, lw=1.6, label="healthy")
        ax.plot(t, res.qd[idx, j], color=FAULTY, lw=1.1, ls="--", label="faulty")
        if qd_max is not None:
            for sign in (1, -1):
                ax.axhline(sign * qd_max[j], color=LIMIT, lw=1.0, ls="-.", label="limit" if sign > 0 else None)
            peak = max(np.abs(res.qd[idx, j]).max(), np.abs(res.qd_healthy[idx, j]).max(), qd_max[j])
            ax.set_ylim(-1.1 * peak, 1.1 * peak)
        _fault_lines(ax, res, label=False)
        ax.set_ylabel(f"qd{j + 1} (rad/s)")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    v = res.metrics
    if not v.violations:
        limits = "the arm stores no limits"
    elif v.limit_violations:
        limits = f"{v.limit_violations} samples break a limit"
    else:
        limits = "every limit kept"
    fig.suptitle(f"Joint velocities; {limits}\n" + _title(res), fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def _is_planar(res: SimulationResult) -> bool:
    """True when no point of either arm moves out of its horizontal plane during the run."""
    step = max(res.steps // 50, 1)
    pts = res.arm.joint_positions(np.concatenate([res.q_healthy[::step], res.q[::step]]))
    return bool(np.ptp(pts[..., 2], axis=0).max() < 1e-9)


def plot_snapshots(res: SimulationResult, times: Sequence[float] | None = None):
    """The arm at several times (Fig. 5), and the end-effector paths up close.

    Left: both arms at each snapshot time, healthy solid and faulty dashed (3-D
    for spatial arms, the x-y plane for planar ones). Right: the reference path
    and both end-effector paths, projected on the two axes along which the
    reference moves most, where a drift of the faulty arm shows.
    """
    T = res.t[-1]
    times = np.linspace(0, T, 7) if times is None else np.asarray(times, dtype=float)
    ks = np.clip(np.round(times / res.dt).astype(int), 0, res.steps - 1)
    planar = _is_planar(res)
    fig = Figure(figsize=(11.5, 5.6))
    cmap = colormaps["viridis"]
    every = max(res.steps // 2000, 1)
    ref, path_h, path_f = res.x_ref[::every], res.x_healthy[::every], res.x[::every]
    ax = fig.add_subplot(1, 2, 1) if planar else fig.add_subplot(1, 2, 1, projection="3d")
    dims = 2 if planar else 3
    pts_h, pts_f = res.arm.joint_positions(res.q_healthy[ks]), res.arm.joint_positions(res.q[ks])
    for i, k in enumerate(ks):
        c = cmap(i / max(len(ks) - 1, 1))
        ax.plot(*pts_h[i][:, :dims].T, "-o", color=c, ms=3, lw=2.2, label=f"t = {res.t[k]:g} s")
        ax.plot(*pts_f[i][:, :dims].T, "--", color=c, lw=1.4)
    ax.plot(*path_h[:, :dims].T, color=HEALTHY, lw=1.6)
    ax.plot(*path_f[:, :dims].T, color=FAULTY, lw=1.2)
    ax.plot(*ref[:, :dims].T, color="k", lw=1.0, ls=(0, (4, 3)), zorder=5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if planar:
        ax.set_aspect("equal")
    else:
        allp = np.concatenate([pts_h.reshape(-1, 3), pts_f.reshape(-1, 3), path_h, path_f])
        mid = (allp.max(0) + allp.min(0)) / 2
        half = (allp.max(0) - allp.min(0)).max() / 2 * 1.05
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_zlabel("z (m)")
        ax.view_init(elev=28, azim=-60)
    ax.set_title("both arms: healthy solid, faulty dashed", fontsize=9)

    # The two axes along which the reference moves most: the path's own plane, seen face on.
    a, b = sorted(np.argsort(np.ptp(res.x_ref, axis=0))[::-1][:2]) if not planar else (0, 1)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(path_h[:, a], path_h[:, b], color=HEALTHY, lw=2.4, alpha=0.7, label="healthy EE path")
    ax2.plot(path_f[:, a], path_f[:, b], color=FAULTY, lw=1.3, label="faulty EE path")
    ax2.plot(ref[:, a], ref[:, b], color="k", lw=1.0, ls=(0, (4, 3)), label="reference path", zorder=5)
    for lock in res.fault_records:
        ax2.plot(res.x[lock.step, a], res.x[lock.step, b], "kx", ms=8, mew=1.5)
        ax2.annotate(f"joint {lock.joint + 1} locks", (res.x[lock.step, a], res.x[lock.step, b]),
                     textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax2.plot(res.x[-1, a], res.x[-1, b], "o", color=FAULTY, ms=5)
    ax2.plot(res.x_ref[-1, a], res.x_ref[-1, b], "o", color="k", ms=5, mfc="none")
    ax2.set_xlabel(f"{'xyz'[a]} (m)")
    ax2.set_ylabel(f"{'xyz'[b]} (m)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.grid(alpha=0.3)
    final = np.linalg.norm(res.x[-1] - res.x_ref[-1]) * 1e3
    ax2.set_title(f"end-effector paths in the {'xyz'[a]}-{'xyz'[b]} plane; the faulty arm ends {final:.3g} mm "
                  "from the goal", fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    fig.legend(handles + h2, labels + l2, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle("Snapshots: " + _title(res), fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return fig


def plot_comparison(results: Sequence[SimulationResult], joints: Sequence[int] | None = None):
    """Several controllers on one scenario: tracking error and the joints that hit their limits.

    Parameters
    ----------
    results : sequence of SimulationResult
        Same scenario, different controllers.
    joints : sequence of int, optional
        0-based joints whose velocities to draw; default the two with the
        largest velocity relative to their limit.
    """
    base = results[0]
    arm = base.arm
    idx = _decimate(base)
    t = base.t[idx]
    if joints is None:
        scale = arm.qd_max if arm.qd_max is not None else np.ones(arm.n)
        peak = np.max([np.abs(r.qd).max(axis=0) / scale for r in results], axis=0)
        joints = list(np.argsort(peak)[::-1][:2])
    fig, axes = _subplots(2 + len(joints), 1, figsize=(11, 2.3 * (2 + len(joints))), sharex=True)
    styles = {"compensate": ("C3", "-"), "qp": ("C2", "-"), "restart": ("C1", "--")}
    for r in results:
        c, ls = styles.get(r.controller, ("C0", "-"))
        name = r.controller
        if r.feedback:
            ls, name = ":", f"{name}, feedback K = {r.feedback:g}/s"
        m = r.metrics
        err = np.linalg.norm(r.xd_actual - r.xd_actual_healthy, axis=1)[idx]
        perr = np.linalg.norm(r.x - r.x_ref, axis=1)[idx] * 1e3
        lab = f"{name}: " + ("no limits stored" if not m.violations else f"{m.limit_violations} limit-breaking samples")
        axes[0].plot(t, err, color=c, ls=ls, lw=1.3, label=lab)
        axes[1].plot(t, perr, color=c, ls=ls, lw=1.3, label=name)
        for a, j in zip(axes[2:], joints, strict=True):
            a.plot(t, r.qd[idx, j], color=c, ls=ls, lw=1.3, label=name)
    axes[0].plot(t, np.zeros_like(t), color=HEALTHY, lw=0.8)
    axes[0].set_ylabel("|v - v_healthy| (m/s)")
    _legend_outside(axes[0])
    axes[0].set_title("End-effector velocity error (realised)", fontsize=9)
    axes[1].set_ylabel("|x - x_ref| (mm)")
    axes[1].set_title("End-effector position error", fontsize=9)
    _legend_outside(axes[1])
    for a, j in zip(axes[2:], joints, strict=True):
        a.plot(t, base.qd_healthy[idx, j], color=HEALTHY, lw=1.0, alpha=0.7, label="healthy arm")
        if arm.qd_max is not None:
            for sign in (1, -1):
                a.axhline(sign * arm.qd_max[j], color=LIMIT, lw=1.0, ls="-.", label="limit" if sign > 0 else None)
        a.set_ylabel(f"qd{j + 1} (rad/s)")
        _legend_outside(a)
        a.set_title(f"Joint {j + 1} velocity", fontsize=9)
    for a in axes:
        _fault_lines(a, base, label=False)
        a.grid(alpha=0.3)
    for lock in base.faults:
        axes[0].text(lock.time, 0.96, f" joint {lock.joint + 1} locks", transform=axes[0].get_xaxis_transform(),
                     fontsize=8, va="top")
    axes[-1].set_xlabel("time (s)")
    faults = _locks_text(base)
    fig.suptitle(f"{arm.name or 'arm'}: controllers compared ({faults})", fontsize=10)
    fig.tight_layout()
    return fig


def save_plots(res: SimulationResult, out_dir, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Draw the four figures of a run into ``out_dir`` (created if missing); returns the written paths.

    The files are renamed into place together: a failure or Ctrl-C leaves the
    previous set (or none, and no folder this call made); an ``OSError`` is an
    :class:`~ftqp.errors.OutputError`.
    """
    figures = {"joint_angles": plot_joint_angles, "ee_velocity": plot_ee_velocity, "snapshots": plot_snapshots,
               "joint_velocities": plot_joint_velocities}
    names = [f"{stem}.{fmt}" for stem in figures for fmt in formats]
    with output_dir(out_dir) as out, staged_files(out, names) as parts:
        for stem, draw in figures.items():
            fig = draw(res)
            for fmt in formats:
                atomic_savefig(fig, parts[f"{stem}.{fmt}"], format=fmt, dpi=110)
    return [out / name for name in names]


__all__ = [
    "plot_comparison",
    "plot_ee_velocity",
    "plot_joint_angles",
    "plot_joint_velocities",
    "plot_snapshots",
    "save_figure",
    "save_plots",
]

"""Summaries and plots of an atlas store, read chunk by chunk (bounded memory).

- :func:`fault_table`: per fault set (1-based), the smallest value, the mean and
  the fraction of configurations above thresholds of the tolerance measure, and
  the fractions with a zero jump and within the velocity limits;
- :func:`worst_fractions`: the fraction of the workspace whose worst case over
  every fault set of a size stays above each threshold;
- :func:`plot_atlas`: the workspace map coloured by the worst case, histograms per
  fault set, and the fraction above thresholds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._output import output_dir, staged_files
from ..errors import InputError, MissingExtraError
from .store import Atlas

TOLERANCE_MEASURES = ("relative_manipulability", "dexterity", "post_manipulability")
"""Per-fault arrays that :mod:`report` treats as "tolerance" (larger is better), by preference."""

BINS = 50

CELLS = 120
"""Cells per side of a workspace map."""

SLAB = 0.05
"""Half-thickness of the workspace slices of a spatial arm, as a fraction of the workspace's extent."""


def tolerance_measure(atlas: Atlas) -> str:
    """The array that reports colour by: relative manipulability if the atlas has it."""
    names = [name for name, kind, _ in atlas.meta["outputs"] if kind == "fault"]
    for name in TOLERANCE_MEASURES:
        if name in names:
            return name
    raise InputError(f"{atlas.path} has no tolerance measure to report ({', '.join(TOLERANCE_MEASURES)})")


def _done_blocks(atlas: Atlas):
    """``(rows, index)`` of every completed chunk."""
    C = atlas.meta["sampling"]["chunk_size"]
    count = atlas.meta["sampling"]["count"]
    done = atlas.group["done"][:]
    for i in np.flatnonzero(done):
        yield slice(i * C, min((i + 1) * C, count)), i


@dataclass(frozen=True)
class FaultRow:
    """Statistics of one fault set over the computed configurations."""

    fault: tuple[int, ...]
    minimum: float
    mean: float
    above: tuple[float, ...]
    zero_jump: float | None
    within_limits: float | None


def fault_table(atlas: Atlas, thresholds=(0.1, 0.2, 0.3)) -> tuple[str, int, list[FaultRow]]:
    """Per fault set: min, mean, fraction above each threshold; zero-jump and within-limits fractions.

    Returns ``(measure, configurations counted, rows)``. NaN values (singular ``J``) are left out.
    """
    name = tolerance_measure(atlas)
    outputs = {o[0] for o in atlas.meta["outputs"]}
    F = len(atlas.fault_sets)
    t = np.asarray(thresholds, dtype=float)
    lo, total, count = np.full(F, np.inf), np.zeros(F), np.zeros(F)
    above = np.zeros((F, t.size))
    flags = {k: np.zeros(F) for k in ("zero_jump", "within_limits") if k in outputs}
    configs = 0
    for rows, _ in _done_blocks(atlas):
        v = atlas.group[name][rows]
        ok = np.isfinite(v)
        lo = np.minimum(lo, np.where(ok, v, np.inf).min(axis=0))
        total += np.where(ok, v, 0.0).sum(axis=0)
        count += ok.sum(axis=0)
        above += (v[:, :, None] >= t).sum(axis=0)
        for k in flags:
            flags[k] += atlas.group[k][rows].sum(axis=0)
        configs += v.shape[0]
    if configs == 0:
        raise InputError(f"{atlas.path} has no completed chunk yet")
    table = [
        FaultRow(fault=S, minimum=float(lo[f]), mean=float(total[f] / max(count[f], 1)),
                 above=tuple((above[f] / configs).tolist()),
                 zero_jump=float(flags["zero_jump"][f] / configs) if "zero_jump" in flags else None,
                 within_limits=float(flags["within_limits"][f] / configs) if "within_limits" in flags else None)
        for f, S in enumerate(atlas.fault_sets)
    ]
    return name, configs, table


def worst_fractions(atlas: Atlas, thresholds) -> dict[int, np.ndarray]:
    """For each fault-set size, the fraction of configurations whose worst case is >= each threshold."""
    name = tolerance_measure(atlas)
    sizes = np.array([len(S) for S in atlas.fault_sets])
    t = np.asarray(thresholds, dtype=float)
    counts = {int(k): np.zeros(t.size) for k in np.unique(sizes)}
    configs = 0
    for rows, _ in _done_blocks(atlas):
        v = atlas.group[name][rows]
        for k in counts:
            counts[k] += (v[:, sizes == k].min(axis=1)[:, None] >= t).sum(axis=0)
        configs += v.shape[0]
    return {k: c / max(configs, 1) for k, c in counts.items()}


def _label(S) -> str:
    return "{" + ",".join(str(k) for k in S) + "}"


def _views(atlas: Atlas, blocks) -> list[tuple[int, int, int | None, float, float, str, str, str]]:
    """The maps: ``(axis a, axis b, slab axis, slab centre, slab half-width, x label, y label, title)``.

    Planar task: the x-y plane. Otherwise two slabs through the workspace: a vertical
    one (|y| small, drawn in x-z) and a horizontal one (z near its median, drawn in x-y).
    """
    if atlas.meta["task"]["rows"] == "xy":
        return [(0, 1, None, 0.0, np.inf, "x (m)", "y (m)", "")]
    lo, hi, zs = np.full(3, np.inf), np.full(3, -np.inf), []
    for rows, _ in blocks:
        p = atlas.group["position"][rows]
        lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
        zs.append(np.median(p[:, 2]))
    half_y, half_z, z0 = SLAB * (hi[1] - lo[1]), SLAB * (hi[2] - lo[2]), float(np.median(zs))
    return [(0, 2, 1, 0.0, half_y, "x (m)", "z (m)", f"slab |y| <= {half_y:.2f} m"),
            (0, 1, 2, z0, half_z, "x (m)", "y (m)", f"slab |z - {z0:.2f}| <= {half_z:.2f} m")]


def workspace_maps(atlas: Atlas, name: str, columns: np.ndarray, cells: int = CELLS):
    """Per view, a grid of the best worst case over ``columns`` among the configurations in each cell.

    Returns ``[(view, edges_a, edges_b, grid)]``, NaN where no configuration reaches the cell:
    the value of a cell is what the arm can keep there by choosing its configuration.
    """
    blocks = list(_done_blocks(atlas))
    out = []
    for view in _views(atlas, blocks):
        a, b, slab, centre, half = view[:5]
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        for rows, _ in blocks:
            p = atlas.group["position"][rows][:, [a, b]]
            lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
        span = float(np.max(hi - lo)) or 1.0
        ea = np.linspace(lo[0], lo[0] + span, cells + 1)
        eb = np.linspace(lo[1], lo[1] + span, cells + 1)
        grid = np.full((cells, cells), -np.inf)
        for rows, _ in blocks:
            p = atlas.group["position"][rows]
            worst = atlas.group[name][rows][:, columns].min(axis=1)
            keep = np.isfinite(worst) if slab is None else np.isfinite(worst) & (np.abs(p[:, slab] - centre) <= half)
            ia = np.clip(np.searchsorted(ea, p[keep, a], side="right") - 1, 0, cells - 1)
            ib = np.clip(np.searchsorted(eb, p[keep, b], side="right") - 1, 0, cells - 1)
            np.maximum.at(grid, (ia, ib), worst[keep])
        out.append((view, ea, eb, np.where(np.isfinite(grid), grid, np.nan)))
    return out


def plot_atlas(atlas: Atlas, out_dir, thresholds=None, cells: int = CELLS) -> list[Path]:
    """Write the atlas's plots as PNG files into ``out_dir``; returns their paths.

    - ``workspace.png``: the workspace in ``cells x cells`` cells, each coloured by the
      best worst case over the single faults among the configurations whose end
      effector lies in it (planar task: the x-y plane; otherwise a vertical and a
      horizontal slab, see :func:`workspace_maps`);
    - ``histograms.png``: one histogram per single fault;
    - ``fractions.png``: the fraction of the configurations whose worst case over the
      fault sets of each size is at least a threshold.
    """
    try:
        # Figure without pyplot: no backend or global state is touched.
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MissingExtraError(f"the atlas plots need matplotlib, the sim extra (pip install \"ftqp[sim]\"): {exc}") \
            from None

    name = tolerance_measure(atlas)
    sizes = np.array([len(S) for S in atlas.fault_sets])
    singles = np.flatnonzero(sizes == 1)
    blocks = list(_done_blocks(atlas))
    total = sum(r.stop - r.start for r, _ in blocks)
    if total == 0:
        raise InputError(f"{atlas.path} has no completed chunk yet")
    hi = 0.0
    for rows, _ in blocks:
        v = atlas.group[name][rows][:, singles]
        hi = max(hi, float(np.nanmax(v)) if np.isfinite(v).any() else 0.0)
    edges = np.linspace(0.0, 1.0 if name == "relative_manipulability" else max(hi, 1e-12), BINS + 1)
    hist = np.zeros((singles.size, BINS))
    for rows, _ in blocks:
        v = atlas.group[name][rows][:, singles]
        for j in range(singles.size):
            hist[j] += np.histogram(v[:, j][np.isfinite(v[:, j])], bins=edges)[0]
    arm = atlas.meta["arm"]["name"]
    label = name.replace("_", " ")
    figures = {}

    maps = workspace_maps(atlas, name, singles, cells)
    top = max(float(np.nanmax(g)) if np.isfinite(g).any() else 0.0 for *_, g in maps) or 1.0
    fig = Figure(figsize=(6.5, 5.5) if len(maps) == 1 else (12, 5.5), layout="constrained")
    for i, (view, ea, eb, grid) in enumerate(maps):
        ax = fig.add_subplot(1, len(maps), i + 1)
        mesh = ax.pcolormesh(ea, eb, grid.T, cmap="viridis", vmin=0.0, vmax=top)
        ax.set(xlabel=view[5], ylabel=view[6], aspect="equal", title=view[7])
    fig.colorbar(mesh, ax=fig.axes, label=f"best worst-case {label} over single faults in the cell")
    fig.suptitle(f"{arm}: {total} configurations, task rows {atlas.meta['task']['rows']}")
    figures["workspace.png"] = fig

    cols = min(4, singles.size)
    rws = -(-singles.size // cols)
    fig = Figure(figsize=(3 * cols, 2.4 * rws), layout="constrained")
    for j, f in enumerate(singles):
        ax = fig.add_subplot(rws, cols, j + 1)
        ax.stairs(hist[j] / total, edges, fill=True)
        ax.set(title=f"joint {atlas.fault_sets[f][0]} locked", xlabel=label)
    fig.suptitle(f"{arm}: {label} per single fault (fraction of configurations)")
    figures["histograms.png"] = fig

    t = np.linspace(0.0, float(edges[-1]), 101) if thresholds is None else np.asarray(thresholds, dtype=float)
    fractions = worst_fractions(atlas, t)
    fig = Figure(figsize=(6, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for k, frac in fractions.items():
        ax.plot(t, frac, label=f"every fault of {k} joint{'s' if k > 1 else ''}")
    ax.set(xlabel=f"threshold on {label}", ylabel="fraction of configurations at or above", ylim=(0, 1.02))
    ax.legend()
    ax.grid(alpha=0.3)
    figures["fractions.png"] = fig
    # The three files are renamed into place together: an interrupted or failed write leaves the previous
    # set (or none, and no folder this call created).
    with output_dir(out_dir) as out, staged_files(out, figures) as parts:
        for file, fig in figures.items():
            fig.savefig(parts[file], format="png", dpi=110)
    return [out / file for file in figures]


__all__ = ["FaultRow", "fault_table", "plot_atlas", "tolerance_measure", "worst_fractions"]

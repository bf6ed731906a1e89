"""
A fault-tolerance atlas
=======================

:mod:`ftqp.atlas` computes fault-tolerance measures over many configurations of an arm and
every set of locked joints, on Dask into a zarr store (docs/atlas.md; the ``atlas`` extra).
Here: the paper's planar 5-DOF arm (Table I), 20,000 configurations, every single fault,
the relative manipulability of the position task, :math:`\\sqrt{\\det(J_H J_H^T) / \\det(J J^T)}`:
1 when the fault costs nothing, 0 when the arm loses a direction of motion. Its worst case
over the five faults, mapped over the workspace, shows where a fault hurts most.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ftqp import models
from ftqp.atlas import open_atlas, run_atlas

with tempfile.TemporaryDirectory() as tmp:
    store = Path(tmp) / "planar5.zarr"
    run_atlas(models.paper_planar5(), store, samples=20_000, seed=1, rows="xy",
              max_faults=1, measures=("relative_manipulability",), progress=False)
    atlas = open_atlas(store)
    rel = atlas["relative_manipulability"]  # (20000, 5): one column per locked joint
    xy = atlas["position"][:, :2]  # end-effector position (m)
print("fault sets (1-based, as the store labels them):", atlas.fault_sets)
print("median per locked joint:", np.nanmedian(rel, axis=0).round(3))
worst = np.nanmin(rel, axis=1)
bound = np.sqrt((5 - 2) / 5)  # at most sqrt((n - m) / n) (Roberts & Maciejewski)
print(f"best worst case: {np.nanmax(worst):.3f} (bound {bound:.3f})")

# %%
# Each dot is a sampled configuration at its end-effector position, coloured by the
# worst case over the single faults.

fig, ax = plt.subplots(figsize=(5, 4.2))
sc = ax.scatter(xy[:, 0], xy[:, 1], c=worst, s=1, cmap="viridis", vmin=0, vmax=bound)
fig.colorbar(sc, ax=ax, label="worst-case relative manipulability")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
fig.tight_layout()

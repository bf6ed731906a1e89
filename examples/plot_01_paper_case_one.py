"""
The paper's case study I in ten lines
=====================================

The planar 5-DOF arm of Abdi et al. (2012), Table I, at the configuration of Table II:
each single fault of Table III mapped in closed form (Eq. 56-57), the healthy joints'
velocities after the fault plotted beside the velocities before it.
"""

import matplotlib.pyplot as plt
import numpy as np

import ftqp
from ftqp import models

arm = models.paper_planar5()                         # Table I
q = np.deg2rad([10, 70, 25, 65, 0])                  # Table II
qd = np.array([0.05, 0.40, 0.20, 0.10, 0.30])        # rad/s
J = arm.jacobian(q, frame="ee", rows="xy")           # Eq. 59
results = {k: ftqp.closed_form(J, qd, [k]) for k in range(1, 5)}  # Table III
for k, res in results.items():                       # joints 2..5 lock
    print(f"joint {k + 1}: qd_after {res.qd_after.round(2)} rad/s, "
          f"jump {res.jump_norm:.1e} m/s")

# %%
# The jump is zero for every single fault: :math:`J_H` stays fat with full row rank
# (Sec. 5.3, condition 1), so :math:`J_H J_H^{+} = I` in Eq. 57. The healthy joints take
# over the locked joint's share of the end-effector velocity :math:`\dot x = J \dot q`.

fig, ax = plt.subplots(figsize=(6, 3))
width = 0.15
ax.bar(np.arange(5) - 2 * width, qd, width, label="before the fault", color="0.6")
for i, (k, res) in enumerate(results.items()):
    x = np.arange(5) + (i - 1) * width
    ax.bar(x, res.qd_after, width, label=f"joint {k + 1} locked")
ax.set_xticks(range(5), [f"joint {j + 1}" for j in range(5)])
ax.set_ylabel("joint velocity (rad/s)")
ax.legend(fontsize=7, ncol=2)
fig.tight_layout()

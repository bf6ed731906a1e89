"""
A real arm from its URDF, with limits, on three QP backends
===========================================================

The UR5 read from its URDF (:func:`ftqp.models.robot`, the ``urdf`` extra) loses its
shoulder-lift joint at a configuration where the closed form (Eq. 56) would ask another
joint for more than twice its velocity limit. :func:`ftqp.solve` maps the same fault
within the URDF's position and velocity limits, here on three backends: DAQP through its
own API, OSQP through qpsolvers and qpOASES through CasADi. They agree on the answer.
"""

import matplotlib.pyplot as plt
import numpy as np

import ftqp
from ftqp import models

arm = models.robot("ur5")
q = np.deg2rad([10, -60, 80, -110, -90, 20])
qd = np.array([0.5, 0.9, -0.8, 1.2, 0.6, 0.3])  # rad/s, just before the fault
J = arm.jacobian(q, rows="xyz")  # 3 x 6: redundant for the position task
limits = ftqp.Limits.from_arm(arm, q=q, dt=1e-3)

free = ftqp.closed_form(J, qd, locked=[1])
answers = {
    solver: ftqp.solve(J, qd, locked=[1], limits=limits, solver=solver)
    for solver in ("daqp", "osqp", "casadi:qpoases")
}
print(f"    closed form: jump {free.jump_norm:.4f} m/s, "
      f"largest speed {np.abs(free.qd_after).max():.2f} rad/s")
for solver, res in answers.items():
    print(f"{solver:>15}: jump {res.jump_norm:.4f} m/s, "
          f"largest speed {np.abs(res.qd_after).max():.2f} rad/s, {res.status.value}")
print("bounds active (daqp):", answers["daqp"].active)
daqp = answers["daqp"].qd_after
spread = max(np.abs(res.qd_after - daqp).max() for res in answers.values())
print(f"largest difference between backends: {spread:.1e} rad/s")
print("(each answer is polished on its active set)")

# %%
# The closed form leaves no jump but breaks the limits; the QP keeps every joint inside
# its limit (the grey band) and pays with an end-effector velocity jump.

fig, ax = plt.subplots(figsize=(6.5, 3))
joints = np.arange(arm.n)
ax.fill_between(joints, -arm.qd_max, arm.qd_max, color="0.9", step="mid",
                label="velocity limit")
ax.plot(joints, free.qd_after, "kx", label="closed form (Eq. 56)")
for i, (solver, res) in enumerate(answers.items()):
    x = joints + 0.1 * (i - 1)
    ax.plot(x, res.qd_after, "o", mfc="none", label=f"QP, {solver}")
ax.set_xticks(joints, [f"{j + 1}" for j in joints])
ax.set_xlabel("joint (joint 2 locked)")
ax.set_ylabel("velocity after the fault (rad/s)")
ax.legend(fontsize=7, loc="lower left")
fig.tight_layout()

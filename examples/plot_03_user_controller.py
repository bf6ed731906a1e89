"""
A controller of your own in the simulator
=========================================

A fault controller is a subclass of :class:`ftqp.controllers.Controller` with a
``command(step)`` method (docs/simulation.md). This one applies the paper's mapping
(Eq. 56) and clips it into the arm's limits; the simulator runs it on the Panda scenario
(joint 2 locks at 0.75 s, at peak speed) beside the built-in ``compensate`` (the paper,
blind to limits) and ``qp`` (:func:`ftqp.solve`) controllers.
"""

import matplotlib.pyplot as plt
import numpy as np

from ftqp.controllers import Controller, map_fault
from ftqp.simulation import scenarios, simulate


class ClippedCompensate(Controller):
    name = "clipped"

    def reset(self):
        self.clipped_steps = 0

    def command(self, step):
        qd = map_fault(step.J, step.qd_nom, step.fault.locked)  # Eq. 56
        healthy = list(step.fault.healthy)
        lb, ub = step.limits.bounds(step.qd_nom, healthy)  # on qd - qd_nom (rad/s)
        lo, hi = step.qd_nom[healthy] + lb, step.qd_nom[healthy] + ub
        self.clipped_steps += bool(np.any((qd[healthy] < lo) | (qd[healthy] > hi)))
        qd[healthy] = np.clip(qd[healthy], lo, hi)
        return qd

    def extra(self):
        return {"clipped_steps": self.clipped_steps}


sc = scenarios.panda_limits(dt=0.01)
controllers = {"compensate": "compensate", "qp": "qp", "clipped": ClippedCompensate()}
runs = {
    name: simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=ctrl, dt=sc.dt)
    for name, ctrl in controllers.items()
}
for name, res in runs.items():
    m = res.metrics
    print(f"{name:>10}: {m.limit_violations:3d} samples over a limit, largest "
          f"end-effector velocity error {m.max_velocity_error:.3f} m/s")
print("clipped steps:", runs["clipped"].extra["clipped_steps"])

# %%
# The end-effector speed error after the fault: the paper's mapping tracks the healthy
# arm but breaks the limits; within the limits both others fall behind, the QP less so.

fig, ax = plt.subplots(figsize=(6.5, 3))
for name, res in runs.items():
    ax.plot(res.t, np.linalg.norm(res.xd - res.xd_healthy, axis=1), label=name)
ax.axvline(sc.faults[0].time, color="0.5", ls=":", label="joint 2 locks")
ax.set_xlabel("time (s)")
ax.set_ylabel("velocity error (m/s)")
ax.legend(fontsize=8)
fig.tight_layout()

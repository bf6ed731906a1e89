"""
Planning the recovery: MPC against the greedy QP
================================================

Right after a fault within its limits, the arm cannot absorb the locked joint at once: the
greedy ``qp`` controller (:func:`ftqp.solve` every step) ramps the healthy joints up at
their acceleration limits, and the end effector falls behind its path.
:class:`ftqp.controllers.MPCController` plans the healthy joints' velocities over the next
``horizon`` steps under the same limits (docs/simulation.md, Eq. M1-M5), with a task-space
position feedback of 20/s on the lag it accumulates, and catches up. Most of that gain is the
feedback: the greedy QP given the same gain comes close (docs/simulation.md). The Panda
scenario: joint 2 locks at 0.75 s, at peak speed; 10 ms steps.
"""

import matplotlib.pyplot as plt
import numpy as np

from ftqp.controllers import MPCController
from ftqp.simulation import scenarios, simulate

sc = scenarios.panda_limits(dt=0.01)


def run(controller, feedback=0.0):
    return simulate(sc.arm, sc.trajectory, sc.q0, sc.faults, controller=controller,
                    dt=sc.dt, feedback=feedback)


runs = {
    "greedy qp": run("qp"),
    "greedy qp, feedback 20/s": run("qp", feedback=20.0),
    "mpc, N = 10": run(MPCController(horizon=10)),
}
for name, res in runs.items():
    m = res.metrics
    rms, final = m.rms_position_error * 1e3, m.final_position_error * 1e3  # mm
    print(f"{name:>24}: {m.limit_violations} samples over a limit, "
          f"position error rms {rms:.1f} mm, final {final:.2f} mm")

# %%
# The end effector's distance from its path over time.

fig, ax = plt.subplots(figsize=(6.5, 3))
for name, res in runs.items():
    ax.plot(res.t, 1e3 * np.linalg.norm(res.x - res.x_ref, axis=1), label=name)
ax.axvline(sc.faults[0].time, color="0.5", ls=":", label="joint 2 locks")
ax.set_xlabel("time (s)")
ax.set_ylabel("position error (mm)")
ax.legend(fontsize=8)
fig.tight_layout()

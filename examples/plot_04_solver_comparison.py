"""
Comparing the QP backends on your own problems
==============================================

``ftqp bench`` compares the backends on ftqp's own test set (benchmarks/results/REPORT.md).
The same comparison on problems of your own takes a loop: here 60 faults of a 7-joint arm
(the Panda's DH table) at random configurations and velocities, with a velocity limit and a
bound on the velocity change at the fault instant, each solved by every backend of
:func:`ftqp.solvers`. Each solve is timed, and its answer compared with DAQP's: as ftqp
returns it (polished on the active set) and raw (``polish=False``, the solver's own answer).
"""

import time

import matplotlib.pyplot as plt
import numpy as np

import ftqp
from ftqp import models

rng = np.random.default_rng(0)
arm = models.panda()
problems = []
for _ in range(60):
    q = rng.uniform(arm.q_min, arm.q_max)
    qd = rng.uniform(-0.6, 0.6, arm.n) * arm.qd_max
    locked = sorted(rng.choice(arm.n, size=rng.integers(1, 3), replace=False).tolist())
    limits = ftqp.Limits(qd_max=arm.qd_max, dqd_max=0.2)  # rad/s
    problems.append((arm.jacobian(q, rows="xyz"), qd, locked, limits))

reference = [ftqp.solve(J, qd, locked, limits=lim, solver="daqp")
             for J, qd, locked, lim in problems]
needs_solver = sum(not r.fast_path for r in reference)
active = sum(any(r.active) for r in reference)
print(f"{needs_solver} of {len(problems)} problems need the solver (the closed form "
      f"breaks a limit), {active} end with an active bound")
times = {}
for solver in ftqp.solvers():
    elapsed, polished, raw = [], [], []
    for (J, qd, locked, lim), ref in zip(problems, reference, strict=True):
        start = time.perf_counter()
        res = ftqp.solve(J, qd, locked, limits=lim, solver=solver)
        elapsed.append(time.perf_counter() - start)
        unpolished = ftqp.solve(J, qd, locked, limits=lim, solver=solver,
                                polish=False)
        polished.append(np.abs(res.qd_after - ref.qd_after).max())
        raw.append(np.abs(unpolished.qd_after - ref.qd_after).max())
    times[solver] = np.array(elapsed) * 1e6
    print(f"{solver:>16}: median {np.median(times[solver]):6.0f} us; largest "
          f"difference from DAQP {max(polished):.0e} rad/s polished, {max(raw):.0e} raw")

# %%
# Times here are of one build of the documentation on a shared machine: compare the
# backends with each other, not with the report's figures.

fig, ax = plt.subplots(figsize=(6.5, 3))
names = sorted(times, key=lambda s: np.median(times[s]))
ax.boxplot([times[s] for s in names], showfliers=False)
ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right",
              fontsize=8)
ax.set_yscale("log")
ax.set_ylabel("time per solve (us)")
fig.tight_layout()

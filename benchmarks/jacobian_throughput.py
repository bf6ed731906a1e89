"""Throughput of batched Jacobians: ftqp's DH and URDF arms against a Pinocchio loop, same run.

The data: ``B`` random configurations of the Panda (7 joints) within its
limits; each way computes the 6-row geometric Jacobian of the flange in the
base frame for every one of them:

- Pinocchio, one configuration at a time: ``computeFrameJacobian`` (and,
  for reference, ``computeJointJacobians`` + ``updateFramePlacement`` +
  ``getFrameJacobian``), each Jacobian copied into a ``(B, 6, 7)`` array;
- ``ftqp.models.panda().jacobian(Q)``: the DH arm's batched path;
- ``ftqp.models.robot("panda_urdf").jacobian(Q)``: the URDF arm's batched path.

Targets (issue 11): the DH batched Jacobian at least 2x the Pinocchio loop,
the URDF batched Jacobian at least the Pinocchio loop. Every way's answer is
compared with Pinocchio's.

Run: ``python -m benchmarks.jacobian_throughput [--quick] [--out FILE]``
(needs the ``urdf`` extra). The committed report is
``benchmarks/results/jacobian_throughput.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import numpy as np

from ftqp import models
from ftqp._output import atomic_write_text

from .closed_form_throughput import median_time

TARGET_DH = 2.0
TARGET_URDF = 1.0
TIP = "panda_link8"


def pinocchio_loop(arm, Q: np.ndarray, joint_jacobians: bool = False) -> np.ndarray:
    """Pinocchio's base-frame Jacobians of the tip, one configuration at a time, shape (B, 6, n)."""
    import pinocchio as pin

    model = arm.model
    data = model.createData()
    tip = model.getFrameId(TIP)
    ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    out = np.empty((Q.shape[0], 6, Q.shape[1]))
    if joint_jacobians:
        for i, q in enumerate(Q):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, tip)
            out[i] = pin.getFrameJacobian(model, data, tip, ref)
    else:
        for i, q in enumerate(Q):
            out[i] = pin.computeFrameJacobian(model, data, q, tip, ref)
    return out


def measure(quick: bool = False, configs: int | None = None) -> dict:
    """Jacobians per second of each way (medians), their ratios and largest disagreement."""
    B = configs if configs is not None else (5_000 if quick else 100_000)
    repeats = 3 if quick else 7
    dh, urdf = models.panda(), models.robot("panda_urdf")
    Q = np.random.default_rng(2026).uniform(dh.q_min, dh.q_max, (B, dh.n))
    t_frame = median_time(lambda: pinocchio_loop(urdf, Q), repeats)
    t_joint = median_time(lambda: pinocchio_loop(urdf, Q, joint_jacobians=True), repeats)
    t_dh = median_time(lambda: dh.jacobian(Q), repeats)
    t_urdf = median_time(lambda: urdf.jacobian(Q), repeats)
    reference = pinocchio_loop(urdf, Q)
    rates = {
        "pinocchio_loop": B / t_frame,
        "pinocchio_joint_jacobians_loop": B / t_joint,
        "dh_batched": B / t_dh,
        "urdf_batched": B / t_urdf,
    }
    loop = rates["pinocchio_loop"]
    return {
        "configs": B,
        "repeats": repeats,
        "rates": rates,
        "dh_over_loop": rates["dh_batched"] / loop,
        "urdf_over_loop": rates["urdf_batched"] / loop,
        "dh_max_difference": float(np.abs(dh.jacobian(Q) - reference).max()),
        "urdf_max_difference": float(np.abs(urdf.jacobian(Q) - reference).max()),
        "dh_ok": rates["dh_batched"] / loop >= TARGET_DH,
        "urdf_ok": rates["urdf_batched"] / loop >= TARGET_URDF,
    }


def report(result: dict) -> str:
    """The measurement as a Markdown report."""
    r = result["rates"]
    lines = [
        "# Batched Jacobians: ftqp against a Pinocchio loop",
        "",
        f"Panda (7 joints), 6-row Jacobian of the flange in the base frame, B = {result['configs']:,} random "
        f"configurations within the limits; medians of {result['repeats']} timed runs after one untimed run, "
        f"all in one process. Machine: {platform.machine()}, {os.cpu_count()} cores "
        "(shared with other work while measured).",
        "",
        "| way | Jacobians/s | ratio to the Pinocchio loop | largest difference from Pinocchio |",
        "|---|---|---|---|",
        f"| Pinocchio loop, `computeFrameJacobian` | {r['pinocchio_loop']:,.0f} | 1.00 | (reference) |",
        f"| Pinocchio loop, `computeJointJacobians` + `getFrameJacobian` | "
        f"{r['pinocchio_joint_jacobians_loop']:,.0f} | {r['pinocchio_joint_jacobians_loop'] / r['pinocchio_loop']:.2f}"
        " | (same calls) |",
        f"| `ftqp.models.panda().jacobian(Q)` (DH, batched) | {r['dh_batched']:,.0f} | "
        f"{result['dh_over_loop']:.2f} | {result['dh_max_difference']:.1e} |",
        f"| `ftqp.models.robot(\"panda_urdf\").jacobian(Q)` (URDF, batched) | {r['urdf_batched']:,.0f} | "
        f"{result['urdf_over_loop']:.2f} | {result['urdf_max_difference']:.1e} |",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
        f"| DH batched >= {TARGET_DH:g}x the Pinocchio loop | {result['dh_over_loop']:.2f}x | "
        f"{'yes' if result['dh_ok'] else 'no'} |",
        f"| URDF batched >= {TARGET_URDF:g}x the Pinocchio loop | {result['urdf_over_loop']:.2f}x | "
        f"{'yes' if result['urdf_ok'] else 'no'} |",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5,000 configurations, 3 repeats")
    parser.add_argument("--out", type=Path, help="write the Markdown report here")
    args = parser.parse_args(argv)
    text = report(measure(args.quick))
    if args.out:
        atomic_write_text(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

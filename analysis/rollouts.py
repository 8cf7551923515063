"""CDMP rollouts as files: a CSV of the signals and a figure of the path.

Rollout CSV columns (SI units, world frame W, desired tool frame D)::

    t,progress,direction,nu,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.models.files import atomic_write_text
from kinrefine.models.quaternions import quat_log_array, quat_multiply_array
from kinrefine.systems.cdmp import CdmpRollout

ROLLOUT_CSV_HEADER = "t,progress,direction,nu,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"


def write_rollout_csv(path, rollout: CdmpRollout) -> Path:
    """Write the rollout's signals as CSV (header above), atomically."""
    table = np.column_stack(
        (
            rollout.t,
            rollout.progress,
            rollout.direction,
            rollout.nu,
            rollout.p,
            rollout.q,
            rollout.v,
            rollout.w,
        )
    )
    lines = [ROLLOUT_CSV_HEADER]
    lines.extend(",".join(f"{v:.9g}" for v in row) for row in table)
    return atomic_write_text(path, "\n".join(lines) + "\n")


def plot_rollout(
    rollout: CdmpRollout,
    path_without_suffix,
    demonstration=None,
    title: str | None = None,
) -> list[Path]:
    """Plot a rollout (and the demonstration it came from) to PNG and PDF.

    Panels: the 3D path with the points where the direction changes; the
    position and the orientation (rotation vector relative to the start
    pose) against time; nu, the progress along the path and the direction
    against time.
    """
    with paper_style():
        figure = plt.figure(figsize=(DOUBLE_COLUMN_WIDTH, 4.6), layout="constrained")
        left, right = figure.subfigures(1, 2, width_ratios=(1.0, 1.1), wspace=0.04)
        ax3d = left.add_subplot(projection="3d")
        if demonstration is not None:
            ax3d.plot(*demonstration.p.T, color="0.6", lw=3.0, label="demonstration")
        ax3d.plot(*rollout.p.T, label="rollout")
        switches = np.flatnonzero(np.diff(rollout.direction) != 0) + 1
        if switches.size:
            ax3d.scatter(
                *rollout.p[switches].T, color="C1", s=14, label="direction change"
            )
        ax3d.set_xlabel("x [m]")
        ax3d.set_ylabel("y [m]")
        ax3d.set_zlabel("z [m]")
        # Shrink the cube so its z label stays inside its half of the figure.
        ax3d.set_box_aspect(None, zoom=0.82)
        ax3d.legend(loc="upper left")
        grid = right.subplots(3, 1, sharex=True)

        ax_p = grid[0]
        for i, axis in enumerate("xyz"):
            ax_p.plot(rollout.t, rollout.p[:, i], label=axis)
        ax_p.set_ylabel("position [m]")
        ax_p.legend(ncol=3, loc="best")

        ax_q = grid[1]
        # Rotation vector of R_WD relative to the start pose: 2 log(q q0_bar).
        q0_bar = rollout.q[0] * np.array((1.0, -1.0, -1.0, -1.0))
        rotvec = 2.0 * quat_log_array(quat_multiply_array(rollout.q, q0_bar))
        for i, axis in enumerate("xyz"):
            ax_q.plot(rollout.t, np.degrees(rotvec[:, i]), label=f"r_{axis}")
        ax_q.set_ylabel("rotation from start [deg]")
        ax_q.legend(ncol=3, loc="best")

        ax_nu = grid[2]
        ax_nu.plot(rollout.t, rollout.nu, label="commanded nu")
        ax_nu.plot(rollout.t, rollout.progress, label="progress t/tau")
        ax_nu.plot(rollout.t, rollout.direction, ls=":", label="direction")
        ax_nu.set_xlabel("time [s]")
        ax_nu.set_ylabel("[-]")
        low = min(float(rollout.nu.min()), -1.0)
        high = max(float(rollout.nu.max()), float(rollout.progress.max()), 1.0)
        # Head room above the signals for the legend.
        ax_nu.set_ylim(low - 0.1, high + 0.25 * (high - low))
        ax_nu.legend(ncol=3, loc="upper center")
        if title:
            figure.suptitle(title)
        return save_figure(figure, path_without_suffix)

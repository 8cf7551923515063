"""Figures of a refinement session: paths, convergence, nu and the speed profile."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from kinrefine.diagrams.metrics import nearest
from kinrefine.diagrams.style import (
    DOUBLE_COLUMN_WIDTH,
    SINGLE_COLUMN_WIDTH,
    paper_style,
    save_figure,
)

DT = 1e-3


def plot_paths(result, path_without_suffix, title: str | None = None) -> list[Path]:
    """The policy before and after each pass against the target path (3D and
    the distance to the target along the path)."""
    with paper_style():
        figure = plt.figure(figsize=(DOUBLE_COLUMN_WIDTH, 3.4), layout="constrained")
        left, right = figure.subfigures(1, 2, width_ratios=(1.0, 1.1))
        ax3d = left.add_subplot(projection="3d")
        ax3d.plot(*result.target.p.T, color="k", lw=2.5, alpha=0.35, label="target")
        ax_err = right.subplots()
        count = len(result.snapshots)
        for index, snapshot in enumerate(result.snapshots):
            rollout = snapshot["policy"].rollout(
                DT, 1.0, duration=snapshot["policy"].tau
            )
            label = "original" if index == 0 else f"after pass {index}"
            style = {"ls": "--"} if index == 0 else {}
            colour = f"C{index % 8}"
            ax3d.plot(*rollout.p.T, color=colour, label=label, **style)
            distance, _ = nearest(rollout.p, result.target.p)
            ax_err.plot(
                rollout.progress, distance * 1e3, color=colour, label=label, **style
            )
        ax3d.set_xlabel("x [m]")
        ax3d.set_ylabel("y [m]")
        ax3d.set_zlabel("z [m]")
        ax3d.set_box_aspect(None, zoom=0.82)
        ax3d.legend(loc="upper left", ncol=1 if count < 5 else 2)
        ax_err.set_xlabel("progress along the path t/tau [-]")
        ax_err.set_ylabel("distance to the target path [mm]")
        ax_err.set_yscale("symlog", linthresh=0.1)
        ax_err.legend(loc="best")
        if title:
            figure.suptitle(title)
        return save_figure(figure, path_without_suffix)


def plot_convergence(metrics_by_variant: dict, path_without_suffix) -> list[Path]:
    """RMS position and orientation error to the target after each pass.

    One column wide: position above orientation, one line per variant
    (``metrics_by_variant`` maps a variant to its ``metrics.json`` content).
    """
    from matplotlib.ticker import LogLocator, ScalarFormatter

    with paper_style():
        figure, (ax_p, ax_q) = plt.subplots(
            2, 1, figsize=(SINGLE_COLUMN_WIDTH, 3.4), sharex=True, layout="constrained"
        )
        most = 0
        for index, (variant, metrics) in enumerate(metrics_by_variant.items()):
            passes = metrics["passes"]
            most = max(most, len(passes))
            x = np.arange(len(passes))
            style = {"marker": "o", "color": f"C{index}", "label": f"variant {variant}"}
            ax_p.semilogy(x, [p["position_rms_m"] * 1e3 for p in passes], **style)
            ax_q.semilogy(
                x, [np.degrees(p["orientation_rms_rad"]) for p in passes], **style
            )
        for ax in (ax_p, ax_q):
            # Plain numbers on the log axis: the errors span about a decade.
            ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_major_formatter(ScalarFormatter())
            ax.yaxis.set_minor_formatter(plt.NullFormatter())
        ax_q.set_xticks(np.arange(most))
        ax_q.set_xlabel("pass (0: before refinement)")
        ax_p.set_ylabel("RMS position\nerror [mm]")
        ax_q.set_ylabel("RMS orientation\nerror [deg]")
        ax_p.legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


def plot_signals(result, path_without_suffix) -> list[Path]:
    """nu, progress and the operator's force over the session."""
    logs = result.logs
    t = logs["nu"].sample_times()
    with paper_style():
        figure, (ax_nu, ax_f) = plt.subplots(
            2, 1, figsize=(DOUBLE_COLUMN_WIDTH, 3.2), sharex=True, layout="constrained"
        )
        ax_nu.plot(t, logs["nu"].data()[0], label="nu (phase controller)")
        ax_nu.plot(t, logs["progress"].data()[0], label="progress t/tau")
        for snapshot in result.snapshots[1:]:
            ax_nu.axvline(snapshot["time"], color="0.5", lw=0.8, ls=":")
        ax_nu.set_ylabel("[-]")
        ax_nu.legend(loc="upper right", ncol=2)
        force = logs["hand"].data()[3:6]
        ax_f.plot(t, np.linalg.norm(force, axis=0), color="C2", label="|F| of the hand")
        ax_f.set_xlabel("time [s]")
        ax_f.set_ylabel("force [N]")
        ax_f.legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


def plot_speed_profile(result, scenario, path_without_suffix) -> list[Path]:
    """The operator's target speed profile, the sampled nu and the replay."""
    knots = np.asarray(scenario.velocity_profile, dtype=float)
    tau = result.final_policy.tau
    grid = np.linspace(0.0, 1.0, 201)
    replay = result.final_policy.rollout(DT, 1.0, duration=3.0 * tau)
    rate = np.gradient(replay.progress, replay.t) * tau
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.4), layout="constrained"
        )
        ax.plot(
            grid,
            np.interp(grid, knots[:, 0], knots[:, 1]) * tau,
            color="k",
            lw=2.0,
            alpha=0.35,
            label="operator's target",
        )
        ax.plot(
            grid,
            result.refined_policy.speed_profile(grid),
            ls="--",
            label="before (nu = 1)",
        )
        moving = replay.progress < 1.0 - 1e-9
        ax.plot(replay.progress[moving], rate[moving], label="replay after the pass")
        ax.set_xlabel("progress along the path t/tau [-]")
        ax.set_ylabel("speed scaling nu [-]")
        ax.legend(loc="best")
        return save_figure(figure, path_without_suffix)


def plot_batch_against_recursive(
    target, recursive, batch_by_label, path_without_suffix
):
    """Distance to the target of the recursive result and the batch results.

    ``batch_by_label`` maps a legend label (how the batch baseline was
    replayed) to its refined policy.
    """
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.6), layout="constrained"
        )
        rollout = recursive.rollout(DT, 1.0, duration=recursive.tau)
        distance, _ = nearest(rollout.p, target.p)
        ax.plot(
            rollout.progress,
            distance * 1e3,
            color="C0",
            lw=1.6,
            label="recursive (RLS)",
        )
        for index, (label, policy) in enumerate(batch_by_label.items()):
            rollout = policy.rollout(DT, 1.0, duration=policy.tau)
            distance, _ = nearest(rollout.p, target.p)
            ax.plot(
                rollout.progress,
                distance * 1e3,
                color=f"C{index + 1}",
                label=f"batch, {label}",
            )
        ax.set_yscale("log")
        ax.set_xlabel("progress along the path t/tau [-]")
        ax.set_ylabel("distance to the target path [mm]")
        ax.legend(loc="best")
        return save_figure(figure, path_without_suffix)

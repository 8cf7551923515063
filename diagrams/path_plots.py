"""Drawing helpers the robot scenarios' path figures share.

Each draws into an Axes it is given (no figure, no style, no matplotlib
import here): the scenario's own plotting function makes the figure in
:mod:`kinrefine.diagrams.style` and calls these::

    policies = pass_policies(result.initial_policy, result.snapshots)
    draw_policy_paths(ax, policies, result.target, step=1e-3)
    draw_bore_section(ax, centre=0.0, top=0.0, half_width=0.01, depth=0.05,
                      label="hole")
"""

from __future__ import annotations

import numpy as np


def pass_policies(initial_policy, snapshots) -> list[tuple]:
    """(label, policy, line style) of the policy before the session and after
    each pass (``snapshots[1:]``, each with a ``"policy"``): the curves of the
    robot scenarios' path figures, in the order and styles they share."""
    policies = [("original", initial_policy, "--")]
    policies += [
        (f"after pass {i}", snapshot["policy"], "-")
        for i, snapshot in enumerate(snapshots[1:], start=1)
    ]
    return policies


def draw_policy_paths(
    ax,
    policies,
    target,
    step: float,
    *,
    plane=(0, 2),
    to_frame=None,
    from_progress: float = 0.0,
    target_label: str = "intended",
) -> None:
    """The intended path and each policy's nu = 1 rollout, in one plane.

    Args:
        ax: the Axes.
        policies: (label, CartesianDmp, line style), as :func:`pass_policies`.
        target: the intended path (``p`` (K, 3) [m] and ``progress`` (K,)).
        step: the rollouts' time step [s].
        plane: the coordinates (i, j) of the horizontal and vertical axis.
        to_frame: None, or a function mapping (K, 3) world points to the
            plotted frame (e.g. the shoe's H frame).
        from_progress: draw only the part of each path beyond this progress
            (the part near the housing, for instance).
        target_label: the legend's name for the intended path.
    """
    i, j = plane

    def shown(points, progress):
        points = np.asarray(points)
        if to_frame is not None:
            points = to_frame(points)
        return points[np.asarray(progress) >= from_progress]

    p = shown(target.p, target.progress)
    ax.plot(p[:, i], p[:, j], color="k", lw=2.5, alpha=0.35, label=target_label)
    for index, (label, policy, style) in enumerate(policies):
        rollout = policy.rollout(step, 1.0, duration=policy.tau)
        p = shown(rollout.p, rollout.progress)
        ax.plot(p[:, i], p[:, j], ls=style, color=f"C{index % 8}", label=label)


def draw_bore_section(
    ax, centre, top: float, half_width: float, depth: float, label: str
) -> None:
    """A hole's section in a vertical plane: two walls of ``depth`` from
    ``top`` at ``centre`` +- ``half_width``, and its floor (labelled)."""
    for sign in (-1.0, 1.0):
        wall = centre + sign * half_width
        ax.plot([wall, wall], [top, top - depth], color="0.3", lw=2.0)
    ax.plot(
        [centre - half_width, centre + half_width],
        [top - depth] * 2,
        color="0.3",
        lw=2.0,
        label=label,
    )

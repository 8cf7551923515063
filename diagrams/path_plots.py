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
    plane: tuple[int, int] | None = (0, 2),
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
        plane: the coordinates (i, j) of the horizontal and vertical axis;
            None: all three, on a 3-D Axes (``projection="3d"``).
        to_frame: None, or a function mapping (K, 3) world points to the
            plotted frame (e.g. the shoe's H frame).
        from_progress: draw only the part of each path beyond this progress
            (the part near the housing, for instance).
        target_label: the legend's name for the intended path.
    """
    axes = (0, 1, 2) if plane is None else plane

    def shown(points, progress):
        points = np.asarray(points)
        if to_frame is not None:
            points = to_frame(points)
        points = points[np.asarray(progress) >= from_progress]
        return [points[:, k] for k in axes]

    ax.plot(
        *shown(target.p, target.progress),
        color="k",
        lw=2.5,
        alpha=0.35,
        label=target_label,
    )
    for index, (label, policy, style) in enumerate(policies):
        rollout = policy.rollout(step, 1.0, duration=policy.tau)
        ax.plot(
            *shown(rollout.p, rollout.progress),
            ls=style,
            color=f"C{index % 8}",
            label=label,
        )


def original_and_refined(initial_policy, refined_policy) -> list[tuple]:
    """(label, policy, line style) of the policy before the session and at
    its end: the two curves of the paper's Figs 3 and 5, in the styles of
    :func:`pass_policies` (original dashed)."""
    return [("original", initial_policy, "--"), ("refined", refined_policy, "-")]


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


def draw_bore_box(ax, centre, half_width: float, depth: float, label: str) -> None:
    """A square hole in 3-D: its rim at ``centre`` (3,) [m], four edges of
    ``depth`` down the world's z, and its floor, on a 3-D Axes (labelled)."""
    x, y, z = np.asarray(centre, dtype=float)
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1)]
    xs = [x + half_width * cx for cx, _ in corners]
    ys = [y + half_width * cy for _, cy in corners]
    style = {"color": "0.3", "lw": 1.2}
    ax.plot(xs, ys, [z] * 5, **style, label=label)
    ax.plot(xs, ys, [z - depth] * 5, **style)
    for cx, cy in corners[:4]:
        px, py = x + half_width * cx, y + half_width * cy
        ax.plot([px, px], [py, py], [z, z - depth], **style)

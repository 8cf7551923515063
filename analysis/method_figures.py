"""The paper's path figures in 3-D, one panel per method, side by side.

Each function takes the sessions of one scenario by method (``{"kinrefine":
result, "paper": result}``, drawn in that order) and draws the paper's
figure for each on 3-D axes with the same limits and a true aspect, so the
methods compare at a glance:

* :func:`plot_pih_paths_3d`: Fig. 3, the original and refined positional
  paths of the peg-in-hole, with the intended path and the hole.
* :func:`plot_grinding_paths_3d`: Fig. 5, the original and refined
  grinding paths in the shoe's frame H, with the intended path and both
  shoes' surfaces.
* :func:`plot_bimanual_paths_3d`: an analogue of Fig. 7 (a photograph in the
  paper): the bimanual carry's absolute path, original, refined and
  intended, and the directions of the two poles at five points of the
  refined policy.

Each panel's title names the method as run (regressor, displacement,
kappa) and its outcome from ``metrics.json``.  ``kinrefine figures``
(``pih_paths_3d``, ``grinding_paths_3d``, ``bimanual_paths_3d``) runs the
sessions; by hand::

    results = {"kinrefine": run_panda_pih(), "paper": run_panda_pih(
        PandaPihScenario(method="paper"))}
    plot_pih_paths_3d(results, "out/pih_paths_3d")   # .png and .pdf
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion

from kinrefine.diagrams.dual_lwr_scenario import relative_pose
from kinrefine.diagrams.panda_grinding import to_shoe_frame
from kinrefine.diagrams.panda_grinding_scenario import shoe_geometry
from kinrefine.diagrams.path_plots import (
    draw_bore_box,
    draw_policy_paths,
    original_and_refined,
)
from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.systems.dual_arm import arm_poses

ROLLOUT_STEP = 1e-3
"""Time step of the policies' rollouts drawn [s] (the stations' tick)."""

POLE_POINTS = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Progress of the refined bimanual policy where the poles are drawn."""

POLE_MARK = 0.2
"""Length of the poles' direction marks, as a fraction of the panel's box."""

_DISPLACEMENTS = {"d": "d", "d_prime": "d'", "d_double_prime": "d''"}


def method_label(metrics: dict) -> str:
    """One line naming the method as run: ``paper: kernel regressor, d,
    kappa = 0.1`` (the LWRs have no displacement key: d'' on both)."""
    scenario = metrics["scenario"]
    displacement = _DISPLACEMENTS.get(scenario.get("displacement"), "d''")
    return (
        f"{scenario['method']}: {scenario['regressor']} regressor, "
        f"{displacement}, \u03ba = {scenario['learning_fraction']:g}"
    )


def pih_outcome(metrics: dict) -> str:
    """The peg-in-hole replay: inserted or not, depth and largest force."""
    replay = metrics["final_replay"]
    verdict = "inserts" if replay["success"] else "fails"
    return (
        f"{verdict}: {1e3 * replay['depth_m']:.1f} mm deep, "
        f"{replay['max_force_N']:.1f} N at most"
    )


def grinding_outcome(metrics: dict) -> str:
    """The grinding replay on the second shoe: the fraction in the band."""
    replay = metrics["final_replay"]
    verdict = "in band" if replay["in_band"] else "fails"
    return (
        f"{verdict}: {100.0 * replay['in_band_fraction']:.1f} % of the path, "
        f"{replay['force_min_N']:.1f}-{replay['force_max_N']:.1f} N"
    )


def bimanual_outcome(metrics: dict) -> str:
    """The carry's RMS to the intended path after the last pass, and the
    insertion that follows (if the session ran one)."""
    rms = metrics["passes"][-1]["position_rms_m"]
    text = f"RMS {1e3 * rms:.2f} mm after pass {len(metrics['passes']) - 1}"
    insertion = metrics.get("insertion")
    if insertion:
        joined = "joined" if insertion["success"] else "not joined"
        text += f"; {joined}, {1e3 * insertion['depth_m']:.1f} mm"
    return text


MIN_ASPECT = 0.25
"""Least extent of a panel's axis, as a fraction of its longest: an axis
the paths hardly span is stretched to this, so the figure stays legible."""


def _same_box(axes, shown: int) -> float:
    """One set of limits for every panel, around the first ``shown`` lines
    of each (the paths; marks drawn after them may reach beyond), with equal
    units on x, y and z (the paths' detail is millimetres on a path of
    decimetres: a stretched axis would misdraw it), save an axis shorter than
    :data:`MIN_ASPECT` of the longest."""
    points = [
        np.column_stack(line.get_data_3d())
        for ax in axes
        for line in ax.get_lines()[:shown]
    ]
    points = np.vstack([p for p in points if p.size])
    low, high = points.min(axis=0), points.max(axis=0)
    half = 0.5 * (high - low) * 1.05 + 1e-4
    half = np.maximum(half, MIN_ASPECT * half.max())
    centre = 0.5 * (low + high)
    for ax in axes:
        ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
        ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
        ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
        ax.set_box_aspect(tuple(2.0 * half))
    return float(2.0 * half.max())


def _method_panels(
    results: dict, draw, outcome, path_without_suffix, labels, marks=None
):
    """One 3-D panel per method: ``draw(ax, result)`` draws it, ``outcome``
    (metrics -> text) is the second line of its title; ``labels`` are the
    axes' (x, y, z) labels; ``marks(ax, result, size)``, if given, draws
    after the limits are set, ``size`` the box's longest side [m]."""
    # Lazy: matplotlib takes longer to import than the scenario itself.
    import matplotlib.pyplot as plt

    with paper_style():
        figure = plt.figure(figsize=(DOUBLE_COLUMN_WIDTH, 3.4), layout="constrained")
        axes = []
        for index, result in enumerate(results.values(), start=1):
            ax = figure.add_subplot(1, len(results), index, projection="3d")
            draw(ax, result)
            ax.set_title(
                f"{method_label(result.metrics)}\n{outcome(result.metrics)}",
                fontsize=7,
            )
            for axis, label in zip("xyz", labels):
                getattr(ax, f"set_{axis}label")(label, fontsize=7)
            ax.tick_params(labelsize=6)
            axes.append(ax)
        size = _same_box(axes, min(len(ax.get_lines()) for ax in axes))
        for ax in axes:
            # Fewer ticks: a 3-D axis seen at a slant crowds its labels.
            ax.locator_params(nbins=4)
        if marks is not None:
            for ax, result in zip(axes, results.values()):
                marks(ax, result, size)
        axes[0].legend(loc="upper left", fontsize=6)
        return save_figure(figure, path_without_suffix)


def plot_pih_paths_3d(results: dict, path_without_suffix) -> list[Path]:
    """Fig. 3 for each method: the peg-in-hole's original and refined
    positional paths of E, the intended path and the hole."""

    def draw(ax, result):
        scenario = result.metrics["scenario"]
        policies = original_and_refined(result.initial_policy, result.refined_policy)
        draw_policy_paths(ax, policies, result.target, ROLLOUT_STEP, plane=None)
        draw_bore_box(
            ax,
            result.X_WH.translation(),
            0.5 * (0.03 + scenario["clearance_m"]),
            scenario["hole_depth_m"],
            "hole (E of the designed grasp)",
        )

    return _method_panels(
        results, draw, pih_outcome, path_without_suffix, ("x [m]", "y [m]", "z [m]")
    )


def _draw_shoe(ax, semi_axes, colour: str, label: str) -> None:
    """The top of a shoe last (the half-ellipsoid above its sole) as a
    wireframe: lines along the path's direction and across it."""
    a, b, c = semi_axes
    phi = np.linspace(0.0, math.pi, 25)
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 9)
    style = {"color": colour, "lw": 0.5, "alpha": 0.6}
    for k, t in enumerate(theta):
        ax.plot(
            a * np.cos(phi) * np.cos(t),
            b * np.sin(t) * np.ones_like(phi),
            c * np.sin(phi) * np.cos(t),
            **style,
            label=label if k == len(theta) // 2 else None,
        )
    for p in phi[::4]:
        ax.plot(
            a * math.cos(p) * np.cos(theta),
            b * np.sin(theta),
            c * math.sin(p) * np.cos(theta),
            **style,
        )


def plot_grinding_paths_3d(results: dict, path_without_suffix) -> list[Path]:
    """Fig. 5 for each method: the grinding path's original and refined
    paths of E in the shoe's frame H, the intended one and both shoes."""

    def draw(ax, result):
        scenario = result.scenario
        for variant, colour in (("first", "0.65"), ("second", "0.3")):
            shoe = shoe_geometry(scenario, variant)
            _draw_shoe(ax, shoe.semi_axes, colour, f"{variant} shoe")
        policies = original_and_refined(result.initial_policy, result.refined_policy)
        draw_policy_paths(
            ax,
            policies,
            result.target,
            ROLLOUT_STEP,
            plane=None,
            to_frame=to_shoe_frame(scenario),
            target_label="intended (second shoe)",
        )

    return _method_panels(
        results,
        draw,
        grinding_outcome,
        path_without_suffix,
        ("x_H (heel to toe) [m]", "y_H [m]", "z_H [m]"),
    )


def pole_axes(result, progress=POLE_POINTS) -> list[tuple[np.ndarray, ...]]:
    """Where the poles meet and which way each points, at each ``progress``
    of the refined absolute policy with the held relative pose: (p1, z1,
    p2, z2), arm 1's E (pole 1's tip) and the unit vector from it back to
    its gripper, arm 2's frame (the socket's mouth) and the unit vector from
    it to pole 2's gripper, in the world [m]."""
    p_r, q_r = relative_pose(result.station.scenario)
    rollout = result.refined_policy.rollout(ROLLOUT_STEP, 1.0)
    axes = []
    for s in progress:
        k = min(int(np.searchsorted(rollout.progress, s)), rollout.progress.size - 1)
        p1, q1, p2, q2 = arm_poses(rollout.p[k], rollout.q[k], p_r, q_r)
        axes.append((p1, -_rotation(q1)[:, 2], p2, _rotation(q2)[:, 2]))
    return axes


def _rotation(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return Quaternion(q / np.linalg.norm(q)).rotation()


def plot_bimanual_paths_3d(results: dict, path_without_suffix) -> list[Path]:
    """An analogue of Fig. 7 for each method: the absolute path of the
    bimanual carry (original, refined, intended) and the poles held by the
    two arms at five points of the refined policy."""

    def draw(ax, result):
        policies = original_and_refined(result.initial_policy, result.refined_policy)
        draw_policy_paths(ax, policies, result.target, ROLLOUT_STEP, plane=None)

    def marks(ax, result, size):
        # The poles are longer than the path's box (over half a metre
        # each): drawn as their directions, POLE_MARK of the box long.
        length = POLE_MARK * size
        for k, (p1, z1, p2, z2) in enumerate(pole_axes(result)):
            for p, z, colour, label in (
                (p1, z1, "C3", "pole 1 (arm 1), direction"),
                (p2, z2, "C4", "pole 2 (arm 2), direction"),
            ):
                segment = np.column_stack((p, p + length * z))
                ax.plot(*segment, color=colour, lw=1.8, label=label if k == 0 else None)

    return _method_panels(
        results,
        draw,
        bimanual_outcome,
        path_without_suffix,
        ("x [m]", "y [m]", "z [m]"),
        marks,
    )


__all__ = [
    "MIN_ASPECT",
    "POLE_MARK",
    "POLE_POINTS",
    "ROLLOUT_STEP",
    "bimanual_outcome",
    "grinding_outcome",
    "method_label",
    "pih_outcome",
    "plot_bimanual_paths_3d",
    "plot_grinding_paths_3d",
    "plot_pih_paths_3d",
    "pole_axes",
]

"""The Panda shoe-grinding transfer (Section IV, experiment 2): ``panda-grinding``.

A grinding path demonstrated on one shoe is adapted to another, one size
larger: the operator pushes the grinder forward and backward along the
policy and presses it onto the new shoe over several passes, a last pass
teaches the speed, and the refined policy grinds the new shoe with the
demonstrated force.

The station is built by :mod:`kinrefine.diagrams.panda_grinding_station`,
its parameters in :mod:`kinrefine.diagrams.panda_grinding_scenario`; this
module runs the session (:func:`run_panda_grinding`), the autonomous replay
(:func:`replay_policy`), judges the force along the path
(:func:`force_along_path`) and writes the outputs (:func:`write_outputs`).

Decisions, findings and the ``metrics.json`` keys:
``docs/experiments/panda-grinding.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from kinrefine.diagrams.methods import method_metrics, with_method
from kinrefine.diagrams.panda_grinding_scenario import (
    PAPER_METHOD,
    VELOCITY_PASS_GAINS,
    PandaGrindingScenario,
    fit_policy,
    shoe_geometry,
)
from kinrefine.diagrams.panda_grinding_station import (
    make_grinding_station,
    start_run,
)
from kinrefine.diagrams.pass_plan import LegProgress
from kinrefine.diagrams.path_plots import draw_policy_paths, pass_policies
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    collect_logs,
    force_window,
    outcome_timing,
    pass_metrics,
    replay_autonomously,
    scenario_dict,
    simulation_metrics,
    velocity_pass_metrics,
    write_session_outputs,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
)
from kinrefine.systems.cdmp import CartesianDmp

FORCE_MEDIAN_WINDOW = 21
"""Samples (ms) of the moving median the band is judged on (module doc)."""


def smoothed_force(logs) -> np.ndarray:
    """|f| of the contact at every logged sample, through a 21 ms moving
    median (module docstring) [N]."""
    force = np.linalg.norm(logs["f_contact"].data(), axis=0)
    return median_filter(force, size=FORCE_MEDIAN_WINDOW, mode="nearest")


def force_along_path(logs, start: float, end: float, scenario) -> dict:
    """The contact force against progress in [start, end] of a replay, and
    its band statistics (``force_min_N``, ``force_max_N``, ``force_mean_N``,
    ``in_band_fraction``, ``in_band``; over ``band_progress``)."""
    times = logs["progress"].sample_times()
    window = (times > start) & (times <= end)
    force = smoothed_force(logs)[window]
    progress = logs["progress"].data()[0, window]
    low, high = scenario.band_progress
    # The first arrival: a replay that dwells at the end adds no path.
    forward = np.concatenate(([True], np.diff(progress) > 0.0))
    inside = forward & (progress >= low) & (progress <= high)
    band_low, band_high = scenario.band_N
    values = force[inside]
    if values.size == 0:
        return {
            "force_min_N": 0.0,
            "force_max_N": 0.0,
            "force_mean_N": 0.0,
            "in_band_fraction": 0.0,
            "in_band": False,
        }
    within = (values >= band_low) & (values <= band_high)
    return {
        "force_min_N": float(values.min()),
        "force_max_N": float(values.max()),
        "force_mean_N": float(values.mean()),
        "in_band_fraction": float(np.mean(within)),
        "in_band": bool(np.all(within)),
    }


def replay_policy(
    policy: CartesianDmp, scenario: PandaGrindingScenario, shoe_variant: str
) -> tuple[dict, dict]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station with the
    ``shoe_variant`` shoe, without operator.

    Returns the replay's metrics (those of :func:`force_along_path`, and
    ``max_force_N``, ``tripped``, ``stop_progress``, ``duration_s``,
    ``wall_s``, ``realtime_factor``) and its logs.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    station = make_grinding_station(
        policy, scenario, shoe_variant=shoe_variant, with_operator=False
    )
    outcome, logs = replay_autonomously(
        start_run(station, operator_holds=False),
        3.0 * policy.tau,
        chunk=0.05,
        settle_s=0.3,
    )
    metrics = force_along_path(logs, outcome["start"], outcome["end"], scenario)
    force = np.linalg.norm(logs["f_contact"].data(), axis=0)
    metrics.update(
        {
            "max_force_N": float(force.max()),
            "tripped": outcome["tripped"],
            "stop_progress": outcome["stop_progress"],
            **outcome_timing(outcome),
        }
    )
    return metrics, logs


@dataclass(kw_only=True)
class PandaGrindingResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the policy
    after the velocity pass, the scenario, the replays' logs by name and
    the phases' time spans."""

    final_policy: CartesianDmp
    scenario: PandaGrindingScenario
    replay_logs: dict
    phases: dict


def run_panda_grinding(
    scenario: PandaGrindingScenario | None = None,
    *,
    first_shoe_replay: bool = True,
    progress=None,
) -> PandaGrindingResult:
    """Run the transfer: replays before, the passes, the velocity pass, the
    final replay on the second shoe.

    Args:
        scenario: the parameters (defaults if None).
        first_shoe_replay: also replay the original policy on the first shoe
            (the demonstration's own force; metrics ``first_shoe_replay``).
        progress: if given, called every 50 ms of simulated session with
            the simulated time [s] and the estimated fraction of the guided
            session done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`),
            e.g. a :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = PandaGrindingScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "panda-grinding")
    dmp = fit_policy(scenario)
    replay_logs = {}
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["nominal"] = {
        "force_N": scenario.nominal_force_N,
        "band_N": list(scenario.band_N),
        "band_progress": list(scenario.band_progress),
        "pressing_depth_m": scenario.pressing_depth(),
    }
    wall_replays, sim_replays = 0.0, 0.0
    replays = [("initial_replay", "second")]
    if first_shoe_replay:
        replays.insert(0, ("first_shoe_replay", "first"))
    for name, variant in replays:
        metrics[name], replay_logs[name] = replay_policy(dmp, scenario, variant)
        wall_replays += metrics[name]["wall_s"]
        sim_replays += metrics[name]["duration_s"]

    station = make_grinding_station(dmp, scenario, shoe_variant="second")
    run = start_run(station, operator_holds=True)
    wall_start = time.perf_counter()
    session = GuidedSession(run.simulator, station.stack, run.stack_context, dmp)
    watch = LegProgress(progress, station.operator.plan, scenario.operator.turn_pause)
    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < scenario.max_session_time,
        on_velocity_pass=lambda: station.controller.SetStiffness(
            run.controller_context, VELOCITY_PASS_GAINS
        ),
    )
    snapshots, session_end, refined = session.snapshots, session.end, session.refined
    logs = collect_logs(station.loggers, run.root)
    session_wall = time.perf_counter() - wall_start

    times = logs["progress"].sample_times()
    contact = np.linalg.norm(logs["f_contact"].data(), axis=0)
    metrics["passes"] = pass_metrics(
        snapshots, station.target, 0.0, force_window(times, contact)
    )
    phases = {
        f"pass {index}": (snapshots[index - 1]["time"], snapshots[index]["time"])
        for index in range(1, len(snapshots))
    }
    final, velocity_metrics = velocity_pass_metrics(
        session, logs, scenario, times, contact
    )
    if velocity_metrics is not None:
        metrics["velocity_pass"] = velocity_metrics
        phases["velocity"] = (session.velocity_started, session_end)

    metrics["final_replay"], replay_logs["final_replay"] = replay_policy(
        final, scenario, "second"
    )
    metrics["simulation"] = simulation_metrics(
        session_end + sim_replays + metrics["final_replay"]["duration_s"],
        session_wall + wall_replays + metrics["final_replay"]["wall_s"],
    )
    return PandaGrindingResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        final_policy=final,
        target=station.target,
        scenario=scenario,
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        phases=phases,
    )


def write_outputs(result: PandaGrindingResult, out) -> list[Path]:
    """metrics.json and the figures of a session under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_grinding_paths(result, path)),
            ("force_along_path", lambda path: plot_force_along_path(result, path)),
        ],
    )


def to_shoe_frame(scenario: PandaGrindingScenario):
    """A function mapping (K, 3) world points to the shoe's frame H: the
    frame the path figures are drawn in (x_H heel to toe, z_H up)."""
    X_HW = scenario.X_WH.inverse()
    R_HW, p_HW = X_HW.rotation().matrix(), X_HW.translation()

    def in_H(points):
        return np.asarray(points) @ R_HW.T + p_HW

    return in_H


def plot_grinding_paths(result: PandaGrindingResult, path_without_suffix) -> list[Path]:
    """Original and refined paths of E, the intended one and both shoes, in
    the path's plane (H's x-z plane)."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.scenario
    in_H = to_shoe_frame(scenario)
    policies = pass_policies(result.initial_policy, result.snapshots)
    phi = np.linspace(0.0, math.pi, 200)
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.4), layout="constrained"
        )
        for variant, colour in (("first", "0.6"), ("second", "0.3")):
            a, _, c = shoe_geometry(scenario, variant).semi_axes
            ax.plot(
                a * np.cos(phi),
                c * np.sin(phi),
                color=colour,
                lw=1.5,
                label=f"{variant} shoe",
            )
        draw_policy_paths(
            ax,
            policies,
            result.target,
            TIME_STEP,
            to_frame=in_H,
            target_label="intended (second shoe)",
        )
        ax.set_xlabel("x_H (heel to toe) [m]")
        ax.set_ylabel("z_H [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="lower center", ncols=2)
        return save_figure(figure, path_without_suffix)


def plot_force_along_path(
    result: PandaGrindingResult, path_without_suffix
) -> list[Path]:
    """Contact force against progress in the replays, with the band."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.scenario
    low, high = scenario.band_N
    labels = {
        "first_shoe_replay": "original, first shoe",
        "initial_replay": "original, second shoe",
        "final_replay": "refined, second shoe",
    }
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.2), layout="constrained"
        )
        start, end = scenario.band_progress
        ax.fill_between(
            [start, end], [low, low], [high, high], color="0.85", label="band"
        )
        for index, (name, label) in enumerate(labels.items()):
            if name not in result.replay_logs:
                continue
            logs = result.replay_logs[name]
            progress = logs["progress"].data()[0]
            forward = np.concatenate(([True], np.diff(progress) > 0.0))
            ax.plot(
                progress[forward],
                smoothed_force(logs)[forward],
                color=f"C{index}",
                label=label,
            )
        ax.axhline(scenario.nominal_force_N, color="k", ls=":", lw=0.8)
        ax.set_xlabel("progress [-]")
        ax.set_ylabel("contact force [N]")
        ax.set_xlim(0.0, 1.0)
        ax.legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "FORCE_MEDIAN_WINDOW",
    "PandaGrindingResult",
    "force_along_path",
    "plot_force_along_path",
    "plot_grinding_paths",
    "replay_policy",
    "run_panda_grinding",
    "smoothed_force",
    "to_shoe_frame",
    "write_outputs",
]

"""The UR10 actuator assembly session (Section IV, experiment 3): ``ur10-assembly``.

:func:`run_ur10_assembly` guides the policy through the scenario's passes on
the station of :mod:`kinrefine.diagrams.ur10_station` (parameters in
:mod:`kinrefine.diagrams.ur10_scenario`), then replays the refined policy
autonomously under the force guard (:func:`replay_policy`) and measures
the insertion; :func:`write_outputs` writes metrics.json and the figures.
Usage::

    result = run_ur10_assembly(Ur10AssemblyScenario())
    write_outputs(result, "out/ur10-assembly")

Status, decisions and findings (with their commands):
``docs/experiments/ur10-assembly.md``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from kinrefine.diagrams.methods import (
    method_metrics,
    with_method,
)
from kinrefine.diagrams.pass_plan import LegProgress
from kinrefine.diagrams.path_plots import (
    draw_bore_section,
    draw_policy_paths,
    pass_policies,
)
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    attempt_metrics,
    collect_logs,
    force_window,
    outcome_timing,
    pass_metrics,
    plot_session_signals,
    replay_autonomously,
    run_autonomously,
    scenario_dict,
    simulation_metrics,
    write_session_outputs,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
)
from kinrefine.diagrams.ur10_scenario import (
    PAPER_METHOD,
    Ur10AssemblyScenario,
    fit_policy,
    learning_gain,
    scheduled_gain,
)
from kinrefine.diagrams.ur10_station import Ur10Station, make_ur10_station, start_run
from kinrefine.models.environments import (
    effective_normal_stiffness,
    set_point_stiffness,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.stiff_arm import tcp_compliance

AUTONOMY = {"chunk": 0.02, "settle_s": 0.5, "after_trip_s": 0.2}
"""How the policy runs on its own (:func:`~kinrefine.diagrams.session.
run_autonomously`): half a second for the transformation system to settle
onto the end pose (tau / 12.5 = 0.4 s); after a trip, 0.2 s for the stop
to settle (the contact's push backs the policy off)."""


def contact_oscillation(
    times, force, *, window_s: float = 0.1, smoothing_s: float = 0.05
) -> dict:
    """The stability criterion of the contact force: no growing oscillation.

    The oscillation is |f| minus its centred moving average over
    ``smoothing_s`` (the slow part the operator and the path set); its RMS
    over consecutive windows of ``window_s`` is the amplitude a(k).  Over
    the samples in contact (|f| > 0.5 N, windows with contact only):

    * ``amplitude_max_N``: max a(k);
    * ``growth``: a of the last contact window over a of the first (> 1:
      the oscillation grew);
    * ``stable``: amplitude_max_N below 2 N (a tenth of the operator's
      20 N push; a 1 kHz chatter between contact and separation at
      3.75e4 N/m is tens of newtons) and growth <= 1.

    Returns the dict above; with no contact, amplitude 0, growth 1, stable.
    """
    times = np.asarray(times, float)
    force = np.asarray(force, float)
    dt = float(np.median(np.diff(times))) if times.size > 1 else TIME_STEP
    width = max(1, round(smoothing_s / dt))
    kernel = np.ones(width) / width
    # Padded with the end values: zero padding would read the ends of a
    # contact as a jump.
    padded = np.pad(force, (width // 2, width - 1 - width // 2), mode="edge")
    slow = np.convolve(padded, kernel, mode="valid")
    fast = force - slow
    per_window = max(1, round(window_s / dt))
    amplitudes = []
    for start in range(0, force.size - per_window + 1, per_window):
        chunk = slice(start, start + per_window)
        if np.all(force[chunk] > 0.5):
            amplitudes.append(float(np.sqrt(np.mean(fast[chunk] ** 2))))
    if not amplitudes:
        return {"amplitude_max_N": 0.0, "growth": 1.0, "stable": True, "windows": 0}
    growth = amplitudes[-1] / max(amplitudes[0], 1e-9)
    peak = max(amplitudes)
    return {
        "amplitude_max_N": peak,
        "growth": growth,
        "stable": bool(peak < 2.0 and growth <= 1.0),
        "windows": len(amplitudes),
    }


@dataclass(kw_only=True)
class Ur10AssemblyResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the
    housing's pose X_WH, the bore's radius, depth and clearance, and the
    replay's logs."""

    X_WH: RigidTransform
    bore: dict
    replay_logs: dict
    scenario: Ur10AssemblyScenario | None = None


def _window(times, start, end):
    return (times > start) & (times <= end)


def _contact_magnitude(logs) -> np.ndarray:
    return np.linalg.norm(logs["contact"].data(), axis=0)


def contact_after_session(scenario: Ur10AssemblyScenario, stiffened: bool):
    """``scenario`` with the contact stiffness its session ended on (the
    jump's, if the session ``stiffened``)."""
    if scenario.stiffness_jump_factor == 1.0 or not stiffened:
        return scenario
    return dataclasses.replace(
        scenario,
        contact_stiffness=scenario.contact_stiffness * scenario.stiffness_jump_factor,
        stiffness_jump_factor=1.0,
    )


def stiffen_contact(station: Ur10Station, run, scenario: Ur10AssemblyScenario):
    """The housing and the part take ``stiffness_jump_factor`` times their
    point stiffness in the running simulation (1: nothing changes)."""
    if scenario.stiffness_jump_factor == 1.0:
        return
    scene_graph = station.scene_graph
    set_point_stiffness(
        scene_graph,
        scene_graph.GetMyMutableContextFromRoot(run.root),
        station.plant.get_source_id(),
        (*station.housing.collision_geometry_ids, station.part_geometry_id),
        scenario.contact_stiffness * scenario.stiffness_jump_factor,
    )


def _depth(station: Ur10Station, logs, when: float) -> float:
    """Depth of E (the part's tip) below the bore's entry at ``when`` [m]."""
    times = logs["p_WT"].sample_times()
    k = int(np.clip(np.searchsorted(times, when), 0, times.size - 1))
    p_HE = station.X_WH.inverse() @ logs["p_WT"].data()[:, k]
    return float(-p_HE[2])


def run_ur10_assembly(
    scenario: Ur10AssemblyScenario | None = None, *, progress=None
) -> Ur10AssemblyResult:
    """The session: the failing attempt, the guided passes, the replay.

    The learner's gain follows the operator's button (module docstring):
    ``free_space_learning_fraction`` while the robot's progress is below
    ``button_release_progress``, ``learning_fraction`` beyond it.

    ``progress``, if given, is called every 50 ms of simulated session with
    the simulated time [s] and the estimated fraction of the guided session
    done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = Ur10AssemblyScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "ur10-assembly")
    dmp = fit_policy(scenario)
    station = make_ur10_station(dmp, scenario)
    run = start_run(station)
    wall_start = time.perf_counter()
    attempt = run_autonomously(run, 1.5 * dmp.tau, **AUTONOMY)
    resyncs = station.stack.GetOutputPort("resynchronisations")
    session = GuidedSession(
        run.simulator,
        station.stack,
        run.stack_context,
        dmp,
        snapshot_extra=lambda: {
            "resynchronisations": float(resyncs.Eval(run.stack_context)[0])
        },
        first_extra={"resynchronisations": 0.0},
    )

    K_free = learning_gain(dmp, scenario, scenario.free_space_learning_fraction)
    K_contact = learning_gain(
        dmp, scenario, reference_stiffness=effective_contact_stiffness(station)
    )
    if not scenario.contact_learns_orientation:
        K_contact[3:] = 0.0
    nu_port = station.stack.GetOutputPort("nu")
    if station.scheduler is not None:
        scheduler_context = station.scheduler.GetMyContextFromRoot(run.root)
        scheduler_port = {
            name: station.scheduler.GetOutputPort(name)
            for name in ("K_l", "phase_gains")
        }
    station.operator.TakeHold(run.operator_context, run.progress())
    watch = LegProgress(
        progress,
        station.operator.plan,
        scenario.operator.turn_pause,
        start=run.progress(),
        start_time=run.time,
    )
    session_end = attempt["end"] + scenario.max_session_time
    stiffened = []

    def advance(dt):
        # The paper's wrist button (free-space gain until the release
        # progress, the contact gain after it), the gain following |nu|,
        # set every gain_period_s.
        stop = run.time + dt
        # The contact stiffens when the operator starts the jump's pass.
        if not stiffened and station.pass_of_leg[run.leg()] + 1 >= (
            scenario.stiffness_jump_pass
        ):
            stiffened.append(run.time)
            stiffen_contact(station, run, scenario)
        while run.time < stop - 1e-9:
            nu = nu_port.Eval(run.stack_context)[0]
            K = scheduled_gain(K_free, K_contact, run.progress(), nu, scenario)
            if station.scheduler is not None:
                K[:3] = scheduler_port["K_l"].Eval(scheduler_context)[0]
                station.stack.SetPhaseGains(
                    run.stack_context,
                    *scheduler_port["phase_gains"].Eval(scheduler_context),
                )
            station.stack.SetGain(run.stack_context, K)
            run.simulator.AdvanceTo(min(run.time + scenario.gain_period_s, stop))

    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < session_end,
        advance=advance,
        velocity_pass=False,
    )
    snapshots, session_end, refined = session.snapshots, session.end, session.refined
    session_wall = time.perf_counter() - wall_start
    logs = collect_logs(station.loggers, run.root)

    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["contact_stiffness_N_per_m"] = effective_contact_stiffness(station)
    metrics["initial_attempt"] = attempt_metrics(
        attempt,
        depth_m=_depth(station, logs, attempt["end"]),
        max_force_N=float(contact[_window(times, 0.0, attempt["end"])].max()),
    )
    force = force_window(times, contact)

    def between(index, previous, snapshot):
        window = _window(times, previous, snapshot["time"])
        return {
            **force(index, previous, snapshot),
            "stability": contact_oscillation(times[window], contact[window]),
            "resynchronisations": snapshot["resynchronisations"]
            - snapshots[index - 1]["resynchronisations"],
            "lateral_error_m": lateral_errors(snapshot["policy"], station),
            "wrist_deflection_max_m": wrist_deflection(
                logs, previous, snapshot["time"]
            ),
        }

    metrics["passes"] = pass_metrics(snapshots, station.target, attempt["end"], between)
    metrics["passes"][0]["lateral_error_m"] = lateral_errors(dmp, station)

    # The replay meets the contact the session ended on.
    replay, replay_logs = replay_policy(
        refined, contact_after_session(scenario, bool(stiffened)), target_for=dmp
    )
    metrics["final_replay"] = replay
    metrics["simulation"] = simulation_metrics(
        session_end + replay["duration_s"], session_wall + replay["wall_s"]
    )
    housing = station.housing
    return Ur10AssemblyResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        target=station.target,
        X_WH=station.X_WH,
        bore={
            "radius": housing.radius,
            "depth": housing.depth,
            "clearance": housing.clearance,
        },
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        scenario=scenario,
    )


LATERAL_PROGRESS = (0.7, 0.8, 0.85, 0.87, 0.88, 0.9, 0.95, 1.0)
"""Where :func:`lateral_errors` reads the policy: the hover, the descent,
the entry (0.88) and the bore."""


def lateral_errors(policy: CartesianDmp, station: Ur10Station) -> dict:
    """Horizontal distance of ``policy`` (nu = 1) to the intended path at
    the progress values of :data:`LATERAL_PROGRESS` [m], keyed "0.88" etc."""
    rollout = policy.rollout(TIME_STEP, 1.0, duration=policy.tau)
    errors = {}
    for sigma in LATERAL_PROGRESS:
        k = min(int(np.searchsorted(rollout.progress, sigma)), len(rollout.p) - 1)
        target, _ = station.target.pose(sigma)
        errors[f"{sigma:g}"] = float(np.linalg.norm((target - rollout.p[k])[:2]))
    return errors


def effective_contact_stiffness(station: Ur10Station) -> float:
    """k of the part against the housing in series with the arm at E [N/m].

    The part's and the housing's point stiffnesses in series
    (:func:`~kinrefine.models.environments.effective_normal_stiffness`),
    then in series with the arm's lateral stiffness at E at q_home
    (:func:`~kinrefine.systems.stiff_arm.tcp_compliance`, x and y mean):
    what a lateral shift of the desired path meets in the bore.  With the
    compliant wrist, the device's lateral stiffness is in series too.
    """
    arm = station.arm
    context = arm.controller_plant.CreateDefaultContext()
    compliance = tcp_compliance(
        arm.controller_plant, context, arm.controller_tool.frame_E, arm.kp
    )
    k_arm = 2.0 / (compliance[0, 0] + compliance[1, 1])
    k_contact = effective_normal_stiffness(
        station.housing.stiffness, station.housing.stiffness
    )
    k = effective_normal_stiffness(k_contact, k_arm)
    if station.compliant is not None:
        k = effective_normal_stiffness(k, station.compliant.lateral_stiffness)
    return float(k)


def wrist_deflection(logs, start: float, end: float) -> float:
    """Largest lateral deflection of the compliant wrist in (start, end] [m]
    (0 without the device)."""
    if "wrist" not in logs:
        return 0.0
    times = logs["wrist"].sample_times()
    window = _window(times, start, end)
    if not np.any(window):
        return 0.0
    xy = logs["wrist"].data()[0:2, window]
    return float(np.linalg.norm(xy, axis=0).max())


def replay_policy(
    policy: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    *,
    target_for: CartesianDmp,
) -> tuple[dict, dict]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station, without operator.

    Returns the metrics (``depth_m``, ``max_force_N``, ``tripped``,
    ``success``, ``duration_s``, ``wall_s``, ``realtime_factor``,
    ``stability``) and the logs.  ``success`` is the scenario's metric:
    the guard did not trip, the depth is within ``depth_tolerance_m`` of
    ``insertion_depth_m``, the peak contact force is below
    ``force_limit_N`` and :func:`contact_oscillation` finds the contact
    stable.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    quiet = dataclasses.replace(scenario, passes=[])
    station = make_ur10_station(policy, quiet, target_for=target_for)
    outcome, logs = replay_autonomously(
        start_run(station), 2.0 * policy.tau, **AUTONOMY
    )
    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    depth = _depth(station, logs, outcome["end"])
    window = _window(times, outcome["start"], outcome["end"])
    max_force = float(contact[window].max()) if np.any(window) else 0.0
    stability = contact_oscillation(times[window], contact[window])
    success = (
        not outcome["tripped"]
        and abs(depth - scenario.insertion_depth_m) <= scenario.depth_tolerance_m
        and max_force < scenario.force_limit_N
        and stability["stable"]
    )
    return (
        {
            "depth_m": depth,
            "max_force_N": max_force,
            "tripped": outcome["tripped"],
            "success": bool(success),
            **outcome_timing(outcome),
            "stability": stability,
            "wrist_deflection_max_m": wrist_deflection(
                logs, outcome["start"], outcome["end"]
            ),
        },
        logs,
    )


def write_outputs(result: Ur10AssemblyResult, out) -> list[Path]:
    """metrics.json, the paths with the bore and the contact force under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_paths(result, path)),
            ("forces", lambda path: plot_forces(result, path)),
        ],
    )


def plot_paths(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Original and refined paths of E near the housing, the intended one,
    and the band the part's axis fits in (the bore's clearance about its
    axis, from the entry to the bottom): the bore's walls themselves are
    20 mm off, outside the view."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    centre = result.X_WH.translation()
    policies = pass_policies(result.initial_policy, result.snapshots)
    with paper_style():
        figure, axes = plt.subplots(
            1, 2, figsize=(DOUBLE_COLUMN_WIDTH, 3.2), layout="constrained"
        )
        for ax, i in zip(axes, (0, 1)):
            draw_policy_paths(
                ax, policies, result.target, TIME_STEP, plane=(i, 2), from_progress=0.75
            )
            draw_bore_section(
                ax,
                centre[i],
                centre[2],
                result.bore["clearance"],
                result.bore["depth"],
                "where the part's axis fits (clearance)",
            )
            ax.set_xlim(centre[i] - 0.01, centre[i] + 0.01)
            ax.set_xlabel("xyz"[i] + " of E [m]")
            ax.set_ylabel("z of E [m]")
        # Below the axes: inside, it would hide the paths' turn to the bore.
        figure.legend(
            *axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3
        )
        return save_figure(figure, path_without_suffix)


def plot_forces(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Contact force and progress over the session and the replay."""
    return plot_session_signals(
        [
            ("session", result.logs, _contact_magnitude(result.logs)),
            (
                "final replay",
                result.replay_logs,
                _contact_magnitude(result.replay_logs),
            ),
        ],
        result.metrics["scenario"]["force_limit_N"],
        path_without_suffix,
        force_ylabel="contact |f| [N]",
        signals=("progress", "nu"),
    )


# Ur10AssemblyScenario: the scenario registry's class of this module.
__all__ = [
    "AUTONOMY",
    "LATERAL_PROGRESS",
    "Ur10AssemblyResult",
    "Ur10AssemblyScenario",
    "contact_after_session",
    "contact_oscillation",
    "effective_contact_stiffness",
    "lateral_errors",
    "plot_forces",
    "plot_paths",
    "replay_policy",
    "run_ur10_assembly",
    "stiffen_contact",
    "wrist_deflection",
    "write_outputs",
]

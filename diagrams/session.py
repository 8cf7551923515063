"""The session layer every scenario runs on: the guided session, its
metrics, the autonomous run and the writing of outputs.

* :class:`SessionResult`: what a session returns (metrics, policies, the
  intended path, logs, snapshots).
* :class:`GuidedSession`: the operator's passes
  (:func:`~kinrefine.diagrams.pass_plan.run_pass_plan`), a snapshot of the
  refined policy at the end of each pass, and the velocity pass (K_l = 0,
  Section III); the point scenario and the robot scenarios run theirs on
  it.
* :func:`blended_target_path`: the operator's intended path, the policy's
  path blended into the scenario's over a stretch of progress.
* :func:`run_autonomously` and :func:`replay_autonomously`: the policy
  executed on its own (nu_cmd = 1, K_l = 0) on a
  :class:`~kinrefine.diagrams.station.StationRun`, until the force guard
  trips or the policy has settled; the replay also returns the logs.
* Metrics: :func:`policy_error` (a policy's path against the intended
  one), :func:`pass_metrics` (one entry a snapshot), :func:`force_window`
  (a pass's peak force, duration and realtime factor),
  :func:`speed_profile_from_logs` (eq 11 from the velocity pass) and
  :func:`velocity_pass_metrics`, :func:`attempt_metrics`,
  :func:`outcome_timing`, :func:`simulation_metrics`, :func:`window_max`.
* Outputs: :func:`scenario_dict` (a scenario as JSON data),
  :func:`write_metrics` and :func:`write_session_outputs` (``metrics.json``
  and the figures under one folder), :func:`plot_session_signals` (the
  contact force, nu and progress over a session and its replay).

A scenario module keeps what is its own: its scene and station, its pass
plan, what it does at a tick of the session (``advance``), and its success
metric.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform

from kinrefine.diagrams.metrics import nearest
from kinrefine.diagrams.pass_plan import run_pass_plan
from kinrefine.diagrams.station import TIME_STEP, StationRun
from kinrefine.models.files import atomic_write_text
from kinrefine.models.quaternions import rotation_angle_between
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.human_operator import TargetPath


@dataclass(kw_only=True)
class SessionResult:
    """What every scenario's session returns; each scenario's result adds
    its own fields.

    Attributes:
        metrics: what ``metrics.json`` holds.
        initial_policy: the policy the session started from.
        refined_policy: the stack's policy at the end of the session.
        target: the operator's intended path.
        logs: the session's logs by name.
        snapshots: the policy at the start and at the end of each pass
            (:class:`GuidedSession`).
    """

    metrics: dict
    initial_policy: CartesianDmp
    refined_policy: CartesianDmp
    target: TargetPath
    logs: dict
    snapshots: list


class GuidedSession:
    """The guided passes of one session on a running diagram.

    ``learner`` is the system that refines the policy (``SetGain``,
    ``refined_policy``; the stack), ``learner_context`` its context.  The
    first snapshot is ``policy`` at the current time; :meth:`run` adds one
    at the end of each pass.  Each snapshot is a dict: ``time`` [s],
    ``policy``, ``wall`` (the pass's wall time [s]) and what
    ``snapshot_extra()`` returns (``first_extra`` for the first).

    After :meth:`run`: ``end`` (the session's simulated end [s]),
    ``velocity_started`` (the velocity pass's start [s] or None),
    ``velocity_wall`` (its wall time [s]) and ``refined`` (the policy at
    the end).  ``velocity_started`` is set while the session runs, for an
    ``advance`` that acts in the velocity pass.
    """

    def __init__(
        self,
        simulator,
        learner,
        learner_context,
        policy: CartesianDmp,
        *,
        snapshot_extra: Callable[[], dict] | None = None,
        first_extra: dict | None = None,
    ):
        self._simulator = simulator
        self._learner = learner
        self._learner_context = learner_context
        self._snapshot_extra = snapshot_extra
        self.snapshots = [
            {"time": self.time, "policy": policy, "wall": 0.0, **(first_extra or {})}
        ]
        self.velocity_started = None
        self.velocity_wall = None
        self.end = None
        self.refined = None
        self._pass_wall = time.perf_counter()

    @property
    def time(self) -> float:
        """The simulated time now [s]."""
        return self._simulator.get_context().get_time()

    def run(
        self,
        current_leg: Callable[[], int],
        pass_of_leg,
        *,
        keep_going: Callable[[], bool],
        advance: Callable[[float], None] | None = None,
        on_velocity_pass: Callable[[], None] | None = None,
        velocity_pass: bool = True,
    ) -> GuidedSession:
        """Run the plan until it is done or ``keep_going()`` turns False.

        ``advance(dt)`` advances the simulation by dt (default: the
        simulator alone); ``current_leg()`` is the operator's leg now.  With
        ``velocity_pass``, the first velocity-pass leg sets K_l = 0 and
        calls ``on_velocity_pass()`` (the scenario's stiffening).
        """
        simulator = self._simulator
        self._pass_wall = time.perf_counter()

        def pass_ended():
            now = time.perf_counter()
            snapshot = {
                "time": self.time,
                "policy": self._learner.refined_policy(self._learner_context),
                "wall": now - self._pass_wall,
            }
            if self._snapshot_extra is not None:
                snapshot.update(self._snapshot_extra())
            self.snapshots.append(snapshot)
            self._pass_wall = now

        def started_velocity_pass():
            # No learning in the velocity pass (Section III).
            self._learner.SetGain(self._learner_context, np.zeros(6))
            if on_velocity_pass is not None:
                on_velocity_pass()
            self.velocity_started = self.time
            self._pass_wall = time.perf_counter()

        run_pass_plan(
            advance or (lambda dt: simulator.AdvanceTo(self.time + dt)),
            current_leg,
            pass_of_leg,
            keep_going=keep_going,
            on_pass_end=pass_ended,
            on_velocity_pass=started_velocity_pass if velocity_pass else None,
        )
        self.end = self.time
        self.velocity_wall = time.perf_counter() - self._pass_wall
        self.refined = self._learner.refined_policy(self._learner_context)
        return self


def blended_target_path(
    dmp: CartesianDmp, blend_start: float, blend_end: float, blend
) -> TargetPath:
    """The operator's target: the policy's path (nu = 1) blended into another.

    Each pose X_WT(s) of the policy's rollout becomes ``blend(w,
    X_WT)`` (a RigidTransform), w(s) a minimum-jerk step from 0 at
    ``blend_start`` to 1 at ``blend_end`` (progress): the policy's path
    before the blend, the scenario's intended one after it.
    """
    base = TargetPath.from_rollout(dmp.rollout(TIME_STEP, 1.0))
    p = np.empty_like(base.p)
    q = np.empty_like(base.q)
    span = blend_end - blend_start
    for k, sigma in enumerate(base.progress):
        u = float(np.clip((sigma - blend_start) / span, 0.0, 1.0))
        w = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
        X_WT = blend(w, RigidTransform(Quaternion(base.q[k]), base.p[k]))
        p[k] = X_WT.translation()
        q[k] = X_WT.rotation().ToQuaternion().wxyz()
    return TargetPath(progress=base.progress, p=p, q=q)


def run_autonomously(
    run: StationRun,
    max_time: float,
    *,
    chunk: float,
    settle_s: float,
    after_trip_s: float = 0.0,
) -> dict:
    """nu_cmd = 1, K_l = 0, until the guard trips or the policy has settled.

    Advances in ``chunk`` seconds; stops ``settle_s`` after the progress
    first reaches 0.999 (the transformation system settling onto the end
    pose), or ``after_trip_s`` after the guard trips (the stop settling),
    or after ``max_time``.  Returns start and end time, wall time, whether
    it tripped, and the progress where it stopped.
    """
    station = run.station
    station.stack.SetGain(run.stack_context, np.zeros(6))
    station.drive.SetSpeed(run.drive_context, 1.0)
    start, wall = run.time, time.perf_counter()
    arrived = None
    while run.time < start + max_time:
        run.simulator.AdvanceTo(run.time + chunk)
        if run.tripped():
            if after_trip_s > 0.0:
                run.simulator.AdvanceTo(run.time + after_trip_s)
            break
        if run.progress() >= 0.999:
            arrived = run.time if arrived is None else arrived
            if run.time - arrived >= settle_s:
                break
    station.drive.SetSpeed(run.drive_context, 0.0)
    return {
        "start": start,
        "end": run.time,
        "wall": time.perf_counter() - wall,
        "tripped": run.tripped(),
        "stop_progress": run.progress(),
    }


def collect_logs(loggers: dict, root) -> dict:
    """{name: VectorLog} of a station's ``loggers`` in the root context."""
    return {name: logger.FindLog(root) for name, logger in loggers.items()}


def replay_autonomously(run: StationRun, max_time: float, **options):
    """:func:`run_autonomously` (``options`` as there) on a fresh station's
    run; returns (outcome, logs)."""
    outcome = run_autonomously(run, max_time, **options)
    return outcome, collect_logs(run.station.loggers, run.root)


def policy_error(dmp: CartesianDmp, target: TargetPath) -> dict:
    """Distance of a policy's path (forward, nu = 1) to the target path."""
    rollout = dmp.rollout(TIME_STEP, 1.0, duration=1.2 * dmp.tau)
    distance, index = nearest(rollout.p, target.p)
    angle = rotation_angle_between(rollout.q, target.q[index])
    end_p, end_q = target.pose(1.0)
    return {
        "position_rms_m": float(np.sqrt(np.mean(distance**2))),
        "position_max_m": float(distance.max()),
        "orientation_rms_rad": float(np.sqrt(np.mean(angle**2))),
        "orientation_max_rad": float(angle.max()),
        "end_position_error_m": float(np.linalg.norm(rollout.p[-1] - end_p)),
        "end_orientation_error_rad": float(
            rotation_angle_between(rollout.q[-1:], np.asarray(end_q)[None])[0]
        ),
    }


def window_max(times, values, start, end) -> float:
    """The largest of ``values`` at ``times`` in (start, end]; 0 if none."""
    window = (times > start) & (times <= end)
    return float(values[window].max()) if np.any(window) else 0.0


def pass_metrics(snapshots: list, target: TargetPath, start: float, between=None):
    """One entry a snapshot: its :func:`policy_error` against ``target``
    and, for each pass after the first snapshot, what ``between(index,
    previous, snapshot)`` returns (``previous`` the pass's start [s]: the
    previous snapshot's time, ``start`` for the first pass)."""
    entries, previous = [], start
    for index, snapshot in enumerate(snapshots):
        entry = policy_error(snapshot["policy"], target)
        if index > 0:
            if between is not None:
                entry.update(between(index, previous, snapshot))
            previous = snapshot["time"]
        entries.append(entry)
    return entries


def force_window(times, force) -> Callable:
    """A ``between`` for :func:`pass_metrics`: the pass's ``max_force_N``
    of ``force`` logged at ``times``, ``duration_s`` and
    ``realtime_factor``."""

    def between(index, previous, snapshot):
        duration = snapshot["time"] - previous
        return {
            "max_force_N": window_max(times, force, previous, snapshot["time"]),
            "duration_s": duration,
            "realtime_factor": duration / snapshot["wall"],
        }

    return between


def speed_profile_from_logs(refined, logs, started, scenario):
    """Eq (11) from the velocity pass: regress w_nu, replay, compare."""
    times = logs["nu"].sample_times()
    window = times >= started
    nu = logs["nu"].data()[0, window]
    progress = logs["progress"].data()[0, window]
    direction = logs["cdmp"].data()[14, window]
    forward = direction > 0
    final = refined.with_speed_profile(progress[forward], nu[forward])
    knots = np.asarray(scenario.velocity_profile, dtype=float)
    grid = np.linspace(0.1, 0.9, 81)
    # The operator's speed in progress per second, as a scaling of the
    # demonstrated speed: nu = speed * tau.
    target_nu = np.interp(grid, knots[:, 0], knots[:, 1]) * refined.tau
    replay = final.rollout(TIME_STEP, 1.0, duration=3.0 * refined.tau)
    replay_nu = np.interp(grid, replay.progress, _replayed_scaling(replay, refined))
    relative = (replay_nu - target_nu) / target_nu
    arrived = np.flatnonzero(replay.progress >= 0.999)
    return final, {
        "speed_profile_rms_relative_error": float(np.sqrt(np.mean(relative**2))),
        "duration_s": float(times[-1] - started),
        # Time the replay takes to 99.9 % of the path; None if it does not
        # get there within 3 tau (a profile that stalls the policy).
        "replay_duration_s": float(replay.t[arrived[0]]) if arrived.size else None,
    }


def _replayed_scaling(replay, refined):
    """The speed of a replay relative to the demonstrated speed: d progress/dt * tau."""
    rate = np.gradient(replay.progress, replay.t)
    return rate * refined.tau


def velocity_pass_metrics(session: GuidedSession, logs, scenario, times, force):
    """(final policy, metrics or None) of a robot session's velocity pass:
    :func:`speed_profile_from_logs` with the pass's ``max_force_N`` of
    ``force`` logged at ``times`` and its ``realtime_factor``; the refined
    policy and None if the session had no velocity pass."""
    started = session.velocity_started
    if started is None:
        return session.refined, None
    final, metrics = speed_profile_from_logs(session.refined, logs, started, scenario)
    duration = session.end - started
    metrics.update(
        {
            "max_force_N": window_max(times, force, started, session.end),
            "realtime_factor": duration / session.velocity_wall,
        }
    )
    return final, metrics


def outcome_timing(outcome: dict) -> dict:
    """``duration_s``, ``wall_s`` and ``realtime_factor`` of an autonomous
    run's outcome (:func:`run_autonomously`)."""
    duration = outcome["end"] - outcome["start"]
    return {
        "duration_s": duration,
        "wall_s": outcome["wall"],
        "realtime_factor": duration / outcome["wall"],
    }


def attempt_metrics(attempt: dict, *, depth_m: float, max_force_N: float) -> dict:
    """The metrics of the failing autonomous attempt a session starts from."""
    duration = attempt["end"] - attempt["start"]
    return {
        "tripped": attempt["tripped"],
        "stop_progress": attempt["stop_progress"],
        "depth_m": depth_m,
        "max_force_N": max_force_N,
        "duration_s": duration,
        "realtime_factor": duration / attempt["wall"],
    }


def simulation_metrics(simulated_time_s: float, wall_time_s: float) -> dict:
    """The run's simulated and wall time [s] and their ratio."""
    return {
        "simulated_time_s": simulated_time_s,
        "wall_time_s": wall_time_s,
        "realtime_factor": simulated_time_s / wall_time_s,
    }


def scenario_dict(scenario) -> dict:
    """A scenario dataclass as JSON data (what is not JSON as its str)."""
    return json.loads(json.dumps(dataclasses.asdict(scenario), default=str))


def write_metrics(path, metrics: dict) -> Path:
    """``metrics`` as indented JSON at ``path`` (written atomically)."""
    return atomic_write_text(path, json.dumps(metrics, indent=2) + "\n")


def write_session_outputs(metrics: dict, out, figures) -> list[Path]:
    """``metrics.json`` and the figures under ``out``: ``figures`` is a list
    of (name, plot) with ``plot(path_without_suffix)`` returning the paths
    it wrote.  Returns every path written."""
    out = Path(out)
    written = [write_metrics(out / "metrics.json", metrics)]
    for name, plot in figures:
        written += plot(out / name)
    return written


def plot_session_signals(
    columns,
    limit: float,
    path_without_suffix,
    *,
    force_ylabel: str,
    force_label: str | None = None,
    signals=("nu", "progress"),
    pass_times=(),
) -> list[Path]:
    """The contact force and the stack's signals over a session and a replay.

    ``columns`` is a list of (title, logs, force) with ``force`` the contact
    force at every sample of ``logs`` [N]; each column draws it against the
    force ``limit`` [N] above the logged ``signals`` (``nu``, ``progress``).
    ``pass_times`` [s] mark the ends of the passes in the first column;
    with ``force_label`` the force plot has a legend too.
    """
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    with paper_style():
        figure, axes = plt.subplots(
            2,
            len(columns),
            figsize=(DOUBLE_COLUMN_WIDTH, 3.6),
            sharex="col",
            width_ratios=(3.0, 1.0),
            layout="constrained",
        )
        for column, (name, logs, force) in enumerate(columns):
            t = logs["nu"].sample_times()
            ax_f, ax_nu = axes[0, column], axes[1, column]
            ax_f.plot(t, force, color="C1", label=force_label)
            ax_f.axhline(limit, color="k", ls=":", lw=0.8, label="limit")
            ax_f.set_title(name)
            for signal in signals:
                ax_nu.plot(t, logs[signal].data()[0], label=signal)
            ax_nu.set_xlabel("time [s]")
            for when in pass_times if column == 0 else []:
                for ax in (ax_f, ax_nu):
                    ax.axvline(when, color="0.5", lw=0.8, ls=":")
        axes[0, 0].set_ylabel(force_ylabel)
        axes[1, 0].set_ylabel("[-]")
        if force_label is not None:
            axes[0, 0].legend(loc="upper right")
        axes[1, 0].legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "GuidedSession",
    "SessionResult",
    "attempt_metrics",
    "blended_target_path",
    "collect_logs",
    "force_window",
    "outcome_timing",
    "pass_metrics",
    "plot_session_signals",
    "policy_error",
    "replay_autonomously",
    "run_autonomously",
    "scenario_dict",
    "simulation_metrics",
    "speed_profile_from_logs",
    "velocity_pass_metrics",
    "window_max",
    "write_metrics",
    "write_session_outputs",
]

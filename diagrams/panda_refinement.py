"""The Panda peg-in-hole refinement (Section IV, experiment 1): ``panda-pih``.

A policy learned for one grasp of a square peg fails once the grasp is
displaced; the robot stops when the contact force exceeds a limit, the
refinement starts by itself, the operator corrects the policy in passes
back and forth, a last pass teaches the speed, and the refined policy
inserts the peg.

The station is built by :mod:`kinrefine.diagrams.panda_pih_station`, its
parameters in :mod:`kinrefine.diagrams.panda_pih_scenario`; this module runs
the session (:func:`run_panda_pih`), the autonomous replay
(:func:`replay_policy`) and writes the outputs (:func:`write_outputs`).

Decisions, findings and the ``metrics.json`` keys: ``docs/experiments/panda-pih.md``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from kinrefine.diagrams.methods import method_metrics, with_method
from kinrefine.diagrams.panda_pih_scenario import (
    PAPER_METHOD,
    VELOCITY_PASS_GAINS,
    PandaPihScenario,
)
from kinrefine.diagrams.panda_pih_station import (
    PandaStation,
    make_panda_station,
    start_run,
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
    velocity_pass_metrics,
    window_max,
    write_session_outputs,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
)
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.systems.cdmp import CartesianDmp

AUTONOMOUS_SETTLE_S = 0.5
"""After arriving, the transformation system's settling onto the end pose
(its time constant is tau / 12.5 = 0.4 s) before an autonomous run ends."""


@dataclass(kw_only=True)
class PandaPihResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the policy
    after the velocity pass, the hole's entry X_WH, the replay's logs, the
    phases' time spans, the contact force of the session and the replay."""

    final_policy: CartesianDmp
    X_WH: RigidTransform
    replay_logs: dict
    phases: dict
    forces: dict
    scenario: PandaPihScenario | None = None


def run_panda_pih(
    scenario: PandaPihScenario | None = None, *, progress=None
) -> PandaPihResult:
    """Run the session: the failing attempt, refinement, velocity pass, replay.

    ``progress``, if given, is called every 50 ms of simulated session with
    the simulated time [s] and the estimated fraction of the guided session
    done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = PandaPihScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "panda-pih")
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)
    station = make_panda_station(dmp, scenario)
    run = start_run(station)
    wall_start = time.perf_counter()

    attempt = run_autonomously(
        run, 1.5 * dmp.tau, chunk=0.02, settle_s=AUTONOMOUS_SETTLE_S
    )
    phases = {"attempt": (attempt["start"], attempt["end"])}

    # The refinement starts by itself: the operator takes hold where the
    # robot stopped, and the learner gets its gain back.
    stack, operator = station.stack, station.operator
    session = GuidedSession(run.simulator, stack, run.stack_context, dmp)
    stack.SetGain(run.stack_context, station.K_l)
    operator.TakeHold(run.operator_context, run.progress())
    watch = LegProgress(
        progress,
        operator.plan,
        scenario.operator.turn_pause,
        start=run.progress(),
        start_time=run.time,
    )
    session_end = attempt["end"] + scenario.max_session_time
    forward_leg = len(station.pass_of_leg) - 1
    stiffened = False

    def advance(dt):
        # K_l = 0 from the withdrawal on; the normal plane stiffens only on
        # the forward leg, in free space (module docstring, "Velocity pass").
        nonlocal stiffened
        run.simulator.AdvanceTo(run.time + dt)
        if (
            session.velocity_started is not None
            and not stiffened
            and run.leg() == forward_leg
        ):
            station.controller.SetStiffness(run.controller_context, VELOCITY_PASS_GAINS)
            stiffened = True

    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < session_end,
        advance=advance,
    )
    snapshots, session_end = session.snapshots, session.end
    logs = collect_logs(station.loggers, run.root)
    refined = session.refined
    session_wall = time.perf_counter() - wall_start

    kinematics = _Kinematics(station)
    contact = kinematics.contact_force(logs)
    times = logs["nu"].sample_times()
    final, velocity_metrics = velocity_pass_metrics(
        session, logs, scenario, times, contact
    )
    if velocity_metrics is not None:
        phases["velocity"] = (session.velocity_started, session_end)
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["initial_attempt"] = attempt_metrics(
        attempt,
        depth_m=kinematics.depth_at(logs, attempt["end"]),
        max_force_N=window_max(times, contact, *phases["attempt"]),
    )
    metrics["passes"] = pass_metrics(
        snapshots, station.target, attempt["end"], force_window(times, contact)
    )
    if velocity_metrics is not None:
        metrics["velocity_pass"] = velocity_metrics

    replay, replay_logs, replay_contact = replay_policy(final, scenario, hole_for=dmp)
    metrics["final_replay"] = replay
    metrics["simulation"] = simulation_metrics(
        session_end + replay["duration_s"], session_wall + replay["wall_s"]
    )
    return PandaPihResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        final_policy=final,
        target=station.target,
        X_WH=station.X_WH,
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        phases=phases,
        forces={"session": contact, "final replay": replay_contact},
        scenario=scenario,
    )


def replay_policy(
    policy: CartesianDmp, scenario: PandaPihScenario, *, hole_for: CartesianDmp
) -> tuple[dict, dict, np.ndarray]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station, without operator.

    Returns the replay's metrics (``depth_m``, ``required_depth_m``,
    ``lateral_offset_m`` of the tip from the hole's axis at the end,
    ``max_force_N``, ``force_limit_N``, ``tripped``, ``success``,
    ``duration_s``, ``wall_s``, ``realtime_factor``), its logs and the
    contact force at every logged sample [N].
    """
    scenario = with_method(scenario, PAPER_METHOD)
    quiet = dataclasses.replace(scenario, passes=[], velocity_profile=[])
    station = make_panda_station(policy, quiet, hole_for=hole_for)
    outcome, logs = replay_autonomously(
        start_run(station), 3.0 * policy.tau, chunk=0.02, settle_s=AUTONOMOUS_SETTLE_S
    )
    kinematics = _Kinematics(station)
    contact = kinematics.contact_force(logs)
    times = logs["nu"].sample_times()
    p_HP = kinematics.tip_in_hole_at(logs, outcome["end"])
    depth = float(-p_HP[2])
    max_force = window_max(times, contact, outcome["start"], outcome["end"])
    required_depth = scenario.insertion_depth_m - scenario.depth_tolerance_m
    success = (
        not outcome["tripped"]
        and depth >= required_depth
        and max_force < scenario.force_limit_N
    )
    return (
        {
            "depth_m": depth,
            "required_depth_m": required_depth,
            "lateral_offset_m": float(np.linalg.norm(p_HP[:2])),
            "max_force_N": max_force,
            "force_limit_N": scenario.force_limit_N,
            "tripped": outcome["tripped"],
            "success": bool(success),
            **outcome_timing(outcome),
        },
        logs,
        contact,
    )


class _Kinematics:
    """Forward kinematics of logged joint states: the peg's pose, the force."""

    def __init__(self, station: PandaStation):
        self._station = station
        self._context = station.plant.CreateDefaultContext()

    def _poses(self, q_log):
        plant, robot, tool = (
            self._station.plant,
            self._station.robot,
            self._station.tool,
        )
        n = robot.num_positions
        R_WS = np.empty((q_log.shape[1], 3, 3))
        p_WP = np.empty((q_log.shape[1], 3))
        for k in range(q_log.shape[1]):
            robot.SetPositions(plant, self._context, q_log[:n, k])
            X_WS = tool.frame_S.CalcPoseInWorld(self._context)
            R_WS[k] = X_WS.rotation().matrix()
            p_WP[k] = tool.frame_E.CalcPoseInWorld(self._context).translation()
        return R_WS, p_WP

    def tip_positions(self, logs) -> np.ndarray:
        """(K, 3) the actual tip P at every logged sample."""
        return self._poses(logs["q"].data())[1]

    def contact_force(self, logs) -> np.ndarray:
        """(K,) |f| of the contact on the peg: sensor force minus the hand's."""
        R_WS, _ = self._poses(logs["q"].data())
        f_W = np.einsum("kij,jk->ki", R_WS, logs["F_S"].data()[3:6])
        return np.linalg.norm(f_W - logs["hand"].data()[3:6].T, axis=1)

    def tip_in_hole_at(self, logs, when: float) -> np.ndarray:
        """p_HP, the actual tip in the hole's frame H at time ``when`` [m]."""
        times = logs["q"].sample_times()
        k = int(np.clip(np.searchsorted(times, when), 0, times.size - 1))
        q = logs["q"].data()[:, k : k + 1]
        p_WP = self._poses(q)[1][0]
        return self._station.X_WH.inverse() @ p_WP

    def depth_at(self, logs, when: float) -> float:
        """Depth of the actual tip below the hole's entry at time ``when`` [m]."""
        return float(-self.tip_in_hole_at(logs, when)[2])


def write_outputs(result: PandaPihResult, out) -> list[Path]:
    """metrics.json and the figures of a session under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_panda_paths(result, path)),
            ("signals", lambda path: plot_panda_signals(result, path)),
        ],
    )


def plot_panda_paths(result: PandaPihResult, path_without_suffix) -> list[Path]:
    """Original and refined positional paths of E, the intended one, the hole."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.metrics["scenario"]
    side = 0.03 + scenario["clearance_m"]
    centre = result.X_WH.translation()
    policies = pass_policies(result.initial_policy, result.snapshots)
    with paper_style():
        figure, axes = plt.subplots(
            1, 2, figsize=(DOUBLE_COLUMN_WIDTH, 2.8), layout="constrained"
        )
        for ax, i in zip(axes, (0, 1)):
            draw_policy_paths(ax, policies, result.target, TIME_STEP, plane=(i, 2))
            draw_bore_section(
                ax,
                centre[i],
                centre[2],
                0.5 * side,
                scenario["hole_depth_m"],
                "hole (E of the designed grasp)",
            )
            ax.set_xlabel("xyz"[i] + " [m]")
            ax.set_ylabel("z [m]")
            ax.set_aspect("equal", adjustable="datalim")
        axes[0].legend(loc="best")
        return save_figure(figure, path_without_suffix)


def plot_panda_signals(result: PandaPihResult, path_without_suffix) -> list[Path]:
    """Contact force, nu and progress over the session and the replay."""
    return plot_session_signals(
        [
            ("session", result.logs, result.forces["session"]),
            ("final replay", result.replay_logs, result.forces["final replay"]),
        ],
        result.metrics["scenario"]["force_limit_N"],
        path_without_suffix,
        force_ylabel="force [N]",
        force_label="contact |f|",
        pass_times=[snapshot["time"] for snapshot in result.snapshots[1:]],
    )


__all__ = [
    "AUTONOMOUS_SETTLE_S",
    "PandaPihResult",
    "plot_panda_paths",
    "plot_panda_signals",
    "replay_policy",
    "run_panda_pih",
    "write_outputs",
]

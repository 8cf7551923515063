"""The ``dual-lwr-poles`` scenario (Section IV, ref [16]) on the bimanual
KUKA LWR 4 station of :mod:`kinrefine.diagrams.dual_lwr_station`.

:func:`run_dual_lwr_poles` (``kinrefine simulate dual-lwr-poles --out DIR``):
the stored absolute policy is the carry demonstration
(:func:`~kinrefine.diagrams.dual_lwr_scenario.carry_demonstration`, the pair
assembled but for the 30 mm gap); the operator wants the carry to pass an
obstacle and refines the absolute path in passes back and forth by guiding
the pole tip (tool 1) by the hand; arm 2 follows through the relative
coordinates, and the relative pose (the pole tip 30 mm before the socket,
on its axis) is held within the socket's tolerance throughout.  Its
parameters (:class:`DualLwrPolesScenario`, the station's
:class:`~kinrefine.diagrams.dual_lwr_scenario.DualLwrScenario` nested) read
from a scenario file (``models/scenarios/dual_lwr_poles.yaml``,
``kinrefine simulate --scenario dual_lwr_poles``); ``--replay`` draws both
arms, the poles, the socket and the absolute paths in Meshcat
(:mod:`kinrefine.analysis.replay`, from the ``q`` and ``frame`` logs and
:func:`~kinrefine.diagrams.dual_lwr_station.add_dual_lwr_scene`).
:func:`insert_poles` then inserts the pole along the refined policy.
Usage::

    result = run_dual_lwr_poles(DualLwrPolesScenario())
    write_outputs(result, "out/dual-lwr-poles")

Decisions, findings and the ``metrics.json`` keys:
``docs/experiments/dual-lwr-poles.md``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from kinrefine.diagrams.batch_baseline import Guidance, batch_baselines
from kinrefine.diagrams.dual_lwr_scenario import (
    SOCKET_DEPTH,
    DualLwrScenario,
    fit_policies,
    minimum_jerk,
    relative_pose,
)
from kinrefine.diagrams.dual_lwr_station import (
    DualLwrStation,
    make_dual_lwr_station,
)
from kinrefine.diagrams.methods import check_method, method_metrics, with_method
from kinrefine.diagrams.pass_plan import LegProgress
from kinrefine.diagrams.path_plots import draw_policy_paths, pass_policies
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_files import (
    check_choice,
    check_number,
    check_passes,
)
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    collect_logs,
    pass_metrics,
    scenario_dict,
    window_max,
    write_session_outputs,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.dual_arm import (
    arm_poses,
)
from kinrefine.systems.human_operator import (
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.rls_learner import REGRESSORS

PAPER_METHOD = {"regressor": "kernel", "learning_fraction": 0.25}
"""The keys ``method: paper`` sets on :class:`DualLwrPolesScenario`
(:mod:`kinrefine.diagrams.methods`): eq (25) as written (the kernel vector
x(s) of eq 10 as the regressor) and the kappa that worked best with it in
the scan of ``docs/experiments/paper-method.md``.  On either method the
displacement is the paper's d'' of eq (24), nu that of eq (23) and the arms
the paper's 500 N/m and 50 N m/rad (:data:`LWR_GAINS`); the relative
impedance stays: the paper's controller holds the relative coordinates
(ref [16]: "by moving one arm, the other moves in such a way that it
preserves the relative coordinates") and gives no stiffness for it, and
gamma, where the paper gives no number, stays the scenario's."""


ROLLOUT_STEP = 1e-3
"""Step of the kinematic rollouts that define and measure paths [s]
(:func:`~kinrefine.diagrams.session.policy_error` uses 1 ms)."""

OPERATOR_TIME_STEP = 1e-3
"""The hand's planning period [s]; its wrench follows the measured tool at
every plant step (it is an output of the inputs)."""


def _poles_station_default() -> DualLwrScenario:
    return DualLwrScenario(log_period=1e-3)


@dataclass
class DualLwrPolesScenario:
    """The ``dual-lwr-poles`` refinement session (module docstring).

    Attributes:
        station: the bimanual station (logged at 1 ms).
        obstacle_offset_m: how far the intended absolute path passes from
            the carry over the middle of the path [m], normal to the path
            in the vertical plane through it (up and forward).
        obstacle_centre, obstacle_width: where along the path (progress)
            the offset is, a C2 bump (zero beyond centre +- width / 2).
        held_arm: the tool the operator guides (1: the pole tip).
        passes: each pass a list of (target progress, speed [progress/s])
            legs; the first starts at progress 0.
        quick_passes: the shortened session (``quick=True``, tests/CI):
            over the obstacle and back, turning inside the path.
        learning_fraction, regressor, gamma: the absolute stack's learner
            (replace the station's; module docstring, "Learner").
        operator: the hand.
        operator_feels_tangent: the hand pushes along the stack's t_p and
            pulls across it (``HumanOperator(feel_tangent=True)``) instead
            of along the intended path's chord.
        max_session_time: simulated limit of the guided session [s].
        insertion_depth_m: how deep the pole tip enters the socket in the
            insertion after the session [m] (0: no insertion); the socket
            is 40 mm deep.
        insertion_duration_s: tau of the relative insertion policy [s].
        insertion_settle_s: simulated after it [s].
        insertion_force_limit_N: success needs the contact force below it.

    The scenario file ``models/scenarios/dual_lwr_poles.yaml`` spells out
    these defaults (:mod:`kinrefine.diagrams.scenario_files`; ``kinrefine
    simulate --scenario dual_lwr_poles``); the validation's messages name
    the field.  ``method``: "kinrefine" (these defaults) or "paper": the
    paper's method, each key of :data:`PAPER_METHOD` set where the scenario
    leaves it at these defaults (:mod:`kinrefine.diagrams.methods`).
    """

    station: DualLwrScenario = field(default_factory=_poles_station_default)
    obstacle_offset_m: float = 0.03
    obstacle_centre: float = 0.5
    obstacle_width: float = 0.6
    held_arm: int = 1
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [[[1.0, 0.2]], [[0.0, 0.2]], [[1.0, 0.2]]]
    )
    quick_passes: list[list[list[float]]] = field(
        default_factory=lambda: [[[0.85, 0.2]], [[0.15, 0.2]]]
    )
    learning_fraction: float = 1.0
    regressor: str = "augmented"
    gamma: float = 3.0
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(patience=1.0)
    )
    operator_feels_tangent: bool = True
    max_session_time: float = 60.0
    insertion_depth_m: float = 0.02
    insertion_duration_s: float = 2.0
    insertion_settle_s: float = 0.5
    insertion_force_limit_N: float = 20.0
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        if not isinstance(self.station, DualLwrScenario):
            raise ValueError(f"station must be a DualLwrScenario, got {self.station!r}")
        if self.held_arm not in (1, 2):
            raise ValueError(f"held_arm must be 1 or 2, got {self.held_arm!r}")
        check_number("obstacle_offset_m", self.obstacle_offset_m)
        check_number("obstacle_centre", self.obstacle_centre, low=0.0, high=1.0)
        check_number("obstacle_width", self.obstacle_width, low=0.0, low_open=True)
        check_passes("passes", self.passes)
        check_passes("quick_passes", self.quick_passes)
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        check_choice("regressor", self.regressor, REGRESSORS)
        for name in (
            "gamma",
            "max_session_time",
            "insertion_duration_s",
            "insertion_force_limit_N",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number(
            "insertion_depth_m", self.insertion_depth_m, low=0.0, high=SOCKET_DEPTH
        )
        check_number("insertion_settle_s", self.insertion_settle_s, low=0.0)


def _bump(progress, centre, width):
    """C2 bump: 1 at ``centre``, 0 beyond ``width / 2`` on either side."""
    x = np.clip(np.abs(np.asarray(progress) - centre) / (0.5 * width), 0.0, 1.0)
    return (1.0 - x**2) ** 3


def intended_absolute_path(
    policy: CartesianDmp, scenario: DualLwrPolesScenario
) -> TargetPath:
    """The absolute path the operator wants: the carry, clear of an obstacle.

    The policy's path (forward rollout) displaced by ``obstacle_offset_m``
    times a bump in progress, normal to the path in the vertical plane
    through its tangent (the up vector made normal to the tangent); the
    orientation is the policy's.
    """
    base = TargetPath.from_rollout(policy.rollout(ROLLOUT_STEP, 1.0))
    tangent = np.gradient(base.p, base.progress, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    up = np.array((0.0, 0.0, 1.0))
    normal = up - (tangent @ up)[:, None] * tangent
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    weight = _bump(base.progress, scenario.obstacle_centre, scenario.obstacle_width)
    p = base.p + scenario.obstacle_offset_m * weight[:, None] * normal
    return TargetPath(progress=base.progress, p=p, q=base.q)


def held_tool_path(
    absolute: TargetPath, station: DualLwrScenario, arm: int
) -> TargetPath:
    """The held tool's intended path: the inverse map of the absolute one
    with the held relative pose (:func:`relative_pose`)."""
    p_r, q_r = relative_pose(station)
    p = np.empty_like(absolute.p)
    q = np.empty_like(absolute.q)
    for k in range(absolute.progress.size):
        p1, q1, p2, q2 = arm_poses(absolute.p[k], absolute.q[k], p_r, q_r)
        p[k], q[k] = (p1, q1) if arm == 1 else (p2, q2)
    return TargetPath(progress=absolute.progress, p=p, q=q)


def _pole_legs(passes):
    legs, pass_of_leg = [], []
    for index, legs_of_pass in enumerate(passes):
        for to, speed in legs_of_pass:
            legs.append(Leg(to=float(to), speed=float(speed)))
            pass_of_leg.append(index)
    if not legs:
        raise ValueError("the session needs at least one pass")
    return legs, pass_of_leg


@dataclass(kw_only=True)
class DualLwrPolesResult(SessionResult):
    """Everything a ``dual-lwr-poles`` session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the station
    and the insertion's logs."""

    station: DualLwrStation
    insertion_logs: dict | None = None


def relative_errors(logs) -> dict:
    """The relative pose error over the logs: arrays by name [m, rad].

    ``lateral`` |e_p| across the pole axis (x, y of frame 1), ``axial``
    |e_p,z|, ``position`` |e_p|, ``tilt`` |e_r| across the axis (the angle
    between the pole's and the socket's axes), ``angle`` |e_r|.
    """
    e = logs["relative_error"].data()
    return {
        "lateral": np.linalg.norm(e[3:5], axis=0),
        "axial": np.abs(e[5]),
        "position": np.linalg.norm(e[3:6], axis=0),
        "tilt": np.linalg.norm(e[0:2], axis=0),
        "angle": np.linalg.norm(e[0:3], axis=0),
    }


def _relative_metrics(times, errors, start, end, station: DualLwrScenario) -> dict:
    lateral = window_max(times, errors["lateral"], start, end)
    tilt = window_max(times, errors["tilt"], start, end)
    return {
        "relative_lateral_error_max_m": lateral,
        "relative_axial_error_max_m": window_max(times, errors["axial"], start, end),
        "relative_position_error_max_m": window_max(
            times, errors["position"], start, end
        ),
        "relative_tilt_error_max_rad": tilt,
        "relative_angle_error_max_rad": window_max(times, errors["angle"], start, end),
        "relative_within_tolerance": bool(
            lateral < station.relative_position_tolerance_m
            and tilt < station.relative_angle_tolerance_rad
        ),
    }


@dataclass
class PolesStation:
    """The ``dual-lwr-poles`` station of a session (:func:`make_poles_station`).

    Attributes:
        station: the :class:`DualLwrStation`, its operator holding the pole.
        station_scenario: the station's :class:`DualLwrScenario`, with the
            session's learner (kappa, regressor, gamma).
        policy: the absolute policy before refinement.
        target: the intended absolute path (:func:`intended_absolute_path`).
        pass_of_leg: the pass each of the operator's legs belongs to.
    """

    station: DualLwrStation
    station_scenario: DualLwrScenario
    policy: CartesianDmp
    target: TargetPath
    pass_of_leg: list


def poles_station_scenario(scenario: DualLwrPolesScenario) -> DualLwrScenario:
    """The session's station: ``scenario.station`` with its learner (kappa,
    regressor, gamma)."""
    scenario = with_method(scenario, PAPER_METHOD)
    return dataclasses.replace(
        scenario.station,
        learning_fraction=scenario.learning_fraction,
        regressor=scenario.regressor,
        gamma=scenario.gamma,
    )


def make_poles_station(scenario: DualLwrPolesScenario, passes) -> PolesStation:
    """The station :func:`run_dual_lwr_poles` runs, for the pass plan
    ``passes`` (``scenario.passes`` or ``quick_passes``); the benchmark
    builds its window from it too."""
    scenario = with_method(scenario, PAPER_METHOD)
    station_scenario = poles_station_scenario(scenario)
    policy, _ = fit_policies(station_scenario)
    target = intended_absolute_path(policy, scenario)
    legs, pass_of_leg = _pole_legs(passes)
    operator = HumanOperator(
        held_tool_path(target, station_scenario, scenario.held_arm),
        legs,
        scenario.operator,
        time_step=OPERATOR_TIME_STEP,
        feel_tangent=scenario.operator_feels_tangent,
    )
    station = make_dual_lwr_station(
        station_scenario,
        operator=operator,
        held_arm=scenario.held_arm,
        absolute_policy=policy,
    )
    return PolesStation(station, station_scenario, policy, target, pass_of_leg)


def run_dual_lwr_poles(
    scenario: DualLwrPolesScenario | None = None,
    out_dir=None,
    quick: bool = False,
    *,
    progress=None,
) -> DualLwrPolesResult:
    """Run the session: passes of kinesthetic refinement of the absolute path.

    Args:
        scenario: the session (defaults if None).
        out_dir: if given, :func:`write_outputs` writes there.
        quick: run ``quick_passes`` instead of ``passes`` (tests, CI).
        progress: if given, called every 50 ms of simulated session with the
            simulated time [s] and the estimated fraction of the session
            done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
            :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = DualLwrPolesScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "dual-lwr-poles")
    wall_start = time.perf_counter()
    poles = make_poles_station(
        scenario, scenario.quick_passes if quick else scenario.passes
    )
    station, station_scenario = poles.station, poles.station_scenario
    policy, target, pass_of_leg = poles.policy, poles.target, poles.pass_of_leg
    operator = station.operator
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.plant.SetPositions(
        station.plant.GetMyMutableContextFromRoot(root), station.q0
    )
    stack_context = station.stack.GetMyContextFromRoot(root)
    operator_context = operator.GetMyContextFromRoot(root)
    simulator.Initialize()
    build_wall = time.perf_counter() - wall_start

    simulate_start = time.perf_counter()
    guided = GuidedSession(simulator, station.stack, stack_context, policy)
    watch = LegProgress(progress, operator.plan, scenario.operator.turn_pause)
    guided.run(
        lambda: watch(
            guided.time,
            int(operator.get_leg_output_port().Eval(operator_context)[0]),
        ),
        pass_of_leg,
        keep_going=lambda: guided.time < scenario.max_session_time,
        velocity_pass=False,
    )
    simulate_wall = time.perf_counter() - simulate_start
    snapshots, session_end, refined = guided.snapshots, guided.end, guided.refined
    metrics_start = time.perf_counter()
    logs = collect_logs(station.loggers, root)

    times = logs["relative_error"].sample_times()
    errors = relative_errors(logs)
    contact = np.linalg.norm(logs["contact"].data(), axis=0)
    hand = np.linalg.norm(logs["hand"].data()[3:6], axis=0)
    metrics = {
        "scenario": scenario_dict(scenario),
        **method_metrics(scenario, PAPER_METHOD),
        "quick": bool(quick),
        "tolerances": {
            "relative_lateral_m": station_scenario.relative_position_tolerance_m,
            "relative_tilt_rad": station_scenario.relative_angle_tolerance_rad,
        },
    }

    def between(index, previous, snapshot):
        end = snapshot["time"]
        duration = end - previous
        return {
            **_relative_metrics(times, errors, previous, end, station_scenario),
            "max_contact_force_N": window_max(times, contact, previous, end),
            "max_hand_force_N": window_max(times, hand, previous, end),
            "duration_s": duration,
            "realtime_factor": duration / snapshot["wall"],
        }

    metrics["passes"] = pass_metrics(snapshots, target, 0.0, between)
    session = _relative_metrics(times, errors, 0.0, session_end, station_scenario)
    session.update(
        {
            "max_contact_force_N": float(contact.max()),
            "max_hand_force_N": float(hand.max()),
            "saturated_steps": int(
                np.count_nonzero(logs["saturated_1"].data())
                + np.count_nonzero(logs["saturated_2"].data())
            ),
            "finite": bool(all(np.isfinite(log.data()).all() for log in logs.values())),
            "passes_completed": len(snapshots) - 1,
        }
    )
    first, last = metrics["passes"][0], metrics["passes"][-1]
    session["absolute_rms_reduction"] = (
        1.0 - last["position_rms_m"] / first["position_rms_m"]
    )
    metrics["session"] = session
    metrics_wall = time.perf_counter() - metrics_start
    insertion_logs = None
    simulated = session_end
    insertion_wall = 0.0
    if scenario.insertion_depth_m > 0.0:
        start = time.perf_counter()
        metrics["insertion"], insertion_logs = insert_poles(scenario, refined)
        insertion_wall = time.perf_counter() - start
        simulated += metrics["insertion"]["duration_s"]
    metrics["simulation"] = {
        "simulated_time_s": simulated,
        "wall_time_s": time.perf_counter() - wall_start,
        "build_wall_s": build_wall,
        "simulate_wall_s": simulate_wall,
        "metrics_wall_s": metrics_wall,
        "insertion_wall_s": insertion_wall,
        "realtime_factor": session_end / simulate_wall,
    }
    result = DualLwrPolesResult(
        metrics=metrics,
        initial_policy=policy,
        refined_policy=refined,
        target=target,
        logs=logs,
        snapshots=snapshots,
        station=station,
        insertion_logs=insertion_logs,
    )
    if out_dir is not None:
        write_outputs(result, out_dir)
    return result


def insertion_demonstration(
    station: DualLwrScenario,
    depth: float,
    duration: float,
    lateral_offset_m: float = 0.0,
):
    """X_12 of the insertion: (t, p_r (K, 3), q_r (K, 4)).

    The socket's mouth comes from ``gap`` before the pole tip to ``depth``
    behind it along the common axis, minimum jerk, the rotation the
    identity throughout; ``lateral_offset_m`` shifts the whole motion along
    x of frame 1 (a misaligned pair, for the check that contact is real).
    """
    t = np.arange(0.0, duration + 1e-3, 2e-3)
    sigma = minimum_jerk(t, duration)
    p_r, q_r = relative_pose(station)
    p = np.tile(p_r, (t.size, 1))
    p[:, 0] += lateral_offset_m
    p[:, 2] = station.gap + (-depth - station.gap) * sigma
    return t, p, np.tile(q_r, (t.size, 1))


def _hold_policy(policy: CartesianDmp, station: DualLwrScenario) -> CartesianDmp:
    """A CDMP that rests where ``policy`` ends (its end pose)."""
    p_end, q_end = policy.end_pose(1)
    t = np.arange(0.0, station.duration + 1e-3, 2e-2)
    return CartesianDmp.fit(
        t,
        np.tile(p_end, (t.size, 1)),
        np.tile(q_end, (t.size, 1)),
        num_kernels=station.num_kernels,
    )


def insert_poles(
    scenario: DualLwrPolesScenario,
    policy: CartesianDmp,
    *,
    lateral_offset_m: float = 0.0,
    duration: float | None = None,
) -> tuple[dict, dict]:
    """Push the pole into the socket where ``policy`` ends the carry.

    A fresh station: the absolute stack holds the end pose of ``policy``
    (a CDMP resting there; nobody pushes, so eq (23) keeps nu = 0), the
    relative CDMP runs :func:`insertion_demonstration` at nu = 1 on its own
    clock.  Returns (metrics, logs): ``depth_m`` (the tip's depth beyond
    the socket's mouth at the end, measured), ``required_depth_m``
    (``insertion_depth_m`` - 2 mm), ``lateral_offset_m`` (the tip from the
    socket's axis at the end), ``max_contact_force_N``, ``force_limit_N``,
    ``success``, ``duration_s``, ``realtime_factor``.

    ``lateral_offset_m`` misaligns the insertion (:func:`insertion_demonstration`);
    ``duration`` overrides the simulated time (default the insertion's
    tau plus ``insertion_settle_s``).
    """
    station_scenario = scenario.station
    t, p, q = insertion_demonstration(
        station_scenario,
        scenario.insertion_depth_m,
        scenario.insertion_duration_s,
        lateral_offset_m,
    )
    relative = CartesianDmp.fit(t, p, q, num_kernels=station_scenario.num_kernels)
    station = make_dual_lwr_station(
        station_scenario,
        absolute_policy=_hold_policy(policy, station_scenario),
        relative_policy=relative,
        relative_nu=1.0,
    )
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.plant.SetPositions(
        station.plant.GetMyMutableContextFromRoot(root), station.q0
    )
    simulator.Initialize()
    if duration is None:
        duration = scenario.insertion_duration_s + scenario.insertion_settle_s
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall
    logs = {name: logger.FindLog(root) for name, logger in station.loggers.items()}
    p_r = logs["p_r"].data()
    contact = np.linalg.norm(logs["contact"].data(), axis=0)
    depth = float(-p_r[2, -1])
    required = scenario.insertion_depth_m - 2e-3
    max_force = float(contact.max())
    metrics = {
        "depth_m": depth,
        "required_depth_m": required,
        "lateral_offset_m": float(np.linalg.norm(p_r[0:2, -1])),
        "max_contact_force_N": max_force,
        "force_limit_N": scenario.insertion_force_limit_N,
        "finite": bool(all(np.isfinite(log.data()).all() for log in logs.values())),
        "success": bool(
            depth >= required and max_force < scenario.insertion_force_limit_N
        ),
        "duration_s": duration,
        "realtime_factor": duration / wall,
    }
    return metrics, logs


def poles_guidance(result: DualLwrPolesResult) -> Guidance:
    """The guidance the session recorded: the measured absolute pose (the
    frame the stack refines), the CDMP's progress and direction, up to the
    end of the last pass."""
    logs = result.logs
    return Guidance(
        times=logs["p_WA"].sample_times(),
        progress=logs["progress"].data()[0],
        direction=logs["direction"].data()[0],
        p_WT=logs["p_WA"].data().T,
        q_WT=logs["quaternion_WA"].data().T,
    ).until(result.snapshots[-1]["time"])


def poles_batch_baselines(result: DualLwrPolesResult) -> dict:
    """The batch method of ref [16] (the paper's baseline for this very
    experiment) replayed on the session's guidance, each way of
    :data:`~kinrefine.diagrams.batch_baseline.BATCH_REPLAYS`: {label: refined
    absolute policy}; each one's error to the intended path goes into
    ``result.metrics["batch_baseline"][label]``, beside the recursive
    result's in ``passes[-1]``."""
    batch, errors = batch_baselines(
        result.initial_policy, result.target, poles_guidance(result)
    )
    result.metrics["batch_baseline"] = errors
    return batch


def write_outputs(result: DualLwrPolesResult, out_dir) -> list[Path]:
    """metrics.json and the figure ``paths`` (PNG, PDF) under ``out_dir``."""
    return write_session_outputs(
        result.metrics,
        out_dir,
        [("paths", lambda path: plot_poles(result, path))],
    )


def plot_poles(result: DualLwrPolesResult, path_without_suffix) -> list[Path]:
    """Original, refined and intended absolute paths; the relative error."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    tolerances = result.metrics["tolerances"]
    policies = pass_policies(result.initial_policy, result.snapshots)
    times = result.logs["relative_error"].sample_times()
    errors = relative_errors(result.logs)
    with paper_style():
        figure, axes = plt.subplots(
            2, 2, figsize=(DOUBLE_COLUMN_WIDTH, 4.6), layout="constrained"
        )
        for ax, (i, j) in zip(axes[0], ((0, 2), (1, 2))):
            draw_policy_paths(ax, policies, result.target, ROLLOUT_STEP, plane=(i, j))
            ax.set_xlabel("xyz"[i] + " of the absolute frame [m]")
            ax.set_ylabel("z of the absolute frame [m]")
            ax.set_aspect("equal", adjustable="datalim")
        axes[0, 0].legend(loc="best")
        ax_p, ax_r = axes[1]
        ax_p.plot(times, 1e3 * errors["lateral"], label="lateral (across the axis)")
        ax_p.plot(times, 1e3 * errors["axial"], label="axial", lw=0.8)
        ax_p.axhline(
            1e3 * tolerances["relative_lateral_m"],
            color="k",
            ls=":",
            lw=0.8,
            label="tolerance (clearance)",
        )
        ax_p.set_ylabel("relative position error [mm]")
        ax_r.plot(times, 1e3 * errors["tilt"], label="tilt (across the axis)")
        ax_r.plot(times, 1e3 * errors["angle"], label="total", lw=0.8)
        ax_r.axhline(
            1e3 * tolerances["relative_tilt_rad"],
            color="k",
            ls=":",
            lw=0.8,
            label="tolerance (clearance / depth)",
        )
        ax_r.set_ylabel("relative angle error [mrad]")
        for ax in (ax_p, ax_r):
            ax.set_xlabel("time [s]")
            ax.legend(loc="upper right")
            for snapshot in result.snapshots[1:]:
                ax.axvline(snapshot["time"], color="0.5", lw=0.8, ls=":")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "OPERATOR_TIME_STEP",
    "PAPER_METHOD",
    "ROLLOUT_STEP",
    "DualLwrPolesResult",
    "DualLwrPolesScenario",
    "PolesStation",
    "held_tool_path",
    "insert_poles",
    "insertion_demonstration",
    "intended_absolute_path",
    "make_poles_station",
    "plot_poles",
    "poles_batch_baselines",
    "poles_guidance",
    "poles_station_scenario",
    "relative_errors",
    "run_dual_lwr_poles",
    "write_outputs",
]

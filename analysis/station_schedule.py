"""Eq (18)'s gains scheduled online on the full ur10-assembly station.

The station (:func:`~kinrefine.diagrams.ur10_station.make_ur10_station`,
the part rigid on the peg) runs its policy autonomously onto the housing's
rim, as in :mod:`kinrefine.analysis.phase_station`, presses there, and the
contact stiffens tenfold while it presses (every collision geometry of the
housing and the part gets ``jump_factor`` times its point stiffness in the
SceneGraph's context, :func:`~kinrefine.models.environments.
set_point_stiffness`).  Two policies press through the same jump:

* ``fixed``: today's ur10-assembly gains, k1 = 0.03 /N, k2 = 0.2 /(N m),
  with the 0.5 reversal hysteresis that cured its chatter;
  ``fixed_no_hysteresis`` the same gains without it;
* ``scheduled``: the estimator of :mod:`~kinrefine.systems.gain_scheduler`
  (three-dimensional: k_env_hat = -sum dx . dF / sum |dx|^2 over the
  measured TCP position and the wrist sensor's force in W) sets k1 = min(k1
  of the scenario, 0.5 k1*(k_env_hat)) and k2 in the same ratio every
  ``gain_period_s``, k1* from :func:`~kinrefine.systems.phase_bound.
  delayed_crossing_gain` on the station's loop (:func:`station_phase_schedule`),
  with the hysteresis off.

:func:`run_station_jump` reports, over the last ``window_s`` before and
after the jump, nu's reversal rate and the contact force's oscillation
(:func:`~kinrefine.analysis.phase_loop.oscillation_metrics`), and the
gains and estimate it ran with.  Findings and their command:
``docs/experiments/stability_schedule.md``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion

from kinrefine.analysis.phase_loop import loop_model, oscillation_metrics
from kinrefine.analysis.phase_station import check_scenario, station_loop_params
from kinrefine.diagrams import ur10_scenario, ur10_station
from kinrefine.diagrams.station import start_station
from kinrefine.models.environments import set_point_stiffness
from kinrefine.models.validation import positive_finite
from kinrefine.systems.gain_scheduler import (
    GainSchedulerParams,
    PhaseSchedule,
    estimator_step,
    initial_estimator_state,
    stiffness_estimate,
)
from kinrefine.systems.phase_bound import delayed_crossing_gain

POLICIES = ("fixed", "fixed_no_hysteresis", "scheduled")
"""The gains of :func:`run_station_jump` (module docstring)."""


@dataclass(frozen=True)
class StationJump:
    """The press of the module docstring.

    Attributes:
        contact_stiffness: the scenario's point stiffness of each geometry
            before the jump [N/m].
        jump_factor: the stiffening [-].
        before_s: pressing time from the first contact to the jump [s].
        after_s: pressing time after the jump [s].
        window_s: the verdict's window at the end of each part [s].
        margin: k1 / k1* of the schedule [-].
        dead_zone: the estimator's displacement trigger [m] (the TCP pose
            and the sensor are sampled at 1 kHz by the session loop's
            ``gain_period_s``; the rim at 4e5 N/m moves 2.5 um per N).
    """

    contact_stiffness: float = 1e5
    jump_factor: float = 10.0
    before_s: float = 1.5
    after_s: float = 2.0
    window_s: float = 1.0
    margin: float = 0.5
    dead_zone: float = 2e-6

    def __post_init__(self):
        for name in (
            "contact_stiffness",
            "jump_factor",
            "before_s",
            "after_s",
            "window_s",
            "dead_zone",
        ):
            positive_finite(name, getattr(self, name))
        if self.window_s > min(self.before_s, self.after_s):
            raise ValueError(
                f"window_s must be at most before_s and after_s, got {self.window_s!r}"
            )


def station_phase_schedule(scenario, margin: float = 0.5) -> PhaseSchedule:
    """The schedule of eq (18)'s gains for the station of ``scenario``: the
    loop along t_p where the part meets the rim
    (:func:`~kinrefine.analysis.phase_station.station_loop_params`), the
    contact's damping left out (on the safe side), k1_max and k2_max the
    scenario's k1 and k2."""
    params = station_loop_params(scenario, 1.0)
    model = dataclasses.replace(loop_model(params), c_env=0.0)
    gains = ur10_scenario.Ur10AssemblyScenario().phase_controller
    return PhaseSchedule(model, margin=margin, k1_max=gains.k1, k2_max=gains.k2)


def station_critical_gain(scenario, schedule: PhaseSchedule) -> float:
    """k1* [1/N] of the schedule's bound at the rim of ``scenario`` (its
    k_env from :func:`~kinrefine.analysis.phase_station.station_loop_params`)."""
    k_env = station_loop_params(scenario, 1.0).k_env
    return delayed_crossing_gain(k_env, schedule.model)


def jump_scenario(contact_stiffness: float, policy: str):
    """The pressing scenario of ``policy`` (module docstring)."""
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
    base = ur10_scenario.Ur10AssemblyScenario().phase_controller
    scenario = check_scenario(contact_stiffness, base.k1, compliant_wrist=False)
    if policy == "fixed":
        scenario = dataclasses.replace(
            scenario,
            phase_controller=dataclasses.replace(
                scenario.phase_controller,
                reversal_threshold=base.reversal_threshold,
            ),
        )
    return scenario


def run_station_jump(policy: str, jump: StationJump | None = None) -> dict:
    """Press on the rim through the jump with the gains of ``policy``.

    Returns the jump's fields, ``policy``, ``first_contact_s``, ``before``
    and ``after`` (:func:`~kinrefine.analysis.phase_loop.oscillation_metrics`
    of the last ``window_s`` of each part, with ``mean_force_N``, ``k1``
    and ``k2`` at its end and the estimate ``k_env_hat``), the logs ``t``,
    ``force``, ``nu``, ``k1`` and ``k_env_hat`` (per gain period) and the
    wall time.
    """
    jump = StationJump() if jump is None else jump
    scenario = jump_scenario(jump.contact_stiffness, policy)
    schedule = station_phase_schedule(scenario, jump.margin)
    estimator_params = GainSchedulerParams(
        dimension=3, dead_zone=jump.dead_zone, phase=schedule
    )
    dmp = ur10_scenario.fit_policy(scenario)
    station = ur10_station.make_ur10_station(dmp, scenario)
    run = start_station(station, ur10_station.solve_start_configuration)
    stack, stack_context = station.stack, run.stack_context
    stack.SetGain(stack_context, np.zeros(6))
    station.drive.SetSpeed(run.drive_context, 1.0)
    scene_graph = station.diagram.GetSubsystemByName("scene_graph")
    scene_graph_context = scene_graph.GetMyMutableContextFromRoot(run.root)
    jumping = (*station.housing.collision_geometry_ids, station.part_geometry_id)
    p_port = station.loggers["p_WT"].get_input_port()
    q_port = station.loggers["quaternion_WT"].get_input_port()
    F_port = station.loggers["F_T"].get_input_port()
    logger_context = {
        name: station.loggers[name].GetMyContextFromRoot(run.root)
        for name in ("p_WT", "quaternion_WT", "F_T")
    }
    estimator = initial_estimator_state(estimator_params)
    period = scenario.gain_period_s
    contact_log = station.loggers["contact"]
    wall = time.perf_counter()
    schedule_log = {"t": [], "k1": [], "k2": [], "k_env_hat": []}
    first_contact = None
    end = None
    jumped = False
    while end is None or run.time < end - 1e-9:
        p_WT = p_port.Eval(logger_context["p_WT"])
        w, x, y, z = q_port.Eval(logger_context["quaternion_WT"])
        R_WT = Quaternion(w, x, y, z).rotation()
        # F_T is the sensor's wrench at the TCP, [torque; force] in T: the
        # environment's force on the tool, in W.
        F_W = R_WT @ F_port.Eval(logger_context["F_T"])[3:6]
        estimator = estimator_step(estimator, p_WT, F_W, estimator_params)
        k_hat = stiffness_estimate(estimator, estimator_params)
        if policy == "scheduled":
            stack.SetPhaseGains(stack_context, *schedule.gains(k_hat))
        k1, k2 = stack.GetPhaseGains(stack_context)
        for name, value in zip(
            ("t", "k1", "k2", "k_env_hat"), (run.time, k1, k2, k_hat), strict=True
        ):
            schedule_log[name].append(value)
        if first_contact is None:
            if run.time > 2.0 * dmp.tau:
                raise RuntimeError("the policy never reached the rim")
            log = contact_log.FindLog(run.root)
            touching = np.linalg.norm(log.data(), axis=0) > 0.0
            if np.any(touching):
                first_contact = float(log.sample_times()[np.argmax(touching)])
                end = first_contact + jump.before_s + jump.after_s
        elif not jumped and run.time >= first_contact + jump.before_s - 1e-9:
            jumped = True
            set_point_stiffness(
                scene_graph,
                scene_graph_context,
                station.plant.get_source_id(),
                jumping,
                jump.contact_stiffness * jump.jump_factor,
            )
        run.simulator.AdvanceTo(run.time + period)
    wall = time.perf_counter() - wall
    logs = {name: station.loggers[name].FindLog(run.root) for name in ("contact", "nu")}
    t = logs["contact"].sample_times()
    force = np.linalg.norm(logs["contact"].data(), axis=0)
    nu = logs["nu"].data()[0]
    t_jump = first_contact + jump.before_s
    schedule_t = np.asarray(schedule_log["t"])

    def part(stop):
        inside = t < stop
        metrics = oscillation_metrics(
            t[inside], force[inside], nu[inside], window_s=jump.window_s
        )
        last = (t >= stop - jump.window_s) & inside
        at = int(np.searchsorted(schedule_t, stop, side="left")) - 1
        return {
            **metrics,
            "mean_force_N": float(force[last].mean()),
            "k1": float(schedule_log["k1"][at]),
            "k2": float(schedule_log["k2"][at]),
            "k_env_hat": float(schedule_log["k_env_hat"][at]),
        }

    return {
        **dataclasses.asdict(jump),
        "policy": policy,
        "reversal_threshold": scenario.phase_controller.reversal_threshold,
        "first_contact_s": first_contact,
        "t_jump_s": t_jump,
        "before": part(t_jump),
        "after": part(end + 0.5 * period),
        "k1_star": {
            "before": station_critical_gain(scenario, schedule),
            "after": station_critical_gain(
                dataclasses.replace(
                    scenario,
                    contact_stiffness=jump.contact_stiffness * jump.jump_factor,
                ),
                schedule,
            ),
        },
        "wall_s": wall,
        "logs": {
            "t": t.tolist(),
            "force": force.tolist(),
            "nu": nu.tolist(),
            "schedule": {name: list(map(float, v)) for name, v in schedule_log.items()},
        },
    }


__all__ = [
    "POLICIES",
    "StationJump",
    "jump_scenario",
    "run_station_jump",
    "station_phase_schedule",
]

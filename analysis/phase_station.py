"""The phase loop of eq (18) checked in time on the full ur10-assembly station.

The station (:func:`~kinrefine.diagrams.ur10_station.make_ur10_station`)
runs its policy autonomously (the drive's push, eq 18 mapped onto
nu_cmd = 1; learning off, K_l = 0) onto the housing's rim, which lies ahead
along t_p: the loop of :mod:`kinrefine.analysis.phase_loop` closes through
the real contact, the stiff arm (differential IK, inverse dynamics, torque
limits) and the wrist sensor.  :func:`run_station_check` presses there for
``hold_s`` seconds with k1 at a factor of the predicted k1*, the reversal
hysteresis off (``reversal_threshold`` = 0) and the force guard out of the
way, and reports nu's reversal rate and the contact force's oscillation
over the last second.

:func:`station_loop_params` gives the prediction's parameters from the
station itself: the arm's stiffness along t_p at the configuration where
the part meets the rim (:func:`~kinrefine.systems.stiff_arm.tcp_compliance`
after an IK), the mass it moves (the controller's model plus the part it
does not know of), the path's speed there at nu = 1, and the contact's
stiffness (the part's and the housing's point stiffness in series).

Usage::

    check = run_station_check(contact_stiffness=1e5, factor=1.4)
    check["oscillating"], check["reversal_rate"]
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from kinrefine.analysis.phase_loop import (
    STATION_LOOP_DELAY_TICKS,
    PhaseLoopParams,
    critical_gain,
    oscillation_metrics,
)
from kinrefine.diagrams import ur10_assembly, ur10_scenario, ur10_station
from kinrefine.diagrams.station import start_station
from kinrefine.diagrams.ur10_gain_schedule import (
    rim_contact,
    rim_phase_model,
    rollout_pose,
    ur10_arm_at,
)
from kinrefine.models.environments import (
    DEFAULT_DISSIPATION,
)
from kinrefine.models.validation import positive_finite

STATION_CONTACT_STIFFNESSES = (2e4, 1e5, 1e6)
"""The scenario's ``contact_stiffness`` values of the check [N/m] (each
geometry's; a pair's is half, the rim four pairs): k_env 4e4, 2e5 (the
default) and 2e6."""

STATION_FACTORS = {False: (0.7, 1.4), True: (1.4, 5.0, 10.0)}
"""k1 / k1* of the check by ``compliant_wrist``: the rigid part (the loop
the reduced model describes) just below and above the prediction; the
compliant wrist above it and on to where it chatters (measured: 4.9-10.9
k1*, docs/stability_phase.md)."""


NO_GUARD_N = 1e4
"""The force guard's limit during the check [N]: never reached, so the loop
runs on instead of stopping at the first 30 N."""


def contact_progress(dmp, scenario) -> tuple[float, int, object]:
    """(progress, sample, rollout): where the nu = 1 rollout's E first reaches
    the housing's top face (the part's end face meets the rim)."""
    top = ur10_scenario.housing_pose(scenario).translation()[2]
    return rim_contact(dmp, top, ur10_station.TIME_STEP)


def station_loop_params(scenario, contact_force: float, dmp=None) -> PhaseLoopParams:
    """The phase loop's parameters of the station in ``scenario`` pressing
    with ``contact_force`` [N] (module docstring); ``dmp`` is fitted if not
    given.

    :func:`~kinrefine.diagrams.ur10_gain_schedule.rim_phase_model` gives the
    arm, the rim's stiffness and the sensor.  Each point pair's
    Hunt-Crossley law f = k x (1 + d x') has, at rest with its share of the
    force, the damping d f_i, so c_env = d f_0 for the total f_0 (d = 5 s/m
    for both geometries).
    """
    dmp = ur10_scenario.fit_policy(scenario) if dmp is None else dmp
    # The part and the device's links below the sensor, which the
    # controller's model (the peg) leaves out; rigid, the peg stands for it.
    part_mass = 0.0
    if scenario.compliant_wrist:
        part_mass = scenario.part_mass_kg + 3 * ur10_station.WRIST_LINK_MASS
    model, k_env = rim_phase_model(
        dmp,
        top_z=ur10_scenario.housing_pose(scenario).translation()[2],
        contact_stiffness=scenario.contact_stiffness,
        moving_mass_extra=part_mass,
        time_step=ur10_station.TIME_STEP,
        c_env=DEFAULT_DISSIPATION * positive_finite("contact_force", contact_force),
    )
    return PhaseLoopParams(
        k_env=k_env,
        c_env=model.c_env,
        k_robot=model.k_robot,
        c_robot=model.c_robot,
        mass=model.mass,
        path_speed=model.path_speed,
        update_period=model.update_period,
        loop_delay_ticks=model.loop_delay_ticks,
        filter_cutoff_hz=model.filter_cutoff_hz,
    )


def check_scenario(
    contact_stiffness: float,
    k1: float,
    compliant_wrist: bool = True,
    k2: float | None = None,
):
    """The default scenario with ``contact_stiffness``, eq (18)'s k1 (and k2,
    None: the scenario's), the reversal hysteresis off, no guided passes and
    no force guard (``compliant_wrist`` False: the part rigid on the peg)."""
    base = ur10_scenario.Ur10AssemblyScenario()
    return dataclasses.replace(
        base,
        compliant_wrist=bool(compliant_wrist),
        contact_stiffness=positive_finite("contact_stiffness", contact_stiffness),
        passes=[],
        force_limit_N=NO_GUARD_N,
        phase_controller=dataclasses.replace(
            base.phase_controller,
            k1=positive_finite("k1", k1),
            k2=base.phase_controller.k2 if k2 is None else float(k2),
            reversal_threshold=0.0,
        ),
    )


def predicted_critical_gain(
    contact_stiffness: float, compliant_wrist: bool = True
) -> tuple[float, PhaseLoopParams]:
    """(k1* [1/N], the parameters) of the station at ``contact_stiffness``.

    The drive presses with f_0 = 1 / k1 + deadband (eq 18 at nu = 1), so
    the contact's damping d f_0 depends on k1: k1* is the fixed point
    k1 = k1*(c_env(f_0(k1))), by iteration from c_env = 0 (it converges
    within 1e-6 in under 30 steps on 1e4-5e5 N/m).
    """
    scenario = check_scenario(contact_stiffness, 0.03, compliant_wrist)
    deadband = scenario.phase_controller.force_deadband
    params = station_loop_params(scenario, 1.0)
    k1 = critical_gain(dataclasses.replace(params, c_env=0.0))
    for _ in range(100):
        force = 1.0 / k1 + deadband
        params = dataclasses.replace(params, c_env=DEFAULT_DISSIPATION * force)
        previous, k1 = k1, critical_gain(params)
        if abs(k1 - previous) <= 1e-6 * k1:
            break
    return k1, params


def run_station_check(
    contact_stiffness: float,
    factor: float,
    *,
    hold_s: float = 1.5,
    window_s: float = 1.0,
    k1_star: float | None = None,
    compliant_wrist: bool = True,
    k2: float | None = None,
) -> dict:
    """Press on the rim with k1 = ``factor`` k1*; the verdict over the last
    ``window_s`` of ``hold_s`` seconds after the first contact.

    Returns k1, k1_star, the predicted spectral radius's side (``factor``),
    the :func:`~kinrefine.analysis.phase_loop.oscillation_metrics` of the
    contact force's magnitude and nu, the fast-part RMS of
    :func:`~kinrefine.diagrams.ur10_assembly.contact_oscillation`, the mean
    contact force, the simulated and wall time.
    """
    if k1_star is None:
        k1_star, _ = predicted_critical_gain(contact_stiffness, compliant_wrist)
    k1 = positive_finite("factor", factor) * k1_star
    scenario = check_scenario(contact_stiffness, k1, compliant_wrist, k2)
    dmp = ur10_scenario.fit_policy(scenario)
    station = ur10_station.make_ur10_station(dmp, scenario)
    run = start_station(station, ur10_station.solve_start_configuration)
    station.stack.SetGain(run.stack_context, np.zeros(6))
    station.drive.SetSpeed(run.drive_context, 1.0)
    wall = time.perf_counter()
    contact_port = station.loggers["contact"]
    # Run to the rim in chunks, then hold: the time of the first contact
    # depends on nothing but the policy (nu = 1 in free space).
    first_contact = None
    while first_contact is None and run.time < 2.0 * dmp.tau:
        run.simulator.AdvanceTo(run.time + 0.1)
        log = contact_port.FindLog(run.root)
        touching = np.linalg.norm(log.data(), axis=0) > 0.0
        if np.any(touching):
            first_contact = float(log.sample_times()[np.argmax(touching)])
    if first_contact is None:
        raise RuntimeError("the policy never reached the rim")
    run.simulator.AdvanceTo(first_contact + positive_finite("hold_s", hold_s))
    wall = time.perf_counter() - wall
    plant_context = station.plant.GetMyContextFromRoot(run.root)
    results = station.plant.get_contact_results_output_port().Eval(plant_context)
    logs = {name: station.loggers[name].FindLog(run.root) for name in ("contact", "nu")}
    t = logs["contact"].sample_times()
    force = np.linalg.norm(logs["contact"].data(), axis=0)
    nu = logs["nu"].data()[0]
    metrics = oscillation_metrics(t, force, nu, window_s=window_s)
    last = t >= t[-1] - window_s
    fast = ur10_assembly.contact_oscillation(t[last], force[last])
    return {
        "contact_stiffness": float(contact_stiffness),
        "compliant_wrist": bool(compliant_wrist),
        "k2": scenario.phase_controller.k2,
        "factor": float(factor),
        "k1": float(k1),
        "k1_star": float(k1_star),
        "first_contact_s": first_contact,
        "contact_points": int(results.num_point_pair_contacts()),
        "mean_force_N": float(force[last].mean()),
        "fast_rms_max_N": fast["amplitude_max_N"],
        "simulated_s": float(run.time),
        "wall_s": wall,
        **metrics,
    }


def rotational_loop_params(k_env_rotational: float, scenario=None) -> PhaseLoopParams:
    """The k2 term of eq (18) as the same loop about t_r (eq 17), on the UR10.

    Taken where the policy turns fastest (|omega| at nu = 1 is largest,
    0.40 rad/s at progress 0.28 on the default scenario): the arm's
    rotational stiffness about t_r, 1 / (t_r^T J_w M^-1 J_w^T t_r / Kp),
    and inertia (stiffness / wn^2) at that pose, against a rotational
    environment ``k_env_rotational`` [N m/rad] about t_r.  Units: k_env,
    k_robot [N m/rad], c_robot [N m s/rad], mass [kg m^2], path_speed
    [rad/s]; the critical gain is k2* [1/(N m)].
    """
    scenario = ur10_scenario.Ur10AssemblyScenario() if scenario is None else scenario
    dmp = ur10_scenario.fit_policy(scenario)
    rollout = dmp.rollout(ur10_station.TIME_STEP, 1.0)
    speeds = np.linalg.norm(rollout.w, axis=1)
    k = int(np.argmax(speeds))
    t_r = rollout.w[k] / speeds[k]
    plant, context, frame_E, kp = ur10_arm_at(rollout_pose(rollout, k))
    J_w = plant.CalcJacobianAngularVelocity(
        context,
        JacobianWrtVariable.kV,
        frame_E,
        plant.world_frame(),
        plant.world_frame(),
    )
    M = plant.CalcMassMatrix(context)
    compliance = float(t_r @ (J_w @ np.linalg.solve(M, J_w.T)) @ t_r) / kp
    k_robot = 1.0 / compliance
    omega_n = math.sqrt(kp)
    inertia = k_robot / omega_n**2
    return PhaseLoopParams(
        k_env=positive_finite("k_env_rotational", k_env_rotational),
        k_robot=k_robot,
        c_robot=2.0 * inertia * omega_n,
        mass=inertia,
        path_speed=float(speeds[k]),
        update_period=ur10_station.TIME_STEP,
        loop_delay_ticks=STATION_LOOP_DELAY_TICKS,
    )


__all__ = [
    "NO_GUARD_N",
    "STATION_CONTACT_STIFFNESSES",
    "STATION_FACTORS",
    "check_scenario",
    "contact_progress",
    "predicted_critical_gain",
    "rotational_loop_params",
    "run_station_check",
    "station_loop_params",
    "ur10_arm_at",
]

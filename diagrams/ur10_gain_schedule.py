"""The online gain schedule of a UR10 station: K_l and eq (18)'s k1, k2.

The paper lowers K_l, k1 and k2 by hand (the wrist button) when the UR10
meets a stiff contact.  :class:`~kinrefine.systems.gain_scheduler.
GainScheduler` does it from an estimate of the stiffness the tool moves
against; this module gives it what it needs on the UR10:

* :func:`add_gain_scheduler`: the scheduler wired to the station's measured
  TCP position and the wrist sensor's force in W (three-dimensional
  estimate, k_env_hat = -sum dx . dF / sum |dx|^2);
* :data:`UR10_LEARNING_BOUND`: K_l*(k_env) of the learning loop from the
  pass map (:func:`~kinrefine.analysis.learning_loop.pass_map_bound` on the
  UR10's normal loop and ur10-assembly's learner; a slow test recomputes it);
* :func:`rim_phase_model`: the phase loop along t_p where the part meets
  the housing's rim (the arm's stiffness there after an IK, the moving
  mass, the path's speed, the station's delay and sensor filter), for
  :class:`~kinrefine.systems.gain_scheduler.PhaseSchedule`.

ur10-assembly uses it with ``gain_schedule: estimated``; the jump check is
:mod:`kinrefine.analysis.station_schedule`.  Decisions and numbers:
docs/experiments/stability_schedule.md.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from kinrefine.diagrams.station import solve_start_ik
from kinrefine.models.environments import effective_normal_stiffness
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.models.validation import positive_finite
from kinrefine.systems.gain_scheduler import (
    GainScheduler,
    GainSchedulerParams,
    LearningBound,
)
from kinrefine.systems.phase_bound import PhaseLoopModel
from kinrefine.systems.stiff_arm import (
    UR10_REFLECTED_INERTIA,
    StiffArmParams,
    critically_damped_gains,
    set_reflected_inertia,
    tcp_compliance,
)
from kinrefine.systems.tcp_signals import ForceInWorld

UR10_LEARNING_BOUND = LearningBound(
    k_env=(1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6),
    K_l=(27.95, 8.194, 2.077, 0.5653, 0.1431, 0.04533, 0.01909, 0.0116, 0.00898),
    nu_ref=0.5,
    source=(
        "pass map: N = 30, tau = 5 s, regressor filtered, nu 0.5 to progress "
        "0.9, k_robot 150000 N/m"
    ),
)
"""K_l*(k_env) [m/N] of ur10-assembly's learning loop (module docstring)."""

RIM_CONTACT_POINTS = 4
"""Point contacts between the part and the housing's rim while the part
presses on it (measured in the station at 1e5 N/m, with and without the
compliant wrist): the rim's stiffness is four pairs in parallel."""

LOOP_DELAY_TICKS = 3
"""Ticks from a contact-force sample to the reference the arm follows in
the UR10 station: the sensor samples the plant's reaction (1), the stack
reads the sensor's held sample (2), the differential IK reads the stack's
p_WD (3); docs/stability_phase.md counts them."""


def add_gain_scheduler(
    builder,
    params: GainSchedulerParams,
    *,
    p_WT,
    quaternion_WT,
    F_T,
    nu,
    time_step: float,
) -> GainScheduler:
    """A three-dimensional GainScheduler in ``builder``, reading the output
    ports ``p_WT`` (3,), ``quaternion_WT`` (4,), ``F_T`` (6, the sensor's
    wrench at the TCP in T, :class:`~kinrefine.systems.tcp_signals.
    SensorWrenchAtTcp`) and ``nu`` (1,)."""
    if params.dimension != 3:
        raise ValueError(f"params.dimension must be 3, got {params.dimension!r}")
    scheduler = builder.AddNamedSystem(
        "gain_scheduler", GainScheduler(params, time_step)
    )
    force = builder.AddNamedSystem("force_in_world", ForceInWorld())
    builder.Connect(F_T, force.GetInputPort("F_T"))
    builder.Connect(quaternion_WT, force.GetInputPort("quaternion_WT"))
    builder.Connect(force.GetOutputPort("f_W"), scheduler.GetInputPort("F"))
    builder.Connect(p_WT, scheduler.GetInputPort("x"))
    builder.Connect(nu, scheduler.GetInputPort("nu"))
    return scheduler


def ur10_arm_at(X_WE: RigidTransform):
    """(plant, context, frame_E, kp): a continuous plant of the UR10 with the
    peg and the drive inertia, as the stiff arm's controller models it, at
    the IK solution that puts E at ``X_WE``; kp of the 20 Hz joint loop."""
    plant = MultibodyPlant(0.0)
    robot = add_ur10(plant)
    tool = add_tool(plant, robot, "peg")
    plant.Finalize()
    set_reflected_inertia(plant, robot, UR10_REFLECTED_INERTIA)
    context = plant.CreateDefaultContext()
    q = solve_start_ik(plant, context, tool.frame_E, X_WE, robot, "UR10")
    plant.SetPositions(context, q)
    kp, _ = critically_damped_gains(StiffArmParams().bandwidth_hz)
    return plant, context, tool.frame_E, kp


def rollout_pose(rollout, k) -> RigidTransform:
    """X_WE of sample ``k`` of a CDMP rollout."""
    q = rollout.q[k]
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), rollout.p[k])


def rim_contact(dmp, top_z: float, time_step: float) -> tuple[float, int, object]:
    """(progress, sample, rollout): where the nu = 1 rollout's E first comes
    down to the height ``top_z`` [m] (the part's end face meets the rim)."""
    rollout = dmp.rollout(time_step, 1.0)
    k = int(np.argmax(rollout.p[:, 2] <= top_z))
    return float(rollout.progress[k]), k, rollout


def rim_phase_model(
    dmp,
    *,
    top_z: float,
    contact_stiffness: float,
    moving_mass_extra: float,
    time_step: float,
    c_env: float = 0.0,
) -> tuple[PhaseLoopModel, float]:
    """(the phase loop along t_p at the rim, its k_env [N/m]).

    The arm's stiffness along t_p at the pose where the part meets the rim
    (:func:`~kinrefine.systems.stiff_arm.tcp_compliance` after an IK), the
    controller model's mass there plus ``moving_mass_extra`` [kg] (a part
    the controller does not know of), the path's speed there at nu = 1,
    the station's delay and the stiff arm's sensor filter; k_env is
    :data:`RIM_CONTACT_POINTS` pairs of ``contact_stiffness`` [N/m] in
    series, seen along t_p twice (the reading's projection and the
    reference's motion: cos^2 of t_p to the rim's vertical normal).
    """
    _, k, rollout = rim_contact(dmp, top_z, time_step)
    speed = float(np.linalg.norm(rollout.v[k]))
    t_p = rollout.v[k] / speed
    plant, context, frame_E, kp = ur10_arm_at(rollout_pose(rollout, k))
    compliance = tcp_compliance(plant, context, frame_E, kp)
    k_robot = 1.0 / float(t_p @ compliance @ t_p)
    omega_n = math.sqrt(kp)
    model_mass = k_robot / omega_n**2
    k_pair = effective_normal_stiffness(
        positive_finite("contact_stiffness", contact_stiffness), contact_stiffness
    )
    k_env = RIM_CONTACT_POINTS * k_pair * float(t_p[2]) ** 2
    model = PhaseLoopModel(
        k_robot=k_robot,
        c_robot=2.0 * model_mass * omega_n,
        mass=model_mass + float(moving_mass_extra),
        path_speed=speed,
        update_period=time_step,
        loop_delay_ticks=LOOP_DELAY_TICKS,
        filter_cutoff_hz=StiffArmParams().ft_sensor.cutoff_hz,
        c_env=c_env,
    )
    return model, k_env

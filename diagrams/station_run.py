"""What the robot scenarios share to run a station: start, contexts, autonomy.

A *station* (``panda-pih``, ``panda-grinding``, ``ur10-assembly``) is a built
diagram with a MultibodyPlant ``plant``, its ``robot``, a ``stack``
(:class:`~kinrefine.systems.refinement_stack.RefinementStack`), an
``operator`` (:class:`~kinrefine.systems.human_operator.HumanOperator`), a
``drive`` (:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive`)
and, for the compliant Panda, a ``controller``.  These functions hold what
was written out once per scenario:

* :func:`solve_start_ik`: joint angles that put a frame at a pose, nearest
  the robot's home configuration;
* :class:`StationRun` and :func:`start_station`: the station in a
  Simulator, at its start configuration, with the contexts the session
  loop reads;
* :func:`run_autonomously`: the policy executed on its own (nu_cmd = 1,
  K_l = 0) until the force guard trips or the policy has settled.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator

IK_POSITION_TOLERANCE_M = 1e-6
IK_ORIENTATION_TOLERANCE_RAD = 1e-5


def solve_start_ik(
    plant, plant_context, frame_E, X_WE: RigidTransform, robot, robot_name: str
) -> np.ndarray:
    """Joint angles with ``frame_E`` at ``X_WE``, the nearest to
    ``robot.q_home`` (IK from q_home); ValueError naming ``robot_name`` if
    the pose is out of reach."""
    ik = InverseKinematics(plant, plant_context)
    p_WE = X_WE.translation()
    ik.AddPositionConstraint(
        frame_E,
        np.zeros(3),
        plant.world_frame(),
        p_WE - IK_POSITION_TOLERANCE_M,
        p_WE + IK_POSITION_TOLERANCE_M,
    )
    ik.AddOrientationConstraint(
        frame_E,
        RotationMatrix(),
        plant.world_frame(),
        X_WE.rotation(),
        IK_ORIENTATION_TOLERANCE_RAD,
    )
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(robot.num_positions), robot.q_home, ik.q())
    program.SetInitialGuess(ik.q(), robot.q_home)
    result = Solve(program)
    if not result.is_success():
        raise ValueError(f"the policy's start pose is out of the {robot_name}'s reach")
    return result.GetSolution(ik.q())


@dataclass
class StationRun:
    """A station in a Simulator, with its contexts (``controller_context``
    None for a station without a ``controller``)."""

    station: object
    simulator: Simulator
    root: object
    stack_context: object
    operator_context: object
    drive_context: object
    controller_context: object = None

    @property
    def time(self) -> float:
        return self.root.get_time()

    def progress(self) -> float:
        port = self.station.stack.GetOutputPort("progress")
        return float(port.Eval(self.stack_context)[0])

    def tripped(self) -> bool:
        port = self.station.drive.GetOutputPort("tripped")
        return bool(port.Eval(self.drive_context)[0] > 0.5)

    def leg(self) -> int:
        port = self.station.operator.GetOutputPort("leg")
        return int(port.Eval(self.operator_context)[0])


def start_station(
    station,
    start_configuration: Callable[[object, object], np.ndarray],
    *,
    operator_holds: bool = False,
) -> StationRun:
    """The station in a fresh Simulator at ``start_configuration(station,
    plant_context)``, the operator holding the tool at progress 0 or not,
    initialized."""
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    plant_context = station.plant.GetMyMutableContextFromRoot(root)
    q0 = start_configuration(station, plant_context)
    station.robot.SetPositions(station.plant, plant_context, q0)
    controller = getattr(station, "controller", None)
    run = StationRun(
        station=station,
        simulator=simulator,
        root=root,
        stack_context=station.stack.GetMyMutableContextFromRoot(root),
        operator_context=station.operator.GetMyMutableContextFromRoot(root),
        drive_context=station.drive.GetMyMutableContextFromRoot(root),
        controller_context=(
            None if controller is None else controller.GetMyMutableContextFromRoot(root)
        ),
    )
    if operator_holds:
        station.operator.TakeHold(run.operator_context, 0.0)
    else:
        station.operator.LetGo(run.operator_context)
    simulator.Initialize()
    return run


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


__all__ = ["StationRun", "run_autonomously", "solve_start_ik", "start_station"]

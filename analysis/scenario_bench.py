"""Realtime factor of the Panda station beside Drake's C++ controller (the floor).

Issue 4 asks for each robot scenario's realtime factor on this machine,
beside the same plant driven by Drake's C++ ``InverseDynamicsController`` in
the same run: the cost of the MultibodyPlant and SceneGraph alone, which no
Python can beat.  Both runs here use the ``panda-pih`` scene built by
:func:`~kinrefine.diagrams.panda_refinement.add_pih_scene` (the Panda, the
peg in the displaced grasp, the chamfered hole; 1 ms discrete plant):

* **station**: the full ``panda-pih`` diagram
  (:func:`~kinrefine.diagrams.panda_refinement.make_panda_station`: the
  :class:`~kinrefine.systems.fs_impedance.FsImpedanceController`, the
  :class:`~kinrefine.systems.refinement_stack.RefinementStack`, the
  operator, the wrist sensor, the autonomous drive) executing the policy
  autonomously from its start (nu_cmd = 1, K_l = 0), the first
  ``duration`` seconds of the scenario's failing attempt: free motion,
  before the peg reaches the plate (it does at 4.4 s).
* **floor**: the same plant, its state fed back to an
  ``InverseDynamicsController`` (C++, the plant itself as the model, gains
  of a stiff joint PD) that holds the start configuration, over the same
  duration; nothing in Python runs per tick.

The ratio station / floor is the share of the tick that the plant costs;
``1 / ratio`` is how much faster the station could run if all its Python
systems were free.  Realtime factor = simulated time / wall time, the best
of ``repeats`` runs (the machine is shared: the best run is the one least
disturbed).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

DURATION_S = 3.0
"""Simulated seconds per run: free motion, before the attempt's contact."""

FLOOR_KP = 400.0
"""Joint stiffness of the floor's inverse dynamics [1/s^2]; kd = 2 sqrt(kp)."""


def _policy_and_scenario():
    from kinrefine.diagrams.panda_refinement import PandaPihScenario
    from kinrefine.models.demonstrations import peg_in_hole_approach
    from kinrefine.systems.cdmp import CartesianDmp

    scenario = PandaPihScenario()
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)
    return dmp, scenario


def station_realtime_factor(duration: float = DURATION_S, repeats: int = 1) -> dict:
    """The ``panda-pih`` station executing its policy for ``duration`` s."""
    from kinrefine.diagrams.panda_refinement import _start, make_panda_station

    dmp, scenario = _policy_and_scenario()
    best = None
    for _ in range(repeats):
        station = make_panda_station(dmp, scenario)
        run = _start(station)
        station.stack.SetGain(run.stack_context, np.zeros(6))
        station.drive.SetSpeed(run.drive_context, 1.0)
        start = time.perf_counter()
        run.simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
        if run.tripped():
            raise RuntimeError(
                f"the attempt tripped its force guard within {duration} s: the "
                "benchmark's free-motion window is too long"
            )
        best = wall if best is None else min(best, wall)
    return {"simulated_s": duration, "wall_s": best, "realtime_factor": duration / best}


def floor_realtime_factor(duration: float = DURATION_S, repeats: int = 1) -> dict:
    """The same plant under Drake's C++ InverseDynamicsController."""
    from kinrefine.diagrams.panda_refinement import (
        add_pih_scene,
        make_panda_station,
        solve_start_configuration,
    )

    dmp, scenario = _policy_and_scenario()
    # The start configuration, from the station's own IK.
    station = make_panda_station(dmp, scenario)
    station_context = station.plant.CreateDefaultContext()
    q0 = solve_start_configuration(station, station_context)
    best = None
    for _ in range(repeats):
        builder = DiagramBuilder()
        scene = add_pih_scene(builder, scenario, dmp)
        plant = scene["plant"]
        n = plant.num_positions()
        if n != q0.size or plant.num_velocities() != n:
            raise RuntimeError(
                f"the floor needs the Panda alone to move: {n} positions in the "
                f"scene, {q0.size} in the robot"
            )
        kp = np.full(n, FLOOR_KP)
        controller = builder.AddSystem(
            InverseDynamicsController(plant, kp, np.zeros(n), 2.0 * np.sqrt(kp), False)
        )
        desired = builder.AddSystem(
            ConstantVectorSource(np.concatenate((q0, np.zeros(n))))
        )
        builder.Connect(
            plant.get_state_output_port(),
            controller.get_input_port_estimated_state(),
        )
        builder.Connect(
            desired.get_output_port(), controller.get_input_port_desired_state()
        )
        builder.Connect(
            controller.get_output_port_control(), plant.get_actuation_input_port()
        )
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        plant.SetPositions(context, q0)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
        best = wall if best is None else min(best, wall)
    return {"simulated_s": duration, "wall_s": best, "realtime_factor": duration / best}


def panda_realtime_factors(duration: float = DURATION_S, repeats: int = 1) -> dict:
    """Station and floor in one run, and their ratio (module docstring)."""
    station = station_realtime_factor(duration, repeats)
    floor = floor_realtime_factor(duration, repeats)
    return {
        "scene": "panda-pih (Panda, peg, chamfered hole; 1 ms plant)",
        "station": station,
        "floor_inverse_dynamics_controller": floor,
        "station_over_floor_wall": station["wall_s"] / floor["wall_s"],
        "target_realtime_factor": 5.0,
    }


__all__ = [
    "floor_realtime_factor",
    "panda_realtime_factors",
    "station_realtime_factor",
]

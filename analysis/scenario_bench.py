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
* **guided**: the same station in the session's first guided pass, as
  :func:`~kinrefine.diagrams.panda_refinement.run_panda_pih` starts it: the
  attempt runs on its own until the force guard trips (not timed), then
  the operator takes hold of the tool (:meth:`HumanOperator.TakeHold`) and
  the learner gets its gain back; the timed ``guided_duration`` seconds are
  the operator holding and pushing the tool, the peg on the plate, the
  learner updating.

The ratio station / floor is the share of the tick that the plant costs;
``1 / ratio`` is how much faster the station could run if all its Python
systems were free.  Realtime factor = simulated time / wall time, the best
of ``repeats`` runs (the machine is shared: the best run is the one least
disturbed).  Both station runs are repeated with the station systems'
Python backend (:mod:`kinrefine.systems.station_backend`), interleaved with
the compiled ones, so one report holds the before and after.

Where the time goes (issue 4, item 8; 1 ms ticks, this 2-core machine,
shared: figures are the least disturbed of several runs and still move by
20 % between runs).  Before, a perf profile by library of the free-motion
run gave libpython 43 %, libdrake 14.5 %, numpy 9 %, OpenBLAS 8.6 %, libc
6.7 %, pybind modules ~10 %: ~70 % of the ~500 us tick was interpreter
and numpy-call overhead in the station's LeafSystems, led by the
controller's kinematics post-processing and impedance law (~120 us), the
wrist sensor's update (~50 us), the operator's wrench (evaluated twice a
tick: the plant's sampled-port step reads it at the old state, the drive
and stack at the new one) and update, the drive and the wrench applier.
Their float arithmetic now runs in numba kernels
(:mod:`kinrefine.systems.station_kernels`, loaded from numba's cache in
~0.3 s, compiled in ~12 s on a first run), the plant calls, noise
generators and port Evals staying in Python.  Same-run comparison by
:func:`panda_realtime_factors` (repeats=2), CPU time per tick of this
process (the steadier figure on the shared machine; the quiet-machine
realtime factor is ~1000 / these us):

================  ===================  ===================
run               python backend       numba backend
================  ===================  ===================
free motion       607 us/tick          306 us/tick
guided pass       711 us/tick          370 us/tick
floor (C++)       42 us/tick
================  ===================  ===================

(another run, best 50-tick chunk of 2 s: free 507 -> 333, guided 535 ->
336 us/tick).  So the station runs at a realtime factor of ~3 in free
motion and ~2.7 guided, up from ~1.9 and ~1.6.

What remains of the ~330 us, from micro timings of the parts: the
controller's seven plant calls (~20 us) and its law kernel (~10 us, of which
~3 us LAPACK's eigensolve and ~1.5 us numba's dispatch of 23 arguments),
about 30 Python callbacks per tick (Drake output calcs, cache entries and
updates, ~2 us each of pybind and framework overhead before any work: the
learning stack's seven output slices, the controller's six, the operator's
four, ...), ~20 port Evals from Python (~0.7 us each), the list conversions
of the plant's reaction forces and body poses for the sensor (~7 us) and of
the applier's ExternallyAppliedSpatialForce (~5 us), the learning stack's
own tick (~27 us), the eleven loggers, and the plant and SceneGraph
themselves. The 5x target (<= 200 us) is not reached by the station systems
alone: it needs fewer Python callbacks per tick (outputs computed in C++,
e.g. state output ports, or fewer systems), which changes the diagrams.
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

GUIDED_S = 3.0
"""Simulated seconds of the guided run (the operator holding the tool)."""

TICKS_PER_MS = 1000.0
"""us per tick = wall / simulated s * 1e6 / 1000 ticks (1 ms plant)."""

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


def _station(dmp, scenario, backend):
    from kinrefine.diagrams.panda_refinement import _start, make_panda_station
    from kinrefine.systems.station_backend import station_backend

    with station_backend(backend):
        station = make_panda_station(dmp, scenario)
    return station, _start(station)


def station_realtime_factor(
    duration: float = DURATION_S, repeats: int = 1, backend: str | None = None
) -> dict:
    """The ``panda-pih`` station executing its policy for ``duration`` s.

    ``backend``: the station systems' (:mod:`kinrefine.systems.station_backend`),
    None for the default ("numba").
    """
    dmp, scenario = _policy_and_scenario()
    best = None
    for _ in range(repeats):
        station, run = _station(dmp, scenario, backend)
        station.stack.SetGain(run.stack_context, np.zeros(6))
        station.drive.SetSpeed(run.drive_context, 1.0)
        start, cpu = time.perf_counter(), time.process_time()
        run.simulator.AdvanceTo(duration)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        if run.tripped():
            raise RuntimeError(
                f"the attempt tripped its force guard within {duration} s: the "
                "benchmark's free-motion window is too long"
            )
        best = _best(best, wall, cpu)
    return _figures(duration, *best)


def guided_realtime_factor(
    duration: float = GUIDED_S, repeats: int = 1, backend: str | None = None
) -> dict:
    """The first ``duration`` s of the ``panda-pih`` session's first pass.

    As :func:`~kinrefine.diagrams.panda_refinement.run_panda_pih` starts it:
    the failing attempt runs on its own until the force guard trips (4.4 s,
    not timed), then the learner gets its gain back and the operator takes
    hold of the tool where the robot stopped; the timed window is the
    operator holding and pushing the tool, the learner updating, the peg
    on the plate.
    """
    from kinrefine.diagrams.panda_refinement import AUTONOMOUS_SETTLE_S
    from kinrefine.diagrams.station_run import run_autonomously

    dmp, scenario = _policy_and_scenario()
    best = None
    for _ in range(repeats):
        station, run = _station(dmp, scenario, backend)
        attempt = run_autonomously(
            run, 1.5 * dmp.tau, chunk=0.02, settle_s=AUTONOMOUS_SETTLE_S
        )
        if not attempt["tripped"]:
            raise RuntimeError("the attempt did not trip: no guided pass to time")
        station.stack.SetGain(run.stack_context, station.K_l)
        station.operator.TakeHold(run.operator_context, run.progress())
        start, cpu = time.perf_counter(), time.process_time()
        run.simulator.AdvanceTo(run.time + duration)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        best = _best(best, wall, cpu)
    return _figures(duration, *best)


def _best(best, wall, cpu):
    """The least wall and the least CPU time of the runs so far."""
    return (wall, cpu) if best is None else (min(best[0], wall), min(best[1], cpu))


def _figures(duration, wall, cpu):
    """Realtime factor (wall) and us per tick, wall and CPU.  The CPU time
    is this process's: on a shared machine it is the steadier comparison."""
    return {
        "simulated_s": duration,
        "wall_s": wall,
        "cpu_s": cpu,
        "realtime_factor": duration / wall,
        "us_per_tick": wall / duration * 1e3 * 1e3 / TICKS_PER_MS,
        "cpu_us_per_tick": cpu / duration * 1e3 * 1e3 / TICKS_PER_MS,
    }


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
        start, cpu = time.perf_counter(), time.process_time()
        simulator.AdvanceTo(duration)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        best = _best(best, wall, cpu)
    return _figures(duration, *best)


def panda_realtime_factors(
    duration: float = DURATION_S,
    repeats: int = 1,
    *,
    guided_duration: float = GUIDED_S,
    compare_python: bool = True,
) -> dict:
    """Station (free motion and guided), floor, and their ratios.

    With ``compare_python`` the two station runs are repeated with the
    station systems' Python backend, interleaved with the compiled ones
    (the same machine state for both).
    """
    from kinrefine.systems import station_backend

    kernels = station_backend.kernels()
    if kernels is not None:
        kernels.warm_up()
    backends = [station_backend.default_backend()]
    if compare_python and backends[0] != "python":
        backends.append("python")
    # Interleaved repeats, the best of each: a load on the shared machine
    # hits both backends alike.
    runs = {backend: {} for backend in backends}
    for _ in range(repeats):
        for backend in backends:
            for name, measure, window in (
                ("free", station_realtime_factor, duration),
                ("guided", guided_realtime_factor, guided_duration),
            ):
                figures = measure(window, 1, backend)
                best = runs[backend].get(name)
                if best is not None:
                    figures = _figures(
                        window,
                        *_best(
                            (best["wall_s"], best["cpu_s"]),
                            figures["wall_s"],
                            figures["cpu_s"],
                        ),
                    )
                runs[backend][name] = figures
    floor = floor_realtime_factor(duration, repeats)
    main = runs[backends[0]]
    report = {
        "scene": "panda-pih (Panda, peg, chamfered hole; 1 ms plant)",
        "backend": backends[0],
        "station": main["free"],
        "guided": main["guided"],
        "floor_inverse_dynamics_controller": floor,
        "station_over_floor_wall": main["free"]["wall_s"] / floor["wall_s"],
        "guided_over_floor_wall": (main["guided"]["wall_s"] / guided_duration)
        / (floor["wall_s"] / duration),
        "target_realtime_factor": 5.0,
        "kernel_first_call_s": (
            None if kernels is None else kernels.first_call_seconds()
        ),
    }
    if "python" in runs and backends[0] != "python":
        report["python_backend"] = {
            "station": runs["python"]["free"],
            "guided": runs["python"]["guided"],
        }
    return report


__all__ = [
    "floor_realtime_factor",
    "guided_realtime_factor",
    "panda_realtime_factors",
    "station_realtime_factor",
]

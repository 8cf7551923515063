"""Realtime factor of each robot scenario beside Drake's C++ controller.

Issue 4 asks for each robot scenario's realtime factor on this machine,
beside the same plant driven by Drake's C++ ``InverseDynamicsController``
in the same run (the floor: the cost of the MultibodyPlant and SceneGraph,
which no Python can beat), the Panda scenarios at least 5x faster than
real time.  :func:`scenario_realtime_factors` measures one row per
scenario (:class:`ScenarioBench`, :func:`scenario_benches`):

* **station**: the scenario's own diagram, from its start, over a window
  of ``duration`` simulated seconds (3 s; 0.5 s for ``kinrefine bench
  --quick``):

  - ``panda-pih``: free motion.  The policy executed on its own (nu_cmd =
    1, K_l = 0) from the start of the failing attempt, the peg above the
    plate (it reaches it at 4.4 s).
  - ``panda-grinding``: grinding.  The policy of the first shoe executed
    on its own on the second shoe (the session's initial replay, nu_cmd =
    1, K_l = 0), the drum pressing the shoe from the first instant.
  - ``ur10-assembly``: free motion.  The policy executed on its own (nu_cmd
    = 1, K_l = 0) through the stiff arm's differential IK and C++ joint
    servo, the part above the housing.
  - ``dual-lwr-poles``: the session's first guided pass.  In variant (c)
    nothing moves the policy but a hand (nu from the displacement, eq 23;
    there is no autonomous drive), so the window is the operator holding
    the pole tip and pushing the pair along the carry, the learner on, no
    contact; the plant and controllers step at 0.5 ms.

  After each window the force guard must not have tripped and the
  policy must have moved (``dual-lwr-poles``: moved, and no contact):
  otherwise :func:`time_station` raises instead of timing another
  regime.
* **floor**: :func:`time_floor`, the scenario's own scene (its
  ``add_*_scene``: the same plant, bodies, contact geometry and time step;
  for the UR10 also the drives' reflected inertia that the station's
  stiff arm sets) with its whole state fed back to one
  ``InverseDynamicsController`` (C++, the plant as its model, a stiff
  joint PD) holding the station's start configuration at rest over the
  same ``duration``; nothing in Python runs per tick.  Its contacts are the
  start's: none but the grinder on the shoe.

How to read a row: realtime factor = simulated / wall time of the best of
``repeats`` runs (the machine is shared: the best run is the one least
disturbed); us/tick is this process's CPU time per plant step (the steadier
figure on a shared machine; a quiet machine's realtime factor is about
1e6 / (us/tick x ticks per second)); station / floor is the ratio of wall
times, i.e. the station's tick in floor ticks, and ``1 / ratio`` is the
share of the station's tick that the plant (with a C++ controller) costs.
The 5x verdict compares the station's realtime factor with the target.

The measured table, where the time goes and what was tried:
``docs/experiments/bench.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from kinrefine.diagrams import (
    dual_lwr,
    dual_lwr_station,
    panda_grinding,
    panda_grinding_scenario,
    panda_grinding_station,
    panda_pih_scenario,
    panda_pih_station,
    panda_refinement,
    ur10_scenario,
    ur10_station,
)
from kinrefine.diagrams.scenario_registry import ROBOT_SCENARIO_NAMES
from kinrefine.diagrams.session import run_autonomously
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.systems import station_backend
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.station_backend import default_backend
from kinrefine.systems.stiff_arm import (
    StiffArmParams,
    make_controller_plant,
    set_reflected_inertia,
)

DURATION_S = 3.0
"""Simulated seconds of each station window and its floor."""

GUIDED_S = 3.0
"""Simulated seconds of the ``panda-pih`` guided run (the operator holding
the tool)."""

QUICK_DURATION_S = 0.5
"""The windows of ``kinrefine bench --quick`` (a smoke test of the table)."""

FLOOR_KP = 400.0
"""Joint stiffness of the floor's inverse dynamics [1/s^2]; kd = 2 sqrt(kp)."""

TARGET_REALTIME_FACTOR = 5.0
"""Issue 4's target for the Panda scenarios."""

SCENARIOS = ROBOT_SCENARIO_NAMES
"""The robot scenarios of the table, in the order of the report (the
registry's)."""


@dataclass
class TimedWindow:
    """A station started and initialized, ready for its timed window.

    Attributes:
        simulator: the station's Simulator, at ``start_time``.
        start_time: where the timed window starts [s] (0, or the end of an
            untimed lead-in such as the attempt before a guided pass).
        q0: the station plant's positions at the station's start: what the
            floor holds.
        time_step: the plant's (one tick) [s].
        check: called after the window; raises RuntimeError if the window
            left what its docstring says it covers (a force guard tripped,
            the policy did not move, a contact appeared).
    """

    simulator: Simulator
    start_time: float
    q0: np.ndarray
    time_step: float
    check: Callable[[], None]


@dataclass(frozen=True)
class FloorScene:
    """A scene whose plant is not fully actuated, for :func:`time_floor`.

    Attributes:
        plant: the scene's plant, finalized.
        arms: (model instance, controller plant) of each actuated arm: the
            controller plant models that instance alone (fully actuated,
            the same joints in the same order), as the station's own
            controller does (e.g. the UR10's arm and gripper, whose part
            hangs below on the passive joints of a compliant wrist).
    """

    plant: object
    arms: tuple


@dataclass(frozen=True)
class ScenarioBench:
    """One row of the table: how to start the station and build its floor.

    Attributes:
        window: what the station's timed window covers (for the report).
        start: ``start(backend)`` builds the station with the station
            systems' ``backend`` (None: the default) and returns its
            :class:`TimedWindow`.
        add_scene: ``add_scene(builder)`` adds the station's own scene
            (plant, SceneGraph, geometry, time step) to ``builder`` and
            returns its plant, finalized, for the floor; or a
            :class:`FloorScene` where the plant has passive joints.
        target_realtime_factor: the issue's target, or None.
    """

    window: str
    start: Callable[[str | None], TimedWindow]
    add_scene: Callable[[DiagramBuilder], object]
    target_realtime_factor: float | None = None


def _station_window(run, time_step, *, start_time=0.0, check=None) -> TimedWindow:
    """A :class:`TimedWindow` of a :class:`StationRun` at its start."""
    station = run.station
    q0 = station.plant.GetPositions(station.plant.GetMyContextFromRoot(run.root))

    def guard_held():
        if run.tripped():
            raise RuntimeError(
                f"the station tripped its force guard at {run.time:.3f} s, within "
                "the benchmark's window: the window is too long"
            )
        if run.progress() <= 0.0:
            raise RuntimeError("the policy did not move in the benchmark's window")
        if check is not None:
            check()

    return TimedWindow(run.simulator, start_time, q0.copy(), time_step, guard_held)


def _executing(run) -> None:
    """nu_cmd = 1, K_l = 0: the policy executed on its own."""
    run.station.stack.SetGain(run.stack_context, np.zeros(6))
    run.station.drive.SetSpeed(run.drive_context, 1.0)


def _panda_pih() -> tuple[ScenarioBench, Callable[[str | None], TimedWindow]]:
    """The ``panda-pih`` row and the start of its guided pass."""
    scenario = panda_pih_scenario.PandaPihScenario()
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)

    def build(backend):
        with station_backend.station_backend(backend):
            station = panda_pih_station.make_panda_station(dmp, scenario)
        return station, panda_pih_station.start_run(station)

    def free(backend):
        _, run = build(backend)
        _executing(run)
        return _station_window(run, panda_refinement.TIME_STEP)

    def guided(backend):
        # As run_panda_pih starts its first pass; the attempt is not timed.
        station, run = build(backend)
        q0 = station.plant.GetPositions(station.plant.GetMyContextFromRoot(run.root))
        attempt = run_autonomously(
            run,
            1.5 * dmp.tau,
            chunk=0.02,
            settle_s=panda_refinement.AUTONOMOUS_SETTLE_S,
        )
        if not attempt["tripped"]:
            raise RuntimeError("the attempt did not trip: no guided pass to time")
        station.stack.SetGain(run.stack_context, station.K_l)
        station.operator.TakeHold(run.operator_context, run.progress())
        return TimedWindow(
            run.simulator, run.time, q0, panda_refinement.TIME_STEP, lambda: None
        )

    row = ScenarioBench(
        window="free motion: the policy executed on its own from its start "
        "(nu_cmd = 1, K_l = 0), the peg above the plate (it reaches it at "
        "4.4 s)",
        start=free,
        add_scene=lambda builder: panda_pih_station.add_pih_scene(
            builder, scenario, dmp
        )["plant"],
        target_realtime_factor=TARGET_REALTIME_FACTOR,
    )
    return row, guided


def _panda_grinding() -> ScenarioBench:
    scenario = panda_grinding_scenario.PandaGrindingScenario()
    dmp = panda_grinding_scenario.fit_policy(scenario)

    def start(backend):
        # The session's initial replay: the first shoe's policy on the second.
        with station_backend.station_backend(backend):
            station = panda_grinding_station.make_grinding_station(
                dmp, scenario, shoe_variant="second", with_operator=False
            )
        run = panda_grinding_station.start_run(station, operator_holds=False)
        _executing(run)
        return _station_window(run, panda_grinding.TIME_STEP)

    return ScenarioBench(
        window="grinding: the policy executed on its own from its start "
        "(nu_cmd = 1, K_l = 0), the drum pressing the second shoe from the "
        "first instant (the session's initial replay)",
        start=start,
        add_scene=lambda builder: panda_grinding_station.add_grinding_scene(
            builder, scenario, "second"
        )["plant"],
        target_realtime_factor=TARGET_REALTIME_FACTOR,
    )


def _ur10_assembly() -> ScenarioBench:
    scenario = ur10_scenario.Ur10AssemblyScenario()
    dmp = ur10_scenario.fit_policy(scenario)

    def start(backend):
        with station_backend.station_backend(backend):
            station = ur10_station.make_ur10_station(dmp, scenario)
        run = ur10_station.start_run(station)
        _executing(run)
        return _station_window(run, ur10_station.TIME_STEP)

    def add_scene(builder):
        scene = ur10_station.add_ur10_scene(builder, scenario)
        plant, robot = scene["plant"], scene["robot"]
        # The station's stiff arm gives the plant's actuators the drives'
        # reflected inertia (make_stiff_arm): the same plant needs it too.
        inertia = StiffArmParams().reflected_inertia
        if inertia is not None:
            set_reflected_inertia(plant, robot, inertia)
        if plant.num_positions() == plant.num_actuated_dofs():
            return plant
        # The part hangs on the compliant wrist's passive joints: the arm is
        # held on the model the station's own servo uses (arm and gripper).
        model, _, _ = make_controller_plant(plant, robot, scene["tool"])
        return FloorScene(plant=plant, arms=((robot.model_instance, model),))

    return ScenarioBench(
        window="free motion: the policy executed on its own from its start "
        "(nu_cmd = 1, K_l = 0) through the differential IK and the C++ joint "
        "servo, the part above the housing",
        start=start,
        add_scene=add_scene,
    )


def _dual_lwr_poles() -> ScenarioBench:
    scenario = dual_lwr.DualLwrPolesScenario()
    station_scenario = dual_lwr.poles_station_scenario(scenario)

    def start(backend):
        # The station as run_dual_lwr_poles builds it: the session's learner.
        with station_backend.station_backend(backend):
            station = dual_lwr.make_poles_station(scenario, scenario.passes).station
        simulator = Simulator(station.diagram)
        root = simulator.get_mutable_context()
        station.plant.SetPositions(
            station.plant.GetMyMutableContextFromRoot(root), station.q0
        )
        simulator.Initialize()
        stack_context = station.stack.GetMyContextFromRoot(root)

        def check():
            progress = station.stack.GetOutputPort("progress").Eval(stack_context)
            if not progress[0] > 0.0:
                raise RuntimeError("the carry did not move in the benchmark's window")
            contact = station.loggers["contact"].FindLog(root).data()
            if np.any(contact != 0.0):
                raise RuntimeError("the poles touched in the benchmark's carry window")

        return TimedWindow(
            simulator, 0.0, station.q0.copy(), station_scenario.time_step, check
        )

    return ScenarioBench(
        window="the session's first guided pass: the operator holds the pole "
        "tip and pushes the pair along the carry (variant c: nu from the "
        "displacement, eq 23; nothing moves it without a hand), the learner "
        "on, no contact; plant and controllers at 0.5 ms",
        start=start,
        add_scene=lambda builder: dual_lwr_station.add_dual_lwr_scene(
            builder, station_scenario
        )["plant"],
    )


BENCH_ROWS = {
    "panda-pih": lambda: _panda_pih()[0],
    "panda-grinding": _panda_grinding,
    "ur10-assembly": _ur10_assembly,
    "dual-lwr-poles": _dual_lwr_poles,
}
"""Robot scenario -> the maker of its :class:`ScenarioBench` row."""


def scenario_benches(names=SCENARIOS) -> dict:
    """:class:`ScenarioBench` of each scenario in ``names``."""
    unknown = [name for name in names if name not in BENCH_ROWS]
    if unknown:
        raise ValueError(f"no benchmark for {unknown}; the scenarios: {SCENARIOS}")
    return {name: BENCH_ROWS[name]() for name in names}


def _time(advance) -> tuple[float, float]:
    """Wall and CPU seconds (this process's) of ``advance()``."""
    start, cpu = time.perf_counter(), time.process_time()
    advance()
    return time.perf_counter() - start, time.process_time() - cpu


def time_station(start, duration: float, backend: str | None = None):
    """Start a station (``start(backend)``), time ``duration`` s of it, check.

    Returns (wall_s, cpu_s, window); the window's ``q0`` is what its floor
    holds.
    """
    window = start(backend)
    wall, cpu = _time(lambda: window.simulator.AdvanceTo(window.start_time + duration))
    window.check()
    return wall, cpu, window


def time_floor(add_scene, q0, duration: float) -> tuple[float, float, float, float]:
    """The floor: ``add_scene``'s plant under Drake's C++ controller.

    The plant of ``add_scene(builder)`` (the station's own scene: the same
    bodies, contact geometry, time step), its whole state fed back to one
    ``InverseDynamicsController`` (C++, the plant itself as its model, a
    stiff joint PD of :data:`FLOOR_KP`, critically damped) that holds
    ``q0`` at rest; nothing in Python runs per tick.  One controller holds
    every arm of the plant (its model is the whole plant).  A plant with
    passive joints (``add_scene`` returns a :class:`FloorScene`) gets one
    controller per arm instead, on that arm's own model and state, the
    passive joints left to their springs.

    Returns (wall_s, cpu_s, time_step, drift_rad) of ``duration``
    simulated seconds; drift_rad is the largest actuated joint's distance
    from ``q0`` at the end (the floor held its start, and with it the
    station's contacts: in ``panda-grinding`` the drum touches the shoe).

    Raises:
        ValueError: the plant has other degrees of freedom than its
            actuated joints and no arms are given (the controller needs a
            fully actuated model), an arm's model does not match its
            instance, or ``q0`` does not fit the plant.
    """
    builder = DiagramBuilder()
    scene = add_scene(builder)
    if not isinstance(scene, FloorScene):
        scene = FloorScene(plant=scene, arms=())
    plant = scene.plant
    n = plant.num_positions()
    if q0.size != n:
        raise ValueError(f"the floor's plant has {n} positions, q0 has {q0.size}")
    arms = scene.arms
    if not arms:
        if plant.num_velocities() != n or plant.num_actuated_dofs() != n:
            raise ValueError(
                f"the floor holds a fully actuated plant: {n} positions, "
                f"{plant.num_velocities()} velocities, "
                f"{plant.num_actuated_dofs()} actuated, {q0.size} start positions"
            )
        arms = ((None, plant),)
    held = []
    for instance, model in arms:
        state = (
            plant.get_state_output_port()
            if instance is None
            else plant.get_state_output_port(instance)
        )
        actuation = (
            plant.get_actuation_input_port()
            if instance is None
            else plant.get_actuation_input_port(instance)
        )
        q0_arm = q0 if instance is None else plant.GetPositionsFromArray(instance, q0)
        m = q0_arm.size
        if (
            model.num_positions() != m
            or model.num_velocities() != m
            or model.num_actuated_dofs() != m
        ):
            raise ValueError(
                f"the floor's model of an arm must be fully actuated with its "
                f"{m} joints: {model.num_positions()} positions, "
                f"{model.num_actuated_dofs()} actuated"
            )
        kp = np.full(m, FLOOR_KP)
        controller = builder.AddSystem(
            InverseDynamicsController(model, kp, np.zeros(m), 2.0 * np.sqrt(kp), False)
        )
        desired = builder.AddSystem(
            ConstantVectorSource(np.concatenate((q0_arm, np.zeros(m))))
        )
        builder.Connect(state, controller.get_input_port_estimated_state())
        builder.Connect(
            desired.get_output_port(), controller.get_input_port_desired_state()
        )
        builder.Connect(controller.get_output_port_control(), actuation)
        held.append((instance, q0_arm))
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(context, q0)
    simulator.Initialize()
    wall, cpu = _time(lambda: simulator.AdvanceTo(duration))
    drift = max(
        float(
            np.abs(
                (
                    plant.GetPositions(context)
                    if instance is None
                    else plant.GetPositions(context, instance)
                )
                - q0_arm
            ).max()
        )
        for instance, q0_arm in held
    )
    return wall, cpu, plant.time_step(), drift


def _best(best, wall, cpu):
    """The least wall and the least CPU time of the runs so far."""
    return (wall, cpu) if best is None else (min(best[0], wall), min(best[1], cpu))


def _figures(duration, wall, cpu, time_step) -> dict:
    """Realtime factor (wall) and us per tick, wall and CPU.  The CPU time
    is this process's: on a shared machine it is the steadier comparison."""
    ticks = duration / time_step
    return {
        "simulated_s": duration,
        "time_step_s": time_step,
        "wall_s": wall,
        "cpu_s": cpu,
        "realtime_factor": duration / wall,
        "us_per_tick": wall / ticks * 1e6,
        "cpu_us_per_tick": cpu / ticks * 1e6,
    }


def warm_up_kernels():
    """Load (or compile) the station kernels outside any timed window."""
    kernels = station_backend.kernels()
    if kernels is not None:
        kernels.warm_up()
    return kernels


def scenario_realtime_factors(
    duration: float = DURATION_S, repeats: int = 1, names=SCENARIOS
) -> dict:
    """Each scenario's station and its floor, in the same run.

    Per repeat, each scenario's station window then its floor (the same
    machine state for the pair); each figure is the best of ``repeats``.
    ``station_over_floor_wall`` is the ratio of their wall times: the
    station's tick in floor ticks, the floor's realtime factor over the
    station's; ``1 / ratio`` is the share of the station's tick that its
    plant and SceneGraph (with a C++ controller) cost.  ``meets_target``
    compares the station's realtime factor (wall, best run) with the
    target where the scenario has one, else None.
    """
    warm_up_kernels()
    benches = scenario_benches(names)
    best = {name: {"station": None, "floor": None} for name in benches}
    time_steps, drifts = {}, {name: 0.0 for name in benches}
    for _ in range(repeats):
        for name, bench in benches.items():
            wall, cpu, window = time_station(bench.start, duration)
            best[name]["station"] = _best(best[name]["station"], wall, cpu)
            wall, cpu, floor_step, drift = time_floor(
                bench.add_scene, window.q0, duration
            )
            drifts[name] = max(drifts[name], drift)
            if floor_step != window.time_step:
                raise RuntimeError(
                    f"{name}: the floor's plant steps at {floor_step} s, the "
                    f"station's at {window.time_step} s"
                )
            best[name]["floor"] = _best(best[name]["floor"], wall, cpu)
            time_steps[name] = window.time_step
    rows = {}
    for name, bench in benches.items():
        station = _figures(duration, *best[name]["station"], time_steps[name])
        floor = _figures(duration, *best[name]["floor"], time_steps[name])
        target = bench.target_realtime_factor
        rows[name] = {
            "window": bench.window,
            "station": station,
            "floor_inverse_dynamics_controller": floor,
            "station_over_floor_wall": station["wall_s"] / floor["wall_s"],
            "station_over_floor_cpu": station["cpu_s"] / floor["cpu_s"],
            "floor_drift_rad": drifts[name],
            "target_realtime_factor": target,
            "meets_target": (
                None if target is None else bool(station["realtime_factor"] >= target)
            ),
        }
    return {
        "backend": default_backend(),
        "duration_s": duration,
        "repeats": repeats,
        "statistic": "best of repeats (wall and CPU separately)",
        "scenarios": rows,
    }


def panda_realtime_factors(
    duration: float = DURATION_S,
    repeats: int = 1,
    *,
    guided_duration: float = GUIDED_S,
    compare_python: bool = True,
) -> dict:
    """``panda-pih``: free motion and guided, their floor, and the ratios.

    The free-motion window is the table's (:func:`scenario_benches`); the
    guided window is the session's first pass as
    :func:`~kinrefine.diagrams.panda_refinement.run_panda_pih` starts it:
    the failing attempt runs on its own until the force guard trips (4.4
    s, not timed), then the learner gets its gain back and the operator
    takes hold of the tool where the robot stopped; the timed window is the
    operator holding and pushing the tool, the learner updating, the peg
    on the plate.  With ``compare_python`` both are repeated with the
    station systems' Python backend, interleaved with the compiled ones
    (the same machine state for both).
    """
    kernels = warm_up_kernels()
    row, guided = _panda_pih()
    backends = [station_backend.default_backend()]
    if compare_python and backends[0] != "python":
        backends.append("python")
    # Interleaved repeats, the best of each: a load on the shared machine
    # hits both backends alike.
    best = {(backend, name): None for backend in backends for name in ("free", "g")}
    floor_best, q0, time_step = None, None, None
    for _ in range(repeats):
        for backend in backends:
            for name, start, window in (
                ("free", row.start, duration),
                ("g", guided, guided_duration),
            ):
                wall, cpu, timed = time_station(start, window, backend)
                best[backend, name] = _best(best[backend, name], wall, cpu)
                q0, time_step = timed.q0, timed.time_step
        wall, cpu, _, _ = time_floor(row.add_scene, q0, duration)
        floor_best = _best(floor_best, wall, cpu)

    def figures(backend, name):
        window = duration if name == "free" else guided_duration
        return _figures(window, *best[backend, name], time_step)

    main, floor = backends[0], _figures(duration, *floor_best, time_step)
    report = {
        "scene": "panda-pih (Panda, peg, chamfered hole; 1 ms plant)",
        "backend": main,
        "station": figures(main, "free"),
        "guided": figures(main, "g"),
        "floor_inverse_dynamics_controller": floor,
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "kernel_first_call_s": (
            None if kernels is None else kernels.first_call_seconds()
        ),
    }
    report["station_over_floor_wall"] = report["station"]["wall_s"] / floor["wall_s"]
    report["guided_over_floor_wall"] = (
        report["guided"]["us_per_tick"] / floor["us_per_tick"]
    )
    if "python" in backends and main != "python":
        report["python_backend"] = {
            "station": figures("python", "free"),
            "guided": figures("python", "g"),
        }
    return report


__all__ = [
    "BENCH_ROWS",
    "SCENARIOS",
    "FloorScene",
    "ScenarioBench",
    "TimedWindow",
    "panda_realtime_factors",
    "scenario_benches",
    "scenario_realtime_factors",
    "time_floor",
    "time_station",
]

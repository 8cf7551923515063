"""``kinrefine bench``: per-step cost of kinrefine's CDMP beside a peer library.

Measured in one run, on the same demonstration and kernel count:

* ``cdmp_step``: :meth:`CartesianDmp.step` (RK4, 1 ms), the model alone;
* ``leafsystem_step``: :class:`BidirectionalCdmp` driven by a constant nu
  in a Drake ``Simulator`` (no logger), per 1 ms update;
* ``learning_stack_step``: the whole learning stack in a Drake ``Simulator``
  at 1 kHz, per tick, as one
  :class:`~kinrefine.systems.refinement_stack.RefinementStack` (the fused
  system the scenarios run; :func:`build_fused_learning_stack`);
* ``modular_learning_stack_step``: the same stack as its five modular
  systems (:func:`build_learning_stack`, described below);
* ``scenario_realtime``: each robot scenario's station (``panda-pih``,
  ``panda-grinding``, ``ur10-assembly``, ``dual-lwr-poles``) over a short
  window of its policy, beside its floor: the same scene's plant under
  Drake's C++ InverseDynamicsController holding the station's start, in
  the same run; realtime factors, CPU us per tick, station / floor, and
  the 5x target of the Panda scenarios
  (:mod:`kinrefine.analysis.scenario_bench`);
* ``panda_realtime``: the ``panda-pih`` station's realtime factor in free
  motion and in a guided pass (the operator holding the tool), with the
  station systems' compiled and Python backends, beside its floor;
* ``peer_step``: ``movement_primitives.dmp.CartesianDMP.step`` (its compiled
  Cython step with RK4 for position), when the optional ``bench`` extra is
  installed; without it the report says so and gives ours alone.

How the learning stack is timed, and the numbers: ``docs/experiments/bench.md``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from dataclasses import asdict

import numpy as np

from kinrefine.analysis.scenario_bench import (
    DURATION_S,
    QUICK_DURATION_S,
    panda_realtime_factors,
    scenario_realtime_factors,
)
from kinrefine.analysis.stability_cli import time_stability_map
from kinrefine.analysis.tick_breakdown import (
    format_tick_breakdowns,
    scenario_tick_breakdowns,
)
from kinrefine.diagrams.metrics import ReproductionError, reproduction_error
from kinrefine.models.demonstrations import Demonstration, peg_in_hole_approach
from kinrefine.models.files import atomic_write_text
from kinrefine.models.quaternions import rotation_angle_between
from kinrefine.systems import station_backend
from kinrefine.systems.cdmp import IDX, CartesianDmp
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.displacements import Displacement
from kinrefine.systems.frenet_serret import FrenetSerretFrame, frame_at_path_start
from kinrefine.systems.phase_controller import PhaseController
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import (
    RlsLearner,
    RlsParams,
    displacement_gain,
)

DT = 1e-3


def _median_us_per_step(run, num_steps: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        samples.append((time.perf_counter() - start) / num_steps * 1e6)
    return statistics.median(samples)


def time_cdmp_step(dmp: CartesianDmp, num_steps: int, repeats: int) -> float:
    """Median microseconds per :meth:`CartesianDmp.step` at nu = 1."""

    def run():
        x = dmp.initial_state()
        step = dmp.step
        for _ in range(num_steps):
            x = step(x, 1.0, DT)

    return _median_us_per_step(run, num_steps, repeats)


def _simulator_run(diagram, num_steps: int):
    """A Simulator of ``diagram`` and a callable running num_steps updates.

    Each call resets the context to the defaults (states, parameters), so
    every repeat runs the same ticks; building the diagram and the Simulator
    is outside the timed call.
    """
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(diagram)

    def run():
        context = simulator.get_mutable_context()
        context.SetTime(0.0)
        diagram.SetDefaultContext(context)
        simulator.Initialize()
        # Stop just short of the last update time so exactly num_steps run.
        simulator.AdvanceTo((num_steps - 0.5) * DT)

    return simulator, run


def time_leafsystem_step(dmp: CartesianDmp, num_steps: int, repeats: int) -> float:
    """Median microseconds per update of the LeafSystem in a Simulator."""
    _, run = _simulator_run(build_learning_stack(dmp, "cdmp")[0], num_steps)
    return _median_us_per_step(run, num_steps, repeats)


PUSH_N = 10.0
"""The operator's constant push along the path's start tangent [N]."""

TOOL_OFFSET_Y_M = 5e-3
"""The measured tool's constant offset from the desired pose, world y [m]."""

LEARNING_FRACTION = 0.5
"""The fraction of :func:`displacement_gain` that gives the learner's K_l."""

STACK_STAGES = ("cdmp", "cdmp_frame_phase", "stack_learner_idle", "stack")
"""The diagrams of the breakdown, each one the previous plus systems."""


def push_in_start_tool_frame(dmp: CartesianDmp) -> np.ndarray:
    """F_T (6,) [torque; force]: PUSH_N along the start tangent, in T at start.

    The tangent is the first column of :func:`frame_at_path_start` (world);
    T is the tool frame of the policy's start orientation, so the force is
    R_WT0^T (PUSH_N t_p).
    """
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    q_WT0 = dmp.initial_state()[IDX.q]
    R_WT0 = RotationMatrix(Quaternion(q_WT0 / np.linalg.norm(q_WT0))).matrix()
    t_p = frame_at_path_start(dmp)[:, 0]
    return np.concatenate((np.zeros(3), R_WT0.T @ (PUSH_N * t_p)))


def build_learning_stack(dmp: CartesianDmp, stage: str = "stack"):
    """The learning stack of the module docstring as a Diagram, up to ``stage``.

    ``stage`` is one of :data:`STACK_STAGES`: ``cdmp`` (the CDMP at nu = 1),
    ``cdmp_frame_phase`` (CDMP, Frenet-Serret frame and phase controller in
    a loop), ``stack_learner_idle`` (the whole stack at K_l = 0) or
    ``stack`` (K_l of :func:`displacement_gain` at LEARNING_FRACTION).

    Returns (diagram, cdmp): the CDMP system, to read its outputs.
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource

    if stage not in STACK_STAGES:
        raise ValueError(f"stage must be one of {STACK_STAGES}, got {stage!r}")
    builder = DiagramBuilder()
    cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=DT))
    if stage == "cdmp":
        nu = builder.AddSystem(ConstantVectorSource([1.0]))
        builder.Connect(nu.get_output_port(), cdmp.get_nu_input_port())
        return builder.Build(), cdmp

    frame = builder.AddSystem(
        FrenetSerretFrame(time_step=DT, initial_frame=frame_at_path_start(dmp))
    )
    for name in ("V_WD_nominal", "A_WD_nominal", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), frame.GetInputPort(name))
    phase = builder.AddSystem(PhaseController("wrench"))
    push = builder.AddSystem(ConstantVectorSource(push_in_start_tool_frame(dmp)))
    builder.Connect(push.get_output_port(), phase.GetInputPort("F_T"))
    # The tool is at the desired orientation: quaternion_WT = quaternion_WD.
    builder.Connect(
        cdmp.GetOutputPort("quaternion_WD"), phase.GetInputPort("quaternion_WT")
    )
    for name in ("t_p", "t_r"):
        builder.Connect(frame.GetOutputPort(name), phase.GetInputPort(name))
    builder.Connect(cdmp.GetOutputPort("direction"), phase.GetInputPort("direction"))
    builder.Connect(phase.GetOutputPort("nu"), cdmp.get_nu_input_port())
    if stage == "cdmp_frame_phase":
        return builder.Build(), cdmp

    # The measured tool pose T: the desired pose, TOOL_OFFSET_Y_M off in y.
    offset = builder.AddSystem(ConstantVectorSource([0.0, TOOL_OFFSET_Y_M, 0.0]))
    p_WT = builder.AddSystem(Adder(2, 3))
    builder.Connect(cdmp.GetOutputPort("p_WD"), p_WT.get_input_port(0))
    builder.Connect(offset.get_output_port(), p_WT.get_input_port(1))
    displacement = builder.AddSystem(Displacement("d"))
    builder.Connect(p_WT.get_output_port(), displacement.GetInputPort("p_WT"))
    for name in ("quaternion_WT", "quaternion_WD"):
        builder.Connect(
            cdmp.GetOutputPort("quaternion_WD"), displacement.GetInputPort(name)
        )
    builder.Connect(cdmp.GetOutputPort("p_WD"), displacement.GetInputPort("p_WD"))
    fraction = LEARNING_FRACTION if stage == "stack" else 0.0
    learner = builder.AddSystem(
        RlsLearner(
            dmp,
            RlsParams(K_l=tuple(displacement_gain(dmp.gains, fraction))),
            time_step=DT,
        )
    )
    for name in ("kernel_vector", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), learner.GetInputPort(name))
    builder.Connect(phase.GetOutputPort("nu"), learner.GetInputPort("nu"))
    builder.Connect(displacement.GetOutputPort("d"), learner.GetInputPort("d"))
    builder.Connect(learner.GetOutputPort("weights"), cdmp.get_weights_input_port())
    return builder.Build(), cdmp


def build_fused_learning_stack(dmp: CartesianDmp, backend: str | None = None):
    """The ``stack`` stage of :func:`build_learning_stack` as one system.

    The same constant push, tool offset and gain, with the five systems
    replaced by one :class:`~kinrefine.systems.refinement_stack.RefinementStack`
    (what the scenarios run).  ``backend`` as in that class (None: its
    default).

    Returns (diagram, stack).
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource

    options = {} if backend is None else {"backend": backend}
    builder = DiagramBuilder()
    stack = builder.AddSystem(
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement="d",
            rls_params=RlsParams(
                K_l=tuple(displacement_gain(dmp.gains, LEARNING_FRACTION))
            ),
            time_step=DT,
            initial_frame=frame_at_path_start(dmp),
            **options,
        )
    )
    push = builder.AddSystem(ConstantVectorSource(push_in_start_tool_frame(dmp)))
    builder.Connect(push.get_output_port(), stack.GetInputPort("F_T"))
    offset = builder.AddSystem(ConstantVectorSource([0.0, TOOL_OFFSET_Y_M, 0.0]))
    p_WT = builder.AddSystem(Adder(2, 3))
    builder.Connect(stack.GetOutputPort("p_WD"), p_WT.get_input_port(0))
    builder.Connect(offset.get_output_port(), p_WT.get_input_port(1))
    builder.Connect(p_WT.get_output_port(), stack.GetInputPort("p_WT"))
    builder.Connect(
        stack.GetOutputPort("quaternion_WD"), stack.GetInputPort("quaternion_WT")
    )
    return builder.Build(), stack


def time_fused_learning_stack_step(
    dmp: CartesianDmp, num_steps: int, repeats: int, backend: str | None = None
):
    """Median microseconds per tick of :func:`build_fused_learning_stack`.

    Returns (us_per_tick, progress) as :func:`time_learning_stack_step`.
    """
    diagram, stack = build_fused_learning_stack(dmp, backend)
    simulator, run = _simulator_run(diagram, num_steps)
    # The first run compiles a JIT backend, if any: not a tick's cost.
    run()
    per_step = _median_us_per_step(run, num_steps, repeats)
    context = stack.GetMyContextFromRoot(simulator.get_context())
    progress = float(stack.GetOutputPort("progress").Eval(context)[0])
    return per_step, progress


def _default_backend() -> str:
    """The backend a RefinementStack built with backend=None uses here."""
    return station_backend.default_backend()


def time_learning_stack_step(dmp: CartesianDmp, num_steps: int, repeats: int):
    """Median microseconds per tick of the whole learning stack.

    Returns (us_per_tick, progress): progress is the CDMP's position along
    the path (0 to 1) after the last run, showing how much of the path the
    timed ticks covered.
    """
    diagram, cdmp = build_learning_stack(dmp, "stack")
    simulator, run = _simulator_run(diagram, num_steps)
    per_step = _median_us_per_step(run, num_steps, repeats)
    context = cdmp.GetMyContextFromRoot(simulator.get_context())
    progress = float(cdmp.GetOutputPort("progress").Eval(context)[0])
    return per_step, progress


def time_learning_stack_breakdown(
    dmp: CartesianDmp, num_steps: int, repeats: int
) -> dict:
    """Median microseconds per tick of each diagram of :data:`STACK_STAGES`.

    The diagrams run in turn within each repeat (interleaved), so that a
    slow spell of the machine affects them alike.
    """
    runs = {
        stage: _simulator_run(build_learning_stack(dmp, stage)[0], num_steps)[1]
        for stage in STACK_STAGES
    }
    samples = {stage: [] for stage in STACK_STAGES}
    for _ in range(repeats):
        for stage, run in runs.items():
            start = time.perf_counter()
            run()
            samples[stage].append((time.perf_counter() - start) / num_steps * 1e6)
    return {stage: statistics.median(samples[stage]) for stage in STACK_STAGES}


def _peer_dmp(demo: Demonstration, num_kernels: int):
    from movement_primitives.dmp import CartesianDMP

    t = demo.t - demo.t[0]
    peer = CartesianDMP(
        execution_time=float(t[-1]), dt=DT, n_weights_per_dim=num_kernels, int_dt=DT
    )
    peer.imitate(t, np.hstack((demo.p, demo.q)))
    peer.configure(start_y=np.hstack((demo.p[0], demo.q[0])))
    return peer


def _peer_rollout(peer, start, num_steps: int) -> np.ndarray:
    peer.reset()
    y = np.array(start, dtype=float)
    yd = np.zeros(6)
    trajectory = np.empty((num_steps + 1, 7))
    trajectory[0] = y
    for k in range(num_steps):
        y, yd = peer.step(y, yd)
        trajectory[k + 1] = y
    return trajectory


def time_peer_step(demo: Demonstration, num_kernels: int, num_steps: int, repeats: int):
    """Median microseconds per peer step and the peer's reproduction error."""
    peer = _peer_dmp(demo, num_kernels)
    start = np.hstack((demo.p[0], demo.q[0]))
    per_step = _median_us_per_step(
        lambda: _peer_rollout(peer, start, num_steps), num_steps, repeats
    )
    trajectory = _peer_rollout(peer, start, demo.t.shape[0] - 1)
    position = np.linalg.norm(trajectory[:, :3] - demo.p, axis=1)
    angle = rotation_angle_between(trajectory[:, 3:], demo.q)
    error = ReproductionError(
        position_rms=float(np.sqrt(np.mean(position**2))),
        position_max=float(position.max()),
        orientation_rms=float(np.sqrt(np.mean(angle**2))),
        orientation_max=float(angle.max()),
    )
    return per_step, error


def _peer_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("movement_primitives")
    except Exception:
        return None


def run_benchmark(
    num_kernels: int = 50,
    repeats: int = 5,
    quick: bool = False,
    scenario_repeats: int = 3,
) -> dict:
    """Run every measurement; return the report as a JSON-ready dict.

    ``repeats``: runs per step figure (their median); ``scenario_repeats``:
    runs per robot scenario window (their best).  ``quick`` takes one run
    of each, over shorter rollouts and windows.
    """
    for name, value in (
        ("num_kernels", num_kernels),
        ("repeats", repeats),
        ("scenario_repeats", scenario_repeats),
    ):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    demo = peg_in_hole_approach()
    num_steps = demo.t.shape[0] - 1
    if quick:
        repeats = scenario_repeats = 1
        num_steps = 500
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=num_kernels)
    report = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "setup": {
            "demonstration": "bundled peg-in-hole approach",
            "duration_s": float(demo.t[-1] - demo.t[0]),
            "num_kernels": num_kernels,
            "dt_s": DT,
            "steps_per_run": num_steps,
            "repeats": repeats,
            "statistic": "median over repeats of wall time per step",
        },
        "ours": {
            "cdmp_step_us": time_cdmp_step(dmp, num_steps, repeats),
            "leafsystem_step_us": time_leafsystem_step(dmp, num_steps, repeats),
            "reproduction": asdict(reproduction_error(dmp, demo.t, demo.p, demo.q)),
        },
    }
    stack_us, progress = time_fused_learning_stack_step(dmp, num_steps, repeats)
    modular_us, _ = time_learning_stack_step(dmp, num_steps, repeats)
    report["setup"]["learning_stack"] = {
        "systems": "RefinementStack (the fused CDMP, FrenetSerretFrame, "
        "PhaseController (wrench), Displacement (d), RlsLearner); modular: "
        "the five systems wired as in diagrams/point_refinement",
        "backend": _default_backend(),
        "push_N": PUSH_N,
        "tool_offset_y_m": TOOL_OFFSET_Y_M,
        "K_l_fraction": LEARNING_FRACTION,
        "progress_reached": progress,
        "breakdown": "per-tick medians of the stack built up system by "
        "system, interleaved: cdmp (constant nu = 1), cdmp_frame_phase "
        "(+ FrenetSerretFrame, PhaseController), stack_learner_idle "
        "(+ Displacement, RlsLearner at K_l = 0), stack (K_l as above)",
    }
    report["ours"]["learning_stack_step_us"] = stack_us
    report["ours"]["modular_learning_stack_step_us"] = modular_us
    report["ours"]["learning_stack_breakdown_us"] = time_learning_stack_breakdown(
        dmp, num_steps, repeats
    )

    report["ours"]["stability_map_30x30_s"] = time_stability_map(30)
    report["ours"]["scenario_realtime"] = scenario_realtime_factors(
        QUICK_DURATION_S if quick else DURATION_S, repeats=scenario_repeats
    )
    report["ours"]["panda_realtime"] = panda_realtime_factors(
        repeats=scenario_repeats, compare_python=not quick
    )

    report["ours"]["tick_breakdown"] = (
        scenario_tick_breakdowns(chunks=2, chunk_s=0.1)
        if quick
        else scenario_tick_breakdowns()
    )
    try:
        import movement_primitives  # noqa: F401
    except ImportError:
        report["peer"] = {
            "available": False,
            "note": "movement-primitives is not installed (pip install "
            "'kinrefine[bench]'); only kinrefine's figures are reported",
        }
        return report
    peer_us, peer_error = time_peer_step(demo, num_kernels, num_steps, repeats)
    report["peer"] = {
        "available": True,
        "library": "movement_primitives.dmp.CartesianDMP.step",
        "version": _peer_version(),
        "step_us": peer_us,
        "reproduction": asdict(peer_error),
    }
    report["ratios"] = {
        "cdmp_step_over_peer_step": report["ours"]["cdmp_step_us"] / peer_us,
        "leafsystem_step_over_peer_step": report["ours"]["leafsystem_step_us"]
        / peer_us,
        "learning_stack_over_peer_step": report["ours"]["learning_stack_step_us"]
        / peer_us,
        "modular_learning_stack_over_peer_step": modular_us / peer_us,
    }
    return report


def format_report(report: dict) -> str:
    """A human-readable summary of :func:`run_benchmark`'s report."""
    ours = report["ours"]
    setup = report["setup"]
    lines = [
        f"kinrefine bench: N = {setup['num_kernels']} kernels, dt = "
        f"{setup['dt_s'] * 1e3:g} ms, {setup['steps_per_run']} steps x "
        f"{setup['repeats']} repeats (median)",
        f"  (a) CartesianDmp.step           {ours['cdmp_step_us']:8.1f} us/step",
        f"  (b) BidirectionalCdmp+Simulator {ours['leafsystem_step_us']:8.1f} us/step",
        f"  (c) learning stack+Simulator    {ours['learning_stack_step_us']:8.1f} "
        f"us/tick (RefinementStack, {setup['learning_stack']['backend']}; "
        f"progress reached {setup['learning_stack']['progress_reached']:.2f})",
        f"      modular, five systems       "
        f"{ours['modular_learning_stack_step_us']:8.1f} us/tick",
    ]
    peer = report["peer"]
    if peer["available"]:
        ratios = report["ratios"]
        lines += [
            f"  peer movement_primitives step   {peer['step_us']:8.1f} us/step "
            f"(v{peer['version']})",
            f"  ratio (a)/peer = {ratios['cdmp_step_over_peer_step']:.2f}, "
            f"(b)/peer = {ratios['leafsystem_step_over_peer_step']:.2f} "
            "(target for (a): at most 1.0)",
            f"  ratio (c)/peer = {ratios['learning_stack_over_peer_step']:.2f} "
            "(target for (c): at most 1.0); modular "
            f"{ratios['modular_learning_stack_over_peer_step']:.2f}",
        ]
    else:
        lines.append(f"  peer: {peer['note']}")
    stages = ours["learning_stack_breakdown_us"]
    lines.append("  modular (c) split, second timing (interleaved stages, us/tick):")
    previous = 0.0
    for stage, label in (
        ("cdmp", "BidirectionalCdmp (nu = 1)"),
        ("cdmp_frame_phase", "+ FrenetSerretFrame, PhaseController"),
        ("stack_learner_idle", "+ Displacement, RlsLearner at K_l = 0"),
        ("stack", "+ learning (RLS update, weight unpacking)"),
    ):
        lines.append(
            f"    {label:42s} {stages[stage]:8.1f} total, "
            f"{stages[stage] - previous:+8.1f}"
        )
        previous = stages[stage]
    lines.append(
        f"  stability map 30 x 30 (reduced and UR10 multibody): "
        f"{ours['stability_map_30x30_s']:.2f} s (target: below 60 s)"
    )
    lines += format_scenario_table(ours["scenario_realtime"])
    panda = ours["panda_realtime"]
    floor = panda["floor_inverse_dynamics_controller"]
    python = panda.get("python_backend")
    lines.append(
        f"  panda-pih station (target realtime factor "
        f"{panda['target_realtime_factor']:g}; station systems: "
        f"{panda['backend']}"
        + (
            ""
            if panda.get("kernel_first_call_s") is None
            else f", kernels loaded in {panda['kernel_first_call_s']:.2f} s"
        )
        + "):"
    )
    for key, label in (
        ("station", "free motion (its policy, no operator)"),
        ("guided", "guided (operator holds and pushes)"),
    ):
        figures = panda[key]
        line = (
            f"    {label:40s} realtime factor {figures['realtime_factor']:5.2f}, "
            f"{figures['cpu_us_per_tick']:6.1f} us/tick CPU"
        )
        if python is not None:
            old = python[key]
            line += (
                f" (python backend {old['realtime_factor']:.2f}, "
                f"{old['cpu_us_per_tick']:.1f} us/tick CPU)"
            )
        lines.append(line)
    lines.append(
        f"    {'floor: InverseDynamicsController':40s} realtime factor "
        f"{floor['realtime_factor']:5.2f}, {floor['cpu_us_per_tick']:6.1f} us/tick "
        "CPU "
        f"(station / floor wall time {panda['station_over_floor_wall']:.1f}, "
        f"guided {panda['guided_over_floor_wall']:.1f})"
    )

    lines += format_tick_breakdowns(ours["tick_breakdown"])
    lines.append("  reproduction error on the demonstration (RMS / max):")
    rows = [("kinrefine", ours["reproduction"])]
    if peer["available"]:
        rows.append(("movement_primitives", peer["reproduction"]))
    for name, error in rows:
        lines.append(
            f"    {name:20s} position {error['position_rms'] * 1e3:.4f} / "
            f"{error['position_max'] * 1e3:.4f} mm, orientation "
            f"{np.degrees(error['orientation_rms']):.4f} / "
            f"{np.degrees(error['orientation_max']):.4f} deg"
        )
    return "\n".join(lines)


def format_scenario_table(table: dict) -> list[str]:
    """The lines of the table of
    :func:`~kinrefine.analysis.scenario_bench.scenario_realtime_factors`.

    Realtime factor (RTF) = simulated / wall time, best run; us/tick is
    CPU time of this process per plant step; station / floor the ratio of
    their wall times; the target verdict compares the station's RTF.
    """
    lines = [
        f"  robot scenarios beside their floor (C++ InverseDynamicsController "
        f"holding the start, same scene), {table['duration_s']:g} s windows, "
        f"best of {table['repeats']}, station systems: {table['backend']}:",
        f"    {'scenario':16s} {'tick':>6s} {'station RTF':>11s} {'us/tick':>8s} "
        f"{'floor RTF':>9s} {'us/tick':>8s} {'station/floor':>13s}  target",
    ]
    for name, row in table["scenarios"].items():
        station, floor = row["station"], row["floor_inverse_dynamics_controller"]
        target = row["target_realtime_factor"]
        verdict = (
            "-"
            if target is None
            else f"{target:g}x: {'pass' if row['meets_target'] else 'FAIL'}"
        )
        lines.append(
            f"    {name:16s} {station['time_step_s'] * 1e3:4.1f}ms "
            f"{station['realtime_factor']:11.2f} {station['cpu_us_per_tick']:8.1f} "
            f"{floor['realtime_factor']:9.2f} {floor['cpu_us_per_tick']:8.1f} "
            f"{row['station_over_floor_wall']:13.1f}  {verdict}"
        )
    for name, row in table["scenarios"].items():
        lines.append(f"    {name}: {row['window']}")
    return lines


def write_report(path, report: dict) -> None:
    atomic_write_text(path, json.dumps(report, indent=2) + "\n")

"""The ``kinrefine`` command line.

Subcommands:

* ``demo``: the main job on built-in defaults: fit the bundled peg-in-hole
  demonstration, roll the policy out forward, stopped and backward, and
  write the demonstration, the policy, the rollout and its plots to ``out/``.
* ``fit DEMO.csv -o POLICY``: learn a policy from a demonstration CSV.
* ``rollout POLICY``: roll a policy out with a nu schedule; CSV and plots.
* ``simulate point --variant a|b|c``: refinement on a compliant tool
  (Section III); metrics.json and figures.
* ``simulate panda-pih``: the Panda peg-in-hole refinement (Section IV);
  metrics.json and figures.  Likewise ``simulate panda-grinding``,
  ``simulate ur10-assembly`` and ``simulate dual-lwr-poles`` (the bimanual
  LWR 4 pole assembly).
* ``stability --variant a|b|c --out DIR``: critical learning gain against
  environment stiffness; stability.json and figures.
* ``figures --out DIR [--quick]``: every figure from simulations (PDF and
  PNG) and ``figures.json`` (:mod:`kinrefine.analysis.figures`).
* ``bench``: per-step cost beside movement_primitives (``--json FILE``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# The least-squares problems here are small (kernels x samples): OpenBLAS's
# threads gain nothing on them and, on a busy machine, contend for the
# cores (a 20000 x 31 lstsq took 14 times longer with two threads than with
# one on a loaded 2-core machine).  Set before numpy loads OpenBLAS; a
# caller's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from kinrefine.diagrams.scenario_registry import (
    BATCH_SCENARIO_NAMES,
    SCENARIO_NAMES,
    scenario_entry,
)
from kinrefine.diagrams.scenario_registry import SCENARIOS as REGISTERED

# Each command imports what it runs inside its own function, on purpose:
# Drake, numba and matplotlib take seconds to load, and a command loads only
# the modules it needs.

DEMO_SCHEDULE = "0:1,3:0,4:-1,6:1.5"
"""The demo's nu(t): forward to 60 %, stop 1 s, back to 20 %, on to the end."""
DEMO_DURATION = 10.0


def _add_gain_arguments(parser):
    parser.add_argument(
        "--kernels", type=int, default=30, help="kernels per degree of freedom (N)"
    )
    parser.add_argument(
        "--alpha-z", type=float, default=48.0, help="alpha_z, eqs (1), (3)"
    )
    parser.add_argument(
        "--beta-z", type=float, default=None, help="beta_z (default alpha_z / 4)"
    )
    parser.add_argument("--alpha-s", type=float, default=2.0, help="alpha_s, eq (5)")


def _fit(demo, args):
    from kinrefine.systems.cdmp import (
        ALPHA_S_MAX,
        CONTROL_TIME_STEP,
        STEP_LIMIT,
        CartesianDmp,
        DmpGains,
        max_step_nu,
    )

    if args.kernels < 2:
        raise ValueError(f"--kernels must be at least 2, got {args.kernels}")
    beta_z = args.alpha_z / 4.0 if args.beta_z is None else args.beta_z
    gains = DmpGains(alpha_z=args.alpha_z, beta_z=beta_z, alpha_s=args.alpha_s)
    if gains.alpha_s > ALPHA_S_MAX:
        raise ValueError(
            f"--alpha-s must be at most {ALPHA_S_MAX:g} (the end phase exp(-alpha_s) "
            f"underflows), got {args.alpha_s:g}"
        )
    tau = float(demo.t[-1] - demo.t[0])
    # Refused before the fit: gains whose 1 kHz step cannot integrate the
    # fitted policy at nu = 1 (a policy that is refused anyway, by name).
    if tau > 0.0 and max_step_nu(gains, tau, CONTROL_TIME_STEP) < 1.0:
        raise ValueError(
            f"--alpha-z {args.alpha_z:g} / --beta-z {beta_z:g}: the CDMP's "
            f"{CONTROL_TIME_STEP * 1e3:g} ms step is unstable for tau = {tau:g} s "
            f"(nu dt |lambda| / tau > {STEP_LIMIT:g}); take alpha_z <= "
            f"{2.0 * STEP_LIMIT * tau / CONTROL_TIME_STEP:.3g} at beta_z = alpha_z / 4"
        )
    return CartesianDmp.fit(
        demo.t,
        demo.p,
        demo.q,
        num_kernels=args.kernels,
        alpha_z=args.alpha_z,
        beta_z=args.beta_z,
        alpha_s=args.alpha_s,
    )


def _print_reproduction(error) -> None:
    print(
        f"reproduction: position RMS {error.position_rms * 1e3:.4f} mm "
        f"(max {error.position_max * 1e3:.4f} mm), orientation RMS "
        f"{np.degrees(error.orientation_rms):.4f} deg "
        f"(max {np.degrees(error.orientation_max):.4f} deg)"
    )


def _write_rollout(
    dmp, schedule, dt, duration, out_dir: Path, demo=None, stem="rollout"
):
    from kinrefine.analysis.rollouts import plot_rollout, write_rollout_csv

    rollout = dmp.rollout(dt, schedule, duration=duration)
    written = [write_rollout_csv(out_dir / f"{stem}.csv", rollout)]
    written += plot_rollout(
        rollout, out_dir / stem, demonstration=demo, title=f"nu schedule {schedule}"
    )
    return rollout, written


def command_demo(args) -> int:
    from kinrefine.systems.output_folder import staged_output

    with staged_output(args.out, "demo") as staged:
        summary, written, report = _demo_into(staged.path, args)
    num_kernels, error, deviation, schedule = report
    print(f"fitted the bundled demonstration with N = {num_kernels} kernels")
    _print_reproduction(error)
    print(
        f"rollout {schedule}: {summary['direction_changes']} direction changes, "
        f"max deviation from the demonstrated path "
        f"{deviation.position_max * 1e3:.4f} mm / "
        f"{np.degrees(deviation.orientation_max):.4f} deg"
    )
    for path in written:
        print(f"wrote {staged.final(path)}")
    return 0


def _demo_into(out: Path, args):
    """Write the demo's files into ``out``: (summary, written, what to report)."""
    from kinrefine.diagrams.metrics import path_deviation, reproduction_error
    from kinrefine.models.demonstrations import (
        peg_in_hole_approach,
        write_demonstration_csv,
    )
    from kinrefine.models.files import atomic_write_text
    from kinrefine.systems.policy_file import save_policy
    from kinrefine.systems.schedules import PiecewiseConstantNu

    demo = peg_in_hole_approach()
    written = [write_demonstration_csv(out / "demonstration.csv", demo)]
    dmp = _fit(demo, args)
    written.append(
        save_policy(
            out / "policy.json",
            dmp,
            metadata={"source": "bundled peg-in-hole approach demonstration"},
        )
    )
    error = reproduction_error(dmp, demo.t, demo.p, demo.q)
    schedule = PiecewiseConstantNu.parse(DEMO_SCHEDULE)
    rollout, files = _write_rollout(dmp, schedule, 1e-3, DEMO_DURATION, out, demo)
    written += files
    deviation = path_deviation(rollout.p, rollout.q, demo.p, demo.q)
    summary = {
        "num_kernels": dmp.num_kernels,
        "tau_s": dmp.tau,
        "reproduction": error.__dict__,
        "schedule": str(schedule),
        "max_deviation_from_demonstrated_path": deviation.__dict__,
        "direction_changes": int(np.count_nonzero(np.diff(rollout.direction))),
        "final_progress": float(rollout.progress[-1]),
        "final_position_error_m": float(np.linalg.norm(rollout.p[-1] - demo.p[-1])),
    }
    written.append(
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    )
    return summary, written, (dmp.num_kernels, error, deviation, schedule)


def command_fit(args) -> int:
    from kinrefine.diagrams.metrics import reproduction_error
    from kinrefine.models.demonstrations import read_demonstration_csv
    from kinrefine.systems.output_folder import check_not_an_input, check_output_file
    from kinrefine.systems.policy_file import save_policy

    check_not_an_input(args.output, [args.demonstration], "-o/--output")
    check_output_file(args.output, "-o/--output")
    demo = read_demonstration_csv(args.demonstration)
    dmp = _fit(demo, args)
    # save_policy checks the policy in full before it writes: a fit that
    # cannot run never replaces an existing file.
    path = save_policy(args.output, dmp, metadata={"source": str(args.demonstration)})
    step = float(np.mean(np.diff(demo.t)))
    uniform = np.allclose(np.diff(demo.t), step, rtol=1e-6)
    if uniform and dmp.max_step_nu(step) >= 1.0:
        _print_reproduction(reproduction_error(dmp, demo.t, demo.p, demo.q))
    print(f"wrote {path}")
    return 0


def command_rollout(args) -> int:
    from kinrefine.systems.output_folder import check_output_folder, staged_output
    from kinrefine.systems.policy_file import load_policy
    from kinrefine.systems.schedules import PiecewiseConstantNu

    check_output_folder(args.out)
    dmp = load_policy(args.policy)
    schedule = PiecewiseConstantNu.parse(args.nu)
    duration = args.duration
    if duration is None:
        if len(schedule.values) > 1 or schedule.values[0] == 0.0:
            raise ValueError("--duration is required for a nu schedule or nu = 0")
        duration = dmp.tau / abs(schedule.values[0])
    # Refused here, before the folder is staged: a step the CDMP cannot
    # integrate, or more steps than a rollout takes.
    dmp.check_rollout(args.dt, max(abs(v) for v in schedule.values), duration)
    with staged_output(args.out, "rollout", inputs=[args.policy]) as staged:
        _, written = _write_rollout(dmp, schedule, args.dt, duration, staged.path)
    for path in written:
        print(f"wrote {staged.final(path)}")
    return 0


def command_simulate(args) -> int:
    from kinrefine.systems.output_folder import check_output_folder, staged_output

    # What can be refused from the command line alone is refused before the
    # scenario modules (pydrake) load.
    check_output_folder(args.out)
    if args.scenario_file is None:
        if args.scenario is None:
            raise ValueError(
                f"give a scenario name ({', '.join(SCENARIO_NAMES)}) or --scenario FILE"
            )
        if args.scenario not in SCENARIO_NAMES:
            raise ValueError(
                f"scenario must be one of {', '.join(SCENARIO_NAMES)}, "
                f"got {args.scenario!r}"
            )
        _check_simulate_flags(args.scenario, args)

    from kinrefine.diagrams.point_scenario import (
        PointScenario,
    )
    from kinrefine.diagrams.scenario_bounds import check_scenario_bounds

    if args.scenario_file is not None:
        from kinrefine.diagrams.scenario_files import (
            load_scenario,
            resolve_scenario_path,
            scenario_kind,
        )

        scenario = load_scenario(resolve_scenario_path(args.scenario_file))
        kind = scenario_kind(scenario)
        if args.scenario is not None and args.scenario != kind:
            raise ValueError(
                f"the scenario file {args.scenario_file} is a {kind!r} scenario, "
                f"not {args.scenario!r}"
            )
    elif args.scenario in ROBOT_SCENARIOS:
        kind = args.scenario
        scenario = _robot_module(kind)[1]()
    else:
        kind = "point"
        scenario = PointScenario(variant=args.variant or "a")
    _check_simulate_flags(kind, args)
    if kind in ROBOT_SCENARIOS:
        scenario = _robot_scenario_options(scenario, args)
    else:
        scenario = _with_overrides(scenario, args)
    check_scenario_bounds(scenario, kind)
    # The folder is checked (and staged) before anything is simulated.
    with staged_output(args.out, "simulate", inputs=_inputs(args)) as staged:
        if kind in ROBOT_SCENARIOS:
            written = _simulate_robot(kind, scenario, args, staged.path)
        else:
            written = _simulate_point(scenario, args, staged.path)
    for path in written:
        print(f"wrote {staged.final(path)}")
    return 0


def _inputs(args) -> list:
    return [] if args.scenario_file is None else [args.scenario_file]


def _check_simulate_flags(kind, args) -> None:
    """A flag that does not apply to scenario ``kind`` is an error."""
    if args.replay_fps is not None and not args.replay:
        raise ValueError("--replay-fps applies only with --replay")
    if args.no_batch and kind in ROBOT_SCENARIOS and kind not in BATCH_SCENARIO_NAMES:
        raise ValueError(
            "--no-batch: only the point scenario and dual-lwr-poles run the "
            "batch-regression baseline"
        )
    if args.variant is not None and kind in ROBOT_SCENARIOS:
        raise ValueError(
            "--variant: the robot scenarios have their own variant "
            "(panda-pih, panda-grinding: a; ur10-assembly: b; dual-lwr-poles: c)"
        )


def _with_overrides(scenario, args):
    """``scenario`` with the command line's overrides (validated again)."""
    import dataclasses

    changes = {}
    if args.variant is not None:
        changes["variant"] = args.variant
    if args.method is not None:
        changes["method"] = args.method
    if args.displacement is not None:
        changes["displacement"] = args.displacement
    if args.learning_fraction is not None:
        changes["learning_fraction"] = args.learning_fraction
    if args.passes is not None:
        changes["passes"] = scenario.passes[: args.passes]
    if args.no_velocity_pass:
        changes["velocity_profile"] = []
    return dataclasses.replace(scenario, **changes)


def _simulate_point(scenario, args, out: Path) -> list:
    """Run the point scenario; write its files into ``out``; the paths."""
    from kinrefine.analysis.progress import ProgressReporter
    from kinrefine.analysis.refinement_plots import (
        plot_batch_against_recursive,
        plot_convergence,
        plot_paths,
        plot_signals,
        plot_speed_profile,
    )
    from kinrefine.diagrams.point_refinement import (
        point_batch_baselines,
        run_point_refinement,
    )
    from kinrefine.diagrams.scenario_files import dump_scenario
    from kinrefine.diagrams.session import write_metrics
    from kinrefine.systems.policy_file import save_policy

    variant = scenario.variant
    with ProgressReporter(f"point {variant}", quiet=args.quiet) as progress:
        result = run_point_refinement(scenario, progress=progress)
    metrics = result.metrics
    written = [dump_scenario(scenario, out / "scenario.yaml")]
    if not args.no_batch:
        batch = point_batch_baselines(result)
        written += plot_batch_against_recursive(
            result.target, result.refined_policy, batch, out / "batch_vs_recursive"
        )
    written.append(write_metrics(out / "metrics.json", metrics))
    written.append(save_policy(out / "refined_policy.json", result.final_policy))
    written += plot_paths(result, out / "paths", title=f"variant {variant}")
    written += plot_convergence({variant: metrics}, out / "convergence")
    written += plot_signals(result, out / "signals")
    if "velocity_pass" in metrics:
        written += plot_speed_profile(result, scenario, out / "speed_profile")
    if args.replay:
        from kinrefine.analysis.replay import write_point_replay

        fps = _replay_fps(args)
        replay = write_point_replay(result, out / "replay.html", fps=fps)
        written.append(replay)
        print(f"replay at {fps:g} fps: {replay.stat().st_size / 1e6:.1f} MB ({replay})")
    if len(metrics["passes"]) < 2:
        raise ValueError("the session ended before its first pass was complete")
    first, last = metrics["passes"][0], metrics["passes"][-1]
    print(
        f"variant {variant}: position RMS {first['position_rms_m'] * 1e3:.2f} -> "
        f"{last['position_rms_m'] * 1e3:.3f} mm, orientation RMS "
        f"{np.degrees(first['orientation_rms_rad']):.2f} -> "
        f"{np.degrees(last['orientation_rms_rad']):.3f} deg, end pose "
        f"{first['end_position_error_m'] * 1e3:.2f} -> "
        f"{last['end_position_error_m'] * 1e3:.3f} mm over "
        f"{len(metrics['passes']) - 1} passes; realtime factor "
        f"{metrics['simulation']['realtime_factor']:.2f}"
    )
    return written


def _replay_fps(args) -> float:
    return DEFAULT_REPLAY_FPS if args.replay_fps is None else args.replay_fps


DEFAULT_REPLAY_FPS = 15.0
"""Frames per second of ``--replay`` unless ``--replay-fps`` says."""


ROBOT_SCENARIOS = {
    entry.name: (entry.module, entry.class_name, entry.runner_name)
    for entry in REGISTERED
    if entry.robot
}
"""The robot scenarios (Section IV), run from their scenario dataclass (a
scenario file's, or the default), with ``--replay``: kind -> (module,
dataclass, runner ``run(scenario, progress=...)``)."""


def _robot_module(kind):
    """(module, scenario dataclass, runner) of the robot scenario ``kind``."""
    import importlib

    module_name, class_name, runner = ROBOT_SCENARIOS[kind]
    module = importlib.import_module(module_name)
    return module, getattr(module, class_name), getattr(module, runner)


def _simulate_robot(kind, scenario, args, out: Path) -> list:
    """Run a robot scenario: scenario.yaml, metrics, figures and, with
    ``--replay``, the Meshcat replay (OUT/replay.html).  Progress goes to
    the terminal (not with ``--quiet``, in CI or off a terminal)."""
    import dataclasses

    from kinrefine.analysis.progress import ProgressReporter
    from kinrefine.diagrams.scenario_files import dump_scenario

    # Rebuilt, so that the dataclass validates the flags' changes.
    scenario = dataclasses.replace(scenario)
    module, _, runner = _robot_module(kind)
    with ProgressReporter(kind, quiet=args.quiet) as progress:
        result = runner(scenario, progress=progress)
    written = [dump_scenario(scenario, out / "scenario.yaml")]
    if args.replay:
        from kinrefine.analysis.replay import write_robot_replay

        fps = _replay_fps(args)
        replay, statistics = write_robot_replay(result, out / "replay.html", fps=fps)
        written.append(replay)
        print(
            f"replay at {fps:g} fps: {statistics['frames']} frames, "
            f"{replay.stat().st_size / 1e6:.1f} MB, built in "
            f"{statistics['seconds']:.1f} s ({replay})"
        )
    if kind in BATCH_SCENARIO_NAMES and not args.no_batch:
        from kinrefine.analysis.refinement_plots import plot_batch_against_recursive

        # ref [16]'s method on the same guidance, the paper's comparison for
        # this experiment (metrics.json: batch_baseline).
        batch = getattr(module, scenario_entry(kind).batch_name)(result)
        written += plot_batch_against_recursive(
            result.target, result.refined_policy, batch, out / "batch_vs_recursive"
        )
    written = [*written, *module.write_outputs(result, out)]
    if kind == "panda-pih":
        _report_panda_pih(result)
    else:
        _report_robot_scenario(kind, result)
    return written


def _report_panda_pih(result) -> None:
    metrics = result.metrics
    first, last = metrics["passes"][0], metrics["passes"][-1]
    replay = metrics["final_replay"]
    print(
        f"panda-pih: first attempt stopped at progress "
        f"{metrics['initial_attempt']['stop_progress']:.3f}; position RMS "
        f"{first['position_rms_m'] * 1e3:.2f} -> {last['position_rms_m'] * 1e3:.2f}"
        f" mm over {len(metrics['passes']) - 1} passes; final replay depth "
        f"{replay['depth_m'] * 1e3:.1f} mm, max force {replay['max_force_N']:.1f} N,"
        f" {'success' if replay['success'] else 'failure'}; realtime factor "
        f"{metrics['simulation']['realtime_factor']:.2f}"
    )


def _robot_scenario_options(scenario, args):
    """The flags that robot scenarios share, applied to their dataclass."""
    if args.method is not None:
        scenario.method = args.method
    if args.learning_fraction is not None:
        scenario.learning_fraction = args.learning_fraction
    if args.passes is not None:
        scenario.passes = scenario.passes[: args.passes]
    # A flag the scenario has no use for is an error, not silently dropped.
    if args.no_velocity_pass:
        if not hasattr(scenario, "velocity_profile"):
            raise ValueError("--no-velocity-pass: this scenario has no velocity pass")
        scenario.velocity_profile = []
    if args.displacement is not None:
        if not hasattr(scenario, "displacement"):
            raise ValueError(
                "--displacement: this scenario's displacement is fixed by its variant"
            )
        scenario.displacement = args.displacement
    return scenario


def _report_robot_scenario(name, result) -> None:
    passes = result.metrics["passes"]
    print(
        f"{name}: position RMS {passes[0]['position_rms_m'] * 1e3:.2f} -> "
        f"{passes[-1]['position_rms_m'] * 1e3:.2f} mm over {len(passes) - 1} passes"
    )


def command_bench(args) -> int:
    from kinrefine.analysis.bench import format_report, run_benchmark, write_report

    report = run_benchmark(
        num_kernels=args.kernels,
        repeats=args.repeats,
        quick=args.quick,
        scenario_repeats=args.scenario_repeats,
    )
    print(format_report(report))
    if args.json:
        write_report(args.json, report)
        print(f"wrote {args.json}")
    return 0


def command_sweep(args) -> int:
    from kinrefine.analysis.sweep import run_sweep
    from kinrefine.analysis.sweep_bench import format_bench, run_sweep_bench
    from kinrefine.analysis.sweep_spec import load_spec, select_runs

    if args.workers is not None and args.scheduler is not None:
        raise ValueError(
            "--workers and --scheduler: give one (a scheduler has its own)"
        )
    spec = load_spec(args.spec)
    if args.select:
        spec = select_runs(spec, args.select)
    if args.bench:
        if args.scheduler is not None:
            raise ValueError("--bench measures LocalClusters; no --scheduler")
        report = run_sweep_bench(spec, Path(args.out), quiet=args.quiet)
        print(format_bench(report))
        print(f"wrote {Path(args.out) / 'bench.json'}")
        return 0
    print(f"{args.spec}: {len(spec.runs)} runs", file=sys.stderr)
    try:
        outcome = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            quiet=args.quiet,
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: {Path(args.out) / 'results.parquet'} holds the runs "
            "that ended; the same command resumes",
            file=sys.stderr,
        )
        return 130
    success = outcome.summary["success"]
    low, high = success["interval"]
    print(
        f"{outcome.executed} runs now, {outcome.skipped} from before; "
        f"success {success['successes']}/{success['runs']} "
        f"[{low:.3f}, {high:.3f}] (95 % Wilson); "
        + ", ".join(f"{k} {v}" for k, v in sorted(outcome.summary["statuses"].items()))
    )
    for path in outcome.files:
        print(f"wrote {path}")
    return 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be a whole number, got {text!r}"
        ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not (value > 0.0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return value


ANALYSIS_COMMANDS = {
    "stability": "critical gains of the learning, phase and pass-to-pass loops",
    "figures": "regenerate every figure from simulations (PDF and PNG)",
}
"""Subcommands whose parsers live in analysis modules that take seconds to
import (pydrake, matplotlib): built only when the command line names them
or asks for help, so that a refusal of another command's input is not
kept waiting."""


def build_parser(full: bool = True) -> argparse.ArgumentParser:
    """The command line's parser; ``full=False`` registers the
    :data:`ANALYSIS_COMMANDS` as names only (their options unparsed)."""
    parser = argparse.ArgumentParser(
        prog="kinrefine",
        description="Incremental policy refinement by kinesthetic guidance (Drake).",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    demo = commands.add_parser("demo", help="the main job on built-in defaults")
    demo.add_argument("--out", default="out", help="output folder (default out/)")
    _add_gain_arguments(demo)
    demo.set_defaults(run=command_demo)

    fit = commands.add_parser("fit", help="learn a policy from a demonstration CSV")
    fit.add_argument("demonstration", help="CSV with header t,x,y,z,qw,qx,qy,qz")
    fit.add_argument("-o", "--output", required=True, help="policy file to write")
    _add_gain_arguments(fit)
    fit.set_defaults(run=command_fit)

    rollout = commands.add_parser("rollout", help="roll a policy out; CSV and plots")
    rollout.add_argument("policy", help="policy file written by 'kinrefine fit'")
    rollout.add_argument(
        "--nu",
        default="1",
        help="nu: a number, or time:nu pairs held until the next, e.g. 0:1,3:0,4:-1",
    )
    rollout.add_argument("--dt", type=float, default=1e-3, help="step [s]")
    rollout.add_argument(
        "--duration", type=float, default=None, help="[s] (default tau / |nu|)"
    )
    rollout.add_argument("--out", default="out", help="output folder")
    rollout.set_defaults(run=command_rollout)

    simulate = commands.add_parser("simulate", help="run a refinement scenario")
    simulate.add_argument(
        "scenario",
        nargs="?",
        default=None,
        help="built-in scenario: point, panda-pih, panda-grinding, "
        "ur10-assembly or dual-lwr-poles (or give --scenario FILE)",
    )
    simulate.add_argument(
        "--scenario",
        dest="scenario_file",
        metavar="FILE",
        default=None,
        help="scenario YAML file, or the name of a shipped one (point_a, point_b, "
        "point_c, panda_pih, panda_grinding, ur10_assembly, dual_lwr_poles; "
        "models/scenarios/); the other options override it",
    )
    simulate.add_argument(
        "--variant",
        choices=("a", "b", "c"),
        default=None,
        help="point variant (default a, or the scenario file's)",
    )
    simulate.add_argument("--out", default="out", help="output folder")
    simulate.add_argument(
        "--no-batch",
        action="store_true",
        help="skip the batch-regression baseline (point, dual-lwr-poles)",
    )
    simulate.add_argument(
        "--passes",
        type=_positive_int,
        default=None,
        help="run only the first N passes (N >= 1)",
    )
    simulate.add_argument(
        "--no-velocity-pass", action="store_true", help="skip the velocity pass"
    )
    simulate.add_argument(
        "--displacement",
        choices=("d", "d_prime", "d_double_prime", "d_normal"),
        default=None,
        help="override the variant's displacement (eqs 21, 22, 24; d_normal: "
        "eq 21 with its position part normal to t_p)",
    )
    simulate.add_argument(
        "--method",
        choices=("kinrefine", "paper"),
        default=None,
        help="kinrefine (the defaults) or paper: the paper's method as "
        "written (docs/experiments/paper-method.md; default: the scenario "
        "file's, else kinrefine)",
    )
    simulate.add_argument(
        "--learning-fraction",
        type=float,
        default=None,
        help="kappa: fraction of the displacement absorbed per update",
    )
    simulate.add_argument(
        "--replay",
        action="store_true",
        help="also write OUT/replay.html, a self-contained Meshcat replay",
    )
    simulate.add_argument(
        "--replay-fps",
        type=_positive_float,
        default=None,
        help="frames per second of the replay (default 15; fewer, smaller file); "
        "only with --replay",
    )
    simulate.add_argument(
        "--quiet",
        action="store_true",
        help="no progress line (it is shown only on a terminal, never in CI)",
    )
    simulate.set_defaults(run=command_simulate)

    if full:
        from kinrefine.analysis.stability_cli import add_stability_parser

        add_stability_parser(commands)
        from kinrefine.analysis.figures import add_figures_parser

        add_figures_parser(commands)
    else:
        for name, text in ANALYSIS_COMMANDS.items():
            commands.add_parser(name, help=text)
    bench = commands.add_parser(
        "bench", help="per-step cost beside movement_primitives"
    )
    bench.add_argument("--json", default=None, help="also write the report here")
    bench.add_argument(
        "--kernels", type=_positive_int, default=50, help="N for both libraries"
    )
    bench.add_argument(
        "--repeats", type=_positive_int, default=5, help="runs per step figure"
    )
    bench.add_argument(
        "--scenario-repeats",
        type=_positive_int,
        default=3,
        help="runs per robot scenario window (best of them)",
    )
    bench.add_argument(
        "--quick", action="store_true", help="one short run each (a smoke test)"
    )
    bench.set_defaults(run=command_bench)

    sweep = commands.add_parser(
        "sweep", help="a parameter sweep or Monte-Carlo study on Dask"
    )
    sweep.add_argument("spec", help="sweep spec YAML (kinrefine.analysis.sweep_spec)")
    sweep.add_argument("--out", required=True, help="output folder (resumed)")
    sweep.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="workers of the local Dask cluster (default one a core)",
    )
    sweep.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler to use instead, e.g. tcp://host:8786",
    )
    sweep.add_argument(
        "--select",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="run only the runs with this factor value (or seed=N); repeatable: "
        "a slice that the whole spec later resumes from",
    )
    sweep.add_argument(
        "--bench",
        action="store_true",
        help="throughput with 1 and 2 workers on the spec's runs, and the "
        "scheduler's cost per task (OUT/bench.json)",
    )
    sweep.add_argument(
        "--quiet",
        action="store_true",
        help="no progress line (it is shown only on a terminal, never in CI)",
    )
    sweep.set_defaults(run=command_sweep)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    light = bool(argv) and argv[0] in ("demo", "fit", "rollout", "simulate", "bench")
    args = build_parser(full=not light).parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, OSError, RecursionError, ArithmeticError) as error:
        print(f"kinrefine {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # The output folder is staged: nothing of this run was kept.
        print(f"kinrefine {args.command}: interrupted", file=sys.stderr)
        return 130


def _one_line(error: BaseException) -> str:
    """The error as one line; an OS error names its file, a numerical one
    says so (the arguments were checked before the work, so it is a bug or
    a case the checks do not know)."""
    if isinstance(error, OSError) and error.filename is not None:
        text = f"{error.filename}: {error.strerror or error}"
    elif isinstance(error, RecursionError):
        text = "input nested too deeply"
    elif isinstance(error, ArithmeticError):
        text = f"numerical failure ({type(error).__name__}: {error})"
    else:
        text = str(error)
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())

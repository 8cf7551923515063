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

from kinrefine.diagrams.scenario_registry import SCENARIO_NAMES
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
    from kinrefine.systems.cdmp import CartesianDmp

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
    from kinrefine.diagrams.metrics import path_deviation, reproduction_error
    from kinrefine.models.demonstrations import (
        peg_in_hole_approach,
        write_demonstration_csv,
    )
    from kinrefine.models.files import atomic_write_text
    from kinrefine.systems.policy_file import save_policy
    from kinrefine.systems.schedules import PiecewiseConstantNu

    out = Path(args.out)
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
    print(f"fitted the bundled demonstration with N = {dmp.num_kernels} kernels")
    _print_reproduction(error)
    print(
        f"rollout {schedule}: {summary['direction_changes']} direction changes, "
        f"max deviation from the demonstrated path "
        f"{deviation.position_max * 1e3:.4f} mm / "
        f"{np.degrees(deviation.orientation_max):.4f} deg"
    )
    for path in written:
        print(f"wrote {path}")
    return 0


def command_fit(args) -> int:
    from kinrefine.diagrams.metrics import reproduction_error
    from kinrefine.models.demonstrations import read_demonstration_csv
    from kinrefine.systems.policy_file import save_policy

    demo = read_demonstration_csv(args.demonstration)
    dmp = _fit(demo, args)
    path = save_policy(args.output, dmp, metadata={"source": str(args.demonstration)})
    if np.allclose(np.diff(demo.t), np.mean(np.diff(demo.t)), rtol=1e-6):
        _print_reproduction(reproduction_error(dmp, demo.t, demo.p, demo.q))
    print(f"wrote {path}")
    return 0


def command_rollout(args) -> int:
    from kinrefine.systems.policy_file import load_policy
    from kinrefine.systems.schedules import PiecewiseConstantNu

    dmp = load_policy(args.policy)
    schedule = PiecewiseConstantNu.parse(args.nu)
    duration = args.duration
    if duration is None:
        if len(schedule.values) > 1 or schedule.values[0] == 0.0:
            raise ValueError("--duration is required for a nu schedule or nu = 0")
        duration = dmp.tau / abs(schedule.values[0])
    _, written = _write_rollout(dmp, schedule, args.dt, duration, Path(args.out))
    for path in written:
        print(f"wrote {path}")
    return 0


def command_simulate(args) -> int:
    from kinrefine.diagrams.point_refinement import PointScenario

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
    elif args.scenario is None:
        raise ValueError(
            f"give a scenario name ({', '.join(SCENARIO_NAMES)}) or --scenario FILE"
        )
    elif args.scenario in ROBOT_SCENARIOS:
        kind = args.scenario
        scenario = _robot_module(kind)[1]()
    elif args.scenario == "point":
        kind = "point"
        scenario = PointScenario(variant=args.variant or "a")
    else:
        raise ValueError(
            f"scenario must be one of {', '.join(SCENARIO_NAMES)}, "
            f"got {args.scenario!r}"
        )
    if kind in ROBOT_SCENARIOS:
        return _simulate_robot(kind, _robot_scenario_options(scenario, args), args)
    return _simulate_point(_with_overrides(scenario, args), args)


def _with_overrides(scenario, args):
    """``scenario`` with the command line's overrides (validated again)."""
    import dataclasses

    changes = {}
    if args.variant is not None:
        changes["variant"] = args.variant
    if args.displacement is not None:
        changes["displacement"] = args.displacement
    if args.learning_fraction is not None:
        changes["learning_fraction"] = args.learning_fraction
    if args.passes is not None:
        if args.passes < 0:
            raise ValueError(f"--passes must be >= 0, got {args.passes}")
        changes["passes"] = scenario.passes[: args.passes]
    if args.no_velocity_pass:
        changes["velocity_profile"] = []
    return dataclasses.replace(scenario, **changes)


def _simulate_point(scenario, args) -> int:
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
        write_metrics,
    )
    from kinrefine.diagrams.scenario_files import dump_scenario
    from kinrefine.systems.policy_file import save_policy

    out = Path(args.out)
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

        replay = write_point_replay(result, out / "replay.html", fps=args.replay_fps)
        written.append(replay)
        print(
            f"replay at {args.replay_fps:g} fps: "
            f"{replay.stat().st_size / 1e6:.1f} MB ({replay})"
        )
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
    for path in written:
        print(f"wrote {path}")
    return 0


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


def _simulate_robot(kind, scenario, args) -> int:
    """Run a robot scenario: scenario.yaml, metrics, figures and, with
    ``--replay``, the Meshcat replay (OUT/replay.html).  Progress goes to
    the terminal (not with ``--quiet``, in CI or off a terminal)."""
    import dataclasses

    from kinrefine.analysis.progress import ProgressReporter
    from kinrefine.diagrams.scenario_files import dump_scenario

    # Rebuilt, so that the dataclass validates the flags' changes.
    scenario = dataclasses.replace(scenario)
    module, _, runner = _robot_module(kind)
    out = Path(args.out)
    with ProgressReporter(kind, quiet=args.quiet) as progress:
        result = runner(scenario, progress=progress)
    written = [dump_scenario(scenario, out / "scenario.yaml")]
    if args.replay:
        from kinrefine.analysis.replay import write_robot_replay

        replay, statistics = write_robot_replay(
            result, out / "replay.html", fps=args.replay_fps
        )
        written.append(replay)
        print(
            f"replay at {args.replay_fps:g} fps: {statistics['frames']} frames, "
            f"{replay.stat().st_size / 1e6:.1f} MB, built in "
            f"{statistics['seconds']:.1f} s ({replay})"
        )
    if kind == "panda-pih":
        return _report_panda_pih(result, module.write_outputs, written, args)
    return _report_robot_scenario(
        kind, result, module.write_outputs, args, written=written
    )


def _report_panda_pih(result, write_outputs, written, args) -> int:
    written = [*written, *write_outputs(result, Path(args.out))]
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
    for path in written:
        print(f"wrote {path}")
    return 0


def _robot_scenario_options(scenario, args):
    """The flags that robot scenarios share, applied to their dataclass."""
    if args.learning_fraction is not None:
        scenario.learning_fraction = args.learning_fraction
    if args.passes is not None:
        if args.passes < 0:
            raise ValueError(f"--passes must be >= 0, got {args.passes}")
        scenario.passes = scenario.passes[: args.passes]
    # A flag the scenario has no use for is an error, not silently dropped.
    if getattr(args, "variant", None) is not None:
        raise ValueError(
            "--variant: the robot scenarios have their own variant "
            "(panda-pih, panda-grinding: a; ur10-assembly: b; dual-lwr-poles: c)"
        )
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


def _report_robot_scenario(name, result, write_outputs, args, written=()) -> int:
    written = [*written, *write_outputs(result, Path(args.out))]
    passes = result.metrics["passes"]
    print(
        f"{name}: position RMS {passes[0]['position_rms_m'] * 1e3:.2f} -> "
        f"{passes[-1]['position_rms_m'] * 1e3:.2f} mm over {len(passes) - 1} passes"
    )
    for path in written:
        print(f"wrote {path}")
    return 0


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
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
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
        "--no-batch", action="store_true", help="skip the batch-regression baseline"
    )
    simulate.add_argument(
        "--passes", type=int, default=None, help="run only the first N passes"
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
        default=15.0,
        help="frames per second of the replay (default 15; fewer, smaller file)",
    )
    simulate.add_argument(
        "--quiet",
        action="store_true",
        help="no progress line (it is shown only on a terminal, never in CI)",
    )
    simulate.set_defaults(run=command_simulate)

    from kinrefine.analysis.stability_cli import add_stability_parser

    add_stability_parser(commands)
    from kinrefine.analysis.figures import add_figures_parser

    add_figures_parser(commands)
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
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"kinrefine {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""``kinrefine stability``: the critical learning/phase gain against k_env.

Usage::

    kinrefine stability --variant b --robot ur10 --out DIR [--quick]
    kinrefine stability --variant b --robot ur10 --scheduler-demo --out DIR
    kinrefine stability --variant a --robot panda --out DIR
    kinrefine stability --variant c --robot lwr4 --out DIR
    kinrefine stability --loop learning|phase|passes|schedule --out DIR [--quick]

These analyse the learner frozen after a reset (``--loop frozen``, the
default); ``--loop learning`` (:mod:`~kinrefine.analysis.learning_cli`) the
learner that runs, ``--loop phase`` (:mod:`~kinrefine.analysis.phase_cli`)
eq (18)'s loop, ``--loop passes`` (:mod:`~kinrefine.analysis.pass_cli`)
the pass-to-pass convergence, ``--loop schedule``
(:mod:`~kinrefine.analysis.schedule_cli`) the gain schedule built on them.
Each variant has the loops through the environment that Section III names
(:mod:`kinrefine.analysis.stability`, :mod:`~kinrefine.analysis.stability_variants`,
:mod:`~kinrefine.analysis.stability_multibody`):

* ``b``: ``normal_learning`` (eq 25 driven by the wrench d' of eq 22); the
  reduced model with the UR10's k_robot from ``tcp_compliance``, and the
  UR10 multibody diagram (method ``multibody``, its spectral radii too).
* ``a``: ``tangent_phase`` (eq 18 against an obstacle ahead, gain k_1) and
  ``normal_learning`` (eq 25 driven by d of eq 21).
* ``c``: ``normal_learning`` (d'' of eq 24) and ``tangent_phase`` (eq 23,
  gain k_3).

Robots: ``ur10`` (variant b only: the stiff arm), ``panda`` (3000 N/m
tangent, 500 N/m normal, 4.5 kg) and ``lwr4`` (500 N/m, 4.0 kg) for a and c
(in c every direction is compliant, so the normal stiffness is used along
the tangent too).  Default: the paper's robot of the variant.

``--scheduler-demo`` (variant b, ur10) runs
:func:`~kinrefine.analysis.scheduler_demo.run_scheduler_demo` instead of the
sweep: the UR10 station's stiff arm (differential IK, torque limits, wrist
F/T sensor) against a spring whose stiffness jumps tenfold mid-pass, with
the scheduled, the free-motion and the safe fixed gain.  It writes
``DIR/scheduler.json`` (keys in
:func:`~kinrefine.analysis.scheduler_demo.scheduler_report`) and
``scheduler_stiffness_jump`` (F, K_l and k_env_hat against t) and prints
the three passes' numbers (:func:`scheduler_summary`).

Figures (PDF and PNG, :mod:`kinrefine.diagrams.style`) per loop:
``{loop}_stability_map`` (spectral radius over (k_env, gain) with the
critical-gain curve), ``{loop}_critical_gain`` (every method on one plot)
and ``{loop}_eigenvalue_loci`` (the loci in the z-plane with the unit
circle); with ``time_domain_multibody``, ``normal_learning_time_domain``
(F(t) of each run, the criterion's windows shaded).  ``--quick`` uses
12 x 12 grids instead of 30 x 30 (b: and skips the Drake-diagram
bisection and the time-domain runs, the slowest parts).

The keys of ``stability.json``: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from kinrefine.analysis import scheduler_demo, stability, stability_variants
from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.pass_cli import command_passes_stability
from kinrefine.analysis.phase_cli import command_phase_stability
from kinrefine.analysis.schedule_cli import command_schedule_stability
from kinrefine.analysis.stability_multibody import (
    TIME_DOMAIN_K_ENV,
    MultibodyLoop,
    confirm_multibody_in_time_domain,
)
from kinrefine.diagrams.style import (
    DOUBLE_COLUMN_WIDTH,
    SINGLE_COLUMN_WIDTH,
    paper_style,
    save_figure,
)
from kinrefine.models.files import atomic_write_bytes
from kinrefine.systems.output_folder import check_output_folder, staged_output

VARIANT_ROBOTS = {"a": ("panda", "lwr4"), "b": ("ur10",), "c": ("lwr4", "panda")}
"""The robots each variant can be run with; the first is the paper's."""

_COMPLIANT = {
    "panda": {"tangent": 3000.0, "normal": 500.0, "mass": 4.5},
    "lwr4": {"tangent": 500.0, "normal": 500.0, "mass": 4.0},
}
LOCUS_K_ENV = (1e2, 1e4, 1e6)
"""Environment stiffnesses of the eigenvalue loci [N/m]."""


def _finite_or_none(values):
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values).ravel()]


def _nested(array):
    array = np.asarray(array, dtype=float)
    return np.where(np.isfinite(array), array, np.nan).tolist()


def _gain_grid(curves, size):
    values = np.concatenate([c[np.isfinite(c)] for c in curves])
    return np.logspace(np.log10(values.min()) - 1.0, np.log10(values.max()) + 0.7, size)


def _loci(eigenvalue_locus, k_env_values, gains):
    loci = np.array([eigenvalue_locus(k, gains) for k in k_env_values])
    return {
        "k_env": list(k_env_values),
        "gains": gains.tolist(),
        "real": loci.real.tolist(),
        "imag": loci.imag.tolist(),
    }


def _variant_b_loop(size: int, quick: bool, loop: MultibodyLoop | None = None):
    loop = MultibodyLoop(AdmittanceLoopParams()) if loop is None else loop
    params = loop.reduced_params()
    k_env = np.logspace(2, 6, size)
    methods = ["analytic", "jury", "closed_form", "jury_cubic", "routh", "quasi_static"]
    if not quick:
        methods.insert(2, "drake")
    curves = {
        m: stability.critical_gain_curve(k_env, params, method=m) for m in methods
    }
    curves["multibody"] = np.array([loop.critical_gain(float(k)) for k in k_env])
    gains = _gain_grid([curves["analytic"]], size)
    radii = stability.stability_map(k_env, gains, params)
    radii_multibody = np.array([loop.spectral_radii(float(k), gains) for k in k_env])
    locus_gains = np.logspace(
        np.log10(curves["analytic"].min()) - 1,
        np.log10(curves["analytic"].max()) + 0.5,
        40,
    )
    loci = _loci(
        lambda k, g: stability.eigenvalue_locus(replace(params, k_env=k), g),
        LOCUS_K_ENV,
        locus_gains,
    )
    parameters = asdict(params)
    parameters["gains"] = asdict(params.gains)
    report = {
        "gain_name": "K_l",
        "gain_unit": "m/N",
        "parameters": parameters,
        "k_env_grid": k_env.tolist(),
        "gain_grid": gains.tolist(),
        "spectral_radius": _nested(radii),
        "spectral_radius_multibody": _nested(radii_multibody),
        "critical_gain": {m: _finite_or_none(c) for m, c in curves.items()},
        "eigenvalue_loci": loci,
        "agreement": _agreement(curves, k_env, params, loop, quick),
    }
    if not quick:
        report["time_domain_multibody"] = [
            _time_domain_entry(confirm_multibody_in_time_domain(k, loop=loop))
            for k in TIME_DOMAIN_K_ENV
        ]
        report["time_domain_station"] = [
            _time_domain_entry(
                confirm_multibody_in_time_domain(k, loop=loop, arm="station")
            )
            for k in STATION_K_ENV
        ]
    return {"normal_learning": report}


STATION_K_ENV = (1e4,)
"""k_env of the station-arm time-domain runs [N/m] (~1.2 ms per tick, five
times the analysis diagram's: one stiffness)."""

AGREEMENT_K_ENV = (1e2, 1e3, 1e4, 1e5, 1e6)
"""Environment stiffnesses of the agreement table [N/m] (the decades)."""

AGREEMENT_METHODS = ("analytic", "drake", "multibody", "closed_form")
"""The methods of the agreement table: the reduced model's spectral radius,
the reduced Drake diagram's AutoDiffXd Jacobian, the UR10 diagram's, and
closed form (d).  ``drake`` is left out with ``--quick``."""


def _agreement(curves, k_env, params, loop, quick):
    """The agreement section of ``stability.json`` (module docstring)."""
    methods = [m for m in AGREEMENT_METHODS if not (quick and m == "drake")]
    decades = np.array(AGREEMENT_K_ENV)
    at_decades = {}
    for method in methods:
        if method == "multibody":
            values = [loop.critical_gain(float(k)) for k in decades]
        else:
            values = stability.critical_gain_curve(decades, params, method=method)
        at_decades[method] = _finite_or_none(values)
    analytic = curves["analytic"]
    deviation = {
        m: float(np.max(np.abs(curves[m] / analytic - 1.0)))
        for m in methods
        if m != "analytic"
    }
    return {
        "reference": "analytic",
        "k_env": decades.tolist(),
        "critical_gain": at_decades,
        "max_relative_deviation": deviation,
    }


def _time_domain_entry(result) -> dict:
    """One k_env of ``time_domain_multibody`` (module docstring)."""
    return {
        "k_env": result.k_env,
        "critical_gain": result.critical_gain,
        "window": result.window,
        "duration": result.duration,
        "runs": [
            {
                **asdict(check),
                "divergent": bool(check.divergent),
                "t": run.t.tolist(),
                "F": run.F.tolist(),
            }
            for check, run in zip(result.checks, result.runs)
        ],
    }


def _compliant_loops(variant: str, robot: str):
    preset = _COMPLIANT[robot]
    normal = stability_variants.CompliantLoopParams(
        loop="displacement_learning", k_robot=preset["normal"], mass=preset["mass"]
    )
    if variant == "a":
        tangent = replace(normal, loop="phase_force", k_robot=preset["tangent"])
        return {"tangent_phase": tangent, "normal_learning": normal}
    tangent = replace(normal, loop="phase_displacement")
    return {"normal_learning": normal, "tangent_phase": tangent}


def _compliant_loop_report(params, size: int):
    k_env = np.logspace(2, 6, size)
    methods = ["analytic", *stability_variants.CLOSED_FORMS[params.loop]]
    curves = {
        m: stability_variants.critical_gain_curve(k_env, params, method=m)
        for m in methods
    }
    gains = _gain_grid([curves["analytic"]], size)
    radii = stability_variants.stability_map(k_env, gains, params)
    locus_gains = np.logspace(
        np.log10(curves["analytic"].min()) - 1,
        np.log10(curves["analytic"].max()) + 0.5,
        40,
    )
    loci = _loci(
        lambda k, g: stability_variants.eigenvalue_locus(replace(params, k_env=k), g),
        LOCUS_K_ENV,
        locus_gains,
    )
    name, unit = stability_variants.GAIN_NAMES[params.loop]
    parameters = asdict(params)
    parameters["gains"] = asdict(params.gains)
    return {
        "gain_name": name,
        "gain_unit": unit,
        "parameters": parameters,
        "k_env_grid": k_env.tolist(),
        "gain_grid": gains.tolist(),
        "spectral_radius": _nested(radii),
        "critical_gain": {m: _finite_or_none(c) for m, c in curves.items()},
        "eigenvalue_loci": loci,
    }


def compute_stability_report(variant: str, robot: str | None = None, quick=False):
    """The content of ``stability.json`` (module docstring) as a dict."""
    if variant not in VARIANT_ROBOTS:
        raise ValueError(
            f"variant must be one of {sorted(VARIANT_ROBOTS)}, got {variant!r}"
        )
    robot = VARIANT_ROBOTS[variant][0] if robot is None else robot
    if robot not in VARIANT_ROBOTS[variant]:
        raise ValueError(
            f"variant {variant} is modelled for robots {VARIANT_ROBOTS[variant]}, "
            f"got {robot!r}"
        )
    size = 12 if quick else 30
    start = time.perf_counter()
    if variant == "b":
        loops = _variant_b_loop(size, quick)
    else:
        loops = {
            name: _compliant_loop_report(params, size)
            for name, params in _compliant_loops(variant, robot).items()
        }
    return {
        "variant": variant,
        "robot": robot,
        "quick": bool(quick),
        "loops": loops,
        "seconds": time.perf_counter() - start,
    }


# ---------------------------------------------------------------- figures
def _label(loop):
    return f"{loop['gain_name']} [{loop['gain_unit']}]"


def _curve(values):
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def _plot_map(name, loop, out: Path):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    k_env = np.array(loop["k_env_grid"])
    gains = np.array(loop["gain_grid"])
    radii = np.array(loop["spectral_radius"], dtype=float)
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.6))
    # |1 - radius| on a log scale: the interesting values sit near 1.
    distance = np.abs(1.0 - radii) + 1e-12
    mesh = axes.pcolormesh(
        k_env, gains, distance.T, shading="nearest", norm=LogNorm(), cmap="viridis"
    )
    axes.contour(k_env, gains, radii.T, levels=[1.0], colors="white", linewidths=0.8)
    axes.plot(
        k_env, _curve(loop["critical_gain"]["analytic"]), "k--", label="critical gain"
    )
    axes.set(
        xscale="log",
        yscale="log",
        xlabel=r"$k_\mathrm{env}$ [N/m]",
        ylabel=_label(loop),
    )
    figure.colorbar(mesh, ax=axes, label=r"$|1 - \rho(A)|$")
    axes.legend(loc="lower left")
    axes.set_title(f"{name}: spectral radius (white: = 1)")
    return save_figure(figure, out / f"{name}_stability_map")


def _plot_curves(name, loop, out: Path):
    import matplotlib.pyplot as plt

    k_env = np.array(loop["k_env_grid"])
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.4))
    styles = ["-", "--", ":", "-.", (0, (5, 1)), (0, (1, 1)), (0, (3, 1, 1, 1)), "-"]
    for (method, values), style in zip(loop["critical_gain"].items(), styles):
        axes.plot(k_env, _curve(values), linestyle=style, label=method)
    axes.set(
        xscale="log",
        yscale="log",
        xlabel=r"$k_\mathrm{env}$ [N/m]",
        ylabel="critical " + _label(loop),
    )
    axes.legend(ncol=2)
    axes.set_title(f"{name}: critical gain")
    return save_figure(figure, out / f"{name}_critical_gain")


def _plot_loci(name, loop, out: Path):
    import matplotlib.pyplot as plt

    loci = loop["eigenvalue_loci"]
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, SINGLE_COLUMN_WIDTH))
    angle = np.linspace(0.0, 2.0 * np.pi, 400)
    axes.plot(np.cos(angle), np.sin(angle), color="0.5", linewidth=0.6)
    for k, real, imag in zip(loci["k_env"], loci["real"], loci["imag"]):
        real, imag = np.array(real), np.array(imag)
        axes.plot(
            real[:, :2].ravel(),
            imag[:, :2].ravel(),
            ".",
            markersize=2.5,
            label=f"{k:.0e} N/m",
        )
    # Zoom on the dominant pair's excursion (the others sit far inside).
    dominant = np.array(loci["real"])[:, :, :2] + 1j * np.array(loci["imag"])[:, :, :2]
    low, high = min(dominant.real.min(), 0.99), max(dominant.real.max(), 1.0)
    reach = max(np.abs(dominant.imag).max(), 0.01) * 1.1
    pad = 0.1 * (high - low)
    axes.set(
        xlabel="Re z",
        ylabel="Im z",
        xlim=(low - pad, min(high + pad, 1.3)),
        ylim=(-min(reach, 1.3), min(reach, 1.3)),
    )
    axes.legend(title=r"$k_\mathrm{env}$", loc="lower left")
    axes.set_title(f"{name}: dominant eigenvalues along the gain sweep")
    return save_figure(figure, out / f"{name}_eigenvalue_loci")


def _plot_time_domain(name, loop, out: Path):
    import matplotlib.pyplot as plt

    entries = loop["time_domain_multibody"]
    columns = len(entries[0]["runs"])
    figure, axes = plt.subplots(
        len(entries),
        columns,
        figsize=(DOUBLE_COLUMN_WIDTH, 1.5 * len(entries) + 0.4),
        sharex=True,
        squeeze=False,
    )
    for row, entry in zip(axes, entries):
        window = entry["window"]
        for ax, run in zip(row, entry["runs"]):
            t = np.array(run["t"])
            ax.plot(t, run["F"], linewidth=0.7)
            # The criterion's two windows: the second and the last.
            ax.axvspan(window, 2.0 * window, color="0.85")
            ax.axvspan(t[-1] - window, t[-1], color="0.85")
            verdict = "divergent" if run["divergent"] else "bounded"
            ax.set_title(
                f"{entry['k_env']:.0e} N/m, {run['factor']:g} $K_l^*$: {verdict} "
                f"(ratio {run['envelope_ratio']:.2f})",
                fontsize="small",
            )
            ax.set_ylabel("F [N]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    figure.suptitle(f"{name}: UR10 multibody loop in the time domain")
    return save_figure(figure, out / f"{name}_time_domain")


def _verdicts(runs) -> str:
    return ", ".join(
        f"{run['factor']:g}x: {run['envelope_ratio']:.2f} "
        f"({'divergent' if run['divergent'] else 'bounded'})"
        for run in runs
    )


def agreement_table(loop: dict) -> str:
    """The agreement table of a variant (b) loop of ``stability.json``, as
    Markdown: K_l* by each method at the decades, as ratios to the analytic
    model's, and the multibody time-domain verdicts (envelope ratio at each
    factor of K_l*) where they were run; the station arm's runs and the
    largest deviation over the whole grid below it."""
    agreement = loop["agreement"]
    gains = agreement["critical_gain"]
    others = [m for m in gains if m != "analytic"]
    runs = {
        entry["k_env"]: entry["runs"] for entry in loop.get("time_domain_multibody", [])
    }
    header = ["k_env [N/m]", "analytic K_l* [m/N]"]
    header += [f"{m} / analytic" for m in others]
    header.append("UR10 time domain: envelope ratio at factor (verdict)")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for i, k_env in enumerate(agreement["k_env"]):
        reference = gains["analytic"][i]
        cells = [f"{k_env:.0e}", f"{reference:.4g}"]
        cells += [f"{gains[m][i] / reference:.4f}" for m in others]
        cells.append(_verdicts(runs.get(k_env, [])) or "-")
        lines.append("| " + " | ".join(cells) + " |")
    for entry in loop.get("time_domain_station", []):
        lines.append("")
        lines.append(
            f"station arm (differential IK, torque limits, wrist F/T) at "
            f"{entry['k_env']:.0e} N/m: {_verdicts(entry['runs'])}"
        )
    size = len(loop["k_env_grid"])
    deviations = ", ".join(
        f"{m} {100.0 * v:.2f} %" for m, v in agreement["max_relative_deviation"].items()
    )
    lines.append("")
    lines.append(
        f"max |K_l* / analytic - 1| over the {size}-point grid: {deviations} "
        "(criterion: 10 %)"
    )
    return "\n".join(lines)


def write_stability_outputs(report: dict, out) -> list[Path]:
    """Write ``stability.json`` and the figures of ``report`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
    written = [atomic_write_bytes(out / "stability.json", text.encode())]
    with paper_style():
        for name, loop in report["loops"].items():
            written += _plot_map(name, loop, out)
            written += _plot_curves(name, loop, out)
            written += _plot_loci(name, loop, out)
            if "time_domain_multibody" in loop:
                written += _plot_time_domain(name, loop, out)
    return written


# -------------------------------------------------------------------- CLI
def add_stability_parser(subparsers):
    """Register ``stability`` on an argparse subparsers object."""
    parser = subparsers.add_parser(
        "stability",
        help="critical gains of the learning, phase and pass-to-pass loops",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--variant", choices=sorted(VARIANT_ROBOTS), default="b")
    parser.add_argument(
        "--robot",
        choices=sorted({r for robots in VARIANT_ROBOTS.values() for r in robots}),
        default=None,
        help="default: the paper's robot of the variant (a: panda, b: ur10, c: lwr4)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--quick", action="store_true", help="12 x 12 grids")
    parser.add_argument(
        "--loop",
        choices=("frozen", "learning", "phase", "passes", "schedule"),
        default="frozen",
        help="frozen (default): the loops of --variant with the learner "
        "frozen after a reset; learning: eq (25)'s loop with the learner that "
        "runs, predicted and found in the point diagram (variant b); phase: "
        "eq (18)'s admittance loop against an environment ahead "
        "(--robot ur10|panda); passes: pass-to-pass convergence of eqs "
        "(25)-(26) against kappa; schedule: the gain schedule recalibrated on "
        "the learning and phase bounds, through a tenfold stiffening of the "
        "ur10-assembly station",
    )
    parser.add_argument(
        "--scheduler-demo",
        action="store_true",
        help="variant b on the ur10 only: instead of the sweep, the gain "
        "scheduler through a tenfold stiffening (scheduler.json and a figure)",
    )
    parser.set_defaults(run=command_stability)
    return parser


def scheduler_summary(report: dict) -> str:
    """The three passes of ``scheduler.json`` as a Markdown table."""
    header = (
        "| gain | K_l soft / stiff [m/N] | after the jump | growth | "
        "soft: settling [s], residual | stiff: settling [s] |"
    )
    lines = [header, "|---|---|---|---|---|---|"]
    for policy, run in report["runs"].items():
        if run["stopped_at"] is not None:
            verdict = f"divergent (effort limit at {run['stopped_at']:.2f} s)"
        else:
            verdict = "divergent" if run["divergent"] else "stable"
        growth = run["growth_after_jump"]
        settle = run["soft_settling_time"]
        stiff = run["stiff_settling_time"]
        lines.append(
            f"| {policy} | {run['K_l_soft']:.3g} / {run['K_l_stiff']:.3g} | "
            f"{verdict} | {'-' if growth is None else f'{growth:.3g}'} | "
            f"{'> part' if settle is None else f'{settle:.2f}'}, "
            f"{run['soft_residual']:.3f} | "
            f"{'-' if stiff is None else f'{stiff:.2f}'} |"
        )
    return "\n".join(lines)


def command_scheduler_demo(args) -> int:
    """``--scheduler-demo``: write scheduler.json and its figure."""
    if args.variant != "b" or args.robot not in (None, "ur10"):
        print("kinrefine stability: --scheduler-demo is variant b on the ur10")
        return 2
    with staged_output(args.out, "stability --scheduler-demo") as staged:
        start = time.perf_counter()
        report = scheduler_demo.scheduler_report(scheduler_demo.run_scheduler_demo())
        report["seconds"] = time.perf_counter() - start
        out = staged.path
        text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
        written = [atomic_write_bytes(out / "scheduler.json", text.encode())]
        with paper_style():
            written += scheduler_demo.plot_scheduler_demo(
                report, out / "scheduler_stiffness_jump"
            )
    scenario = report["scenario"]
    print(
        f"k_env {scenario['k_before']:.3g} -> {scenario['k_after']:.3g} N/m "
        f"at t = {scenario['t_jump']:g} s"
    )
    print(scheduler_summary(report))
    print(f"{len(written)} files in {args.out} ({report['seconds']:.1f} s)")
    return 0


def command_stability(args) -> int:
    """Compute and write the report; 2 on a variant/robot mismatch."""
    if getattr(args, "scheduler_demo", False):
        return command_scheduler_demo(args)
    check_output_folder(args.out)
    loop = getattr(args, "loop", "frozen")
    if loop == "phase":
        return command_phase_stability(args)
    if loop == "passes":
        return command_passes_stability(args)
    if loop == "schedule":
        return command_schedule_stability(args)
    if loop == "learning":
        from kinrefine.analysis.learning_cli import command_learning_stability

        return command_learning_stability(args)
    try:
        report = compute_stability_report(args.variant, args.robot, args.quick)
    except ValueError as error:
        print(f"kinrefine stability: {error}")
        return 2
    with staged_output(args.out, "stability") as staged:
        written = write_stability_outputs(report, staged.path)
    for name, loop in report["loops"].items():
        curve = _curve(loop["critical_gain"]["analytic"])
        print(
            f"{name}: critical {loop['gain_name']} [{loop['gain_unit']}] "
            f"{np.nanmax(curve):.3g} .. {np.nanmin(curve):.3g} over "
            f"k_env {loop['k_env_grid'][0]:.0e} .. {loop['k_env_grid'][-1]:.0e} N/m"
        )
        if "agreement" in loop:
            print(agreement_table(loop))
    print(f"{len(written)} files in {args.out} ({report['seconds']:.1f} s)")
    return 0


def time_stability_map(n: int = 30) -> float:
    """Seconds for an n x n variant (b) map: the reduced model's spectral
    radii, the UR10 diagram's (AutoDiffXd Jacobians per k_env) and the
    multibody critical-gain curve, the diagram built once (included)."""
    start = time.perf_counter()
    loop = MultibodyLoop(AdmittanceLoopParams())
    params = loop.reduced_params()
    k_env = np.logspace(2, 6, n)
    K = np.logspace(-5, 0, n)
    stability.stability_map(k_env, K, params)
    for k in k_env:
        loop.spectral_radii(float(k), K)
        loop.critical_gain(float(k))
    return time.perf_counter() - start

"""``kinrefine stability --loop passes``: pass-to-pass convergence against kappa.

Usage::

    kinrefine stability --loop passes --out DIR [--quick]

Writes ``DIR/stability.json`` and the figure ``passes_spectral_radius``
(PDF and PNG): the spectral radius of the lifted pass map
(:mod:`kinrefine.analysis.pass_map`) against kappa for each regressor with
d, d' and d'', and over it the pass-to-pass error ratios of the point
diagram (variant a's tool, eq 25 as written), of the robot-free alternating
passes and of the map itself, on the same axes.  Findings:
docs/experiments/stability_passes.md.

``stability.json`` keys:

* ``loop`` ("passes"), ``quick``, ``seconds`` (wall time).
* ``methods``: what each method evaluates and which model it uses
  (``model``: "lifted pass map", "CDMP and learner, robot-free", "point
  diagram").
* ``model``: the :class:`~kinrefine.analysis.pass_map.PassModel` fields
  (SI units) but ``regressor`` and ``displacement``; ``num_kernels``.
* ``kappa_grid`` (K,): learning fractions kappa of
  :func:`~kinrefine.systems.rls_learner.displacement_gain`.
* ``spectral_radius``: {regressor: {displacement: (K,)}} of M.
* ``predicted_errors``: {regressor: {displacement: (K, J + 1)}} RMS path
  error [m] of passes 0..J that the lifted map predicts (J =
  ``predicted_passes``).
* ``divergence``: {regressor: {displacement: {"kappa_turn": the smallest
  kappa (interpolated on the grid) at which the predicted error of pass J
  exceeds that of pass J - 1, or null; "passes": J}}}.
* ``simulated`` (not with ``--quick``): per run of the point diagram,
  ``kappa``, ``regressor``, ``displacement``, ``position_rms_m`` (passes
  0..J), ``ratios`` (successive errors), ``predicted_m`` (the lifted map's
  errors for the same kappa), ``alternating_m`` (the errors of
  :func:`~kinrefine.analysis.pass_map.alternating_passes`: the CDMP and
  learner that run, robot-free, forward and back with the
  resynchronisation; time-aligned like ``predicted_m``), ``wall_time_s``.
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from kinrefine.analysis import pass_map
from kinrefine.diagrams.point_refinement import (
    run_point_refinement,
)
from kinrefine.diagrams.point_scenario import (
    PointScenario,
    target_path_for,
)
from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.models.files import atomic_write_bytes
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.output_folder import staged_output
from kinrefine.systems.rls_learner import REGRESSORS

KAPPAS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0)
QUICK_KAPPAS = (0.1, 0.3, 0.5, 1.0)
PREDICTED_PASSES = 5
SIMULATED_KAPPAS = (0.2, 1.0)
"""kappa of the point-diagram runs: eq (25) as written (regressor x(s))
with d'' on variant a's tool."""
SIMULATED_DISPLACEMENT = "d_double_prime"
"""d'' leaves out the push along t_p that sets nu, which the lifted map's
fixed phase profile cannot follow (docs/experiments/stability_passes.md)."""

METHODS = {
    "lifted": {
        "model": "lifted pass map",
        "what": "M, b of one pass of eqs (25)-(26) with a spring operator "
        "(pass_map.lifted_pass); spectral radius and iterated path errors",
    },
    "alternating": {
        "model": "CDMP and learner, robot-free",
        "what": "CartesianDmp.step and RlsCore.update with the same spring, "
        "passes forward and back with the resynchronisation "
        "(pass_map.alternating_passes)",
    },
    "point": {
        "model": "point diagram",
        "what": "the full nonlinear point diagram (variant a's tool, operator "
        "noise, alternating passes, resynchronisation), independent of the map",
    },
}

MODEL_DISPLACEMENT_NAMES = {"d": "d", "d_prime": "d'", "d_double_prime": "d''"}


def policy_and_target():
    """The bundled demonstration's policy (N = 30) and the point target."""
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=30)
    target, _ = target_path_for(dmp, PointScenario(variant="a"))
    return dmp, target


def kappa_turn(kappas, errors) -> float | None:
    """The smallest kappa at which errors[:, -1] > errors[:, -2], linearly
    interpolated in the last ratio between grid points; None if none."""
    ratios = np.asarray(errors)[:, -1] / np.asarray(errors)[:, -2]
    above = np.flatnonzero(ratios > 1.0)
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(kappas[0])
    r0, r1 = ratios[i - 1], ratios[i]
    return float(kappas[i - 1] + (1.0 - r0) / (r1 - r0) * (kappas[i] - kappas[i - 1]))


def lifted_report(dmp, target, kappas, passes=PREDICTED_PASSES) -> dict:
    """Spectral radius, predicted errors and turning kappa for every
    regressor and displacement."""
    radius, errors, divergence = {}, {}, {}
    for regressor in REGRESSORS:
        radius[regressor], errors[regressor], divergence[regressor] = {}, {}, {}
        for displacement in pass_map.PASS_DISPLACEMENTS:
            model = pass_map.PassModel(regressor=regressor, displacement=displacement)
            profile = pass_map.pass_profile(dmp, target, model)
            M, b = pass_map.lifted_pass(dmp, profile, model, kappas)
            predicted = [
                pass_map.path_errors(dmp, profile, M[j], b[j], passes)
                for j in range(len(kappas))
            ]
            radius[regressor][displacement] = pass_map.spectral_radius(M).tolist()
            errors[regressor][displacement] = predicted
            divergence[regressor][displacement] = {
                "kappa_turn": kappa_turn(kappas, predicted),
                "passes": passes,
            }
    return {
        "spectral_radius": radius,
        "predicted_errors": errors,
        "divergence": divergence,
    }


def point_run(kappa: float, passes: int, displacement=SIMULATED_DISPLACEMENT) -> dict:
    """The point diagram, variant a, eq (25) as written, ``passes`` passes
    forward and back at 0.15 of the path per second, no velocity pass."""
    start = time.perf_counter()
    legs = [[[1.0, 0.15]] if j % 2 == 0 else [[0.0, 0.15]] for j in range(passes)]
    scenario = PointScenario(
        variant="a",
        regressor="kernel",
        displacement=displacement,
        learning_fraction=float(kappa),
        passes=legs,
        velocity_profile=[],
    )
    # 15 s a pass: 6.7 s of path, the 3 s press at the end, the turn.
    result = run_point_refinement(scenario, max_time=15.0 * passes)
    rms = [entry["position_rms_m"] for entry in result.metrics["passes"]]
    return {
        "kappa": float(kappa),
        "regressor": "kernel",
        "displacement": displacement,
        "position_rms_m": rms,
        "ratios": [b / a for a, b in itertools.pairwise(rms)],
        "wall_time_s": time.perf_counter() - start,
    }


def compute_passes_report(quick: bool = False) -> dict:
    """The report of the module docstring."""
    start = time.perf_counter()
    dmp, target = policy_and_target()
    kappas = np.array(QUICK_KAPPAS if quick else KAPPAS)
    model = asdict(pass_map.PassModel())
    for name in ("regressor", "displacement"):
        model.pop(name)
    report = {
        "loop": "passes",
        "quick": bool(quick),
        "methods": METHODS,
        "model": {**model, "num_kernels": dmp.num_kernels},
        "kappa_grid": kappas.tolist(),
    }
    report.update(lifted_report(dmp, target, kappas))
    if not quick:
        simulated = []
        for kappa in SIMULATED_KAPPAS:
            run = point_run(kappa, PREDICTED_PASSES)
            model = pass_map.PassModel(displacement=SIMULATED_DISPLACEMENT)
            profile = pass_map.pass_profile(dmp, target, model)
            M, b = pass_map.lifted_pass(dmp, profile, model, [kappa])
            run["predicted_m"] = pass_map.path_errors(
                dmp, profile, M[0], b[0], PREDICTED_PASSES
            )
            # The same passes robot-free, alternating with the
            # resynchronisation: what of the gap the alternation explains.
            run["alternating_m"] = pass_map.alternating_passes(
                dmp, profile, model, kappa, PREDICTED_PASSES
            )
            simulated.append(run)
        report["simulated"] = simulated
    report["seconds"] = time.perf_counter() - start
    return report


def quick_omissions() -> list[str]:
    """What ``--quick`` leaves out, one line each."""
    return [
        f"{len(QUICK_KAPPAS)}-point kappa grid instead of {len(KAPPAS)}",
        f"the point-diagram and robot-free alternating runs (eq 25 as written "
        f"with d'', kappa "
        f"{', '.join(f'{k:g}' for k in SIMULATED_KAPPAS)}, {PREDICTED_PASSES} "
        "passes each)",
    ]


def plot_passes_report(report: dict, out: Path) -> list[Path]:
    """Spectral radius against kappa, the simulated ratios over it."""
    import matplotlib.pyplot as plt

    kappas = np.array(report["kappa_grid"])
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.8))
    colors = {"kernel": "C1", "filtered": "C0", "augmented": "C2"}
    styles = {"d": "-", "d_prime": "--", "d_double_prime": ":"}
    for regressor, curves in report["spectral_radius"].items():
        for displacement, values in curves.items():
            axes.plot(
                kappas,
                values,
                color=colors[regressor],
                linestyle=styles[displacement],
                # filtered and augmented nearly coincide: the wider one under.
                lw=2.4 if regressor == "filtered" else 1.0,
                alpha=0.5 if regressor == "filtered" else 1.0,
                label=f"{regressor}, {MODEL_DISPLACEMENT_NAMES[displacement]}",
            )
    labelled = set()
    for run in report.get("simulated", []):
        # The last pass the point run completed, the same pass for the others.
        last = len(run["ratios"])
        for marker, errors, label in (
            ("x", run["position_rms_m"], "point diagram"),
            ("^", run.get("alternating_m"), "robot-free, alternating"),
            ("+", run["predicted_m"], "lifted map"),
        ):
            if errors is None:
                continue
            axes.plot(
                run["kappa"],
                errors[last] / errors[last - 1],
                marker,
                color="k",
                ms=5,
                mfc="none",
                label=None if label in labelled else f"{label}: error ratio",
            )
            labelled.add(label)
    axes.axhline(1.0, color="k", lw=0.5)
    axes.set(
        yscale="log",
        xlabel=r"learning fraction $\kappa$",
        ylabel="spectral radius / error ratio per pass",
        title="pass-to-pass map of eqs (25)-(26)",
    )
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    # Plain numbers on the log axis (0.9, 2, 5), not 5 x 10^0.
    axes.set_yticks((0.9, 1.0, 1.5, 2.0, 3.0, 5.0))
    axes.yaxis.set_major_formatter(ScalarFormatter())
    axes.yaxis.set_minor_formatter(NullFormatter())
    axes.legend(fontsize=5, ncol=2, title="marks: the point run's last pass")
    axes.get_legend().get_title().set_fontsize(5)
    return save_figure(figure, out / "passes_spectral_radius")


def command_passes_stability(args) -> int:
    """``kinrefine stability --loop passes``; 2 if given a --robot."""
    if getattr(args, "robot", None) is not None:
        # The map carries its robots itself (module docstring of pass_map).
        print(
            "kinrefine stability: --loop passes takes no --robot (d and d'' "
            f"use variant a's Panda, d' variant b's stiff robot), got {args.robot!r}"
        )
        return 2
    if args.quick:
        for line in quick_omissions():
            print(f"--quick leaves out: {line}")
    report = compute_passes_report(args.quick)
    out = Path(args.out)
    text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
    # Written into a staged folder, renamed into place when complete.
    with staged_output(out, "stability --loop passes") as staged:
        written = [atomic_write_bytes(staged.path / "stability.json", text.encode())]
        with paper_style():
            written += plot_passes_report(report, staged.path)
    print(passes_table(report))
    print(f"{len(written)} files in {out} ({report['seconds']:.1f} s)")
    return 0


def passes_table(report: dict) -> str:
    """The spectral radius per kappa, a Markdown table."""
    kappas = report["kappa_grid"]
    header = "| regressor | displacement | " + " | ".join(f"{k:g}" for k in kappas)
    lines = [header + " | kappa_turn |", "|---|---|" + "---|" * (len(kappas) + 1)]
    for regressor, curves in report["spectral_radius"].items():
        for displacement, values in curves.items():
            turn = report["divergence"][regressor][displacement]["kappa_turn"]
            lines.append(
                f"| {regressor} | {MODEL_DISPLACEMENT_NAMES[displacement]} | "
                + " | ".join(f"{v:.4f}" for v in values)
                + f" | {'-' if turn is None else f'{turn:.3g}'} |"
            )
    for run in report.get("simulated", []):
        line = (
            f"kappa {run['kappa']:g}: point diagram RMS "
            + ", ".join(f"{1e3 * e:.2f}" for e in run["position_rms_m"])
            + " mm; lifted map "
            + ", ".join(f"{1e3 * e:.2f}" for e in run["predicted_m"])
            + " mm"
        )
        if "alternating_m" in run:
            line += "; robot-free alternating " + ", ".join(
                f"{1e3 * e:.2f}" for e in run["alternating_m"]
            )
            line += " mm"
        lines.append(line)
    return "\n".join(lines)


__all__ = [
    "KAPPAS",
    "METHODS",
    "PREDICTED_PASSES",
    "SIMULATED_KAPPAS",
    "command_passes_stability",
    "compute_passes_report",
    "kappa_turn",
    "lifted_report",
    "passes_table",
    "plot_passes_report",
    "point_run",
    "policy_and_target",
    "quick_omissions",
]

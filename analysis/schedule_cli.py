"""``kinrefine stability --loop schedule``: the recalibrated gain schedule.

Writes ``stability.json`` and the figure ``schedule_jump`` (PDF and PNG)
into ``--out``:

* ``learning_bound``: the pass map's K_l*(k_env) recomputed
  (:func:`~kinrefine.analysis.learning_loop.pass_map_bound`) beside the
  shipped :data:`~kinrefine.diagrams.ur10_gain_schedule.UR10_LEARNING_BOUND`,
  and ``free_space``: K_l in free guiding (the hand, 800 N/m, nu = 0.5) of
  the wrist button (ur10-assembly's ``free_space_learning_fraction``), of
  the frozen-bound scheduler (margin 0.1) and of the recalibrated one
  (margin 0.5 of the pass map, capped where passes stop converging:
  kappa 0.5 against the estimate), with their ratios;
* ``jumps``: :func:`~kinrefine.analysis.station_schedule.run_station_jump`
  for each policy through each tenfold stiffening (1e4 -> 1e5 and 1e5 ->
  1e6 N/m per geometry), the verdicts before and after (reversal rate,
  force peak to peak, oscillating), k1 against k1*;
* ``methods``: which numbers share a model.

``--quick`` runs the 1e5 jump alone, without the hysteresis policy, and
prints what it leaves out.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.learning_loop import pass_map_bound
from kinrefine.analysis.station_schedule import (
    POLICIES,
    StationJump,
    run_station_jump,
)
from kinrefine.diagrams import ur10_scenario
from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.diagrams.ur10_gain_schedule import UR10_LEARNING_BOUND
from kinrefine.models.files import atomic_write_bytes
from kinrefine.systems.gain_scheduler import GainSchedulerParams, scheduled_gain
from kinrefine.systems.output_folder import staged_output
from kinrefine.systems.rls_learner import RlsParams

JUMP_STIFFNESSES = (1e4, 1e5)
"""The per-geometry stiffness before each tenfold jump [N/m]."""

FREE_SPACE_K_ENV = 800.0
"""The operator's hand [N/m]: the free-guiding loop's environment."""

FREE_SPACE_NU = 0.5
"""nu of a free-guiding leg (0.1 progress/s on the 5 s policy)."""


def quick_omissions() -> list[str]:
    """What ``--quick`` does not run."""
    return [
        "the 1e4 -> 1e5 N/m jump (the 1e5 -> 1e6 jump alone)",
        "the 'fixed' policy (today's gains with the 0.5 reversal hysteresis)",
    ]


def free_space_gains() -> dict:
    """K_l [m/N] in free guiding of the three schedules (module docstring)."""
    scenario = ur10_scenario.Ur10AssemblyScenario()
    dmp = ur10_scenario.fit_policy(scenario)
    button = ur10_scenario.learning_gain(
        dmp, scenario, scenario.free_space_learning_fraction
    )[0] * min(FREE_SPACE_NU, 1.0)
    frozen = scheduled_gain(FREE_SPACE_K_ENV, FREE_SPACE_NU, GainSchedulerParams())
    within_pass = scheduled_gain(
        FREE_SPACE_K_ENV,
        FREE_SPACE_NU,
        GainSchedulerParams(margin=0.5, learning_bound=UR10_LEARNING_BOUND),
    )
    recalibrated = scheduled_gain(
        FREE_SPACE_K_ENV,
        FREE_SPACE_NU,
        GainSchedulerParams(
            margin=0.5,
            learning_bound=UR10_LEARNING_BOUND,
            pass_fraction=scenario.free_space_learning_fraction,
        ),
    )
    return {
        "k_env": FREE_SPACE_K_ENV,
        "nu": FREE_SPACE_NU,
        "button": float(button),
        "frozen_scheduler": float(frozen),
        "within_pass_bound_half": float(within_pass),
        "recalibrated_scheduler": float(recalibrated),
        "recalibrated_over_button": float(recalibrated / button),
        "recalibrated_over_frozen": float(recalibrated / frozen),
    }


def compute_schedule_report(quick: bool = False) -> dict:
    """The content of ``stability.json`` (module docstring)."""
    start = time.perf_counter()
    dmp = ur10_scenario.fit_policy(ur10_scenario.Ur10AssemblyScenario())
    computed = pass_map_bound(
        AdmittanceLoopParams(), dmp, RlsParams(), nu_ref=UR10_LEARNING_BOUND.nu_ref
    )
    stiffnesses = JUMP_STIFFNESSES[1:] if quick else JUMP_STIFFNESSES
    policies = [p for p in POLICIES if not (quick and p == "fixed")]
    jumps = []
    for k in stiffnesses:
        runs = {}
        for policy in policies:
            result = run_station_jump(policy, StationJump(contact_stiffness=k))
            runs[policy] = result
        jumps.append({"contact_stiffness": k, "runs": runs})
    return {
        "learning_bound": {
            "k_env": list(computed.k_env),
            "computed": list(computed.K_l),
            "shipped": list(UR10_LEARNING_BOUND.K_l),
            "nu_ref": computed.nu_ref,
            "source": computed.source,
        },
        "free_space": free_space_gains(),
        "jumps": jumps,
        "methods": {
            "learning_bound": "pass map (analysis.learning_loop), its own model",
            "k1_star": "systems.phase_bound.delayed_crossing_gain on the rim's "
            "loop (diagrams.ur10_gain_schedule.rim_phase_model)",
            "jumps": "the full ur10-assembly station (MultibodyPlant, stiff "
            "arm, wrist sensor): independent of both models",
        },
        "quick": bool(quick),
        "seconds": time.perf_counter() - start,
    }


def plot_schedule_report(report: dict, out: Path) -> list[Path]:
    """|F| and k1 against time since the jump, per jump and policy."""
    import matplotlib.pyplot as plt

    jumps = report["jumps"]
    figure, axes = plt.subplots(
        2, len(jumps), figsize=(DOUBLE_COLUMN_WIDTH, 4.0), sharex=True, squeeze=False
    )
    for column, jump in enumerate(jumps):
        for policy, run in jump["runs"].items():
            logs = run["logs"]
            t = np.asarray(logs["t"]) - run["t_jump_s"]
            verdict = "chatters" if run["after"]["oscillating"] else "holds"
            axes[0, column].plot(
                t, logs["force"], linewidth=0.6, label=f"{policy} ({verdict})"
            )
            schedule = logs["schedule"]
            axes[1, column].plot(
                np.asarray(schedule["t"]) - run["t_jump_s"],
                schedule["k1"],
                linewidth=0.9,
                label=policy,
            )
        k1_star = next(iter(jump["runs"].values()))["k1_star"]
        for value, style in ((k1_star["before"], ":"), (k1_star["after"], "--")):
            axes[1, column].axhline(value, color="k", linestyle=style, linewidth=0.6)
        k = jump["contact_stiffness"]
        axes[0, column].set_title(f"{k:.0e} -> {10 * k:.0e} N/m at t = 0")
        axes[0, column].set(ylabel="|F contact| [N]")
        axes[1, column].set(
            ylabel="k1 [1/N] (k1* dotted, dashed)", xlabel="t - t_jump [s]"
        )
        axes[0, column].set_xlim(-1.5, None)
        for ax in axes[:, column]:
            ax.axvline(0.0, color="0.5", linewidth=0.6)
            ax.legend(fontsize="x-small", loc="best")
    return save_figure(figure, out / "schedule_jump")


def command_schedule_stability(args) -> int:
    """``kinrefine stability --loop schedule``."""
    if args.quick:
        for line in quick_omissions():
            print(f"--quick leaves out: {line}")
    report = compute_schedule_report(args.quick)
    out = Path(args.out)
    text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
    with staged_output(out, "stability --loop schedule") as staged:
        written = [atomic_write_bytes(staged.path / "stability.json", text.encode())]
        with paper_style():
            written += plot_schedule_report(report, staged.path)
    free = report["free_space"]
    print(
        f"free guiding K_l [m/N]: button {free['button']:.3g}, frozen scheduler "
        f"{free['frozen_scheduler']:.3g}, recalibrated "
        f"{free['recalibrated_scheduler']:.3g} "
        f"({free['recalibrated_over_button']:.2g}x the button's)"
    )
    for jump in report["jumps"]:
        k = jump["contact_stiffness"]
        for policy, run in jump["runs"].items():
            parts = []
            for name in ("before", "after"):
                part = run[name]
                parts.append(
                    f"{name} {part['reversal_rate']:.0f}/s "
                    f"{part['force_peak_to_peak']:.3g} N (k1 {part['k1']:.3g})"
                )
            print(f"{k:.0e} -> {10 * k:.0e} N/m, {policy}: " + "; ".join(parts))
    print(f"{len(written)} files in {out} ({report['seconds']:.1f} s)")
    return 0


__all__ = [
    "FREE_SPACE_K_ENV",
    "FREE_SPACE_NU",
    "JUMP_STIFFNESSES",
    "command_schedule_stability",
    "compute_schedule_report",
    "free_space_gains",
    "plot_schedule_report",
    "quick_omissions",
]

"""``kinrefine stability --loop learning``: K_l at which the learner that runs
diverges, predicted and found, on the point diagram of variant (b).

Usage::

    kinrefine stability --loop learning --out DIR [--quick]

Writes ``DIR/stability.json`` and the figure ``learning_boundary`` (PDF and
PNG): the boundary K_l against k_env, predicted (the pass map, the
frozen-time bound at the P the pass reaches, the old frozen bound) and
found by bisection of the full stack, on the same axes; the pass map
twice, with the plan's nu and with the phase loop of eq (18).  The model is
:mod:`kinrefine.analysis.learning_loop`, the runs
:mod:`kinrefine.analysis.learning_empirical`; the table
docs/experiments/stability_learning.md.

``stability.json`` keys:

* ``loop`` ("learning"), ``diagram`` ("point, variant b"), ``quick``,
  ``seconds`` (wall time).
* ``methods``: for each method, what it evaluates and which model it uses.
* ``criterion``: the divergence criterion, shared by the pass map and the
  runs (``force_limit_factor``, ``force_limit_floor_N``, ``run_seconds``),
  the runs' stall threshold ``pass_reach`` (progress) and their runaway
  distance ``runaway_factor`` (x the 20 mm offset, from the path).
* ``k_env_grid`` [N/m] (K,); ``parameters``: the reduced loop at each
  (:class:`~kinrefine.analysis.admittance_loop.AdmittanceLoopParams`, SI).
* ``predicted``: {method: (K,)} K_l [m/N]: ``pass_map`` (bisection on the
  pass map with the plan's nu), ``phase_loop`` (the pass map with nu from
  eq 18 on the modelled hand's force, failing by the runs' rule: diverged
  or stalled; 0 where it stalls at every gain; the normal axis, no
  noise), ``phase_loop_full`` (the same on both normal axes with the
  hand's tremor), ``frozen_time`` (the frozen-time bound at
  the rho the pass reaches), ``old_frozen`` (rho 0.386, the frozen
  learner).
* ``scenario_gain``: (K,) the scenario's own K_l, kappa 0.5 of wrench_gain
  with k_env as its reference [m/N].
* ``rho``: the pass's loop gain: ``t`` [s], ``rho`` (every 10th tick),
  ``mean``, ``binding`` (rho where the frozen-time bound binds).
* ``empirical``: per k_env of the bisection, ``k_env``, ``stable`` and
  ``divergent`` (the bracket) [m/N], ``boundary`` (their geometric mean),
  ``runs`` [[K_l, failed, peak_force_N, max_distance_m], ...] (failed:
  diverged, the pass stalled short of progress 0.5, or the tool ran away
  more than 5 x the 20 mm offset from the path); with ``ratio``: {method:
  prediction / boundary} (goal: in 0.67-1.0).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from kinrefine.analysis import learning_empirical as empirical
from kinrefine.analysis import learning_loop, phase_pass_map
from kinrefine.analysis.stability import critical_gain
from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.models.files import atomic_write_bytes
from kinrefine.systems.output_folder import staged_output
from kinrefine.systems.rls_learner import wrench_gain

EMPIRICAL_K_ENV = (1e2, 1e4, 1e6)
"""Stiffnesses of the full stack's bisection [N/m]."""

QUICK_K_ENV = (1e4,)
"""``--quick``: the one stiffness of its runs [N/m]."""

QUICK_FACTORS = (0.7, 1.4)
"""``--quick``: the runs at these factors of the pass-map prediction."""

METHODS = {
    "pass_map": {
        "model": "pass map",
        "what": "the normal loop over the pass, time-varying linear: the "
        "actual P of eq (26) (RlsCore along the pass's phase and nu), the "
        "forcing x(s)^T W across kernels, CDMP and arm exact ZOH (the "
        "impedance's feed-forward of p' and p''); bisection on the "
        "divergence criterion",
    },
    "phase_loop": {
        "model": "pass map with the phase loop",
        "what": "the pass map with nu from eq (18) on the modelled hand's "
        "force (the push along its chord, the normal pull's part along t_p, "
        "t_p tilted by the learned normal velocity), the phase advancing by "
        "it, the learner fed eq (22)'s d' along the normal; fails by the "
        "runs' rule (force criterion, progress below pass_reach, or the "
        "tool past the runaway distance across the path); "
        "bisection from the pass map's boundary",
    },
    "phase_loop_full": {
        "model": "pass map with the phase loop",
        "what": "phase_loop on both normal axes (n and the binormal, the "
        "same gain vector) with the hand's tremor (the operator's seeded "
        "force noise, the runs' realization) as a force on the tool",
    },
    "frozen_time": {
        "model": "sampled linear",
        "what": "frozen bound K_l*(1; nu) / rho at every tick at speed, rho "
        "from the actual P; the smallest over the pass",
    },
    "old_frozen": {
        "model": "sampled linear",
        "what": "the frozen learner of analysis.stability: rho 0.386 (a reset "
        "at s = 1), phase frozen",
    },
    "empirical": {
        "model": "station",
        "what": "the point diagram (MultibodyPlant free tool, impedance, "
        "noisy hand, fused RefinementStack), one pass; bisection on the "
        "divergence criterion: independent of the reduced models",
    },
}


PREDICTIONS = (
    "pass_map",
    "phase_loop",
    "phase_loop_full",
    "frozen_time",
    "old_frozen",
)
"""The predictions of ``stability.json``'s ``predicted`` (METHODS)."""


def _finite_or_none(value):
    return float(value) if math.isfinite(value) else None


_PREDICTIONS = {}


def predictions(k_env: float) -> dict:
    """{method: K_l [m/N]} of the three predictions at ``k_env`` [N/m]
    (memoised: the grid and the bisections share stiffnesses), with the
    model's ``params``, ``trajectory`` and ``binding`` rho."""
    key = float(f"{k_env:.9g}")
    if key not in _PREDICTIONS:
        params, trajectory, offset = empirical.point_model(key)
        frozen_time = learning_loop.predicted_boundary(params, trajectory)
        pass_map = learning_loop.pass_boundary(
            params, trajectory, offset, feedforward=empirical.FEEDFORWARD
        )
        # The phase loop's bisections start where the runs' does: at the
        # plan-nu pass map's boundary.
        phase_loop = {
            name: phase_pass_map.phase_loop_boundary(
                params,
                empirical.point_phase_loop(key, tremor=tremor, two_axes=tremor),
                pass_map,
                feedforward=empirical.FEEDFORWARD,
            )
            for name, tremor in (("phase_loop", False), ("phase_loop_full", True))
        }
        _PREDICTIONS[key] = {
            "pass_map": pass_map,
            **phase_loop,
            "frozen_time": frozen_time["K_l"],
            "old_frozen": critical_gain(params),
            "params": params,
            "trajectory": trajectory,
            "binding": frozen_time["rho"],
        }
    return _PREDICTIONS[key]


def compute_learning_report(quick: bool = False, workers: int = 2) -> dict:
    """The report of the module docstring; ``quick``: a 3-point grid and
    two runs at one stiffness instead of the bisections."""
    start = time.perf_counter()
    k_env = np.logspace(2, 6, 3 if quick else 5)
    report = {"loop": "learning", "diagram": "point, variant b", "quick": quick}
    report["methods"] = METHODS
    report["criterion"] = {
        "what": "max |F| of the environment (the hand) over the pass above "
        "force_limit_factor x k_eff x offset_middle_m, and at least "
        "force_limit_floor_N; a run also diverges when the stack's guard "
        "refuses an update (weights or P not finite); a run that does not "
        "diverge fails when its pass stalls short of pass_reach (progress) "
        "or its tool gets farther from the intended path (nearest point) "
        "than runaway_factor x offset_middle_m",
        "pass_reach": empirical.PASS_REACH,
        "runaway_factor": learning_loop.RUNAWAY_FACTOR,
        "force_limit_factor": learning_loop.FORCE_LIMIT_FACTOR,
        "force_limit_floor_N": learning_loop.FORCE_LIMIT_FLOOR,
        "run_seconds": empirical.RUN_SECONDS,
        "leg": list(empirical.CONTACT_LEG),
    }
    report["k_env_grid"] = k_env.tolist()
    names = PREDICTIONS
    at = [predictions(float(k)) for k in k_env]
    report["parameters"] = [asdict(entry["params"]) for entry in at]
    report["predicted"] = {
        name: [_finite_or_none(entry[name]) for entry in at] for name in names
    }
    # kappa 0.5 of wrench_gain with k_env as the reference, the scenario's.
    gains = at[0]["params"].gains
    report["scenario_gain"] = [
        float(wrench_gain(gains, 0.5, float(k), 1.0)[0]) for k in k_env
    ]
    trajectory = at[0]["trajectory"]
    report["rho"] = {
        "t": trajectory.t[::10].tolist(),
        "rho": trajectory.rho[::10].tolist(),
        "mean": trajectory.mean_rho(0.5),
        "binding": at[0]["binding"],
    }
    report["empirical"] = _empirical_entries(quick, workers)
    for entry in report["empirical"]:
        predicted = predictions(entry["k_env"])
        entry["predicted"] = {name: _finite_or_none(predicted[name]) for name in names}
        if "boundary" in entry:
            entry["ratio"] = {
                name: _finite_or_none(predicted[name] / entry["boundary"])
                for name in names
            }
    report["seconds"] = time.perf_counter() - start
    return report


def _empirical_entries(quick: bool, workers: int) -> list:
    if quick:
        entries = []
        for k in QUICK_K_ENV:
            guess = predictions(k)["pass_map"]
            runs = [
                empirical.run_contact_segment(k, factor * guess)
                for factor in QUICK_FACTORS
            ]
            entries.append(
                {
                    "k_env": k,
                    "runs": [
                        [r.K_l, r.failed, r.peak_force, r.max_distance_m] for r in runs
                    ],
                }
            )
        return entries
    guesses = {k: predictions(k)["pass_map"] for k in EMPIRICAL_K_ENV}
    return empirical.empirical_boundaries(guesses, workers=workers)


def quick_omissions() -> list[str]:
    """What ``--quick`` leaves out, one line each."""
    return [
        "5-point k_env grid of the predictions (3 points instead)",
        "the full stack's bisection at "
        + ", ".join(f"{k:.0e}" for k in EMPIRICAL_K_ENV)
        + " N/m (only two runs, at 0.7 and 1.4 x the prediction, at 1e4 N/m)",
    ]


def plot_learning_report(report: dict, out: Path) -> list[Path]:
    """K_l against k_env: the predictions and the empirical brackets."""
    import matplotlib.pyplot as plt

    k_env = np.array(report["k_env_grid"])
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.8))
    styles = {
        "pass_map": ("C0", "-", "pass map (plan nu)"),
        "phase_loop": ("C2", "-", "pass map, phase loop (eq 18)"),
        "phase_loop_full": ("C4", "-.", "phase loop, 2 axes, tremor"),
        "frozen_time": ("C1", "--", "frozen-time at the pass's rho"),
        "old_frozen": ("k", ":", "old frozen bound (rho 0.386)"),
    }
    for name, (color, style, label) in styles.items():
        # None (inf) and 0 (the phase loop stalls at every gain) have no
        # place on the log axis.
        values = np.array([np.nan if not v else v for v in report["predicted"][name]])
        axes.plot(k_env, values, color=color, linestyle=style, label=label)
    axes.plot(k_env, report["scenario_gain"], color="0.6", lw=0.7, label="scenario K_l")
    labelled = set()
    for entry in report["empirical"]:
        if "boundary" in entry:
            lo, hi = entry["stable"], entry["divergent"]
            mid = entry["boundary"]
            axes.errorbar(
                entry["k_env"],
                mid,
                yerr=[[mid - lo], [hi - mid]],
                fmt="s",
                color="C3",
                ms=3,
                capsize=2,
                label=None if "b" in labelled else "full stack, bracket",
            )
            labelled.add("b")
        else:
            for K, bad, *_ in entry["runs"]:
                axes.plot(
                    entry["k_env"],
                    K,
                    "x" if bad else "o",
                    color="C3",
                    mfc="none",
                    ms=4,
                    label=None if "r" in labelled else "full stack runs",
                )
                labelled.add("r")
    axes.set(
        xscale="log",
        yscale="log",
        xlabel=r"$k_\mathrm{env}$ [N/m]",
        ylabel=r"$K_l$ at the boundary [m/(N s$^2$)]",
        title="eq (25) learning loop, point variant b (o bounded, x fails)",
    )
    axes.legend(fontsize=5)
    return save_figure(figure, out / "learning_boundary")


def command_learning_stability(args) -> int:
    """``kinrefine stability --loop learning``; 2 on options it does not take."""
    if args.variant != "b" or args.robot not in (None, "ur10"):
        print("kinrefine stability: --loop learning is variant b (the point diagram)")
        return 2
    if args.quick:
        for line in quick_omissions():
            print(f"--quick leaves out: {line}")
    report = compute_learning_report(args.quick)
    out = Path(args.out)
    text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
    # Written into a staged folder, renamed into place when complete.
    with staged_output(out, "stability --loop learning") as staged:
        written = [atomic_write_bytes(staged.path / "stability.json", text.encode())]
        with paper_style():
            written += plot_learning_report(report, staged.path)
    print(f"learning loop (point, variant b), mean rho {report['rho']['mean']:.4f}")
    for entry in report["empirical"]:
        if "boundary" in entry:
            ratios = ", ".join(
                f"{name} {value:.2g}" if value is not None else f"{name} inf"
                for name, value in entry["ratio"].items()
            )
            print(
                f"k_env {entry['k_env']:.0e} N/m: boundary {entry['boundary']:.3g} "
                f"[{entry['stable']:.3g}, {entry['divergent']:.3g}]; "
                f"prediction / boundary: {ratios}"
            )
        else:
            runs = ", ".join(
                f"{K:.3g}: {'fails' if bad else 'bounded'}"
                for K, bad, *_ in entry["runs"]
            )
            print(f"k_env {entry['k_env']:.0e} N/m: {runs}")
    print(f"{len(written)} files in {out} ({report['seconds']:.1f} s)")
    return 0


__all__ = [
    "EMPIRICAL_K_ENV",
    "METHODS",
    "command_learning_stability",
    "compute_learning_report",
    "plot_learning_report",
    "quick_omissions",
]

"""``kinrefine stability --loop phase``: k1* of eq (18) against k_env.

Usage::

    kinrefine stability --loop phase [--robot ur10|panda] --out DIR [--quick]

Writes ``DIR/stability.json`` and the figure ``phase_critical_gain`` (PDF
and PNG): k1* against k_env, the predicted curves per update rate and the
closed forms, with the empirical brackets of the reduced nonlinear loop
and, on the ur10, the full station's runs on the same axes.  The model is
:mod:`kinrefine.analysis.phase_loop`; the station check
:mod:`kinrefine.analysis.phase_station`; the derivation and the tables
docs/stability_phase.md.

``stability.json`` keys:

* ``loop`` ("phase"), ``robot``, ``quick``, ``seconds`` (wall time).
* ``methods``: for each method, what it evaluates and which model it
  shares (``model``: "sampled linear", "PhaseLoop system", "station").
* ``parameters``: the robot's :class:`~kinrefine.analysis.phase_loop.PhaseLoopParams`
  at 1 kHz (SI units).
* ``k_env_grid`` [N/m] (K,).
* ``critical_gain``: {method: (K,)} k1* [1/N]: ``analytic`` (bisection on
  the sampled model's spectral radius), ``delayed``, ``routh``, ``rigid``.
* ``per_rate``: {"125", "500", "1000": (K,)} k1* [1/N] of the sampled
  model at each update rate [Hz], the loop delay in ticks of that rate.
* ``admittance_damping``: {rate: (K,)} 1 / (k1* v) [N s/m]: the damping of
  the admittance F -> reference speed at the bound, the rate-free unit
  where the loop's phase (not the sampling) sets it (soft environments).
* ``against_nu``: {"nu" (J,), "k_env" (3,), "critical_gain" (3 x J)}: the
  frozen-time bound with the CDMP's velocity mode at operating nu.
* ``linearize``: {"k_env", "k1", "eigenvalues_analytic", "eigenvalues_drake"
  (real, imag pairs), "max_difference"}: Drake's Linearize of
  :class:`~kinrefine.analysis.phase_loop.PhaseLoop` against the model.
* ``reduced_empirical``: per k_env, the nonlinear PhaseLoop (unilateral
  contact, 1 N deadband, no hysteresis) from an approach and impact:
  ``bracket`` [1/N] of the boundary, ``predicted``, ``runs`` at 0.7 and
  1.4 k1* with their :func:`~kinrefine.analysis.phase_loop.oscillation_metrics`.
* ur10 only: ``multibody``: per decade of k_env, k1* of the linearised
  UR10 multibody loop (:mod:`kinrefine.analysis.phase_multibody`: AutoDiff
  Jacobian of the diagram's update, where Linearize cannot apply), the
  reduced model's with that arm's numbers, and their ``ratio``.
* ur10 only: ``k2``: {"k_env_rotational" [N m/rad], "critical_gain" [1/(N m)],
  "parameters"}: the torque term about t_r.
* ur10 only, not with ``--quick``: ``station``: per contact stiffness
  (:data:`~kinrefine.analysis.phase_station.STATION_CONTACT_STIFFNESSES`)
  and ``compliant_wrist`` (False: the part rigid on the peg), ``k_env``,
  ``predicted`` k1*, its ``parameters`` and the ``runs`` of
  :func:`~kinrefine.analysis.phase_station.run_station_check` at the
  factors of :data:`~kinrefine.analysis.phase_station.STATION_FACTORS`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from kinrefine.analysis import phase_loop, phase_station
from kinrefine.analysis.phase_multibody import PhaseMultibodyLoop, compare_with_reduced
from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure
from kinrefine.models.files import atomic_write_bytes
from kinrefine.systems.output_folder import staged_output
from kinrefine.systems.phase_controller import PhaseControllerParams

PHASE_ROBOTS = ("ur10", "panda")
"""The robots of ``--loop phase``: variant (b)'s UR10, variant (a)'s Panda."""

EMPIRICAL_K_ENV = (1e4, 1e5, 1e6)
"""Stiffnesses of the reduced loop's empirical bisection [N/m]."""

METHODS = {
    "analytic": {
        "model": "sampled linear",
        "what": "bisection on the spectral radius of A_0 + k1 E (exact ZOH)",
    },
    "delayed": {
        "model": "continuous linear",
        "what": "phase crossing with delay L T and the sensor low-pass",
    },
    "routh": {"model": "continuous linear", "what": "Routh, no delay"},
    "rigid": {"model": "sampled linear", "what": "k_env -> inf: a_(L+1) / (T v k_r)"},
    "multibody": {
        "model": "UR10 multibody diagram",
        "what": "AutoDiff Jacobian of the update of a UR10 plant, inverse "
        "dynamics, the IK linearised, a linear spring ahead and eq (18): "
        "independent of the reduced arm (6 joints, Drake's discrete plant)",
    },
    "linearize": {
        "model": "PhaseLoop system",
        "what": "Drake's Linearize of the one-group TemplateSystem (RK4 of "
        "the unilateral contact, eq 18 of systems.phase_controller): an "
        "independent implementation of the same physics and parameters",
    },
    "reduced_empirical": {
        "model": "PhaseLoop system",
        "what": "the same system simulated nonlinear (unilateral contact, "
        "deadband) from an approach and impact; bisection on oscillation",
    },
    "station": {
        "model": "station",
        "what": "the full ur10-assembly station (MultibodyPlant contact, "
        "differential IK, inverse dynamics, wrist sensor, RefinementStack): "
        "independent of the reduced model but for the prediction's numbers",
    },
}


def _finite_or_none(values):
    return [float(v) if math.isfinite(v) else None for v in np.ravel(values)]


def _complex_pairs(values):
    return [[float(v.real), float(v.imag)] for v in values]


def _reduced_empirical(params, k_env, *, steps):
    point = replace(params, k_env=float(k_env))
    predicted = phase_loop.critical_gain(point)
    phase_params = PhaseControllerParams(reversal_threshold=0.0)
    runs = []
    for factor in (0.7, 1.4):
        run = phase_loop.simulate_phase_loop(
            point, replace(phase_params, k1=factor * predicted)
        )
        metrics = phase_loop.oscillation_metrics(run.t, run.F_contact, run.nu)
        runs.append({"factor": factor, "k1": factor * predicted, **metrics})
    entry = {"k_env": float(k_env), "predicted": predicted, "runs": runs}
    if steps > 0:
        entry["bracket"] = list(
            phase_loop.empirical_critical_gain(
                point,
                phase_params,
                lo=0.7 * predicted,
                hi=1.4 * predicted,
                steps=steps,
            )
        )
    return entry


def compute_phase_report(robot: str = "ur10", quick: bool = False) -> dict:
    """The report of the module docstring; ``quick``: coarser grids, no
    bisection on the reduced loop, no station runs."""
    if robot not in PHASE_ROBOTS:
        raise ValueError(f"--loop phase takes --robot ur10 or panda, got {robot!r}")
    start = time.perf_counter()
    params = phase_loop.ROBOTS[robot]()
    k_env = np.logspace(2, 7, 11 if quick else 26)
    report = {"loop": "phase", "robot": robot, "quick": bool(quick)}
    report["methods"] = METHODS
    report["parameters"] = asdict(params)
    report["k_env_grid"] = k_env.tolist()
    report["critical_gain"] = {
        method: _finite_or_none(phase_loop.critical_gain_curve(k_env, params, method))
        for method in ("analytic", *phase_loop.CLOSED_FORMS)
    }
    report["per_rate"] = {}
    report["admittance_damping"] = {}
    for rate in phase_loop.UPDATE_RATES_HZ:
        at_rate = replace(params, update_period=1.0 / rate)
        curve = phase_loop.critical_gain_curve(k_env, at_rate)
        report["per_rate"][f"{rate:g}"] = curve.tolist()
        report["admittance_damping"][f"{rate:g}"] = (
            1.0 / (curve * params.path_speed)
        ).tolist()
    nu_values = np.array([0.0, 0.01, 0.1, 0.5, 1.0, 2.0])
    nu_k_env = (1e4, 1e5, 1e6)
    report["against_nu"] = {
        "nu": nu_values.tolist(),
        "k_env": list(nu_k_env),
        "critical_gain": [
            phase_loop.critical_gain_against_nu(
                replace(params, k_env=k), nu_values
            ).tolist()
            for k in nu_k_env
        ],
    }
    check = replace(params, k_env=1e5)
    k1 = 1.4 * phase_loop.critical_gain(check)
    analytic = phase_loop.eigenvalues(check, k1)
    drake = phase_loop.linearized_eigenvalues(check, k1)
    report["linearize"] = {
        "k_env": 1e5,
        "k1": k1,
        "eigenvalues_analytic": _complex_pairs(analytic),
        "eigenvalues_drake": _complex_pairs(drake),
        "max_difference": float(np.max(np.abs(analytic - drake))),
    }
    report["reduced_empirical"] = [
        _reduced_empirical(params, k, steps=0 if quick else 4)
        for k in (EMPIRICAL_K_ENV[1:2] if quick else EMPIRICAL_K_ENV)
    ]
    if robot == "ur10":
        report["multibody"] = compare_with_reduced(
            PhaseMultibodyLoop(path_speed=params.path_speed), np.logspace(2, 7, 6)
        )
        rotational = phase_station.rotational_loop_params(1.0)
        k_rot = np.logspace(-1, 4, 11)
        report["k2"] = {
            "k_env_rotational": k_rot.tolist(),
            "critical_gain": phase_loop.critical_gain_curve(k_rot, rotational).tolist(),
            "parameters": asdict(rotational),
        }
        if not quick:
            report["station"] = station_entries()
    report["seconds"] = time.perf_counter() - start
    return report


def station_entries(stiffnesses=phase_station.STATION_CONTACT_STIFFNESSES) -> list:
    """The station check at each contact stiffness, with the part rigid and
    on the compliant wrist (slow: about a minute a run)."""
    entries = []
    for stiffness in stiffnesses:
        for wrist, factors in phase_station.STATION_FACTORS.items():
            k1_star, params = phase_station.predicted_critical_gain(stiffness, wrist)
            runs = [
                phase_station.run_station_check(
                    stiffness, factor, k1_star=k1_star, compliant_wrist=wrist
                )
                for factor in factors
            ]
            entries.append(
                {
                    "contact_stiffness": float(stiffness),
                    "compliant_wrist": wrist,
                    "k_env": params.k_env,
                    "predicted": k1_star,
                    "parameters": asdict(params),
                    "runs": runs,
                }
            )
    return entries


def quick_omissions(robot: str) -> list[str]:
    """What ``--quick`` leaves out, one line each."""
    left_out = [
        "11-point k_env grid instead of 26",
        "the reduced loop's empirical bisection (only its 0.7x/1.4x runs, at 1e5 N/m)",
    ]
    if robot == "ur10":
        left_out.append(
            "the ur10-assembly station runs (3 stiffnesses, rigid part at 0.7 and "
            "1.4 k1*, compliant wrist at 1.4, 5 and 10 k1*)"
        )
    return left_out


def plot_phase_report(report: dict, out: Path) -> list[Path]:
    """k1* against k_env: predictions and the empirical points."""
    import matplotlib.pyplot as plt

    k_env = np.array(report["k_env_grid"])
    figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.8))
    for (rate, curve), color in zip(report["per_rate"].items(), ("C2", "C1", "C0")):
        axes.plot(k_env, curve, color=color, label=f"sampled model, {rate} Hz")
    styles = {"delayed": "--", "routh": ":", "rigid": "-."}
    for method, style in styles.items():
        values = np.array(
            [np.nan if v is None else v for v in report["critical_gain"][method]]
        )
        axes.plot(k_env, values, "k", linestyle=style, lw=0.7, label=method)
    labels = set()

    def once(label):
        # One legend entry per kind of point.
        if label in labels:
            return None
        labels.add(label)
        return label

    for entry in report["reduced_empirical"]:
        for run in entry["runs"]:
            axes.plot(
                entry["k_env"],
                run["k1"],
                "x" if run["oscillating"] else "o",
                color="C3",
                ms=4,
                mfc="none",
                label=once("reduced nonlinear runs"),
            )
    for entry in report["reduced_empirical"]:
        if "bracket" in entry:
            lo, hi = entry["bracket"]
            axes.errorbar(
                entry["k_env"],
                math.sqrt(lo * hi),
                yerr=[[math.sqrt(lo * hi) - lo], [hi - math.sqrt(lo * hi)]],
                fmt="s",
                color="C3",
                ms=3,
                capsize=2,
                label=once("reduced nonlinear, bracket"),
            )
    for entry in report.get("station", []):
        wrist = entry["compliant_wrist"]
        color = "C5" if wrist else "C4"
        axes.plot(
            entry["k_env"],
            entry["predicted"],
            "D",
            mfc="none",
            color=color,
            ms=4,
            label=once(f"station ({'wrist' if wrist else 'rigid'}): k1*, runs"),
        )
        for run in entry["runs"]:
            axes.plot(
                entry["k_env"],
                run["k1"],
                "x" if run["oscillating"] else "o",
                color=color,
                ms=4,
                mfc="none",
            )
    axes.set(
        xscale="log",
        yscale="log",
        xlabel=r"$k_\mathrm{env}$ [N/m]",
        ylabel=r"critical $k_1$ [1/N]",
        title=f"eq (18) phase loop, {report['robot']} (o settles, x chatters)",
    )
    axes.legend(fontsize=5, ncol=2)
    return save_figure(figure, out / "phase_critical_gain")


def command_phase_stability(args) -> int:
    """``kinrefine stability --loop phase``; 2 on a robot it does not take."""
    robot = "ur10" if args.robot is None else args.robot
    if robot not in PHASE_ROBOTS:
        print(
            f"kinrefine stability: --loop phase takes --robot ur10 or panda, "
            f"got {robot!r}"
        )
        return 2
    if args.quick:
        for line in quick_omissions(robot):
            print(f"--quick leaves out: {line}")
    report = compute_phase_report(robot, args.quick)
    out = Path(args.out)
    text = json.dumps(report, indent=1, allow_nan=True).replace("NaN", "null")
    # Written into a staged folder, renamed into place when complete.
    with staged_output(out, "stability --loop phase") as staged:
        written = [atomic_write_bytes(staged.path / "stability.json", text.encode())]
        with paper_style():
            written += plot_phase_report(report, staged.path)
    curve = report["critical_gain"]["analytic"]
    print(
        f"phase loop ({robot}): k1* {max(curve):.3g} .. {min(curve):.3g} 1/N over "
        f"k_env {report['k_env_grid'][0]:.0e} .. {report['k_env_grid'][-1]:.0e} N/m "
        f"(1 kHz); Linearize vs model: {report['linearize']['max_difference']:.1e}"
    )
    for entry in report.get("station", []):
        verdicts = ", ".join(
            f"{run['factor']:g}x: {'chatters' if run['oscillating'] else 'settles'}"
            f" ({run['reversal_rate']:.0f} reversals/s)"
            for run in entry["runs"]
        )
        part = "wrist" if entry["compliant_wrist"] else "rigid"
        print(
            f"station ({part}) k_env {entry['k_env']:.2g} N/m, "
            f"k1* {entry['predicted']:.3g}: {verdicts}"
        )
    print(f"{len(written)} files in {out} ({report['seconds']:.1f} s)")
    return 0


__all__ = [
    "EMPIRICAL_K_ENV",
    "METHODS",
    "PHASE_ROBOTS",
    "command_phase_stability",
    "compute_phase_report",
    "plot_phase_report",
    "quick_omissions",
    "station_entries",
]

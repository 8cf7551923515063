"""The comments of the generated shipped scenario files, and their writer.

``models/scenarios/dual_lwr_poles.yaml`` and ``ur10_assembly.yaml`` are
not written by hand: :func:`write_shipped_scenario`
writes the scenario dataclass's defaults with the comments below, so that a
change of the defaults is one command away from the shipped file::

    python -m kinrefine.diagrams.scenario_comments ur10-assembly dual-lwr-poles

(``tests/test_scenario_files.py`` checks that each generated file is what
this command writes, and that it loads as the defaults.)  A field with no
comment here is written without one; a comment for a field the dataclass
does not have is an error.
"""

from __future__ import annotations

import importlib.resources
import sys
from pathlib import Path

from kinrefine.diagrams.scenario_files import format_scenario, scenario_schema
from kinrefine.models.files import atomic_write_text

GENERATED = ("ur10-assembly", "dual-lwr-poles")
"""The scenario kinds whose shipped file is generated."""


def file_stem(kind: str) -> str:
    """The shipped file's stem of scenario ``kind`` (``ur10-assembly`` ->
    ``ur10_assembly``)."""
    return kind.replace("-", "_")


def _run_line(kind: str) -> str:
    stem = file_stem(kind)
    return (
        "Copy, edit, run:\n\n"
        f"  kinrefine simulate --scenario my_{stem}.yaml --out out/my_{stem}\n\n"
        "Keys left out keep these defaults; an unknown key, a wrong type or an\n"
        "out-of-range value stops the run with a message naming the key.\n"
        "Generated from the dataclass's defaults (kinrefine.diagrams.\n"
        "scenario_comments); edit a copy, not this file."
    )


def _prefixed(prefix: str, comments: dict) -> dict:
    return {f"{prefix}.{key}": value for key, value in comments.items()}


OPERATOR = {
    "translational_stiffness": "[N/m]",
    "translational_damping": "[N s/m]",
    "rotational_stiffness": "[N m/rad]",
    "rotational_damping": "[N m s/rad]",
    "force_noise_std": "tremor, per axis [N]",
    "torque_noise_std": "[N m]",
    "noise_bandwidth": "[Hz]",
    "noise_seed": "seed of the tremor",
    "reaction_delay": "[s]",
    "max_lead": "hand ahead of the robot [progress]",
    "tolerance": "a leg is reached this close [progress]",
    "turn_pause": "[s]",
    "patience": "wait for the robot at a leg's end [s]",
    "push_gain": "[N per unit progress of lead]",
    "dwell_push": "press along the path at an end [N]",
    "correction_time": "visual correction T_c [s], 0 = off",
    "correction_leak_time": "[s]",
    "max_correction_force": "[N]",
    "max_correction_torque": "[N m]",
    "anticipate": "pull anchored at the robot's progress",
    "perception": (
        "What the operator sees of the intended path (kinrefine.systems."
        "operator_perception.OperatorPerception): the hand pulls toward the "
        "intended path moved by a bias and a slowly varying error; 0 and 0: "
        "the exact path.",
        None,
    ),
    "perception.bias_mm": "fixed offset, seeded direction [mm]",
    "perception.noise_mm": "RMS along the path, per axis [mm]",
    "perception.correlation": "its correlation length [progress]",
    "perception.seed": "seed of the bias direction and the noise",
    "perception.contact": "[start, end] progress where contact guides",
    "perception.contact_scale": "visual error left in contact, [0, 1]",
}
"""kinrefine.systems.human_operator.OperatorParams."""

PHASE_CONTROLLER = {
    "k1": "force gain [1/N]",
    "k2": "torque gain [1/(N m)]",
    "force_deadband": "[N]",
    "torque_deadband": "[N m]",
    "k3": "position-displacement gain [1/m]",
    "k4": "orientation-displacement gain",
    "position_deadband": "[m]",
    "rotation_deadband": "[half rotation vector]",
    "nu_max": "|nu| limit",
    "reversal_threshold": "a smaller nu against the direction is held at 0",
}
"""kinrefine.systems.phase_controller.PhaseControllerParams."""

DUAL_LWR_POLES = {
    "station": (
        "The bimanual station (kinrefine.diagrams.dual_lwr_scenario.DualLwrScenario): "
        "two KUKA LWR 4 arms, pole 1's tip (tool 1) 'gap' before the socket "
        "on pole 2 (tool 2), controlled in absolute and relative coordinates.",
        None,
    ),
    "station.spacing": "between the arms' mounts [m]",
    "station.start_position": "absolute frame at the start, in W [m]",
    "station.gap": "pole tip to the socket's mouth [m]",
    "station.carry_offset": "the demonstrated carry's move, in W [m]",
    "station.carry_yaw_deg": "its turn about world z [deg]",
    "station.duration": "tau of the carry demonstration [s]",
    "station.num_kernels": "N of both CDMPs (>= 2)",
    "station.arm_gains": (
        "Each arm's impedance (kinrefine.systems.free_body_impedance."
        "ImpedanceGains), along t, n, b: equally compliant.",
        None,
    ),
    "station.arm_gains.translational": "[N/m], 3 positive",
    "station.arm_gains.rotational": "[N m/rad], 3 positive",
    "station.relative_translational_stiffness": "K_r of the relative pose [N/m]",
    "station.relative_rotational_stiffness": "across, across, about the axis",
    "station.time_step": "plant, controllers, CDMPs [s]",
    "station.clearance": "socket's radial clearance [m]",
    "station.learning_fraction": (
        "The station's learner; the session below replaces these three.",
        "kappa, [0, 1]",
    ),
    "station.regressor": "kernel, filtered or augmented",
    "station.gamma": "P reset value (> 0)",
    "station.phase_controller": (
        "Phase controller, eq (23) (kinrefine.systems.phase_controller."
        "PhaseControllerParams); the session's nu comes from k3 and k4.",
        None,
    ),
    **_prefixed("station.phase_controller", PHASE_CONTROLLER),
    "station.log_period": "of the loggers [s]; null: every time_step",
    "obstacle_offset_m": (
        "The intended absolute path passes an obstacle under the middle of "
        "the carry: offset by a C2 bump over progress centre +- width / 2.",
        "[m]",
    ),
    "obstacle_centre": "[progress]",
    "obstacle_width": "[progress] (> 0)",
    "held_arm": "the tool the operator guides: 1 or 2",
    "passes": (
        "Operator pass plan: each pass a list of legs [to, speed]: the hand "
        "goes to progress `to` in [0, 1] at `speed` progress/s (> 0); the "
        "first leg starts at progress 0.",
        None,
    ),
    "quick_passes": (
        "The shortened plan run with quick=True (tests): over the obstacle and back.",
        None,
    ),
    "learning_fraction": (
        "The absolute stack's learner.",
        "kappa, fraction absorbed per update, [0, 1]",
    ),
    "regressor": "kernel, filtered or augmented",
    "gamma": "P reset value (> 0)",
    "operator": (
        "The simulated operator's hand (kinrefine.systems.human_operator."
        "OperatorParams), holding tool held_arm.",
        None,
    ),
    **_prefixed("operator", OPERATOR),
    "operator_feels_tangent": (
        "The hand pushes along the felt tangent t_p (true) or the intended "
        "path's chord (false).",
        None,
    ),
    "max_session_time": "simulated limit of the session [s]",
    "insertion_depth_m": (
        "The insertion after the session (0 skips it): the relative CDMP "
        "pushes the pole into the 40 mm socket.",
        "[m], in [0, 0.04]",
    ),
    "insertion_duration_s": "tau of the insertion policy [s]",
    "insertion_settle_s": "simulated after it [s]",
    "insertion_force_limit_N": "success: contact force below this [N]",
    "method": (
        "The method: kinrefine (these defaults) or paper, the paper's method "
        "as written: its preset (the module's PAPER_METHOD) sets each key it "
        "names that is left at these defaults (docs/experiments/"
        "paper-method.md).",
        None,
    ),
}
"""kinrefine.diagrams.dual_lwr.DualLwrPolesScenario."""

UR10_ASSEMBLY = {
    "num_kernels": "N, Gaussian kernels of the CDMP (>= 2)",
    "demonstration_duration_s": "tau of the taught policy [s]",
    "entry_position_m": (
        "The bore's entry H0 where the policy was taught, and the housing's "
        "displacement from it (the policy fails there).",
        "[x, y, z] in W [m]",
    ),
    "housing_offset_m": "[x, y, z] [m]",
    "housing_tilt_deg": "about world x at the entry [deg]",
    "insertion_depth_m": "the policy's depth of E below the entry [m]",
    "bore_depth_m": "> insertion_depth_m [m]",
    "clearance_m": "bore radius minus part radius [m]",
    "part_length_m": "the actuator part [m]",
    "part_chamfer_m": "45 deg chamfer of its tip [m], 0: none",
    "compliant_wrist": (
        "The part hangs from the gripper on a remote-centre-compliance "
        "device, its centre at the part's tip (the module docstring's \"The "
        'compliant wrist"); false: the part is rigid on the peg.',
        None,
    ),
    "part_mass_kg": "the part below the device [kg]",
    "wrist_lateral_stiffness": "along the tool's x, y at the centre [N/m]",
    "wrist_rotational_stiffness": "about x, y at the centre [N m/rad]",
    "wrist_lateral_damping": "[N s/m]",
    "wrist_rotational_damping": "[N m s/rad]",
    "contact_stiffness": "part and housing, point contact [N/m]",
    "force_limit_N": "the guard of autonomous execution [N]",
    "depth_tolerance_m": "success: depth within this of the insertion [m]",
    "blend_start": (
        "The intended path turns from the policy's to the displaced "
        "housing's over this progress.",
        None,
    ),
    "blend_end": None,
    "passes": (
        "Operator pass plan: each pass a list of legs [to, speed] or [to, "
        "speed, dwell]: the hand goes to progress `to` in [0, 1] at `speed` "
        "progress/s (> 0) and presses `dwell` s (>= 0) there; the first leg "
        "starts where the robot stopped.",
        None,
    ),
    "learning_fraction": (
        "kappa of K_l (d', eq 22) in contact, against the contact's "
        "stiffness in series with the compliant wrist's and the arm's; kappa "
        "while the wrist button is pressed, against the hand's stiffness; "
        "the button is released "
        "beyond button_release_progress.",
        "[0, 1]",
    ),
    "free_space_learning_fraction": "[0, 1]",
    "button_release_progress": "[progress]",
    "free_gain_follows_nu": "K_l times min(|nu|, 1) in free space",
    "contact_gain_follows_nu": "likewise beyond the release",
    "contact_learns_orientation": "learn d' rotation beyond the release too",
    "gain_period_s": "how often the session sets K_l [s]",
    "gain_schedule": (
        "button: the two K_l above and fixed k1, k2 (the paper's wrist "
        "button); estimated: K_l and k1, k2 from the contact's estimated "
        "stiffness (kinrefine.diagrams.ur10_gain_schedule).",
        None,
    ),
    "schedule_margin": "K_l / K_l* and k1 / k1* when estimated, (0, 1)",
    "stiffness_jump_factor": "housing and part stiffen by this, 1: never",
    "stiffness_jump_pass": "at the start of this guided pass (>= 1)",
    "operator": (
        "The simulated operator's hand (kinrefine.systems.human_operator."
        "OperatorParams).",
        None,
    ),
    **_prefixed("operator", OPERATOR),
    "phase_controller": (
        "Phase controller, eq (18), from the wrist sensor "
        "(kinrefine.systems.phase_controller.PhaseControllerParams).",
        None,
    ),
    **_prefixed("phase_controller", PHASE_CONTROLLER),
    "max_session_time": "simulated limit of the guided session [s]",
    "method": (
        "The method: kinrefine (these defaults) or paper, the paper's method "
        "as written: its preset (the module's PAPER_METHOD) sets each key it "
        "names that is left at these defaults (docs/experiments/"
        "paper-method.md).",
        None,
    ),
}
"""kinrefine.diagrams.ur10_scenario.Ur10AssemblyScenario."""

COMMENTS = {"dual-lwr-poles": DUAL_LWR_POLES, "ur10-assembly": UR10_ASSEMBLY}
"""Scenario kind -> dotted key -> comment (``format_scenario``'s)."""

HEADERS = {
    "dual-lwr-poles": (
        "The bimanual pole assembly of Section IV (ref [16]) on two KUKA LWR 4\n"
        "(kinrefine.diagrams.dual_lwr.DualLwrPolesScenario; its field\n"
        "documentation and the module's give the reasons for each value).\n"
        + _run_line("dual-lwr-poles")
    ),
    "ur10-assembly": (
        "The actuator assembly of Section IV, experiment 3, on a UR10\n"
        "(kinrefine.diagrams.ur10_scenario.Ur10AssemblyScenario; its field\n"
        "documentation and the module's give the reasons for each value).\n"
        + _run_line("ur10-assembly")
    ),
}
"""Scenario kind -> the comment lines at the top of its file."""


def write_shipped_scenario(kind: str, folder=None) -> Path:
    """Write the defaults of scenario ``kind`` as its shipped, commented file.

    The comments and the header are this module's; ``folder`` defaults to the
    installed ``models/scenarios/``.  For a kind whose defaults still move
    (``ur10-assembly``): after a change of the dataclass, regenerate with
    ``python -m kinrefine.diagrams.scenario_comments ur10-assembly``.
    """
    if folder is None:
        folder = Path(str(importlib.resources.files("kinrefine.models"))) / "scenarios"
    text = format_scenario(scenario_schema(kind)(), COMMENTS[kind], HEADERS[kind])
    return atomic_write_text(Path(folder) / f"{file_stem(kind)}.yaml", text)


def main(argv=None) -> int:
    """Regenerate the shipped files of the kinds given (default all of
    :data:`GENERATED`) in the installed ``models/scenarios/``."""
    kinds = list(sys.argv[1:] if argv is None else argv) or list(GENERATED)
    for kind in kinds:
        if kind not in GENERATED:
            print(f"{kind}: not a generated scenario file ({', '.join(GENERATED)})")
            return 2
        print(f"wrote {write_shipped_scenario(kind)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

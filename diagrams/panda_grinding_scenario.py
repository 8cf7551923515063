"""The Panda shoe-grinding's parameters, shoes and policy (Section IV,
experiment 2): :class:`PandaGrindingScenario`, the ``panda-grinding`` key of
a scenario file.

A grinding path demonstrated on the ``first`` shoe
(:func:`grinding_demonstration`, fitted by :func:`fit_policy`) is to be
adapted to the ``second``, one size larger; the operator's intended path
(:func:`intended_path`) is the same grinding path on the second shoe.  The
station is built by :mod:`kinrefine.diagrams.panda_grinding_station`, the
session run by :mod:`kinrefine.diagrams.panda_grinding`.  Usage::

    scenario = PandaGrindingScenario()
    dmp = fit_policy(scenario)
    target = intended_path(scenario)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from kinrefine.diagrams.methods import check_method
from kinrefine.diagrams.scenario_files import (
    check_integer,
    check_knots,
    check_number,
    check_passes,
)
from kinrefine.models.environments import (
    DEFAULT_STIFFNESS,
    CurvedSurface,
    add_curved_surface,
    effective_normal_stiffness,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.human_operator import (
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams

GRINDING_GAINS = ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 10.0, 10.0))
"""The paper's Panda stiffness along t, n, b [N/m]; rotation [N m/rad]."""

VELOCITY_PASS_GAINS = ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 30.0, 30.0))
"""The velocity pass: rotation stiff, the normal plane as in refinement
(module docstring)."""

PAPER_METHOD = {
    "regressor": "kernel",
    "displacement": "d",
    "pressing_compensation": False,
    "learning_fraction": 0.025,
}
"""The keys ``method: paper`` sets (:mod:`kinrefine.diagrams.methods`):
eq (25) as written (the kernel vector x(s) of eq 10 as the regressor), the
paper's d of eq (21) (the Panda's), no pressing compensation (kinrefine's,
the paper describes none), and the kappa that worked best with them in the
scan of ``docs/experiments/paper-method.md``.  The stiffness is the
paper's on either method (:data:`GRINDING_GAINS`); gamma and the
Frenet-Serret hold, where the paper gives no number, stay the scenario's."""

DRUM_FACE_OFFSET = 0.015
"""From E (the drum's centre) to the drum's flat end face along z_E [m]:
the drum of :func:`~kinrefine.models.tools.add_tool` is 30 mm long."""

SHOE_VARIANTS = ("first", "second")


@dataclass
class PandaGrindingScenario:
    """The shoe-grinding transfer on the Panda.

    The scenario file ``models/scenarios/panda_grinding.yaml`` spells out
    these defaults (:mod:`kinrefine.diagrams.scenario_files`; ``kinrefine
    simulate --scenario panda_grinding``); the validation's messages name
    the field.

    Attributes:
        num_kernels: N of the policy.
        duration_s: tau of the demonstration [s].
        ramp_fraction: the demonstration's speed ramps, each this fraction
            of tau (module docstring).
        nominal_force_N: the grinding force the demonstration presses with
            [N]; sets the pressing depth.
        band_fraction: the success band, nominal +/- this fraction.
        band_progress: [start, end] progress over which the band applies.
        shoe_position: origin of H in W [m].
        shoe_yaw_deg: rotation of H about the world's z [deg].
        contact_stiffness: point-contact stiffness of the shoe [N/m] (the
            grinder's is 1e5, so the pair's is half of it at 1e5).
        passes: each pass a list of [to, speed [progress/s]] or [to,
            speed, dwell [s]] legs, from progress 0 (dwell: the hand
            presses that long at ``to``).
        velocity_profile: [progress, speed] knots of the velocity pass
            [progress/s]; empty to skip it.
        learning_fraction: kappa of :func:`displacement_gain` (module
            docstring: 0.15, because in contact the learner sees the whole
            displacement).
        regressor: the learner's regressor (``RlsParams.regressor``).
        gamma: P = gamma I at each reset of the RLS (``RlsParams.gamma``).
        fs_min_speed: path speed at nu = 1 below which the Frenet-Serret
            frame holds [m/s] (module docstring).
        displacement: "d" (eq 21) or "d_double_prime" (eq 24).
        pressing_compensation: give the learner the pressing offset
            (module docstring); False runs the paper's learner.
        contact_gate_N: the force over which the offset ramps in [N].
        force_limit_N: the replays' force guard [N].
        operator: the hand (PIH's: turning within 0.003 of the ends).
        phase_controller: eq (18)'s gains (k2 a fifth of the default, as in
            point_refinement).
        max_session_time: simulated time limit of the session [s].
        method: "kinrefine" (these defaults) or "paper": the paper's method,
            each key of :data:`PAPER_METHOD` set where the scenario leaves
            it at these defaults (:mod:`kinrefine.diagrams.methods`).
    """

    num_kernels: int = 30
    duration_s: float = 5.0
    ramp_fraction: float = 0.1
    nominal_force_N: float = 5.0
    band_fraction: float = 0.5
    band_progress: list[float] = field(default_factory=lambda: [0.1, 0.9])
    shoe_position: list[float] = field(default_factory=lambda: [0.55, 0.0, 0.05])
    shoe_yaw_deg: float = 90.0
    contact_stiffness: float = DEFAULT_STIFFNESS
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]],
            [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]],
        ]
    )
    velocity_profile: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.15], [0.5, 0.25], [1.0, 0.15]]
    )
    learning_fraction: float = 0.15
    regressor: str = "filtered"
    gamma: float = 1.0
    fs_min_speed: float = 0.03
    displacement: str = "d_double_prime"
    pressing_compensation: bool = True
    contact_gate_N: float = 1.0
    force_limit_N: float = 60.0
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(
            tolerance=0.003, patience=2.0, rotational_stiffness=30.0
        )
    )
    phase_controller: PhaseControllerParams = field(
        default_factory=lambda: PhaseControllerParams(k2=0.2, k4=20.0)
    )
    max_session_time: float = 200.0
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        if self.displacement not in ("d", "d_double_prime"):
            raise ValueError(
                "displacement must be 'd' or 'd_double_prime' (variant a), got "
                f"{self.displacement!r}"
            )
        check_integer("num_kernels", self.num_kernels, low=2)
        for name in (
            "duration_s",
            "nominal_force_N",
            "contact_stiffness",
            "fs_min_speed",
            "contact_gate_N",
            "force_limit_N",
            "max_session_time",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number("ramp_fraction", self.ramp_fraction, low=0.0, high=0.5)
        check_number("shoe_yaw_deg", self.shoe_yaw_deg)
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        if not 0.0 < check_number("band_fraction", self.band_fraction) < 1.0:
            raise ValueError(
                f"band_fraction must be in (0, 1), got {self.band_fraction!r}"
            )
        if len(self.shoe_position) != 3:
            raise ValueError(
                f"shoe_position must be [x, y, z] [m], got {self.shoe_position!r}"
            )
        for value in self.shoe_position:
            check_number("shoe_position", value)
        if len(self.band_progress) != 2:
            raise ValueError(
                f"band_progress must be [start, end], got {self.band_progress!r}"
            )
        start, end = (check_number("band_progress", v) for v in self.band_progress)
        if not 0.0 <= start < end <= 1.0:
            raise ValueError(
                "band_progress must be [start, end] with 0 <= start < end <= 1, "
                f"got {list(self.band_progress)!r}"
            )
        check_passes("passes", self.passes, dwell=True)
        check_knots("velocity_profile", self.velocity_profile)

    @property
    def X_WH(self) -> RigidTransform:
        return RigidTransform(
            RotationMatrix.MakeZRotation(math.radians(self.shoe_yaw_deg)),
            np.asarray(self.shoe_position, dtype=float),
        )

    @property
    def band_N(self) -> tuple[float, float]:
        force = self.nominal_force_N
        return force * (1.0 - self.band_fraction), force * (1.0 + self.band_fraction)

    def pressing_depth(self, tool_stiffness: float = 1e5) -> float:
        """Depth of the face's reference beyond the surface for the nominal
        force: F (1 / K_n + 1 / k_contact) [m] (module docstring)."""
        k_contact = effective_normal_stiffness(tool_stiffness, self.contact_stiffness)
        k_normal = GRINDING_GAINS.translational[1]
        return self.nominal_force_N * (1.0 / k_normal + 1.0 / k_contact)


def shoe_geometry(scenario: PandaGrindingScenario, variant: str) -> CurvedSurface:
    """The shoe's closed-form path, from a plant of its own (never simulated;
    the builder keeps the SceneGraph alive while the shoe is added)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    return add_curved_surface(plant, X_WH=scenario.X_WH, variant=variant)


def grinding_poses(shoe: CurvedSurface, s, height: float):
    """E on ``shoe`` at path parameters s: (K, 3) positions, (K, 4) quaternions.

    E at p(s) + height n(s), z_E = -n, x_E against the path's direction
    (module docstring).  ``height`` is h - depth for the demonstration.
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    p_WP, n_W = shoe.path_point_W(s)
    # The path's direction from the closed form's derivative in s.
    ds = 1e-6
    ahead = np.clip(s + ds, 0.0, 1.0)
    behind = np.clip(s - ds, 0.0, 1.0)
    tangent = shoe.path_point_W(ahead)[0] - shoe.path_point_W(behind)[0]
    tangent -= np.sum(tangent * n_W, axis=1, keepdims=True) * n_W
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    positions = p_WP + height * n_W
    quaternions = np.empty((s.size, 4))
    for k in range(s.size):
        z = -n_W[k]
        x = -tangent[k]
        y = np.cross(z, x)
        R = RotationMatrix(np.column_stack((x, y, z)))
        quaternions[k] = R.ToQuaternion().wxyz()
    return positions, quaternions


def path_timing(u, ramp: float) -> np.ndarray:
    """s(u) of the demonstration: constant speed with quintic speed ramps
    over the first and last ``ramp`` of the time u in [0, 1] (rest to rest,
    continuous jerk), s(0) = 0, s(1) = 1."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    speed = 1.0 / (1.0 - ramp)

    def ramp_integral(x):
        # The integral of the quintic smoothstep 6x^5 - 15x^4 + 10x^3.
        return x**6 - 3.0 * x**5 + 2.5 * x**4

    def rising(v):
        return np.where(
            v < ramp,
            speed * ramp * ramp_integral(v / ramp),
            speed * (0.5 * ramp + v - ramp),
        )

    return np.where(u <= 0.5, rising(u), 1.0 - rising(1.0 - u))


def grinding_demonstration(scenario: PandaGrindingScenario, variant: str = "first"):
    """(t, p, q) of the grinding pass on the ``variant`` shoe (module doc)."""
    shoe = shoe_geometry(scenario, variant)
    t = np.linspace(0.0, scenario.duration_s, round(scenario.duration_s / 0.01) + 1)
    s = path_timing(t / scenario.duration_s, scenario.ramp_fraction)
    height = DRUM_FACE_OFFSET - scenario.pressing_depth()
    p, q = grinding_poses(shoe, s, height)
    return t, p, q


def intended_path(scenario: PandaGrindingScenario) -> TargetPath:
    """The operator's target: the demonstration's construction on the second
    shoe, at the same progress."""
    t, p, q = grinding_demonstration(scenario, "second")
    return TargetPath(progress=t / t[-1], p=p, q=q)


def fit_policy(scenario: PandaGrindingScenario) -> CartesianDmp:
    """The policy fitted to the demonstration on the first shoe."""
    t, p, q = grinding_demonstration(scenario, "first")
    return CartesianDmp.fit(t, p, q, num_kernels=scenario.num_kernels)


__all__ = [
    "DRUM_FACE_OFFSET",
    "GRINDING_GAINS",
    "PAPER_METHOD",
    "SHOE_VARIANTS",
    "VELOCITY_PASS_GAINS",
    "PandaGrindingScenario",
    "fit_policy",
    "grinding_demonstration",
    "grinding_poses",
    "intended_path",
    "path_timing",
    "shoe_geometry",
]

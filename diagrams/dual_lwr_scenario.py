"""The bimanual station's parameters and its stored policies (Section IV,
ref [16]): :class:`DualLwrScenario`, the ``station`` key of a
``dual-lwr-poles`` scenario file.

:func:`carry_demonstration` is the pair's carry, assembled but for the gap;
:func:`fit_policies` fits the absolute and the relative CDMP to it, and
:func:`relative_pose` gives the relative pose they hold.  The station is
built by :mod:`kinrefine.diagrams.dual_lwr_station`.  Usage::

    scenario = DualLwrScenario(gap=0.03)
    absolute, relative = fit_policies(scenario)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix

from kinrefine.diagrams.scenario_files import (
    check_choice,
    check_integer,
    check_number,
    check_vector,
)
from kinrefine.models.quaternions import quat_exp, quat_multiply
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import REGRESSORS

FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]."""

LWR_GAINS = ImpedanceGains((500.0, 500.0, 500.0), (50.0, 50.0, 50.0))
"""The paper's bimanual set-up: equally compliant in all directions."""

SOCKET_DEPTH = 0.04
SOCKET_BOTTOM = 0.005


@dataclass
class DualLwrScenario:
    """The bimanual station's parameters.

    Attributes:
        spacing: distance between the two arms' mounts [m].
        start_position: the absolute frame's start position in W [m].
        gap: distance from the pole tip to the socket's mouth along the
            pole axis (the relative pose's z) [m].
        carry_offset: where the demonstrated carry takes the absolute
            frame, relative to the start, in W [m].
        carry_yaw_deg: its turn about the world z axis [deg].
        duration: of the absolute demonstration [s].
        num_kernels: N of both CDMPs.
        arm_gains: each arm's stiffness [N/m, N m/rad].
        relative_translational_stiffness: K_r [N/m] (module docstring).
        relative_rotational_stiffness: [N m/rad].
        clearance: the socket's radial clearance [m].
        learning_fraction: kappa of :func:`displacement_gain`.
        regressor, gamma: the learner's (``RlsParams``).
        phase_controller: eq (23)'s gains (defaults derived for 500 N/m).
        time_step: of the plant, the controllers and both CDMPs [s]
            (module docstring: the relative stiffness needs 0.5 ms).
        log_period: of the loggers [s]; None logs every ``time_step``.

    Readable from a scenario file (the ``station`` of a ``dual-lwr-poles``
    file, :mod:`kinrefine.diagrams.scenario_files`): the tuples are YAML
    lists; the validation's messages name the field.
    """

    spacing: float = 1.2
    start_position: tuple[float, float, float] = (0.5, 0.0, 0.5)
    gap: float = 0.03
    carry_offset: tuple[float, float, float] = (0.08, 0.0, -0.12)
    carry_yaw_deg: float = 10.0
    duration: float = 4.0
    num_kernels: int = 20
    arm_gains: ImpedanceGains = LWR_GAINS
    relative_translational_stiffness: float = 3e4
    relative_rotational_stiffness: tuple[float, float, float] = (1000.0, 1000.0, 20.0)
    time_step: float = 5e-4
    clearance: float = 0.5e-3
    learning_fraction: float = 0.5
    regressor: str = "filtered"
    gamma: float = 1.0
    phase_controller: PhaseControllerParams = field(
        default_factory=PhaseControllerParams
    )
    log_period: float | None = None

    def __post_init__(self):
        positive = {"low": 0.0, "low_open": True}
        for name in (
            "spacing",
            "gap",
            "duration",
            "relative_translational_stiffness",
            "time_step",
            "clearance",
            "gamma",
        ):
            check_number(name, getattr(self, name), **positive)
        self.start_position = check_vector("start_position", self.start_position)
        self.carry_offset = check_vector("carry_offset", self.carry_offset)
        check_number("carry_yaw_deg", self.carry_yaw_deg)
        check_integer("num_kernels", self.num_kernels, low=2)
        if not isinstance(self.arm_gains, ImpedanceGains):
            raise ValueError(
                f"arm_gains must be an ImpedanceGains, got {self.arm_gains!r}"
            )
        self.relative_rotational_stiffness = check_vector(
            "relative_rotational_stiffness",
            self.relative_rotational_stiffness,
            what="[across, across, about the pole axis] [N m/rad], positive",
            **positive,
        )
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        check_choice("regressor", self.regressor, REGRESSORS)
        if self.log_period is not None:
            check_number("log_period", self.log_period, **positive)

    @property
    def relative_position_tolerance_m(self) -> float:
        """The radial clearance: farther off the axis, the tip misses."""
        return self.clearance

    @property
    def relative_angle_tolerance_rad(self) -> float:
        """clearance / depth: a larger tilt jams the pole in the bore."""
        return self.clearance / SOCKET_DEPTH


def start_orientation() -> np.ndarray:
    """q_WA at the start: z_A along -y_W (from arm 1 to arm 2), x_A = x_W."""
    return RotationMatrix.MakeXRotation(math.pi / 2).ToQuaternion().wxyz()


def minimum_jerk(t, duration):
    sigma = np.clip(np.asarray(t) / duration, 0.0, 1.0)
    return sigma**3 * (10.0 - 15.0 * sigma + 6.0 * sigma**2)


def carry_demonstration(scenario: DualLwrScenario, rate_hz: float = 500.0):
    """The absolute pose of a demonstrated carry: (t, p (K, 3), q (K, 4)).

    The assembled pair moves by ``carry_offset`` on an arc bulging 3 cm
    sideways (so the path curves and its Frenet-Serret frame is defined)
    while it turns by ``carry_yaw_deg`` about the world z axis, minimum jerk,
    at rest at both ends.
    """
    t = np.arange(0.0, scenario.duration + 0.5 / rate_hz, 1.0 / rate_hz)
    sigma = minimum_jerk(t, scenario.duration)
    start = np.asarray(scenario.start_position, dtype=float)
    p = start + sigma[:, None] * np.asarray(scenario.carry_offset, dtype=float)
    p[:, 1] += 0.03 * np.sin(np.pi * sigma)
    q0 = start_orientation()
    yaw = math.radians(scenario.carry_yaw_deg) * sigma
    q = np.array([quat_multiply(quat_exp((0.0, 0.0, 0.5 * a)), q0) for a in yaw])
    return t, p, q


def relative_pose(scenario: DualLwrScenario) -> tuple[np.ndarray, np.ndarray]:
    """X_12 pre-insertion: (p_r, q_r) = ((0, 0, gap), identity)."""
    return np.array((0.0, 0.0, scenario.gap)), np.array((1.0, 0.0, 0.0, 0.0))


def fit_policies(scenario: DualLwrScenario) -> tuple[CartesianDmp, CartesianDmp]:
    """(absolute CDMP, relative CDMP), both of the same duration."""
    t, p, q = carry_demonstration(scenario)
    absolute = CartesianDmp.fit(t, p, q, num_kernels=scenario.num_kernels)
    p_r, q_r = relative_pose(scenario)
    relative = CartesianDmp.fit(
        t,
        np.tile(p_r, (t.size, 1)),
        np.tile(q_r, (t.size, 1)),
        num_kernels=scenario.num_kernels,
    )
    return absolute, relative


__all__ = [
    "FS_MIN_SPEED",
    "LWR_GAINS",
    "SOCKET_BOTTOM",
    "SOCKET_DEPTH",
    "DualLwrScenario",
    "carry_demonstration",
    "fit_policies",
    "minimum_jerk",
    "relative_pose",
    "start_orientation",
]

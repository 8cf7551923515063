r"""The critical force gain k1* of eq (18)'s loop against a stiff environment ahead.

The phase controller (eq 18, nu = k1 F . t_p + k2 M . t_r) closes a loop
through whatever lies ahead along the path: nu moves the reference along
t_p at nu v, the arm (stiffness k_r, damping c, moving mass m) presses the
tool into the environment (k_e, c_e), and the sensor reports the force
after a delay D and a first-order low-pass of time constant t_f.  With the
CDMP's progress an integrator, the loop gain is

    G(s) = v k1 k_r (k_e + c_e s) e^(-s D) / (s (m s^2 + c s + k) (1 + t_f s)),

k = k_r + k_e, c = c_r + c_e.  It is stable for k1 < k1*, k1* the gain at
which G's phase crosses -pi (:func:`delayed_crossing_gain`, the bound the
gain scheduler keeps under: :class:`~kinrefine.systems.gain_scheduler.
PhaseSchedule`).  A rigid environment's limit of the sampled loop is
:func:`rigid_sampling_gain`, the delay line alone; it is no bound at a
finite stiffness (k1* dips below it near 1e6 N/m on the UR10) nor at a
soft one (where k1* is far above it), so the schedule does not use it.

These are the one source of the closed forms: the analysis of the loop
(:mod:`kinrefine.analysis.phase_loop`) evaluates them on its parameters and
checks them against the sampled model's eigenvalues, Drake's Linearize of
the loop, and the full ur10-assembly station (docs/stability_phase.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kinrefine.models.validation import finite, positive_finite

_BISECTIONS = 80
"""Halvings of the crossing's bracket: 2^-80 of pi / (2 D), far below any
tolerance of a gain."""


@dataclass(frozen=True)
class PhaseLoopModel:
    """What the closed forms need of the loop along t_p.

    Attributes:
        k_robot: the arm's stiffness along t_p at the tool [N/m].
        c_robot: its damping [N s/m].
        mass: the inertia that moves along t_p [kg].
        path_speed: v, the path's speed at nu = 1 where the contact is [m/s].
        update_period: T of the sensor, eq (18) and the CDMP [s].
        loop_delay_ticks: L >= 1, ticks from a force sample to the
            reference it moves; D = L T.
        filter_cutoff_hz: the sensor's first-order low-pass [Hz], None: none.
        c_env: the environment's damping [N s/m] (0 is on the safe side:
            damping adds phase lead).
    """

    k_robot: float
    c_robot: float
    mass: float
    path_speed: float
    update_period: float = 1e-3
    loop_delay_ticks: int = 3
    filter_cutoff_hz: float | None = None
    c_env: float = 0.0

    def __post_init__(self):
        for name in ("k_robot", "c_robot", "mass", "path_speed", "update_period"):
            positive_finite(name, getattr(self, name))
        if finite("c_env", self.c_env) < 0.0:
            raise ValueError(f"c_env must be >= 0, got {self.c_env!r}")
        L = self.loop_delay_ticks
        if isinstance(L, bool) or not isinstance(L, int) or L < 1:
            raise ValueError(f"loop_delay_ticks must be an int >= 1, got {L!r}")
        if self.filter_cutoff_hz is not None:
            positive_finite("filter_cutoff_hz", self.filter_cutoff_hz)

    @property
    def delay(self) -> float:
        """D = L T [s]: the forward integrator's and the hold's half ticks
        and L - 1 whole ticks of the delay line."""
        return self.loop_delay_ticks * self.update_period

    @property
    def filter_time_constant(self) -> float:
        """t_f [s] of the sensor's low-pass (0 without one)."""
        if self.filter_cutoff_hz is None:
            return 0.0
        return 1.0 / (2.0 * math.pi * self.filter_cutoff_hz)


def delayed_crossing_gain(k_env: float, model: PhaseLoopModel) -> float:
    """k1* [1/N] where G's phase crosses -pi (module docstring).

    The crossing w solves angle(k - m w^2 + j c w) + w D + atan(w t_f)
    - atan(w c_e / k_e) = pi / 2 (bisection: the left side grows with w),
    and k1* = w |k - m w^2 + j c w| |1 + j w t_f| / (v k_r |k_e + j c_e w|).
    inf at k_env = 0 (no environment, no loop).
    """
    k_e = finite("k_env", k_env)
    if k_e < 0.0:
        raise ValueError(f"k_env must be >= 0, got {k_env!r}")
    if k_e == 0.0:
        return math.inf
    m, k_r, c_e = model.mass, model.k_robot, model.c_env
    c = model.c_robot + c_e
    k = k_r + k_e
    D = model.delay
    t_f = model.filter_time_constant

    def phase(w):
        return (
            math.atan2(c * w, k - m * w * w)
            + w * D
            + math.atan(w * t_f)
            - math.atan2(c_e * w, k_e)
        )

    lo, hi = 0.0, 0.5 * math.pi / D
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if phase(mid) > 0.5 * math.pi else (mid, hi)
    w = 0.5 * (lo + hi)
    magnitude = abs(complex(k - m * w * w, c * w)) * abs(complex(1.0, w * t_f))
    return w * magnitude / (model.path_speed * k_r * abs(complex(k_e, c_e * w)))


def sampling_limit(loop_delay_ticks: int) -> float:
    """a_L = 2 sin(pi / (4 L - 2)): z^L - z^(L-1) + a is stable iff
    0 < a < a_L (2, 1, 0.618, 0.445 for L = 1..4)."""
    return 2.0 * math.sin(math.pi / (4 * loop_delay_ticks - 2))


def rigid_sampling_gain(model: PhaseLoopModel) -> float:
    """k1* [1/N] against a rigid environment: the tool stands still and the
    force sampled at t_k is k_r times the reference held over the tick
    before it, r_k = r_(k-1) - T v k1 k_r r_(k-1-L), so k1* = a_(L+1) /
    (T v k_r) (no filter)."""
    return sampling_limit(model.loop_delay_ticks + 1) / (
        model.update_period * model.path_speed * model.k_robot
    )

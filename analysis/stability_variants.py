r"""The loops of variants (a) and (c) against environment stiffness.

Section III ends: variant (b) "forms a feedback loop between the robot
controller and the environment" and "a similar issue is with algorithm a)
in the tangential direction of motion".  Variant (b) is analysed in
:mod:`kinrefine.analysis.stability`.  This module asks the same question,
the critical gain against k_env, of the loops of the compliant variants:

* **(a), tangent, eq (18): the phase loop.**  The Panda is stiff along the
  path's tangent (3000 N/m) and the measured wrench sets the speed,
  nu = k_1 F . t_p.  When the tool meets an obstacle *ahead* (a hole's
  bottom, a stop), the obstacle's reaction enters F . t_p and the loop
  closes: nu -> the CDMP's progress -> p_d -> impedance -> tool -> obstacle
  -> F -> nu.  The gain is k_1 [1/N].
* **(a) and (c), normal, eqs (21)/(24)-(25): the learning loop.**  The
  learner is driven by the pose displacement d = p - p_d (eq 21; its normal
  part, eq 24, in (c)).  Against an environment along the normal the
  displacement is the robot's compliance at work: d = -k_env / (k_env +
  k_robot) p_d statically.  The gain is K_l [-] (the scale of
  :func:`~kinrefine.systems.rls_learner.displacement_gain`).
* **(c), tangent, eq (23): the phase loop through the displacement.**  No
  F/T sensor: nu = k_3 d_p . t_p.  The loop is nu -> p_d -> the compliant
  robot (and the obstacle) -> p -> d = p - p_d -> nu.  The gain is k_3
  [1/m].

Model (per axis; the phase frozen for the learning loop as in
:mod:`kinrefine.analysis.admittance_loop`): the impedance controller of the
appendix (eqs 27-32, critically damped in task coordinates) makes the tool
obey m x'' = k_r (p_d - x) - c_r x' - k_e x - c_e x' with c_r = 2 sqrt(k_r
m), m the task inertia along the axis; p_d is held over the tick (ZOH);
the measured signal (F or d) reaches the update through
``sensor_delay_steps`` one-tick holds.  Along the tangent the CDMP is on
its demonstrated path, autonomous in scaled time, so nu changes its speed
at once: p_d advances by v nu T per tick (v the demonstrated speed,
eqs 1-2 and 5 scaled by nu), the linearisation about nu = 0 (the operator
holds the tool against the obstacle; the operator's constant push drops
out).  The learning loop's CDMP and learner are those of variant (b).

The derivations and results: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from kinrefine.analysis.admittance_loop import DEFAULT_RLS_GAIN
from kinrefine.analysis.stability import arm_on_environment, cdmp_blocks, zoh
from kinrefine.models.validation import as_array, finite, positive_finite
from kinrefine.systems.cdmp import DmpGains

LOOPS = ("phase_force", "phase_displacement", "displacement_learning")
"""The loop kinds: eq (18) phase loop (variant a, tangent), eq (23) phase
loop (variant c, tangent), eqs (21)/(24)-(25) learning loop (a and c,
normal)."""

GAIN_NAMES = {
    "phase_force": ("k_1", "1/N"),
    "phase_displacement": ("k_3", "1/m"),
    "displacement_learning": ("K_l", "-"),
}
"""The gain of each loop and its unit."""

PANDA_TASK_INERTIA = 4.5
"""Panda's translational task inertia at q_home with the peg [kg]: the zz
entry of Lambda = (J M^-1 J^T)^-1 (6-D task, rotations held by the
impedance); 3.7-10 kg along x, y, z."""

LWR4_TASK_INERTIA = 4.0
"""LWR 4's (with the pole gripper) at q_home, as :data:`PANDA_TASK_INERTIA`."""

DEMONSTRATION_SPEED = 0.1
"""Mean speed of the bundled demonstration (0.5 m in 5 s) [m/s]."""


@dataclass(frozen=True)
class CompliantLoopParams:
    """One axis of a compliant arm against an environment (module docstring).

    Attributes:
        loop: one of :data:`LOOPS`.
        k_env: environment stiffness [N/m]; 0 for free space.
        c_env: environment damping [N s/m].
        k_robot: impedance stiffness along the axis [N/m].
        mass: task inertia along the axis [kg]; c_r = 2 sqrt(k_robot mass).
        path_speed: demonstrated speed along the tangent, v [m/s].
        gains, tau, nu, rls_gain: the CDMP and learner, as
            :class:`~kinrefine.analysis.admittance_loop.AdmittanceLoopParams`.
        time_step: control period [s].
        sensor_delay_steps: ticks from the measurement to its use [-].
    """

    loop: str = "displacement_learning"
    k_env: float = 1e4
    c_env: float = 0.0
    k_robot: float = 500.0
    mass: float = PANDA_TASK_INERTIA
    path_speed: float = DEMONSTRATION_SPEED
    gains: DmpGains = field(default_factory=DmpGains)
    tau: float = 5.0
    nu: float = 1.0
    rls_gain: float = DEFAULT_RLS_GAIN
    time_step: float = 1e-3
    sensor_delay_steps: int = 1

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}, got {self.loop!r}")
        for name in ("k_env", "c_env"):
            if finite(name, getattr(self, name)) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("k_robot", "mass", "path_speed", "tau", "time_step"):
            positive_finite(name, getattr(self, name))
        finite("nu", self.nu)
        if not 0.0 < self.rls_gain <= 1.0:
            raise ValueError(f"rls_gain must be in (0, 1], got {self.rls_gain!r}")
        d = self.sensor_delay_steps
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"sensor_delay_steps must be an int >= 0, got {d!r}")

    @property
    def robot_damping(self) -> float:
        """c_r = 2 sqrt(k_robot mass) [N s/m]."""
        return 2.0 * math.sqrt(self.k_robot * self.mass)

    @property
    def cdmp_rate(self) -> float:
        """|nu| / tau [1/s]."""
        return abs(self.nu) / self.tau


PANDA_TANGENT = CompliantLoopParams(loop="phase_force", k_robot=3000.0)
"""Variant (a) along the tangent: the Panda at 3000 N/m (Section IV)."""
PANDA_NORMAL = CompliantLoopParams(loop="displacement_learning", k_robot=500.0)
"""Variant (a) along the normal: 500 N/m."""
LWR4_NORMAL = CompliantLoopParams(
    loop="displacement_learning", k_robot=500.0, mass=LWR4_TASK_INERTIA
)
"""Variant (c) along the normal: the LWR 4 at 500 N/m."""
LWR4_TANGENT = CompliantLoopParams(
    loop="phase_displacement", k_robot=500.0, mass=LWR4_TASK_INERTIA
)
"""Variant (c) along the tangent."""


def _arm(params: CompliantLoopParams):
    """ZOH (Phi, Gamma) of the arm against the environment, input p_d."""
    A, B = arm_on_environment(
        params.mass, params.k_robot, params.robot_damping, params.k_env, params.c_env
    )
    Phi, Gamma = zoh(A, B, params.time_step)
    return Phi, Gamma[:, 0]


def state_names(params: CompliantLoopParams) -> tuple:
    """Names of the states of :func:`discrete_model_parts`."""
    holds = tuple(f"hold_{i}" for i in range(params.sensor_delay_steps))
    if params.loop == "displacement_learning":
        return ("x", "x_dot", "p", "z", "f", *holds)
    return ("x", "x_dot", "p", *holds)


def discrete_model_parts(params: CompliantLoopParams):
    """(A_0, E): the loop's sampled map s_{k+1} = (A_0 + g E) s_k.

    The measured signal is y = C s: F = -k_e x - c_e x' (phase_force) or
    d = x - p (the others); the update adds g times its ``sensor_delay_steps``-
    old value to p (phase loops: times v T) or to f (learning: times rho).
    """
    Phi_m, Gamma_m = _arm(params)
    learning = params.loop == "displacement_learning"
    core = 5 if learning else 3
    d = params.sensor_delay_steps
    n = core + d
    A0 = np.zeros((n, n))
    A0[0:2, 0:2] = Phi_m
    A0[0:2, 2] = Gamma_m
    C = np.zeros(n)
    if params.loop == "phase_force":
        C[0:2] = (-params.k_env, -params.c_env)
    else:
        C[0], C[2] = 1.0, -1.0
    if learning:
        Phi_c, Gamma_c, _ = cdmp_blocks(params)
        A0[2:4, 2:4] = Phi_c
        A0[2:4, 4] = Gamma_c
        A0[4, 4] = 1.0
        target, scale = 4, params.rls_gain
    else:
        A0[2, 2] = 1.0
        target, scale = 2, params.path_speed * params.time_step
    E = np.zeros((n, n))
    if d == 0:
        E[target] = scale * C
    else:
        A0[core] = C
        for i in range(1, d):
            A0[core + i, core + i - 1] = 1.0
        E[target, core + d - 1] = scale
    return A0, E


def _has_neutral_mode(params: CompliantLoopParams) -> bool:
    """Free space with a displacement-driven loop: z = 1 for every gain.

    With nothing to push against, p_d = x = const (and any constant f) is
    an equilibrium: d = 0 and the update stops.  That eigenvalue is not
    the loop's; the radius is taken over the others.
    """
    return params.loop != "phase_force" and params.k_env == 0.0


def _radius(eigenvalues, neutral: bool) -> float:
    magnitudes = np.abs(eigenvalues)
    if neutral:
        structural = int(np.argmin(np.abs(eigenvalues - 1.0)))
        if abs(eigenvalues[structural] - 1.0) > 1e-8:
            raise RuntimeError("the free-space neutral mode z = 1 is missing")
        magnitudes = np.delete(magnitudes, structural)
    return float(np.max(magnitudes))


def spectral_radius(params: CompliantLoopParams, gain: float) -> float:
    """max |eig (A_0 + g E)|, the free-space neutral mode left out."""
    A0, E = discrete_model_parts(params)
    return _radius(np.linalg.eigvals(A0 + float(gain) * E), _has_neutral_mode(params))


def eigenvalue_locus(params: CompliantLoopParams, gains) -> np.ndarray:
    """Eigenvalues for each gain (len(gains), n), by decreasing modulus."""
    g = as_array("gains", gains, (None,))
    A0, E = discrete_model_parts(params)
    eigenvalues = np.linalg.eigvals(A0[None] + g[:, None, None] * E[None])
    order = np.argsort(-np.abs(eigenvalues), axis=1, kind="stable")
    return np.take_along_axis(eigenvalues, order, axis=1)


def stability_map(k_env_grid, gain_grid, params: CompliantLoopParams) -> np.ndarray:
    """Spectral radii over (k_env, g): (len(k_env_grid), len(gain_grid))."""
    k_env = as_array("k_env_grid", k_env_grid, (None,))
    g = as_array("gain_grid", gain_grid, (None,))
    radii = np.empty((k_env.size, g.size))
    for i, k in enumerate(k_env):
        point = replace(params, k_env=float(k))
        A0, E = discrete_model_parts(point)
        eigenvalues = np.linalg.eigvals(A0[None] + g[:, None, None] * E[None])
        neutral = _has_neutral_mode(point)
        radii[i] = [_radius(row, neutral) for row in eigenvalues]
    return radii


# --------------------------------------------------------- closed forms
def _delay(params: CompliantLoopParams, ticks: float) -> float:
    return (ticks + params.sensor_delay_steps) * params.time_step


def phase_force_routh(params: CompliantLoopParams) -> float:
    """(a) tangent, Routh: c k / (v k_r (m k_e - c c_e)) [1/N] (inf if none)."""
    c = params.robot_damping + params.c_env
    k = params.k_robot + params.k_env
    denominator = params.mass * params.k_env - c * params.c_env
    if denominator <= 0.0:
        return math.inf
    return c * k / (params.path_speed * params.k_robot * denominator)


def phase_force_closed_form(params: CompliantLoopParams) -> float:
    """(a) tangent with the loop delay D = (1 + d) T (c_e = 0 assumed).

    Solves c w tan(w D) = k - m w^2 for the crossing w in (0, pi / 2D) by
    bisection (the left side grows, the right falls) and returns
    c w^2 / (v k_r k_e cos(w D)).
    """
    if params.k_env == 0.0:
        return math.inf
    c = params.robot_damping
    k = params.k_robot + params.k_env
    m = params.mass
    D = _delay(params, 1.0)
    lo, hi = 0.0, 0.5 * math.pi / D
    for _ in range(200):
        w = 0.5 * (lo + hi)
        if c * w * math.tan(w * D) + m * w * w > k:
            hi = w
        else:
            lo = w
    w = 0.5 * (lo + hi)
    return (
        c
        * w
        * w
        / (params.path_speed * params.k_robot * params.k_env * math.cos(w * D))
    )


def _learning_scale(params: CompliantLoopParams) -> float:
    gains = params.gains
    return (
        gains.alpha_z**2
        * gains.beta_z
        * params.cdmp_rate
        * params.time_step
        / (params.rls_gain)
    )


def displacement_learning_routh(params: CompliantLoopParams) -> float:
    """(a)/(c) normal, Routh: alpha_z^2 beta_z |nu| T / (tau rho) (1 + k_r / k_e)."""
    if params.k_env == 0.0 or params.nu == 0.0:
        return math.inf
    return _learning_scale(params) * (1.0 + params.k_robot / params.k_env)


def displacement_learning_closed_form(params: CompliantLoopParams) -> float:
    """(a)/(c) normal with the delay term; the Routh bound where |eps| > 0.3."""
    routh = displacement_learning_routh(params)
    if not math.isfinite(routh):
        return routh
    c = params.robot_damping + params.c_env
    tau_m = c / (params.k_robot + params.k_env) - c / params.k_env
    w_c = math.sqrt(params.gains.alpha_z * params.gains.beta_z) * params.cdmp_rate
    eps = w_c * (_delay(params, 1.5) + tau_m)
    if abs(eps) > 0.3:
        return routh
    return routh * (1.0 - 2.0 * eps + 4.5 * eps * eps)


def sampling_limit(delay_steps: int) -> float:
    """a_d: the largest a with z^(d+1) - z^d + a stable (2, 1, 0.618, ...)."""
    if delay_steps == 0:
        return 2.0

    def stable(a):
        poly = np.zeros(delay_steps + 2)
        poly[0], poly[1], poly[-1] = 1.0, -1.0, a
        return np.max(np.abs(np.roots(poly))) < 1.0

    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def phase_displacement_closed_form(params: CompliantLoopParams) -> float:
    """(c) tangent: k_3* ~ a_d / (v T) [1/m], the sampling limit."""
    return sampling_limit(params.sensor_delay_steps) / (
        params.path_speed * params.time_step
    )


CLOSED_FORMS = {
    "phase_force": {"closed_form": phase_force_closed_form, "routh": phase_force_routh},
    "displacement_learning": {
        "closed_form": displacement_learning_closed_form,
        "routh": displacement_learning_routh,
    },
    "phase_displacement": {"closed_form": phase_displacement_closed_form},
}
"""Closed forms of each loop, by method name."""


def critical_gain(
    params: CompliantLoopParams, *, rtol: float = 1e-6, ceiling: float = 1e6
) -> float:
    """g* of the sampled model by bisection on the spectral radius.

    inf if the loop is still stable at ``ceiling`` times the closed form's
    value (free space, nu = 0 for the learning loop).
    """
    if params.loop == "displacement_learning" and params.nu == 0.0:
        return math.inf
    if params.loop == "phase_force" and params.k_env == 0.0:
        return math.inf
    A0, E = discrete_model_parts(params)
    neutral = _has_neutral_mode(params)

    def stable(g):
        return _radius(np.linalg.eigvals(A0 + g * E), neutral) < 1.0

    guess = CLOSED_FORMS[params.loop]["closed_form"](params)
    if not math.isfinite(guess):
        guess = CLOSED_FORMS["displacement_learning"]["closed_form"](
            replace(params, k_env=params.k_robot)
        )
    lo = 0.5 * guess
    while not stable(lo):
        lo *= 0.25
    hi = 2.0 * lo
    while stable(hi):
        lo, hi = hi, 4.0 * hi
        if lo > ceiling * guess:
            return math.inf
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def critical_gain_curve(
    k_env_grid, params: CompliantLoopParams, *, method: str = "analytic"
) -> np.ndarray:
    """g* for each k_env; ``method`` "analytic" or one of CLOSED_FORMS[loop]."""
    grid = as_array("k_env_grid", k_env_grid, (None,))
    if method == "analytic":
        solve = critical_gain
    elif method in CLOSED_FORMS[params.loop]:
        solve = CLOSED_FORMS[params.loop][method]
    else:
        choices = ["analytic", *CLOSED_FORMS[params.loop]]
        raise ValueError(f"method must be one of {choices}, got {method!r}")
    return np.array([solve(replace(params, k_env=float(k))) for k in grid])

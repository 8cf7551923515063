r"""The gain scheduler on the UR10 through a tenfold stiffening of the contact.

Issue 5, item 6: in variant (b) (eq 25 driven by the wrench displacement
d' of eq 22) the learning loop's critical gain K_l* falls like 1 / k_env
(:mod:`kinrefine.analysis.stability`), so a fixed K_l is either fast on a
soft contact and unstable on a stiff one, or safe everywhere and slow where
the contact is soft.  :class:`~kinrefine.systems.gain_scheduler.GainScheduler`
estimates k_env online from F and x and sets K_l = margin K_l*(k_env_hat).
This module runs the three gains through the same pass and compares them.

The diagram (:func:`make_scheduling_loop`): the UR10 loop of
:mod:`kinrefine.analysis.stability_multibody`, CDMP and learner along the
contact normal against the NormalSpringEnvironment, with a GainScheduler.
By default (``arm="station"``) the arm is the UR10 station's stiff arm
(:func:`~kinrefine.systems.stiff_arm.make_stiff_arm`, as in
``ur10-assembly``: differential IK, inverse dynamics at 20 Hz, torque
saturation, the wrist F/T sensor) and the scheduler reads what the station
measures: x = n . (p_WT - p_WS) from the TCP pose, F the wrist sensor's
reading along n, the learner's input.  ``arm="analysis"`` is the diagram
that is linearised, the scheduler reading the environment's exact x and F
(five times faster per tick)::

    TcpPose --p_WT--> n . (p - p_WS) --x--> GainScheduler <--F-- F/T along n
    ConstantVectorSource(nu) --> GainScheduler --K_l--> (SetGain, per tick)

The learner's K_l is a numeric parameter of its context (as the stack's
:class:`~kinrefine.systems.rls_learner.LearnerGain`): no port can write it,
so :func:`run_stiffness_jump` advances the Simulator one tick at a time and
copies the scheduler's K_l output into the learner with ``SetGain`` before
each tick's update.  The gain of tick k is the scheduler's output at t_k,
computed from the samples up to tick k - 1 (its state).

The pass (:class:`StiffnessJumpScenario`), like the reduced
:func:`~kinrefine.analysis.stability.simulate_stiffness_jump` but on the
multibody loop and from the operating point: the CDMP's goal lies
``penetration`` inside the surface of a soft environment (k_before) and
eq (25) moves the path out until F = 0.  At ``t_jump`` the environment
becomes k_after = 10 k_before and the goal steps ``penetration`` deeper:
the path runs into a stiffer part (the learner must undo a new press
against it).

Decisions: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
)

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.stability import settling_time
from kinrefine.analysis.stability_multibody import (
    ARMS,
    MultibodyLoop,
    add_multibody_admittance_loop,
    add_station_admittance_loop,
)
from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, save_figure
from kinrefine.models.environments import DEFAULT_STIFFNESS, effective_normal_stiffness
from kinrefine.models.validation import positive_finite
from kinrefine.systems.gain_scheduler import (
    GainScheduler,
    GainSchedulerParams,
    LoopModel,
)

GAIN_POLICIES = ("scheduled", "free_motion", "safe")
"""The gains of :func:`run_stiffness_jump` (module docstring)."""

HOUSING_STIFFNESS = effective_normal_stiffness(DEFAULT_STIFFNESS, DEFAULT_STIFFNESS)
"""k_env of ur10-assembly's part against the housing [N/m]: 5e4."""


@dataclass(frozen=True)
class StiffnessJumpScenario:
    """The pass of the module docstring.

    Attributes:
        k_before: environment stiffness before the jump [N/m].
        jump_factor: k_after / k_before [-].
        t_jump: time of the jump [s].
        duration: length of the pass [s].
        penetration: the goal's depth inside the surface, and its step at
            the jump [m].
        free_motion_stiffness: the environment the ``free_motion`` gain is
            tuned for [N/m] (the operator's hand).
        settle_fraction: |F| below this fraction of its peak counts as
            learned [-].
        log_period: logging period [s].
    """

    k_before: float = HOUSING_STIFFNESS / 10.0
    jump_factor: float = 10.0
    t_jump: float = 6.0
    duration: float = 12.0
    penetration: float = 1e-3
    free_motion_stiffness: float = 800.0
    settle_fraction: float = 0.1
    log_period: float = 1e-2

    def __post_init__(self):
        for name in (
            "k_before",
            "jump_factor",
            "t_jump",
            "duration",
            "penetration",
            "free_motion_stiffness",
            "settle_fraction",
            "log_period",
        ):
            positive_finite(name, getattr(self, name))
        if not self.t_jump + 4.0 <= self.duration:
            raise ValueError(
                "the pass must last at least 4 s after the jump (the growth "
                "criterion's 1 s windows must lie further apart than a stable "
                f"gain's ~2.6 s to settle), got t_jump {self.t_jump!r}, "
                f"duration {self.duration!r}"
            )

    @property
    def k_after(self) -> float:
        """Environment stiffness after the jump [N/m]."""
        return self.k_before * self.jump_factor


@dataclass(frozen=True)
class SchedulerRun:
    """One pass of :func:`run_stiffness_jump`.

    Attributes:
        policy: one of :data:`GAIN_POLICIES`.
        t: log times (K,) [s].
        F: force of the environment on the tool along the normal (K,) [N].
        K_l: the learner's gain at each log time (K,) [m/N].
        k_env: the true environment stiffness (K,) [N/m].
        k_env_hat: the scheduler's estimate (K,) [N/m] (it runs in every
            pass; only ``scheduled`` applies its gain).
        t_jump: time of the jump [s].
        stopped_at: time the controller first commanded more than an
            effort limit (the run stops there) [s], or None.
    """

    policy: str
    t: np.ndarray
    F: np.ndarray
    K_l: np.ndarray
    k_env: np.ndarray
    k_env_hat: np.ndarray
    t_jump: float
    stopped_at: float | None

    def settling_time(self, start: float, end: float, fraction: float) -> float:
        """Time after ``start`` until |F| stays below ``fraction`` of its
        peak on [start, end) [s]; inf if it does not within the window."""
        return settling_time(self.t, self.F, start, end, fraction)

    def residual(self, start: float, end: float) -> float:
        """max |F| over the last second of [start, end) over its peak there."""
        window = (self.t >= start) & (self.t < end)
        t, magnitude = self.t[window], np.abs(self.F[window])
        return float(magnitude[t >= end - 1.0].max() / magnitude.max())

    def growth(self) -> float:
        """The divergence criterion after the jump: max |F| over the last
        second of the stiff part (up to the stop) over that of its first
        second; inf if the run stopped within that first second."""
        end = self.t[-1] if self.stopped_at is None else self.stopped_at
        if end < self.t_jump + 1.0:
            return math.inf
        after = self.t >= self.t_jump
        t, magnitude = self.t[after], np.abs(self.F[after])
        early = magnitude[t < self.t_jump + 1.0].max()
        return float(magnitude[t >= end - 1.0].max() / early)

    @property
    def divergent(self) -> bool:
        """Stopped at an effort limit, or growing after the jump."""
        return self.stopped_at is not None or self.growth() > 1.0

    def metrics(self, scenario: StiffnessJumpScenario) -> dict:
        """The numbers of ``scheduler.json`` (:func:`scheduler_report`)."""
        soft = (0.0, scenario.t_jump)
        stiff = (scenario.t_jump, scenario.duration)
        settled = self.stopped_at is None
        soft_settling = self.settling_time(*soft, scenario.settle_fraction)
        return {
            "divergent": bool(self.divergent),
            "stopped_at": self.stopped_at,
            "growth_after_jump": _finite_or_none(self.growth()),
            "peak_force_after_jump": float(
                np.max(np.abs(self.F[self.t >= scenario.t_jump]))
            ),
            "soft_settling_time": _finite_or_none(soft_settling),
            "soft_residual": self.residual(*soft),
            "stiff_settling_time": _finite_or_none(
                self.settling_time(*stiff, scenario.settle_fraction)
                if settled
                else math.inf
            ),
            "K_l_soft": float(np.median(self.K_l[self.t < scenario.t_jump])),
            "K_l_stiff": float(self.K_l[-1]),
            "k_env_hat_before_jump": float(
                self.k_env_hat[self.t < scenario.t_jump][-1]
            ),
            "k_env_hat_end": float(self.k_env_hat[-1]),
        }


def _finite_or_none(value: float):
    return float(value) if math.isfinite(value) else None


def scheduler_params(loop: MultibodyLoop, margin: float = 0.1) -> GainSchedulerParams:
    """The scheduler for ``loop``: closed form (d) with the UR10's k_robot
    along n and its joint loop's omega_n, the rest the loop's parameters."""
    params = loop.params
    return GainSchedulerParams(
        margin=margin,
        model=LoopModel(
            k_robot=loop.robot_stiffness,
            omega_n=loop.handles.omega_n,
            gains=params.gains,
            tau=params.tau,
            rls_gain=params.rls_gain,
            time_step=params.time_step,
            sensor_delay_steps=params.sensor_delay_steps,
        ),
    )


def fixed_gains(
    loop: MultibodyLoop, scenario: StiffnessJumpScenario, margin: float = 0.1
) -> dict:
    """K_l [m/N] of the ``free_motion`` and ``safe`` policies: ``margin``
    below the UR10 loop's K_l* against the operator's hand and against
    k_after."""
    return {
        "free_motion": margin * loop.critical_gain(scenario.free_motion_stiffness),
        "safe": margin * loop.critical_gain(scenario.k_after),
    }


def make_scheduling_loop(
    loop: MultibodyLoop,
    scenario: StiffnessJumpScenario,
    scheduler: GainSchedulerParams,
    arm: str = "station",
):
    """The UR10 loop with a GainScheduler (module docstring).

    Args:
        loop: the analysis loop (its parameters and options are used).
        scenario: the pass (k_before is the environment's default).
        scheduler: the scheduler's parameters.
        arm: one of :data:`~kinrefine.analysis.stability_multibody.ARMS`.
            ``analysis``: the scheduler reads the environment's x and F
            (exact, same instant).  ``station``: it reads what the station
            measures, x = n . (p_WT - p_WS) from the TCP pose and F from
            the wrist sensor along n (the learner's input).

    Returns:
        (diagram, loop handles, the GainScheduler, {name: VectorLogSink}
        for ``F`` (the environment's), ``k_env_hat``).
    """
    builder = DiagramBuilder()
    params = replace(loop.params, k_env=scenario.k_before)
    options = loop.handles.options
    gain_scheduler = builder.AddNamedSystem(
        "gain_scheduler", GainScheduler(scheduler, params.time_step)
    )
    if arm == "analysis":
        handles = add_multibody_admittance_loop(builder, params, options)
        # x and F of the same instant, from the plant state through the
        # environment (the learner reads F a tick later).
        penetration = builder.AddNamedSystem(
            "penetration", MatrixGain(np.array([[1.0, 0.0]]))
        )
        builder.Connect(
            handles.environment.GetOutputPort("x"), penetration.get_input_port()
        )
        F_measured = handles.environment.GetOutputPort("F")
    elif arm == "station":
        handles = add_station_admittance_loop(builder, params, options)
        n_W = handles.n_W
        penetration = builder.AddNamedSystem(
            "penetration",
            AffineSystem(
                np.zeros((0, 0)),
                np.zeros((0, 3)),
                np.zeros(0),
                np.zeros((1, 0)),
                n_W[None, :],
                [-(n_W @ handles.p_WS)],
                0.0,
            ),
        )
        builder.Connect(handles.arm.p_WT_output(), penetration.get_input_port())
        F_measured = handles.normal_force.get_output_port()
    else:
        raise ValueError(f"arm must be one of {', '.join(ARMS)}, got {arm!r}")
    environment = handles.environment
    nu = builder.AddNamedSystem("nu", ConstantVectorSource([params.nu]))
    builder.Connect(penetration.get_output_port(), gain_scheduler.GetInputPort("x"))
    builder.Connect(F_measured, gain_scheduler.GetInputPort("F"))
    builder.Connect(nu.get_output_port(), gain_scheduler.GetInputPort("nu"))
    loggers = {
        "F": LogVectorOutput(
            environment.GetOutputPort("F"), builder, publish_period=scenario.log_period
        ),
        "k_env_hat": LogVectorOutput(
            gain_scheduler.GetOutputPort("k_env_hat"),
            builder,
            publish_period=scenario.log_period,
        ),
    }
    return builder.Build(), handles, gain_scheduler, loggers


def run_stiffness_jump(
    policy: str,
    scenario: StiffnessJumpScenario | None = None,
    *,
    loop: MultibodyLoop | None = None,
    scheduler: GainSchedulerParams | None = None,
    arm: str = "station",
) -> SchedulerRun:
    """One pass of the module docstring with the gain of ``policy``.

    Args:
        policy: one of :data:`GAIN_POLICIES`.
        scenario: the pass (defaults if None).
        loop: the UR10 loop (its linearisation gives the fixed gains; built
            with default parameters if None).
        scheduler: the scheduler (:func:`scheduler_params` of ``loop`` if None).
        arm: the arm simulated (:func:`make_scheduling_loop`).
    """
    if policy not in GAIN_POLICIES:
        raise ValueError(
            f"policy must be one of {', '.join(GAIN_POLICIES)}, got {policy!r}"
        )
    scenario = StiffnessJumpScenario() if scenario is None else scenario
    loop = MultibodyLoop(AdmittanceLoopParams()) if loop is None else loop
    scheduler = scheduler_params(loop) if scheduler is None else scheduler
    diagram, handles, gain_scheduler, loggers = make_scheduling_loop(
        loop, scenario, scheduler, arm
    )
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    learner, environment, cdmp = handles.learner, handles.environment, handles.cdmp
    learner_context = learner.GetMyMutableContextFromRoot(context)
    environment_context = environment.GetMyMutableContextFromRoot(context)
    cdmp.SetGoal(cdmp.GetMyMutableContextFromRoot(context), scenario.penetration)
    scheduler_context = gain_scheduler.GetMyContextFromRoot(context)
    K_port = gain_scheduler.GetOutputPort("K_l")
    controller = handles.controller
    controller_context = controller.GetMyContextFromRoot(context)
    plant = handles.plant
    effort_limits = np.array(
        [
            plant.get_joint_actuator(index).effort_limit()
            for index in plant.GetJointActuatorIndices()
        ]
    )
    scheduled = policy == "scheduled"
    if not scheduled:
        gain = fixed_gains(loop, scenario)[policy]
        learner.SetGain(learner_context, gain)
    T = loop.params.time_step
    # The scheduled gain changes every tick; a fixed one needs the Simulator
    # only at the jump and for the effort-limit check (every 10 ms).
    ticks_per_step = 1 if scheduled else 10
    check_every = 10
    steps = round(scenario.duration / T)
    jump_tick = round(scenario.t_jump / T)
    gains = np.empty(steps)
    stopped_at = None
    jumped = False
    simulator.Initialize()
    for tick in range(0, steps, ticks_per_step):
        if not jumped and tick >= jump_tick:
            jumped = True
            environment.SetContact(environment_context, scenario.k_after)
            cdmp.SetGoal(
                cdmp.GetMyMutableContextFromRoot(context), 2.0 * scenario.penetration
            )
        if scheduled:
            gain = K_port.Eval(scheduler_context)[0]
            learner.SetGain(learner_context, gain)
        gains[tick : tick + ticks_per_step] = gain
        if tick % check_every == 0:
            torque = controller.get_output_port_control().Eval(controller_context)
            if np.any(np.abs(torque) > effort_limits):
                stopped_at = tick * T
                break
        simulator.AdvanceTo((tick + ticks_per_step) * T)
    F_log = loggers["F"].FindLog(context)
    t = F_log.sample_times().copy()
    ticks = np.minimum(np.round(t / T).astype(int), steps - 1)
    return SchedulerRun(
        policy=policy,
        t=t,
        F=F_log.data()[0].copy(),
        K_l=gains[ticks],
        k_env=np.where(t < scenario.t_jump, scenario.k_before, scenario.k_after),
        k_env_hat=loggers["k_env_hat"].FindLog(context).data()[0].copy(),
        t_jump=scenario.t_jump,
        stopped_at=stopped_at,
    )


@dataclass(frozen=True)
class SchedulerDemo:
    """The three passes of :func:`run_scheduler_demo`.

    Attributes:
        scenario: the pass.
        arm: the arm simulated (:func:`make_scheduling_loop`).
        runs: {policy: :class:`SchedulerRun`}.
        fixed_gains: K_l of the fixed policies [m/N].
        critical_gains: the UR10 loop's K_l* at k_before, k_after and the
            free-motion stiffness [m/N].
    """

    scenario: StiffnessJumpScenario
    arm: str = "station"
    runs: dict = field(default_factory=dict)
    fixed_gains: dict = field(default_factory=dict)
    critical_gains: dict = field(default_factory=dict)


def run_scheduler_demo(
    scenario: StiffnessJumpScenario | None = None,
    *,
    loop: MultibodyLoop | None = None,
    arm: str = "station",
) -> SchedulerDemo:
    """Scheduled, free-motion and safe gains through the same pass."""
    scenario = StiffnessJumpScenario() if scenario is None else scenario
    loop = MultibodyLoop(AdmittanceLoopParams()) if loop is None else loop
    runs = {
        policy: run_stiffness_jump(policy, scenario, loop=loop, arm=arm)
        for policy in GAIN_POLICIES
    }
    return SchedulerDemo(
        scenario=scenario,
        arm=arm,
        runs=runs,
        fixed_gains=fixed_gains(loop, scenario),
        critical_gains={
            "k_before": loop.critical_gain(scenario.k_before),
            "k_after": loop.critical_gain(scenario.k_after),
            "free_motion": loop.critical_gain(scenario.free_motion_stiffness),
        },
    )


def scheduler_report(demo: SchedulerDemo) -> dict:
    """The content of ``scheduler.json``.

    Keys: ``scenario`` (the :class:`StiffnessJumpScenario` fields and
    ``k_after``), ``arm``, ``critical_gains`` and ``fixed_gains`` [m/N], and
    ``runs``: {policy: :meth:`SchedulerRun.metrics` (``divergent``,
    ``stopped_at`` [s] or null, ``growth_after_jump`` (the criterion, null
    if stopped within the first second), ``peak_force_after_jump`` [N],
    ``soft_settling_time`` and ``stiff_settling_time`` [s] (null: not
    within the part), ``soft_residual`` [-], ``K_l_soft`` (median) and
    ``K_l_stiff`` (last) [m/N], ``k_env_hat_before_jump`` and
    ``k_env_hat_end`` [N/m]) and the logs ``t`` [s], ``F`` [N], ``K_l``
    [m/N], ``k_env_hat`` [N/m]}.
    """
    scenario = demo.scenario
    runs = {}
    for policy, run in demo.runs.items():
        runs[policy] = {
            **run.metrics(scenario),
            "t": run.t.tolist(),
            "F": run.F.tolist(),
            "K_l": run.K_l.tolist(),
            "k_env_hat": run.k_env_hat.tolist(),
        }
    return {
        "scenario": {**asdict(scenario), "k_after": scenario.k_after},
        "arm": demo.arm,
        "critical_gains": demo.critical_gains,
        "fixed_gains": demo.fixed_gains,
        "runs": runs,
    }


def plot_scheduler_demo(report: dict, path_without_suffix):
    """|F|, K_l and k_env_hat against t for the three passes."""
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(DOUBLE_COLUMN_WIDTH, 5.0), sharex=True)
    t_jump = report["scenario"]["t_jump"]
    for policy, run in report["runs"].items():
        verdict = "divergent" if run["divergent"] else "stable"
        label = f"{policy} ({verdict})"
        axes[0].plot(run["t"], np.abs(run["F"]), linewidth=0.7, label=label)
        axes[1].plot(run["t"], run["K_l"], linewidth=0.9, label=policy)
        if policy == "scheduled":
            axes[2].plot(run["t"], run["k_env_hat"], linewidth=0.9, label="estimate")
    t = report["runs"]["scheduled"]["t"]
    true_k = [
        report["scenario"]["k_before"] if ti < t_jump else report["scenario"]["k_after"]
        for ti in t
    ]
    axes[2].plot(t, true_k, "k--", linewidth=0.7, label="true")
    # |F| on a log scale: the learned-away millinewtons beside the divergent
    # pass's hundreds of newtons.
    axes[0].set(ylabel="|F| [N]", yscale="log", ylim=(1e-3, 1e3))
    axes[1].set(ylabel=r"$K_l$ [m/N]", yscale="log")
    axes[2].set(ylabel=r"$k_\mathrm{env}$ [N/m]", yscale="log", xlabel="t [s]")
    for ax in axes:
        ax.axvline(t_jump, color="0.5", linewidth=0.6)
        ax.legend(fontsize="small", loc="best")
    scenario = report["scenario"]
    axes[0].set_title(
        f"UR10 loop ({report['arm']} arm), k_env {scenario['k_before']:.0e} -> "
        f"{scenario['k_after']:.0e} N/m at {t_jump:g} s"
    )
    return save_figure(figure, path_without_suffix)

"""The whole learning stack in one LeafSystem, for speed.

:class:`RefinementStack` runs, at each control tick, what the modular
diagram of :class:`~kinrefine.systems.cdmp_system.BidirectionalCdmp`,
:class:`~kinrefine.systems.frenet_serret.FrenetSerretFrame`,
:class:`~kinrefine.systems.phase_controller.PhaseController`,
:class:`~kinrefine.systems.displacements.Displacement` and
:class:`~kinrefine.systems.rls_learner.RlsLearner` runs, wired as in
:mod:`kinrefine.diagrams.point_refinement`, through the same pure functions
and in the same order, so that the two give the same trajectories to the
last bit (a test checks it).  In the modular diagram each Python system
costs the Simulator an update or output call per tick and every port value
a copy; the weights vector (2 (7 N + 7) values) travels from the learner to
the CDMP at every tick.  One system does the same work with one callback.
The modular systems stay what one reads, tests and rewires; this one is
what a long simulation or a sweep runs.

Order of one tick at t_k, all from the state at t_k (the modular diagram's
semantics, where the CDMP, the frame and the learner update simultaneously):

1. the CDMP's outputs (pose, nominal rates, direction, kernel vector);
2. the Frenet-Serret frame from the nominal rates and the stored frame,
   eq (32), and the tangents t_p, t_r (eqs 16-17);
3. nu from the wrench (eq 18) or the displacement (eq 23), held at 0 below
   the reversal threshold against the running direction;
4. the displacement d, d' or d'' (eqs 21, 22, 24);
5. the RLS update (eqs 25-26) of the learner's state;
6. the CDMP step with nu and the weights of the learner's state at t_k;
7. the stored frame.

Outputs are slices of the state or computed from it alone (no direct
feedthrough): ``nu``, ``d`` and ``fault`` are the values applied at the last
tick, one tick behind the modular systems' direct-feedthrough ports.

Two backends run the tick.  ``"python"`` calls the pure functions named
above: the reference, bit-identical to the modular diagram.  ``"numba"``
(the default when numba imports) runs the same arithmetic compiled, from
:mod:`kinrefine.systems.stack_kernel`, about six times faster per tick in a
Simulator (28 against 172 us at N = 50 on the 2-core machine); it matches the
Python backend to round-off (that module says where and why the last bits
differ), and the rare resynchronisation at a turn still runs in Python
(:meth:`RlsCore.update`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.systems import stack_kernel, station_backend
from kinrefine.systems.cdmp import IDX, STATE_SIZE, CartesianDmp, StepWeights
from kinrefine.systems.cdmp_system import DEFAULT_TIME_STEP
from kinrefine.systems.displacements import (
    PORT_SIZES,
    VARIANT_CALCS,
    VARIANT_INPUTS,
    VARIANTS,
    ZERO_DISPLACEMENT,
    checked_values,
)
from kinrefine.systems.frenet_serret import (
    DEFAULT_MIN_ANGULAR_SPEED,
    DEFAULT_MIN_NORMAL_ACCELERATION,
    DEFAULT_MIN_SPEED,
    WORLD_FRAME_COLUMNS,
    frame_columns,
    orientation_tangent_floats,
    validated_frame,
)
from kinrefine.systems.phase_controller import (
    MODE_INPUTS,
    MODES,
    PHASE_PARAMETER_NAMES,
    PhaseControllerParams,
    commanded_speed,
)
from kinrefine.systems.rls_learner import LearnerGain, RlsCore, RlsParams

PHASE_K1 = PHASE_PARAMETER_NAMES.index("k1")
PHASE_K2 = PHASE_PARAMETER_NAMES.index("k2")

BACKENDS = station_backend.BACKENDS
"""The ``backend`` names of :class:`RefinementStack` (the station systems')."""

EXTERNAL_INPUTS = ("F_T", "p_WT", "quaternion_WT")
"""The stack's possible inputs, the measured tool; each is declared only if
the phase mode or the displacement variant uses it."""


class RefinementStack(LearnerGain, LeafSystem):
    """CDMP, Frenet-Serret frame, phase controller, displacement and RLS.

    T is the measured tool frame, D the desired pose of the policy, F the
    Frenet-Serret frame, W the world.

    .. pydrake_system::

        name: RefinementStack
        input_ports:
        - F_T (phase mode wrench, or variant d_prime)
        - p_WT (phase mode displacement, or variant d, d_double_prime, d_normal)
        - quaternion_WT
        - K_l (gain_input only)
        output_ports:
        - cdmp_state
        - p_WD
        - quaternion_WD
        - V_WD
        - A_WD
        - R_WF
        - t_p
        - t_r
        - nu
        - d
        - progress
        - direction
        - weights
        - P_trace
        - resynchronisations
        - fault

    Ports (as those of the modular systems of the same names):
        F_T: wrench the operator applies to the tool (6,), [torque; force]
            about the tool origin, expressed in T [N m, N].
        p_WT, quaternion_WT: measured tool pose (3,), (4,).
        cdmp_state: the CDMP's state (34,), as BidirectionalCdmp's ``state``.
        p_WD, quaternion_WD, V_WD, A_WD: the desired motion (the CDMP's).
        R_WF, t_p, t_r: the Frenet-Serret frame and tangents (the frame's).
        nu: the scaling applied at the last tick (1,).
        d: the displacement of the last tick (6,).
        progress, direction: the CDMP's (1,) each.
        weights, P_trace, resynchronisations: the learner's.
        fault: 1.0 if the last tick's phase controller or displacement saw a
            non-finite or non-unit input (then nu = 0, d = 0), if the
            learner's update was refused by its divergence guard (weights
            or P non-finite, or a diagonal of P not positive) or by its
            envelope guard (the policy's rest position at the current phase
            taken farther than ``rls_params.envelope_m`` from the original
            policy's, :func:`~kinrefine.systems.rls_learner.leaves_envelope`):
            the last good weights are kept; or if the CDMP's step of finite
            inputs was not finite (the pose is held), else 0.0 (1,).

    Args:
        dmp: the policy to refine.
        phase_mode: "wrench" (eq 18) or "displacement" (eq 23).
        displacement: "d", "d_prime", "d_double_prime" or "d_normal"
            (:mod:`~kinrefine.systems.displacements`).
        phase_params: :class:`PhaseControllerParams` (defaults if None).
        gain_input: also declare the ``K_l`` input port, after the others
            (:class:`~kinrefine.systems.rls_learner.LearnerGain`): while it
            is connected, a system such as the gain scheduler sets K_l.
        rls_params: :class:`RlsParams`.
        time_step: the control period [s].
        min_speed, min_normal_acceleration, min_angular_speed, initial_frame:
            those of :class:`~kinrefine.systems.frenet_serret.FrenetSerretFrame`.
        backend: "numba" (compiled, :mod:`kinrefine.systems.stack_kernel`) or
            "python" (the reference functions); None takes
            :func:`~kinrefine.systems.station_backend.default_backend`, the
            one switch of the station systems too ("numba" if numba
            imports, else "python").  The first numba stack of a process
            loads the compiled kernels from numba's cache, or compiles them
            when there is none (see :func:`stack_kernel.warm_up`).
    """

    def __init__(
        self,
        dmp: CartesianDmp,
        *,
        phase_mode: str,
        displacement: str,
        rls_params: RlsParams,
        phase_params: PhaseControllerParams | None = None,
        time_step: float = DEFAULT_TIME_STEP,
        min_speed: float = DEFAULT_MIN_SPEED,
        min_normal_acceleration: float = DEFAULT_MIN_NORMAL_ACCELERATION,
        min_angular_speed: float = DEFAULT_MIN_ANGULAR_SPEED,
        initial_frame=None,
        backend: str | None = None,
        gain_input: bool = False,
    ):
        super().__init__()
        backend = station_backend.resolve_backend(backend)
        if not isinstance(dmp, CartesianDmp):
            raise ValueError(f"dmp must be a CartesianDmp, got {type(dmp).__name__}")
        if phase_mode not in MODES:
            raise ValueError(
                f"phase_mode must be one of {', '.join(MODES)}, got {phase_mode!r}"
            )
        if displacement not in VARIANTS:
            raise ValueError(
                f"displacement must be one of {', '.join(VARIANTS)}, "
                f"got {displacement!r}"
            )
        if phase_params is None:
            phase_params = PhaseControllerParams()
        for name, value in (
            ("min_speed", min_speed),
            ("min_normal_acceleration", min_normal_acceleration),
            ("min_angular_speed", min_angular_speed),
        ):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        self._dmp = dmp
        self._mode = phase_mode
        self._variant = displacement
        self._phase_params = phase_params
        self._time_step = float(time_step)
        self._thresholds = (float(min_speed), float(min_normal_acceleration))
        self._min_angular_speed = float(min_angular_speed)
        self._learner = RlsCore(dmp, rls_params, time_step)
        self._n = dmp.num_kernels
        self._half = 7 * self._n + 7

        self._phase_inputs = tuple(name for name, _ in MODE_INPUTS[phase_mode])
        self._displacement_inputs = VARIANT_INPUTS[displacement]
        self._phase_quaternions = _quaternion_slots(self._phase_inputs)
        self._displacement_quaternions = _quaternion_slots(self._displacement_inputs)
        used = set(self._phase_inputs) | set(self._displacement_inputs)
        self._inputs = {
            name: self.DeclareVectorInputPort(name, PORT_SIZES[name]).Eval
            for name in EXTERNAL_INPUTS
            if name in used
        }

        # State: [CDMP (34) | frame columns (9), defined flag | learner |
        # nu | d (6) | fault | last finite weights (2 (7 N + 7))].  A learner
        # that produced NaN must not move the robot: the CDMP steps with the
        # last finite weights of its direction, kept in the state.
        self._frame = slice(STATE_SIZE, STATE_SIZE + 10)
        start = self._frame.stop
        self._rls = slice(start, start + self._learner.size)
        self._nu_index = self._rls.stop
        self._d = slice(self._nu_index + 1, self._nu_index + 7)
        self._fault_index = self._d.stop
        self._last_finite = slice(
            self._fault_index + 1, self._fault_index + 1 + 2 * self._half
        )
        if initial_frame is None:
            frame = (*WORLD_FRAME_COLUMNS, 0.0)
        else:
            frame = (*validated_frame(initial_frame), 1.0)
        initial = np.concatenate(
            (
                dmp.initial_state(),
                frame,
                self._learner.initial_state(),
                np.zeros(8),
                dmp.weights_vector(),
            )
        )
        self.DeclareDiscreteState(initial)
        self._declare_gain(rls_params.K_l, gain_input)
        # eq (18)'s gains and limits are a numeric parameter too: a schedule
        # (systems.gain_scheduler.PhaseSchedule) lowers k1, k2 in contact
        # without rebuilding the stack.
        self._phase_parameter = self.DeclareNumericParameter(
            BasicVector(phase_params.as_array())
        )
        self._phase_cache = (self._phase_params.k1, self._phase_params.k2)
        self._backend = backend
        if backend == "numba":
            self._prepare_kernel(rls_params, phase_mode, displacement, initial)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step,
            offset_sec=0.0,
            update=self._update if backend == "python" else self._update_compiled,
        )
        state_only = {self.xd_ticket()}
        slices = {
            "cdmp_state": slice(0, STATE_SIZE),
            "p_WD": IDX.p,
            "quaternion_WD": IDX.q,
            "V_WD": IDX.V,
            "A_WD": IDX.A,
            "direction": slice(IDX.direction, IDX.direction + 1),
            "nu": slice(self._nu_index, self._nu_index + 1),
            "d": self._d,
            "weights": slice(
                self._rls.start, self._rls.start + self._learner.num_weights
            ),
            "fault": slice(self._fault_index, self._fault_index + 1),
        }
        for name, rows in slices.items():
            self.DeclareVectorOutputPort(
                name,
                rows.stop - rows.start,
                _slice_calc(rows),
                prerequisites_of_calc=state_only,
            )
        self._R_port = self.DeclareVectorOutputPort(
            "R_WF", 9, self._calc_R_WF, prerequisites_of_calc=state_only
        )
        self.DeclareVectorOutputPort(
            "t_p",
            3,
            lambda context, output: output.SetFromVector(
                self._R_port.Eval(context)[0:3]
            ),
            prerequisites_of_calc={self._R_port.cache_entry().ticket()},
        )
        self.DeclareVectorOutputPort(
            "t_r", 3, self._calc_t_r, prerequisites_of_calc=state_only
        )
        self.DeclareVectorOutputPort(
            "progress", 1, self._calc_progress, prerequisites_of_calc=state_only
        )
        self.DeclareVectorOutputPort(
            "P_trace",
            1,
            lambda context, output: output.SetAtIndex(
                0, self._learner.P_trace(self._learner_state(context))
            ),
            prerequisites_of_calc=state_only,
        )
        self.DeclareVectorOutputPort(
            "resynchronisations",
            1,
            lambda context, output: output.SetAtIndex(
                0, self._learner_state(context)[self._learner.count_index]
            ),
            prerequisites_of_calc=state_only,
        )

    # ------------------------------------------------------------ accessors
    @property
    def dmp(self) -> CartesianDmp:
        return self._dmp

    @property
    def time_step(self) -> float:
        return self._time_step

    @property
    def params(self) -> RlsParams:
        return self._learner.params

    @property
    def backend(self) -> str:
        """What runs the tick: "numba" or "python"."""
        return self._backend

    def SetPhaseGains(self, context, k1: float, k2: float) -> None:
        """Set eq (18)'s k1 [1/N] and k2 [1/(N m)] in ``context`` (>= 0)."""
        for name, value in (("k1", k1), ("k2", k2)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        values = context.get_mutable_numeric_parameter(self._phase_parameter)
        values.SetAtIndex(PHASE_K1, float(k1))
        values.SetAtIndex(PHASE_K2, float(k2))

    def GetPhaseGains(self, context) -> tuple[float, float]:
        """(k1, k2) of eq (18) in ``context``."""
        values = context.get_numeric_parameter(self._phase_parameter).value()
        return float(values[PHASE_K1]), float(values[PHASE_K2])

    def _phase_params_in(self, context) -> PhaseControllerParams:
        # The Python tick needs the dataclass; rebuild it only when a
        # schedule has changed the gains.
        gains = self.GetPhaseGains(context)
        if gains != self._phase_cache:
            self._phase_cache = gains
            self._phase_params_current = dataclasses.replace(
                self._phase_params, k1=gains[0], k2=gains[1]
            )
        return getattr(self, "_phase_params_current", self._phase_params)

    def refined_policy(self, context) -> CartesianDmp:
        """The refined policy in ``context`` (:meth:`RlsCore.refined_policy`)."""
        return self._learner.refined_policy(self._learner_state(context))

    def _learner_state(self, context):
        return context.get_discrete_state_vector().value()[self._rls]

    # ---------------------------------------------------------- the tick
    def _frame_from(self, x, stored):
        """(columns, defined, V_nominal) from a CDMP state and stored frame."""
        V, A = self._dmp.nominal_rates(x)
        columns, defined = frame_columns(
            V[3:].tolist(),
            A[3:].tolist(),
            float(x[IDX.direction]),
            stored[0:9].tolist() if stored[9] > 0.5 else None,
            *self._thresholds,
        )
        return columns, defined, V

    def _calc_R_WF(self, context, output):
        state = context.get_discrete_state_vector().value()
        if self._backend == "numba":
            stack_kernel.stored_frame(
                state, self._cdmp_params, self._frame_params, output.get_mutable_value()
            )
            return
        output.SetFromVector(self._frame_from(state, state[self._frame])[0])

    def _calc_t_r(self, context, output):
        state = context.get_discrete_state_vector().value()
        if self._backend == "numba":
            output.SetFromVector(
                stack_kernel.state_orientation_tangent(
                    state, self._cdmp_params, self._frame_params
                )
            )
            return
        V, _ = self._dmp.nominal_rates(state)
        output.SetFromVector(
            orientation_tangent_floats(
                V[0:3].tolist(), float(state[IDX.direction]), self._min_angular_speed
            )
        )

    def _calc_progress(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetAtIndex(0, self._dmp.progress(x[IDX.s], x[IDX.direction]))

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().value()
        new = discrete_state.get_mutable_vector().get_mutable_value()
        x = state[:STATE_SIZE]
        direction = float(x[IDX.direction])
        columns, defined, V = self._frame_from(x, state[self._frame])
        values = {
            "p_WD": x[IDX.p].tolist(),
            "quaternion_WD": x[IDX.q].tolist(),
            "t_p": list(columns[0:3]),
            "t_r": list(
                orientation_tangent_floats(
                    V[0:3].tolist(), direction, self._min_angular_speed
                )
            ),
        }
        for name, evaluate in self._inputs.items():
            values[name] = evaluate(context).tolist()

        phase_values = checked_values(
            [values[name] for name in self._phase_inputs], self._phase_quaternions
        )
        nu = commanded_speed(
            self._mode, phase_values, self._phase_params_in(context), direction
        )
        displacement_values = checked_values(
            [values[name] for name in self._displacement_inputs],
            self._displacement_quaternions,
        )
        d = (
            ZERO_DISPLACEMENT
            if displacement_values is None
            else VARIANT_CALCS[self._variant](displacement_values)
        )

        # The CDMP steps with the weights the learner held at t_k, of the
        # CDMP that runs after this tick (the step reads that one only).
        coming = direction if nu == 0.0 else (1.0 if nu > 0.0 else -1.0)
        half = self._rls.start + (0 if coming > 0.0 else self._half)
        kept = self._last_finite.start + (0 if coming > 0.0 else self._half)
        kept = slice(kept, kept + self._half)
        weights = StepWeights(state[half : half + self._half], self._n)
        if np.isfinite(weights._stacked_weights.sum() + sum(weights._goal)):
            new[kept] = state[half : half + self._half]
        else:
            weights = StepWeights(state[kept], self._n)
        refused = self._learner.update(
            new[self._rls],
            nu,
            direction,
            lambda: self._dmp.kernels.forcing_vector(x[IDX.s]),
            lambda: np.array(d),
            self.CurrentGain(context),
        )
        y = self._dmp.step(x, nu, self._time_step, (weights, weights))
        # A non-finite step of finite inputs holds the pose, flagged below.
        stepped = bool(np.all(np.isfinite(y)))
        if stepped:
            new[:STATE_SIZE] = y
        new[self._frame] = (*columns, 1.0 if defined else 0.0)
        new[self._nu_index] = nu
        new[self._d] = d
        new[self._fault_index] = (
            1.0
            if phase_values is None
            or displacement_values is None
            or refused
            or not stepped
            else 0.0
        )

    def _prepare_kernel(self, rls_params, phase_mode, displacement, initial):
        """The compiled tick's parameter arrays, and its first (compiling) call."""
        dmp = self._dmp
        self._cdmp_params = stack_kernel.cdmp_parameters(dmp)
        self._frame_params = stack_kernel.frame_parameters(
            self._thresholds[0], self._thresholds[1], self._min_angular_speed
        )
        unused = {"F_T": np.zeros(6), "p_WT": np.zeros(3), "quaternion_WT": np.zeros(4)}
        self._kernel_inputs = tuple(
            (name, self._inputs.get(name), unused[name]) for name in EXTERNAL_INPUTS
        )
        self._kernel_args = (
            dmp.kernels.c,
            np.array(dmp._neg_h),
            self._cdmp_params,
            self._frame_params,
        )
        # The phase parameters come from the context at each tick (read-only
        # there, as here: numba compiles one specialisation for both).
        phase = stack_kernel.phase_parameters(self._phase_params)
        phase.setflags(write=False)
        self._kernel_tail = (
            stack_kernel.rls_parameters(rls_params, dmp, self._time_step),
            stack_kernel.MODE_CODES[phase_mode],
            stack_kernel.VARIANT_CODES[displacement],
        )
        stack_kernel.warm_up(
            initial,
            initial[self._last_finite].reshape(2, self._half),
            np.asarray(rls_params.K_l),
            (*self._kernel_args, phase, *self._kernel_tail),
        )

    def _update_compiled(self, context, discrete_state):
        # Drake hands the update a copy of the current state: the kernel
        # works on it in place.
        new = discrete_state.get_mutable_vector().get_mutable_value()
        inputs = [
            unused if evaluate is None else evaluate(context)
            for _, evaluate, unused in self._kernel_inputs
        ]
        K_l = self.CurrentGain(context)
        # The last finite weights (row 0 forward, 1 reverse) are a view of
        # the new state, which the kernel updates in place.
        last_finite = new[self._last_finite].reshape(2, self._half)
        phase = context.get_numeric_parameter(self._phase_parameter).value()
        flag = stack_kernel.stack_tick(
            new,
            *inputs,
            K_l,
            last_finite,
            *self._kernel_args,
            phase,
            *self._kernel_tail,
        )
        if flag == stack_kernel.TICK_SWITCH:
            # A turn: the kernel left the learner's state as it was; the
            # reset and the resynchronisation run in Python.
            state = context.get_discrete_state_vector().value()
            self._learner.update(
                new[self._rls],
                float(new[self._nu_index]),
                float(state[IDX.direction]),
                lambda: self._dmp.kernels.forcing_vector(state[IDX.s]),
                lambda: new[self._d].copy(),
                K_l,
            )


def _quaternion_slots(names) -> tuple:
    return tuple(i for i, name in enumerate(names) if name.startswith("quaternion"))


def _slice_calc(rows):
    def calc(context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[rows])

    return calc


__all__ = ["BACKENDS", "EXTERNAL_INPUTS", "RefinementStack"]

"""The bidirectional CDMP as a Drake LeafSystem, stepped at a fixed period."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    LeafSystem,
    NumericParameterIndex,
    ValueProducer,
)

from kinrefine.systems.cdmp import (
    CONTROL_TIME_STEP,
    IDX,
    STATE_SIZE,
    CartesianDmp,
    max_step_nu,
    unpack_directional,
)

DEFAULT_TIME_STEP = CONTROL_TIME_STEP
"""Update period of :class:`BidirectionalCdmp` [s]: the robots' 1 kHz loop."""


class UnpackedWeights:
    """The (forward, reverse) CDMP pair for a weights vector, unpacked lazily.

    Each half is unpacked again only when it changed: while a learner
    refines one CDMP, the other stays as it is.  :class:`BidirectionalCdmp`
    keeps one in a cache entry of each Context (the unpacked pair of the
    weights its step uses), so no Context shares another's.

    Args:
        dmp: the policy whose layout (:meth:`CartesianDmp.weights_vector`)
            and start poses the vectors use; its weights are the initial pair.
    """

    def __init__(self, dmp: CartesianDmp):
        self._dmp = dmp
        self._key = dmp.weights_vector()
        self._pair = dmp.unpack_weights(self._key)
        self._limits = {}

    def get(self, weights) -> tuple:
        if np.array_equal(weights, self._key):
            return self._pair
        size = weights.size // 2
        pair = list(self._pair)
        templates = (self._dmp.forward, self._dmp.reverse)
        for half in (0, 1):
            rows = slice(half * size, (half + 1) * size)
            if not np.array_equal(weights[rows], self._key[rows]):
                pair[half] = unpack_directional(
                    weights[rows], self._dmp.num_kernels, templates[half]
                )
        self._pair = tuple(pair)
        self._key = np.array(weights, copy=True)
        self._limits = {}
        return self._pair

    @property
    def key(self) -> np.ndarray:
        """The weights vector of the current pair."""
        return self._key

    def nu_limit(self, dt: float) -> float:
        """The largest |nu| a step of ``dt`` takes stably with the current
        pair's speed profiles (:meth:`CartesianDmp.max_step_nu`)."""
        if dt not in self._limits:
            profile = max(float(np.max(dmp.w_nu)) for dmp in self._pair)
            self._limits[dt] = max_step_nu(self._dmp.gains, self._dmp.tau, dt, profile)
        return self._limits[dt]


class BidirectionalCdmp(LeafSystem):
    """A :class:`~kinrefine.systems.cdmp.CartesianDmp` stepped by Drake.

    Every ``time_step`` the system reads the commanded speed scaling nu and
    advances the active CDMP by one step of :meth:`CartesianDmp.step` (eqs
    (1)-(5), switching CDMP at every sign change of nu by eqs (12)-(15)).  The
    outputs are slices of the discrete state, so no output depends directly
    on an input: a phase controller may compute nu from these outputs
    without an algebraic loop.  D is the desired tool frame, W the world.

    .. pydrake_system::

        name: BidirectionalCdmp
        input_ports:
        - nu
        - weights (optional)
        output_ports:
        - p_WD
        - quaternion_WD
        - V_WD
        - A_WD
        - s
        - progress
        - direction
        - V_WD_nominal
        - A_WD_nominal
        - kernel_vector
        - state

    Ports:
        nu: commanded speed scaling (1,); > 0 forward, < 0 backward, 0 holds.
            A non-finite value is treated as 0 (hold), so a faulty upstream
            signal never moves the policy.
        weights: optional run-time parameters of both CDMPs, laid out as
            :meth:`CartesianDmp.weights_vector` (forward then reverse: W
            row-major, w_nu, g_p, g_o), size 2 (7 N + 7).  When connected it
            replaces the ``weights`` numeric parameter at every step: this is
            how a learner changes the policy while the simulation runs.
        p_WD: desired position (3,) [m].
        quaternion_WD: desired orientation (4,), unit quaternion (w, x, y, z).
        V_WD: desired spatial velocity (6,) [w_WD; v_WD] [rad/s, m/s], Drake's
            order.
        A_WD: desired spatial acceleration (6,) [alpha_WD; a_WD].
        s: phase of the active CDMP (1,).
        progress: position along the path (1,), 0 at the start, 1 at the end
            (t / tau of the forward CDMP).
        direction: +1 while the forward CDMP runs, -1 the reverse one (1,).
        V_WD_nominal, A_WD_nominal: the spatial velocity and acceleration the
            path has at nu = 1 in the direction of motion (6,) each: the
            path's geometry, defined while nu = 0 (the Frenet-Serret frame's
            input; see :meth:`CartesianDmp.nominal_rates`).
        kernel_vector: x(s) of eq (10) for the active CDMP (N,), the
            regressor of the recursive learner.
        state: the CDMP's state (34,), for logging (the discrete state also
            keeps the last finite weights after it).

    The state vector is laid out as :class:`~kinrefine.systems.cdmp.StateIndex`.
    """

    def __init__(self, dmp: CartesianDmp, time_step: float = DEFAULT_TIME_STEP):
        super().__init__()
        if not (isinstance(dmp, CartesianDmp)):
            raise ValueError(f"dmp must be a CartesianDmp, got {type(dmp).__name__}")
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ValueError(
                f"time_step must be a positive period [s], got {time_step!r}"
            )
        self._dmp = dmp
        self._time_step = float(time_step)
        weights = dmp.weights_vector()

        self._nu_port = self.DeclareVectorInputPort("nu", 1)
        self._weights_port = self.DeclareVectorInputPort("weights", weights.size)
        self._weights_parameter = self.DeclareNumericParameter(BasicVector(weights))
        # The state: the CDMP's (STATE_SIZE) then the last finite weights.
        # A learner that produced NaN must not move the robot: a non-finite
        # weights vector is ignored, and the step uses the last finite one.
        self.DeclareDiscreteState(np.concatenate((dmp.initial_state(), weights)))
        self._last_finite = slice(STATE_SIZE, STATE_SIZE + weights.size)
        self._unpacked = self.DeclareCacheEntry(
            description="the (forward, reverse) CDMPs of the weights in use",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(UnpackedWeights(dmp)),
                calc=self._calc_unpacked,
            ),
            prerequisites_of_calc={
                self._weights_port.ticket(),
                self.numeric_parameter_ticket(
                    NumericParameterIndex(self._weights_parameter)
                ),
                self.xd_ticket(),
            },
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self._update
        )
        state_only = {self.xd_ticket()}
        for name, rows in (
            ("state", slice(0, STATE_SIZE)),
            ("p_WD", IDX.p),
            ("quaternion_WD", IDX.q),
            ("V_WD", IDX.V),
            ("A_WD", IDX.A),
            ("s", slice(IDX.s, IDX.s + 1)),
            ("direction", slice(IDX.direction, IDX.direction + 1)),
        ):
            self.DeclareVectorOutputPort(
                name,
                rows.stop - rows.start,
                self._make_slice_calc(rows),
                prerequisites_of_calc=state_only,
            )
        self.DeclareVectorOutputPort(
            "progress", 1, self._calc_progress, prerequisites_of_calc=state_only
        )
        for name, which in (("V_WD_nominal", 0), ("A_WD_nominal", 1)):
            self.DeclareVectorOutputPort(
                name,
                6,
                self._make_nominal_calc(which),
                prerequisites_of_calc=state_only,
            )
        self.DeclareVectorOutputPort(
            "kernel_vector",
            dmp.num_kernels,
            self._calc_kernel_vector,
            prerequisites_of_calc=state_only,
        )

    @property
    def dmp(self) -> CartesianDmp:
        """The policy this system was built from (its default weights)."""
        return self._dmp

    @property
    def time_step(self) -> float:
        return self._time_step

    def get_nu_input_port(self):
        return self._nu_port

    def get_weights_input_port(self):
        return self._weights_port

    def SetWeights(self, context, weights) -> None:
        """Set the ``weights`` parameter of ``context`` (used while the
        ``weights`` input is not connected)."""
        weights = np.asarray(weights, dtype=float)
        self._dmp.unpack_weights(weights)  # validates the size
        if not np.all(np.isfinite(weights)):
            raise ValueError("weights must be finite")
        context.get_mutable_numeric_parameter(self._weights_parameter).set_value(
            weights
        )

    def _make_slice_calc(self, rows):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state_vector().value()[rows])

        return calc

    def _make_nominal_calc(self, which):
        def calc(context, output):
            x = context.get_discrete_state_vector().value()
            output.SetFromVector(self._dmp.nominal_rates(x)[which])

        return calc

    def _calc_progress(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetAtIndex(0, self._dmp.progress(x[IDX.s], x[IDX.direction]))

    def _calc_kernel_vector(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetFromVector(self._dmp.kernels.forcing_vector(x[IDX.s]))

    def _weights_in_use(self, context):
        """The input's (or the parameter's) weights when finite, else the
        last finite ones of the state."""
        if self._weights_port.HasValue(context):
            weights = self._weights_port.Eval(context)
        else:
            weights = context.get_numeric_parameter(self._weights_parameter).value()
        if np.all(np.isfinite(weights)):
            return weights
        return context.get_discrete_state_vector().value()[self._last_finite]

    def _calc_unpacked(self, context, value):
        value.get_mutable_value().get(self._weights_in_use(context))

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().value()
        x = state[:STATE_SIZE]
        nu = float(self._nu_port.Eval(context)[0])
        if not math.isfinite(nu):
            nu = 0.0
        unpacked = self._unpacked.Eval(context)
        pair = unpacked.get(self._weights_in_use(context))
        # A |nu| beyond what the step integrates stably (nu dt nu_profile
        # |lambda| / tau <= 1, CartesianDmp.check_step) is held at that
        # bound: a large finite nu moves the policy at its fastest stable
        # pace instead of blowing the state up (and 1/|q| up with it).
        limit = unpacked.nu_limit(self._time_step)
        if abs(nu) > limit:
            nu = math.copysign(limit, nu)
        new = discrete_state.get_mutable_vector().get_mutable_value()
        new[:STATE_SIZE] = self._dmp.step(x, nu, self._time_step, pair)
        new[self._last_finite] = unpacked.key


__all__ = ["DEFAULT_TIME_STEP", "STATE_SIZE", "BidirectionalCdmp", "UnpackedWeights"]

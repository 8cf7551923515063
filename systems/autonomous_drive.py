"""Autonomous execution of a refinable policy, with a contact-force guard.

The :class:`~kinrefine.systems.refinement_stack.RefinementStack` in the
wrench mode has no speed input: nu comes from the operator's wrench through
eq (18), nu = k1 S(F . t_p) + k2 S(M . t_r), S the soft deadband of
:mod:`kinrefine.systems.phase_controller`.  To let the robot execute the
policy on its own (before refinement, and the final replay), this system
adds to the operator's wrench the push along t_p that eq (18) maps onto the
commanded nu_cmd:

    f_W = (|nu_cmd| / k1 + force_deadband) sign(nu_cmd) t_p,

exact while the operator does not touch the tool (eq 18 is linear beyond
the deadband), so the stack is not altered and one CDMP runs throughout: the
robot stops where the guard trips and the operator takes over from exactly
that state.  The push is a command, not a force on the robot: it reaches the
stack only, never the plant.  While nu_cmd is not 0 the caller should set
the learner's gain to zero (autonomous execution must not learn).

The guard (the Panda's collision reflex that stops the robot in the paper's
experiment, Section IV): at every tick, while nu_cmd is not 0, if the
magnitude of the force of the wrist sensor's reading exceeds
``force_limit`` the guard trips and latches; from the next tick the push is
zero, so nu = 0 and the policy holds its pose (the operator's wrench still
passes through).  :meth:`Rearm` clears it.

.. pydrake_system::

    name: AutonomousDrive
    input_ports:
    - wrench_T
    - quaternion_WT
    - t_p
    - F_S
    output_ports:
    - F_T
    - tripped
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.models.validation import finite, positive_finite
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.station_backend import kernels, resolve_backend


def virtual_push(nu_cmd: float, t_p, params: PhaseControllerParams) -> np.ndarray:
    """The force f_W (3,) along t_p that eq (18) maps onto nu_cmd [N].

    Args:
        nu_cmd: the commanded speed scaling, |nu_cmd| <= nu_max.
        t_p: (3,) unit translational tangent of the running path.
        params: the stack's phase-controller gains (k1 > 0).
    """
    if nu_cmd == 0.0:
        return np.zeros(3)
    magnitude = abs(nu_cmd) / params.k1 + params.force_deadband
    return math.copysign(magnitude, nu_cmd) * np.asarray(t_p, dtype=float)


class AutonomousDrive(LeafSystem):
    """The operator's wrench plus the push that runs the policy at nu_cmd.

    Ports:
        wrench_T: the operator's wrench on the tool [torque; force] about T,
            in T (6,) [N m, N] (HumanOperator's ``wrench_T``).
        quaternion_WT: the measured tool orientation (4,).
        t_p: the stack's translational tangent (3,).
        F_S: the wrist sensor's reading [torque; force] (6,) [N m, N]; only
            the force's magnitude is used.
        F_T: ``wrench_T`` plus the push of nu_cmd, in T (6,): connect it to
            the stack's ``F_T``.
        tripped: 1.0 once the guard tripped (latched), else 0.0 (1,).

    Args:
        phase_params: the stack's :class:`PhaseControllerParams`.
        force_limit: the guard's limit on |f| of F_S [N], > 0.
        time_step: period of the guard's check [s].
        nu_cmd: initial commanded scaling (a numeric parameter,
            :meth:`SetSpeed`).
        backend: who runs ``F_T``'s arithmetic,
            :func:`~kinrefine.systems.station_kernels.drive_wrench`: "numba"
            (compiled) or "python" (its interpreted copy); None takes
            :func:`~kinrefine.systems.station_backend.default_backend`.
    """

    def __init__(
        self,
        phase_params: PhaseControllerParams,
        *,
        force_limit: float,
        time_step: float,
        nu_cmd: float = 0.0,
        backend: str | None = None,
    ):
        super().__init__()
        self._backend = resolve_backend(backend)
        self._kernels = kernels(self._backend)
        if not isinstance(phase_params, PhaseControllerParams):
            raise ValueError(
                "phase_params must be a PhaseControllerParams, got "
                f"{type(phase_params).__name__}"
            )
        if not phase_params.k1 > 0.0:
            raise ValueError("phase_params.k1 must be positive to drive the policy")
        self._params = phase_params
        self._limit = positive_finite("force_limit [N]", force_limit)
        self._check_speed(nu_cmd)
        self._wrench = self.DeclareVectorInputPort("wrench_T", 6)
        self._q = self.DeclareVectorInputPort("quaternion_WT", 4)
        self._t_p = self.DeclareVectorInputPort("t_p", 3)
        self._F_S = self.DeclareVectorInputPort("F_S", 6)
        self._nu = self.DeclareNumericParameter(BasicVector([float(nu_cmd)]))
        self._tripped = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=positive_finite("time_step [s]", time_step),
            offset_sec=0.0,
            update=self._update,
        )
        if self._backend == "numba":
            self._kernels.warm_up()
        self.DeclareVectorOutputPort("F_T", 6, self._calc_F_T)
        self.DeclareVectorOutputPort(
            "tripped",
            1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._tripped).value()
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )

    @property
    def backend(self) -> str:
        """What computes ``F_T``: "numba" or "python"."""
        return self._backend

    @property
    def force_limit(self) -> float:
        return self._limit

    def _check_speed(self, nu_cmd):
        nu_cmd = finite("nu_cmd", nu_cmd)
        if abs(nu_cmd) > self._params.nu_max:
            raise ValueError(
                f"|nu_cmd| must not exceed nu_max = {self._params.nu_max}, "
                f"got {nu_cmd!r}"
            )
        return nu_cmd

    def SetSpeed(self, context, nu_cmd: float) -> None:
        """Command nu_cmd (0: the operator alone sets nu)."""
        context.get_mutable_numeric_parameter(int(self._nu)).SetAtIndex(
            0, self._check_speed(nu_cmd)
        )

    def GetSpeed(self, context) -> float:
        return float(context.get_numeric_parameter(int(self._nu)).GetAtIndex(0))

    def Rearm(self, context) -> None:
        """Clear a tripped guard."""
        context.get_mutable_discrete_state(self._tripped).SetAtIndex(0, 0.0)

    def _speed(self, context):
        if context.get_discrete_state(self._tripped).GetAtIndex(0) > 0.5:
            return 0.0
        return self.GetSpeed(context)

    def _calc_F_T(self, context, output):
        nu_cmd = self._speed(context)
        q_WT = t_p = _UNUSED
        if nu_cmd != 0.0:
            q_WT, t_p = self._q.Eval(context), self._t_p.Eval(context)
        self._kernels.drive_wrench(
            self._wrench.Eval(context),
            nu_cmd,
            q_WT,
            t_p,
            self._params.k1,
            self._params.force_deadband,
            output.get_mutable_value(),
        )

    def _update(self, context, discrete_state):
        if self._speed(context) == 0.0:
            return
        fx, fy, fz = self._F_S.Eval(context)[3:].tolist()
        if math.sqrt(fx * fx + fy * fy + fz * fz) > self._limit:
            discrete_state.get_mutable_vector(self._tripped).SetAtIndex(0, 1.0)


_UNUSED = np.array((1.0, 0.0, 0.0, 0.0))


__all__ = ["AutonomousDrive", "virtual_push"]

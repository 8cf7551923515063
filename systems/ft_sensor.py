"""A wrist force/torque sensor read from the weld between flange and tool.

A MultibodyPlant reports, per joint, the wrench the parent body applies on
the child at the joint's child frame, expressed in it
(``get_reaction_forces_output_port()``).  For the weld of a tool
(:func:`kinrefine.models.tools.add_tool`) that frame is the sensor frame S,
and the parent is the flange: the reaction is the load the *arm* applies to
the *tool*.  A real sensor reports the opposite, the load the tool applies
to the sensor:

    F_S = -F_reaction = [tau; f],  about S's origin, expressed in S.

So a tool hanging at rest reads its own weight, f = m g_S (pointing down in
the world) and tau = p_SCm x m g_S; a hand pushing the still tool with a
force f_ext reads +f_ext (plus the weight).

The reading then passes through what a real sensor does to it, in order:
constant bias, additive white Gaussian noise, a first-order low-pass, and
optional tool-load ("gravity") compensation, which subtracts the tool's
weight wrench computed from its mass, centre of mass and the current pose
of S.  The sensor samples at a fixed period (zero-order hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.models.validation import as_array, finite, positive_finite
from kinrefine.systems.station_backend import kernels, resolve_backend


@dataclass(frozen=True)
class FtSensorOptions:
    """Imperfections and processing of the simulated sensor.

    Attributes:
        period: sample period [s] (1 kHz by default, like an ATI Net F/T).
        noise_std: (6,) standard deviation of the additive Gaussian noise on
            [tau; f] [N m, N]; zeros for none.
        seed: seed of the noise; equal seeds give equal noise sequences.
        bias: (6,) constant offset added to [tau; f] [N m, N].
        cutoff_hz: -3 dB cutoff of a first-order low-pass [Hz]; None for
            none.  Time constant 1 / (2 pi cutoff).
        gravity_compensation: subtract the tool's weight wrench (needs the
            ``body_poses`` input).
    """

    period: float = 1e-3
    noise_std: tuple = (0.0,) * 6
    seed: int = 0
    bias: tuple = (0.0,) * 6
    cutoff_hz: float | None = None
    gravity_compensation: bool = False

    def __post_init__(self):
        positive_finite("period", self.period)
        noise = as_array("noise_std", self.noise_std, (6,))
        if np.any(noise < 0.0):
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std!r}")
        object.__setattr__(self, "noise_std", tuple(noise.tolist()))
        bias = as_array("bias", self.bias, (6,))
        object.__setattr__(self, "bias", tuple(bias.tolist()))
        if self.cutoff_hz is not None:
            positive_finite("cutoff_hz", self.cutoff_hz)
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or self.seed < 0
        ):
            raise ValueError(f"seed must be a non-negative int, got {self.seed!r}")

    def smoothing(self) -> float:
        """Gain a of the low-pass y <- y + a (x - y), exact for a step."""
        if self.cutoff_hz is None:
            return 1.0
        return 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * self.period)


def tool_weight_wrench(mass, p_SCm, R_WS, gravity_W) -> np.ndarray:
    """[tau; f] (6,) the tool's weight applies at S, about So, in S."""
    f_S = mass * (R_WS.T @ np.asarray(gravity_W, dtype=float))
    return np.concatenate((np.cross(np.asarray(p_SCm, dtype=float), f_S), f_S))


class WristForceTorqueSensor(LeafSystem):
    """The wrench a tool applies to the wrist sensor, as a real sensor reads it.

    .. pydrake_system::

        name: WristForceTorqueSensor
        input_ports:
        - reaction_forces
        - body_poses (optional)
        output_ports:
        - F_S
        - fault

    Ports:
        reaction_forces: the plant's reaction forces (list of SpatialForce
            by joint index).
        body_poses: the plant's body poses (list of RigidTransform by body
            index); read only with gravity compensation.
        F_S: [tau; f] (6,) [N m, N], the load the tool applies to the sensor
            about S's origin, in S (sign: see the module docstring).
        fault: 1.0 while the latest sample was non-finite (then F_S holds
            the last finite reading), else 0.0.  Not latched.

    The first sample initialises the low-pass (no start-up transient from
    zero); before it, F_S is zero.  Samples are taken at t = period,
    2 period, ...: with sampled plant output ports the reaction at t = 0
    is zero, not yet the tool's weight.
    """

    def __init__(
        self,
        *,
        weld_joint_index,
        options: FtSensorOptions = FtSensorOptions(),
        tool_body_index=None,
        tool_mass: float = 0.0,
        p_SCm=(0.0, 0.0, 0.0),
        gravity_W=(0.0, 0.0, -9.81),
        backend: str | None = None,
    ):
        """
        Args:
            weld_joint_index: the weld between flange and tool.
            options: the sensor's imperfections and processing.
            tool_body_index, tool_mass, p_SCm, gravity_W: the tool load
                compensated with ``options.gravity_compensation``.
            backend: who runs the sample's arithmetic,
                :func:`~kinrefine.systems.station_kernels.sensor_update`:
                "numba" (compiled) or "python" (its interpreted copy); None
                takes :func:`~kinrefine.systems.station_backend.default_backend`.
        """
        super().__init__()
        self._backend = resolve_backend(backend)
        self._kernels = kernels(self._backend)
        self._joint = int(weld_joint_index)
        self._options = options
        self._alpha = options.smoothing()
        self._noise_std = np.array(options.noise_std)
        self._bias_floats = tuple(options.bias)
        self._has_noise = bool(np.any(self._noise_std > 0.0))
        self._philox = np.random.Philox(key=options.seed)
        self._philox_key = self._philox.state["state"]["key"]
        self._noise = np.random.Generator(self._philox)
        self._mass = finite("tool_mass", tool_mass)
        self._p_SCm_floats = tuple(as_array("p_SCm", p_SCm, (3,)).tolist())
        self._g_W = as_array("gravity_W", gravity_W, (3,))
        if options.gravity_compensation and tool_body_index is None:
            raise ValueError(
                "gravity_compensation needs tool_body_index (the tool body whose "
                "frame is S) and the body_poses input"
            )
        self._body = None if tool_body_index is None else int(tool_body_index)
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()])
        )
        self._poses = None
        if options.gravity_compensation:
            self._poses = self.DeclareAbstractInputPort(
                "body_poses", AbstractValue.Make([RigidTransform()])
            )
        # State: low-pass y (6), held output (6), fault, sample count.
        self._state = self.DeclareDiscreteState(BasicVector(np.zeros(14)))
        # R_WS (9), g_W (3), p_SCm (3), mass: the compensation's inputs.
        self._weight_inputs = np.zeros(16)
        self._weight_inputs[9:12] = self._g_W
        self._weight_inputs[12:15] = self._p_SCm_floats
        self._weight_inputs[15] = self._mass
        self._bias = np.array(self._bias_floats)
        self._no_noise = np.zeros(6)
        if self._backend == "numba":
            self._kernels.warm_up()
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=options.period, offset_sec=options.period, update=self._update
        )
        self.DeclareVectorOutputPort(
            "F_S",
            6,
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).value()[6:12]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "fault",
            1,
            lambda context, out: out.SetAtIndex(
                0, context.get_discrete_state(self._state).value()[12]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )

    @property
    def backend(self) -> str:
        """What computes the samples: "numba" or "python"."""
        return self._backend

    @property
    def period(self) -> float:
        """Sample period [s]."""
        return self._options.period

    @classmethod
    def ForTool(cls, tool, options: FtSensorOptions = FtSensorOptions(), **kwargs):
        """A sensor at ``tool``'s weld, compensating its mass and centre of mass."""
        return cls(
            weld_joint_index=tool.weld_joint_index,
            options=options,
            tool_body_index=tool.body.index(),
            tool_mass=tool.mass,
            p_SCm=tool.p_SCm,
            **kwargs,
        )

    def _update(self, context, discrete_state):
        # Drake hands the update a copy of the current state: the kernel
        # works on it in place.
        x = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        reaction = self._reaction.Eval(context)[self._joint].get_coeffs()
        noise = self._sample_noise(x[13]) if self._has_noise else self._no_noise
        compensate = self._poses is not None
        if compensate:
            R_WS = self._poses.Eval(context)[self._body].rotation().matrix()
            self._weight_inputs[0:9] = R_WS.ravel()
        self._kernels.sensor_update(
            x,
            reaction,
            self._bias,
            noise,
            self._has_noise,
            self._weight_inputs,
            compensate,
            self._alpha,
        )

    def _sample_noise(self, count):
        """The noise of sample ``count``: a counter-based generator, so the
        noise of sample k depends only on (seed, k) and runs are
        reproducible whatever else is simulated.  Setting the counter of one
        Philox gives the numbers of a new Philox(key=seed, counter=k) at a
        quarter of its cost."""
        self._philox.state = {
            "bit_generator": "Philox",
            "state": {
                "counter": np.array((int(count), 0, 0, 0), dtype=np.uint64),
                "key": self._philox_key,
            },
            "buffer": np.zeros(4, dtype=np.uint64),
            "buffer_pos": 4,
            "has_uint32": 0,
            "uinteger": 0,
        }
        return self._noise_std * self._noise.standard_normal(6)

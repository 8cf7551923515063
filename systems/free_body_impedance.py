"""A Cartesian impedance along the Frenet-Serret frame, for a free tool body.

The robot-free refinement loop holds a rigid tool, a free body of a
MultibodyPlant, with the impedance the paper gives its robots (Appendix,
eqs 30-32), written for a body of mass m and rotational inertia I_T:

    F = K_p (p_WD - p_WT) + D_p (v_WD - v_WT) + m (a_WD - g_W),
    M = K_q 2 log(q_WD * conj(q_WT)) + D_q (w_WD - w_WT) + I_W alpha_WD
        + w_WT x I_W w_WT,

with K_p = R_WF K_p' R_WF^T and K_q = R_WF K_q' R_WF^T (eq 32), K' diagonal in
the Frenet-Serret axes (tangent, normal, binormal).  Stiffnesses are physical
(N/m, N m/rad of rotation vector); the damping is critical per axis,
D = 2 sqrt(K' m) and D_q = 2 sqrt(K_q' I) (docs/method.md, slip 4: the paper's
D = 2 sqrt(K) assumes unit inertia, and its D_q = 2 sqrt(K_p) is a typo).
The feed-forward terms make the tool track the desired motion exactly when
nothing pushes it, so a force displaces it by K^-1 F in steady state: the
compliance the operator feels.  No external-force compensation is applied
here: the operator's force is what displaces the tool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.models.quaternions import quat_log_relative


@dataclass(frozen=True)
class ImpedanceGains:
    """Diagonal stiffness along (tangent, normal, binormal) of the FS frame.

    Attributes:
        translational: K_p' (3,) [N/m].
        rotational: K_q' (3,) [N m/rad].
    """

    translational: tuple = (3000.0, 500.0, 500.0)
    rotational: tuple = (30.0, 10.0, 10.0)

    def __post_init__(self):
        for name in ("translational", "rotational"):
            value = np.asarray(getattr(self, name), dtype=float)
            if (
                value.shape != (3,)
                or not np.all(np.isfinite(value))
                or np.any(value <= 0)
            ):
                given = getattr(self, name)
                raise ValueError(
                    f"{name} stiffness must be 3 positive numbers, got {given!r}"
                )
            object.__setattr__(self, name, tuple(value.tolist()))

    def as_vector(self) -> np.ndarray:
        return np.array((*self.translational, *self.rotational))


def impedance_wrench(
    p_WT, q_WT, V_WT, p_WD, q_WD, V_WD, A_WD, R_WF, stiffness, mass, I_T, g_W
):
    """The wrench [M; F] (6,) on the tool, about its origin, in the world frame.

    Args:
        p_WT, q_WT, V_WT: measured tool position, quaternion, [w; v].
        p_WD, q_WD, V_WD, A_WD: desired pose, [w; v], [alpha; a].
        R_WF: (3, 3) Frenet-Serret frame [t n b].
        stiffness: (6,) K_p' then K_q' along t, n, b.
        mass: tool mass [kg]; I_T: (3, 3) rotational inertia about the tool
            origin in the tool frame [kg m^2]; g_W: gravity (3,) [m/s^2].
    """
    R_WT = _rotation_matrix(q_WT)
    I_W = R_WT @ I_T @ R_WT.T
    # Errors in the FS axes, and the inertia about each FS axis for
    # critically damped rotation per axis.
    R_FW = R_WF.T
    e_p = R_FW @ (p_WD - p_WT)
    e_v = R_FW @ (V_WD[3:] - V_WT[3:])
    e_q = R_FW @ (2.0 * np.array(quat_log_relative(q_WD, q_WT)))
    e_w = R_FW @ (V_WD[:3] - V_WT[:3])
    inertia_F = np.einsum("ji,jk,ki->i", R_WF, I_W, R_WF)
    kp = stiffness[:3]
    kq = stiffness[3:]
    force = R_WF @ (kp * e_p + 2.0 * np.sqrt(kp * mass) * e_v) + mass * (A_WD[3:] - g_W)
    w = V_WT[:3]
    Iw = I_W @ w
    gyroscopic = (
        w[1] * Iw[2] - w[2] * Iw[1],
        w[2] * Iw[0] - w[0] * Iw[2],
        w[0] * Iw[1] - w[1] * Iw[0],
    )
    torque = (
        R_WF @ (kq * e_q + 2.0 * np.sqrt(kq * inertia_F) * e_w)
        + I_W @ A_WD[:3]
        + gyroscopic
    )
    return np.concatenate((torque, force))


def _rotation_matrix(q):
    w, x, y, z = q
    return np.array(
        (
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        )
    )


class FreeBodyImpedance(LeafSystem):
    """FS-aligned Cartesian impedance for a free tool body (eqs 30-32).

    .. pydrake_system::

        name: FreeBodyImpedance
        input_ports:
        - p_WT
        - quaternion_WT
        - V_WT
        - p_WD
        - quaternion_WD
        - V_WD
        - A_WD
        - R_WF
        output_ports:
        - wrench_W

    Ports:
        p_WT, quaternion_WT, V_WT: measured tool pose and [w; v].
        p_WD, quaternion_WD, V_WD, A_WD: desired motion from the CDMP.
        R_WF: Frenet-Serret frame (9,), columns t, n, b.
        wrench_W: [torque; force] (6,) to apply to the tool at its origin,
            in the world frame.  Zero when an input is non-finite.

    The stiffness K' is a numeric parameter of the context
    (:meth:`SetStiffness`): the velocity-profile pass raises the normal and
    binormal stiffness to keep the tool on the path.
    """

    def __init__(
        self, gains: ImpedanceGains, mass: float, I_T, gravity_W=(0, 0, -9.81)
    ):
        super().__init__()
        if not (math.isfinite(mass) and mass > 0.0):
            raise ValueError(f"mass must be positive [kg], got {mass!r}")
        self._mass = float(mass)
        self._I_T = np.asarray(I_T, dtype=float)
        if self._I_T.shape != (3, 3):
            raise ValueError(
                f"I_T must be a 3 x 3 inertia, got shape {self._I_T.shape}"
            )
        self._g_W = np.asarray(gravity_W, dtype=float)
        self._stiffness = self.DeclareNumericParameter(BasicVector(gains.as_vector()))
        self._ports = {
            name: self.DeclareVectorInputPort(name, size)
            for name, size in (
                ("p_WT", 3),
                ("quaternion_WT", 4),
                ("V_WT", 6),
                ("p_WD", 3),
                ("quaternion_WD", 4),
                ("V_WD", 6),
                ("A_WD", 6),
                ("R_WF", 9),
            )
        }
        self.DeclareVectorOutputPort("wrench_W", 6, self._calc_wrench)

    def SetStiffness(self, context, gains: ImpedanceGains) -> None:
        context.get_mutable_numeric_parameter(self._stiffness).set_value(
            gains.as_vector()
        )

    def _calc_wrench(self, context, output):
        values = {name: port.Eval(context) for name, port in self._ports.items()}
        if not all(np.all(np.isfinite(v)) for v in values.values()):
            output.SetZero()
            return
        stiffness = context.get_numeric_parameter(self._stiffness).value()
        output.SetFromVector(
            impedance_wrench(
                values["p_WT"],
                values["quaternion_WT"],
                values["V_WT"],
                values["p_WD"],
                values["quaternion_WD"],
                values["V_WD"],
                values["A_WD"],
                values["R_WF"].reshape(3, 3, order="F"),
                stiffness,
                self._mass,
                self._I_T,
                self._g_W,
            )
        )

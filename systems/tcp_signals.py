"""Signals at the tool-centre point of an arm: velocity, sensed wrench, contact.

Three small adapters between a MultibodyPlant (and its wrist F/T sensor) and
the learning stack or the simulated operator, which work at the measured
tool frame T, the tool's E (:mod:`kinrefine.models.tools`):

* :class:`TcpVelocity`: V_WT = [w; v] of E from the plant's body velocities
  (the operator's damper needs it; a stiff arm's
  :class:`~kinrefine.systems.stiff_arm.TcpPose` gives the pose only).
* :class:`SensorWrenchAtTcp`: the wrist sensor's F_S, about S and in S,
  moved to E: F_T = [R_ES (tau_S - p_SE x f_S); R_ES f_S].  The sensor reads
  the load the tool applies to it (:mod:`kinrefine.systems.ft_sensor`),
  which for a tool at rest is the external wrench on the tool (hand plus
  contact) with the sign the stack's ``F_T`` input expects: variant (b)
  feeds it to eq (22) as it is.  The tool's inertial load stays in (a
  sensor cannot tell it apart): 0.19 kg at the path's 1-2 m/s^2 is < 0.4 N,
  below the phase controller's 1 N deadband.
* :class:`ForceInWorld`: the force part of F_T expressed in W, R_WT f_T
  (the gain scheduler's estimator pairs it with p_WT).
* :class:`ContactForceOnBody`: the total point-contact force the
  environment applies to one body, in W, from the plant's contact results:
  the true contact force, for metrics and the stability criterion (the
  sensor's reading minus the hand's also carries the inertial load).

The shift of :func:`wrench_at_point` is the rigid-body one: a wrench
[tau_A; f] about A equals [tau_A - p_AB x f; f] about B.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from kinrefine.models.validation import as_array


def wrench_at_point(F_A, X_AB: RigidTransform) -> np.ndarray:
    """[tau; f] (6,) about A, in A -> the same wrench about B, in B.

    Args:
        F_A: (6,) [torque about A's origin; force], expressed in A.
        X_AB: pose of B in A.
    """
    F_A = as_array("F_A", F_A, (6,))
    R_BA = X_AB.rotation().inverse().matrix()
    # The cross product written out: np.cross costs ~50 us a call, this
    # runs at 1 kHz.
    px, py, pz = X_AB.translation()
    fx, fy, fz = F_A[3:]
    tau_B = F_A[:3] - np.array(
        (py * fz - pz * fy, pz * fx - px * fz, px * fy - py * fx)
    )
    return np.concatenate((R_BA @ tau_B, R_BA @ F_A[3:]))


class SensorWrenchAtTcp(LeafSystem):
    """The wrist sensor's reading moved from S to the tool-centre point E.

    .. pydrake_system::

        name: SensorWrenchAtTcp
        input_ports:
        - F_S
        output_ports:
        - F_T

    Ports:
        F_S: (6,) [tau; f] about S, in S [N m, N]
            (:class:`~kinrefine.systems.ft_sensor.WristForceTorqueSensor`).
        F_T: (6,) the same wrench about E, in E (T = E, the measured tool).

    Args:
        X_SE: the fixed pose of E in S (``tool.frame_E``'s pose in the tool
            body).
    """

    def __init__(self, X_SE: RigidTransform):
        super().__init__()
        self._X_SE = RigidTransform(X_SE)
        self._F_S = self.DeclareVectorInputPort("F_S", 6)
        self.DeclareVectorOutputPort(
            "F_T",
            6,
            lambda context, output: output.SetFromVector(
                wrench_at_point(self._F_S.Eval(context), self._X_SE)
            ),
        )


class ForceInWorld(LeafSystem):
    """f_W = R_WT f_T, the force of a wrench at the TCP expressed in W.

    .. pydrake_system::

        name: ForceInWorld
        input_ports:
        - F_T
        - quaternion_WT
        output_ports:
        - f_W

    Ports:
        F_T: (6,) [tau; f] about E, in E (:class:`SensorWrenchAtTcp`).
        quaternion_WT: (4,) R_WT (w, x, y, z), unit.
        f_W: (3,) the force in W [N].
    """

    def __init__(self):
        super().__init__()
        self._F_T = self.DeclareVectorInputPort("F_T", 6)
        self._q_WT = self.DeclareVectorInputPort("quaternion_WT", 4)
        self.DeclareVectorOutputPort("f_W", 3, self._calc)

    def _calc(self, context, output):
        w, x, y, z = self._q_WT.Eval(context)
        R_WT = RotationMatrix(Quaternion(w, x, y, z)).matrix()
        output.SetFromVector(R_WT @ self._F_T.Eval(context)[3:])


class TcpVelocity(LeafSystem):
    """V_WT = [w_WB; v_WB + w_WB x R_WB p_BE] of a point E fixed in body B.

    .. pydrake_system::

        name: TcpVelocity
        input_ports:
        - body_poses
        - body_spatial_velocities
        output_ports:
        - V_WT

    Ports:
        body_poses: the plant's body poses (list of RigidTransform).
        body_spatial_velocities: the plant's body spatial velocities (list of
            SpatialVelocity, at each body's origin, in W).
        V_WT: (6,) [w; v] of E in W [rad/s, m/s].

    Args:
        body_index: B.
        p_BE: (3,) E in B [m].
    """

    def __init__(self, body_index, p_BE):
        super().__init__()
        self._body = int(body_index)
        self._p_BE = as_array("p_BE", p_BE, (3,)).copy()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        self.DeclareVectorOutputPort("V_WT", 6, self._calc)

    def _calc(self, context, output):
        R_WB = self._poses.Eval(context)[self._body].rotation()
        V_WB = self._velocities.Eval(context)[self._body]
        V_WE = V_WB.Shift(R_WB @ self._p_BE)
        output.SetFromVector(V_WE.get_coeffs())


class ContactForceOnBody(LeafSystem):
    """The total point-contact force on one body, in W.

    .. pydrake_system::

        name: ContactForceOnBody
        input_ports:
        - contact_results
        output_ports:
        - f_W

    Ports:
        contact_results: the plant's ContactResults (point contact).
        f_W: (3,) sum of the contact forces the other bodies apply to the
            body [N], in W (zero without contact).

    Args:
        body_index: the body.
    """

    def __init__(self, body_index):
        super().__init__()
        self._body = body_index
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("f_W", 3, self._calc)

    def _calc(self, context, output):
        results = self._results.Eval(context)
        total = np.zeros(3)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # contact_force() is the force on body B; A receives its opposite.
            if info.bodyB_index() == self._body:
                total += info.contact_force()
            elif info.bodyA_index() == self._body:
                total -= info.contact_force()
        output.SetFromVector(total)


__all__ = [
    "ContactForceOnBody",
    "SensorWrenchAtTcp",
    "TcpVelocity",
    "wrench_at_point",
]

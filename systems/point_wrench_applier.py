"""Apply a wrench given about a point fixed in a body to that body.

:class:`~kinrefine.systems.plant_adapters.SpatialForceApplier` applies
wrenches at a body's origin.  The simulated operator's wrench is about the
measured tool frame's origin, which on a robot is not the body origin of the
tool (the TCP sits at the far end of the peg): this applier places it at
that point, p_BoBq_B, so no shift through the body's pose is needed.

.. pydrake_system::

    name: PointWrenchApplier
    input_ports:
    - wrench_W
    output_ports:
    - spatial_forces
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from kinrefine.models.validation import as_array


class PointWrenchApplier(LeafSystem):
    """One wrench [torque; force] in W about a body-fixed point Bq.

    Ports:
        wrench_W: (6,) [N m, N], about Bq, expressed in the world frame.
        spatial_forces: the plant's list of ExternallyAppliedSpatialForce.

    Args:
        body_index: the body the wrench acts on.
        p_BoBq_B: (3,) the point Bq in the body frame [m].
    """

    def __init__(self, body_index, p_BoBq_B):
        super().__init__()
        self._body_index = body_index
        self._p_BoBq_B = as_array("p_BoBq_B", p_BoBq_B, (3,)).copy()
        self._wrench = self.DeclareVectorInputPort("wrench_W", 6)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
        )

        # One ExternallyAppliedSpatialForce, refilled at every calc:
        # set_value copies it into the output, so no context shares it.
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = self._body_index
        self._force.p_BoBq_B = self._p_BoBq_B

    def _calc(self, context, output):
        force = self._force
        force.F_Bq_W = SpatialForce(self._wrench.Eval(context))
        output.set_value([force])


__all__ = ["PointWrenchApplier"]

"""Robot, tool and demonstration models, and what every layer above uses.

The lowest layer: it imports nothing else of kinrefine.
:mod:`~kinrefine.models.quaternions` (unit-quaternion algebra, eqs (6)-(7)),
:mod:`~kinrefine.models.validation` (argument checks that name the argument)
and :mod:`~kinrefine.models.files` (atomic file writing) serve every layer.

Arms: :func:`~kinrefine.models.panda.add_panda`,
:func:`~kinrefine.models.ur10.add_ur10`, :func:`~kinrefine.models.lwr4.add_lwr4`
and :func:`~kinrefine.models.lwr4.add_dual_lwr4` return a
:class:`~kinrefine.models.robot_model.RobotModel`;
:func:`~kinrefine.models.tools.add_tool` welds a tool to its flange.
Import them from their modules (this package imports nothing eagerly, so
``kinrefine.models.demonstrations`` stays free of Drake's multibody code).
"""

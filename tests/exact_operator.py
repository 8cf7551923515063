"""A scenario with the operator who knows the exact path.

The shipped scenarios' operator perceives the path (a visual bias and a
slowly varying error, ``operator.perception``), so the policy converges to
the path as seen, and the visual error is the floor of the path error.
The tests whose bounds were measured with the operator pulling toward the
intended path (how well *the method* converges, the backends' round-off on
that trajectory, a replay's pixels in view) take that operator back with
:func:`with_exact_operator` or its keys; the perceiving default is
pinned by the regression fixture (``tests/default_metrics.py``) and by
``tests/test_operator_perception.py``.
"""

import dataclasses

from kinrefine.systems.operator_perception import OperatorPerception


def with_exact_operator(scenario):
    """``scenario`` (a scenario dataclass with an ``operator`` field) with the
    operator's perception exact and everything else unchanged."""
    operator = dataclasses.replace(
        scenario.operator, perception=OperatorPerception.exact()
    )
    return dataclasses.replace(scenario, operator=operator)

"""Contact force on a tool, and the pressing offset a learner needs in contact.

A compliant robot that refines a contact task by kinesthetic guidance learns
where its tool *is*.  On a stiff surface the tool is where the surface is,
so the displacement of eq (21), d = p - p_d, drives the desired path onto
the surface itself: the pressing depth of the demonstration, the reference
lying beyond the surface by F / K along the normal that makes a compliant
arm press with F, is absorbed and the force after refinement falls to the
contact's small penetration times K.  Grinding needs the force.

:class:`PressingOffset` hands the learner a measured position moved from
the tool's by the nominal pressing depth against the contact force,

    p_WT' = p_WT - depth g(|f|) f / |f|,   g(|f|) = min(1, |f| / f_on),

f the contact force on the tool (pointing out of the surface).  In contact
the learner then drives the desired path to the contact point plus the
pressing depth, the demonstration's construction on whatever surface the
tool touches; in free space (f = 0) p_WT' = p_WT and the learner is the
paper's.  The gate g ramps the offset in over the first ``f_on`` newtons so
that the learner's input is continuous at touch-down and lift-off; the
depth is a process parameter of the task (the grinding force), not
something guidance teaches.

:class:`ContactForceOnBody` sums the point-contact forces a body receives
(from the plant's contact results), in W.

.. pydrake_system::

    name: ContactForceOnBody
    input_ports:
    - contact_results
    output_ports:
    - f_W

.. pydrake_system::

    name: PressingOffset
    input_ports:
    - p_WT
    - f_W
    output_ports:
    - p_WT_pressed
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from kinrefine.models.validation import finite, positive_finite


def contact_force_on_body(contact_results: ContactResults, body_index) -> np.ndarray:
    """Sum of the point-pair contact forces on ``body_index``, in W (3,) [N].

    Drake reports each pair's force on its body B; a body that is A of a
    pair receives the opposite.
    """
    total = np.zeros(3)
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyB_index() == body_index:
            total += info.contact_force()
        elif info.bodyA_index() == body_index:
            total -= info.contact_force()
    return total


def pressing_offset(p_WT, f_W, depth: float, f_on: float) -> np.ndarray:
    """p_WT - depth min(1, |f| / f_on) f / |f| (module docstring), (3,) [m]."""
    p = np.asarray(p_WT, dtype=float)
    f = np.asarray(f_W, dtype=float)
    magnitude = math.sqrt(float(f @ f))
    if magnitude == 0.0 or not math.isfinite(magnitude):
        return p.copy()
    gate = min(1.0, magnitude / f_on)
    return p - (depth * gate / magnitude) * f


class ContactForceOnBody(LeafSystem):
    """The contact force a body receives, from the plant's contact results.

    Ports:
        contact_results: the plant's ``contact_results`` (abstract).
        f_W: the sum of the point-pair forces on the body, in W (3,) [N].

    Args:
        body_index: the body (a tool's ``body.index()``).
    """

    def __init__(self, body_index: BodyIndex):
        super().__init__()
        self._body_index = body_index
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("f_W", 3, self._calc)

    def _calc(self, context, output):
        results = self._results.Eval(context)
        output.SetFromVector(contact_force_on_body(results, self._body_index))


class PressingOffset(LeafSystem):
    """The tool's position moved by the pressing depth against the contact.

    Ports:
        p_WT: the measured tool position (3,) [m].
        f_W: the contact force on the tool, in W (3,) [N].
        p_WT_pressed: p_WT' of the module docstring (3,) [m]; connect it to
            the refinement stack's ``p_WT``.

    Args:
        depth: the nominal pressing depth [m], >= 0 (0: the paper's
            learner, p_WT' = p_WT).
        f_on: the contact force over which the offset ramps in [N], > 0.
    """

    def __init__(self, depth: float, f_on: float):
        super().__init__()
        self._depth = finite("depth [m]", depth)
        if self._depth < 0.0:
            raise ValueError(f"depth must be >= 0 [m], got {depth!r}")
        self._f_on = positive_finite("f_on [N]", f_on)
        self._p = self.DeclareVectorInputPort("p_WT", 3)
        self._f = self.DeclareVectorInputPort("f_W", 3)
        self.DeclareVectorOutputPort("p_WT_pressed", 3, self._calc)

    @property
    def depth(self) -> float:
        return self._depth

    def _calc(self, context, output):
        output.SetFromVector(
            pressing_offset(
                self._p.Eval(context), self._f.Eval(context), self._depth, self._f_on
            )
        )


__all__ = [
    "ContactForceOnBody",
    "PressingOffset",
    "contact_force_on_body",
    "pressing_offset",
]

"""The batch-regression baseline of ref [16], replayed on a session's guidance.

The paper claims its recursive method is more accurate than the batch
regression of ref [16], which refits the policy at every change of
direction from the poses sampled while the operator guided it
(:func:`~kinrefine.systems.batch_regression.batch_refinement`).  A session
that records the guided pose, the CDMP's progress and its direction can
replay that method on the very same operator motions::

    guidance = Guidance(times, progress, direction, p_WT, q_WT)
    policies, metrics = batch_baselines(initial_policy, target, guidance)

``metrics`` holds each replay's :func:`~kinrefine.diagrams.session.policy_error`
to the intended path, keyed by the labels of :data:`BATCH_REPLAYS`, the
form both the point scenario and ``dual-lwr-poles`` write under
``metrics.json``'s ``batch_baseline``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinrefine.diagrams.session import policy_error
from kinrefine.systems.batch_regression import batch_refinement
from kinrefine.systems.cdmp import CartesianDmp

BATCH_REPLAYS = (
    ("clock phase", 0.0, "clock"),
    ("clock phase, +/-100 ms jitter", 0.1, "clock"),
    ("phase projected from the pose", 0.0, "projection"),
)
"""How the batch baseline is replayed (label, phase jitter [s], phase source
of :func:`~kinrefine.systems.batch_regression.batch_refinement`): with the
CDMP's own phase (an implementation inside the controller), with the
timing errors of a learning process outside it, and with the phase
recovered from the guided pose (what the paper says ref [16] must do)."""


@dataclass(frozen=True)
class Guidance:
    """What a session recorded of the guidance, up to the end of its last
    counted pass (the velocity pass is not refinement).

    Attributes:
        times: (K,) sample times [s].
        progress: (K,) the CDMP's progress at each sample.
        direction: (K,) the running CDMP's direction, +1 / -1.
        p_WT, q_WT: (K, 3), (K, 4) the guided pose of the refined frame.
    """

    times: np.ndarray
    progress: np.ndarray
    direction: np.ndarray
    p_WT: np.ndarray
    q_WT: np.ndarray

    def until(self, end: float) -> Guidance:
        """The samples at or before ``end`` [s]."""
        keep = np.asarray(self.times) <= end
        return Guidance(*(np.asarray(a)[keep] for a in self._arrays()))

    def _arrays(self):
        return (self.times, self.progress, self.direction, self.p_WT, self.q_WT)


def replay_batch(
    initial_policy: CartesianDmp,
    guidance: Guidance,
    phase_jitter_s: float = 0.0,
    phase_source: str = "clock",
) -> CartesianDmp:
    """The batch method on ``guidance``: the policy after its last refit."""
    return batch_refinement(
        initial_policy,
        guidance.times,
        guidance.progress,
        guidance.direction,
        guidance.p_WT,
        guidance.q_WT,
        phase_jitter_s=phase_jitter_s,
        phase_source=phase_source,
    )[-1]


def batch_baselines(
    initial_policy: CartesianDmp, target, guidance: Guidance
) -> tuple[dict, dict]:
    """Each replay of :data:`BATCH_REPLAYS` on ``guidance``: ({label: refined
    policy}, {label: its error to ``target``})."""
    policies, errors = {}, {}
    for label, jitter, source in BATCH_REPLAYS:
        policies[label] = replay_batch(initial_policy, guidance, jitter, source)
        errors[label] = policy_error(policies[label], target)
    return policies, errors


__all__ = ["BATCH_REPLAYS", "Guidance", "batch_baselines", "replay_batch"]

"""Error measures of policies against demonstrations and paths."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinrefine.models.quaternions import rotation_angle_between
from kinrefine.systems.cdmp import CartesianDmp


@dataclass(frozen=True)
class ReproductionError:
    """RMS and max errors of a rollout against the demonstration it reproduces.

    Attributes:
        position_rms, position_max: |p - p_demo| [m].
        orientation_rms, orientation_max: angle of q q_demo^-1 [rad].
    """

    position_rms: float
    position_max: float
    orientation_rms: float
    orientation_max: float


def reproduction_error(dmp: CartesianDmp, t, p, q) -> ReproductionError:
    """Roll ``dmp`` out at nu = 1 on the demonstration's own time samples.

    The demonstration must be uniformly sampled (the rollout uses its mean
    step); the errors compare sample by sample.
    """
    t = np.asarray(t, dtype=float)
    dt = float(np.mean(np.diff(t)))
    rollout = dmp.rollout(dt, 1.0, duration=dt * (t.shape[0] - 1))
    position = np.linalg.norm(rollout.p - p, axis=1)
    angle = rotation_angle_between(rollout.q, q)
    return ReproductionError(
        position_rms=float(np.sqrt(np.mean(position**2))),
        position_max=float(position.max()),
        orientation_rms=float(np.sqrt(np.mean(angle**2))),
        orientation_max=float(angle.max()),
    )


@dataclass(frozen=True)
class PathDeviation:
    """Largest distance of poses from a reference path.

    Attributes:
        position_max: max over the poses of the distance to the nearest
            reference point [m].
        orientation_max: max angle between each pose and the reference pose
            nearest in position [rad].
    """

    position_max: float
    orientation_max: float


def nearest(points, reference):
    """For each of ``points`` (K, 3), the distance to the nearest of
    ``reference`` (M, 3) and that point's index: two arrays (K,)."""
    return cKDTree(reference).query(points)


def path_deviation(p, q, p_ref, q_ref) -> PathDeviation:
    """Deviation of the poses (p, q) from the densely sampled path (p_ref, q_ref)."""
    distance, index = nearest(p, p_ref)
    angle = rotation_angle_between(q, q_ref[index])
    return PathDeviation(
        position_max=float(distance.max()), orientation_max=float(angle.max())
    )


def forward_reverse_consistency(
    dmp: CartesianDmp, num_samples: int = 3001
) -> PathDeviation:
    """How far the forward and the reverse CDMP of a policy are from one path.

    Each CDMP is rolled out from rest where the other comes to rest, over
    1.5 tau so that both include the settling onto a refined end pose (the
    pose is reached after tau: the transformation system lags).  The result
    is the larger of the two directed deviations (a Hausdorff distance), so
    a stretch that only one of the two paths covers counts as well.
    """
    _, p_f, q_f = dmp.path_samples(1, num_samples, duration_factor=1.5)
    _, p_r, q_r = dmp.path_samples(-1, num_samples, duration_factor=1.5)
    one = path_deviation(p_r, q_r, p_f, q_f)
    other = path_deviation(p_f, q_f, p_r, q_r)
    return PathDeviation(
        position_max=max(one.position_max, other.position_max),
        orientation_max=max(one.orientation_max, other.orientation_max),
    )

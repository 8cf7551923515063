"""What the simulated operator perceives of the path: a visual estimate.

No person can pull a tool onto the exact intended path; they pull it onto
the path as they see it.  :class:`OperatorPerception` sets that estimate's
error, the field ``perception`` of
:class:`~kinrefine.systems.human_operator.OperatorParams` (scenario keys
``operator.perception.*``); :func:`perceived_path` turns an intended
:class:`~kinrefine.systems.human_operator.TargetPath` into the path the
hand pulls toward, which :class:`~kinrefine.systems.human_operator.
HumanOperator` does on construction.

The error model, a position offset e(sigma) in the world frame W added to
the intended position at progress sigma (the orientation is left exact):

    e(sigma) = w(sigma) (b u + n(sigma)),

* b u: the bias, ``bias_mm`` along a unit direction u drawn from ``seed``
  (uniform on the sphere), fixed for the session: where a person believes
  the path to be is off by the same amount all along.
* n(sigma): the noise, per world axis a Gaussian process along progress
  with correlation exp(-(delta sigma)^2 / (2 l^2)), l = ``correlation``:
  white noise from ``seed`` smoothed with a Gaussian kernel of standard
  deviation l / sqrt(2), then made zero-mean over [0, 1] and scaled so that
  its RMS over [0, 1] is ``noise_mm`` exactly (a draw of only 1 / l
  independent values would scatter its RMS by tens of percent).  A function
  of progress, not of time: the misjudgement is of where the path lies, so
  it comes back at the same place on every pass and the learner, which
  takes up what the hand pulls, converges to the perceived path.  That is
  the accuracy floor of kinesthetic teaching by sight.
* w(sigma): the visual weight, 1 in free space and ``contact_scale``
  within the intervals ``contact`` (progress), with a raised-cosine ramp of
  :data:`CONTACT_RAMP` before each interval's start and after its end
  (none at the path's ends).  There the environment guides the tool (the
  hole's walls, the part's seat): a person feels the reaction and lets it
  set the pose, so the sight error does not reach the pull.

Noise and bias are drawn from two streams of ``numpy.random.default_rng``
seeded with (``seed``, stream): the same seed gives the same path on every
machine, and no global random state is used.  ``bias_mm = noise_mm = 0``
(:meth:`OperatorPerception.exact`) is the operator who knows the exact
path, kept for comparisons.  The defaults and their reasons:
``docs/method.md``, "Decisions where the paper is silent", the simulated
operator, and the attribute documentation below.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from kinrefine.models.validation import finite

GRID_POINTS = 2001
"""Samples of e(sigma) over [0, 1] (linear interpolation between them)."""

CONTACT_RAMP = 0.05
"""Progress over which the visual weight moves between 1 and
``contact_scale`` at an edge of a contact interval."""

_BIAS_STREAM, _NOISE_STREAM = 0, 1


@dataclass
class OperatorPerception:
    """The error of the operator's visual estimate of the intended path.

    Loadable from YAML (``operator.perception`` of a scenario file).

    Attributes:
        bias_mm: size of the fixed offset of the whole perceived path [mm],
            >= 0.  Default 2 mm: visual localisation of the hand at arm's
            length is precise to millimetres, worse in depth than in
            azimuth (van Beers, Sittig and Denier van der Gon 1999,
            "Integration of proprioceptive and visual
            position-information: an experimentally supported model",
            J. Neurophysiol. 81(3)); the value itself is chosen.
        noise_mm: RMS over the path of the slowly varying error, per world
            axis [mm], >= 0.  Default 2 mm, for the same reason.
        correlation: its correlation length l [progress], > 0.  Default
            0.2: a misjudgement changes as the tool crosses the view, over
            centimetres of a path of a few tens of centimetres, slow
            against the hand's reaction (0.2 of a 5 s pass is 1 s).
        seed: seed of the bias direction and the noise, an integer >= 0.
        contact: [start, end] progress intervals where the environment
            guides the tool (see the module docstring); default none.
        contact_scale: the visual weight within them, in [0, 1]; 0 (the
            default): the contact sets the pose, the sight error is gone.
    """

    bias_mm: float = 2.0
    noise_mm: float = 2.0
    correlation: float = 0.2
    seed: int = 0
    contact: list[list[float]] = field(default_factory=list)
    contact_scale: float = 0.0

    def __post_init__(self):
        self.validate()

    @classmethod
    def exact(cls) -> "OperatorPerception":
        """The operator who sees the exact path (no bias, no noise)."""
        return cls(bias_mm=0.0, noise_mm=0.0)

    @property
    def is_exact(self) -> bool:
        """No error anywhere: the perceived path is the intended one."""
        return self.bias_mm == 0.0 and self.noise_mm == 0.0

    def validate(self) -> None:
        """Raise ValueError naming the field if a value is unusable."""
        for name in ("bias_mm", "noise_mm"):
            value = finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f"{name} must be non-negative [mm], got {value!r}")
        correlation = finite("correlation", self.correlation)
        if correlation <= 0.0:
            raise ValueError(
                f"correlation must be a positive progress, got {correlation!r}"
            )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        scale = finite("contact_scale", self.contact_scale)
        if not 0.0 <= scale <= 1.0:
            raise ValueError(f"contact_scale must be in [0, 1], got {scale!r}")
        if isinstance(self.contact, str) or not isinstance(self.contact, Sequence):
            raise ValueError(
                f"contact must be a list of [start, end], got {self.contact!r}"
            )
        for i, interval in enumerate(self.contact):
            name = f"contact[{i}]"
            if not (isinstance(interval, Sequence) and len(interval) == 2):
                raise ValueError(f"{name} must be [start, end], got {interval!r}")
            start = finite(f"{name}[0]", interval[0])
            end = finite(f"{name}[1]", interval[1])
            if not 0.0 <= start < end <= 1.0:
                raise ValueError(
                    f"{name} must be [start, end] with 0 <= start < end <= 1, "
                    f"got {list(interval)!r}"
                )

    def bias_direction(self) -> np.ndarray:
        """u (3,), the unit direction of the bias in W, drawn from ``seed``."""
        generator = np.random.default_rng((int(self.seed), _BIAS_STREAM))
        while True:
            u = generator.standard_normal(3)
            norm = float(np.linalg.norm(u))
            if norm > 1e-9:
                return u / norm

    def noise(self, progress) -> np.ndarray:
        """n(sigma) (K, 3) [m] at ``progress`` (K,), clamped to [0, 1]."""
        grid, values = self._noise_grid()
        sigma = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
        return np.stack([np.interp(sigma, grid, values[:, i]) for i in range(3)], 1)

    def weight(self, progress) -> np.ndarray:
        """w(sigma) (K,), the visual weight (module docstring)."""
        sigma = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
        w = np.ones_like(sigma)
        for start, end in self.contact:
            # 1 outside, contact_scale inside, a raised cosine over the ramp.
            inside = np.ones_like(sigma)
            if start > 0.0:
                inside = np.minimum(inside, _ramp((sigma - start) / CONTACT_RAMP + 1))
            if end < 1.0:
                inside = np.minimum(inside, _ramp((end - sigma) / CONTACT_RAMP + 1))
            w = np.minimum(w, 1.0 - (1.0 - self.contact_scale) * inside)
        return w

    def error(self, progress) -> np.ndarray:
        """e(sigma) (K, 3) [m], the perceived minus the intended position."""
        sigma = np.atleast_1d(np.asarray(progress, dtype=float))
        bias = 1e-3 * float(self.bias_mm) * self.bias_direction()
        return self.weight(sigma)[:, None] * (bias + self.noise(sigma))

    def _noise_grid(self):
        grid = np.linspace(0.0, 1.0, GRID_POINTS)
        if self.noise_mm == 0.0:
            return grid, np.zeros((GRID_POINTS, 3))
        step = grid[1]
        width = float(self.correlation) / math.sqrt(2.0)
        # Pad by four kernel widths so that the ends are smoothed like the
        # middle; the kernel is cut at four widths too.
        pad = math.ceil(4.0 * width / step)
        generator = np.random.default_rng((int(self.seed), _NOISE_STREAM))
        white = generator.standard_normal((GRID_POINTS + 2 * pad, 3))
        offsets = np.arange(-pad, pad + 1) * step
        kernel = np.exp(-0.5 * (offsets / width) ** 2)
        smooth = np.stack(
            [np.convolve(white[:, i], kernel, mode="valid") for i in range(3)], 1
        )
        smooth -= smooth.mean(axis=0)
        rms = np.sqrt(np.mean(smooth**2, axis=0))
        return grid, 1e-3 * float(self.noise_mm) * smooth / rms


def _ramp(x):
    """0 below 0, 1 above 1, a raised cosine between."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(math.pi * x)


def perceived_path(target, perception: OperatorPerception):
    """The path the operator pulls toward: ``target`` moved by e(sigma).

    ``target`` (a :class:`~kinrefine.systems.human_operator.TargetPath`) is
    returned itself when the perception is exact.  Otherwise its knots are
    joined by a grid of :data:`GRID_POINTS` so that the error's variation
    between sparse knots is kept; the intended pose at the added knots is the
    target's own interpolant, so with e = 0 the path would be unchanged.
    """
    if not isinstance(perception, OperatorPerception):
        raise ValueError(
            f"perception must be an OperatorPerception, got {type(perception).__name__}"
        )
    if perception.is_exact:
        return target
    grid = np.linspace(0.0, 1.0, GRID_POINTS)
    # Grid points next to a knot of the target would make segments of no
    # width (their rates ill-conditioned): keep the target's knot alone.
    knots = target.progress
    right = np.clip(np.searchsorted(knots, grid), 1, len(knots) - 1)
    nearest = np.minimum(np.abs(grid - knots[right - 1]), np.abs(knots[right] - grid))
    knots = np.union1d(target.progress, grid[nearest > 1e-6])
    poses = [target.pose(float(sigma)) for sigma in knots]
    p = np.array([pose[0] for pose in poses]) + perception.error(knots)
    q = np.array([pose[1] for pose in poses])
    return type(target)(progress=knots, p=p, q=q)


__all__ = ["CONTACT_RAMP", "GRID_POINTS", "OperatorPerception", "perceived_path"]

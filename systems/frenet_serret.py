"""The Frenet-Serret frame of the path, eq (32), and the orientation tangent, eq (17).

The frame R_WF = [t n b] (F, the Frenet-Serret frame, expressed in the world
W) orients the impedance of the Appendix (K_p = R_t K'_p R_t^T) and gives the
translational tangent t_p = t of eq (16); the orientation tangent t_r of eq
(17) is the unit angular velocity.  Both are computed from the path's
*nominal* rates, the velocity and acceleration the CDMP has at the current
phase as if nu = 1 (:meth:`CartesianDmp.nominal_rates`): they describe the
path's geometry and stay defined while the operator holds the policy still
(nu = 0), when the actual velocity vanishes.

The decisions where the paper is silent: ``docs/method.md``, section
"Decisions where the paper is silent", the Frenet-Serret frame.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.cdmp_system import DEFAULT_TIME_STEP

DEFAULT_MIN_SPEED = 1e-3
"""Nominal speed |v| [m/s] at nu = 1 above which the tangent is updated."""

DEFAULT_MIN_NORMAL_ACCELERATION = 1e-2
"""Nominal normal acceleration |t x a| [m/s^2] at nu = 1 above which the
binormal follows eq (32); below it the normal is parallel-transported."""

DEFAULT_MIN_ANGULAR_SPEED = 1e-2
"""Nominal angular speed |w| [rad/s] at nu = 1 above which t_r is defined."""

WORLD_FRAME_COLUMNS = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
"""The frame output before the path has ever moved: t, n, b = x_W, y_W, z_W."""

# Below this squared length a transported normal is too short to normalise
# well (n_prev within 45 deg of the new tangent); b_prev is used instead.
SHORT_TRANSPORT_SQ = 0.5

# Tolerance of the orthonormality check on a user-supplied initial frame.
_ORTHONORMAL_TOLERANCE = 1e-6


def frame_columns(v, a, direction, previous, min_speed, min_normal_acceleration):
    """Eq (32) with the rules of the module docstring, on plain floats.

    Args:
        v, a: nominal linear velocity and acceleration (3 floats each).
        direction: > 0 forward CDMP, otherwise reverse.
        previous: the last frame's columns (t, n, b) as 9 floats, or None.
        min_speed, min_normal_acceleration: the thresholds [m/s, m/s^2].

    Returns:
        (columns, defined): the 9 floats (t, n, b) and whether they are a
        frame of the path (False only while no frame has ever been found).
    """
    vx, vy, vz = v
    ax, ay, az = a
    # One test per vector: a sum is non-finite when any of its terms is.
    if not (
        math.isfinite(vx + vy + vz)
        and math.isfinite(ax + ay + az)
        and math.isfinite(direction)
    ):
        if previous is None:
            return WORLD_FRAME_COLUMNS, False
        return previous, True
    speed_sq = vx * vx + vy * vy + vz * vz
    if speed_sq <= min_speed * min_speed:
        if previous is None:
            return WORLD_FRAME_COLUMNS, False
        return previous, True
    scale = (1.0 if direction > 0.0 else -1.0) / math.sqrt(speed_sq)
    tx, ty, tz = t = (vx * scale, vy * scale, vz * scale)
    bx = ty * az - tz * ay
    by = tz * ax - tx * az
    bz = tx * ay - ty * ax
    normal_sq = bx * bx + by * by + bz * bz
    if normal_sq > min_normal_acceleration * min_normal_acceleration:
        inv = 1.0 / math.sqrt(normal_sq)
        bx, by, bz = bx * inv, by * inv, bz * inv
        nx = by * tz - bz * ty
        ny = bz * tx - bx * tz
        nz = bx * ty - by * tx
        if previous is not None and (
            nx * previous[3] + ny * previous[4] + nz * previous[5] < 0.0
        ):
            nx, ny, nz, bx, by, bz = -nx, -ny, -nz, -bx, -by, -bz
        return (tx, ty, tz, nx, ny, nz, bx, by, bz), True
    if previous is None:
        # The world axis least aligned with t has the longest projection.
        magnitudes = (abs(tx), abs(ty), abs(tz))
        axis = magnitudes.index(min(magnitudes))
        px, py, pz, _ = _project(WORLD_FRAME_COLUMNS[3 * axis : 3 * axis + 3], t)
        use_binormal = False
    else:
        px, py, pz, length_sq = _project(previous[3:6], t)
        use_binormal = length_sq < SHORT_TRANSPORT_SQ
        if use_binormal:
            px, py, pz, _ = _project(previous[6:9], t)
    inv = 1.0 / math.sqrt(px * px + py * py + pz * pz)
    px, py, pz = px * inv, py * inv, pz * inv
    if use_binormal:
        bx, by, bz = px, py, pz
        nx = by * tz - bz * ty
        ny = bz * tx - bx * tz
        nz = bx * ty - by * tx
    else:
        nx, ny, nz = px, py, pz
        bx = ty * nz - tz * ny
        by = tz * nx - tx * nz
        bz = tx * ny - ty * nx
    return (tx, ty, tz, nx, ny, nz, bx, by, bz), True


def _project(e, t):
    """e - (e . t) t for a unit t, and its squared length (4 floats)."""
    ex, ey, ez = e
    tx, ty, tz = t
    along = ex * tx + ey * ty + ez * tz
    px, py, pz = ex - along * tx, ey - along * ty, ez - along * tz
    return px, py, pz, px * px + py * py + pz * pz


def orientation_tangent_floats(w, direction, min_angular_speed):
    """Eq (17) on plain floats: 3 floats, zero when undefined or non-finite."""
    wx, wy, wz = w
    if not (math.isfinite(wx + wy + wz) and math.isfinite(direction)):
        return (0.0, 0.0, 0.0)
    speed_sq = wx * wx + wy * wy + wz * wz
    if speed_sq <= min_angular_speed * min_angular_speed:
        return (0.0, 0.0, 0.0)
    scale = (1.0 if direction > 0.0 else -1.0) / math.sqrt(speed_sq)
    return (wx * scale, wy * scale, wz * scale)


def frenet_serret_frame(
    v_WD,
    a_WD,
    direction: float,
    R_WF_previous=None,
    *,
    min_speed: float = DEFAULT_MIN_SPEED,
    min_normal_acceleration: float = DEFAULT_MIN_NORMAL_ACCELERATION,
) -> np.ndarray:
    """Eq (32): the Frenet-Serret frame R_WF = [t n b] of the path.

    Args:
        v_WD: (3,) nominal linear velocity of the desired pose [m/s] (nu = 1,
            in the active CDMP's direction of motion).
        a_WD: (3,) nominal linear acceleration [m/s^2].
        direction: +1 while the forward CDMP runs, -1 the reverse one.
        R_WF_previous: (3, 3) the last frame, or None at the start.
        min_speed: |v| [m/s] at or below which the frame is held.
        min_normal_acceleration: |t x a| [m/s^2] at or below which the
            previous normal is parallel-transported instead of eq (32).

    Returns:
        (3, 3) rotation matrix whose columns are t (eq 16: t_p), n and b,
        with t along the path's forward direction (see the module
        docstring for the rules at degenerate points).
    """
    previous = (
        None
        if R_WF_previous is None
        else _floats("R_WF_previous", R_WF_previous, (3, 3))
    )
    columns, _ = frame_columns(
        _floats("v_WD", v_WD, (3,)),
        _floats("a_WD", a_WD, (3,)),
        float(direction),
        previous,
        min_speed,
        min_normal_acceleration,
    )
    return np.array(columns).reshape(3, 3, order="F")


def orientation_tangent(
    w_WD, direction: float, *, min_angular_speed: float = DEFAULT_MIN_ANGULAR_SPEED
) -> np.ndarray:
    """Eq (17): t_r = direction w / |w|, or 0 where |w| <= min_angular_speed.

    Args:
        w_WD: (3,) nominal angular velocity of the desired pose [rad/s].
        direction: +1 while the forward CDMP runs, -1 the reverse one.
        min_angular_speed: |w| [rad/s] at or below which t_r = 0 (not held).

    Returns:
        (3,) unit vector along the path's forward rotation, or zeros.
    """
    return np.array(
        orientation_tangent_floats(
            _floats("w_WD", w_WD, (3,)), float(direction), min_angular_speed
        )
    )


def frame_at_path_start(
    dmp: CartesianDmp,
    direction: int = 1,
    *,
    time_step: float = DEFAULT_TIME_STEP,
    min_speed: float = DEFAULT_MIN_SPEED,
    min_normal_acceleration: float = DEFAULT_MIN_NORMAL_ACCELERATION,
) -> np.ndarray:
    """The frame the path has where it first moves faster than ``min_speed``.

    A policy starts at rest, so its frame at the start is undefined, yet the
    operator must push along t_p to set it moving.  This looks ahead along
    the nominal path (nu = direction) from ``dmp.initial_state(direction)``
    and returns the first frame found; pass it as ``initial_frame`` of
    :class:`FrenetSerretFrame`.

    Raises:
        ValueError: if the path never exceeds ``min_speed``.
    """
    sign = 1 if direction > 0 else -1
    x = dmp.initial_state(sign)
    for _ in range(math.ceil(dmp.tau / time_step)):
        V, A = dmp.nominal_rates(x)
        columns, defined = frame_columns(
            V[3:].tolist(),
            A[3:].tolist(),
            float(sign),
            None,
            min_speed,
            min_normal_acceleration,
        )
        if defined:
            return np.array(columns).reshape(3, 3, order="F")
        x = dmp.step(x, float(sign), time_step)
    raise ValueError(
        f"min_speed ({min_speed} m/s) is never exceeded along the path: "
        "expected a threshold below the path's peak nominal speed"
    )


def _floats(name, value, shape):
    """A vector (or a matrix, by columns) as a list of floats, shape checked."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be an array of numbers of shape {shape}"
        ) from None
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    return array.flatten(order="F").tolist()


def _non_negative(name, value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value >= 0.0)
    ):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def validated_frame(R) -> tuple:
    try:
        R = np.array(R, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"initial_frame must be a 3 x 3 matrix, got {R!r}") from None
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(
            f"initial_frame must be a finite 3 x 3 matrix, got shape {R.shape}"
        )
    error = np.abs(R.T @ R - np.eye(3)).max()
    if error > _ORTHONORMAL_TOLERANCE or np.linalg.det(R) < 0.0:
        raise ValueError(
            "initial_frame must be a rotation matrix (orthonormal columns t, n, "
            f"b, det +1); |R^T R - I| = {error:.3g}, det = {np.linalg.det(R):.3g}"
        )
    return tuple(R.flatten(order="F").tolist())


class FrenetSerretFrame(LeafSystem):
    """The Frenet-Serret frame of eq (32) and the tangents of eqs (16)-(17).

    Computed from the CDMP's nominal rates (defined while nu = 0) with the
    rules of :mod:`kinrefine.systems.frenet_serret`.  Every ``time_step`` a
    periodic discrete update stores the frame; the outputs are computed from
    the inputs and that stored (previous) frame, so they follow the inputs
    without delay while the stored frame supplies what is held.  F is the
    Frenet-Serret frame, D the desired tool frame, W the world.

    .. pydrake_system::

        name: FrenetSerretFrame
        input_ports:
        - V_WD_nominal
        - A_WD_nominal
        - direction
        output_ports:
        - R_WF
        - t_p
        - t_r

    Ports:
        V_WD_nominal: nominal spatial velocity [w; v] (6,) [rad/s, m/s], the
            CDMP's output of that name.
        A_WD_nominal: nominal spatial acceleration [alpha; a] (6,).
        direction: +1 forward CDMP, -1 reverse (1,).
        R_WF: the frame's columns t, n, b stacked (9,), R.flatten(order="F").
        t_p: translational tangent t (3,), eq (16), along the path's forward
            direction.
        t_r: orientation tangent (3,), eq (17), or zeros where the path does
            not rotate.

    The discrete state (10,) is the stored frame's columns (9) and a flag
    (1.0 once a frame of the path has been found, 0.0 before).

    Args:
        time_step: period of the update [s].
        min_speed: nominal |v| [m/s] at or below which the frame is held.
        min_normal_acceleration: nominal |t x a| [m/s^2] at or below which
            the normal is parallel-transported.
        min_angular_speed: nominal |w| [rad/s] at or below which t_r = 0.
        initial_frame: optional (3, 3) frame to start from (for example
            :func:`frame_at_path_start`); without it the world axes are
            output until the path first moves.
    """

    def __init__(
        self,
        time_step: float = DEFAULT_TIME_STEP,
        min_speed: float = DEFAULT_MIN_SPEED,
        min_normal_acceleration: float = DEFAULT_MIN_NORMAL_ACCELERATION,
        min_angular_speed: float = DEFAULT_MIN_ANGULAR_SPEED,
        initial_frame=None,
    ):
        super().__init__()
        if (
            isinstance(time_step, bool)
            or not isinstance(time_step, int | float)
            or not (math.isfinite(time_step) and time_step > 0.0)
        ):
            raise ValueError(
                f"time_step must be a positive period [s], got {time_step!r}"
            )
        self._time_step = float(time_step)
        self._min_speed = _non_negative("min_speed", min_speed)
        self._min_normal_acceleration = _non_negative(
            "min_normal_acceleration", min_normal_acceleration
        )
        self._min_angular_speed = _non_negative("min_angular_speed", min_angular_speed)
        if initial_frame is None:
            initial_state = (*WORLD_FRAME_COLUMNS, 0.0)
        else:
            initial_state = (*validated_frame(initial_frame), 1.0)

        self._V_port = self.DeclareVectorInputPort("V_WD_nominal", 6)
        self._A_port = self.DeclareVectorInputPort("A_WD_nominal", 6)
        self._direction_port = self.DeclareVectorInputPort("direction", 1)
        self.DeclareDiscreteState(np.array(initial_state))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self._update
        )
        frame_inputs = {
            self._V_port.ticket(),
            self._A_port.ticket(),
            self._direction_port.ticket(),
            self.xd_ticket(),
        }
        self._R_port = self.DeclareVectorOutputPort(
            "R_WF", 9, self._calc_R_WF, prerequisites_of_calc=frame_inputs
        )
        self.DeclareVectorOutputPort(
            "t_p",
            3,
            self._calc_t_p,
            prerequisites_of_calc={self._R_port.cache_entry().ticket()},
        )
        self.DeclareVectorOutputPort(
            "t_r",
            3,
            self._calc_t_r,
            prerequisites_of_calc={
                self._V_port.ticket(),
                self._direction_port.ticket(),
            },
        )

    @property
    def time_step(self) -> float:
        return self._time_step

    def _frame(self, context):
        """(columns, defined) from the inputs and the stored frame."""
        x = context.get_discrete_state_vector().value().tolist()
        V = self._V_port.Eval(context).tolist()
        A = self._A_port.Eval(context).tolist()
        direction = self._direction_port.Eval(context)[0]
        return frame_columns(
            V[3:],
            A[3:],
            float(direction),
            x[0:9] if x[9] > 0.5 else None,
            self._min_speed,
            self._min_normal_acceleration,
        )

    def _calc_R_WF(self, context, output):
        output.SetFromVector(self._frame(context)[0])

    def _calc_t_p(self, context, output):
        # Read through R_WF's cache: the frame is computed once per tick.
        output.SetFromVector(self._R_port.Eval(context)[0:3])

    def _calc_t_r(self, context, output):
        V = self._V_port.Eval(context).tolist()
        direction = float(self._direction_port.Eval(context)[0])
        output.SetFromVector(
            orientation_tangent_floats(V[0:3], direction, self._min_angular_speed)
        )

    def _update(self, context, discrete_state):
        if context.get_discrete_state_vector()[9] > 0.5:
            # Once a frame exists it stays defined: store R_WF through its
            # cache, which the consumers of the outputs have already filled.
            discrete_state.set_value((*self._R_port.Eval(context).tolist(), 1.0))
        else:
            columns, defined = self._frame(context)
            discrete_state.set_value((*columns, 1.0 if defined else 0.0))


__all__ = [
    "DEFAULT_MIN_ANGULAR_SPEED",
    "DEFAULT_MIN_NORMAL_ACCELERATION",
    "DEFAULT_MIN_SPEED",
    "WORLD_FRAME_COLUMNS",
    "FrenetSerretFrame",
    "frame_at_path_start",
    "frenet_serret_frame",
    "orientation_tangent",
]

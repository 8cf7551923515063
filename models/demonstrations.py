"""Demonstrations: the bundled peg-in-hole approach and the CSV file format.

CSV format (one header line, then one sample per line, SI units)::

    t,x,y,z,qw,qx,qy,qz
    0.000,0.400000,0.250000,0.450000,0.0000,0.9659,0.2588,0.0000
    ...

``t`` in seconds (strictly increasing), ``x, y, z`` the tool position p_WT in
metres, ``qw, qx, qy, qz`` the tool orientation R_WT as a unit quaternion.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinrefine.models.files import atomic_write_text
from kinrefine.models.quaternions import quat_exp, quat_multiply

CSV_HEADER = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class Demonstration:
    """A sampled tool trajectory: times (K,) [s], p_WT (K, 3) [m], q_WT (K, 4)."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray


def _minimum_jerk(t, t_start, t_end):
    """Minimum-jerk blend 0 -> 1 over [t_start, t_end]: C2, rest at both ends."""
    sigma = np.clip((np.asarray(t) - t_start) / (t_end - t_start), 0.0, 1.0)
    return sigma**3 * (10.0 - 15.0 * sigma + 6.0 * sigma**2)


def peg_in_hole_approach(
    duration: float = 5.0, rate_hz: float = 1000.0
) -> Demonstration:
    """A realistic 5 s peg-in-hole approach, as a human would demonstrate it.

    The peg starts above the table, tilted by 25 deg about the world y axis
    and yawed by 30 deg, sweeps over 0.3 m on a curved path while it
    straightens and aligns with the hole (0 - 3.6 s), then descends 8 cm into
    the hole (3.6 - 5 s).  The tool z axis points down (a rotation of pi about
    the world x axis) at the end.  Every segment blends with a minimum-jerk
    profile, so the trajectory is C2 and at rest at both ends, as a recorded
    kinesthetic demonstration is after smoothing.
    """
    t = np.arange(0.0, duration + 0.5 / rate_hz, 1.0 / rate_hz)
    approach_end = 0.72 * duration
    sigma = _minimum_jerk(t, 0.0, approach_end)
    descend = _minimum_jerk(t, approach_end, duration)
    start = np.array([0.35, 0.25, 0.45])
    above_hole = np.array([0.55, -0.05, 0.30])
    p = start + sigma[:, None] * (above_hole - start)
    # A sideways arc, so the path curves (its Frenet-Serret frame is defined).
    p[:, 0] += 0.06 * np.sin(np.pi * sigma)
    p[:, 2] += 0.04 * np.sin(np.pi * sigma)
    p[:, 2] -= 0.08 * descend
    # Orientation: aligned goal R_WT = rot_x(pi); the start adds a 25 deg tilt
    # about world y and a 30 deg yaw about world z, both removed along sigma.
    q_goal = np.array([0.0, 1.0, 0.0, 0.0])
    tilt = np.radians(25.0) * (1.0 - sigma)
    yaw = np.radians(30.0) * (1.0 - sigma) ** 2
    q = np.empty((t.shape[0], 4))
    for k in range(t.shape[0]):
        # quat_exp takes half rotation vectors (eq 7).
        q_tilt = quat_exp((0.0, 0.5 * tilt[k], 0.0))
        q_yaw = quat_exp((0.0, 0.0, 0.5 * yaw[k]))
        q[k] = quat_multiply(q_yaw, quat_multiply(q_tilt, q_goal))
    return Demonstration(t=t, p=p, q=q)


def write_demonstration_csv(path, demo: Demonstration) -> Path:
    """Write a demonstration in the CSV format above, atomically."""
    lines = [",".join(CSV_HEADER)]
    for t, p, q in zip(demo.t, demo.p, demo.q):
        lines.append(",".join(repr(float(v)) for v in (t, *p, *q)))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_demonstration_csv(path) -> Demonstration:
    """Read a demonstration CSV; errors name the file, line and column.

    Raises:
        ValueError: on a wrong header, a short or non-numeric row.
        FileNotFoundError: when the file does not exist.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            # (line, row): reader.line_num is the file's line at which the
            # row ends, so blank lines and quoted line breaks keep the count.
            reader = csv.reader(stream)
            rows = [(reader.line_num, row) for row in reader]
    except FileNotFoundError:
        raise
    except UnicodeDecodeError as error:
        raise ValueError(
            f"{path}: not UTF-8 text (byte {error.start}); expected a CSV file"
        ) from None
    except csv.Error as error:
        raise ValueError(f"{path}: not a readable CSV file ({error})") from None
    except OSError as error:
        raise ValueError(
            f"{path}: cannot be read ({error.strerror or error})"
        ) from None
    if not rows:
        raise ValueError(
            f"{path}: empty file; expected the header {','.join(CSV_HEADER)}"
        )
    header = tuple(cell.strip() for cell in rows[0][1])
    if header != CSV_HEADER:
        raise ValueError(
            f"{path}: header must be {','.join(CSV_HEADER)}, got {','.join(header)}"
        )
    values = []
    lines = []
    for line_number, row in rows[1:]:
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(CSV_HEADER):
            raise ValueError(
                f"{path}, line {line_number}: expected {len(CSV_HEADER)} columns, "
                f"got {len(row)}"
            )
        try:
            values.append([float(cell) for cell in row])
        except ValueError:
            raise ValueError(
                f"{path}, line {line_number}: every column must be a number, got {row}"
            ) from None
        lines.append(line_number)
    if not values:
        raise ValueError(f"{path}: no samples after the header")
    data = np.array(values)
    if not np.all(np.isfinite(data)):
        row, column = np.argwhere(~np.isfinite(data))[0]
        raise ValueError(
            f"{path}, line {lines[row]}: column {CSV_HEADER[column]} is not finite"
        )
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0.0):
        bad = int(np.argmax(steps <= 0.0)) + 1
        now, before = float(data[bad, 0]), float(data[bad - 1, 0])
        raise ValueError(
            f"{path}, line {lines[bad]}: t = {now!r} must be greater than the "
            f"previous sample's t = {before!r} (line {lines[bad - 1]})"
        )
    return Demonstration(t=data[:, 0], p=data[:, 1:4], q=data[:, 4:8])

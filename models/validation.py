"""Argument checks that name the argument and the expected form."""

from __future__ import annotations

import math

import numpy as np


def as_array(name, value, shape) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (None: any length, 'K')."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers: {error}") from None
    expected = tuple(shape)
    if array.ndim != len(expected) or any(
        want is not None and got != want for got, want in zip(array.shape, expected)
    ):
        form = "(" + ", ".join("K" if d is None else str(d) for d in expected) + ")"
        raise ValueError(f"{name} must have shape {form}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(
            f"{name} must be finite; element {tuple(int(i) for i in bad)} is "
            f"{array[tuple(bad)]!r}"
        )
    return array


def float_list(name, value, size: int) -> list[float]:
    """``value`` as a list of ``size`` floats, checked to be a vector of that
    shape: the input of the plain-float kernels, which index, not broadcast."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of {size} numbers") from None
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array.tolist()


def finite(name, value) -> float:
    """``value`` as a finite float; booleans are not numbers here."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def positive_finite(name, value) -> float:
    """``value`` as a finite float greater than zero."""
    value = finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return value


def check_strictly_increasing(name, values) -> None:
    """Raise ValueError naming the first pair of ``values`` out of order."""
    steps = np.diff(values)
    if np.any(steps <= 0.0):
        bad = int(np.argmax(steps <= 0.0))
        raise ValueError(
            f"{name} must be strictly increasing (no duplicates); "
            f"{name}[{bad}] = {values[bad]!r} is followed by "
            f"{name}[{bad + 1}] = {values[bad + 1]!r}"
        )

"""Which code computes the station systems' float arithmetic.

The :class:`~kinrefine.systems.fs_impedance.FsImpedanceController`, the
:class:`~kinrefine.systems.human_operator.HumanOperator`, the
:class:`~kinrefine.systems.ft_sensor.WristForceTorqueSensor` and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` take a
``backend``: ``"numba"`` runs the compiled kernels of
:mod:`kinrefine.systems.station_kernels`, ``"python"`` the reference code
in the systems' own modules.  None takes :func:`default_backend`: "numba"
when numba imports, else "python" (or what :func:`station_backend` set).
"""

from __future__ import annotations

import contextlib

BACKENDS = ("numba", "python")
"""The ``backend`` names of the station systems."""

_override: list = []


def kernels():
    """:mod:`kinrefine.systems.station_kernels`, or None without numba."""
    # Lazy on purpose: importing the kernels loads numba and compiles them
    # (or reads its cache), seconds that a Python-backend run never needs.
    try:
        from kinrefine.systems import station_kernels
    except ImportError:  # numba is not installed: the Python backend only.
        return None
    return station_kernels


def default_backend() -> str:
    """The backend a station system takes when given none."""
    if _override:
        return _override[-1]
    return "python" if kernels() is None else "numba"


def resolve_backend(backend: str | None) -> str:
    """``backend``, or the default for None.

    Raises:
        ValueError: an unknown name, or "numba" without numba.
    """
    if backend is None:
        backend = default_backend()
    if backend not in BACKENDS:
        raise ValueError(
            f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}"
        )
    if backend == "numba" and kernels() is None:
        raise ValueError("backend 'numba' needs numba: pip install numba")
    return backend


@contextlib.contextmanager
def station_backend(backend: str):
    """Station systems built inside the block default to ``backend``.

    For a same-run comparison of whole diagrams (``kinrefine bench``): the
    diagram builders take no backend argument.
    """
    _override.append(resolve_backend(backend))
    try:
        yield
    finally:
        _override.pop()


__all__ = [
    "BACKENDS",
    "default_backend",
    "kernels",
    "resolve_backend",
    "station_backend",
]

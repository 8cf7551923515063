"""Which code computes the station systems' float arithmetic.

The :class:`~kinrefine.systems.fs_impedance.FsImpedanceController`, the
:class:`~kinrefine.systems.human_operator.HumanOperator`, the
:class:`~kinrefine.systems.ft_sensor.WristForceTorqueSensor` and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` take a
``backend``, and so does the fused
:class:`~kinrefine.systems.refinement_stack.RefinementStack`: this module is
the one switch.  ``"numba"`` runs the compiled kernels of
:mod:`kinrefine.systems.station_kernels`, ``"python"`` the same kernels
interpreted by CPython (:func:`~kinrefine.systems.jit.interpreted`: the
module's source run again with the JIT decorator as the identity), the
reference the compiled code is checked against.  None takes
:func:`default_backend`: "numba" when numba imports, else "python" (or
what :func:`station_backend` set).  Usage::

    sensor = WristForceTorqueSensor(weld_joint_index=..., backend="python")
    with station_backend("python"):
        station = make_panda_station(dmp, scenario)  # every system interpreted
"""

from __future__ import annotations

import contextlib

from kinrefine.systems import jit

BACKENDS = ("numba", "python")
"""The ``backend`` names of the station systems."""

_override: list = []


def numba_available() -> bool:
    """Whether numba imports here (the "numba" backend can run)."""
    return jit.njit is not None


def kernels(backend: str | None = None):
    """:mod:`kinrefine.systems.station_kernels` as ``backend`` runs it: the
    module itself ("numba": compiled) or its interpreted copy ("python")."""
    # Lazy on purpose: importing the kernels compiles them (or reads numba's
    # cache), seconds that a run which builds no station system never needs.
    from kinrefine.systems import station_kernels

    if resolve_backend(backend) == "numba":
        return station_kernels
    return jit.interpreted(station_kernels)


def default_backend() -> str:
    """The backend a station system takes when given none."""
    if _override:
        return _override[-1]
    return "numba" if numba_available() else "python"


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
    if backend == "numba" and not numba_available():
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
    "numba_available",
    "resolve_backend",
    "station_backend",
]

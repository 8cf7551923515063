"""The one decorator of kinrefine's per-tick kernels, and their interpreted copy.

A hot function is written once, in numba's subset, under ``@njit_cached``:

* compiled, it is ``njit(cache=True)`` (without the cache where numba finds
  no writable cache folder: a read-only install with no writable HOME and
  no ``NUMBA_CACHE_DIR``, where numba would raise at decoration; one
  warning then says so);
* without numba installed, the decorator returns the function as it is;
* :func:`interpreted` gives a module's *interpreted* copy: the same source
  executed again with the decorator as the identity, so that CPython runs
  every kernel of it, and every kernel it calls, line by line.  That copy
  is the reference a compiled kernel is checked against (the station
  systems' ``backend="python"``, :mod:`kinrefine.systems.station_backend`):
  no hand-kept mirror.  Usage::

      from kinrefine.systems import station_kernels
      from kinrefine.systems.jit import interpreted

      reference = interpreted(station_kernels)
      reference.drive_wrench(...)  # CPython, the same lines as the compiled
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

try:
    from numba import njit
except ImportError:  # numba is optional at run time: kernels stay Python.
    njit = None

_warned = []
"""Non-empty once the warning of a missing cache folder was printed."""

_interpreting = []
"""Non-empty while :func:`interpreted` executes a module's copy."""

_copies: dict[str, ModuleType] = {}
"""Interpreted copies by the original module's name."""

INTERPRETED_SUFFIX = "__interpreted__"
"""The suffix of an interpreted copy's module name."""


def njit_cached(function):
    """``njit(cache=True)(function)``; the function itself without numba or
    inside :func:`interpreted`."""
    if _interpreting or njit is None:
        return function
    try:
        return njit(cache=True)(function)
    except RuntimeError as error:
        if "no locator available" not in str(error):
            raise
    if not _warned:
        _warned.append(True)
        print(
            "kinrefine: warning: numba finds no writable cache folder (set "
            "NUMBA_CACHE_DIR to one); compiling without a cache",
            file=sys.stderr,
        )
    return njit(function)


def is_compiled(function) -> bool:
    """Whether ``function`` is a numba dispatcher (it has a ``py_func``)."""
    return hasattr(function, "py_func") and hasattr(function, "signatures")


def interpreted(module: ModuleType) -> ModuleType:
    """The interpreted copy of ``module`` (made once, then cached).

    Its source runs again with ``@njit_cached`` as the identity, and each
    kernel it imported from another module is replaced by that module's
    interpreted copy of it, so that no compiled code runs inside.  Without
    numba the kernels are Python already and the module itself is returned.
    """
    if njit is None:
        return module
    if module.__name__ in _copies:
        return _copies[module.__name__]
    spec = importlib.util.spec_from_file_location(
        f"{module.__name__}.{INTERPRETED_SUFFIX}", module.__file__
    )
    copy = importlib.util.module_from_spec(spec)
    _interpreting.append(True)
    try:
        spec.loader.exec_module(copy)
    finally:
        _interpreting.pop()
    for name, value in list(vars(copy).items()):
        if is_compiled(value):
            # An imported kernel (e.g. station_kernels' quat_log_relative,
            # from stack_kernel): the interpreted copy of its home module's.
            home = sys.modules[value.py_func.__module__]
            setattr(copy, name, getattr(interpreted(home), value.py_func.__name__))
    _copies[module.__name__] = copy
    return copy


__all__ = ["INTERPRETED_SUFFIX", "interpreted", "is_compiled", "njit_cached"]

"""numba's ``njit`` with an on-disk cache when there is somewhere to keep it.

``@njit_cached`` is ``@njit(cache=True)``, except where numba finds no
writable cache folder (a read-only install with no writable HOME and no
``NUMBA_CACHE_DIR``): there numba raises at decoration, which would break
every import.  The function is then compiled without a cache (the first
call of each kernel compiles again, a few seconds per process), and one
warning says so.
"""

from __future__ import annotations

import sys

from numba import njit

_warned = []
"""Non-empty once the warning of a missing cache folder was printed."""


def njit_cached(function):
    """``njit(cache=True)(function)``, or ``njit(function)`` without a cache
    folder (one warning on stderr for the process)."""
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

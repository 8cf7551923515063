"""kinrefine's Drake systems and the pure functions they are built on
(the quaternion algebra they share, eqs (6)-(7), is
:mod:`kinrefine.models.quaternions`).

* :mod:`~kinrefine.systems.kernels`: phase kernels, eqs (10)-(11).
* :mod:`~kinrefine.systems.cdmp`: the bidirectional CDMP model, Section II.
* :mod:`~kinrefine.systems.cdmp_system`: the CDMP as a Drake LeafSystem.
* :mod:`~kinrefine.systems.policy_file`: policies on disk.
"""

import importlib

# Where each name of __all__ lives.  Imported on first use (PEP 562), so that
# ``import kinrefine.systems.output_folder`` (every command's first check)
# does not load scipy and pydrake first: from the shell, a refused --out
# then comes before those imports, not after them.
_HOMES = {
    "BidirectionalCdmp": "kinrefine.systems.cdmp_system",
    "CartesianDmp": "kinrefine.systems.cdmp",
    "CdmpRollout": "kinrefine.systems.cdmp",
    "DmpGains": "kinrefine.systems.cdmp",
    "PolicyFileError": "kinrefine.systems.policy_file",
    "load_policy": "kinrefine.systems.policy_file",
    "save_policy": "kinrefine.systems.policy_file",
}

__all__ = sorted(_HOMES)


def __getattr__(name):
    if name not in _HOMES:
        raise AttributeError(f"module 'kinrefine.systems' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value
    return value

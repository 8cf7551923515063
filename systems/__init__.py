"""kinrefine's Drake systems and the pure functions they are built on
(the quaternion algebra they share, eqs (6)-(7), is
:mod:`kinrefine.models.quaternions`).

* :mod:`~kinrefine.systems.kernels`: phase kernels, eqs (10)-(11).
* :mod:`~kinrefine.systems.cdmp`: the bidirectional CDMP model, Section II.
* :mod:`~kinrefine.systems.cdmp_system`: the CDMP as a Drake LeafSystem.
* :mod:`~kinrefine.systems.policy_file`: policies on disk.
"""

from kinrefine.systems.cdmp import CartesianDmp, CdmpRollout, DmpGains
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.policy_file import PolicyFileError, load_policy, save_policy

__all__ = [
    "BidirectionalCdmp",
    "CartesianDmp",
    "CdmpRollout",
    "DmpGains",
    "PolicyFileError",
    "load_policy",
    "save_policy",
]

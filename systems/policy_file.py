"""Policy files: a fitted or refined :class:`CartesianDmp` on disk.

Format ``kinrefine-policy``, version 1: one UTF-8 JSON object ::

    {
      "format": "kinrefine-policy",
      "version": 1,
      "payload": {
        "tau": 5.0,                       # duration [s]
        "num_kernels": 30,                # N
        "gains": {"alpha_z": 48.0, "beta_z": 12.0, "alpha_s": 2.0},
        "forward": {                      # CDMP of the demonstration
          "W": [[...6 numbers...], ...],  # N rows: f_p (3) then f_o (3)
          "w_nu": [...N...],              # speed profile, eq (11)
          "g_p": [x, y, z], "g_o": [w, x, y, z],
          "p0": [...3...], "q0": [...4...], "z0": [...3...], "eta0": [...3...]
        },
        "reverse": { ...same keys... },   # CDMP of the reversed demonstration
        "metadata": { ... }               # free-form: source, notes
      },
      "sha256": "..."                     # of the canonical payload text
    }

Numbers are written with Python's shortest round-trip repr, so fit, save and
load give bit-identical weights and rollouts.  The checksum detects a
truncated or hand-damaged file.  Files are written atomically: a crash
mid-write leaves the previous file in place.  Kernel centres and widths are
not stored; they follow from N and alpha_s (see
:mod:`kinrefine.systems.kernels`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from kinrefine.models.files import atomic_write_text
from kinrefine.systems.cdmp import (
    CartesianDmp,
    DirectionalDmp,
    DmpGains,
    check_gains,
    check_policy,
)
from kinrefine.systems.kernels import PhaseKernels

FORMAT_NAME = "kinrefine-policy"
FORMAT_VERSION = 1
_DIRECTIONAL_SHAPES = {
    "W": ("N", 6),
    "w_nu": ("N",),
    "g_p": (3,),
    "g_o": (4,),
    "p0": (3,),
    "q0": (4,),
    "z0": (3,),
    "eta0": (3,),
}


class PolicyFileError(ValueError):
    """A policy file that cannot be read: corrupt, truncated or of another version."""


def _canonical(payload) -> str:
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _directional_payload(dmp: DirectionalDmp) -> dict:
    return {name: getattr(dmp, name).tolist() for name in _DIRECTIONAL_SHAPES}


def policy_to_json(dmp: CartesianDmp, metadata: dict | None = None) -> str:
    """The file text of a policy (see the module docstring)."""
    payload = {
        "tau": dmp.tau,
        "num_kernels": dmp.num_kernels,
        "gains": {
            "alpha_z": dmp.gains.alpha_z,
            "beta_z": dmp.gains.beta_z,
            "alpha_s": dmp.gains.alpha_s,
        },
        "forward": _directional_payload(dmp.forward),
        "reverse": _directional_payload(dmp.reverse),
        "metadata": dict(metadata or {}),
    }
    document = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "payload": payload,
        "sha256": hashlib.sha256(_canonical(payload).encode()).hexdigest(),
    }
    return json.dumps(document, indent=1, allow_nan=False) + "\n"


def save_policy(path, dmp: CartesianDmp, metadata: dict | None = None) -> Path:
    """Write ``dmp`` to ``path`` atomically; return the path.

    The policy is checked in full first (:func:`~kinrefine.systems.cdmp.
    check_policy`): one that cannot run is refused, naming the field, and
    an existing file at ``path`` is left as it was."""
    check_policy(dmp)
    return atomic_write_text(path, policy_to_json(dmp, metadata))


def load_policy(path) -> CartesianDmp:
    """Read a policy file written by :func:`save_policy`.

    Raises:
        FileNotFoundError: when ``path`` does not exist.
        PolicyFileError: when the file is not a policy file, is truncated or
            corrupt (checksum mismatch), or has an unsupported version.
    """
    return load_policy_with_metadata(path)[0]


def load_policy_with_metadata(path) -> tuple[CartesianDmp, dict]:
    """Like :func:`load_policy`, also returning the file's metadata."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise
    except OSError as error:
        raise PolicyFileError(
            f"{path}: cannot be read ({error.strerror or error})"
        ) from None
    payload = _parse(text, str(path))["payload"]
    return _build(payload, str(path)), dict(payload.get("metadata", {}))


def policy_from_json(text: str, source: str = "policy") -> CartesianDmp:
    """Parse the text of a policy file (see :func:`load_policy`)."""
    return _build(_parse(text, source)["payload"], source)


def _parse(text: str, source: str) -> dict:
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise PolicyFileError(
            f"{source}: not a readable {FORMAT_NAME} file (truncated or not JSON: "
            f"{error.msg} at line {error.lineno})"
        ) from None
    except RecursionError:
        raise PolicyFileError(
            f"{source}: not a {FORMAT_NAME} file (JSON nested too deeply)"
        ) from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        raise PolicyFileError(
            f"{source}: not a {FORMAT_NAME} file (its 'format' is "
            f"{document.get('format') if isinstance(document, dict) else None!r})"
        )
    version = document.get("version")
    if version != FORMAT_VERSION:
        raise PolicyFileError(
            f"{source}: {FORMAT_NAME} version {version!r} is not supported; "
            f"this kinrefine reads version {FORMAT_VERSION}"
        )
    payload = document.get("payload")
    if not isinstance(payload, dict):
        raise PolicyFileError(f"{source}: 'payload' is missing or not an object")
    try:
        digest = hashlib.sha256(_canonical(payload).encode()).hexdigest()
    except ValueError:
        raise PolicyFileError(
            f"{source}: not a readable {FORMAT_NAME} file (it holds NaN or "
            "Infinity, which a policy file never does)"
        ) from None
    if document.get("sha256") != digest:
        raise PolicyFileError(
            f"{source}: checksum mismatch, the file is corrupt (edited or damaged); "
            "refit the policy or restore the file"
        )
    return document


def _build(payload: dict, source: str) -> CartesianDmp:
    try:
        n = int(payload["num_kernels"])
        gains = DmpGains(**payload["gains"])
        check_gains(gains)
        directional = {
            key: _directional_from(payload[key], n, f"{source}: {key}")
            for key in ("forward", "reverse")
        }
        dmp = CartesianDmp(
            tau=float(payload["tau"]),
            gains=gains,
            kernels=PhaseKernels.evenly_in_time(n, gains.alpha_s),
            **directional,
        )
        check_policy(dmp)
        return dmp
    except KeyError as error:
        raise PolicyFileError(f"{source}: missing field {error}") from None
    except (TypeError, ValueError) as error:
        if isinstance(error, PolicyFileError):
            raise
        raise PolicyFileError(f"{source}: {error}") from None


def _directional_from(entry: dict, n: int, where: str) -> DirectionalDmp:
    values = {}
    for name, shape in _DIRECTIONAL_SHAPES.items():
        array = np.array(entry[name], dtype=float)
        expected = tuple(n if d == "N" else d for d in shape)
        if array.shape != expected:
            raise PolicyFileError(
                f"{where}.{name} must have shape {expected}, got {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            raise PolicyFileError(f"{where}.{name} must be finite")
        values[name] = array
    return DirectionalDmp(**values)

"""Output folders that are either complete or clearly not.

Every command that writes a folder of results writes through
:func:`staged_output`::

    with staged_output("out", "simulate point") as staged:
        write_metrics(staged.path / "metrics.json", ...)
        ...
    # here "out" holds the run, and out/kinrefine-run.json lists its files

The folder is checked first (:func:`check_output_folder`: not a file, and
writable), so a bad ``--out`` is refused before any simulation.  The run
writes into a temporary sibling folder; on success the sibling is renamed
into place (when ``out`` is new or empty), or its files are moved into
``out`` after the previous run's manifest is removed (and, when that run
was of the same command, the files it listed, less this run's inputs), and
the manifest :data:`MANIFEST` is written last.  An interrupted
or failed run leaves ``out`` as it was (the sibling is removed), and a
folder without a manifest is never a complete run.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from kinrefine.models.files import atomic_write_text

MANIFEST = "kinrefine-run.json"
"""Written last into a complete output folder: the command and its files."""


class OutputFolderError(ValueError):
    """An output folder that cannot be written; the message names it."""


def check_output_folder(out) -> Path:
    """``out`` as a Path; OutputFolderError unless it is (or can be made) a
    folder this process can write into."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"output folder {out} is a file, not a folder")
    existing = out if out.exists() else out.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputFolderError(
            f"output folder {out}: {existing} is a file, not a folder"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputFolderError(f"output folder {out}: {existing} is not writable")
    if out.exists() and not os.access(out.parent.resolve(), os.W_OK | os.X_OK):
        raise OutputFolderError(
            f"output folder {out}: its parent {out.parent} is not writable (the "
            "run is written beside it, then moved into place)"
        )
    return out


def check_output_file(path, flag: str) -> Path:
    """``path`` as a Path; OutputFolderError naming ``flag`` when it is a
    folder, or its folder is a file or not writable."""
    path = Path(path)
    if path.is_dir():
        raise OutputFolderError(f"{flag} {path} is a folder; expected a file name")
    try:
        check_output_folder(path.parent)
    except OutputFolderError as error:
        raise OutputFolderError(f"{flag} {path}: {error}") from None
    return path


def check_not_an_input(path, inputs, flag: str) -> None:
    """OutputFolderError naming ``flag`` when ``path`` is one of ``inputs``
    (the same file, by any name): writing it would destroy what is read."""
    target = Path(path).resolve()
    for source in inputs:
        source = Path(source)
        same = target == source.resolve() or (
            target.exists() and source.exists() and os.path.samefile(target, source)
        )
        if same:
            raise OutputFolderError(
                f"{flag} {path} is the input {source}; give another file to write"
            )


@dataclass(frozen=True)
class StagedFolder:
    """Where a run writes (``path``) and where its files end up (``out``)."""

    path: Path
    out: Path

    def final(self, written) -> Path:
        """The path a file written under :attr:`path` has once committed."""
        return self.out / Path(written).relative_to(self.path)


@contextlib.contextmanager
def staged_output(out, command: str, inputs=()):
    """Yield a :class:`StagedFolder`; commit it if the block completes.

    Args:
        out: the output folder.
        command: the command that writes it (kept in the manifest); a
            previous run of the same command in ``out`` is replaced whole.
        inputs: files this run reads, never removed from ``out``.
    """
    out = check_output_folder(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as error:
        raise OutputFolderError(
            f"output folder {out}: cannot write beside it ({error.strerror})"
        ) from None
    try:
        yield StagedFolder(staging, out)
        _commit(staging, out, command, [Path(p).resolve() for p in inputs])
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _commit(staging: Path, out: Path, command: str, inputs) -> None:
    files = sorted(
        str(path.relative_to(staging)) for path in staging.rglob("*") if path.is_file()
    )
    manifest = json.dumps({"command": command, "files": files}, indent=1) + "\n"
    if out.is_dir() and not any(out.iterdir()):
        out.rmdir()
    if not out.exists():
        atomic_write_text(staging / MANIFEST, manifest)
        os.rename(staging, out)
        return
    previous_command, previous = _previous_run(out)
    (out / MANIFEST).unlink(missing_ok=True)
    for name in previous if previous_command == command else ():
        target = (out / name).resolve()
        inside = target.is_relative_to(out.resolve())
        if inside and target.is_file() and target not in inputs:
            target.unlink()
    for name in files:
        target = out / name
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / name, target)
    atomic_write_text(out / MANIFEST, manifest)


def _previous_run(out: Path) -> tuple[str | None, list[str]]:
    """The command and files of the manifest of a previous run in ``out``."""
    try:
        manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        command, listed = manifest["command"], list(manifest["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return None, []
    return command, [name for name in listed if isinstance(name, str)]

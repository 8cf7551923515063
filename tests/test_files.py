"""Atomic writes: nothing a user saved is lost, half-written or locked away."""

import os
import stat

import pytest

from kinrefine.models.files import atomic_write_bytes, atomic_write_text


def _mode(path):
    return stat.S_IMODE(path.stat().st_mode)


def test_a_new_file_gets_the_permissions_open_would_give(tmp_path):
    umask = os.umask(0o022)
    try:
        dut = atomic_write_text(tmp_path / "sub" / "metrics.json", "{}\n")
    finally:
        os.umask(umask)
    assert dut.read_text() == "{}\n"
    # 0666 less the umask 022, as for open(); mkstemp alone would give 0600.
    assert _mode(dut) == 0o644


def test_a_replaced_file_keeps_its_permissions(tmp_path):
    path = tmp_path / "policy.json"
    path.write_text("old")
    path.chmod(0o640)
    atomic_write_text(path, "new")
    assert path.read_text() == "new"
    assert _mode(path) == 0o640


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "policy.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        atomic_write_bytes(path, "not bytes")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.json"]

"""Policy files: exact round trip, atomic writes, clear errors."""

import dataclasses
import json
import os

import numpy as np
import pytest

from kinrefine.systems import policy_file
from kinrefine.systems.policy_file import (
    PolicyFileError,
    load_policy,
    load_policy_with_metadata,
    save_policy,
)
from kinrefine.systems.schedules import PiecewiseConstantNu


def test_round_trip_gives_the_identical_rollout(dmp, tmp_path):
    path = save_policy(tmp_path / "policy.json", dmp, metadata={"source": "test"})
    dut, metadata = load_policy_with_metadata(path)
    assert metadata == {"source": "test"}
    np.testing.assert_array_equal(dut.weights_vector(), dmp.weights_vector())
    schedule = PiecewiseConstantNu((0.0, 2.0, 3.5), (1.0, -0.5, 1.5))
    a = dmp.rollout(1e-3, schedule, duration=7.0)
    b = dut.rollout(1e-3, schedule, duration=7.0)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.q, b.q)


def test_a_crash_mid_write_keeps_the_previous_file(dmp, tmp_path, monkeypatch):
    path = save_policy(tmp_path / "policy.json", dmp)
    before = path.read_bytes()

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        # Another valid policy (a unit goal kept), so the write is reached.
        save_policy(path, dataclasses.replace(dmp, tau=2.0 * dmp.tau))
    assert path.read_bytes() == before
    # No temporary file is left beside it.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.json"]


def test_truncated_file(dmp, tmp_path):
    path = save_policy(tmp_path / "policy.json", dmp)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(PolicyFileError, match="truncated or not JSON"):
        load_policy(path)


def test_corrupt_file(dmp, tmp_path):
    path = save_policy(tmp_path / "policy.json", dmp)
    document = json.loads(path.read_text())
    document["payload"]["forward"]["W"][3][1] += 1e-9
    path.write_text(json.dumps(document))
    with pytest.raises(PolicyFileError, match="checksum mismatch"):
        load_policy(path)


def test_wrong_version(dmp, tmp_path):
    path = save_policy(tmp_path / "policy.json", dmp)
    document = json.loads(path.read_text())
    document["version"] = 99
    path.write_text(json.dumps(document))
    with pytest.raises(PolicyFileError, match="version 99 is not supported"):
        load_policy(path)


def test_not_a_policy_file(tmp_path):
    path = tmp_path / "other.json"
    path.write_text('{"hello": 1}')
    with pytest.raises(PolicyFileError, match="not a kinrefine-policy file"):
        load_policy(path)


def test_wrong_shape_inside_a_valid_checksum(dmp, tmp_path):
    text = policy_file.policy_to_json(dmp)
    document = json.loads(text)
    document["payload"]["forward"]["g_p"] = [1.0, 2.0]
    payload = document["payload"]
    document["sha256"] = policy_file.hashlib.sha256(
        policy_file._canonical(payload).encode()
    ).hexdigest()
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(document))
    with pytest.raises(PolicyFileError, match=r"forward.g_p must have shape \(3,\)"):
        load_policy(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "nope.json")

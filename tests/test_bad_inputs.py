"""The catalogue of bad inputs: each one is refused by name, before the work.

Every case runs the command line in-process (``kinrefine.cli.main``) or
calls the Python API, and asserts:

* the message is one line that names the input and what was expected
  (for the CLI: ``kinrefine CMD: error: ...`` on stderr, exit code 2, no
  traceback; argparse's own refusals end in one such line after the usage);
* the refusal comes before the work: the functions that do the work
  (fitting, rolling out, simulating) are replaced by ones that fail the
  test if they are called, and the refusal takes under 1 s;
* no file in the case's folder changed (names and bytes hashed before and
  after), so an existing policy, demonstration or run survives.

docs/bad_inputs.md lists the classes with the measured times to refusal
(``pytest tests/test_bad_inputs.py --durations=0``).
"""

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kinrefine import cli
from kinrefine.diagrams import point_refinement, point_scenario
from kinrefine.diagrams.scenario_files import ScenarioFileError, load_scenario
from kinrefine.models.demonstrations import (
    read_demonstration_csv,
    write_demonstration_csv,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.output_folder import MANIFEST, staged_output
from kinrefine.systems.policy_file import (
    PolicyFileError,
    policy_from_json,
    save_policy,
)
from kinrefine.systems.yaml_limits import YamlLimitError, check_yaml_text

REFUSAL_SECONDS = 1.0
"""Every file or flag refusal within this (issue 16's goal); the imports are
warm (the session fixture), so this is the time of the checks alone."""

HEADER = "t,x,y,z,qw,qx,qy,qz\n"


# ------------------------------------------------------------------ helpers
def folder_hash(folder: Path) -> str:
    """Names and bytes of every file under ``folder``."""
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        digest.update(str(path.relative_to(folder)).encode())
        if path.is_file():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def canonical(payload) -> str:
    """The policy format's canonical payload text (its module docstring)."""
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)


def resigned(document: dict) -> str:
    """A policy document with a valid checksum over its (edited) payload."""
    digest = hashlib.sha256(canonical(document["payload"]).encode()).hexdigest()
    return json.dumps({**document, "sha256": digest})


def alias_bomb(levels: int, fan: int = 10) -> str:
    """A point scenario whose passes expand to fan**levels legs."""
    lines = ["point:", "  passes:", "  - &l0 [[1.0, 0.15]]"]
    for level in range(1, levels + 1):
        aliases = ", ".join([f"*l{level - 1}"] * fan)
        lines.append(f"  - &l{level} [{aliases}]")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A demonstration CSV and its policy file (N = 10 kernels)."""
    from kinrefine.models.demonstrations import peg_in_hole_approach

    folder = tmp_path_factory.mktemp("fitted")
    demo = peg_in_hole_approach(duration=2.0, rate_hz=100.0)
    csv_path = write_demonstration_csv(folder / "demo.csv", demo)
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=10)
    policy_path = save_policy(folder / "policy.json", dmp)
    # Warm the imports the refusals go through, so their times are the checks'.
    load_scenario(
        Path(point_refinement.__file__).parent.parent
        / "models"
        / "scenarios"
        / "point_a.yaml"
    )
    return {"csv": csv_path, "policy": policy_path, "dmp": dmp}


@pytest.fixture
def work(tmp_path, fitted):
    """The case's folder: the demonstration and policy copied in, and an
    existing output folder ``out`` from an earlier run."""
    (tmp_path / "demo.csv").write_bytes(fitted["csv"].read_bytes())
    (tmp_path / "policy.json").write_bytes(fitted["policy"].read_bytes())
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "metrics.json").write_text('{"earlier": "run"}\n')
    return tmp_path


@pytest.fixture
def no_work(monkeypatch):
    """Replace the work (fit, rollout, every simulation) by a failure."""

    def started(*args, **kwargs):
        raise AssertionError("the work started before the input was refused")

    monkeypatch.setattr(CartesianDmp, "rollout", started)
    monkeypatch.setattr(point_refinement, "run_point_refinement", started)
    for kind in cli.ROBOT_SCENARIOS:
        module, runner = cli.ROBOT_SCENARIOS[kind][0], cli.ROBOT_SCENARIOS[kind][2]
        monkeypatch.setattr(f"{module}.{runner}", started)
    return started


def refused_by_cli(argv, needles, capsys, folder: Path):
    """Run ``kinrefine argv`` in-process; assert a one-line refusal naming
    ``needles``, exit code 2, under REFUSAL_SECONDS, and no file changed."""
    before = folder_hash(folder)
    start = time.perf_counter()
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exit_info:  # argparse's own refusal
        code = exit_info.code
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert "Traceback" not in err
    assert lines, "no message"
    line = lines[-1]
    if not line.startswith("usage:"):
        assert line.startswith(f"kinrefine {argv[0]}: error: ") or "error:" in line
    for needle in needles:
        assert needle in line, (needle, line)
    assert elapsed < REFUSAL_SECONDS, f"refused after {elapsed:.2f} s"
    assert folder_hash(folder) == before, "a file changed"
    return line


# ---------------------------------------------------------------- CSV files
CSV_CASES = [
    ("empty", "", ["demo.csv", "empty file", "header"]),
    ("wrong-header", "t,x,y\n0,0,0\n", ["demo.csv", "header must be t,x,y,z"]),
    ("short-row", HEADER + "0,0,0,0,1,0,0\n", ["line 2", "expected 8 columns"]),
    (
        "not-a-number",
        HEADER + "0,0,0,0,1,0,0,0\n1,a,0,0,1,0,0,0\n",
        ["line 3", "must be a number"],
    ),
    (
        "nan",
        HEADER + "0,0,0,0,1,0,0,0\n1,nan,0,0,1,0,0,0\n",
        ["line 3", "column x is not finite"],
    ),
    (
        "blank-lines-keep-numbering",
        HEADER + "\n\n0,0,0,0,1,0,0,0\n\n1,0,0,inf,1,0,0,0\n",
        ["line 6", "column z is not finite"],
    ),
    (
        "short-row-after-blank",
        HEADER + "\n0,0,0,0,1,0,0,0\n0,0\n",
        ["line 4", "expected 8 columns, got 2"],
    ),
    (
        "quoted-line-break",
        HEADER + '0,0,0,0,1,0,0,0\n"1\n",0,0,0,1,0,0,0\n2,x,0,0,1,0,0,0\n',
        ["line 5", "must be a number"],
    ),
    (
        "time-goes-back",
        HEADER + "0,0,0,0,1,0,0,0\n\n1,0,0,0,1,0,0,0\n0.5,0,0,0,1,0,0,0\n",
        ["line 5", "must be greater than the previous sample's t = 1.0 (line 4)"],
    ),
    (
        "repeated-time",
        HEADER + "0,0,0,0,1,0,0,0\n0,0,0,0,1,0,0,0\n",
        ["line 3", "must be greater"],
    ),
    (
        "too-few-samples",
        HEADER + "".join(f"{k},0,0,0,1,0,0,0\n" for k in range(8)),
        ["samples are too few for num_kernels=30"],
    ),
    (
        "not-unit-quaternions",
        HEADER + "".join(f"{k},0,0,0,2,0,0,0\n" for k in range(80)),
        ["q must hold unit quaternions"],
    ),
]


@pytest.mark.parametrize(
    ("text", "needles"), [c[1:] for c in CSV_CASES], ids=[c[0] for c in CSV_CASES]
)
def test_bad_csv_is_refused_and_the_policy_kept(text, needles, work, capsys):
    (work / "demo.csv").write_text(text)
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "policy.json"], needles, capsys, work
    )


def test_csv_not_utf8(work, capsys):
    (work / "demo.csv").write_bytes(HEADER.encode() + b"0,\xff\xfe,0\n")
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "new.json"],
        ["demo.csv", "not UTF-8"],
        capsys,
        work,
    )


def test_csv_missing(work, capsys):
    refused_by_cli(
        ["fit", work / "absent.csv", "-o", work / "new.json"],
        ["absent.csv", "No such file"],
        capsys,
        work,
    )


def test_csv_is_a_folder(work, capsys):
    refused_by_cli(
        ["fit", work / "out", "-o", work / "new.json"],
        ["out", "Is a directory"],
        capsys,
        work,
    )


def test_csv_api_names_the_files_own_line(tmp_path):
    path = tmp_path / "demo.csv"
    path.write_text(HEADER + "\n# \n0,0,0,0,1,0,0,0\n")
    with pytest.raises(
        ValueError, match=r"demo\.csv, line 3: expected 8 columns, got 1"
    ):
        read_demonstration_csv(path)


# -------------------------------------------------------------- fit options
FIT_CASES = [
    ("alpha-z-3e4", ["--alpha-z", "3e4"], ["--alpha-z 30000", "unstable"]),
    ("alpha-z-1e308", ["--alpha-z", "1e308"], ["--alpha-z 1e+308", "unstable"]),
    ("alpha-z-nan", ["--alpha-z", "nan"], ["alpha_z must be a finite number"]),
    ("alpha-z-negative", ["--alpha-z", "-1"], ["alpha_z must be positive"]),
    ("beta-z-zero", ["--beta-z", "0"], ["beta_z must be positive"]),
    ("alpha-s-1e3", ["--alpha-s", "1e3"], ["--alpha-s must be at most 50"]),
    ("one-kernel", ["--kernels", "1"], ["--kernels must be at least 2"]),
]


@pytest.mark.parametrize(
    ("flags", "needles"), [c[1:] for c in FIT_CASES], ids=[c[0] for c in FIT_CASES]
)
def test_fit_gains_refused_before_the_fit(flags, needles, work, capsys, monkeypatch):
    # Refused before the fit, and the existing policy file is kept.
    monkeypatch.setattr(CartesianDmp, "fit", None)
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "policy.json", *flags],
        needles,
        capsys,
        work,
    )


def test_fit_output_is_the_input(work, capsys):
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "demo.csv"],
        ["-o/--output", "is the input"],
        capsys,
        work,
    )


def test_fit_output_is_the_input_by_another_name(work, capsys):
    other = work / "out" / ".." / "demo.csv"
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", other], ["is the input"], capsys, work
    )


def test_fit_output_is_a_folder(work, capsys):
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "out"],
        ["-o/--output", "is a folder"],
        capsys,
        work,
    )


def test_fit_output_under_a_file(work, capsys):
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "demo.csv" / "p.json"],
        ["-o/--output", "is a file, not a folder"],
        capsys,
        work,
    )


def test_a_fit_that_fails_keeps_the_existing_policy(work, fitted, monkeypatch, capsys):
    # A fit whose result cannot run (here: a start speed 1e6 m/s, beyond
    # the gains' checks) is refused by save_policy before it writes.
    dmp = fitted["dmp"]
    import dataclasses

    broken = dataclasses.replace(
        dmp, forward=dataclasses.replace(dmp.forward, z0=np.full(3, 1e7))
    )
    monkeypatch.setattr(CartesianDmp, "fit", classmethod(lambda *a, **k: broken))
    refused_by_cli(
        ["fit", work / "demo.csv", "-o", work / "policy.json"],
        ["forward.z0 / tau", "within 100 m/s"],
        capsys,
        work,
    )


# -------------------------------------------------------------- policy files
def _edit(document, change):
    change(document["payload"])
    return resigned(document)


def _set(key_path, value):
    def change(payload):
        target = payload
        for key in key_path[:-1]:
            target = target[key]
        target[key_path[-1]] = value(target[key_path[-1]]) if callable(value) else value

    return change


POLICY_CASES = [
    ("truncated", lambda text: text[: len(text) // 2], ["truncated or not JSON"]),
    ("not-json", lambda text: "\x00\x01 binary", ["not a readable kinrefine-policy"]),
    ("nested-json", lambda text: "[" * 100_000 + "]" * 100_000, ["nested too deeply"]),
    (
        "other-format",
        lambda text: json.dumps({"format": "x"}),
        ["not a kinrefine-policy file"],
    ),
    (
        "version-2",
        lambda text: text.replace('"version": 1', '"version": 2'),
        ["version 2 is not supported"],
    ),
    (
        "checksum",
        lambda text: text.replace('"tau": 2.0', '"tau": 2.5'),
        ["checksum mismatch"],
    ),
    (
        "nan-in-payload",
        lambda text: text.replace('"tau": 2.0', '"tau": NaN'),
        ["not a readable kinrefine-policy file", "NaN"],
    ),
]

SIGNED_CASES = [
    ("tau-1e-300", _set(["tau"], 1e-300), ["tau must be in [0.001, 100000] s"]),
    ("tau-negative", _set(["tau"], -1.0), ["tau must be a positive duration"]),
    (
        "weights-1e300",
        _set(["forward", "W"], lambda W: [[1e300] * 6 for _ in W]),
        ["forward.W as a static displacement", "within 100 m"],
    ),
    (
        "goal-quaternion-zero",
        _set(["forward", "g_o"], [0.0, 0.0, 0.0, 0.0]),
        ["forward.g_o must be a unit quaternion"],
    ),
    (
        "start-quaternion-long",
        _set(["reverse", "q0"], [2.0, 0.0, 0.0, 0.0]),
        ["reverse.q0 must be a unit quaternion"],
    ),
    (
        "speed-profile-negative",
        _set(["forward", "w_nu"], lambda w: [-1.0] * len(w)),
        ["forward.w_nu must all be positive"],
    ),
    (
        "goal-1-km-away",
        _set(["reverse", "g_p"], [1e3, 0.0, 0.0]),
        ["reverse.g_p must be within 100 m"],
    ),
    (
        "weights-wrong-shape",
        _set(["forward", "W"], lambda W: W[:-1]),
        ["forward.W must have shape (10, 6)"],
    ),
    (
        "alpha-z-unstable",
        _set(["gains"], {"alpha_z": 4e4, "beta_z": 1e4, "alpha_s": 2.0}),
        ["unstable CDMP step"],
    ),
    (
        "alpha-s-huge",
        _set(["gains"], {"alpha_z": 48.0, "beta_z": 12.0, "alpha_s": 900.0}),
        ["gains.alpha_s must be at most 50"],
    ),
    ("kernels-not-a-number", _set(["num_kernels"], "ten"), ["policy.json"]),
    ("missing-tau", lambda payload: payload.pop("tau"), ["missing field 'tau'"]),
    ("gains-not-a-mapping", _set(["gains"], [1, 2, 3]), ["policy.json"]),
]


@pytest.mark.parametrize(
    ("edit", "needles"), [c[1:] for c in POLICY_CASES], ids=[c[0] for c in POLICY_CASES]
)
def test_damaged_policy_refused_before_the_rollout(
    edit, needles, work, capsys, no_work
):
    path = work / "policy.json"
    path.write_text(edit(path.read_text()))
    refused_by_cli(
        ["rollout", path, "--out", work / "out"],
        ["policy.json", *needles],
        capsys,
        work,
    )


@pytest.mark.parametrize(
    ("change", "needles"),
    [c[1:] for c in SIGNED_CASES],
    ids=[c[0] for c in SIGNED_CASES],
)
def test_signed_nonsense_policy_refused(change, needles, work, capsys, no_work):
    # The checksum is valid: only the full validation on load catches these.
    path = work / "policy.json"
    path.write_text(_edit(json.loads(path.read_text()), change))
    refused_by_cli(
        ["rollout", path, "--out", work / "out"],
        ["policy.json", *needles],
        capsys,
        work,
    )


def test_policy_missing(work, capsys, no_work):
    refused_by_cli(
        ["rollout", work / "absent.json", "--out", work / "out"],
        ["absent.json", "No such file"],
        capsys,
        work,
    )


def test_policy_is_a_folder(work, capsys, no_work):
    refused_by_cli(
        ["rollout", work / "out", "--out", work / "r"],
        ["out", "cannot be read"],
        capsys,
        work,
    )


def test_policy_api_refuses_nested_json():
    with pytest.raises(PolicyFileError, match="nested too deeply"):
        policy_from_json("{" + '"a":{' * 50_000 + "}" * 50_001, "nested.json")


def test_save_policy_refuses_before_writing(fitted, tmp_path):
    path = save_policy(tmp_path / "policy.json", fitted["dmp"])
    before = path.read_bytes()
    bad = fitted["dmp"].with_weights(fitted["dmp"].weights_vector() * 2.0)
    with pytest.raises(ValueError, match=r"forward\.g_o must be a unit quaternion"):
        save_policy(path, bad)
    assert path.read_bytes() == before


# ----------------------------------------------------------- rollout options
ROLLOUT_CASES = [
    ("dt-0.5", ["--dt", "0.5"], ["dt = 0.5 s", "unstable CDMP step", "dt <="]),
    ("nu-600", ["--nu", "600", "--duration", "0.1"], ["|nu| = 600", "unstable"]),
    (
        "nu-schedule-fast-later",
        ["--nu", "0:1,1:700", "--duration", "2"],
        ["|nu| = 700", "unstable"],
    ),
    ("duration-1e7", ["--duration", "1e7"], ["10000000000 steps", "at most 1000000"]),
    ("dt-zero", ["--dt", "0"], ["dt must be positive"]),
    ("dt-nan", ["--dt", "nan"], ["dt must be finite"]),
    ("duration-negative", ["--duration", "-1"], ["duration must be positive"]),
    ("duration-below-a-step", ["--duration", "1e-9"], ["at least one step"]),
    ("nu-text", ["--nu", "fast"], ["nu schedule 'fast' must be a number"]),
    (
        "nu-times-repeat",
        ["--nu", "0:1,0:2", "--duration", "1"],
        ["strictly increasing"],
    ),
    ("nu-late-start", ["--nu", "1:1", "--duration", "1"], ["must start at t = 0"]),
    ("nu-zero-no-duration", ["--nu", "0"], ["--duration is required"]),
    ("nu-inf", ["--nu", "inf"], ["must be finite"]),
]


@pytest.mark.parametrize(
    ("flags", "needles"),
    [c[1:] for c in ROLLOUT_CASES],
    ids=[c[0] for c in ROLLOUT_CASES],
)
def test_rollout_option_refused_before_the_rollout(
    flags, needles, work, capsys, no_work
):
    refused_by_cli(
        ["rollout", work / "policy.json", "--out", work / "out", *flags],
        needles,
        capsys,
        work,
    )


def test_rollout_out_is_a_file(work, capsys, no_work):
    refused_by_cli(
        ["rollout", work / "policy.json", "--out", work / "policy.json"],
        ["policy.json", "is a file, not a folder"],
        capsys,
        work,
    )


def test_rollout_out_under_a_file(work, capsys, no_work):
    refused_by_cli(
        ["rollout", work / "policy.json", "--out", work / "demo.csv" / "r"],
        ["demo.csv is a file, not a folder"],
        capsys,
        work,
    )


def test_rollout_api_refuses_before_allocating(fitted):
    start = time.perf_counter()
    with pytest.raises(ValueError, match="at most 1000000"):
        fitted["dmp"].rollout(1e-3, 1.0, duration=1e7)
    with pytest.raises(ValueError, match="unstable CDMP step"):
        fitted["dmp"].rollout(0.5, 1.0)
    with pytest.raises(ValueError, match=r"nu\(1\) = 900"):
        fitted["dmp"].rollout(1e-3, lambda t: 1.0 if t < 1.0 else 900.0, duration=2.0)
    assert time.perf_counter() - start < REFUSAL_SECONDS + 1.0  # one second rolled


# ------------------------------------------------------------ scenario files
SCENARIO_CASES = [
    ("alias-bomb-2kb", alias_bomb(6), ["expands (through its aliases)", "100000"]),
    ("alias-bomb-deep", alias_bomb(40, fan=2), ["expands (through its aliases)"]),
    (
        "duplicate-key",
        "point:\n  gamma: 1.0\n  gamma: 2.0\n",
        ["duplicate key point.gamma (line 3)"],
    ),
    (
        "duplicate-nested-key",
        "point:\n  phase_controller:\n    k1: 0.1\n    k1: 0.2\n",
        ["duplicate key point.phase_controller.k1"],
    ),
    ("duplicate-kind", "point: {}\npoint: {}\n", ["duplicate key point"]),
    ("deep-nesting", "point:\n  passes: " + "[" * 100 + "]" * 100 + "\n", ["nested"]),
    ("syntax-error", "point:\n  gamma: [1.0\n", ["not valid YAML"]),
    (
        "gamma-1e308",
        "point:\n  gamma: 1.0e+308\n",
        ["point.gamma must be in [0, 1000]"],
    ),
    (
        "tool-mass-1e-12",
        "point:\n  tool_mass_kg: 1.0e-12\n",
        ["point.tool_mass_kg must be in [0.001, 1000] kg"],
    ),
    (
        "stiffness-1e9",
        "point:\n  translational_stiffness: [1.0e+9, 500.0, 500.0]\n",
        ["point.translational_stiffness[0] must be in [0, 1e+06]"],
    ),
    (
        "nu-max-100",
        "point:\n  phase_controller:\n    nu_max: 100.0\n",
        ["point.phase_controller.nu_max must be in [0, 10]"],
    ),
    (
        "k1-1e6",
        "point:\n  phase_controller:\n    k1: 1.0e+6\n",
        ["point.phase_controller.k1 must be in [0, 10000]"],
    ),
    (
        "operator-stiffness",
        "point:\n  operator:\n    translational_stiffness: 1.0e+8\n",
        ["point.operator.translational_stiffness must be in"],
    ),
    (
        "inertia-1e-12",
        "point:\n  tool_rotational_inertia_kg_m2: 1.0e-12\n",
        ["point.tool_rotational_inertia_kg_m2 must be in"],
    ),
    (
        "kernels-1e5",
        "point:\n  num_kernels: 100000\n",
        ["point.num_kernels must be in [2, 1000]"],
    ),
    (
        "learning-fraction-2",
        "point:\n  learning_fraction: 2.0\n",
        ["point.learning_fraction must be in [0, 1]"],
    ),
    (
        "session-time-1e7",
        "panda-pih:\n  max_session_time: 1.0e+7\n",
        ["panda-pih.max_session_time must be in [0, 3600] s"],
    ),
    (
        "time-step-1s",
        "dual-lwr-poles:\n  station:\n    time_step: 1.0\n",
        ["dual-lwr-poles.station.time_step must be in"],
    ),
    (
        "contact-stiffness-1e9",
        "ur10-assembly:\n  contact_stiffness: 1.0e+9\n",
        ["ur10-assembly.contact_stiffness must be in [0, 1e+06]"],
    ),
    ("part-mass-zero", "dual-lwr-poles:\n  part_mass_kg: 0.0\n", ["part_mass_kg"]),
    # The gains that had a lower bound only.  kappa bounds K_l (displacement
    # variants: alpha_z beta_z kappa); the hand's stiffness, which divides
    # the K_l of d', bounds it for the wrench variants.
    (
        "free-space-learning-fraction-1.5",
        "ur10-assembly:\n  free_space_learning_fraction: 1.5\n",
        ["ur10-assembly.free_space_learning_fraction must be in [0, 1]", "got 1.5"],
    ),
    (
        "operator-stiffness-1",
        "point:\n  variant: b\n  operator:\n    translational_stiffness: 1.0\n",
        [
            "point.operator.translational_stiffness must be in [10, 1e+06] N/m",
            "got 1.0",
        ],
    ),
    (
        "operator-rotational-stiffness-0",
        "ur10-assembly:\n  operator:\n    rotational_stiffness: 0.0\n",
        [
            "ur10-assembly.operator.rotational_stiffness must be in [0.1, 1e+06]",
            "N m/rad, got 0.0",
        ],
    ),
    (
        "push-gain-1e9",
        "point:\n  operator:\n    push_gain: 1.0e+9\n",
        ["point.operator.push_gain must be in [0, 5000]", "got 1000000000.0"],
    ),
    (
        "arm-gains-1e9",
        "dual-lwr-poles:\n  station:\n    arm_gains:\n"
        "      translational: [1.0e+9, 500.0, 500.0]\n",
        [
            "dual-lwr-poles.station.arm_gains.translational[0] must be in [0, 1e+06]",
            "got 1000000000.0",
        ],
    ),
    ("unknown-key", "point:\n  gama: 1.0\n", ["unknown key point.gama", "gamma"]),
    ("two-kinds", "point: {}\npanda-pih: {}\n", ["one top-level key"]),
    ("wrong-type", "point:\n  gamma: fast\n", ["point.gamma: expected a number"]),
]


@pytest.mark.parametrize(
    ("text", "needles"),
    [c[1:] for c in SCENARIO_CASES],
    ids=[c[0] for c in SCENARIO_CASES],
)
def test_bad_scenario_file_refused_before_the_simulation(
    text, needles, work, capsys, no_work
):
    path = work / "scenario.yaml"
    path.write_text(text)
    refused_by_cli(
        ["simulate", "--scenario", path, "--out", work / "out"],
        ["scenario.yaml", *needles],
        capsys,
        work,
    )


def test_big_alias_bomb_refused_at_once(work, capsys, no_work):
    # The 160 KB file kept a core busy until killed.
    text = alias_bomb(9) + "".join(f"# padding line {i:06d}\n" for i in range(7500))
    assert len(text) > 160_000
    path = work / "bomb.yaml"
    path.write_text(text)
    refused_by_cli(
        ["simulate", "--scenario", path, "--out", work / "out"],
        ["bomb.yaml", "expands (through its aliases)"],
        capsys,
        work,
    )


def test_scenario_file_too_large(work, capsys, no_work):
    path = work / "large.yaml"
    path.write_text("point:\n" + "# " + "x" * 300_000 + "\n")
    refused_by_cli(
        ["simulate", "--scenario", path, "--out", work / "out"],
        ["large.yaml", "at most 256000"],
        capsys,
        work,
    )


def test_scenario_file_not_utf8(work, capsys, no_work):
    path = work / "latin.yaml"
    path.write_bytes(b"point:\n  variant: \xe9\n")
    refused_by_cli(
        ["simulate", "--scenario", path, "--out", work / "out"],
        ["latin.yaml", "not UTF-8"],
        capsys,
        work,
    )


def test_scenario_file_missing(work, capsys, no_work):
    refused_by_cli(
        ["simulate", "--scenario", work / "absent.yaml", "--out", work / "o"],
        ["absent.yaml", "no shipped scenario"],
        capsys,
        work,
    )


def test_scenario_api_refuses_the_bomb_fast(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb(9))
    start = time.perf_counter()
    with pytest.raises(ScenarioFileError, match="expands"):
        load_scenario(path)
    assert time.perf_counter() - start < REFUSAL_SECONDS


def test_yaml_limits_api():
    with pytest.raises(YamlLimitError, match=r"duplicate key a\.b"):
        check_yaml_text("a:\n  b: 1\n  b: 2\n", "x.yaml")
    with pytest.raises(YamlLimitError, match="nested more than 10 levels"):
        check_yaml_text("[" * 20 + "]" * 20, "x.yaml", max_depth=10)
    # Shared (aliased) values count once per use, and within the limit pass.
    # 11 nodes: the mapping, a's list and its 2 items, b's list and the 2
    # expanded copies of a's (3 each).
    check_yaml_text("a: &x [1, 2]\nb: [*x, *x]\n", "x.yaml", max_nodes=11)
    with pytest.raises(YamlLimitError, match="more than 10 nodes"):
        check_yaml_text("a: &x [1, 2]\nb: [*x, *x]\n", "x.yaml", max_nodes=10)


# ---------------------------------------------------------- simulate options
SIMULATE_CASES = [
    ("passes-0", ["point", "--passes", "0"], ["--passes", "must be at least 1"]),
    ("passes-negative", ["point", "--passes", "-1"], ["--passes"]),
    ("no-batch-on-robot", ["panda-pih", "--no-batch"], ["--no-batch"]),
    ("replay-fps-alone", ["point", "--replay-fps", "5"], ["--replay-fps", "--replay"]),
    ("replay-fps-zero", ["point", "--replay", "--replay-fps", "0"], ["--replay-fps"]),
    (
        "replay-fps-inf",
        ["point", "--replay", "--replay-fps", "inf"],
        ["must be positive and finite"],
    ),
    ("variant-on-robot", ["ur10-assembly", "--variant", "a"], ["--variant"]),
    (
        "no-velocity-pass-dual",
        ["dual-lwr-poles", "--no-velocity-pass"],
        ["--no-velocity-pass"],
    ),
    (
        "learning-fraction-2",
        ["point", "--learning-fraction", "2"],
        ["learning_fraction must be in [0, 1]"],
    ),
    (
        "learning-fraction-nan",
        ["point", "--learning-fraction", "nan"],
        ["learning_fraction must be finite"],
    ),
    ("unknown-scenario", ["pointy"], ["scenario must be one of", "pointy"]),
    ("no-scenario", [], ["give a scenario name"]),
    (
        "kind-mismatch",
        ["panda-pih", "--scenario", "point_a"],
        ["is a 'point' scenario, not 'panda-pih'"],
    ),
]


@pytest.mark.parametrize(
    ("flags", "needles"),
    [c[1:] for c in SIMULATE_CASES],
    ids=[c[0] for c in SIMULATE_CASES],
)
def test_simulate_flag_refused_before_the_simulation(
    flags, needles, work, capsys, no_work
):
    refused_by_cli(["simulate", *flags, "--out", work / "out"], needles, capsys, work)


def test_simulate_out_is_a_file(work, capsys, no_work):
    refused_by_cli(
        ["simulate", "point", "--out", work / "demo.csv"],
        ["demo.csv is a file, not a folder"],
        capsys,
        work,
    )


def test_simulate_out_under_a_file(work, capsys, no_work):
    refused_by_cli(
        ["simulate", "point", "--out", work / "demo.csv" / "run"],
        ["demo.csv is a file, not a folder"],
        capsys,
        work,
    )


def test_simulate_out_cannot_be_written(work, capsys, no_work):
    # /proc takes no new folders, even for root (chmod does not stop root).
    refused_by_cli(
        ["simulate", "point", "--out", "/proc/kinrefine-run"],
        ["/proc/kinrefine-run", "cannot write beside it"],
        capsys,
        work,
    )


def test_bench_count_below_one(work, capsys):
    refused_by_cli(
        ["bench", "--repeats", "0"], ["--repeats", "at least 1"], capsys, work
    )


# ------------------------------------------------------------ output folders
def test_a_failed_run_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("a\n")
    before = folder_hash(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out, "simulate") as staged:
            (staged.path / "metrics.json").write_text("b\n")
            raise KeyboardInterrupt
    assert folder_hash(tmp_path) == before  # and no staging sibling is left


def test_a_rerun_replaces_the_earlier_run_whole(tmp_path):
    out = tmp_path / "out"
    with staged_output(out, "simulate") as staged:
        (staged.path / "metrics.json").write_text("a\n")
        (staged.path / "paths.png").write_text("a\n")
    assert json.loads((out / MANIFEST).read_text())["files"] == [
        "metrics.json",
        "paths.png",
    ]
    (out / "notes.txt").write_text("the user's\n")
    with staged_output(out, "simulate") as staged:
        (staged.path / "metrics.json").write_text("b\n")
    # Run a's figure is gone, run b's metrics are in, the user's file stays.
    assert sorted(p.name for p in out.iterdir()) == [
        MANIFEST,
        "metrics.json",
        "notes.txt",
    ]
    assert (out / "metrics.json").read_text() == "b\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_rerun_keeps_its_own_input(tmp_path):
    # demo writes out/policy.json; a rollout of it into out/ must not remove it.
    out = tmp_path / "out"
    with staged_output(out, "rollout") as staged:
        (staged.path / "policy.json").write_text("p\n")
    with staged_output(out, "rollout", inputs=[out / "policy.json"]) as staged:
        (staged.path / "rollout.csv").write_text("r\n")
    assert (out / "policy.json").read_text() == "p\n"


@pytest.mark.slow  # the rollout's plots: 3 s idle, 25 s on a loaded machine
def test_a_rollout_writes_its_manifest_last(work, capsys):
    out = work / "out"
    argv = ["rollout", work / "policy.json", "--out", out, "--duration", "0.5"]
    assert cli.main([str(a) for a in argv]) == 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["command"] == "rollout"
    # The earlier run's metrics.json had no manifest: it is not this run's.
    assert sorted(manifest["files"]) == ["rollout.csv", "rollout.pdf", "rollout.png"]
    assert f"wrote {out / 'rollout.csv'}" in capsys.readouterr().out
    assert sorted(p.name for p in work.iterdir()) == ["demo.csv", "out", "policy.json"]


# ----------------------------------------------- the whole process, as run
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (
            [
                "rollout",
                "{policy}",
                "--nu",
                "600",
                "--duration",
                "0.1",
                "--out",
                "{out}",
            ],
            "unstable CDMP step",
        ),
        (["simulate", "point", "--passes", "0", "--out", "{out}"], "--passes"),
    ],
    ids=["rollout-nu-600", "passes-0"],
)
def test_the_process_exits_2_without_a_traceback(argv, needle, work):
    names = {
        "policy": work / "policy.json",
        "csv": work / "demo.csv",
        "out": work / "out",
    }
    before = folder_hash(work)
    done = subprocess.run(
        [sys.executable, "-m", "kinrefine", *(a.format(**names) for a in argv)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert needle in done.stderr.strip().splitlines()[-1]
    assert folder_hash(work) == before


def test_no_writable_numba_cache_falls_back_with_one_warning(tmp_path):
    # HOME unset, NUMBA_CACHE_DIR where nothing can be written, and only
    # the user-provided locator allowed: what a read-only install without
    # a writable HOME leaves numba (root can write the install tree, so
    # the in-tree __pycache__ locator is taken out by name).
    env = {k: v for k, v in os.environ.items() if k != "HOME"}
    env["NUMBA_CACHE_DIR"] = "/proc/kinrefine-no-cache"
    env["NUMBA_CACHE_LOCATOR_CLASSES"] = "UserProvidedCacheLocator"
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "from kinrefine.systems import stack_kernel, station_kernels; "
            "print(stack_kernel.__name__, station_kernels.__name__)",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.count("numba finds no writable cache folder") == 1
    assert "Traceback" not in done.stderr


# ------------------------------------------------- faults in running systems
def test_the_cdmp_system_takes_a_huge_finite_nu(fitted):
    # nu = 1e6 asked 2.4e3 times the stable step; held at the bound, the
    # policy moves at its fastest stable pace and reaches the end intact.
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from kinrefine.systems.cdmp import IDX
    from kinrefine.systems.cdmp_system import BidirectionalCdmp

    dmp = fitted["dmp"]
    builder = DiagramBuilder()
    dut = builder.AddSystem(BidirectionalCdmp(dmp))
    nu = builder.AddSystem(ConstantVectorSource([1e6]))
    builder.Connect(nu.get_output_port(), dut.get_nu_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.05)
    context = dut.GetMyContextFromRoot(simulator.get_context())
    x = dut.GetOutputPort("state").Eval(context)
    assert np.all(np.isfinite(x))
    # Held at the stable bound, 0.05 s covers the path (nu_max = 83 at
    # tau = 2 s): the phase is at its end and the pose at the goal
    # within the fit's reproduction error (1 mm).
    assert dmp.max_step_nu(1e-3) == pytest.approx(2.0 / (1e-3 * 24.0))
    assert x[IDX.s] == pytest.approx(dmp.gains.phase_at_end, rel=1e-12)
    assert np.linalg.norm(x[IDX.p] - dmp.forward.g_p) < 1e-3


def test_the_cdmp_step_gives_nan_not_a_division_by_zero(fitted):
    from kinrefine.systems.cdmp import IDX

    dmp = fitted["dmp"]
    x = dmp.initial_state()
    x[IDX.q] = 0.0  # a collapsed quaternion: the state of a blown-up step
    y = dmp.step(x, 1.0, 1e-3)
    assert np.all(np.isnan(y[IDX.q]))


def test_the_learner_refuses_an_update_that_overflows(fitted):
    # Finite inputs, a result that is not: d K_l = 1e306 x 576 overflows.
    from kinrefine.systems.rls_learner import RlsCore, RlsParams

    dmp = fitted["dmp"]
    core = RlsCore(dmp, RlsParams(K_l=(576.0,) * 6), 1e-3)
    state = core.initial_state()
    x = dmp.kernels.forcing_vector(0.5)
    before = state.copy()
    with np.errstate(over="ignore", invalid="ignore"):
        refused = core.update(
            state, 1.0, 1.0, lambda: x, lambda: np.full(6, 1e306), np.full(6, 576.0)
        )
    assert refused
    n = dmp.num_kernels
    np.testing.assert_array_equal(state[: core.num_weights], before[: core.num_weights])
    np.testing.assert_array_equal(state[core.P_slice], before[core.P_slice])
    assert n * n == state[core.P_slice].size


def test_the_same_update_at_a_sane_gamma_is_applied(fitted):
    from kinrefine.systems.rls_learner import RlsCore, RlsParams

    dmp = fitted["dmp"]
    core = RlsCore(dmp, RlsParams(K_l=(576.0,) * 6, gamma=1.0), 1e-3)
    state = core.initial_state()
    x = dmp.kernels.forcing_vector(0.5)
    before = state.copy()
    refused = core.update(
        state, 1.0, 1.0, lambda: x, lambda: np.full(6, 1e-3), np.full(6, 576.0)
    )
    assert not refused
    assert not np.array_equal(state[: core.num_weights], before[: core.num_weights])


@pytest.mark.parametrize(
    ("W_entry", "P_diagonal", "healthy"),
    [
        (0.1, 1.0, True),
        (np.inf, 1.0, False),
        (np.nan, 1.0, False),
        (0.1, 0.0, False),
        (0.1, -1e-12, False),
        (0.1, np.inf, False),
    ],
)
def test_both_backends_guard_the_learner_alike(W_entry, P_diagonal, healthy):
    from kinrefine.systems import stack_kernel
    from kinrefine.systems.rls_learner import learner_healthy

    W = np.zeros((5, 6))
    W[2, 3] = W_entry
    P = np.eye(5)
    P[4, 4] = P_diagonal
    assert learner_healthy(W, P) is healthy
    assert stack_kernel.learner_healthy(W, P) is healthy


def test_the_hands_bound_is_the_operators_only():
    """``translational_stiffness`` names the hand's spring under ``operator``
    and the tool's impedance at the top of a point scenario: the hand's
    lower bound (it divides K_l of d') is matched on ``operator.``, and an
    impedance of 1 N/m stays allowed."""
    import dataclasses

    from kinrefine.diagrams.scenario_bounds import check_scenario_bounds

    scenario = point_scenario.PointScenario(
        variant="b", translational_stiffness=[1.0, 1.0, 1.0]
    )
    check_scenario_bounds(scenario, "point")
    limp = dataclasses.replace(
        scenario,
        operator=dataclasses.replace(scenario.operator, translational_stiffness=1.0),
    )
    with pytest.raises(ValueError, match=r"point\.operator\.translational_stiffness"):
        check_scenario_bounds(limp, "point")


# ------------------------------------------------- the Python API's bounds
def _replaced(scenario, dotted: str, value):
    """``scenario`` with the field at the dotted path ``dotted`` replaced."""
    import dataclasses

    name, _, rest = dotted.partition(".")
    if rest:
        value = _replaced(getattr(scenario, name), rest, value)
    return dataclasses.replace(scenario, **{name: value})


API_CASES = [
    (
        "point",
        "point_refinement",
        "run_point_refinement",
        "PointScenario",
        {"tool_mass_kg": 1e-12},
        ["make_point_diagram"],
        ["point.tool_mass_kg must be in [0.001, 1000] kg", "1e-12"],
    ),
    (
        # The hand's stiffness divides K_l of d' (variant b): 1e-3 N/m would
        # make it 5.8e5 kappa.
        "point-b-limp-hand",
        "point_refinement",
        "run_point_refinement",
        "PointScenario",
        {"variant": "b", "operator.translational_stiffness": 1e-3},
        ["make_point_diagram"],
        ["point.operator.translational_stiffness must be in [10, 1e+06] N/m", "0.001"],
    ),
    (
        "panda-pih",
        "panda_refinement",
        "run_panda_pih",
        "PandaPihScenario",
        {"gamma": 1e308},
        ["make_panda_station"],
        ["panda-pih.gamma must be in [0, 1000]", "1e+308"],
    ),
    (
        "panda-grinding",
        "panda_grinding",
        "run_panda_grinding",
        "PandaGrindingScenario",
        {"operator.push_gain": 1e9},
        ["fit_policy"],
        ["panda-grinding.operator.push_gain must be in [0, 5000]", "1000000000.0"],
    ),
    (
        "ur10-assembly",
        "ur10_assembly",
        "run_ur10_assembly",
        "Ur10AssemblyScenario",
        {"part_mass_kg": 1e-12},
        ["fit_policy", "make_ur10_station"],
        ["ur10-assembly.part_mass_kg must be in [0.001, 1000] kg", "1e-12"],
    ),
    (
        "ur10-assembly-limp-wrist-hand",
        "ur10_assembly",
        "run_ur10_assembly",
        "Ur10AssemblyScenario",
        {"operator.rotational_stiffness": 0.0},
        ["fit_policy", "make_ur10_station"],
        ["ur10-assembly.operator.rotational_stiffness must be in [0.1, 1e+06]"],
    ),
    (
        "dual-lwr-poles",
        "dual_lwr",
        "run_dual_lwr_poles",
        "DualLwrPolesScenario",
        {"gamma": 1e308},
        ["make_poles_station"],
        ["dual-lwr-poles.gamma must be in [0, 1000]", "1e+308"],
    ),
    (
        "dual-lwr-poles-arm-gains",
        "dual_lwr",
        "run_dual_lwr_poles",
        "DualLwrPolesScenario",
        {"station.arm_gains.translational": (1e9, 500.0, 500.0)},
        ["make_poles_station"],
        ["dual-lwr-poles.station.arm_gains.translational[0] must be in [0, 1e+06]"],
    ),
]


@pytest.mark.parametrize(
    ("module", "runner", "scenario_class", "changes", "builders", "needles"),
    [case[1:] for case in API_CASES],
    ids=[case[0] for case in API_CASES],
)
def test_python_api_runner_checks_the_bounds_first(
    module, runner, scenario_class, changes, builders, needles, monkeypatch, tmp_path
):
    """A scenario dataclass built in Python passes its own sign checks but
    not the scenario files' bounds: the runner refuses it, with the message
    the file and the command line give (one line), before it fits or builds
    anything (the functions that would are replaced by ones that fail the
    test) and without writing a file (the dual-LWR runner's ``out_dir``
    included)."""
    import importlib
    import inspect

    scenarios = importlib.import_module(f"kinrefine.diagrams.{module}")

    def started(*args, **kwargs):
        raise AssertionError("the runner built something before the bounds check")

    monkeypatch.setattr(CartesianDmp, "fit", started)
    for name in builders:
        monkeypatch.setattr(scenarios, name, started)
    scenario = getattr(scenarios, scenario_class)()
    for dotted, value in changes.items():
        scenario = _replaced(scenario, dotted, value)
    run = getattr(scenarios, runner)
    options = {}
    if "out_dir" in inspect.signature(run).parameters:
        options["out_dir"] = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    start = time.perf_counter()
    with pytest.raises(ValueError) as refused:
        run(scenario, **options)
    # Refused before any work: well under the second the CLI catalogue allows
    # (a fit alone takes longer).
    assert time.perf_counter() - start < 1.0
    message = str(refused.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message
    assert list(tmp_path.iterdir()) == []

"""Scenario files: the shipped ones, round trips, edits and the errors."""

import dataclasses
import json
import shutil

import pytest

from kinrefine.cli import main
from kinrefine.diagrams.dual_lwr import (
    DualLwrPolesScenario,
)
from kinrefine.diagrams.panda_grinding_scenario import (
    PandaGrindingScenario,
)
from kinrefine.diagrams.panda_pih_scenario import (
    PandaPihScenario,
)
from kinrefine.diagrams.point_scenario import (
    PointScenario,
)
from kinrefine.diagrams.scenario_files import (
    ScenarioFileError,
    dump_scenario,
    format_scenario,
    load_scenario,
    resolve_scenario_path,
    scenario_kind,
    shipped_scenarios,
)
from kinrefine.diagrams.ur10_scenario import (
    Ur10AssemblyScenario,
)


def test_shipped_files_are_the_builtin_scenarios():
    assert set(shipped_scenarios()) == {
        "point_a",
        "point_b",
        "point_c",
        "panda_pih",
        "panda_grinding",
        "ur10_assembly",
        "dual_lwr_poles",
    }


@pytest.mark.parametrize(
    ("name", "schema"),
    [("panda_pih", PandaPihScenario), ("panda_grinding", PandaGrindingScenario)],
)
def test_shipped_panda_file_equals_builtin_default(name, schema):
    dut = load_scenario(shipped_scenarios()[name])
    # Every field spelled out, each equal to the dataclass's default (so
    # `kinrefine simulate --scenario panda_pih` is `simulate panda-pih`).
    assert dut == schema()
    assert scenario_kind(dut) == name.replace("_", "-")
    text = shipped_scenarios()[name].read_text()
    body = [line for line in text.splitlines() if line and not line.startswith("#")]
    top = {line.split(":")[0].strip() for line in body if line.startswith("  ")}
    top = {key for key in top if not key.startswith("-")}
    fields = {item.name for item in dataclasses.fields(schema)}
    assert fields <= top, fields - top


def _spelled_out_keys(text: str) -> set[str]:
    """The dotted keys of a scenario file's mappings (below the kind)."""
    keys, path = set(), []
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith(("#", "-")) or ":" not in line:
            continue
        depth = (len(line) - len(line.lstrip())) // 2
        if depth == 0:
            continue
        path[depth - 1 :] = [stripped.split(":")[0]]
        keys.add(".".join(path))
    return keys


def _dataclass_keys(value, prefix="") -> set[str]:
    keys = set()
    for item in dataclasses.fields(value):
        keys.add(prefix + item.name)
        child = getattr(value, item.name)
        if dataclasses.is_dataclass(child):
            keys |= _dataclass_keys(child, f"{prefix}{item.name}.")
    return keys


@pytest.mark.parametrize(
    ("name", "schema"),
    [("dual_lwr_poles", DualLwrPolesScenario), ("ur10_assembly", Ur10AssemblyScenario)],
)
def test_generated_file_equals_builtin_default_and_its_generator(name, schema):
    """The dual-lwr-poles and ur10-assembly files are generated from the
    dataclass's defaults (python -m kinrefine.diagrams.scenario_comments):
    each loads as the default, spells out every key at every level with a
    comment, and is what the generator writes now (regenerate after a
    change of the defaults)."""
    from kinrefine.diagrams.scenario_comments import COMMENTS, HEADERS

    path = shipped_scenarios()[name]
    dut = load_scenario(path)
    assert dut == schema()
    kind = name.replace("_", "-")
    assert scenario_kind(dut) == kind
    text = path.read_text()
    assert _spelled_out_keys(text) == _dataclass_keys(schema())
    expected = format_scenario(schema(), COMMENTS[kind], HEADERS[kind])
    assert text == expected, (
        f"{path.name} is not what its generator writes: run "
        f"python -m kinrefine.diagrams.scenario_comments {kind}"
    )
    if kind == "dual-lwr-poles":
        # Every key commented (ur10-assembly's fields are still moving: a
        # new one is written without a comment until it gets one).
        undocumented = _dataclass_keys(schema()) - set(COMMENTS[kind])
        assert not undocumented, f"no comment for {sorted(undocumented)}"


def test_tuples_read_from_lists_and_round_trip(tmp_path):
    """yaml_load_typed has no tuples: the station's tuple fields and the
    ImpedanceGains' are YAML lists, handed back as tuples."""
    path = tmp_path / "poles.yaml"
    path.write_text(
        "dual-lwr-poles:\n"
        "  station:\n"
        "    start_position: [0.5, 0.05, 0.5]\n"
        "    arm_gains: {translational: [600, 600, 600]}\n"
        "  passes: [[[0.5, 0.3]]]\n"
    )
    dut = load_scenario(path)
    assert dut.station.start_position == (0.5, 0.05, 0.5)
    assert dut.station.arm_gains.translational == (600.0, 600.0, 600.0)
    # Left out: the scenario's defaults (the station logs at 1 ms).
    assert dut.station.arm_gains.rotational == (50.0, 50.0, 50.0)
    assert dut.station.log_period == 1e-3
    assert dut.passes == [[[0.5, 0.3]]]
    assert load_scenario(dump_scenario(dut, tmp_path / "copy.yaml")) == dut


@pytest.mark.parametrize("variant", ["a", "b", "c"])
def test_shipped_file_equals_builtin_default(variant):
    dut = load_scenario(shipped_scenarios()[f"point_{variant}"])
    default = PointScenario(variant=variant)
    # The files spell out the learner settings that the defaults leave to the
    # variant (None); they must be the variant's.
    learner = ("regressor", "learning_fraction", "gamma")
    for name in learner:
        assert getattr(dut, name) == default.learner_setting(name), name
    assert dut.operator_feels_tangent == default.feels_tangent()
    unset = dict.fromkeys((*learner, "operator_feels_tangent"))
    assert dataclasses.replace(dut, **unset) == default
    assert scenario_kind(dut) == "point"


def test_shipped_name_resolves_to_file():
    assert resolve_scenario_path("point_b") == shipped_scenarios()["point_b"]
    with pytest.raises(FileNotFoundError, match="no shipped scenario"):
        resolve_scenario_path("point_z")


def test_dump_then_load_round_trips(tmp_path):
    scenario = PointScenario(
        variant="c",
        displacement="d",
        passes=[[[0.5, 0.2], [1.0, 0.1]]],
        velocity_profile=[],
        translational_stiffness=[600.0, 400.0, 400.0],
        phase_controller=dataclasses.replace(PointScenario().phase_controller, k3=40),
    )
    dut = load_scenario(dump_scenario(scenario, tmp_path / "copy.yaml"))
    assert dut == scenario


def test_keys_left_out_keep_the_builtin_defaults(tmp_path):
    """A nested mapping merges into the scenario's default, not the class's:
    the operator's tolerance stays the scenario's 0.003 (OperatorParams'
    own default is 0.02)."""
    path = tmp_path / "short.yaml"
    path.write_text("point:\n  variant: b\n  operator: {push_gain: 100}\n")
    dut = load_scenario(path)
    expected = PointScenario(variant="b")
    expected.operator = dataclasses.replace(expected.operator, push_gain=100.0)
    assert dut == expected
    assert dut.operator.tolerance == 0.003


ERRORS = [
    # An unknown key: named with its path, the nearest key suggested.
    (
        "point:\n  operator: {tolerence: 0.01}\n",
        r"unknown key point\.operator\.tolerence; did you mean 'tolerance'\? "
        r"OperatorParams has the keys translational_stiffness, ",
    ),
    ("point:\n  bogus: 1\n", r"unknown key point\.bogus; PointScenario has the keys"),
    (
        "pont:\n  variant: a\n",
        r"unknown scenario kind 'pont' \(the top-level key\); expected one of "
        r"point, panda-pih, panda-grinding, ur10-assembly, dual-lwr-poles; "
        r"did you mean 'point'\?",
    ),
    # A wrong type: the expected type in words.
    (
        "point:\n  phase_controller: {k1: fast}\n",
        r"point\.phase_controller\.k1: expected a number, got 'fast'",
    ),
    ("point:\n  num_kernels: 2.5\n", r"point\.num_kernels: expected an integer"),
    (
        "point:\n  passes: 3\n",
        r"point\.passes: expected a list of lists of lists of numbers, got 3",
    ),
    (
        "point:\n  passes: [[[0.5, x]]]\n",
        r"point\.passes\[0\]\[0\]\[1\]: expected a number, got 'x'",
    ),
    (
        "point:\n  displacement: 3\n",
        r"point\.displacement: expected a string or null, got 3",
    ),
    (
        "point:\n  operator: {anticipate: 1}\n",
        r"point\.operator\.anticipate: expected true or false, got 1",
    ),
    # Out of range: the dataclasses' own validation, the key prefixed.
    (
        "point:\n  operator: {tolerance: -0.01}\n",
        r"point\.operator\.tolerance must be positive, got -0\.01",
    ),
    (
        "point:\n  phase_controller: {nu_max: 0}\n",
        r"point\.phase_controller\.nu_max must be positive, got 0\.0",
    ),
    (
        "point:\n  learning_fraction: 1.5\n",
        r"point\.learning_fraction must be in \[0, 1\], got 1\.5",
    ),
    ("point:\n  variant: d\n", r"point\.variant must be one of a, b, c; got 'd'"),
    (
        "point:\n  passes: [[[0.5, 0.2], [1.2, 0.2]]]\n",
        r"point\.passes\[0\]\[1\] must be \[to, speed\] with to in \[0, 1\] and "
        r"speed > 0, got \[1\.2, 0\.2\]",
    ),
    (
        "point:\n  velocity_profile: [[0.5, 0.1], [0.2, 0.1]]\n",
        r"point\.velocity_profile\[1\] progress must be greater than the "
        r"previous knot's",
    ),
    (
        "point:\n  translational_stiffness: [500, 500]\n",
        r"point\.translational_stiffness must be 3 positive numbers",
    ),
    ("- 1\n- 2\n", r"expected one top-level key naming the scenario kind"),
    # The Panda scenarios: unknown keys, wrong types and ranges, likewise.
    (
        "panda-pih:\n  grasp_ofset_m: 0.02\n",
        r"unknown key panda-pih\.grasp_ofset_m; did you mean 'grasp_offset_m'\? "
        r"PandaPihScenario has the keys num_kernels, ",
    ),
    (
        "panda-pih:\n  operator: {patiense: 1}\n",
        r"unknown key panda-pih\.operator\.patiense; did you mean 'patience'\?",
    ),
    (
        "panda-pih:\n  force_limit_N: high\n",
        r"panda-pih\.force_limit_N: expected a number, got 'high'",
    ),
    (
        "panda-pih:\n  passes: [[0.3, 0.15]]\n",
        r"panda-pih\.passes\[0\]\[0\]: expected a list of numbers, got 0\.3",
    ),
    (
        "panda-pih:\n  operator_feels_tangent: 0\n",
        r"panda-pih\.operator_feels_tangent: expected true or false, got 0",
    ),
    (
        "panda-pih:\n  force_limit_N: -1\n",
        r"panda-pih\.force_limit_N must be positive, got -1\.0",
    ),
    (
        "panda-pih:\n  learning_fraction: 2\n",
        r"panda-pih\.learning_fraction must be in \[0, 1\], got 2\.0",
    ),
    (
        "panda-pih:\n  regressor: rls\n",
        r"panda-pih\.regressor must be one of kernel, filtered, augmented; "
        r"got 'rls'",
    ),
    (
        "panda-pih:\n  passes: [[[0.3, 0.15], [1.5, 0.15]]]\n",
        r"panda-pih\.passes\[0\]\[1\] must be \[to, speed\] with to in \[0, 1\] "
        r"and speed > 0, got \[1\.5, 0\.15\]",
    ),
    (
        "panda-pih:\n  guide_speed_profile: [[0.8, 0.1], [0.7, 0.1]]\n",
        r"panda-pih\.guide_speed_profile\[1\] progress must be greater than the "
        r"previous knot's",
    ),
    (
        "panda-pih:\n  hole_depth_m: 0.02\n",
        r"panda-pih: need hole_depth_m > insertion_depth_m > 0",
    ),
    (
        "panda-grinding:\n  shoe_yaw: 90\n",
        r"unknown key panda-grinding\.shoe_yaw; did you mean 'shoe_yaw_deg'\?",
    ),
    (
        "panda-grinding:\n  shoe_position: 0.5\n",
        r"panda-grinding\.shoe_position: expected a list of numbers, got 0\.5",
    ),
    (
        "panda-grinding:\n  shoe_position: [0.5, 0.0]\n",
        r"panda-grinding\.shoe_position must be \[x, y, z\] \[m\]",
    ),
    (
        "panda-grinding:\n  pressing_compensation: yes please\n",
        r"panda-grinding\.pressing_compensation: expected true or false",
    ),
    (
        "panda-grinding:\n  band_progress: [0.9, 0.1]\n",
        r"panda-grinding\.band_progress must be \[start, end\] with "
        r"0 <= start < end <= 1, got \[0\.9, 0\.1\]",
    ),
    (
        "panda-grinding:\n  num_kernels: 1\n",
        r"panda-grinding\.num_kernels must be an integer >= 2, got 1",
    ),
    (
        "panda-grinding:\n  displacement: d_prime\n",
        r"panda-grinding\.displacement must be 'd' or 'd_double_prime'",
    ),
    # ur10-assembly: tuples, legs with a dwell, ranges.
    (
        "ur10-assembly:\n  housing_ofset_m: [0, 0, 0]\n",
        r"unknown key ur10-assembly\.housing_ofset_m; did you mean "
        r"'housing_offset_m'\?",
    ),
    (
        "ur10-assembly:\n  housing_offset_m: [0.003, 0.0]\n",
        r"ur10-assembly\.housing_offset_m must be \[x, y, z\] \[m\], 3 numbers",
    ),
    (
        "ur10-assembly:\n  passes: [[[0.7, 0.15, -1.0]]]\n",
        r"ur10-assembly\.passes\[0\]\[0\] must be \[to, speed\] or \[to, speed, "
        r"dwell\] with to in \[0, 1\] and speed > 0 \(dwell >= 0\)",
    ),
    (
        "ur10-assembly:\n  passes: [[[0.7]]]\n",
        r"ur10-assembly\.passes\[0\]\[0\] must be \[to, speed\] or \[to, speed, "
        r"dwell\], got \[0\.7\]",
    ),
    (
        "ur10-assembly:\n  free_space_learning_fraction: 1.5\n",
        r"ur10-assembly\.free_space_learning_fraction must be in \[0, 1\]",
    ),
    (
        "ur10-assembly:\n  gain_period_s: 0\n",
        r"ur10-assembly\.gain_period_s must be positive, got 0\.0",
    ),
    (
        "ur10-assembly:\n  phase_controller: {reversal_threshold: fast}\n",
        r"ur10-assembly\.phase_controller\.reversal_threshold: expected a number",
    ),
    # dual-lwr-poles: the nested station, its tuples and ImpedanceGains.
    (
        "dual-lwr-poles:\n  station: {spacng: 1.0}\n",
        r"unknown key dual-lwr-poles\.station\.spacng; did you mean 'spacing'\? "
        r"DualLwrScenario has the keys spacing, ",
    ),
    (
        "dual-lwr-poles:\n  station: {arm_gains: {translation: [1, 1, 1]}}\n",
        r"unknown key dual-lwr-poles\.station\.arm_gains\.translation; "
        r"did you mean 'translational'\? ImpedanceGains has the keys",
    ),
    (
        "dual-lwr-poles:\n  station: {start_position: 0.5}\n",
        r"dual-lwr-poles\.station\.start_position: expected a list of numbers, "
        r"got 0\.5",
    ),
    (
        "dual-lwr-poles:\n  station: {carry_offset: [0.1, x, 0.0]}\n",
        r"dual-lwr-poles\.station\.carry_offset\[1\]: expected a number, got 'x'",
    ),
    (
        "dual-lwr-poles:\n  station: {log_period: often}\n",
        r"dual-lwr-poles\.station\.log_period: expected a number or null",
    ),
    (
        "dual-lwr-poles:\n  held_arm: left\n",
        r"dual-lwr-poles\.held_arm: expected an integer, got 'left'",
    ),
    (
        "dual-lwr-poles:\n  station: {start_position: [0.5, 0.0]}\n",
        r"dual-lwr-poles\.station\.start_position must be \[x, y, z\] \[m\], "
        r"3 numbers, got \(0\.5, 0\.0\)",
    ),
    (
        "dual-lwr-poles:\n  station: {arm_gains: {rotational: [50, 0, 50]}}\n",
        r"dual-lwr-poles\.station\.arm_gains\.rotational stiffness must be 3 "
        r"positive numbers",
    ),
    (
        "dual-lwr-poles:\n  station: {relative_rotational_stiffness: [1e3, 1e3, 0]}\n",
        r"dual-lwr-poles\.station\.relative_rotational_stiffness\[2\] must be "
        r"positive, got 0\.0",
    ),
    (
        "dual-lwr-poles:\n  station: {time_step: 0}\n",
        r"dual-lwr-poles\.station\.time_step must be positive, got 0\.0",
    ),
    (
        "dual-lwr-poles:\n  station: {phase_controller: {nu_max: -1}}\n",
        r"dual-lwr-poles\.station\.phase_controller\.nu_max must be positive",
    ),
    (
        "dual-lwr-poles:\n  held_arm: 3\n",
        r"dual-lwr-poles\.held_arm must be 1 or 2, got 3",
    ),
    (
        "dual-lwr-poles:\n  passes: [[[1.0, 0.2]], [[0.0, -0.2]]]\n",
        r"dual-lwr-poles\.passes\[1\]\[0\] must be \[to, speed\] with to in "
        r"\[0, 1\] and speed > 0, got \[0\.0, -0\.2\]",
    ),
    (
        "dual-lwr-poles:\n  insertion_depth_m: 0.05\n",
        r"dual-lwr-poles\.insertion_depth_m must be in \[0, 0\.04\], got 0\.05",
    ),
    (
        "dual-lwr-poles:\n  regressor: batch\n",
        r"dual-lwr-poles\.regressor must be one of kernel, filtered, augmented",
    ),
]


@pytest.mark.parametrize(("text", "message"), ERRORS)
def test_bad_file_names_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioFileError, match=message) as error:
        load_scenario(path)
    assert str(error.value).startswith(f"{path}: ")


def test_cli_reports_a_bad_file_without_a_traceback(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("point:\n  operator: {tolerance: -0.01}\n")
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path)]) == 2
    assert "point.operator.tolerance must be positive" in capsys.readouterr().err


@pytest.mark.slow
def test_copied_and_edited_file_runs_with_its_edits(tmp_path, capsys):
    """Copy point_a.yaml, cut the pass plan to one forward leg, drop the
    velocity pass and set the learning gain to zero: the run has one pass,
    the session takes the leg's time, and nothing is learned."""
    path = tmp_path / "my_point.yaml"
    shutil.copy(shipped_scenarios()["point_a"], path)
    text = path.read_text()
    edits = {
        "  - [[0.6, 0.15], [0.3, 0.15], [1.0, 0.15]]\n  - [[0.0, 0.15]]\n"
        "  - [[1.0, 0.15]]\n": "  - [[1.0, 0.3]]\n",
        "velocity_profile: [[0.0, 0.1], [0.5, 0.25], [1.0, 0.1]]": (
            "velocity_profile: []"
        ),
        "learning_fraction: 1.0 ": "learning_fraction: 0.0 ",
        "k1: 0.1 ": "k1: 0.15",
    }
    for old, new in edits.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path.write_text(text)
    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(path), "--out", str(out), "--no-batch"]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["passes"] == [[[1.0, 0.3]]]
    assert metrics["scenario"]["phase_controller"]["k1"] == 0.15
    assert len(metrics["passes"]) == 2
    assert "velocity_pass" not in metrics
    # One leg of 1.0 progress at 0.3 /s (3.3 s), the 3 s press at the end
    # and the robot's lag behind the hand, within the operator's 4 s
    # patience at the end.
    assert 6.3 < metrics["simulation"]["simulated_time_s"] < 12.0
    # K_l = 0: the learner leaves the weights as they were, to rounding.
    before, after = metrics["passes"]
    assert after["position_rms_m"] == pytest.approx(before["position_rms_m"], rel=1e-9)
    # The run records the scenario it ran, itself a scenario file.
    assert load_scenario(out / "scenario.yaml") == load_scenario(path)


def _edit(path, edits):
    text = path.read_text()
    for old, new in edits.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path.write_text(text)


# Shortened as `kinrefine figures --quick` shortens them (analysis/figures.py,
# _quick_changes): one pass at twice the pace, no velocity pass, an operator
# who waits at most 1 s at a leg's end, a 30 s session.
PANDA_PIH_QUICK = {
    "  - [[0.3, 0.15], [1.0, 0.15]]\n  - [[0.3, 0.15], [1.0, 0.15]]\n": (
        "  - [[0.3, 0.3], [1.0, 0.3]]\n"
    ),
    "guide_speed_profile: [[0.75, 0.15], [0.82, 0.05]]": (
        "guide_speed_profile: [[0.75, 0.3], [0.82, 0.1]]"
    ),
    "velocity_profile: [[0.0, 0.15], [0.6, 0.25], [0.8, 0.1], [0.85, 0.04]]": (
        "velocity_profile: []"
    ),
    "patience: 2.0 ": "patience: 1.0 ",
    "max_session_time: 200.0 ": "max_session_time: 30.0 ",
}
PANDA_GRINDING_QUICK = {
    "  - [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]]\n"
    "  - [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]]\n": "  - [[1.0, 0.3]]\n",
    "velocity_profile: [[0.0, 0.15], [0.5, 0.25], [1.0, 0.15]]": (
        "velocity_profile: []"
    ),
    "patience: 2.0 ": "patience: 1.0 ",
    "max_session_time: 200.0 ": "max_session_time: 30.0 ",
}


@pytest.mark.slow
def test_copied_and_edited_panda_pih_file_runs_with_its_edits(tmp_path, capsys):
    """Copy panda_pih.yaml, shorten the session to one pass and displace the
    grasp further (12 mm slip instead of 10 mm): the run has one pass and
    its metrics record the edited grasp."""
    path = tmp_path / "my_pih.yaml"
    shutil.copy(shipped_scenarios()["panda_pih"], path)
    _edit(path, {**PANDA_PIH_QUICK, "grasp_offset_m: 0.01 ": "grasp_offset_m: 0.012"})
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(path), "--out", str(out)]) == 0
    assert "panda-pih: first attempt stopped" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["grasp_offset_m"] == 0.012
    assert metrics["scenario"]["passes"] == [[[0.3, 0.3], [1.0, 0.3]]]
    assert len(metrics["passes"]) == 2
    assert "velocity_pass" not in metrics
    # The larger slip still lands the tip beside the hole: the attempt trips.
    assert metrics["initial_attempt"]["tripped"]
    # The attempt (4-5 s), the pass back to 0.3 and down at 0.3 progress/s
    # (slowed to 0.1 at the hole: about 6 s), the operator's waits and the
    # final replay (about 6 s); measured 19.3 s with the 10 mm slip.
    assert 10.0 < metrics["simulation"]["simulated_time_s"] < 40.0
    # The run records the scenario it ran, itself a scenario file.
    assert load_scenario(out / "scenario.yaml") == load_scenario(path)


@pytest.mark.slow
def test_copied_and_edited_panda_grinding_file_runs_with_its_edits(tmp_path, capsys):
    """Copy panda_grinding.yaml, shorten it to one leg over the shoe and
    grind with 6 N instead of 5 N: the pressing depth follows the edit."""
    path = tmp_path / "my_grinding.yaml"
    shutil.copy(shipped_scenarios()["panda_grinding"], path)
    _edit(
        path, {**PANDA_GRINDING_QUICK, "nominal_force_N: 5.0 ": "nominal_force_N: 6.0"}
    )
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(path), "--out", str(out)]) == 0
    assert "panda-grinding: position RMS" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["nominal"]["force_N"] == 6.0
    assert metrics["nominal"]["band_N"] == pytest.approx([3.0, 9.0])
    # 6 N through the arm's 500 N/m in series with the contact's 5e4 N/m.
    assert metrics["nominal"]["pressing_depth_m"] == pytest.approx(
        6.0 / 500.0 + 6.0 / 5e4, rel=1e-12
    )
    assert metrics["scenario"]["passes"] == [[[1.0, 0.3]]]
    assert len(metrics["passes"]) == 2
    assert "velocity_pass" not in metrics
    assert load_scenario(out / "scenario.yaml") == load_scenario(path)


# One leg over the obstacle's near half at 1.5 times the pace, no insertion,
# an operator who waits at most 1 s: about 3 s simulated at the station's
# realtime factor of 0.2-0.3.
DUAL_LWR_POLES_QUICK = {
    "  passes:\n  - [[1.0, 0.2]]\n  - [[0.0, 0.2]]\n  - [[1.0, 0.2]]\n": (
        "  passes:\n  - [[0.5, 0.3]]\n"
    ),
    "insertion_depth_m: 0.02 ": "insertion_depth_m: 0.0  ",
    "max_session_time: 60.0 ": "max_session_time: 10.0 ",
}


@pytest.mark.slow
def test_copied_and_edited_dual_lwr_poles_file_runs_with_its_edits(tmp_path, capsys):
    """Copy dual_lwr_poles.yaml, shorten it to one leg without the insertion
    and move the obstacle's offset from 30 to 20 mm: the intended path
    follows the edit (the policy starts 20 mm from it at the bump's peak)."""
    path = tmp_path / "my_poles.yaml"
    shutil.copy(shipped_scenarios()["dual_lwr_poles"], path)
    _edit(
        path,
        {
            **DUAL_LWR_POLES_QUICK,
            "obstacle_offset_m: 0.03 ": "obstacle_offset_m: 0.02 ",
        },
    )
    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(path), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "dual-lwr-poles: position RMS" in captured.out
    assert captured.err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["obstacle_offset_m"] == 0.02
    assert metrics["scenario"]["passes"] == [[[0.5, 0.3]]]
    assert len(metrics["passes"]) == 2
    assert "insertion" not in metrics
    # The bump's peak, 20 mm off the policy (30 mm with the shipped file).
    assert metrics["passes"][0]["position_max_m"] == pytest.approx(0.02, rel=0.02)
    # 0.5 progress at 0.3 /s (1.7 s), the robot's lag and the hand's 1 s of
    # patience at the turn.
    assert 1.5 < metrics["simulation"]["simulated_time_s"] < 10.0
    assert load_scenario(out / "scenario.yaml") == load_scenario(path)

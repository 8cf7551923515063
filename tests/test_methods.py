"""The two methods of every scenario (``method: kinrefine | paper``,
:mod:`kinrefine.diagrams.methods`): each scenario's paper preset sets what
it says, a bad method is refused naming the key, a scenario file with
``method: paper`` loads and runs the preset, and one short pass of each
scenario in paper mode learns (slow: each is a session of 17-55 s of wall
time on the shared 2-core machine, 4 min in all).

The margins of the short runs are the first pass of the scan in
``docs/experiments/paper-method.md`` (the full default session in paper
mode at the preset's kappa, whose first pass is the short run's), with
room for the last-bit differences of another machine; the learning they
check is far from them.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from kinrefine.cli import main
from kinrefine.diagrams import (
    dual_lwr,
    dual_lwr_scenario,
    panda_grinding,
    panda_grinding_scenario,
    panda_pih_scenario,
    panda_refinement,
    point_refinement,
    point_scenario,
    ur10_assembly,
    ur10_scenario,
    ur10_station,
)
from kinrefine.diagrams.methods import (
    METHODS,
    check_method,
    method_metrics,
    with_method,
)
from kinrefine.diagrams.scenario_files import (
    ScenarioFileError,
    load_scenario,
    shipped_scenarios,
)

ROBOTS = {
    "panda-pih": (panda_pih_scenario.PandaPihScenario, panda_pih_scenario.PAPER_METHOD),
    "panda-grinding": (
        panda_grinding_scenario.PandaGrindingScenario,
        panda_grinding_scenario.PAPER_METHOD,
    ),
    "ur10-assembly": (ur10_scenario.Ur10AssemblyScenario, ur10_scenario.PAPER_METHOD),
    "dual-lwr-poles": (dual_lwr.DualLwrPolesScenario, dual_lwr.PAPER_METHOD),
}
SCHEMAS = [point_scenario.PointScenario] + [s for s, _ in ROBOTS.values()]


def _cases():
    """(name, paper scenario, its preset) for every scenario and variant."""
    for variant in "abc":
        scenario = point_scenario.PointScenario(variant=variant, method="paper")
        yield f"point-{variant}", scenario, point_scenario.paper_preset(scenario)
    for name, (schema, preset) in ROBOTS.items():
        yield name, schema(method="paper"), preset


CASES = list(_cases())


@pytest.mark.parametrize(
    ("name", "scenario", "preset"), CASES, ids=[c[0] for c in CASES]
)
def test_the_paper_preset_sets_its_keys_and_kinrefine_none(name, scenario, preset):
    run = with_method(scenario, preset)
    for key, value in preset.items():
        if key != "built_in":
            assert getattr(run, key) == value, key
    assert with_method(run, preset) == run  # idempotent: runner and station
    assert method_metrics(run, preset)["paper_method"]["kept"] == {}
    kinrefine = dataclasses.replace(scenario, method="kinrefine")
    assert with_method(kinrefine, preset) is kinrefine
    assert method_metrics(kinrefine, preset) == {}


@pytest.mark.parametrize(
    ("name", "scenario", "preset"), CASES, ids=[c[0] for c in CASES]
)
def test_the_paper_preset_is_eq_25_with_the_kernel_vector(name, scenario, preset):
    regressor = preset.get("regressor", preset.get("built_in", {}).get("regressor"))
    assert regressor == "kernel"
    assert 0.0 < preset["learning_fraction"] <= 1.0


def test_the_paper_presets_are_the_papers_displacements_and_stiffnesses():
    point = point_scenario.PAPER_METHOD
    assert [point[v]["displacement"] for v in "abc"] == [
        "d",
        "d_prime",
        "d_double_prime",
    ]
    assert point["a"]["translational_stiffness"] == [3000.0, 500.0, 500.0]
    assert point["c"]["translational_stiffness"] == [500.0, 500.0, 500.0]
    assert point["c"]["rotational_stiffness"] == [50.0, 50.0, 50.0]
    assert panda_pih_scenario.PAPER_METHOD["displacement"] == "d"
    assert panda_grinding_scenario.PAPER_METHOD["displacement"] == "d"
    for gains in (
        panda_pih_scenario.PANDA_PIH_GAINS,
        panda_grinding_scenario.GRINDING_GAINS,
    ):
        assert gains.translational == (3000.0, 500.0, 500.0)
    assert dual_lwr_scenario.LWR_GAINS.translational == (500.0, 500.0, 500.0)
    assert dual_lwr_scenario.LWR_GAINS.rotational == (50.0, 50.0, 50.0)
    # No compensation the paper does not describe.
    assert panda_grinding_scenario.PAPER_METHOD["pressing_compensation"] is False
    assert ur10_scenario.PAPER_METHOD["compliant_wrist"] is False


@pytest.mark.parametrize("schema", SCHEMAS, ids=lambda s: s.__name__)
def test_a_bad_method_is_refused_naming_the_key(schema):
    assert schema().method == "kinrefine"
    with pytest.raises(ValueError, match=r"^method must be one of kinrefine, paper; "):
        schema(method="Paper")
    with pytest.raises(ValueError, match=r"^method must be one of"):
        check_method(None)
    assert METHODS == ("kinrefine", "paper")


@pytest.mark.parametrize("kind", ["point", *ROBOTS])
def test_a_file_with_method_paper_loads(kind, tmp_path):
    path = tmp_path / "paper.yaml"
    path.write_text(f"{kind}:\n  method: paper\n")
    scenario = load_scenario(path)
    assert scenario.method == "paper"
    path.write_text(f"{kind}:\n  method: papers\n")
    with pytest.raises(ScenarioFileError, match="method"):
        load_scenario(path)


@pytest.mark.parametrize("stem", ["point_a", "point_b", "point_c"])
def test_a_shipped_point_file_switched_to_paper_runs_the_preset(stem, tmp_path):
    # The shipped files spell out the variant's learner (e.g. augmented,
    # kappa 1 on variant a); those count as left at the default.
    path = tmp_path / "paper.yaml"
    text = shipped_scenarios()[stem].read_text()
    assert text.count("  method: kinrefine\n") == 1
    path.write_text(text.replace("  method: kinrefine\n", "  method: paper\n"))
    scenario = load_scenario(path)
    run = with_method(scenario, point_scenario.paper_preset(scenario))
    for key, value in point_scenario.paper_preset(scenario).items():
        assert getattr(run, key) == value, key


def test_a_key_set_alongside_method_paper_is_kept():
    scenario = ur10_scenario.Ur10AssemblyScenario(method="paper", learning_fraction=0.1)
    run = with_method(scenario, ur10_scenario.PAPER_METHOD)
    assert run.learning_fraction == 0.1
    assert run.compliant_wrist is False
    entry = method_metrics(run, ur10_scenario.PAPER_METHOD)["paper_method"]
    assert entry["kept"] == {"learning_fraction": 0.1}
    assert entry["built_in"] == {"regressor": "kernel"}


def test_the_ur10_paper_station_learns_with_the_kernel_vector_and_a_rigid_part():
    # The UR10's regressor has no scenario key: the station reads it from
    # the method (PAPER_METHOD["built_in"]).
    for method, regressor in (("kinrefine", "filtered"), ("paper", "kernel")):
        scenario = ur10_scenario.Ur10AssemblyScenario(method=method, passes=[])
        station = ur10_station.make_ur10_station(
            ur10_scenario.fit_policy(scenario), scenario
        )
        assert station.stack.params.regressor == regressor
        assert (station.compliant is None) == (method == "paper")


def _finite(value) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def _check_first_pass(metrics, at_most):
    """The run's metrics are finite and its first pass brought the position
    RMS to at most ``at_most`` of pass 0's."""
    passes = metrics["passes"]
    assert len(passes) == 2
    assert _finite(passes)
    ratio = passes[1]["position_rms_m"] / passes[0]["position_rms_m"]
    assert ratio <= at_most, ratio


@pytest.mark.slow
def test_one_paper_pass_of_point_a_from_the_command_line(tmp_path):
    # Measured 9.26 -> (table) mm in the first pass at the preset's kappa.
    out = tmp_path / "out"
    argv = ["simulate", "point", "--method", "paper", "--passes", "1"]
    argv += ["--no-velocity-pass", "--no-batch", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["method"] == "paper"
    assert metrics["scenario"]["regressor"] == "kernel"
    assert metrics["scenario"]["displacement"] == "d"
    assert metrics["paper_method"]["keys"] == point_scenario.PAPER_METHOD["a"]
    _check_first_pass(metrics, FIRST_PASS_AT_MOST["point-a"])


FIRST_PASS_AT_MOST = {
    # Measured first-pass ratios at the preset's kappa (the scan's full
    # sessions, docs/experiments/paper-method.md), each bound about 0.1
    # above: room for another machine's last bits, while a pass that
    # learned nothing (ratio about 1) or a tenth less still fails.
    "point-a": 0.72,  # 9.26 -> 5.77 mm: 0.62
    "point-b": 0.5,  # 9.26 -> 3.77 mm: 0.41
    "point-c": 0.62,  # 9.26 -> 4.94 mm: 0.53
    "panda-pih": 0.6,  # 12.54 -> 6.38 mm: 0.51
    "panda-grinding": 0.65,  # 9.54 -> 5.19 mm: 0.54
    "dual-lwr-poles": 0.74,  # 11.21 -> 7.12 mm: 0.64
    "ur10-assembly": 0.95,  # 2.58 -> 2.21 mm: 0.86 (the bore's error stays)
}
"""Per scenario, the first pass's position RMS at most this fraction of pass
0's."""


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["b", "c"])
def test_one_paper_pass_of_point_b_and_c(variant):
    scenario = point_scenario.PointScenario(variant=variant, method="paper")
    scenario = dataclasses.replace(
        scenario, passes=scenario.passes[:1], velocity_profile=[]
    )
    result = point_refinement.run_point_refinement(scenario)
    assert result.metrics["scenario"]["regressor"] == "kernel"
    _check_learned(result, FIRST_PASS_AT_MOST[f"point-{variant}"])


def _check_learned(result, at_most):
    """The learner changed the forcing weights and the first pass met its
    margin (:func:`_check_first_pass`)."""
    change = result.refined_policy.forward.W - result.initial_policy.forward.W
    assert np.abs(change).max() > 0.0
    _check_first_pass(result.metrics, at_most)


def _first_pass(scenario):
    return dataclasses.replace(scenario, passes=scenario.passes[:1])


@pytest.mark.slow
def test_one_paper_pass_of_panda_pih():
    scenario = panda_pih_scenario.PandaPihScenario(method="paper")
    scenario = dataclasses.replace(_first_pass(scenario), velocity_profile=[])
    result = panda_refinement.run_panda_pih(scenario)
    assert result.metrics["scenario"]["regressor"] == "kernel"
    _check_learned(result, FIRST_PASS_AT_MOST["panda-pih"])


@pytest.mark.slow
def test_one_paper_pass_of_panda_grinding():
    scenario = panda_grinding_scenario.PandaGrindingScenario(method="paper")
    scenario = dataclasses.replace(_first_pass(scenario), velocity_profile=[])
    result = panda_grinding.run_panda_grinding(scenario, first_shoe_replay=False)
    assert result.metrics["scenario"]["pressing_compensation"] is False
    _check_learned(result, FIRST_PASS_AT_MOST["panda-grinding"])


@pytest.mark.slow
def test_one_paper_pass_of_ur10_assembly():
    scenario = _first_pass(ur10_scenario.Ur10AssemblyScenario(method="paper"))
    result = ur10_assembly.run_ur10_assembly(scenario)
    assert result.metrics["scenario"]["compliant_wrist"] is False
    assert result.metrics["paper_method"]["built_in"] == {"regressor": "kernel"}
    _check_learned(result, FIRST_PASS_AT_MOST["ur10-assembly"])
    # Above the bore (progress 0.7) the free-space pass learns the housing's
    # offset: measured 3.60 -> 1.83 mm (0.51).
    lateral = [p["lateral_error_m"]["0.7"] for p in result.metrics["passes"]]
    assert lateral[1] <= 0.6 * lateral[0], lateral


@pytest.mark.slow
def test_one_paper_pass_of_dual_lwr_poles():
    scenario = _first_pass(dual_lwr.DualLwrPolesScenario(method="paper"))
    result = dual_lwr.run_dual_lwr_poles(scenario)
    assert result.metrics["scenario"]["regressor"] == "kernel"
    _check_learned(result, FIRST_PASS_AT_MOST["dual-lwr-poles"])

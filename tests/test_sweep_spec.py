"""Sweep specs: expansion into runs, the run keys, and every refusal."""

import math

import numpy as np
import pytest

from kinrefine.analysis.sweep import classify_metrics, flatten_metrics
from kinrefine.analysis.sweep_spec import (
    SweepSpecError,
    is_success,
    load_spec,
    metric_value,
    select_runs,
    spec_from_document,
)
from kinrefine.analysis.sweep_summary import mean_interval, wilson_interval
from kinrefine.diagrams.scenario_files import ScenarioFileError


def spec(**keys):
    return spec_from_document({"scenario": "point", **keys}, "study.yaml")


def test_grid_ranges_and_seeds_are_crossed():
    dut = spec(
        factors={
            "learning_fraction": [0.5, 1.0],
            "operator.force_noise_std": {"linspace": [0.0, 0.6, 3]},
            "phase_controller.k1": {"logspace": [0.05, 0.2, 2]},
        },
        seeds=[4, 9],
    )
    assert len(dut.runs) == 2 * 3 * 2 * 2
    last = dut.runs[-1]
    assert last.factors == {
        "learning_fraction": 1.0,
        "operator.force_noise_std": 0.6,
        "phase_controller.k1": 0.2,
    }
    # The factors and the seed reach the validated scenario dataclass.
    assert last.scenario.learning_fraction == 1.0
    assert last.scenario.operator.force_noise_std == 0.6
    assert last.scenario.phase_controller.k1 == pytest.approx(0.2, rel=1e-12)
    assert (last.seed, last.scenario.operator.noise_seed) == (9, 9)
    assert [run.scenario.operator.force_noise_std for run in dut.runs[:12:4]] == [
        0.0,
        0.3,
        0.6,
    ]
    # logspace is geometric: the middle of 3 would be sqrt(0.05 * 0.2) = 0.1.
    three = spec(factors={"phase_controller.k1": {"logspace": [0.05, 0.2, 3]}})
    assert three.runs[1].scenario.phase_controller.k1 == pytest.approx(0.1, rel=1e-12)
    assert len({run.run_id for run in dut.runs}) == len(dut.runs)


def test_random_draws_follow_the_spec_seed_and_stay_in_range():
    document = {
        "factors": {
            "offset_end_m": {"uniform": [0.0, 0.015]},
            "gamma": {"loguniform": [0.5, 5.0]},
            "offset_middle_m": {"normal": [0.02, 0.001]},
            "learning_fraction": [0.5, 1.0],
        },
        "samples": 50,
        "seed": 7,
    }
    dut = spec(**document)
    assert len(dut.runs) == 100
    ends = np.array([run.scenario.offset_end_m for run in dut.runs])
    gammas = np.array([run.scenario.gamma for run in dut.runs])
    assert ends.min() >= 0.0 and ends.max() <= 0.015
    assert gammas.min() >= 0.5 and gammas.max() <= 5.0
    # 50 draws: the sample mean of N(0.02, 0.001) is within 4 standard
    # errors (0.001 / sqrt(50)) of 0.02 but for a 1e-4 chance.
    middles = np.array([run.factors["offset_middle_m"] for run in dut.runs[::2]])
    assert abs(middles.mean() - 0.02) < 4 * 0.001 / math.sqrt(50)
    # Each draw sets all random factors at once and is crossed with the grid.
    assert dut.runs[0].factors["offset_end_m"] == dut.runs[50].factors["offset_end_m"]
    again = spec(**document)
    assert [run.run_id for run in again.runs] == [run.run_id for run in dut.runs]
    other = spec(**{**document, "seed": 8})
    assert other.runs[0].run_id != dut.runs[0].run_id


def test_levels_set_bundles_of_keys_and_base_applies_to_every_run():
    dut = spec(
        scenario="point_b",
        base={"velocity_profile": [], "operator.patience": 2.0},
        factors={
            "method": {
                "levels": {
                    "paper": {"regressor": "kernel", "displacement": "d"},
                    "defaults": {},
                }
            }
        },
    )
    paper, defaults = dut.runs
    assert paper.factors == {"method": "paper"}
    assert (paper.scenario.regressor, paper.scenario.displacement) == ("kernel", "d")
    assert defaults.scenario.regressor == "filtered"  # point_b's
    assert all(run.scenario.velocity_profile == [] for run in dut.runs)
    assert all(run.scenario.operator.patience == 2.0 for run in dut.runs)
    assert all(run.scenario.variant == "b" for run in dut.runs)


def test_the_run_key_is_the_resolved_scenario():
    """Equal scenarios reached two ways have one key; any change moves it."""
    by_base = spec(base={"learning_fraction": 0.5})
    by_factor = spec(factors={"learning_fraction": [0.5]})
    assert by_base.runs[0].run_id == by_factor.runs[0].run_id
    changed = spec(base={"learning_fraction": 0.5, "operator.tolerance": 0.004})
    assert changed.runs[0].run_id != by_base.runs[0].run_id


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ({"factor": {}}, "unknown key 'factor'; did you mean 'factors'?"),
        (
            {"factors": {"operator.noise_sed": [1, 2]}},
            "unknown key point.operator.noise_sed; did you mean 'noise_seed'?",
        ),
        (
            {"factors": {"learning_fraction": [0.5, 2.0]}},
            "run 1 (learning_fraction=2): point.learning_fraction must be in [0, 1]",
        ),
        ({"factors": {"gamma": {"linspase": [1, 2, 3]}}}, "did you mean 'linspace'?"),
        ({"factors": {"gamma": {"uniform": [0.5, 3]}}}, "samples: required"),
        ({"factors": {"gamma": [1.0]}, "samples": 3}, "no factor is random"),
        ({"factors": {"operator.noise_seed": [1]}, "seeds": 2}, "give seeds instead"),
        ({"seeds": 2, "seed_key": "operator.seed"}, "no seed key 'operator.seed'"),
        ({"timeout_s": 0}, "timeout_s: must be positive"),
        ({"factors": {"gamma": [1.0, 1.0]}}, "resolve to the same scenario"),
        ({"success": {"metric": "a", "below": 1}}, "unknown key 'below'"),
        ({"scenario": "point_z"}, "no shipped scenario of that name"),
    ],
)
def test_bad_specs_are_refused_naming_the_key(document, message):
    with pytest.raises((SweepSpecError, ScenarioFileError)) as error:
        spec(**document)
    assert message in str(error.value)
    assert str(error.value).startswith("study.yaml")


def test_a_slice_keeps_the_runs_and_their_keys():
    whole = spec(
        factors={"learning_fraction": [0.5, 1.0], "variant": ["a", "c"]}, seeds=3
    )
    dut = select_runs(whole, ["variant=c", "learning_fraction=1", "seed=2"])
    (run,) = dut.runs
    assert (run.factors, run.seed) == ({"learning_fraction": 1.0, "variant": "c"}, 2)
    assert run in whole.runs  # same index and key: the whole spec resumes
    with pytest.raises(SweepSpecError, match="NAME one of learning_fraction"):
        select_runs(whole, ["kappa=1"])
    with pytest.raises(SweepSpecError, match="matches no run"):
        select_runs(whole, ["variant=b"])


def test_completed_runs_are_classified_from_their_metrics():
    dut = spec(metrics=["passes.-1.e"], success={"metric": "passes.-1.e", "max": 2})
    ok = classify_metrics(dut, {"passes": [{"e": 3.0}, {"e": 1.0}], "f": True})
    assert ok == (
        "ok",
        "",
        {
            "metrics.passes.0.e": 3.0,
            "metrics.passes.1.e": 1.0,
            "metrics.f": True,
            "metrics.passes.-1.e": 1.0,
        },
        True,
    )
    status, reason, _, success = classify_metrics(
        dut, {"passes": [{"e": 1.0}], "x": {"y": math.inf}}
    )
    assert (status, reason, success) == ("diverged", "metrics.x.y is inf", False)
    status, reason, _, _ = classify_metrics(dut, {"passes": []})
    assert (status, reason) == ("error", "metric 'passes.-1.e': no '-1' there")
    # The echo of the scenario is not a metric.
    assert flatten_metrics({"scenario": {"gamma": 1.0}, "a": [1, None, "x"]}) == {
        "metrics.a.0": 1
    }


def test_metric_paths_and_success():
    metrics = {"passes": [{"e": 3.0}, {"e": 1.0}], "replay": {"success": True}}
    assert metric_value(metrics, "passes.-1.e") == 1.0
    assert metric_value(metrics, "passes.0.e") == 3.0
    with pytest.raises(KeyError, match=r"passes\.2\.e"):
        metric_value(metrics, "passes.2.e")
    assert is_success(spec(success="replay.success").success, metrics)
    below = spec(success={"metric": "passes.-1.e", "max": 0.5}).success
    assert not is_success(below, metrics)
    assert is_success(spec().success, metrics)


@pytest.mark.parametrize(
    ("successes", "runs", "low", "high"),
    # Newcombe (1998), Statistics in Medicine 17, 857-872, Table I, method
    # 3 (Wilson score, no continuity correction), to his 4 decimals.
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611)],
)
def test_wilson_interval_matches_published_values(successes, runs, low, high):
    dut = wilson_interval(successes, runs)
    assert dut == pytest.approx((low, high), abs=5e-5)  # his rounding


@pytest.mark.parametrize("runs", [1, 3, 7, 100])
def test_wilson_interval_holds_an_all_or_nothing_proportion(runs):
    # The bounds at 0 and n successes are 0 and 1 in exact arithmetic; a
    # round-off above 0 (seen: 5.6e-17 at 0 of 3) put the rate outside its
    # interval and the success-rate figure's error bar negative.
    assert wilson_interval(0, runs)[0] == 0.0
    assert wilson_interval(runs, runs)[1] == 1.0


def test_t_interval_matches_the_table_quantile():
    # Two values 0 and 2: mean 1, s = sqrt(2), s / sqrt(n) = 1, and
    # t(0.975, 1 degree of freedom) = 12.706 (any t table, 3 decimals).
    mean, low, high = mean_interval([0.0, 2.0])
    assert mean == 1.0
    assert (low, high) == pytest.approx((1 - 12.706, 1 + 12.706), abs=5e-4)
    assert math.isnan(mean_interval([1.0])[1])


def test_a_spec_file_is_held_to_the_scenario_files_yaml_limits(tmp_path):
    # An alias bomb (9^11 nodes once expanded) is refused before it is
    # expanded, and a duplicate key is named with its line.
    lines = ["a0: &a0 [0.5, 0.2]"]
    lines += [
        f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 12)
    ]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join([*lines, "scenario: point_a", "factors: {x: *a11}"]))
    with pytest.raises(SweepSpecError, match=r"bomb\.yaml: .*more than 100000 nodes"):
        load_spec(bomb)
    twice = tmp_path / "twice.yaml"
    twice.write_text("scenario: point_a\nseeds: 2\nseeds: 3\n")
    with pytest.raises(SweepSpecError, match=r"twice\.yaml.*seeds"):
        load_spec(twice)

"""Every shipped scenario, run on its defaults, gives the metrics of the
regression fixture (``tests/default_metrics.py``).

panda_pih and ur10_assembly are compared in their own modules, on the
default sessions those run anyway; the others run here, each as a user runs
it (``kinrefine simulate --scenario NAME``, a process of its own).
"""

import pytest
from default_metrics import SCENARIOS, differences, expected, run_default

ELSEWHERE = ("panda_pih", "ur10_assembly")


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in SCENARIOS if n not in ELSEWHERE])
def test_the_default_metrics_are_the_fixture(name, tmp_path):
    rows = differences(run_default(name, tmp_path), expected(name))
    assert not rows, f"{name}: the default metrics changed:\n" + "\n".join(rows)


def test_the_comparison_finds_a_changed_number_and_a_missing_key():
    fixture = {"passes": [{"position_rms_m": 0.0125, "success": True}], "n": 3}
    assert differences(fixture, fixture) == []
    moved = {"passes": [{"position_rms_m": 0.0125 * (1 + 1e-5), "success": True}]}
    assert differences(moved, fixture) == [
        "metrics.n: missing",
        f"metrics.passes[0].position_rms_m: {0.0125 * (1 + 1e-5)!r}, expected 0.0125",
    ]
    # Round-off far below the tolerance is no change.
    assert differences({**fixture, "n": 3 + 1e-12}, fixture) == []


def test_machine_measurements_are_not_part_of_the_fixture():
    from default_metrics import deterministic

    metrics = {"simulation": {"wall_time_s": 3.0, "realtime_factor": 2.0, "t": 7.0}}
    assert deterministic(metrics) == {"simulation": {"t": 7.0}}


def test_every_shipped_scenario_has_a_fixture():
    from kinrefine.diagrams.scenario_files import shipped_scenarios

    assert sorted(SCENARIOS) == sorted(shipped_scenarios())
    for name in SCENARIOS:
        assert expected(name)["passes"], name

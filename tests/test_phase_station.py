"""The phase loop of eq (18) on the full ur10-assembly station."""

import pytest

from kinrefine.analysis import phase_station
from kinrefine.diagrams.ur10_scenario import (
    Ur10AssemblyScenario,
)


def test_the_check_scenario_changes_only_what_the_check_needs():
    dut = phase_station.check_scenario(2e4, 0.05)
    default = Ur10AssemblyScenario()
    assert dut.contact_stiffness == 2e4
    assert dut.phase_controller.k1 == 0.05
    assert dut.phase_controller.reversal_threshold == 0.0
    assert dut.phase_controller.k2 == default.phase_controller.k2
    assert dut.passes == []
    assert dut.force_limit_N == phase_station.NO_GUARD_N
    # The scenario's own default stays (a regression fixture pins it).
    assert default.contact_stiffness == 1e5
    with pytest.raises(ValueError, match="contact_stiffness"):
        phase_station.check_scenario(-1.0, 0.05)


@pytest.mark.slow
def test_station_prediction_takes_the_station_numbers():
    # At the rim the path runs straight down at 0.103 m/s; the arm's
    # vertical stiffness there 1.60e5 N/m (tcp_compliance); the rim four
    # point pairs of 5e4 N/m; the drive's push f_0 = 1/k1 + 1 N sets the
    # Hunt-Crossley damping 5 f_0: the fixed point is k1* = 0.0263 1/N
    # (rigid part).
    k1_star, params = phase_station.predicted_critical_gain(1e5, False)
    assert params.path_speed == pytest.approx(0.103, abs=1e-3)
    assert params.k_robot == pytest.approx(1.60e5, rel=1e-2)
    assert params.k_env == pytest.approx(2e5, rel=1e-6)
    assert params.c_env == pytest.approx(5.0 * (1.0 / k1_star + 1.0), rel=1e-5)
    assert k1_star == pytest.approx(0.0263, rel=1e-2)


@pytest.mark.slow
def test_station_reversal_rate_either_side_of_k1_star():
    # The station with the part rigid on the peg (the reduced loop's
    # assumptions), 1e5 N/m per geometry, hysteresis off.  At 0.7 k1* the
    # press settles: no reversal, the contact force within 1 N over the last
    # second.  At 1.4 k1* it chatters: nu reverses tens of times a second
    # (measured 78 /s) and the force swings by tens of newtons (56 N peak to
    # peak; docs/stability_phase.md).
    k1_star, _ = phase_station.predicted_critical_gain(1e5, False)
    below = phase_station.run_station_check(
        1e5, 0.7, k1_star=k1_star, compliant_wrist=False
    )
    above = phase_station.run_station_check(
        1e5, 1.4, k1_star=k1_star, compliant_wrist=False
    )
    assert below["contact_points"] == above["contact_points"] == 4
    assert below["reversal_rate"] == 0.0
    assert below["force_peak_to_peak"] < 1.0
    assert not below["oscillating"]
    assert above["reversal_rate"] > 10.0
    assert above["force_peak_to_peak"] > 10.0
    assert above["oscillating"]

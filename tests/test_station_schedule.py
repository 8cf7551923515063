"""The recalibrated gain schedule: its tables, and the station through a jump."""

import dataclasses

import pytest

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.learning_loop import pass_map_bound
from kinrefine.analysis.phase_station import check_scenario, station_loop_params
from kinrefine.analysis.station_schedule import (
    StationJump,
    jump_scenario,
    run_station_jump,
    station_phase_schedule,
)
from kinrefine.diagrams import ur10_assembly, ur10_scenario
from kinrefine.diagrams.scenario_files import scenario_from_document
from kinrefine.diagrams.ur10_gain_schedule import UR10_LEARNING_BOUND
from kinrefine.systems.phase_bound import delayed_crossing_gain
from kinrefine.systems.rls_learner import RlsParams


@pytest.mark.slow
def test_ur10_learning_bound_is_the_pass_map_it_names():
    # The shipped table is the pass map of ur10-assembly's learner on the
    # UR10's normal loop, rounded to 4 significant digits (5e-4 relative).
    dmp = ur10_scenario.fit_policy(ur10_scenario.Ur10AssemblyScenario())
    computed = pass_map_bound(
        AdmittanceLoopParams(), dmp, RlsParams(), nu_ref=UR10_LEARNING_BOUND.nu_ref
    )
    assert computed.k_env == UR10_LEARNING_BOUND.k_env
    assert computed.K_l == pytest.approx(UR10_LEARNING_BOUND.K_l, rel=5e-4)
    assert computed.source == UR10_LEARNING_BOUND.source


def test_station_phase_model_is_the_phase_stations():
    scenario = check_scenario(1e5, 0.03, compliant_wrist=False)
    schedule = station_phase_schedule(scenario)
    params = station_loop_params(scenario, 1.0)
    # One model: the schedule's bound is the station check's closed form
    # without the contact's damping (on the safe side).
    assert delayed_crossing_gain(params.k_env, schedule.model) == pytest.approx(
        delayed_crossing_gain(
            params.k_env, dataclasses.replace(schedule.model, c_env=params.c_env)
        ),
        rel=0.5,
    )
    assert schedule.model.k_robot == params.k_robot
    assert (schedule.k1_max, schedule.k2_max) == (0.03, 0.2)
    assert jump_scenario(1e5, "fixed").phase_controller.reversal_threshold == 0.5
    assert jump_scenario(1e5, "scheduled").phase_controller.reversal_threshold == 0.0
    with pytest.raises(ValueError, match="policy"):
        jump_scenario(1e5, "button")


def test_gain_schedule_keys_are_checked():
    for document, match in (
        ({"gain_schedule": "auto"}, "gain_schedule"),
        ({"schedule_margin": 1.0}, "schedule_margin"),
        ({"stiffness_jump_factor": 0.0}, "stiffness_jump_factor"),
        ({"stiffness_jump_pass": 0}, "stiffness_jump_pass"),
    ):
        with pytest.raises(ValueError, match=match):
            scenario_from_document({"ur10-assembly": document}, "test")


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["fixed_no_hysteresis", "scheduled"])
def test_rim_press_through_a_tenfold_stiffening(policy):
    # 1e5 -> 1e6 N/m per geometry (k_env at the rim 2e5 -> 2e6 N/m, k1*
    # 0.0219 -> 0.0195 /N).  Today's k1 = 0.03 sits 1.4 k1* and 1.5 k1*
    # there: measured, it holds before the jump and chatters after it
    # (95 reversals/s, 170 N peak to peak); the schedule lowers k1 below
    # k1* and holds (0 reversals/s, 0.02 N).  The verdict is
    # oscillation_metrics' (any reversal or a fast part over 1 N).
    result = run_station_jump(policy, StationJump(contact_stiffness=1e5))
    assert not result["before"]["oscillating"]
    after = result["after"]
    if policy == "scheduled":
        assert not after["oscillating"]
        assert after["k1"] < 0.7 * result["k1_star"]["after"]
    else:
        assert after["oscillating"]
        assert after["reversal_rate"] > 20.0


def test_the_replay_meets_the_contact_the_session_ended_on():
    base = ur10_scenario.Ur10AssemblyScenario()
    assert ur10_assembly.contact_after_session(base, True) is base
    jumping = dataclasses.replace(base, stiffness_jump_factor=10.0)
    assert ur10_assembly.contact_after_session(jumping, False) is jumping
    after = ur10_assembly.contact_after_session(jumping, True)
    assert after.contact_stiffness == 10.0 * base.contact_stiffness
    assert after.stiffness_jump_factor == 1.0

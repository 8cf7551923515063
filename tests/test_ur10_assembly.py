"""The UR10 assembly (``ur10-assembly``): the default session, and a
shortened one (one pass pressing on the rim, one free-space pass over the
descent).

The default session (the part on the compliant wrist, module docstring
"The compliant wrist") meets the success metric: a test asserts it on the
full session, about 106 s simulated in 100-110 s of wall time on the shared
2-core machine (one module fixture).  The shortened session checks: the
part, not the peg's box, collides with the housing; the attempt fails on
the rim; in contact on the rim the tangential loop does not chatter
(reversal threshold 0.5: no resynchronisation storm, a steady force below
the limit); the free-space pass learns the lateral offset above the bore.
32 s simulated, about 30-65 s of wall time.
"""

import dataclasses
import math

import numpy as np
import pytest
from default_metrics import as_written, differences, expected
from pydrake.math import RigidTransform, RotationMatrix

from kinrefine.diagrams.ur10_assembly import (
    contact_oscillation,
    run_ur10_assembly,
    write_outputs,
)
from kinrefine.diagrams.ur10_scenario import (
    Ur10AssemblyScenario,
    fit_policy,
    housing_pose,
    intended_path,
    scheduled_gain,
)
from kinrefine.diagrams.ur10_station import (
    make_ur10_station,
    part_obj,
    start_run,
)
from kinrefine.systems.human_operator import OperatorParams
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.tcp_signals import wrench_at_point

SHORT = Ur10AssemblyScenario(
    passes=[
        # From the attempt's stop (0.877, the CDMP backing off, direction -1):
        # up, down onto the rim, press until the hand's patience ends, back.
        [(0.8, 0.1), (0.9, 0.03), (0.78, 0.1)],
        # Free space: the hover and the descent, down to 2 mm above the entry.
        [(0.7, 0.15), (0.8, 0.1), (0.875, 0.04)],
    ],
    max_session_time=40.0,
    # The learning mechanism against the intended path: the operator who
    # sees it exactly, with the push of the measurements below (the default
    # operator perceives, and pushes up to 25 N).
    operator=OperatorParams(
        tolerance=0.003, patience=2.0, perception=OperatorPerception.exact()
    ),
)


@pytest.fixture(scope="module")
def session():
    return run_ur10_assembly(SHORT)


@pytest.fixture(scope="module")
def default_session():
    return run_ur10_assembly(Ur10AssemblyScenario())


def _station(scenario):
    return make_ur10_station(fit_policy(scenario), scenario)


def test_wrench_at_point_is_the_rigid_body_shift():
    F_A = np.array((0.1, -0.2, 0.3, 1.0, 2.0, -3.0))
    X_AB = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.0, 0.0, 0.08])
    F_B = wrench_at_point(F_A, X_AB)
    R_AB = X_AB.rotation().matrix()
    # Expressed back in A, the force is unchanged and the torque about B is
    # tau_A - p_AB x f (exact arithmetic up to round-off).
    np.testing.assert_allclose(R_AB @ F_B[3:], F_A[3:], atol=1e-15)
    np.testing.assert_allclose(
        R_AB @ F_B[:3], F_A[:3] - np.cross([0, 0, 0.08], F_A[3:]), atol=1e-15
    )


def test_the_criterion_tells_a_decaying_from_a_growing_oscillation():
    t = np.arange(0.0, 2.0, 1e-3)
    steady = 20.0 + 2.0 * np.exp(-5.0 * t) * np.sin(2 * np.pi * 30.0 * t)
    growing = 20.0 + 0.5 * np.exp(1.5 * t) * np.sin(2 * np.pi * 30.0 * t)
    assert contact_oscillation(t, steady)["stable"]
    verdict = contact_oscillation(t, growing)
    assert not verdict["stable"]
    assert verdict["growth"] > 10.0  # e^(1.5 x 1.9) = 17 over the windows
    assert contact_oscillation(t, np.zeros_like(t))["windows"] == 0


def test_the_intended_path_ends_at_the_displaced_housing():
    dmp = fit_policy(SHORT)
    target = intended_path(dmp, SHORT)
    end, _ = target.pose(1.0)
    expected = housing_pose(SHORT).translation() - [0, 0, SHORT.insertion_depth_m]
    # The fit's end pose is the demonstration's to ~0.1 mm.
    np.testing.assert_allclose(end, expected, atol=2e-4)
    start, _ = target.pose(0.0)
    np.testing.assert_allclose(start, dmp.initial_state()[0:3], atol=1e-9)


@pytest.mark.parametrize("compliant", [True, False])
def test_the_part_and_not_the_peg_collides_with_the_housing(compliant):
    dut = _station(dataclasses.replace(SHORT, compliant_wrist=compliant))
    context = dut.diagram.CreateDefaultContext()
    query = dut.plant.get_geometry_query_input_port().Eval(
        dut.plant.GetMyContextFromRoot(context)
    )
    inspector = query.inspector()
    tool_ids = dut.plant.GetCollisionGeometriesForBody(dut.tool.body)
    (peg,) = [i for i in tool_ids if i != dut.part_geometry_id]
    for wall in dut.housing.collision_geometry_ids:
        # A filter read through stale ids once excluded the part instead
        # (module docstring, "Findings").
        assert not inspector.CollisionFiltered(dut.part_geometry_id, wall)
        assert inspector.CollisionFiltered(peg, wall)
    if compliant:
        # The part is its own body under the device, overlapping the peg's
        # box: kept off it and off the arm's links.
        assert dut.compliant.body.index() != dut.tool.body.index()
        assert inspector.CollisionFiltered(dut.part_geometry_id, peg)
        for index in dut.plant.GetBodyIndices(dut.robot.model_instance):
            body = dut.plant.get_body(index)
            for geometry in dut.plant.GetCollisionGeometriesForBody(body):
                assert inspector.CollisionFiltered(dut.part_geometry_id, geometry)
    else:
        assert dut.compliant is None


def test_the_sensor_compensates_the_part_below_the_compliant_wrist():
    # At rest at the start pose the sensor's reading is the payload's
    # weight minus its compensation: the peg and the part (sensor_tool).
    # Measured |f| < 0.04 N; the part's own weight, if the compensation
    # left it out, would read 2.0 N.
    dut = _station(dataclasses.replace(SHORT, passes=[]))
    run = start_run(dut)
    run.simulator.AdvanceTo(0.3)
    log = dut.loggers["F_T"].FindLog(run.root)
    t = log.sample_times()
    force = log.data()[3:, (t > 0.1) & (t <= 0.3)]
    assert np.abs(force).max() < 0.2
    # The station's sensor (Station.sensor) is that wrist sensor: its own
    # F_S reads the same compensated payload, within the same bound.
    assert dut.sensor is dut.arm.ft_sensor
    F_S = dut.sensor.GetOutputPort("F_S").Eval(
        dut.sensor.GetMyContextFromRoot(run.root)
    )
    assert np.abs(F_S[3:]).max() < 0.2
    assert 0.15 < dut.compliant.mass < 0.25
    wrist = dut.loggers["wrist"].FindLog(run.root).data()
    assert np.abs(wrist[0:2]).max() < 0.5e-3  # the device hardly moves at rest


@pytest.mark.slow
def test_the_session_runs_and_nothing_is_nan(session, tmp_path):
    metrics = session.metrics
    flat = [
        v for entry in metrics["passes"] for v in entry.values() if isinstance(v, float)
    ]
    assert flat and all(math.isfinite(v) for v in flat)
    for log in (*session.logs.values(), *session.replay_logs.values()):
        assert np.all(np.isfinite(log.data()))
    names = {p.name for p in write_outputs(session, tmp_path)}
    assert {"metrics.json", "paths.png", "forces.png"} <= names


@pytest.mark.slow
def test_before_refinement_the_part_lands_on_the_rim(session):
    attempt = session.metrics["initial_attempt"]
    assert attempt["tripped"]
    # Stopped and backed off just above the entry (measured 0.6 mm above;
    # rigid part 0.9 mm), at the descent's crossing of the entry (measured
    # progress 0.878; the 3.6 mm offset is beyond the chamfer's 2.3 mm
    # catch, so the part's tip face lands on the rim: 69 N impact, the
    # device being axially stiff; rigid part 122 N).
    assert -2e-3 < attempt["depth_m"] < 0.0
    assert 0.86 < attempt["stop_progress"] < 0.89
    assert attempt["max_force_N"] > SHORT.force_limit_N


def test_the_gain_follows_nu_and_the_button():
    K_free, K_contact = np.full(6, 2.0), np.full(6, 1.0)
    below = SHORT.button_release_progress - 0.01
    np.testing.assert_allclose(
        scheduled_gain(K_free, K_contact, below, -0.5, SHORT), 1.0
    )
    np.testing.assert_allclose(
        scheduled_gain(K_free, K_contact, below, 1.7, SHORT), 2.0
    )
    above = SHORT.button_release_progress + 0.01
    # In contact the gain is constant (contact_gain_follows_nu False).
    np.testing.assert_allclose(
        scheduled_gain(K_free, K_contact, above, 0.1, SHORT), 1.0
    )


def test_the_part_is_a_chamfered_prism():
    text = part_obj(0.02, 0.08, 2e-3, sides=8)
    vertices = np.array(
        [
            [float(v) for v in line.split()[1:]]
            for line in text.splitlines()
            if line[0] == "v"
        ]
    )
    radii = np.hypot(vertices[:, 0], vertices[:, 1])
    tip = vertices[:, 2] == vertices[:, 2].max()
    np.testing.assert_allclose(radii[tip], 0.018, rtol=1e-12)
    np.testing.assert_allclose(radii[~tip], 0.02, rtol=1e-12)
    # The catch (chamfer + clearance) stays below the housing's offset: the
    # attempt must land on the rim.
    offset = np.hypot(*SHORT.housing_offset_m[:2])
    assert SHORT.part_chamfer_m + SHORT.clearance_m < offset


@pytest.mark.slow
def test_on_the_rim_the_contact_is_steady_without_chatter(session):
    rim = session.metrics["passes"][1]
    # Measured 10.0 N peak here (rigid part 15.1 N): the hand's push
    # balanced by the contact; fast-part RMS 0.11 N over 21 windows of 0.1
    # s.  Chatter between contact and separation is tens of newtons
    # (module docstring), so the bound is the criterion's 2 N.  Its growth
    # (last window over first, measured 0.59; rigid 1.02) is not asserted
    # here: at 0.1 N both windows are the hand's tremor, and their ratio
    # says nothing about chatter.
    assert 5.0 < rim["max_force_N"] < SHORT.force_limit_N
    assert rim["stability"]["amplitude_max_N"] < 2.0
    assert rim["stability"]["windows"] >= 10  # >= 1 s in contact
    # Reversal threshold 0.2 (before the collision fix): ~75 reversals a
    # second on the rim.  Now the operator's two turns (at 0.8 and on the
    # rim), one spare.
    assert rim["resynchronisations"] <= 3


@pytest.mark.slow
def test_the_free_space_pass_learns_the_offset_above_the_bore(session):
    before = session.metrics["passes"][0]["lateral_error_m"]
    after = session.metrics["passes"][-1]["lateral_error_m"]
    np.testing.assert_allclose(before["0.8"], 3.61e-3, atol=0.05e-3)
    # Measured 3.61 -> 1.22 (rim pass) -> 0.43 mm at progress 0.8 (rigid
    # part: 1.18, 0.41).
    assert after["0.8"] < 0.8e-3
    # The entry (0.88) improves less, being below the last turn: measured
    # 3.61 -> 1.56 -> 1.72 mm (far from the 0.3 mm clearance).
    assert after["0.88"] < 0.85 * before["0.88"]
    free = session.metrics["passes"][-1]
    # The path error to the intended path (issue: per pass in metrics.json)
    # falls: measured 2.58 -> 2.05 -> 1.91 mm RMS (as rigid).
    assert free["position_rms_m"] < 0.9 * session.metrics["passes"][0]["position_rms_m"]
    assert free["max_force_N"] == 0.0
    assert free["stability"]["stable"]
    assert free["resynchronisations"] <= 3


@pytest.mark.slow
def test_the_success_metric_is_reported(session):
    replay = session.metrics["final_replay"]
    assert {"depth_m", "max_force_N", "tripped", "success", "stability"} <= set(replay)
    expected = (
        not replay["tripped"]
        and abs(replay["depth_m"] - SHORT.insertion_depth_m) <= SHORT.depth_tolerance_m
        and replay["max_force_N"] < SHORT.force_limit_N
        and replay["stability"]["stable"]
    )
    assert replay["success"] == expected
    assert session.metrics["simulation"]["realtime_factor"] > 0.2


@pytest.mark.slow
def test_the_default_session_meets_the_success_metric(default_session):
    metrics = default_session.metrics
    replay = metrics["final_replay"]
    # The metric itself: not tripped, depth 30 +- 1 mm, peak below the 30
    # N guard, contact stable.
    assert replay["success"]
    assert not replay["tripped"]
    # Measured 29.8 mm: the CDMP's end pose, reached within 0.2 mm; 0.5 mm
    # notices a replay that stops short long before the metric's 1 mm.
    assert abs(replay["depth_m"] - 0.030) < 0.5e-3
    # Measured 18.2 N (kappa 0.1: 22.0 N): the walls guide the part
    # through the device (~15 N at the untaught 3 mm below 0.9).  25 N
    # keeps a margin to the guard for platform differences and catches a
    # drift towards it.
    assert replay["max_force_N"] < 25.0
    assert replay["stability"]["stable"]
    assert replay["stability"]["amplitude_max_N"] < 2.0
    # Measured 3.0 mm: the bore below 0.9 is taken by the device.
    assert 1e-3 < replay["wrist_deflection_max_m"] < 4e-3
    # The wall, the device and the arm in series (5e4, 5e3, 1.5e5 N/m).
    assert 4.0e3 < metrics["contact_stiffness_N_per_m"] < 4.8e3


@pytest.mark.slow
def test_the_default_entry_pass_teaches_the_entry(default_session):
    passes = default_session.metrics["passes"]
    before = passes[2]["lateral_error_m"]
    after = passes[-1]["lateral_error_m"]
    # Measured at the entry (0.88) 2.03 -> 0.33 mm, at 0.9 2.61 -> 0.24
    # mm.  Bounds: the chamfer catches 2.3 mm, but a replay meeting it off
    # the clearance hits it at ~0.1 m/s (module docstring, "Findings");
    # 1.0 mm is three times the measured error and still well inside the
    # capture.  Larger contact gains overshoot past the axis (0.2: 1.63 mm).
    assert after["0.88"] < 1.0e-3 < before["0.88"]
    assert after["0.9"] < 1.0e-3
    entry = passes[-1]
    # Measured 15.4 N peak, fast-part RMS 1.37 N, 11 reversals (the
    # operator's turns, ten in the plan).
    assert entry["max_force_N"] < SHORT.force_limit_N
    assert entry["stability"]["amplitude_max_N"] < 2.0
    assert entry["resynchronisations"] <= 14


@pytest.mark.slow
def test_the_default_metrics_are_the_fixture(default_session):
    # tests/default_metrics.py: the CLI's metrics.json is the session's metrics.
    rows = differences(as_written(default_session.metrics), expected("ur10_assembly"))
    assert not rows, "the default metrics changed:\n" + "\n".join(rows)

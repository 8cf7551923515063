"""The operator's visual estimate of the path (systems/operator_perception.py).

The error is reproducible by seed, has the configured bias and RMS, is
gone where a contact guides the tool, and reaches the hand; bad scenario
keys are refused with the key's name; a shortened session converges to the
perceived path.
"""

import itertools
import math

import numpy as np
import pytest

from kinrefine.diagrams.scenario_files import ScenarioFileError, load_scenario
from kinrefine.systems.human_operator import (
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.operator_perception import (
    CONTACT_RAMP,
    OperatorPerception,
    perceived_path,
)

DENSE = np.linspace(0.0, 1.0, 20001)

# Measured (point variant a, three passes, no velocity pass, the default
# perception): RMS to the perceived path 9.67 -> 3.15 -> 1.70 -> 1.45 mm,
# to the intended one 3.27 mm at the end; the bound sits 25 % above.
FINAL_TO_PERCEIVED_M = 1.8e-3


def _line():
    return TargetPath(
        progress=[0.0, 1.0],
        p=[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]],
        q=[[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]],
    )


def test_the_error_is_a_function_of_the_seed():
    a = OperatorPerception(seed=4).error(DENSE)
    assert np.array_equal(a, OperatorPerception(seed=4).error(DENSE))
    assert not np.allclose(a, OperatorPerception(seed=5).error(DENSE))


@pytest.mark.parametrize("bias_mm, noise_mm", [(2.0, 2.0), (0.5, 3.0), (4.0, 0.0)])
@pytest.mark.parametrize("seed", [0, 1, 17])
def test_the_error_has_the_configured_bias_and_rms(bias_mm, noise_mm, seed):
    perception = OperatorPerception(bias_mm=bias_mm, noise_mm=noise_mm, seed=seed)
    error = 1e3 * perception.error(DENSE)
    # The noise is zero-mean and scaled to its RMS on the 2001-point grid;
    # sampled finer, the linear interpolant keeps both within 0.5 %.
    mean = error.mean(axis=0)
    assert np.linalg.norm(mean) == pytest.approx(bias_mm, rel=5e-3, abs=1e-9)
    assert mean == pytest.approx(bias_mm * perception.bias_direction(), abs=1e-2)
    rms = np.sqrt(np.mean((error - mean) ** 2, axis=0))
    assert rms == pytest.approx([noise_mm] * 3, rel=5e-3, abs=1e-9)


def test_the_noise_has_the_configured_correlation_length():
    # A short correlation gives many correlation lengths on [0, 1], so one
    # draw's autocorrelation at lag l is near the model's exp(-1/2) = 0.61.
    length = 0.01
    noise = OperatorPerception(noise_mm=1.0, correlation=length).noise(DENSE)
    lag = round(length / (DENSE[1] - DENSE[0]))
    for scale, expected in ((1, math.exp(-0.5)), (3, math.exp(-4.5))):
        k = scale * lag
        r = np.mean(noise[:-k] * noise[k:]) / np.mean(noise * noise)
        assert r == pytest.approx(expected, abs=0.1)


def test_contact_takes_the_visual_error_out():
    perception = OperatorPerception(contact=[[0.6, 0.8]])
    error = perception.error(DENSE)
    inside = (DENSE >= 0.6) & (DENSE <= 0.8)
    assert np.all(error[inside] == 0.0)
    free = (DENSE <= 0.6 - CONTACT_RAMP) | (DENSE >= 0.8 + CONTACT_RAMP)
    assert np.array_equal(error[free], OperatorPerception().error(DENSE)[free])
    half = OperatorPerception(contact=[[0.6, 1.0]], contact_scale=0.5)
    assert half.error([0.9]) == pytest.approx(0.5 * OperatorPerception().error([0.9]))


def test_the_exact_operator_pulls_toward_the_intended_path():
    line = _line()
    assert perceived_path(line, OperatorPerception.exact()) is line
    params = OperatorParams(perception=OperatorPerception.exact())
    dut = HumanOperator(line, [Leg(to=1.0)], params)
    assert dut.perceived_target is line and dut.target is line


def test_the_hand_pulls_toward_the_perceived_path():
    line = _line()
    dut = HumanOperator(line, [Leg(to=1.0)], OperatorParams())
    assert dut.target is line
    perceived = dut.perceived_target
    for sigma in (0.0, 0.3, 0.77, 1.0):
        p, q = perceived.pose(sigma)
        assert p == pytest.approx(
            line.pose(sigma)[0] + dut.params.perception.error([sigma])[0], abs=1e-12
        )
        assert q == pytest.approx(line.pose(sigma)[1])
    # p_WH, the hand's reference, is on the perceived path.
    context = dut.CreateDefaultContext()
    assert dut.get_p_WH_output_port().Eval(context) == pytest.approx(
        perceived.pose(0.0)[0], abs=1e-12
    )


def test_a_sparse_path_keeps_its_shape_under_the_error():
    line = _line()
    moved = perceived_path(line, OperatorPerception())
    error = OperatorPerception().error(DENSE)
    positions = np.array([moved.pose(s)[0] - line.pose(s)[0] for s in DENSE[::37]])
    assert positions == pytest.approx(error[::37], abs=1e-9)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("bias_mm", -1.0, "point.operator.perception.bias_mm must be non-negative"),
        ("bias_mm", 80.0, "point.operator.perception.bias_mm must be in [0, 50] mm"),
        ("noise_mm", 51.0, "point.operator.perception.noise_mm must be in [0, 50] mm"),
        (
            "correlation",
            0.0,
            "point.operator.perception.correlation must be a positive",
        ),
        ("correlation", 0.001, "point.operator.perception.correlation must be in"),
        ("seed", -3, "point.operator.perception.seed must be a non-negative integer"),
        ("contact", [[0.5, 0.2]], "point.operator.perception.contact[0] must be"),
        ("contact_scale", 2.0, "point.operator.perception.contact_scale must be in"),
    ],
)
def test_a_bad_perception_key_is_refused_by_name(tmp_path, key, value, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"point:\n  operator:\n    perception:\n      {key}: {value}\n")
    with pytest.raises(ScenarioFileError) as raised:
        load_scenario(path)
    assert message in str(raised.value)
    assert "\n" not in str(raised.value)


def test_an_unknown_perception_key_is_refused_by_name(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("point:\n  operator:\n    perception:\n      noise: 1.0\n")
    with pytest.raises(ScenarioFileError, match=r"point\.operator\.perception"):
        load_scenario(path)


def test_a_scenario_file_sets_the_perception(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(
        "point:\n  operator:\n    perception:\n"
        "      bias_mm: 0.0\n      noise_mm: 3.5\n      correlation: 0.1\n"
        "      seed: 9\n"
    )
    perception = load_scenario(path).operator.perception
    assert perception == OperatorPerception(
        bias_mm=0.0, noise_mm=3.5, correlation=0.1, seed=9
    )


@pytest.fixture(scope="module")
def perceiving_session():
    from kinrefine.diagrams.point_refinement import (
        run_point_refinement,
    )
    from kinrefine.diagrams.point_scenario import (
        PointScenario,
    )

    scenario = PointScenario(
        variant="a",
        passes=[[(1.0, 0.15)], [(0.0, 0.15)], [(1.0, 0.15)]],
        velocity_profile=[],
    )
    return scenario, run_point_refinement(scenario, max_time=80.0)


@pytest.mark.slow
def test_a_shortened_session_converges_to_the_perceived_path(perceiving_session):
    from kinrefine.diagrams.session import policy_error

    scenario, result = perceiving_session
    perceived = perceived_path(result.target, scenario.operator.perception)
    to_perceived = [
        policy_error(snapshot["policy"], perceived)["position_rms_m"]
        for snapshot in result.snapshots
    ]
    to_intended = policy_error(result.refined_policy, result.target)
    assert len(to_perceived) == 4
    assert all(b < a for a, b in itertools.pairwise(to_perceived))
    assert to_perceived[-1] < FINAL_TO_PERCEIVED_M
    # The policy cannot be better than the operator sees: toward the intended
    # path it keeps about the visual error (2 mm bias + 2 mm RMS, less the
    # part along the path, which the hand does not pull).
    assert to_intended["position_rms_m"] > to_perceived[-1]

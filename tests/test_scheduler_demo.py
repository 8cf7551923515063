"""The gain scheduler on the UR10 loop through a tenfold stiffening (issue 5, 6)."""

import json
import math

import pytest

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.scheduler_demo import (
    GAIN_POLICIES,
    HOUSING_STIFFNESS,
    StiffnessJumpScenario,
    plot_scheduler_demo,
    run_scheduler_demo,
    run_stiffness_jump,
    scheduler_report,
)
from kinrefine.analysis.stability_cli import scheduler_summary
from kinrefine.analysis.stability_multibody import MultibodyLoop
from kinrefine.diagrams.style import paper_style


@pytest.fixture(scope="module")
def loop():
    return MultibodyLoop(AdmittanceLoopParams())


@pytest.fixture(scope="module")
def demo(loop):
    # The station's arm and signals (the default, what the CLI writes).
    return run_scheduler_demo(loop=loop)


def test_scenario_is_the_housing_after_a_tenfold_jump():
    dut = StiffnessJumpScenario()
    # Two geometries of the default 1e5 N/m point stiffness in series.
    assert HOUSING_STIFFNESS == pytest.approx(5e4, rel=1e-12)
    assert dut.k_after == pytest.approx(HOUSING_STIFFNESS, rel=1e-12)
    assert dut.k_after / dut.k_before == pytest.approx(10.0, rel=1e-12)
    with pytest.raises(ValueError, match="4 s after the jump"):
        StiffnessJumpScenario(t_jump=9.0)
    with pytest.raises(ValueError, match="policy"):
        run_stiffness_jump("adaptive")
    with pytest.raises(ValueError, match="arm must be one of"):
        run_stiffness_jump("safe", arm="panda")


@pytest.mark.slow
def test_scheduled_gain_stays_stable_where_the_free_motion_gain_diverges(demo):
    runs = demo.runs
    scheduled, free, safe = (runs[p] for p in GAIN_POLICIES)
    # The free-motion gain is 0.1 K_l* against the operator's 800 N/m: 4.6
    # K_l* of the stiff part (K_l* ~ 1 / k_eff), where the linearisation
    # predicts a growth of 2.0 /s.  It grows until the elbow's 150 N m
    # effort limit binds, 2.09 s after the jump (measured), 6.2 times the
    # first second's peak by then.
    assert free.divergent
    assert free.stopped_at is not None
    assert demo.scenario.t_jump < free.stopped_at < demo.scenario.t_jump + 4.0
    assert free.growth() > 2.0
    # The scheduled and the safe gain decay: the last second's peak against
    # the first second's after the jump, 3.4e-3 and 2.8e-3 measured (decay
    # rates ~1 /s over 5 s); 0.05 leaves an order of magnitude.
    for run in (scheduled, safe):
        assert not run.divergent and run.stopped_at is None
        assert run.growth() < 0.05
    # On the stiff part the scheduled gain is the safe one (0.1 K_l* of
    # k_after by closed form (d), which is the UR10 loop's K_l* to 0.5 %).
    assert scheduled.K_l[-1] == pytest.approx(safe.K_l[-1], rel=0.01)


@pytest.mark.slow
def test_scheduled_gain_learns_faster_than_the_safe_gain_where_soft(demo, loop):
    scenario = demo.scenario
    scheduled, safe = demo.runs["scheduled"], demo.runs["safe"]
    soft = (0.0, scenario.t_jump)
    # The scheduler identifies the soft contact within ~0.2 s and sets 0.1
    # K_l*(5e3 N/m), 7.7 times the safe gain (series springs: K_l* of 5e3
    # against 5e4 N/m in series with the arm's 1.5e5 N/m).  From the
    # station's signals the estimate wanders by 0.9 % (measured) as the
    # motion slows; 2 % for it.
    K_soft = scheduled.K_l[(scheduled.t > 1.0) & (scheduled.t < scenario.t_jump)]
    assert K_soft.min() == pytest.approx(0.1 * loop.critical_gain(5e3), rel=0.02)
    assert K_soft.max() == pytest.approx(K_soft.min(), rel=0.02)
    assert K_soft.min() / safe.K_l[0] > 7.0
    # Learning speed: |F| below 10 % of its peak for good after 2.69 s
    # (measured) with the scheduled gain; the safe gain leaves 66 % of it
    # after the 6 s of the soft part (a decay time of ~8 s).
    assert scheduled.settling_time(*soft, 0.1) < 4.0
    assert safe.settling_time(*soft, 0.1) == math.inf
    assert scheduled.residual(*soft) < 0.01
    assert safe.residual(*soft) > 0.5
    # On the stiff part the two gains are the same: 2.64 s against 2.53 s
    # (the scheduler reaches the new estimate within ~0.3 s of the jump).
    stiff = (scenario.t_jump, scenario.duration)
    assert scheduled.settling_time(*stiff, 0.1) < 1.2 * safe.settling_time(*stiff, 0.1)


@pytest.mark.slow
def test_estimate_is_the_true_stiffness_before_and_after(demo, loop):
    scheduled = demo.runs["scheduled"]
    t_jump = demo.scenario.t_jump
    # From the station's measurements (TCP pose, wrist sensor with the
    # peg's inertial force in it, sampled a tick apart): 0.37 % and 0.27 %
    # high measured; 1 % for them.
    before = scheduled.k_env_hat[scheduled.t < t_jump][-1]
    assert before == pytest.approx(demo.scenario.k_before, rel=0.01)
    assert scheduled.k_env_hat[-1] == pytest.approx(demo.scenario.k_after, rel=0.01)
    # With the environment's exact x and F (the analysis arm) only the prior
    # (weight 0.1 dz^2, forgotten by 0.9 per accepted sample) and the first
    # sample after the jump, which mixes the two springs, are left: 1e-3.
    short = StiffnessJumpScenario(t_jump=2.0, duration=6.0)
    dut = run_stiffness_jump("scheduled", short, loop=loop, arm="analysis")
    assert dut.k_env_hat[dut.t < 2.0][-1] == pytest.approx(short.k_before, rel=1e-3)
    assert dut.k_env_hat[-1] == pytest.approx(short.k_after, rel=1e-3)
    assert not dut.divergent


@pytest.mark.slow
def test_report_is_json_and_carries_the_verdicts(demo, tmp_path):
    dut = json.loads(json.dumps(scheduler_report(demo)))
    assert set(dut["runs"]) == set(GAIN_POLICIES)
    verdicts = {p: run["divergent"] for p, run in dut["runs"].items()}
    assert verdicts == {"scheduled": False, "free_motion": True, "safe": False}
    # null: the safe gain does not settle within the soft part.
    assert dut["runs"]["safe"]["soft_settling_time"] is None
    assert dut["scenario"]["k_after"] == pytest.approx(5e4, rel=1e-12)
    assert len(dut["runs"]["scheduled"]["t"]) == len(dut["runs"]["scheduled"]["F"])
    summary = scheduler_summary(dut).splitlines()
    assert summary[2].startswith("| scheduled |") and "| stable |" in summary[2]
    assert "free_motion" in summary[3] and "divergent (effort limit at" in summary[3]
    assert "> part, 0.66" in summary[4]
    with paper_style():
        written = plot_scheduler_demo(dut, tmp_path / "jump")
    assert all(path.stat().st_size > 1000 for path in written)

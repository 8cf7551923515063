"""The tick breakdown: exclusive callback times, and the timers leave no trace."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer

from kinrefine.analysis.tick_breakdown import (
    CallbackTimes,
    tick_breakdown,
    timed_callbacks,
)


class _Clock:
    """A clock that advances by ``tick`` at every reading."""

    def __init__(self, tick=1.0):
        self.now, self.tick = 0.0, tick

    def __call__(self):
        self.now += self.tick
        return self.now


def test_a_callback_is_charged_its_time_less_the_timed_callbacks_it_triggers():
    clock = _Clock()
    times = CallbackTimes(clock)
    inner = times.wrap("inner", lambda: clock())  # one reading inside: 1 s
    outer = times.wrap("outer", lambda: (clock(), inner(), clock()))
    outer()
    # outer's clock reads: start 1, (own 2), inner start 3, (inner's own 4),
    # inner end 5, (own 6), end 7: 6 s in all, inner's 2 of them.
    assert times.seconds["inner"] == pytest.approx(2.0)
    assert times.seconds["outer"] == pytest.approx(4.0)
    assert times.calls == {"inner": 1, "outer": 1}
    times.reset()
    assert not times.seconds and not times.calls


def test_an_exception_in_a_callback_still_balances_the_timers():
    times = CallbackTimes(_Clock())

    def fails():
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        times.wrap("fails", fails)()
    after = times.wrap("after", lambda: None)
    after()
    # "after" is not charged as nested inside "fails": the stack was popped.
    assert times.calls == {"fails": 1, "after": 1}
    assert times.seconds["after"] == pytest.approx(1.0)


class _Counter(LeafSystem):
    """A discrete counter with an output port and an output of its square."""

    def __init__(self):
        super().__init__()
        self._state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            1e-3,
            0.0,
            lambda context, state: state.get_mutable_vector().SetAtIndex(
                0, context.get_discrete_state_vector()[0] + 1.0
            ),
        )
        self.DeclareVectorOutputPort(
            "count",
            1,
            lambda context, out: out.SetAtIndex(
                0, context.get_discrete_state_vector()[0]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )


def _counting_diagram():
    from pydrake.systems.primitives import LogVectorOutput

    builder = DiagramBuilder()
    counter = builder.AddSystem(_Counter())
    LogVectorOutput(counter.get_output_port(), builder, publish_period=1e-3)
    return Simulator(builder.Build())


def test_systems_built_inside_are_timed_and_the_framework_is_restored():
    originals = {
        name: getattr(LeafSystem, name)
        for name in (
            "DeclareVectorOutputPort",
            "DeclareAbstractOutputPort",
            "DeclarePeriodicDiscreteUpdateEvent",
        )
    }
    import kinrefine.systems.fs_impedance as fs_impedance

    with timed_callbacks() as times:
        simulator = _counting_diagram()
        # kinrefine modules' ValueProducer is the timed one inside.
        assert fs_impedance.ValueProducer is not ValueProducer
    for name, original in originals.items():
        assert getattr(LeafSystem, name) is original, name
    assert fs_impedance.ValueProducer is ValueProducer
    simulator.AdvanceTo(0.0095)
    # Ten updates (t = 0, ..., 9 ms); the logger samples at the same times,
    # each sample a new count (0, ..., 9): the output port's calc, 10 times.
    assert times.calls["_Counter update"] == 10
    assert times.calls["_Counter count"] == 10
    # A system built after the context is not timed.
    before = dict(times.calls)
    _counting_diagram().AdvanceTo(0.005)
    assert dict(times.calls) == before


def test_the_arguments_are_checked():
    with pytest.raises(ValueError, match="chunks"):
        tick_breakdown(lambda: None, chunks=0)
    with pytest.raises(ValueError, match="chunk_s"):
        tick_breakdown(lambda: None, chunk_s=0.0)


@pytest.fixture(scope="module")
def pih_breakdown():
    from kinrefine.analysis.scenario_bench import scenario_benches

    bench = scenario_benches(["panda-pih"])["panda-pih"]
    return tick_breakdown(lambda: bench.start(None), chunks=2, chunk_s=0.05)


@pytest.mark.slow
def test_the_panda_station_tick_is_split_by_its_callbacks(pih_breakdown):
    report = pih_breakdown
    callbacks = report["callbacks"]
    # The call counts are the diagram's structure, not timing: the
    # controller's kinematics and law once a tick, the operator's wrench
    # twice (the plant reads it before its step, the drive and the learner
    # after it), every station system's update once.
    calls = {label: row["calls_per_tick"] for label, row in callbacks.items()}
    assert calls["FsImpedanceController _calc_kinematics"] == pytest.approx(1.0)
    assert calls["FsImpedanceController _calc_torques"] == pytest.approx(1.0)
    assert calls["HumanOperator _calc_wrenches"] == pytest.approx(2.0)
    for system in (
        "RefinementStack",
        "HumanOperator",
        "AutonomousDrive",
        "WristForceTorqueSensor",
    ):
        assert calls[f"{system} update"] == pytest.approx(1.0), system
    # The split adds up: per system and in all; the rest (the plant and
    # Drake's dispatch) is what the timed tick leaves.
    assert sum(report["systems"].values()) == pytest.approx(
        report["callbacks_us_per_tick"]
    )
    assert report["rest_us_per_tick"] == pytest.approx(
        report["timed_mean_us_per_tick"] - report["callbacks_us_per_tick"]
    )
    for key in ("plain_us_per_tick", "timed_us_per_tick", "callbacks_us_per_tick"):
        assert np.isfinite(report[key]) and report[key] > 0.0, key
    # No figure is negative; rows come largest first.
    shares = [row["us_per_tick"] for row in callbacks.values()]
    assert min(shares) >= 0.0 and shares == sorted(shares, reverse=True)
    assert report["callback_calls_per_tick"] == pytest.approx(sum(calls.values()))
    # The plant steps outside every callback: the rest is never empty.
    assert report["rest_us_per_tick"] > 0.0

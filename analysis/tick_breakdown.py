"""Where a station's tick goes: the exclusive time of each Python callback.

``kinrefine bench`` says how fast each scenario runs (:mod:`.scenario_bench`);
this module says where the time of one tick goes, so that the answer is a
measurement anyone can repeat rather than a table in a docstring.

:func:`timed_callbacks` is a context manager: every Drake callback declared
while it is active (the calcs of vector and abstract output ports, the
periodic discrete updates, the calcs of cache entries built from a
``ValueProducer`` in a kinrefine module) is wrapped in a timer.  The timers
keep a stack, so each callback is charged its *exclusive* time: its own
Python and what it calls (the plant's kinematics, the numba kernels, the
Evals of ports whose values are cached), less the time of the timed
callbacks it triggers through those Evals.  Only systems built inside the
context are timed; their callbacks stay wrapped for the systems' lifetime
(Drake holds the wrapped callables), and nothing else changes.

:func:`tick_breakdown` builds a station twice, one plain and one timed,
advances both in interleaved chunks (the same machine state for both, as in
:mod:`.scenario_bench`) and reports, per tick:

* each callback's exclusive time and calls (a callback evaluated twice a
  tick, such as the operator's wrench, which the plant reads before its step
  and the learner after it, shows 2 calls);
* their sum (the Python systems' share), and the rest of the timed tick:
  the plant and SceneGraph, Drake's event dispatch, the C++ loggers, and
  the transitions between C++ and Python around each callback;
* the plain station's tick, and the instrumentation's cost (timed tick less
  plain tick, about 0.3 us per callback call).

The figures are wall time of this process (``time.perf_counter``), the mean
over the chunks for the breakdown and the best chunk for the two ticks;
on a shared machine they move by ~10-20 % between runs, the shares much
less.
"""

from __future__ import annotations

import re
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from pydrake.systems.framework import LeafSystem
from pydrake.systems.framework import ValueProducer as _ValueProducer

from kinrefine.analysis.scenario_bench import scenario_benches, warm_up_kernels

# Where each Declare* method takes its callback: (position, keyword).
_CALLBACK_ARGUMENTS = {
    "DeclareVectorOutputPort": (2, "calc"),
    "DeclareAbstractOutputPort": (2, "calc"),
    "DeclarePeriodicDiscreteUpdateEvent": (2, "update"),
}


def _system_label(system) -> str:
    """The system's class name, without a template's scalar decoration."""
    # pydrake names a template's instantiation Name_<T in script letters>.
    return re.sub(r"_[^\x00-\x7f].*$", "", type(system).__name__)


class CallbackTimes:
    """Exclusive time and calls of each wrapped callback, by label."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter):
        self._clock = clock
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self.calls: Counter[str] = Counter()
        # The time of the timed callbacks each running callback triggered.
        self._nested: list[float] = []

    def reset(self) -> None:
        """Forget what was measured (after a lead-in, say)."""
        self.seconds.clear()
        self.calls.clear()

    def wrap(self, label: str, callback: Callable) -> Callable:
        """``callback`` charging its exclusive time to ``label``."""
        clock, nested, seconds, calls = (
            self._clock,
            self._nested,
            self.seconds,
            self.calls,
        )

        def timed(*args):
            start = clock()
            nested.append(0.0)
            try:
                return callback(*args)
            finally:
                elapsed = clock() - start
                inner = nested.pop()
                seconds[label] += elapsed - inner
                calls[label] += 1
                if nested:
                    nested[-1] += elapsed

        return timed


def _owner_label(callback) -> str:
    """``"Class method"`` of a bound method, else the callable's name."""
    owner = getattr(callback, "__self__", None)
    name = getattr(callback, "__name__", "calc")
    return name if owner is None else f"{_system_label(owner)} {name}"


@contextmanager
def timed_callbacks() -> Iterator[CallbackTimes]:
    """Time the callbacks of every system built inside the context.

    Yields the :class:`CallbackTimes` the timers charge.  Output ports are
    labelled ``"System port"``, updates ``"System update"``, cache entries
    ``"System method"``.
    """
    times = CallbackTimes()
    originals = {name: getattr(LeafSystem, name) for name in _CALLBACK_ARGUMENTS}

    def patched(name, original):
        position, keyword = _CALLBACK_ARGUMENTS[name]

        def declare(self, *args, **kwargs):
            port = args[0] if args else kwargs.get("name", "")
            what = "update" if keyword == "update" else str(port)
            label = f"{_system_label(self)} {what}"
            if keyword in kwargs:
                kwargs[keyword] = times.wrap(label, kwargs[keyword])
            elif len(args) > position:
                args = (
                    *args[:position],
                    times.wrap(label, args[position]),
                    *args[position + 1 :],
                )
            return original(self, *args, **kwargs)

        return declare

    def timed_producer(*args, **kwargs):
        if "calc" in kwargs:
            kwargs["calc"] = times.wrap(_owner_label(kwargs["calc"]), kwargs["calc"])
        elif len(args) > 1:
            args = (args[0], times.wrap(_owner_label(args[1]), args[1]), *args[2:])
        return _ValueProducer(*args, **kwargs)

    # The kinrefine modules that bound ValueProducer's name at import (a
    # module first imported inside the context keeps Drake's: its cache
    # entries then count in the rest).
    modules = [
        module
        for name, module in list(sys.modules.items())
        if name.startswith("kinrefine.")
        and getattr(module, "ValueProducer", None) is _ValueProducer
    ]
    for name, original in originals.items():
        setattr(LeafSystem, name, patched(name, original))
    for module in modules:
        module.ValueProducer = timed_producer
    try:
        yield times
    finally:
        for name, original in originals.items():
            setattr(LeafSystem, name, original)
        for module in modules:
            module.ValueProducer = _ValueProducer


def tick_breakdown(
    start: Callable[[], object],
    *,
    chunks: int = 6,
    chunk_s: float = 0.25,
    lead_in_s: float = 0.05,
) -> dict:
    """Where the tick of the station ``start()`` builds goes.

    Args:
        start: builds and starts the station, returning a
            :class:`~kinrefine.analysis.scenario_bench.TimedWindow`
            (``ScenarioBench.start`` with its backend bound); called twice.
        chunks: interleaved chunks of each station (>= 1).
        chunk_s: simulated seconds per chunk (> 0; rounded to whole ticks,
            at least one).
        lead_in_s: untimed seconds first (numba dispatch, first contacts).

    Returns a JSON-ready dict: ``plain_us_per_tick`` and
    ``timed_us_per_tick`` (best chunk), ``instrumentation_us_per_tick``
    (their difference), ``callbacks`` (label -> {"us_per_tick",
    "calls_per_tick"}, the mean over the chunks, largest first),
    ``callbacks_us_per_tick`` (their sum), ``rest_us_per_tick`` (the timed
    tick's mean less that sum) and ``systems`` (class -> us per tick).
    """
    if not isinstance(chunks, int) or chunks < 1:
        raise ValueError(f"chunks must be an int >= 1, got {chunks!r}")
    if not chunk_s > 0.0:
        raise ValueError(f"chunk_s must be > 0 [s], got {chunk_s!r}")
    plain = start()
    with timed_callbacks() as times:
        timed = start()
    step = timed.time_step
    # Whole ticks per chunk, each chunk ending half a tick after its last
    # update: a window end on a tick's time would take that tick or not by
    # the rounding of the sum of the chunks.
    ticks_per_chunk = max(1, round(chunk_s / step))
    windows = {"plain": plain, "timed": timed}
    at = {
        name: window.start_time + (round(lead_in_s / step) + 0.5) * step
        for name, window in windows.items()
    }
    for name, window in windows.items():
        window.simulator.AdvanceTo(at[name])
    times.reset()
    best = {"plain": float("inf"), "timed": float("inf")}
    timed_total = 0.0
    for _ in range(chunks):
        for name, window in windows.items():
            at[name] += ticks_per_chunk * step
            begin = time.perf_counter()
            window.simulator.AdvanceTo(at[name])
            elapsed = time.perf_counter() - begin
            best[name] = min(best[name], elapsed)
            if name == "timed":
                timed_total += elapsed
    ticks = chunks * ticks_per_chunk
    # Read before the checks, whose port Evals are no tick's.
    callbacks = {
        label: {
            "us_per_tick": seconds / ticks * 1e6,
            "calls_per_tick": times.calls[label] / ticks,
        }
        for label, seconds in sorted(times.seconds.items(), key=lambda kv: -kv[1])
    }
    for window in windows.values():
        window.check()
    if not callbacks:
        raise RuntimeError(
            "no callback was timed: the station's systems were not built "
            "inside timed_callbacks (is start() returning a prebuilt station?)"
        )
    systems: defaultdict[str, float] = defaultdict(float)
    for label, row in callbacks.items():
        systems[label.split(" ", 1)[0]] += row["us_per_tick"]
    in_callbacks = sum(row["us_per_tick"] for row in callbacks.values())
    timed_mean = timed_total / ticks * 1e6
    plain_best = best["plain"] / ticks_per_chunk * 1e6
    timed_best = best["timed"] / ticks_per_chunk * 1e6
    return {
        "time_step_s": step,
        "chunks": chunks,
        "ticks_per_chunk": ticks_per_chunk,
        "plain_us_per_tick": plain_best,
        "timed_us_per_tick": timed_best,
        "timed_mean_us_per_tick": timed_mean,
        "instrumentation_us_per_tick": timed_best - plain_best,
        "callbacks_us_per_tick": in_callbacks,
        "rest_us_per_tick": timed_mean - in_callbacks,
        "callback_calls_per_tick": sum(
            row["calls_per_tick"] for row in callbacks.values()
        ),
        "systems": dict(sorted(systems.items(), key=lambda kv: -kv[1])),
        "callbacks": callbacks,
    }


#: The scenarios whose ticks ``kinrefine bench`` breaks down: those with a
#: realtime target.
BREAKDOWN_SCENARIOS = ("panda-pih", "panda-grinding")


def scenario_tick_breakdowns(
    names=BREAKDOWN_SCENARIOS, *, chunks: int = 6, chunk_s: float = 0.25
) -> dict:
    """:func:`tick_breakdown` of each scenario's benchmark window.

    The window is the scenario's row of
    :func:`~kinrefine.analysis.scenario_bench.scenario_realtime_factors`
    (its ``window`` text says what runs), with the default station backend.
    """
    warm_up_kernels()
    benches = scenario_benches(names)
    report = {}
    for name, bench in benches.items():
        report[name] = {
            "window": bench.window,
            **tick_breakdown(
                lambda bench=bench: bench.start(None), chunks=chunks, chunk_s=chunk_s
            ),
        }
    return report


def format_tick_breakdowns(report: dict, top: int = 8) -> list[str]:
    """The lines ``kinrefine bench`` prints for
    :func:`scenario_tick_breakdowns`: per scenario the tick's split, the
    systems' shares and the ``top`` callbacks."""
    lines = [
        "  where the tick goes (exclusive wall time of each Python callback, "
        "us/tick; the rest is the plant, SceneGraph, Drake's dispatch, the "
        "loggers and the C++/Python transitions):"
    ]
    for name, row in report.items():
        lines.append(
            f"    {name}: tick {row['plain_us_per_tick']:.0f} us plain, "
            f"{row['timed_us_per_tick']:.0f} timed (+"
            f"{row['instrumentation_us_per_tick']:.0f} instrumentation); "
            f"{row['callback_calls_per_tick']:.1f} callbacks "
            f"{row['callbacks_us_per_tick']:.0f} us, rest "
            f"{row['rest_us_per_tick']:.0f} us"
        )
        systems = ", ".join(
            f"{system} {us:.0f}" for system, us in row["systems"].items()
        )
        lines.append(f"      systems: {systems}")
        for label, callback in list(row["callbacks"].items())[:top]:
            lines.append(
                f"      {callback['us_per_tick']:6.1f} us  "
                f"{callback['calls_per_tick']:3.1f}/tick  {label}"
            )
    return lines


__all__ = [
    "BREAKDOWN_SCENARIOS",
    "CallbackTimes",
    "format_tick_breakdowns",
    "scenario_tick_breakdowns",
    "tick_breakdown",
    "timed_callbacks",
]

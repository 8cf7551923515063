"""Running a simulation through an operator's pass plan.

Every refinement scenario drives its Simulator the same way: advance in
short chunks, watch the operator's ``leg`` output, note when a counted pass
ends (to snapshot the refined policy), switch to the velocity pass (K_l = 0,
stiff normal plane) when its first leg starts, and stop when the plan is
done.  The scenarios differ only in what those events do, so they pass them
in as callables.  :class:`LegProgress` turns the same leg watch into a
progress line's fraction (:func:`expected_plan_durations`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from kinrefine.systems.human_operator import Leg

CHUNK_S = 0.05
"""How often the leg is checked [s]: fine against a leg's seconds."""


def legs_of_passes(passes) -> tuple[list[Leg], list[int]]:
    """The operator's legs of a pass plan and each leg's pass index.

    ``passes``: each pass a list of legs [to, speed] or [to, speed, dwell]
    (progress, progress/s, s; checked by
    :func:`~kinrefine.diagrams.scenario_files.check_passes`).
    """
    legs, pass_of_leg = [], []
    for index, legs_of_pass in enumerate(passes):
        for to, speed, *dwell in legs_of_pass:
            dwell = float(dwell[0]) if dwell else 0.0
            legs.append(Leg(to=float(to), speed=float(speed), dwell=dwell))
            pass_of_leg.append(index)
    return legs, pass_of_leg


def passes_ended(pass_of_leg: Sequence[int], previous_leg: int, leg: int) -> int:
    """How many counted passes ended when the operator went from one leg to another.

    ``pass_of_leg`` gives each leg's pass index (-1 for the velocity pass);
    ``leg`` is -1 once the plan is finished.
    """
    stop = leg if leg >= 0 else len(pass_of_leg)
    count = 0
    for done in range(previous_leg, stop):
        if pass_of_leg[done] >= 0 and (
            done + 1 >= len(pass_of_leg) or pass_of_leg[done + 1] != pass_of_leg[done]
        ):
            count += 1
    return count


def run_pass_plan(
    advance: Callable[[float], None],
    current_leg: Callable[[], int],
    pass_of_leg: Sequence[int],
    *,
    keep_going: Callable[[], bool],
    on_pass_end: Callable[[], None],
    on_velocity_pass: Callable[[], None] | None = None,
    chunk: float = CHUNK_S,
) -> None:
    """Advance until the plan is done or ``keep_going()`` turns False.

    Args:
        advance: advance the simulation by that many seconds.
        current_leg: the operator's ``leg`` output now.
        pass_of_leg: each leg's pass index, -1 for the velocity pass.
        keep_going: checked before each chunk (a time limit).
        on_pass_end: called once for each counted pass that ends.
        on_velocity_pass: called once, when the first velocity-pass leg
            starts.
        chunk: seconds between checks of the leg.
    """
    previous_leg = 0
    velocity_started = False
    while keep_going():
        advance(chunk)
        leg = current_leg()
        if leg == previous_leg:
            continue
        for _ in range(passes_ended(pass_of_leg, previous_leg, leg)):
            on_pass_end()
        if (
            leg >= 0
            and pass_of_leg[leg] < 0
            and not velocity_started
            and on_velocity_pass is not None
        ):
            on_velocity_pass()
            velocity_started = True
        previous_leg = leg
        if leg < 0:
            return


def expected_plan_durations(plan, turn_pause: float, start: float = 0.0):
    """The hand's own time for each leg of an operator's plan [s] (an estimate).

    For a list of :class:`~kinrefine.systems.human_operator.Leg`: the
    distance over the hand's pace (or its speed profile) from where the
    previous leg ended (``start`` for the first), the leg's dwell, and the
    turn pause before every leg after the first.  The robot lags the hand,
    so a session takes somewhat longer; for a progress line's ETA only.
    """
    durations, at = [], float(start)
    for index, leg in enumerate(plan):
        if leg.speed_profile:
            knots = np.asarray(leg.speed_profile, dtype=float)
            grid = np.linspace(min(at, leg.to), max(at, leg.to), 201)
            slowness = 1.0 / np.interp(grid, knots[:, 0], knots[:, 1])
            travel = float(np.sum(np.diff(grid) * (slowness[1:] + slowness[:-1])) / 2)
        else:
            travel = abs(leg.to - at) / leg.speed
        pause = turn_pause if index > 0 else 0.0
        durations.append(travel + float(leg.dwell) + pause)
        at = leg.to
    return np.asarray(durations, dtype=float)


class LegProgress:
    """Reports a guided session from the operator's current leg.

    ``watch(sim_time, leg)`` calls ``progress(sim_time, fraction)`` and
    returns ``leg``, so it wraps the ``current_leg`` callable of
    :func:`~kinrefine.diagrams.pass_plan.run_pass_plan`: the fraction is
    the legs done plus the time spent in the current one (capped at 95 % of
    its estimate) over the whole plan's estimate
    (:func:`expected_plan_durations`).
    With ``progress`` None it only returns the leg.

    Args:
        progress: the callback, e.g. a
            :class:`~kinrefine.analysis.progress.ProgressReporter`, or None.
        plan: the operator's legs (``HumanOperator.plan``).
        turn_pause: the hand's pause at a turn [s] (``OperatorParams``).
        start: the progress where the hand takes hold.
        start_time: the simulated time when the session starts [s].
    """

    def __init__(self, progress, plan, turn_pause, *, start=0.0, start_time=0.0):
        self._progress = progress
        self._expected = expected_plan_durations(plan, turn_pause, start)
        self._done = [0.0]
        for duration in self._expected:
            self._done.append(self._done[-1] + float(duration))
        self._leg, self._leg_started = 0, float(start_time)

    def __call__(self, sim_time: float, leg: int) -> int:
        if leg != self._leg:
            self._leg, self._leg_started = leg, sim_time
        total = self._done[-1]
        if self._progress is not None:
            current = len(self._expected) if leg < 0 else leg
            within = 0.0
            if current < len(self._expected):
                # A leg that overruns its estimate stays just short of done.
                within = min(
                    sim_time - self._leg_started, 0.95 * self._expected[current]
                )
            fraction = (self._done[current] + within) / total if total > 0 else None
            self._progress(sim_time, fraction)
        return leg

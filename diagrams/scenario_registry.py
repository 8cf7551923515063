"""The scenarios kinrefine ships, one entry each: the list every other place reads.

``kinrefine simulate NAME`` takes its names from here, a scenario file's
top-level key is one of them (:mod:`kinrefine.diagrams.scenario_files`), the
robot scenarios are the rows of ``kinrefine bench``
(:mod:`kinrefine.analysis.scenario_bench`), ``kinrefine sweep`` runs each
run with its entry's runner (:mod:`kinrefine.analysis.sweep_child`), and
each has its page in ``docs/experiments/``
(``tests/test_scenario_registry.py`` checks that every entry has its
module, runner, shipped file, bench row and page).  A new
scenario is one more entry here and its module.

Entries name their module instead of importing it: a scenario module builds
Drake diagrams and takes seconds to import, and this list is read by every
command line.  Usage::

    from kinrefine.diagrams.scenario_registry import SCENARIOS, scenario_entry

    entry = scenario_entry("panda-pih")
    scenario = entry.scenario_class()()  # imports the module
    result = entry.runner()(scenario)
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class ScenarioEntry:
    """One shipped scenario.

    Attributes:
        name: ``kinrefine simulate NAME`` and the top-level key of its files.
        module: the dotted name of the module that builds and runs it.
        class_name: its scenario dataclass in ``module``.
        runner_name: ``run(scenario, progress=...)`` in ``module``.
        robot: a robot scenario of Section IV (run from its dataclass, with
            ``--replay``, a row of the bench), not the point scenario.
        shipped_stems: the stems of its files in ``models/scenarios/``.
        batch_name: ``batch(result) -> {label: policy}`` in ``module``, which
            replays ref [16]'s batch regression on a session's guidance
            (:mod:`kinrefine.diagrams.batch_baseline`), or None.
    """

    name: str
    module: str
    class_name: str
    runner_name: str
    robot: bool
    shipped_stems: tuple[str, ...]
    batch_name: str | None = None

    def scenario_class(self) -> type:
        """The scenario dataclass (imports the module)."""
        return getattr(importlib.import_module(self.module), self.class_name)

    def runner(self):
        """The session runner (imports the module)."""
        return getattr(importlib.import_module(self.module), self.runner_name)


SCENARIOS = (
    ScenarioEntry(
        "point",
        "kinrefine.diagrams.point_refinement",
        "PointScenario",
        "run_point_refinement",
        robot=False,
        shipped_stems=("point_a", "point_b", "point_c"),
        batch_name="point_batch_baselines",
    ),
    ScenarioEntry(
        "panda-pih",
        "kinrefine.diagrams.panda_refinement",
        "PandaPihScenario",
        "run_panda_pih",
        robot=True,
        shipped_stems=("panda_pih",),
    ),
    ScenarioEntry(
        "panda-grinding",
        "kinrefine.diagrams.panda_grinding",
        "PandaGrindingScenario",
        "run_panda_grinding",
        robot=True,
        shipped_stems=("panda_grinding",),
    ),
    ScenarioEntry(
        "ur10-assembly",
        "kinrefine.diagrams.ur10_assembly",
        "Ur10AssemblyScenario",
        "run_ur10_assembly",
        robot=True,
        shipped_stems=("ur10_assembly",),
    ),
    ScenarioEntry(
        "dual-lwr-poles",
        "kinrefine.diagrams.dual_lwr",
        "DualLwrPolesScenario",
        "run_dual_lwr_poles",
        robot=True,
        shipped_stems=("dual_lwr_poles",),
        batch_name="poles_batch_baselines",
    ),
)
"""Every shipped scenario, in the order the command line lists them."""

SCENARIO_NAMES = tuple(entry.name for entry in SCENARIOS)
ROBOT_SCENARIO_NAMES = tuple(entry.name for entry in SCENARIOS if entry.robot)
BATCH_SCENARIO_NAMES = tuple(entry.name for entry in SCENARIOS if entry.batch_name)


def scenario_entry(name: str) -> ScenarioEntry:
    """The entry of scenario ``name``; ValueError naming the known ones."""
    for entry in SCENARIOS:
        if entry.name == name:
            return entry
    raise ValueError(
        f"unknown scenario {name!r}; expected one of {', '.join(SCENARIO_NAMES)}"
    )

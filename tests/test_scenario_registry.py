"""The scenario registry is the one list: every entry has what the command
line, the scenario files, the bench and the docs need, and each of them
lists exactly the registered scenarios."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pytest

from kinrefine import cli
from kinrefine.analysis import scenario_bench
from kinrefine.diagrams import scenario_files
from kinrefine.diagrams.scenario_registry import (
    ROBOT_SCENARIO_NAMES,
    SCENARIO_NAMES,
    SCENARIOS,
    scenario_entry,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("entry", SCENARIOS, ids=lambda entry: entry.name)
def test_each_entry_names_a_dataclass_and_a_runner_of_its_module(entry):
    scenario = entry.scenario_class()
    assert dataclasses.is_dataclass(scenario)
    assert scenario_files.scenario_kind(scenario()) == entry.name
    runner = entry.runner()
    assert next(iter(inspect.signature(runner).parameters)) == "scenario"
    assert "progress" in inspect.signature(runner).parameters


@pytest.mark.parametrize("entry", SCENARIOS, ids=lambda entry: entry.name)
def test_each_entry_has_its_shipped_files_and_its_page(entry):
    shipped = scenario_files.shipped_scenarios()
    for stem in entry.shipped_stems:
        loaded = scenario_files.load_scenario(shipped[stem])
        assert scenario_files.scenario_kind(loaded) == entry.name
    page = ROOT / "docs" / "experiments" / f"{entry.name}.md"
    assert page.is_file(), f"no docs/experiments/{entry.name}.md"
    assert f"(docs/experiments/{entry.name}.md)" in (ROOT / "README.md").read_text()


def test_every_shipped_file_belongs_to_a_registered_scenario():
    stems = {stem for entry in SCENARIOS for stem in entry.shipped_stems}
    assert set(scenario_files.shipped_scenarios()) == stems


def test_the_readers_list_exactly_the_registered_scenarios():
    assert list(scenario_files.SCENARIO_KINDS) == list(SCENARIO_NAMES)
    assert cli.SCENARIO_NAMES == SCENARIO_NAMES
    assert tuple(cli.ROBOT_SCENARIOS) == ROBOT_SCENARIO_NAMES
    assert scenario_bench.SCENARIOS == ROBOT_SCENARIO_NAMES


def test_the_bench_has_a_row_for_every_robot_scenario():
    assert set(scenario_bench.BENCH_ROWS) == set(ROBOT_SCENARIO_NAMES)
    with pytest.raises(ValueError, match="no benchmark"):
        scenario_bench.scenario_benches(("no-such-scenario",))


def test_an_unknown_name_is_refused_by_name():
    with pytest.raises(ValueError, match=r"unknown scenario 'pand-pih'.*panda-pih"):
        scenario_entry("pand-pih")

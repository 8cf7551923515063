"""Sweep specs: a YAML study read and expanded into its runs, all validated.

A spec names a base scenario, the factors to vary and what to collect::

    description: kappa against noise on point variant a
    scenario: point_a          # a kind (point, panda-pih, ...), a shipped
                               # scenario (point_b, panda_pih, ...) or a file
                               # (relative to the spec's folder)
    base:                      # dotted scenario keys set in every run
      velocity_profile: []
    factors:
      learning_fraction: [0.25, 0.5, 1.0]              # grid values
      operator.force_noise_std: {linspace: [0.0, 0.6, 4]}
      phase_controller.k1: {logspace: [0.05, 0.2, 3]}  # geometric spacing
      offset_end_m: {uniform: [0.0, 0.015]}            # random draws
      method:                                          # named bundles of keys
        levels: {paper: {regressor: kernel}, kinrefine: {}}
    samples: 20                # draws of the random factors (uniform, normal:
    seed: 1                    # [mean, std], loguniform), with this seed
    seeds: 3                   # repeats: seeds 0, 1, 2 (or a list of seeds)
    timeout_s: 600             # wall-clock limit of a run [s]
    metrics: [passes.-1.position_rms_m]                # dotted paths, metrics.json
    success: {metric: passes.-1.position_rms_m, max: 0.002}

Runs are the product of the grid factors, the ``samples`` draws of the
random factors (each draw sets all of them) and the seeds.  A seed reaches
a run through ``seed_key``, by default ``operator.noise_seed``: the seed of
the simulated hand's tremor, the only random input the scenarios have (the
wrist sensor of panda-pih is noise-free and its seed is no scenario key).
``success`` is a boolean metric (``final_replay.success``) or a bound on a
number; without it a run succeeds when it completes.

:func:`load_spec` refuses a bad spec before any run starts, naming the key:
an unknown spec key or factor form here, a scenario key or value through
:func:`~kinrefine.diagrams.scenario_files.scenario_from_document`, the
scenario files' own checks and messages.  Each :class:`Run` carries its
resolved, validated scenario and ``run_id``, a hash of the scenario's
canonical JSON and the seed, which keys a sweep's resume.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import numbers
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load

from kinrefine.diagrams.scenario_files import (
    SCENARIO_KINDS,
    format_scenario,
    resolve_scenario_path,
    scenario_from_document,
)
from kinrefine.systems.yaml_limits import YamlLimitError, check_yaml_text

SPEC_KEYS = (
    "description",
    "scenario",
    "base",
    "factors",
    "samples",
    "seed",
    "seeds",
    "seed_key",
    "timeout_s",
    "metrics",
    "success",
)
GRID_FORMS = ("linspace", "logspace")
RANDOM_FORMS = ("uniform", "normal", "loguniform")
DEFAULT_SEED_KEY = "operator.noise_seed"
DEFAULT_TIMEOUT_S = 1800.0


class SweepSpecError(ValueError):
    """A spec that cannot be run; the message names the spec and the key."""


@dataclasses.dataclass(frozen=True)
class Factor:
    """One factor: a dotted scenario key, or a name of ``levels``.

    Attributes:
        name: the dotted scenario key (or the name of a levels factor).
        values: the grid's values (a levels factor: the level names).
        random: for a random factor (form, parameters), else None.
        levels: level name -> {dotted key: value}, for a levels factor.
    """

    name: str
    values: tuple = ()
    random: tuple | None = None
    levels: dict | None = None


@dataclasses.dataclass(frozen=True)
class Success:
    """When a run counts as a success: a boolean metric, or a bound."""

    metric: str | None = None
    low: float | None = None
    high: float | None = None


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a sweep: its factor values, seed and validated scenario."""

    index: int
    factors: dict
    seed: int | None
    kind: str
    scenario: object
    run_id: str

    def scenario_text(self) -> str:
        """The full resolved scenario as a scenario file."""
        return format_scenario(self.scenario)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated spec and its runs (:func:`load_spec`)."""

    path: Path
    description: str
    kind: str
    factors: tuple
    seed_key: str | None
    timeout_s: float
    metrics: tuple
    success: Success
    runs: tuple


def load_spec(path) -> SweepSpec:
    """Read, validate and expand the spec file ``path`` into its runs."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no sweep spec {str(path)!r}")
    return spec_from_document(_read_yaml(path, SweepSpecError), path)


def _read_yaml(path: Path, error_type):
    """The YAML document of ``path``, within the scenario files' limits (size,
    alias expansion, depth, no duplicate keys) before anything parses it."""
    try:
        text = path.read_bytes().decode("utf-8")
        check_yaml_text(text, str(path))
        return yaml_load(data=text)
    except YamlLimitError as error:
        raise error_type(str(error)) from None
    except (OSError, UnicodeDecodeError) as error:
        raise error_type(f"{path}: cannot be read as UTF-8 text ({error})") from None
    except Exception as error:
        message = " ".join(str(error).split())
        raise error_type(f"{path}: not valid YAML: {message}") from None


def spec_from_document(document, path) -> SweepSpec:
    """A spec from its parsed YAML; ``path`` names it in messages and anchors
    a relative scenario file."""
    path = Path(path)

    def fail(message):
        return SweepSpecError(f"{path}: {message}")

    if not isinstance(document, dict):
        raise fail(f"expected a mapping of spec keys ({', '.join(SPEC_KEYS)})")
    for key in document:
        if key not in SPEC_KEYS:
            close = difflib.get_close_matches(str(key), SPEC_KEYS, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise fail(
                f"unknown key {key!r}; {hint}a spec has the keys {', '.join(SPEC_KEYS)}"
            )
    if "scenario" not in document:
        raise fail("the key 'scenario' is required (a kind, shipped name or file)")
    kind, base = _base_document(document["scenario"], path, fail)
    _apply(base[kind], _mapping(document.get("base", {}), "base", fail), "base", fail)
    base = scenario_from_document(base, f"{path}, scenario and base")
    factors = _factors(document.get("factors", {}), fail)
    samples = document.get("samples")
    randoms = [factor for factor in factors if factor.random is not None]
    if randoms and samples is None:
        raise fail(
            f"samples: required with random factors ({randoms[0].name}): "
            "the number of draws"
        )
    if samples is not None:
        if not randoms:
            raise fail("samples: given, but no factor is random")
        samples = _integer(samples, "samples", 1, fail)
    spec_seed = _integer(document.get("seed", 0), "seed", 0, fail)
    seed_key = document.get("seed_key", DEFAULT_SEED_KEY)
    if not isinstance(seed_key, str):
        raise fail(f"seed_key: expected a dotted scenario key, got {seed_key!r}")
    seeds = _seeds(document.get("seeds"), fail)
    if seeds is not None and not _has_key(base, seed_key):
        raise fail(
            f"seeds: the {kind} scenario has no seed key {seed_key!r} "
            "(seed_key names it)"
        )
    for factor in factors:
        keys = [factor.name] if factor.levels is None else _level_keys(factor)
        if seeds is not None and seed_key in keys:
            raise fail(f"factors.{factor.name}: sets the seed key; give seeds instead")
    timeout = document.get("timeout_s", DEFAULT_TIMEOUT_S)
    if isinstance(timeout, bool) or not isinstance(timeout, numbers.Real):
        raise fail(f"timeout_s: expected a number of seconds, got {timeout!r}")
    if not (math.isfinite(timeout) and timeout > 0.0):
        raise fail(f"timeout_s: must be positive and finite, got {timeout!r}")
    metrics = _metrics(document.get("metrics", []), fail)
    success = _success(document.get("success"), fail)
    description = document.get("description", "")
    if not isinstance(description, str):
        raise fail(f"description: expected a string, got {description!r}")
    runs = _expand(path, kind, base, factors, samples, spec_seed, seeds, seed_key, fail)
    return SweepSpec(
        path=path,
        description=description,
        kind=kind,
        factors=tuple(factors),
        seed_key=seed_key if seeds is not None else None,
        timeout_s=float(timeout),
        metrics=metrics,
        success=success,
        runs=tuple(runs),
    )


def select_runs(spec: SweepSpec, selections) -> SweepSpec:
    """``spec`` with only the runs that match every ``NAME=VALUE`` of
    ``selections`` (a factor's name or ``seed``; a number matches equal
    numbers): a slice of a study, whose runs keep their keys, so that the
    whole spec later resumes from the slice's results."""
    runs = list(spec.runs)
    names = [factor.name for factor in spec.factors] + ["seed"]
    for selection in selections:
        name, equals, text = selection.partition("=")
        if not equals or name not in names:
            raise SweepSpecError(
                f"{spec.path}: --select {selection!r}: expected NAME=VALUE with "
                f"NAME one of {', '.join(names)}"
            )
        runs = [
            run
            for run in runs
            if _matches(run.seed if name == "seed" else run.factors[name], text)
        ]
    if not runs:
        raise SweepSpecError(
            f"{spec.path}: --select {' '.join(selections)}: matches no run"
        )
    return dataclasses.replace(spec, runs=tuple(runs))


def _matches(value, text: str) -> bool:
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            return float(text) == float(value)
        except ValueError:
            return False
    return _label(value) == text


def run_id(kind: str, scenario, seed) -> str:
    """A run's key: SHA-256 of the canonical JSON of kind, scenario and seed."""
    canonical = json.dumps(
        {"kind": kind, "scenario": dataclasses.asdict(scenario), "seed": seed},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=False,
    )
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:16]


def metric_value(metrics: dict, path: str):
    """The value at dotted ``path`` of a metrics.json document (list indices
    as numbers, negative from the end: ``passes.-1.position_rms_m``);
    KeyError naming the path if it is not there."""
    value = metrics
    for part in path.split("."):
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif (
            isinstance(value, list)
            and _is_index(part)
            and (-len(value) <= int(part) < len(value))
        ):
            value = value[int(part)]
        else:
            raise KeyError(f"metric {path!r}: no {part!r} there")
    return value


def is_success(success: Success, metrics: dict) -> bool:
    """Whether a completed run's ``metrics`` meet ``success``."""
    if success.metric is None:
        return True
    value = metric_value(metrics, success.metric)
    if success.low is None and success.high is None:
        if not isinstance(value, bool):
            raise ValueError(
                f"success metric {success.metric!r} is not true/false: {value!r}"
            )
        return value
    if value is None or isinstance(value, bool) or not isinstance(value, float | int):
        raise ValueError(
            f"success metric {success.metric!r} is not a number: {value!r}"
        )
    above = success.low is None or value >= success.low
    below = success.high is None or value <= success.high
    return bool(above and below)


# --------------------------------------------------------------- internals
def _is_index(text: str) -> bool:
    return text.lstrip("-").isdigit()


def _base_document(name, path: Path, fail):
    """(kind, {kind: fields}) of the spec's ``scenario``."""
    if not isinstance(name, str):
        raise fail(f"scenario: expected a name or a file, got {name!r}")
    if name in SCENARIO_KINDS:
        return name, {name: {}}
    relative = path.parent / name
    try:
        file = resolve_scenario_path(relative if relative.exists() else name)
    except FileNotFoundError as error:
        raise fail(
            f"scenario: {error}; or a scenario kind ({', '.join(SCENARIO_KINDS)})"
        ) from None
    document = _read_yaml(file, SweepSpecError)
    if not isinstance(document, dict) or len(document) != 1:
        raise fail(f"scenario: {file} is not a scenario file")
    (kind,) = document
    if kind not in SCENARIO_KINDS:
        raise fail(f"scenario: {file} has the unknown kind {kind!r}")
    fields = document[kind]
    if not isinstance(fields, dict):
        raise fail(f"scenario: {file}: {kind} holds no mapping of keys")
    return kind, {kind: fields}


def _mapping(value, key, fail) -> dict:
    if not isinstance(value, dict):
        raise fail(f"{key}: expected a mapping, got {value!r}")
    return value


def _apply(fields: dict, settings: dict, where: str, fail) -> None:
    """Set each dotted key of ``settings`` in the nested mapping ``fields``."""
    for key, value in settings.items():
        if not isinstance(key, str) or not key:
            raise fail(f"{where}: keys are dotted scenario keys, got {key!r}")
        parts = key.split(".")
        level = fields
        for depth, part in enumerate(parts[:-1]):
            child = level.setdefault(part, {})
            if not isinstance(child, dict):
                above = ".".join(parts[: depth + 1])
                raise fail(f"{where}.{key}: {above} holds a value, not keys below it")
            level = child
        level[parts[-1]] = value


def _has_key(scenario, key: str) -> bool:
    value = scenario
    for part in key.split("."):
        names = [] if not dataclasses.is_dataclass(value) else dataclasses.fields(value)
        if part not in {item.name for item in names}:
            return False
        value = getattr(value, part)
    return True


def _integer(value, key, low, fail) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Integral)
        or value < low
    ):
        raise fail(f"{key}: expected an integer >= {low}, got {value!r}")
    return int(value)


def _number(value, key, fail) -> float:
    if isinstance(value, str):
        # YAML 1.1 (PyYAML) reads 1.0e4, without the exponent's sign, as a
        # string; the scenario files accept such numbers too.
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise fail(f"{key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise fail(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def _factors(document, fail) -> list[Factor]:
    factors = []
    for name, value in _mapping(document, "factors", fail).items():
        key = f"factors.{name}"
        if not isinstance(name, str) or not name:
            raise fail(f"factors: names are dotted scenario keys, got {name!r}")
        if isinstance(value, list):
            if not value:
                raise fail(f"{key}: an empty list of values")
            factors.append(Factor(name, values=tuple(value)))
            continue
        if not isinstance(value, dict) or len(value) != 1:
            forms = ", ".join(("a list", *GRID_FORMS, *RANDOM_FORMS, "levels"))
            raise fail(f"{key}: expected one of {forms}, got {value!r}")
        ((form, parameters),) = value.items()
        if form == "levels":
            levels = _mapping(parameters, key + ".levels", fail)
            if not levels:
                raise fail(f"{key}.levels: no levels")
            for level, settings in levels.items():
                _mapping(settings, f"{key}.levels.{level}", fail)
            factors.append(
                Factor(name, values=tuple(str(n) for n in levels), levels=levels)
            )
        elif form in GRID_FORMS:
            factors.append(Factor(name, values=_grid(form, parameters, key, fail)))
        elif form in RANDOM_FORMS:
            factors.append(Factor(name, random=_random(form, parameters, key, fail)))
        else:
            forms = ", ".join((*GRID_FORMS, *RANDOM_FORMS, "levels"))
            close = difflib.get_close_matches(str(form), (*GRID_FORMS, *RANDOM_FORMS))
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise fail(f"{key}: unknown form {form!r}; {hint}expected {forms}")
    return factors


def _grid(form, parameters, key, fail) -> tuple:
    where = f"{key}.{form}"
    if not isinstance(parameters, list) or len(parameters) != 3:
        raise fail(f"{where}: expected [first, last, count], got {parameters!r}")
    first, last = (_number(v, where, fail) for v in parameters[:2])
    count = _integer(parameters[2], f"{where} count", 1, fail)
    if form == "logspace":
        if first <= 0.0 or last <= 0.0:
            raise fail(f"{where}: first and last must be positive, got {parameters}")
        return tuple(np.geomspace(first, last, count).tolist())
    return tuple(np.linspace(first, last, count).tolist())


def _random(form, parameters, key, fail) -> tuple:
    where = f"{key}.{form}"
    what = "[mean, std]" if form == "normal" else "[low, high]"
    if not isinstance(parameters, list) or len(parameters) != 2:
        raise fail(f"{where}: expected {what}, got {parameters!r}")
    a, b = (_number(v, where, fail) for v in parameters)
    if form == "normal" and b < 0.0:
        raise fail(f"{where}: std must be >= 0, got {b!r}")
    if form != "normal" and not a < b:
        raise fail(f"{where}: expected low < high, got {parameters!r}")
    if form == "loguniform" and a <= 0.0:
        raise fail(f"{where}: low must be positive, got {a!r}")
    return (form, a, b)


def _draw(generator, form, a, b) -> float:
    if form == "uniform":
        return float(generator.uniform(a, b))
    if form == "normal":
        return float(generator.normal(a, b))
    return float(math.exp(generator.uniform(math.log(a), math.log(b))))


def _seeds(value, fail):
    if value is None:
        return None
    if isinstance(value, list):
        if not value:
            raise fail("seeds: an empty list")
        seeds = [_integer(seed, "seeds", 0, fail) for seed in value]
        if len(set(seeds)) != len(seeds):
            raise fail(f"seeds: repeated seeds in {seeds}")
        return seeds
    return list(range(_integer(value, "seeds", 1, fail)))


def _metrics(value, fail) -> tuple:
    if not isinstance(value, list) or not all(
        isinstance(m, str) and m and "" not in m.split(".") for m in value
    ):
        raise fail(f"metrics: expected a list of dotted metric paths, got {value!r}")
    return tuple(value)


def _success(value, fail) -> Success:
    if value is None:
        return Success()
    if isinstance(value, str):
        return Success(metric=value)
    if not isinstance(value, dict) or "metric" not in value:
        raise fail(
            f"success: expected a metric path or {{metric, min, max}}, {value!r}"
        )
    unknown = set(value) - {"metric", "min", "max"}
    if unknown:
        raise fail(f"success: unknown key {sorted(unknown)[0]!r}; has metric, min, max")
    if "min" not in value and "max" not in value:
        raise fail("success: give min or max for a numeric metric")
    low = _number(value["min"], "success.min", fail) if "min" in value else None
    high = _number(value["max"], "success.max", fail) if "max" in value else None
    return Success(metric=str(value["metric"]), low=low, high=high)


def _level_keys(factor: Factor) -> list[str]:
    return [key for settings in factor.levels.values() for key in settings]


def _expand(path, kind, base, factors, samples, spec_seed, seeds, seed_key, fail):
    grid = [factor for factor in factors if factor.random is None]
    randoms = [factor for factor in factors if factor.random is not None]
    generator = np.random.default_rng(spec_seed)
    draws = [
        {factor.name: _draw(generator, *factor.random) for factor in randoms}
        for _ in range(samples or 1)
    ]
    runs, seen = [], {}
    combinations = itertools.product(
        itertools.product(*(factor.values for factor in grid)),
        draws,
        seeds if seeds is not None else [None],
    )
    for index, (values, draw, seed) in enumerate(combinations):
        chosen = {factor.name: value for factor, value in zip(grid, values)}
        chosen.update(draw)
        settings = {}
        for factor in factors:
            if factor.levels is None:
                settings[factor.name] = chosen[factor.name]
            else:
                settings.update(factor.levels[chosen[factor.name]])
        if seed is not None:
            settings[seed_key] = seed
        # Only the run's own keys: the base scenario, validated once, holds
        # the rest (a whole scenario file a run would cost its YAML twice).
        document = {kind: {}}
        _apply(document[kind], settings, f"run {index}", fail)
        label = ", ".join(f"{k}={_label(v)}" for k, v in chosen.items())
        if seed is not None:
            label = f"{label}, seed={seed}" if label else f"seed={seed}"
        source = f"{path}, run {index} ({label})" if label else f"{path}, run {index}"
        scenario = scenario_from_document(document, source, defaults=base)
        identifier = run_id(kind, scenario, seed)
        if identifier in seen:
            raise fail(
                f"runs {seen[identifier]} and {index} ({label}) resolve to the same "
                "scenario; a factor changes nothing"
            )
        seen[identifier] = index
        runs.append(Run(index, chosen, seed, kind, scenario, identifier))
    return runs


def _label(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return value if isinstance(value, str) else json.dumps(value)


__all__ = [
    "DEFAULT_SEED_KEY",
    "Factor",
    "Run",
    "Success",
    "SweepSpec",
    "SweepSpecError",
    "is_success",
    "load_spec",
    "metric_value",
    "run_id",
    "select_runs",
    "spec_from_document",
]

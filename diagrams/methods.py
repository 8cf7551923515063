"""The two methods every scenario runs: ``kinrefine`` and ``paper``.

Each scenario dataclass has a key ``method``:

* ``"kinrefine"`` (the default): the scenario's own defaults, with the
  additions kinrefine makes where the paper is silent or where its choice
  failed here (a filtered or augmented regressor, the displacement
  ``d_normal`` or d'' where the paper uses d, the grinder's pressing
  compensation, the UR10's compliant wrist).
* ``"paper"``: the paper's choices for that experiment: eq (25) as written,
  the kernel vector x(s) of eq (10) as the regressor (``regressor:
  kernel``); the paper's displacement (d of eq 21 on the Panda, d' of
  eq 22 on the UR10, d'' of eq 24 on the LWRs); the paper's stiffnesses;
  no compensation the paper does not describe; and the kappa that worked
  best for it in a short scan (``docs/experiments/paper-method.md``).

Each scenario module defines its preset once (``PAPER_METHOD``, and
``paper_preset(scenario)`` for the point variants): the scenario keys the
paper's method sets, and, where a choice has no key of its own (the UR10's
regressor), a built-in setting the station reads from the method.  The rule
for keys set alongside ``method: paper``: **a key the preset names takes the
preset's value while the scenario leaves it at its kinrefine default; a key
set to any other value keeps it** (``method: paper`` with ``learning_fraction:
0.1`` runs the paper's method at kappa = 0.1, how the scan of kappa ran).  A
value equal to the kinrefine default cannot be told from one left out, so it
is replaced too; a scenario whose defaults are resolved later (the point
variants' None: the variant's value, which the shipped files spell out)
says what its kinrefine value of a key is with a method
``kinrefine_setting(key)``, and that value counts as the default as well.
Keys the preset does not name are the file's or the defaults, as with
``method: kinrefine``.

Usage (in a scenario module)::

    scenario = with_method(scenario, PAPER_METHOD)   # the scenario as run
    metrics.update(method_metrics(scenario, PAPER_METHOD))

:func:`with_method` is idempotent, so both the session runner and the
station builder apply it; the scenario block of ``metrics.json`` is the
scenario as run, and a paper run's metrics add ``paper_method``: the
preset's keys and built-in settings.
"""

from __future__ import annotations

import dataclasses

METHODS = ("kinrefine", "paper")
"""The values of every scenario's ``method`` key."""

BUILT_IN = "built_in"
"""The preset's entry of settings that have no scenario key (a dict)."""


def check_method(value) -> str:
    """``value`` if it is one of :data:`METHODS`; ValueError naming ``method``."""
    if not isinstance(value, str) or value not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {value!r}")
    return value


def preset_keys(preset: dict) -> dict:
    """The scenario keys a preset sets (without its built-in settings)."""
    return {key: value for key, value in preset.items() if key != BUILT_IN}


def kinrefine_default(schema: type, key: str):
    """The default of field ``key`` of dataclass ``schema``."""
    for field in dataclasses.fields(schema):
        if field.name == key:
            if field.default is not dataclasses.MISSING:
                return field.default
            return field.default_factory()
    raise KeyError(f"{schema.__name__} has no key {key!r}")


def with_method(scenario, preset: dict):
    """``scenario`` as run: with ``method: paper``, a copy with each key of
    ``preset`` that ``scenario`` leaves at its kinrefine default set to the
    preset's value (validated again by the dataclass); else ``scenario``.
    Idempotent."""
    if check_method(scenario.method) != "paper":
        return scenario
    changes = {
        key: value
        for key, value in preset_keys(preset).items()
        if _left_at_default(scenario, key) and getattr(scenario, key) != value
    }
    return dataclasses.replace(scenario, **changes) if changes else scenario


def _left_at_default(scenario, key: str) -> bool:
    value = getattr(scenario, key)
    if value == kinrefine_default(type(scenario), key):
        return True
    resolved = getattr(scenario, "kinrefine_setting", None)
    return resolved is not None and value == resolved(key)


def built_in(scenario, preset: dict, name: str, default):
    """A built-in setting of the preset (no scenario key) under ``method:
    paper``, else ``default`` (the kinrefine method's)."""
    if check_method(scenario.method) != "paper":
        return default
    return preset.get(BUILT_IN, {}).get(name, default)


def method_metrics(scenario, preset: dict) -> dict:
    """The metrics entry of a paper run (``scenario`` as run),
    ``{"paper_method": {...}}``: the preset's keys, its built-in settings and
    ``kept``, the preset's keys the scenario set otherwise (their values as
    run); ``{}`` under ``method: kinrefine``, whose metrics stay as they
    were."""
    if check_method(scenario.method) != "paper":
        return {}
    keys = preset_keys(preset)
    entry = {
        "keys": dict(keys),
        "kept": {
            key: getattr(scenario, key)
            for key, value in keys.items()
            if getattr(scenario, key) != value
        },
    }
    if preset.get(BUILT_IN):
        entry[BUILT_IN] = dict(preset[BUILT_IN])
    return {"paper_method": entry}


__all__ = [
    "BUILT_IN",
    "METHODS",
    "built_in",
    "check_method",
    "kinrefine_default",
    "method_metrics",
    "preset_keys",
    "with_method",
]

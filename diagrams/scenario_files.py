"""Scenario files: YAML read into the scenarios' documented dataclasses.

A scenario file has one top-level key, the scenario's kind (the name
``kinrefine simulate`` takes), holding the fields of that kind's dataclass::

    point:                 # kinrefine.diagrams.point_scenario.PointScenario
      variant: b
      passes:
      - [[0.6, 0.15], [0.3, 0.15], [1.0, 0.15]]
      phase_controller:
        k1: 0.1

Keys left out keep the dataclass's defaults (the built-in scenario), so a
file may hold only what it changes; the shipped files
(``models/scenarios/*.yaml``, :func:`shipped_scenarios`) spell every field
out, with comments, to be copied and edited.

Reading goes through Drake's ``yaml_load_typed``, wrapped so that every
error is a :class:`ScenarioFileError` (a ``ValueError``) naming the file,
the key (its dotted path, e.g. ``point.operator.tolerance``) and what was
expected there:

* an unknown key: the keys of its level, and the nearest match;
* a wrong type: the type the key holds;
* an out-of-range value: the message of the dataclass's own validation
  (``__post_init__`` / ``validate``), which ``yaml_load_typed`` does not run
  on the values it sets, so it is run here on the loaded result.

Tuples: ``yaml_load_typed`` has no tuple type, so a field annotated
``tuple[float, ...]`` or ``tuple[float, float, float]`` (or a bare
``tuple`` whose default is a tuple of numbers, as ``ImpedanceGains``'s) is
read as a YAML list of numbers and handed back to the dataclass as a tuple.

A new kind of scenario is one more entry in
:data:`~kinrefine.diagrams.scenario_registry.SCENARIOS`; the
validation helpers (:func:`check_number`, :func:`check_passes`, ...) give
its dataclass messages that start with the field's name.
:func:`~kinrefine.diagrams.scenario_comments.write_shipped_scenario`
writes a kind's defaults as a commented file (how
``models/scenarios/ur10_assembly.yaml`` is made).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import importlib
import importlib.resources
import math
import numbers
import re
import textwrap
import types
import typing
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed

from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_registry import SCENARIOS
from kinrefine.models.files import atomic_write_text
from kinrefine.systems.yaml_limits import MAX_BYTES, YamlLimitError, check_yaml_text

SCENARIO_KINDS = {
    entry.name: f"{entry.module}:{entry.class_name}" for entry in SCENARIOS
}
"""Scenario kind (top-level key of a file, ``kinrefine simulate`` name) ->
``module:dataclass`` of its scenario, imported when a file of that kind is
read."""


class ScenarioFileError(ValueError):
    """A scenario file that cannot be read; the message names file and key."""


def scenario_schema(kind: str) -> type:
    """The dataclass of scenario ``kind`` (a key of :data:`SCENARIO_KINDS`)."""
    if kind not in SCENARIO_KINDS:
        raise ValueError(
            f"unknown scenario kind {kind!r}; expected one of "
            f"{', '.join(SCENARIO_KINDS)}"
        )
    module, name = SCENARIO_KINDS[kind].split(":")
    return getattr(importlib.import_module(module), name)


def scenario_kind(scenario) -> str:
    """The kind (top-level key) of a scenario dataclass instance."""
    for kind in SCENARIO_KINDS:
        if isinstance(scenario, scenario_schema(kind)):
            return kind
    raise TypeError(f"{type(scenario).__name__} is not a scenario dataclass")


def shipped_scenarios() -> dict[str, Path]:
    """The scenario files installed with kinrefine: file stem -> path."""
    folder = importlib.resources.files("kinrefine.models") / "scenarios"
    return {
        Path(entry.name).stem: Path(str(entry))
        for entry in sorted(folder.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".yaml")
    }


def resolve_scenario_path(name_or_path) -> Path:
    """A scenario file's path: ``name_or_path`` if it exists, else the shipped
    file of that stem (``point_a`` -> ``models/scenarios/point_a.yaml``)."""
    path = Path(name_or_path)
    if path.exists():
        return path
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise FileNotFoundError(
        f"no scenario file {str(name_or_path)!r}, and no shipped scenario of "
        f"that name ({', '.join(shipped)})"
    )


def load_scenario(path):
    """Read a scenario file into its kind's dataclass (validated).

    Args:
        path: the YAML file.

    Returns:
        The scenario, e.g. a
        :class:`~kinrefine.diagrams.point_scenario.PointScenario` for a
        file whose top-level key is ``point``.

    Raises:
        ScenarioFileError: the file is not a scenario file of a known kind,
            holds an unknown key, a value of the wrong type or one out of
            range; the message names the file and the key.
        FileNotFoundError: there is no such file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no scenario file {str(path)!r}")
    text = _read_text(path)
    try:
        check_yaml_text(text, str(path))
        document = yaml_load(data=text)
    except YamlLimitError as error:
        raise ScenarioFileError(str(error)) from None
    except Exception as error:
        message = " ".join(str(error).split())
        raise ScenarioFileError(f"{path}: not valid YAML: {message}") from None
    return _load_document(document, path, text=text)


def scenario_from_document(document, source: str, defaults=None):
    """A scenario from a parsed scenario file, ``{kind: {field: value}}``.

    Validated as :func:`load_scenario` validates a file (the same checks and
    messages); ``source`` stands for the file's name in the messages, e.g.
    ``"study.yaml, run 3"``.  Keys left out keep those of ``defaults``, a
    scenario of the document's kind (default: the kind's dataclass
    defaults, as for a file).  For callers that build scenarios from
    pieces, as a sweep applies each run's factors to its base scenario.
    """
    return _load_document(copy.deepcopy(document), source, defaults=defaults)


def _load_document(document, path, text=None, defaults=None):
    kinds = ", ".join(SCENARIO_KINDS)
    if not isinstance(document, dict) or len(document) != 1:
        found = list(document) if isinstance(document, dict) else type(document)
        raise ScenarioFileError(
            f"{path}: expected one top-level key naming the scenario kind "
            f"({kinds}), got {found!r}"
        )
    (kind,) = document
    if kind not in SCENARIO_KINDS:
        close = difflib.get_close_matches(str(kind), SCENARIO_KINDS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScenarioFileError(
            f"{path}: unknown scenario kind {kind!r} (the top-level key); "
            f"expected one of {kinds}{hint}"
        )
    schema = scenario_schema(kind)
    if defaults is not None and not isinstance(defaults, schema):
        raise TypeError(f"defaults of a {kind} document must be a {schema.__name__}")
    mirror = _mirror(schema)
    _check_against_schema(document[kind], mirror, kind, path)
    # A file's own text (the one check_yaml_text passed), else the document.
    source = {"data": yaml_dump(document) if text is None else text}
    try:
        loaded = yaml_load_typed(
            schema=mirror,
            child_name=kind,
            defaults=_to_mirror(schema() if defaults is None else defaults),
            **source,
        )
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        # _check_against_schema follows Drake's rules, so this is a case it
        # does not know; pass Drake's message on with the file's name.
        raise ScenarioFileError(f"{path}: {kind}: {error}") from error
    scenario = _from_mirror(loaded, schema, kind, path)
    try:
        check_scenario_bounds(scenario, kind)
    except ValueError as error:
        raise ScenarioFileError(f"{path}: {error}") from None
    return scenario


def _read_text(path: Path) -> str:
    """The file's text; a file too large or not UTF-8 is refused by name."""
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise ScenarioFileError(
                f"{path}: {size} bytes; a scenario file may hold at most {MAX_BYTES}"
            )
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioFileError(
            f"{path}: not UTF-8 text (byte {error.start}); a scenario file is YAML"
        ) from None
    except OSError as error:
        raise ScenarioFileError(
            f"{path}: cannot be read ({error.strerror or error})"
        ) from None


def dump_scenario(scenario, path) -> Path:
    """Write ``scenario`` as a scenario file (atomically); returns the path.

    Every field is written except those that are None (read back as their
    default, None); :func:`load_scenario` of the file equals ``scenario``.
    """
    kind = scenario_kind(scenario)
    schema = scenario_schema(kind)
    header = (
        f"# kinrefine scenario ({schema.__module__}.{schema.__name__}); run with\n"
        f"# kinrefine simulate --scenario {Path(path).name}\n"
    )
    text = yaml_dump_typed(
        _to_mirror(scenario), schema=_mirror(schema), child_name=kind
    )
    return atomic_write_text(path, header + text)


def format_scenario(scenario, comments=None, header: str = "") -> str:
    """``scenario`` as a commented scenario file: every field spelled out.

    Args:
        scenario: a scenario dataclass instance (a kind of
            :data:`SCENARIO_KINDS`).
        comments: dotted key below the kind (``"passes"``,
            ``"operator.tolerance"``) -> the comment for that line: a string
            (written after the value) or (above, after): ``above`` is written
            as comment lines before the key, ``after`` (or None) after it.
        header: comment lines before the top-level key (``# `` added to
            each line that lacks it).

    Lists are written in flow style (``[0.5, 0.0, 0.5]``), a list of lists
    of lists (a pass plan) one entry a line; :func:`load_scenario` of the
    text equals ``scenario`` (floats are written with ``repr``).
    """
    comments = {} if comments is None else comments
    kind = scenario_kind(scenario)
    lines = [
        line if line.startswith("#") else f"# {line}".rstrip()
        for line in header.splitlines()
    ]
    lines.append(f"{kind}:")
    _format_fields(scenario, comments, "", 1, lines)
    unused = set(comments) - _dotted_keys(scenario)
    if unused:
        raise ValueError(f"comments for keys {kind} has not: {sorted(unused)}")
    return "\n".join(lines) + "\n"


_COMMENT_COLUMN = 33
"""Where a top-level key's comment starts (4 more per nesting level)."""


def _dotted_keys(value, prefix: str = "") -> set[str]:
    keys = set()
    for item in dataclasses.fields(value):
        key = f"{prefix}{item.name}"
        keys.add(key)
        child = getattr(value, item.name)
        if dataclasses.is_dataclass(child) and not isinstance(child, type):
            keys |= _dotted_keys(child, f"{key}.")
    return keys


def _format_value(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        plain = re.fullmatch(r"[A-Za-z_][\w.-]*", value)
        special = value.lower() in ("true", "false", "null", "yes", "no", "on", "off")
        return value if plain and not special else _quoted(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_format_value(item) for item in value) + "]"
    raise TypeError(f"cannot write a {type(value).__name__} to a scenario file")


def _quoted(text: str) -> str:
    """``text`` as a double-quoted YAML scalar (JSON's escaping is YAML's)."""
    import json

    return json.dumps(text)


def _format_fields(value, comments, prefix, depth, lines) -> None:
    indent = "  " * depth
    width = 78 - len(indent) - 2
    for item in dataclasses.fields(value):
        key = f"{prefix}{item.name}"
        comment = comments.get(key)
        above, after = comment if isinstance(comment, tuple) else (None, comment)
        if above:
            for paragraph in above.split("\n"):
                for line in textwrap.wrap(paragraph, width) or [""]:
                    lines.append(f"{indent}# {line}".rstrip())
        child = getattr(value, item.name)
        nested = dataclasses.is_dataclass(child) and not isinstance(child, type)
        plan = (
            isinstance(child, list | tuple)
            and len(child) > 0
            and all(
                isinstance(entry, list | tuple)
                and all(isinstance(leg, list | tuple) for leg in entry)
                for entry in child
            )
        )
        if nested or plan:
            text = f"{indent}{item.name}:"
        else:
            text = f"{indent}{item.name}: {_format_value(child)}"
        if after:
            column = _COMMENT_COLUMN + 4 * (depth - 1)
            text = f"{text.ljust(column - 1)} # {after}"
        lines.append(text)
        if nested:
            _format_fields(child, comments, f"{key}.", depth + 1, lines)
        elif plan:
            lines.extend(f"{indent}- {_format_value(entry)}" for entry in child)


# ------------------------------------------------- validation of dataclasses
def check_number(name: str, value, *, low=None, high=None, low_open=False) -> float:
    """``value`` as a float; ValueError naming ``name`` unless it is a finite
    number in [low, high] (``low_open``: (low, high]).  For the scenario
    dataclasses' ``__post_init__``: the message starts with the field's
    name, which :func:`load_scenario` prefixes with the key's path."""
    if isinstance(value, bool) or not isinstance(value, int | float | numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    below = low is not None and (value <= low if low_open else value < low)
    if below or (high is not None and value > high):
        if low_open and low == 0.0 and high is None:
            raise ValueError(f"{name} must be positive, got {value!r}")
        left = "(" if low_open else "["
        low_text = "-inf" if low is None else f"{low:g}"
        high_text = "inf)" if high is None else f"{high:g}]"
        raise ValueError(
            f"{name} must be in {left}{low_text}, {high_text}, got {value!r}"
        )
    return float(value)


def check_integer(name: str, value, *, low: int) -> int:
    """``value`` as an int; ValueError naming ``name`` unless an integer >= low."""
    if isinstance(value, bool) or not isinstance(value, int | numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def check_choice(name: str, value, choices) -> str:
    """ValueError naming ``name`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def check_passes(name: str, passes, *, dwell: bool = False) -> None:
    """A pass plan: each pass a list of legs [to, speed], to in [0, 1], speed
    > 0 [progress/s]; with ``dwell`` a leg may be [to, speed, dwell], dwell
    >= 0 [s].  The message names the leg (``passes[0][1]``)."""
    shape = "[to, speed] or [to, speed, dwell]" if dwell else "[to, speed]"
    sizes = (2, 3) if dwell else (2,)
    for i, legs in enumerate(passes):
        for j, leg in enumerate(legs):
            key = f"{name}[{i}][{j}]"
            if len(leg) not in sizes:
                raise ValueError(f"{key} must be {shape}, got {list(leg)!r}")
            to, speed, *rest = (check_number(key, value) for value in leg)
            if not 0.0 <= to <= 1.0 or speed <= 0.0 or any(v < 0.0 for v in rest):
                condition = "to in [0, 1] and speed > 0"
                if dwell:
                    condition += " (dwell >= 0)"
                raise ValueError(
                    f"{key} must be {shape} with {condition}, got {list(leg)!r}"
                )


def check_vector(
    name: str, value, *, size: int = 3, low=None, low_open=False, what="[x, y, z] [m]"
) -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` floats; ValueError naming ``name``
    unless it is that many finite numbers (each in the range of
    :func:`check_number`).  ``what`` describes the entries in the message."""
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != size:
        raise ValueError(f"{name} must be {what}, {size} numbers, got {value!r}")
    return tuple(
        check_number(f"{name}[{index}]", entry, low=low, low_open=low_open)
        for index, entry in enumerate(value)
    )


def check_knots(name: str, knots) -> None:
    """[progress, speed] knots: progress in [0, 1] and increasing, speed > 0."""
    for k, knot in enumerate(knots):
        key = f"{name}[{k}]"
        if len(knot) != 2:
            raise ValueError(f"{key} must be [progress, speed], got {list(knot)!r}")
        progress, speed = (check_number(key, value) for value in knot)
        if not 0.0 <= progress <= 1.0 or speed <= 0.0:
            raise ValueError(
                f"{key} must be [progress, speed] with progress in [0, 1] and "
                f"speed > 0, got {list(knot)!r}"
            )
        if k > 0 and progress <= knots[k - 1][0]:
            raise ValueError(
                f"{key} progress must be greater than the previous knot's, got "
                f"{list(knot)!r} after {list(knots[k - 1])!r}"
            )


# --------------------------------------------------------------- internals
_MIRRORS: dict[type, type] = {}


def _mirror(schema: type) -> type:
    """A plain (mutable, resolved) dataclass with the fields of ``schema``.

    ``yaml_load_typed`` merges a file into a default instance by setting
    attributes, so it cannot fill a frozen dataclass (PhaseControllerParams
    is one), and it reads ``Field.type`` as written, a string under ``from
    __future__ import annotations``.  The mirror has the resolved types
    (nested dataclasses mirrored too) and the same field names; the loaded
    mirror is turned back into the real classes through their constructors,
    which also runs their validation on the loaded values.
    """
    if schema in _MIRRORS:
        return _MIRRORS[schema]
    hints = _field_types(schema)
    default = schema()
    specification = [
        (
            item.name,
            _mirror_annotation(hints[item.name]),
            dataclasses.field(
                default_factory=functools.partial(
                    copy.deepcopy, _to_mirror(getattr(default, item.name))
                )
            ),
        )
        for item in dataclasses.fields(schema)
    ]
    mirror = dataclasses.make_dataclass(schema.__name__, specification)
    mirror.__module__ = __name__
    _MIRRORS[schema] = mirror
    return mirror


def _field_types(schema: type) -> dict:
    """The resolved annotation of each field of ``schema``; a bare ``tuple``
    whose default is a tuple of numbers reads as ``tuple[float, ...]``."""
    hints = typing.get_type_hints(schema)
    default = None
    for item in dataclasses.fields(schema):
        if hints[item.name] is tuple:
            default = schema() if default is None else default
            value = getattr(default, item.name)
            numbers_only = isinstance(value, tuple) and all(
                isinstance(entry, numbers.Real) and not isinstance(entry, bool)
                for entry in value
            )
            if numbers_only:
                hints[item.name] = tuple[float, ...]
    return hints


def _tuple_item(annotation):
    """X of ``tuple[X, ...]`` or of ``tuple[X, X, X]``, else None."""
    if typing.get_origin(annotation) is not tuple:
        return None
    arguments = typing.get_args(annotation)
    if len(arguments) == 2 and arguments[1] is Ellipsis:
        return arguments[0]
    if arguments and all(argument == arguments[0] for argument in arguments):
        return arguments[0]
    return None


def _mirror_annotation(annotation):
    if dataclasses.is_dataclass(annotation):
        return _mirror(annotation)
    optional = _optional_of(annotation)
    if optional is not None:
        return _mirror_annotation(optional) | None
    if typing.get_origin(annotation) is list:
        (item,) = typing.get_args(annotation)
        return list[_mirror_annotation(item)]
    item = _tuple_item(annotation)
    if item is not None:
        return list[_mirror_annotation(item)]
    return annotation


def _to_mirror(value):
    if isinstance(value, list | tuple):
        return [_to_mirror(item) for item in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        mirror = _mirror(type(value))
        return mirror(
            **{
                item.name: _to_mirror(getattr(value, item.name))
                for item in dataclasses.fields(value)
            }
        )
    return copy.deepcopy(value)


def _describe(annotation) -> str:
    """What a value of type ``annotation`` looks like in YAML, in words."""
    optional = _optional_of(annotation)
    if optional is not None:
        return f"{_describe(optional)} or null"
    origin = typing.get_origin(annotation)
    if origin is list:
        (item,) = typing.get_args(annotation)
        return f"a list of {_plural(_describe(item))}"
    if dataclasses.is_dataclass(annotation):
        return f"a mapping of {annotation.__name__} fields"
    return {
        float: "a number",
        int: "an integer",
        str: "a string",
        bool: "true or false",
    }.get(annotation, getattr(annotation, "__name__", str(annotation)))


def _plural(description: str) -> str:
    for article in ("a ", "an "):
        if description.startswith(article):
            noun = description[len(article) :]
            head, _, tail = noun.partition(" ")
            return f"{head}s {tail}".strip()
    return description


def _optional_of(annotation):
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        arguments = typing.get_args(annotation)
        if len(arguments) == 2 and arguments[1] is type(None):
            return arguments[0]
    return None


def _scalar_fits(value, annotation) -> bool:
    """Whether ``yaml_load_typed`` accepts ``value`` for a scalar type."""
    kind = type(value)
    if kind is annotation:
        return True
    if annotation is float and kind is int:
        return True
    if annotation is int and kind is float:
        return value.is_integer()
    if annotation in (float, int) and kind is str:
        try:
            annotation(value)
        except ValueError:
            return False
        return True
    if annotation is bool and kind is str:
        return value in ("true", "false")
    return False


def _check_against_schema(value, annotation, key: str, path: Path) -> None:
    """Raise ScenarioFileError at the first key whose value does not fit."""

    def wrong(expected):
        return ScenarioFileError(f"{path}: {key}: expected {expected}, got {value!r}")

    optional = _optional_of(annotation)
    if optional is not None:
        if value is None:
            return
        if optional in (float, int, str, bool) and not _scalar_fits(value, optional):
            raise wrong(_describe(annotation))
        _check_against_schema(value, optional, key, path)
        return
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise wrong(_describe(annotation))
        names = {item.name: item.type for item in dataclasses.fields(annotation)}
        for name, item in value.items():
            if name not in names:
                close = difflib.get_close_matches(str(name), names, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ScenarioFileError(
                    f"{path}: unknown key {key}.{name}; {hint}"
                    f"{annotation.__name__} has the keys {', '.join(names)}"
                )
            _check_against_schema(item, names[name], f"{key}.{name}", path)
        return
    if typing.get_origin(annotation) is list:
        if not isinstance(value, list):
            raise wrong(_describe(annotation))
        (item_type,) = typing.get_args(annotation)
        for index, item in enumerate(value):
            _check_against_schema(item, item_type, f"{key}[{index}]", path)
        return
    if annotation in (float, int, str, bool) and not _scalar_fits(value, annotation):
        raise wrong(_describe(annotation))


_LEADING_NAME = re.compile(r"[A-Za-z_]\w*")


def _from_mirror(value, schema, key: str, path: Path):
    """The loaded mirror as instances of the real dataclasses, built through
    their constructors so that their validation runs; errors name the key."""
    optional = _optional_of(schema)
    if optional is not None:
        return None if value is None else _from_mirror(value, optional, key, path)
    if typing.get_origin(schema) is list:
        (item_schema,) = typing.get_args(schema)
        return [
            _from_mirror(item, item_schema, f"{key}[{i}]", path)
            for i, item in enumerate(value)
        ]
    item_schema = _tuple_item(schema)
    if item_schema is not None:
        return tuple(
            _from_mirror(item, item_schema, f"{key}[{i}]", path)
            for i, item in enumerate(value)
        )
    if not dataclasses.is_dataclass(schema):
        return value
    hints = _field_types(schema)
    names = [item.name for item in dataclasses.fields(schema)]
    arguments = {
        name: _from_mirror(getattr(value, name), hints[name], f"{key}.{name}", path)
        for name in names
    }
    try:
        return schema(**arguments)
    except (ValueError, TypeError) as error:
        message = str(error)
        leading = _LEADING_NAME.match(message)
        if leading and leading.group(0) in names:
            raise ScenarioFileError(f"{path}: {key}.{message}") from error
        raise ScenarioFileError(f"{path}: {key}: {message}") from error


__all__ = [
    "SCENARIO_KINDS",
    "ScenarioFileError",
    "check_choice",
    "check_integer",
    "check_knots",
    "check_number",
    "check_passes",
    "check_vector",
    "dump_scenario",
    "format_scenario",
    "load_scenario",
    "resolve_scenario_path",
    "scenario_from_document",
    "scenario_kind",
    "scenario_schema",
    "shipped_scenarios",
]

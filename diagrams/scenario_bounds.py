"""Physical and numerical bounds on the numeric fields of the scenarios.

The scenario dataclasses check signs and types; :data:`BOUNDS` adds the
ranges outside which a run is meaningless or its integration breaks, one
row per kind of field (matched on the field's own name, or on
``parent.name`` where one name means different things, at any depth), with
the reason; the first row that matches applies.
:func:`check_scenario_bounds` walks a scenario and raises a ValueError
naming the dotted key, the range and the value; :func:`load_scenario
<kinrefine.diagrams.scenario_files.load_scenario>`, ``kinrefine simulate``
and every scenario's runner (``run_point_refinement``, ...) call it before
anything is built.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
from typing import NamedTuple


class Bound(NamedTuple):
    pattern: str
    low: float
    high: float
    unit: str
    reason: str


BOUNDS = (
    Bound(
        r"operator\.translational_stiffness",
        10.0,
        1e6,
        "N/m",
        "the hand's stiffness k divides the K_l of the wrench displacement d' "
        "(eq 22, wrench_gain: alpha_z beta_z kappa / k, 0.72 kappa at 800 N/m): "
        "below 10 N/m, a tenth of a relaxed arm's, K_l passes 58 kappa; "
        "above 1e6 as every stiffness",
    ),
    Bound(
        r"operator\.rotational_stiffness",
        0.1,
        1e6,
        "N m/rad",
        "it divides the rotational K_l of d' as the translational one does "
        "(the scenarios' hands: 10-30 N m/rad)",
    ),
    Bound(
        r"perception\.(bias_mm|noise_mm)",
        0.0,
        50.0,
        "mm",
        "the error of the operator's visual estimate of the path: a person "
        "sees a tool 5 cm off the path at arm's length (the default 2 mm is "
        "a visual estimate's few millimetres)",
    ),
    Bound(
        r"perception\.correlation",
        0.005,
        10.0,
        "progress",
        "below 0.005 (25 ms of a 5 s pass) the error would change faster than "
        "the hand reacts (0.15 s) and than its 2001-point grid resolves; above "
        "10 it is a second bias",
    ),
    Bound(
        r"perception\.seed",
        0,
        2**63 - 1,
        "",
        "a seed of numpy's generator, stored as YAML's 64-bit integer",
    ),
    Bound(
        r"perception\.(contact|contact_scale)",
        0.0,
        1.0,
        "",
        "contact intervals are progress in [0, 1]; contact_scale is the "
        "fraction of the visual error left there",
    ),
    Bound(
        r"push_gain",
        0.0,
        5e3,
        "N per unit progress",
        "the hand's push is push_gain times its lead: 5000 gives 500 N at the "
        "default maximum lead of 0.1, far beyond a guiding push (the default "
        "200 gives 20 N)",
    ),
    Bound(
        r"arm_gains\.(translational|rotational)",
        0.0,
        1e6,
        "N/m or N m/rad",
        "an arm's impedance stiffness: above 1e6 the explicit 1 kHz tick of "
        "a 1 kg tool is unstable (sqrt(K/m) dt > 2 from 4e6 N/m)",
    ),
    Bound(
        r".*mass_kg",
        1e-3,
        1e3,
        "kg",
        "below 1 g the 1 kHz impedance tick is unstable (sqrt(K/m) dt > 2 at "
        "K = 3000 N/m for m < 0.75 g)",
    ),
    Bound(
        r".*inertia_kg_m2",
        1e-6,
        1e2,
        "kg m^2",
        "below 1e-6 kg m^2 the rotational tick is unstable at 30 N m/rad",
    ),
    Bound(
        r".*stiffness",
        0.0,
        1e6,
        "N/m or N m/rad",
        "above 1e6 the explicit 1 kHz tick of a 1 kg tool is unstable "
        "(sqrt(K/m) dt > 2 from 4e6 N/m)",
    ),
    Bound(
        r".*damping", 0.0, 1e4, "N s/m or N m s/rad", "a damper that large is a wall"
    ),
    Bound(
        r"gamma",
        0.0,
        1e3,
        "",
        "P = gamma I at each reset; gamma = 10 already diverges the learner, "
        "and 1e308 overflows P on the first update",
    ),
    Bound(
        r".*learning_fraction",
        0.0,
        1.0,
        "",
        "kappa is the fraction of a displacement one update absorbs "
        "(K_l = alpha_z beta_z kappa, displacement_gain): above 1 every update "
        "overshoots, and the paper's regressor diverges over passes already at 1",
    ),
    Bound(
        r"schedule_margin",
        0.0,
        1.0,
        "",
        "a fraction of the critical gain: at 1 the loop is on its boundary",
    ),
    Bound(
        r"stiffness_jump_factor",
        1e-3,
        1e3,
        "",
        "the contact's point stiffness stays within 1e6 N/m of a 1e3 jump "
        "from the default (the stiffness bound's reason)",
    ),
    Bound(r"stiffness_jump_pass", 1, 100, "", "a session has a few passes"),
    Bound(
        r"k[1-4]",
        0.0,
        1e4,
        "",
        "a phase gain that large saturates nu on sensor noise alone",
    ),
    Bound(
        r"nu_max",
        0.0,
        10.0,
        "",
        "the CDMP's RK4 step is stable for nu dt |lambda| / tau <= 1, "
        "nu <= 10 keeps that for tau down to 0.25 s at 1 kHz",
    ),
    Bound(r"num_kernels", 2, 1000, "", "N x N covariance per CDMP"),
    Bound(
        r"max_session_time",
        0.0,
        3600.0,
        "s",
        "the logs of an hour at 1 kHz fill gigabytes",
    ),
    Bound(
        r"(.*_)?duration(_s)?",
        0.0,
        600.0,
        "s",
        "a demonstration or segment longer than 10 min",
    ),
    Bound(r"time_step|log_period", 1e-5, 0.1, "s", "the control loop runs at 0.5-1 ms"),
)
"""One row per kind of field: the field name (a full match), the closed
range [low, high], its unit and why."""


def check_scenario_bounds(scenario, prefix: str = "") -> None:
    """Raise ValueError naming ``prefix.key`` when a numeric field of the
    dataclass ``scenario`` (or of one nested in it) is outside its row of
    :data:`BOUNDS`."""
    parent = prefix.rpartition(".")[2]
    for item in dataclasses.fields(scenario):
        key = f"{prefix}.{item.name}" if prefix else item.name
        value = getattr(scenario, item.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            check_scenario_bounds(value, key)
            continue
        names = (item.name, f"{parent}.{item.name}")
        bound = next(
            (
                row
                for row in BOUNDS
                if any(re.fullmatch(row.pattern, name) for name in names)
            ),
            None,
        )
        if bound is not None:
            _check(key, value, bound)


def _check(key, value, bound: Bound) -> None:
    if isinstance(value, list | tuple):
        for index, entry in enumerate(value):
            _check(f"{key}[{index}]", entry, bound)
        return
    if value is None or isinstance(value, bool):
        return
    if not isinstance(value, numbers.Real) or not math.isfinite(value):
        return
    if not bound.low <= value <= bound.high:
        raise ValueError(
            f"{key} must be in [{bound.low:g}, {bound.high:g}]"
            f"{' ' + bound.unit if bound.unit else ''}, got {value!r} ({bound.reason})"
        )

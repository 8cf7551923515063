"""The regression fixture of every shipped scenario's default metrics.

``tests/fixtures/default_metrics/NAME.json`` holds the ``metrics.json`` that
``kinrefine simulate --scenario NAME`` writes on the scenario's defaults,
without the keys that measure the machine (wall times, realtime factors).
A refactor of the station or session layers must leave every one of them
unchanged; ``tests/test_default_metrics.py`` checks it.

Regenerate (only after a change that is meant to change the numbers, and
say so in the commit)::

    python -m tests.default_metrics            # write the fixtures
    python -m tests.default_metrics --check    # compare, print differences
"""

import argparse
import json
import math
import pathlib
import subprocess
import sys
import tempfile
import time

FIXTURES = pathlib.Path(__file__).parent / "fixtures" / "default_metrics"

SCENARIOS = (
    "point_a",
    "point_b",
    "point_c",
    "panda_pih",
    "panda_grinding",
    "ur10_assembly",
    "dual_lwr_poles",
)

# Keys that measure the machine, not the simulation.
_MACHINE_WORDS = ("wall", "realtime")


def deterministic(metrics):
    """``metrics`` without the keys that measure the machine."""
    if isinstance(metrics, dict):
        return {
            key: deterministic(value)
            for key, value in metrics.items()
            if not any(word in key for word in _MACHINE_WORDS)
        }
    if isinstance(metrics, list):
        return [deterministic(value) for value in metrics]
    return metrics


# The same code gives the same numbers to the last bit on one machine; 1e-6
# leaves room for the last-bit differences of another CPU's BLAS kernels,
# which 70 s of simulated contact can amplify, and is still far below any
# change of behaviour (the smallest a change of the method has made to these
# metrics was about 1e-3).
RELATIVE_TOLERANCE = 1e-6


def differences(actual, expected, *, rel=RELATIVE_TOLERANCE, path="metrics"):
    """The dotted keys at which ``actual`` and ``expected`` differ, each with
    both values; numbers within ``rel`` (relative, or absolute below 1e-12)
    are equal."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        rows = [f"{path}.{key}: missing" for key in expected.keys() - actual.keys()] + [
            f"{path}.{key}: new" for key in actual.keys() - expected.keys()
        ]
        for key in expected.keys() & actual.keys():
            rows += differences(
                actual[key], expected[key], rel=rel, path=f"{path}.{key}"
            )
        return sorted(rows)
    if isinstance(expected, list) and isinstance(actual, list):
        if len(actual) != len(expected):
            return [f"{path}: {len(actual)} items, expected {len(expected)}"]
        rows = []
        for index, (a, e) in enumerate(zip(actual, expected)):
            rows += differences(a, e, rel=rel, path=f"{path}[{index}]")
        return rows
    numbers = (int, float)
    if (
        isinstance(expected, numbers)
        and isinstance(actual, numbers)
        and not isinstance(expected, bool)
        and not isinstance(actual, bool)
    ):
        if math.isclose(actual, expected, rel_tol=rel, abs_tol=1e-12) or (
            math.isnan(actual) and math.isnan(expected)
        ):
            return []
        return [f"{path}: {actual!r}, expected {expected!r}"]
    return [] if actual == expected else [f"{path}: {actual!r}, expected {expected!r}"]


def run_default(name, out_dir) -> dict:
    """``kinrefine simulate --scenario NAME`` on its defaults, in a process of
    its own (as a user runs it); the deterministic part of its metrics."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "kinrefine",
            "simulate",
            "--scenario",
            name,
            "--out",
            str(out_dir),
            "--quiet",
        ],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return deterministic(
        json.loads((pathlib.Path(out_dir) / "metrics.json").read_text())
    )


def as_written(metrics: dict) -> dict:
    """``metrics`` as ``metrics.json`` holds them (JSON's types), without the
    machine's measurements: what a session's result compares as."""
    return deterministic(json.loads(json.dumps(metrics)))


def expected(name) -> dict:
    return json.loads((FIXTURES / f"{name}.json").read_text())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, write nothing")
    parser.add_argument("names", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    failed = 0
    for name in args.names:
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as out:
            metrics = run_default(name, out)
        wall = time.perf_counter() - start
        if args.check:
            rows = differences(metrics, expected(name))
            failed += bool(rows)
            print(f"{name}: {'unchanged' if not rows else 'CHANGED'} ({wall:.0f} s)")
            for row in rows:
                print(f"  {row}")
        else:
            FIXTURES.mkdir(parents=True, exist_ok=True)
            target = FIXTURES / f"{name}.json"
            target.write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n")
            print(f"{name}: written ({wall:.0f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

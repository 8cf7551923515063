"""``kinrefine figures``: every figure of kinrefine, regenerated from simulations.

Usage::

    kinrefine figures --out DIR [--quick] [--only NAME ...] [--quiet]

Each figure comes from a *source*, a simulation or an analysis run by the
scenario's own runner and drawn by its own plotting function (nothing here
simulates or plots by itself):

=====================  =========================  ==============================
figure                 source                     drawn by
=====================  =========================  ==============================
``pih_paths``          ``panda-pih``              ``plot_panda_paths``
``grinding_paths``     ``panda-grinding``         ``plot_grinding_paths``
``grinding_force``     ``panda-grinding``         ``plot_force_along_path``
``convergence``        ``point_a/b/c``            ``plot_convergence``
``speed_profile``      ``point_a``                ``plot_speed_profile``
``batch_vs_recursive`` ``point_a``                ``plot_batch_against_recursive``
``pih_paths_3d``       ``panda-pih(-paper)``      ``plot_pih_paths_3d``
``grinding_paths_3d``  ``panda-grinding(-paper)`` ``plot_grinding_paths_3d``
``bimanual_paths_3d``  ``dual-lwr-poles(-paper)`` ``plot_bimanual_paths_3d``
``stability_V_*``      ``stability_V``            ``kinrefine stability``
=====================  =========================  ==============================

* ``pih_paths``: original and refined positional paths of the peg-in-hole
  session, the intended path and the hole (Fig. 3 of the paper).
* ``grinding_paths``: original and refined paths of the grinding transfer,
  the intended path and both shoes' surfaces (Fig. 5); ``grinding_force``:
  the contact force along the path in the replays, with the success band.
* ``convergence``: RMS position and orientation error to the target after
  each pass, variants a, b and c of the point scenario.
* ``speed_profile``: nu(s) before and after the velocity pass (variant a).
* ``batch_vs_recursive``: the recursive learner against the batch baseline
  (ref [16]) replayed three ways (variant a).
* ``pih_paths_3d``, ``grinding_paths_3d``, ``bimanual_paths_3d``: Figs 3
  and 5 in 3-D as the paper draws them, and an analogue of its Fig. 7 (the
  bimanual carry), one panel per method: kinrefine's defaults and the
  paper's method (``method: paper``; a source ``NAME-paper`` runs it),
  each titled with its outcome (:mod:`kinrefine.analysis.method_figures`).
* ``stability_V_LOOP_stability_map``, ``..._critical_gain``,
  ``..._eigenvalue_loci`` (and whatever else ``kinrefine stability`` draws)
  for each variant V and each of its loops.

``--only`` takes the names of the first column (``stability`` for all the
stability figures) and runs only the sources they need.

Output in ``DIR``: each figure as ``NAME.pdf`` (vector) and ``NAME.png``
(300 dpi), in the one style of :mod:`kinrefine.diagrams.style`;
``data/SOURCE/`` with each source's ``metrics.json`` (or
``stability.json``), the point sessions' ``scenario.yaml`` and the
stability command's log; and ``figures.json``:

* ``format`` (``"kinrefine-figures"``), ``version`` (1), ``quick``.
* ``total_seconds``: wall time of the whole command.
* ``sources``: one entry per source: ``name``, ``command`` (the kinrefine
  command that reruns it, paths relative to DIR: it writes the same data
  and figures, and a few more of its own),
  ``seconds`` (its wall time, simulation and figures), ``changes`` (the
  quick mode's changes to the scenario's defaults; empty in full mode).
* ``figures``: one entry per figure: ``name``, ``title``, ``files`` (PDF
  and PNG, relative to DIR), ``sources``, ``command`` (of its sources,
  joined by ``&&``), ``plot_seconds`` (drawing it; None for the stability
  figures, drawn inside their command) and ``seconds`` (its sources' and
  its own: what regenerating this figure alone costs; figures that share a
  source count it each).

What ``--quick`` shortens, and its time: ``docs/experiments/bench.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from kinrefine.analysis.progress import (
    ProgressReporter,
    format_duration,
    progress_wanted,
)
from kinrefine.analysis.refinement_plots import (
    plot_batch_against_recursive,
    plot_convergence,
    plot_speed_profile,
)
from kinrefine.analysis.stability_cli import add_stability_parser
from kinrefine.diagrams.methods import METHODS
from kinrefine.models.files import atomic_write_text
from kinrefine.systems.output_folder import staged_output

# Each source imports its scenario module when it is planned or run, on
# purpose: every ``kinrefine`` command line imports this module (for its
# parser), and the scenarios' Drake diagrams would add about 2 s to each.

FIGURE_NAMES = (
    "pih_paths",
    "grinding_paths",
    "grinding_force",
    "convergence",
    "speed_profile",
    "batch_vs_recursive",
    "pih_paths_3d",
    "grinding_paths_3d",
    "bimanual_paths_3d",
    "stability",
)
"""What ``--only`` selects (``stability``: every stability figure)."""

POINT_VARIANTS = ("a", "b", "c")
STABILITY_VARIANTS = ("a", "b", "c")

QUICK_PACE = 2.0
"""How much faster the operator moves along the passes in ``--quick``."""

QUICK_MAX_TIME = 30.0
"""Simulated-time limit of a quick session [s] (the point scenario's
``max_time``, the robot scenarios' ``max_session_time``): a quick run ends
even if a leg stalls."""

QUICK_PATIENCE = 1.0
"""How long the operator waits for the robot at a leg's end in ``--quick``
[s] (the scenarios wait 2-4 s; the robot's lag spends most of them)."""

EXPECTED_SECONDS = {
    False: {
        "point": 25.0,
        "point_a": 80.0,
        "panda-pih": 70.0,
        "panda-grinding": 70.0,
        "dual-lwr-poles": 150.0,
        "stability_b": 20.0,
    },
    True: {
        "point": 6.0,
        "point_a": 25.0,
        "panda-pih": 25.0,
        "panda-grinding": 25.0,
        "dual-lwr-poles": 50.0,
    },
}
"""Wall time of each source as measured on a 2-core machine shared with
other jobs [s], by quick; only for the progress line's ETA, which is
rescaled by the measured times as the run goes (unlisted: 5 s)."""


_TITLES = {
    "pih_paths": "peg-in-hole: original and refined positional paths",
    "grinding_paths": "grinding: original and refined paths on the target shoe",
    "grinding_force": "grinding: contact force along the path, with the band",
    "convergence": "point scenario: RMS error per pass, variants a, b, c",
    "speed_profile": "point scenario (a): nu(s) before and after the velocity pass",
    "batch_vs_recursive": "point scenario (a): batch regression against recursive",
    "pih_paths_3d": "peg-in-hole in 3-D (Fig. 3): kinrefine and the paper's method",
    "grinding_paths_3d": "grinding in 3-D (Fig. 5): kinrefine and the paper's method",
    "bimanual_paths_3d": (
        "bimanual carry in 3-D (after Fig. 7): kinrefine and the paper's method"
    ),
}


@dataclass
class _Source:
    """One simulation or analysis whose results figures are drawn from."""

    name: str
    run: Callable[[_Run], None]
    figures: tuple[str, ...]
    command: str = ""
    changes: dict = field(default_factory=dict)
    seconds: float = 0.0


@dataclass
class _Run:
    """State shared by the sources of one ``make_figures`` call."""

    out: Path
    quiet: bool
    selected: set[str]
    results: dict = field(default_factory=dict)
    sessions: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)

    def data_dir(self, source: str) -> Path:
        folder = self.out / "data" / source
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def wanted(self, name: str) -> bool:
        return name in self.selected or (
            name.startswith("stability") and "stability" in self.selected
        )

    def plot(self, name: str, sources, draw: Callable[[Path], list[Path]]):
        """Draw figure ``name`` with ``draw(path_without_suffix)``, timed."""
        if not self.wanted(name):
            return
        start = time.perf_counter()
        files = draw(self.out / name)
        self.add(name, sources, files, time.perf_counter() - start)

    def add(self, name, sources, files, plot_seconds, title=None):
        self.figures.append(
            {
                "name": name,
                "title": title or _TITLES.get(name, name.replace("_", " ")),
                "files": sorted(str(Path(f).relative_to(self.out)) for f in files),
                "sources": list(sources),
                "plot_seconds": plot_seconds,
            }
        )


def _faster(knots, factor: float = QUICK_PACE) -> list[list[float]]:
    """(progress, speed) pairs with every speed multiplied by ``factor``; a
    leg's dwell ([to, speed, dwell]) is dropped: quick mode presses at no
    end of the path."""
    return [[float(to), float(speed) * factor] for to, speed, *_ in knots]


def _quick_changes(scenario, passes, keep_velocity_pass: bool) -> dict:
    """The quick mode's changes to a scenario: ``passes``, the velocity pass
    kept (as it is: a faster profile would ask for more than the phase
    controller's nu_max) or dropped, no press at the ends of the path, and
    an operator who waits at most :data:`QUICK_PATIENCE` for the robot at
    the end of a leg (dotted keys for nested fields: ``operator.patience``)."""
    changes = {"passes": passes}
    if not keep_velocity_pass:
        changes["velocity_profile"] = []
    if getattr(scenario, "end_dwell_s", 0.0):
        changes["end_dwell_s"] = 0.0
    changes["operator.patience"] = min(scenario.operator.patience, QUICK_PATIENCE)
    if hasattr(scenario, "max_session_time"):
        changes["max_session_time"] = QUICK_MAX_TIME
    return changes


def _changed(scenario, changes: dict):
    """``scenario`` with ``changes`` (dotted keys for nested fields)."""
    top, nested = {}, {}
    for key, value in changes.items():
        if "." in key:
            outer, inner = key.split(".", 1)
            nested.setdefault(outer, {})[inner] = value
        else:
            top[key] = value
    for outer, values in nested.items():
        top[outer] = dataclasses.replace(getattr(scenario, outer), **values)
    return dataclasses.replace(scenario, **top)


# ----------------------------------------------------------------- sources
def _point_source(variant: str, quick: bool) -> _Source:
    from kinrefine.diagrams.point_scenario import (
        PointScenario,
    )

    scenario = PointScenario(variant=variant)
    changes = {}
    if quick:
        # One pass forward, the last leg of the built-in first pass.
        passes = [_faster(scenario.passes[0][-1:])]
        changes = _quick_changes(scenario, passes, variant == "a")
    scenario = _changed(scenario, changes)
    if quick:
        # An argument of run_point_refinement, not a scenario field: the
        # command line's session stops at its default, 200 s.
        changes["max_time"] = QUICK_MAX_TIME
    name = f"point_{variant}"
    figures = ("convergence",)
    if variant == "a":
        figures += ("speed_profile", "batch_vs_recursive")
    if quick:
        command = (
            f"kinrefine simulate --scenario data/{name}/scenario.yaml --out data/{name}"
        )
    else:
        command = f"kinrefine simulate point --variant {variant} --out data/{name}"

    def run(state: _Run) -> None:
        from kinrefine.diagrams.point_refinement import (
            point_batch_baselines,
            run_point_refinement,
        )
        from kinrefine.diagrams.scenario_files import dump_scenario
        from kinrefine.diagrams.session import write_metrics

        folder = state.data_dir(name)
        dump_scenario(scenario, folder / "scenario.yaml")
        limit = {"max_time": QUICK_MAX_TIME} if quick else {}
        with ProgressReporter(f"  point {variant}", quiet=state.quiet) as progress:
            result = run_point_refinement(scenario, progress=progress, **limit)
        if variant == "a":
            if "velocity_pass" in result.metrics:
                state.plot(
                    "speed_profile",
                    [name],
                    lambda path: plot_speed_profile(result, scenario, path),
                )
            if state.wanted("batch_vs_recursive"):
                batch = point_batch_baselines(result)
                state.plot(
                    "batch_vs_recursive",
                    [name],
                    lambda path: plot_batch_against_recursive(
                        result.target, result.refined_policy, batch, path
                    ),
                )
        write_metrics(folder / "metrics.json", result.metrics)
        state.results[name] = result.metrics

    return _Source(name, run, figures, command, changes)


def _convergence_source() -> _Source:
    def run(state: _Run) -> None:
        names = [f"point_{v}" for v in POINT_VARIANTS]
        metrics = {v: state.results[f"point_{v}"] for v in POINT_VARIANTS}
        state.plot("convergence", names, lambda p: plot_convergence(metrics, p))

    return _Source("convergence", run, ("convergence",))


def _method_name(scenario_name: str, method: str) -> str:
    """A robot session's source name: the scenario's, ``-paper`` for the
    paper's method."""
    return scenario_name if method == "kinrefine" else f"{scenario_name}-paper"


def _method_option(method: str) -> str:
    return "" if method == "kinrefine" else " --method paper"


def _panda_pih_source(quick: bool, method: str = "kinrefine") -> _Source:
    from kinrefine.diagrams.panda_pih_scenario import (
        PandaPihScenario,
    )

    scenario = PandaPihScenario(method=method)
    changes = {}
    if quick:
        # The built-in first pass: back up from where the attempt stopped,
        # then down into the hole.
        changes = _quick_changes(scenario, [_faster(scenario.passes[0])], False)
        # The operator's pace along the path (it slows at the hole) sets the
        # guided legs' speed in this scenario, not the legs' own speeds.
        changes["guide_speed_profile"] = _faster(scenario.guide_speed_profile)
    scenario = _changed(scenario, changes)
    name = _method_name("panda-pih", method)
    figures = ("pih_paths_3d",)
    if method == "kinrefine":
        figures = ("pih_paths", *figures)
    command = f"kinrefine simulate panda-pih{_method_option(method)} --out data/{name}"
    if quick:
        command = f"kinrefine figures --quick --only {' '.join(figures)} --out ."

    def run(state: _Run) -> None:
        from kinrefine.diagrams.panda_refinement import (
            plot_panda_paths,
            run_panda_pih,
        )
        from kinrefine.diagrams.session import write_metrics

        result = run_panda_pih(scenario)
        write_metrics(state.data_dir(name) / "metrics.json", result.metrics)
        state.sessions[name] = result
        if method == "kinrefine":
            state.plot("pih_paths", [name], lambda p: plot_panda_paths(result, p))

    return _Source(name, run, figures, command, changes)


def _panda_grinding_source(quick: bool, method: str = "kinrefine") -> _Source:
    from kinrefine.diagrams.panda_grinding_scenario import (
        PandaGrindingScenario,
    )

    scenario = PandaGrindingScenario(method=method)
    changes = {}
    if quick:
        # Once over the shoe: the first leg of the built-in first pass.
        changes = _quick_changes(scenario, [_faster(scenario.passes[0][:1])], False)
    scenario = _changed(scenario, changes)
    name = _method_name("panda-grinding", method)
    figures = ("grinding_paths_3d",)
    if method == "kinrefine":
        figures = ("grinding_paths", "grinding_force", *figures)
    command = (
        f"kinrefine simulate panda-grinding{_method_option(method)} --out data/{name}"
    )
    if quick:
        changes["first_shoe_replay"] = False
        command = f"kinrefine figures --quick --only {' '.join(figures)} --out ."

    def run(state: _Run) -> None:
        from kinrefine.diagrams.panda_grinding import (
            plot_force_along_path,
            plot_grinding_paths,
            run_panda_grinding,
        )
        from kinrefine.diagrams.session import write_metrics

        result = run_panda_grinding(scenario, first_shoe_replay=not quick)
        write_metrics(state.data_dir(name) / "metrics.json", result.metrics)
        state.sessions[name] = result
        if method == "kinrefine":
            sources = [name]
            state.plot(
                "grinding_paths", sources, lambda p: plot_grinding_paths(result, p)
            )
            state.plot(
                "grinding_force", sources, lambda p: plot_force_along_path(result, p)
            )

    return _Source(name, run, figures, command, changes)


def _dual_lwr_source(quick: bool, method: str = "kinrefine") -> _Source:
    from kinrefine.diagrams.dual_lwr import DualLwrPolesScenario

    scenario = DualLwrPolesScenario(method=method)
    name = _method_name("dual-lwr-poles", method)
    command = (
        f"kinrefine simulate dual-lwr-poles{_method_option(method)} --out data/{name}"
    )
    changes = {}
    if quick:
        # Once over the obstacle, the first leg of the scenario's own
        # shortened session, and no insertion (the session runs at about a
        # quarter of real time).
        changes = {"passes": scenario.quick_passes[:1], "insertion_depth_m": 0.0}
        command = "kinrefine figures --quick --only bimanual_paths_3d --out ."
    scenario = _changed(scenario, changes)

    def run(state: _Run) -> None:
        from kinrefine.diagrams.dual_lwr import run_dual_lwr_poles
        from kinrefine.diagrams.session import write_metrics

        with ProgressReporter(f"  {name}", quiet=state.quiet) as progress:
            result = run_dual_lwr_poles(scenario, progress=progress)
        write_metrics(state.data_dir(name) / "metrics.json", result.metrics)
        state.sessions[name] = result

    return _Source(name, run, ("bimanual_paths_3d",), command, changes)


METHOD_FIGURES = {
    "pih_paths_3d": ("panda-pih", "plot_pih_paths_3d"),
    "grinding_paths_3d": ("panda-grinding", "plot_grinding_paths_3d"),
    "bimanual_paths_3d": ("dual-lwr-poles", "plot_bimanual_paths_3d"),
}
"""The figures drawn for both methods: figure -> (scenario source, drawing
function of :mod:`kinrefine.analysis.method_figures`)."""


def _methods_source(figure: str) -> _Source:
    """The figure ``figure`` of :data:`METHOD_FIGURES` from the sessions of
    both methods, once both have run."""
    scenario_name, function = METHOD_FIGURES[figure]

    def run(state: _Run) -> None:
        from kinrefine.analysis import method_figures

        names = [_method_name(scenario_name, m) for m in METHODS]
        results = dict(zip(METHODS, (state.sessions[n] for n in names)))
        draw = getattr(method_figures, function)
        state.plot(figure, names, lambda p: draw(results, p))

    return _Source(figure, run, (figure,))


def _stability_source(variant: str, quick: bool) -> _Source:
    name = f"stability_{variant}"
    options = ["--quick"] if quick else []

    def run(state: _Run) -> None:
        folder = state.data_dir(name)
        log = folder / "log.txt"
        # ``kinrefine stability`` as the command line parses it.
        parser = argparse.ArgumentParser(prog="kinrefine")
        add_stability_parser(parser.add_subparsers(dest="command"))
        args = parser.parse_args(
            ["stability", "--variant", variant, "--out", str(folder), *options]
        )
        with open(log, "w") as stream, contextlib.redirect_stdout(stream):
            code = args.run(args)
        if code != 0:
            raise RuntimeError(
                f"kinrefine stability --variant {variant} failed ({code}): "
                f"{log.read_text()}"
            )
        for pdf in sorted(folder.glob("*.pdf")):
            png = pdf.with_suffix(".png")
            figure = f"{name}_{pdf.stem}"
            files = []
            for path in (pdf, png):
                if path.exists():
                    files.append(path.replace(state.out / f"{figure}{path.suffix}"))
            title = f"stability, variant {variant}: {pdf.stem.replace('_', ' ')}"
            state.add(figure, [name], files, None, title=title)

    command = " ".join(
        ["kinrefine stability --variant", variant, "--out", f"data/{name}", *options]
    )
    return _Source(name, run, ("stability",), command)


def plan(quick: bool = False, only=None) -> list[_Source]:
    """The sources to run, in order, for the figures ``only`` (default all)."""
    selected = set(FIGURE_NAMES if not only else only)
    unknown = selected - set(FIGURE_NAMES)
    if unknown:
        raise ValueError(
            f"unknown figure {', '.join(sorted(unknown))}; choose from "
            f"{', '.join(FIGURE_NAMES)}"
        )
    sources = [_point_source(v, quick) for v in POINT_VARIANTS]
    sources.append(_convergence_source())
    for scenario_source in (
        _panda_pih_source,
        _panda_grinding_source,
        _dual_lwr_source,
    ):
        sources += [scenario_source(quick, method) for method in METHODS]
    sources += [_methods_source(figure) for figure in METHOD_FIGURES]
    sources += [_stability_source(v, quick) for v in STABILITY_VARIANTS]
    if "convergence" not in selected:
        # Variants b and c are there for the convergence figure only.
        sources = [s for s in sources if s.name not in ("point_b", "point_c")]
    return [s for s in sources if selected & set(s.figures)]


class _Steps:
    """One progress line per source on a terminal: elapsed time and ETA."""

    def __init__(self, sources, quick: bool, quiet: bool, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_wanted(self.stream, quiet)
        table = EXPECTED_SECONDS[quick]
        # A paper-method source takes as long as its kinrefine twin.
        names = [s.name.removesuffix("-paper") for s in sources]
        self.expected = [
            table.get(name, table.get(name.split("_")[0], 5.0)) for name in names
        ]
        self.count = len(sources)
        self.start = time.perf_counter()

    def begin(self, index: int, source: _Source) -> None:
        if self.enabled:
            label = source.command or source.name
            print(f"figures [{index + 1}/{self.count}] {label}", file=self.stream)

    def end(self, index: int, source: _Source) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        done = sum(self.expected[: index + 1])
        left = sum(self.expected[index + 1 :]) * elapsed / max(done, 1e-9)
        eta = f", ETA {format_duration(left)}" if index + 1 < self.count else ""
        print(
            f"figures [{index + 1}/{self.count}] {source.name}: "
            f"{format_duration(source.seconds)} (elapsed "
            f"{format_duration(elapsed)}{eta})",
            file=self.stream,
            flush=True,
        )


def make_figures(out, *, quick: bool = False, only=None, quiet: bool = False):
    """Run the sources, draw the figures into ``out``, write figures.json.

    Args:
        out: the output folder (created).
        quick: shortened simulations (module docstring).
        only: figure names of :data:`FIGURE_NAMES` to make (default all).
        quiet: no progress lines (they are drawn only on a terminal, never
            in CI, anyway).

    Returns:
        The content of ``figures.json`` (module docstring) as a dict.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sources = plan(quick, only)
    state = _Run(out, quiet, set(FIGURE_NAMES if not only else only))
    steps = _Steps(sources, quick, quiet)
    for index, source in enumerate(sources):
        steps.begin(index, source)
        start = time.perf_counter()
        source.run(state)
        source.seconds = time.perf_counter() - start
        steps.end(index, source)
    by_name = {s.name: s for s in sources}
    for figure in state.figures:
        own = [by_name[name] for name in figure["sources"]]
        figure["command"] = " && ".join(s.command for s in own)
        figure["seconds"] = sum(s.seconds for s in own) + (
            figure["plot_seconds"] or 0.0
        )
    report = {
        "format": "kinrefine-figures",
        "version": 1,
        "quick": bool(quick),
        "total_seconds": time.perf_counter() - steps.start,
        "sources": [
            {
                "name": s.name,
                "command": s.command,
                "seconds": s.seconds,
                "changes": s.changes,
            }
            for s in sources
            if s.command
        ],
        "figures": state.figures,
    }
    atomic_write_text(out / "figures.json", json.dumps(report, indent=2) + "\n")
    return report


# -------------------------------------------------------------------- CLI
def add_figures_parser(subparsers):
    """Register ``figures`` on an argparse subparsers object."""
    parser = subparsers.add_parser(
        "figures",
        help="regenerate every figure from simulations (PDF and PNG)",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="shortened simulations: the same figures in about a minute and a half",
    )
    parser.add_argument(
        "--only",
        nargs="+",
        choices=FIGURE_NAMES,
        default=None,
        metavar="NAME",
        help=f"make only these figures ({', '.join(FIGURE_NAMES)})",
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress lines (shown only on a terminal, never in CI)",
    )
    parser.set_defaults(run=command_figures)
    return parser


def command_figures(args) -> int:
    with staged_output(args.out, "figures") as staged:
        report = make_figures(
            staged.path, quick=args.quick, only=args.only, quiet=args.quiet
        )
    for figure in report["figures"]:
        print(
            f"{figure['name']}: {', '.join(figure['files'])} "
            f"({format_duration(figure['seconds'])})"
        )
    print(
        f"wrote {len(report['figures'])} figures and "
        f"{Path(args.out) / 'figures.json'} in "
        f"{format_duration(report['total_seconds'])}"
    )
    return 0


__all__ = ["FIGURE_NAMES", "add_figures_parser", "make_figures", "plan"]

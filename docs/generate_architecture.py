"""Generate docs/ports.md and docs/diagrams/*.dot from the built diagrams.

Run from the repository root after changing a system's ports::

    python docs/generate_architecture.py

Every diagram the scenarios build is built here, with its defaults; each
kinrefine LeafSystem found in them is listed with its ports, read from the
system itself (name, vector size or abstract), and each diagram's
``GetGraphvizString`` is written as a Graphviz file, rendered to SVG when
Graphviz's ``dot`` is on the PATH.  ``tests/test_docs.py`` checks that
``docs/ports.md`` is what this script writes.
"""

from __future__ import annotations

import inspect
import re
import shutil
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent


def _point(fused: bool):
    from kinrefine.diagrams.point_refinement import (
        make_point_diagram,
    )
    from kinrefine.diagrams.point_scenario import (
        PointScenario,
    )
    from kinrefine.models.demonstrations import peg_in_hole_approach
    from kinrefine.systems.cdmp import CartesianDmp

    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=30)
    return make_point_diagram(dmp, PointScenario(), fused=fused).diagram


def _panda_pih():
    from kinrefine.diagrams.panda_pih_scenario import (
        PandaPihScenario,
    )
    from kinrefine.diagrams.panda_pih_station import (
        make_panda_station,
    )
    from kinrefine.models.demonstrations import peg_in_hole_approach
    from kinrefine.systems.cdmp import CartesianDmp

    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=30)
    return make_panda_station(dmp, PandaPihScenario()).diagram


def _panda_grinding():
    from kinrefine.diagrams.panda_grinding_scenario import (
        PandaGrindingScenario,
        fit_policy,
    )
    from kinrefine.diagrams.panda_grinding_station import (
        make_grinding_station,
    )

    scenario = PandaGrindingScenario()
    return make_grinding_station(fit_policy(scenario), scenario).diagram


def _ur10_assembly():
    from kinrefine.diagrams.ur10_scenario import (
        Ur10AssemblyScenario,
        fit_policy,
    )
    from kinrefine.diagrams.ur10_station import (
        make_ur10_station,
    )

    scenario = Ur10AssemblyScenario()
    return make_ur10_station(fit_policy(scenario), scenario).diagram


DIAGRAMS = {
    "point": (
        "`kinrefine simulate point` (the fused learning stack)",
        lambda: _point(True),
    ),
    "point_modular": (
        "the same, its stack as five systems (`make_point_diagram(fused=False)`)",
        lambda: _point(False),
    ),
    "panda_pih": ("`kinrefine simulate panda-pih`", _panda_pih),
    "panda_grinding": ("`kinrefine simulate panda-grinding`", _panda_grinding),
    "ur10_assembly": ("`kinrefine simulate ur10-assembly`", _ur10_assembly),
}
"""Diagram name -> (what builds it, builder returning the Diagram)."""


def _class_name(system) -> str:
    # A template system's class is an instantiation, named like
    # FsImpedanceController_[float] (pydrake spells the brackets 𝓣 and 𝓤).
    return re.split(r"_[\[𝓣]", type(system).__name__)[0]


def _port_rows(ports) -> list[str]:
    from pydrake.systems.framework import PortDataType

    rows = []
    for port in ports:
        vector = port.get_data_type() == PortDataType.kVectorValued
        rows.append(f"`{port.get_name()}` ({port.size() if vector else 'abstract'})")
    return rows


WIRED = "point_modular"
"""The diagram whose connections ports.md lists, input by input."""


def _display_name(system) -> str:
    name = _class_name(system)
    return "MultibodyPlant" if name.startswith("MultibodyPlant") else name


def _connections(diagram) -> list[tuple[str, str, str, str]]:
    """(to system, input, from system, output), loggers left out."""
    rows = []
    for (to, i), (source, j) in diagram.connection_map().items():
        if _display_name(to) == "VectorLogSink":
            continue
        rows.append(
            (
                _display_name(to),
                to.get_input_port(i).get_name(),
                _display_name(source),
                source.get_output_port(j).get_name(),
            )
        )
    return sorted(rows)


def _sorted_edges(dot: str) -> str:
    """``dot`` with each run of edge lines sorted: Drake writes the edges in
    an order that changes from run to run, which would make every
    regeneration a diff."""
    lines, out, run = dot.splitlines(), [], []
    for line in lines:
        if " -> " in line:
            run.append(line)
            continue
        out += sorted(run)
        run = []
        out.append(line)
    return "\n".join(out + sorted(run)) + "\n"


def collect():
    """({class: {module, summary, inputs, outputs, diagrams}}, {name: dot},
    the connections of :data:`WIRED`)."""
    systems, dots, wiring = {}, {}, []
    for name, (_, build) in DIAGRAMS.items():
        diagram = build()
        dots[name] = _sorted_edges(diagram.GetGraphvizString(max_depth=1))
        if name == WIRED:
            wiring = _connections(diagram)
        for system in diagram.GetSystems():
            module = type(system).__module__
            if not module.startswith("kinrefine."):
                continue
            entry = systems.setdefault(
                _class_name(system),
                {
                    "module": module,
                    "summary": (inspect.getdoc(type(system)) or "").split("\n\n")[0],
                    "inputs": _port_rows(
                        system.get_input_port(i)
                        for i in range(system.num_input_ports())
                    ),
                    "outputs": _port_rows(
                        system.get_output_port(i)
                        for i in range(system.num_output_ports())
                    ),
                    "diagrams": [],
                },
            )
            if name not in entry["diagrams"]:
                entry["diagrams"].append(name)
    return systems, dots, wiring


def _plain(text: str) -> str:
    """A docstring's Sphinx roles as code spans: :class:`~a.b.C` -> `C`."""
    return re.sub(r":\w+:`~?([\w.]+)`", lambda m: f"`{m[1].split('.')[-1]}`", text)


def ports_markdown(systems, wiring) -> str:
    lines = [
        "# Systems and their ports",
        "",
        "Generated by `docs/generate_architecture.py` from the diagrams the "
        "scenarios build (do not edit by hand; `tests/test_docs.py` checks it "
        "is current). Sizes are vector sizes; *abstract* ports carry a Drake "
        "value (a wrench list, a pose). Diagrams:",
        "",
    ]
    lines += [f"* `{name}`: {what}" for name, (what, _) in DIAGRAMS.items()]
    for name in sorted(systems, key=lambda n: (systems[n]["module"], n)):
        entry = systems[name]
        summary = _plain(" ".join(entry["summary"].split()))
        lines += [
            "",
            f"## `{name}`",
            "",
            f"`{entry['module']}`, in {', '.join(entry['diagrams'])}. {summary}",
            "",
            "| inputs | outputs |",
            "|---|---|",
        ]
        inputs, outputs = entry["inputs"], entry["outputs"]
        for k in range(max(len(inputs), len(outputs), 1)):
            left = inputs[k] if k < len(inputs) else ""
            right = outputs[k] if k < len(outputs) else ""
            lines.append(f"| {left} | {right} |")
    lines += [
        "",
        f"## Connections of `{WIRED}`",
        "",
        "Every input of the robot-free refinement diagram with its stack as "
        "five systems, and the output that feeds it (the loggers left out):",
        "",
        "| system | input | from | output |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | `{b}` | {c} | `{d}` |" for a, b, c, d in wiring]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    systems, dots, wiring = collect()
    (DOCS / "ports.md").write_text(ports_markdown(systems, wiring))
    folder = DOCS / "diagrams"
    folder.mkdir(exist_ok=True)
    dot = shutil.which("dot")
    for name, text in dots.items():
        path = folder / f"{name}.dot"
        path.write_text(text)
        if dot is not None:
            subprocess.run(
                [dot, "-Tsvg", str(path), "-o", str(path.with_suffix(".svg"))]
            )
    print(f"wrote {DOCS / 'ports.md'} and {len(dots)} diagrams in {folder}")
    if dot is None:
        print("Graphviz's dot is not installed: .dot files only, no .svg")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""The package's imports keep its layers: models <- systems <- diagrams <-
analysis <- cli, each importing only from its left, and no module imports
another module's underscore name.

Every import statement counts, at module top or inside a function:
``from kinrefine.x import y``, ``import kinrefine.x`` and relative imports.
``models`` imports nothing of kinrefine; the package root (``__init__.py``,
``cli.py``, ``__main__.py``) may import everything.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "kinrefine"
LAYERS = ("models", "systems", "diagrams", "analysis")
"""The subpackages, lowest first; the package root is above them all."""


def module_name(path: Path, root: Path) -> str:
    """``kinrefine.systems.cdmp`` for ``root/systems/cdmp.py``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([PACKAGE, *parts])


def layer(module: str) -> int:
    """The rank of a kinrefine module: 0 for models, ..., len(LAYERS) for the
    package root and anything outside the subpackages."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in LAYERS:
        return LAYERS.index(parts[1])
    return len(LAYERS)


def _absolute(node: ast.ImportFrom, importer: str, is_package: bool) -> str:
    """The module a (possibly relative) ``from ... import`` names."""
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    # In a package's __init__, "." is the package itself.
    base = base[: len(base) - node.level + (1 if is_package else 0)]
    return ".".join(base + ([node.module] if node.module else []))


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def package_modules(root: Path) -> list[Path]:
    """Every .py file of the package under ``root``: the root's own files and
    the subpackages' (not tests/ or docs/, which are not installed)."""
    paths = list(root.glob("*.py"))
    for subpackage in LAYERS:
        paths += (root / subpackage).rglob("*.py")
    return sorted(paths)


def offending_imports(root: Path) -> list[str]:
    """One line ``file:line: what`` for each import that breaks a layer rule."""
    found = []
    for path in package_modules(root):
        importer = module_name(path, root)
        where = path.relative_to(root).as_posix()
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                imported = [(alias.name, None) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                source = _absolute(node, importer, path.name == "__init__.py")
                imported = [(source, alias.name) for alias in node.names]
            else:
                continue
            for module, name in imported:
                if module != PACKAGE and not module.startswith(PACKAGE + "."):
                    continue
                target = module
                if module == PACKAGE and name is not None:
                    target = f"{PACKAGE}.{name}"
                if layer(target) > layer(importer):
                    found.append(
                        f"{where}:{node.lineno}: {importer} (layer "
                        f"{layer(importer)}) imports {target} (layer "
                        f"{layer(target)}), against models <- systems <- "
                        "diagrams <- analysis <- cli"
                    )
                if name is not None and _is_private(name) and module != importer:
                    found.append(
                        f"{where}:{node.lineno}: {importer} imports the "
                        f"underscore name {name} of {module}"
                    )
    # One line per offence: ``from x import a, b`` against the layers is one.
    return sorted(set(found), key=_file_and_line)


def _file_and_line(offence: str):
    where, line = offence.split(": ", 1)[0].rsplit(":", 1)
    return where, int(line)


def test_the_package_keeps_its_layers():
    offences = offending_imports(ROOT)
    assert not offences, "\n".join(offences)


def _write(root: Path, relative: str, text: str) -> None:
    path = root / relative
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_every_kind_of_offence_is_reported_by_line(tmp_path):
    """A synthetic package with one bad import of each kind, each found at its
    line, and the good imports beside them not reported."""
    _write(tmp_path, "__init__.py", "")
    _write(tmp_path, "cli.py", "from kinrefine.analysis.report import table\n")
    _write(tmp_path, "models/__init__.py", "")
    _write(
        tmp_path,
        "models/arm.py",
        "import numpy\n"
        "from kinrefine.systems.law import law\n"  # 2: models imports systems
        "\n"
        "def make():\n"
        "    from kinrefine.diagrams import scene\n"  # 5: function-local
        "    return scene\n",
    )
    _write(tmp_path, "systems/__init__.py", "from .law import law\n")
    _write(
        tmp_path,
        "systems/law.py",
        "from kinrefine.models.arm import make\n"
        "from kinrefine.models.arm import _helper\n"  # 2: underscore name
        "from . import _gains\n"  # 3: relative underscore name
        "from ..models.arm import _inner\n"  # 4: relative, underscore name
        "from ..diagrams.scene import Scene\n"  # 5: relative, against
        "import kinrefine.analysis.report\n"  # 6: plain import, against
        "\n"
        "def law():\n"
        "    return make\n",
    )
    _write(tmp_path, "systems/_gains.py", "")
    _write(tmp_path, "diagrams/__init__.py", "")
    _write(
        tmp_path,
        "diagrams/scene.py",
        "from kinrefine import cli\n"  # 1: the package root, against
        "from kinrefine.systems.law import law\n"
        "from kinrefine.diagrams.scene import _own\n",  # its own name: fine
    )
    _write(tmp_path, "analysis/__init__.py", "")
    _write(tmp_path, "analysis/report.py", "from kinrefine.diagrams import scene\n")
    _write(tmp_path, "tests/test_x.py", "from kinrefine.models.arm import _helper\n")

    offences = offending_imports(tmp_path)
    where = [line.split(": ", 1)[0] for line in offences]
    assert where == [
        "diagrams/scene.py:1",
        "models/arm.py:2",
        "models/arm.py:5",
        "systems/law.py:2",
        "systems/law.py:3",
        "systems/law.py:4",
        "systems/law.py:5",
        "systems/law.py:6",
    ], "\n".join(offences)
    text = "\n".join(offences)
    assert "underscore name _helper of kinrefine.models.arm" in text
    assert "underscore name _gains of kinrefine.systems" in text
    assert "underscore name _inner of kinrefine.models.arm" in text
    assert "imports kinrefine.diagrams.scene (layer 2)" in text
    assert "imports kinrefine.analysis.report (layer 3)" in text
    assert "imports kinrefine.cli (layer 4)" in text

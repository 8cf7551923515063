"""Every command shown in the documentation runs.

The ```sh and ```python blocks of README.md and docs/*.md are run as a
reader would run them, in order, one fresh folder per page (so a later
block may use the files an earlier one wrote), with the installed
``kinrefine`` and ``python`` first on the PATH.  A block fails the test if
it exits non-zero.  The pages keep their examples short (``--quick``,
``--passes 1``) so that all of them run in about two minutes.

Exceptions, each marked ``<!-- docs-test: skip (reason) -->`` on the line
before its block: only the README's two set-up commands.  The first
creates the virtual environment and installs the package into it
(``.ci/setup``), which is what these tests already run in (a second install
of Drake would take minutes and the network); the second is the whole test
suite, this test included, as CI runs it (``.ci/run``).  The last test holds the
exceptions to exactly those two.

The port tables of docs/ports.md are generated from the built systems
(docs/generate_architecture.py); a test regenerates them and compares.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP_MARKER = re.compile(r"<!--\s*docs-test:\s*skip\s*\((?P<reason>[^)]+)\)\s*-->")
FENCE = re.compile(r"^```(?P<info>[\w-]*)\s*$")
RUN_LANGUAGES = ("sh", "python")
BLOCK_TIMEOUT_S = 300


def code_blocks(path: Path):
    """(language, text, first line number, skip reason or None) per block."""
    lines = path.read_text().splitlines()
    blocks, index = [], 0
    while index < len(lines):
        match = FENCE.match(lines[index])
        if not match:
            index += 1
            continue
        start = index
        end = start + 1
        while end < len(lines) and not lines[end].startswith("```"):
            end += 1
        previous = lines[start - 1] if start > 0 else ""
        skip = SKIP_MARKER.search(previous)
        blocks.append(
            (
                match["info"],
                "\n".join(lines[start + 1 : end]) + "\n",
                start + 1,
                skip["reason"] if skip else None,
            )
        )
        index = end + 1
    return blocks


def _environment():
    env = dict(os.environ)
    # The installed console scripts and this interpreter as `python`.
    env["PATH"] = os.pathsep.join(
        [str(Path(sys.executable).parent), env.get("PATH", "")]
    )
    env["MPLBACKEND"] = "Agg"
    # Progress lines are for terminals; the logs of a test keep results.
    env["CI"] = "true"
    return env


def _run(language: str, text: str, cwd: Path):
    if language == "sh":
        command = ["bash", "-euo", "pipefail", "-c", text]
    else:
        script = cwd / "_docs_block.py"
        script.write_text(text)
        command = [sys.executable, str(script)]
    return subprocess.run(
        command,
        cwd=cwd,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT_S,
    )


def _pages_with_commands():
    return [
        page
        for page in PAGES
        if any(
            language in RUN_LANGUAGES and skip is None
            for language, _, _, skip in code_blocks(page)
        )
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    "page", _pages_with_commands(), ids=lambda page: page.relative_to(ROOT).as_posix()
)
def test_every_command_on_the_page_runs(page, tmp_path):
    for language, text, line, skip in code_blocks(page):
        if language not in RUN_LANGUAGES or skip is not None:
            continue
        result = _run(language, text, tmp_path)
        where = f"{page.relative_to(ROOT)}:{line}"
        assert result.returncode == 0, (
            f"{where} ({language}) exited {result.returncode}\n{text}\n"
            f"stdout:\n{result.stdout[-3000:]}\nstderr:\n{result.stderr[-3000:]}"
        )


def test_pages_show_only_commands_that_run_or_plain_text():
    # A block in another language would be neither run nor clearly text.
    for page in PAGES:
        for language, _, line, _ in code_blocks(page):
            assert language in (*RUN_LANGUAGES, "text"), (
                f"{page.relative_to(ROOT)}:{line}: code block ```{language}; "
                "use sh or python (run by this test) or text (not a command)"
            )


def test_only_the_readme_set_up_commands_are_skipped():
    skipped = [
        (page.name, text)
        for page in PAGES
        for _, text, _, skip in code_blocks(page)
        if skip is not None
    ]
    # The main job on built-in defaults, then the test command that CI runs.
    assert skipped == [
        (
            "README.md",
            "bash .ci/setup && .venv/bin/kinrefine simulate panda-pih "
            "--out out/panda-pih\n",
        ),
        ("README.md", "bash .ci/run\n"),
    ]


def test_every_page_is_linked_from_the_readme_and_links_resolve():
    readme = (ROOT / "README.md").read_text()
    for page in PAGES[1:]:
        assert f"(docs/{page.name})" in readme, f"README does not link {page.name}"
    link = re.compile(r"\]\((?!https?:|#)(?P<target>[^)#]+)(#[^)]*)?\)")
    for page in PAGES:
        for match in link.finditer(page.read_text()):
            target = (page.parent / match["target"]).resolve()
            assert target.exists(), f"{page.relative_to(ROOT)}: {match['target']}"


# Slow: it builds every scenario's diagram (plants, fitted policies).
@pytest.mark.slow
def test_the_port_tables_are_generated_from_the_current_systems():
    spec = importlib.util.spec_from_file_location(
        "generate_architecture", ROOT / "docs" / "generate_architecture.py"
    )
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    systems, dots, wiring = generator.collect()
    assert (ROOT / "docs" / "ports.md").read_text() == generator.ports_markdown(
        systems, wiring
    ), "docs/ports.md is out of date: run python docs/generate_architecture.py"
    for name in dots:
        assert (ROOT / "docs" / "diagrams" / f"{name}.dot").is_file(), name

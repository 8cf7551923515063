"""The Meshcat replay renders in headless Chromium, without console errors.

Chromium is Debian's ``chromium`` package, which ``.ci/run`` installs; the
test fails (it does not skip) without it, so that CI cannot pass untested.
"""

import contextlib
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from kinrefine.cli import main

MARKER = "KINREFINE-CONSOLE-ERROR"

# Chromium's stderr log shows every console message at INFO, whatever its
# level: this hook, run before the page's own scripts, marks the errors
# (console.error, uncaught exceptions, rejected promises).
HOOK = f"""<script>
(function () {{
  const error = console.error.bind(console);
  console.error = function (...args) {{
    console.log("{MARKER} " + args.join(" "));
    error(...args);
  }};
  window.addEventListener("error", (e) => console.log("{MARKER} " + e.message));
  window.addEventListener(
    "unhandledrejection", (e) => console.log("{MARKER} " + e.reason));
}})();
</script>"""


def _chromium() -> str:
    found = shutil.which("chromium") or (
        "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None
    )
    if found is None:
        pytest.fail(
            "chromium is needed to check the replay renders: "
            "apt-get install -y chromium (.ci/run does)"
        )
    return found


def render(html: Path, screenshot: Path) -> tuple[np.ndarray, list[str]]:
    """Open ``html`` in headless Chromium: the screenshot and console errors."""
    hooked = screenshot.with_suffix(".html")
    text = html.read_text()
    head = text.index("<head>") + len("<head>")
    hooked.write_text(text[:head] + HOOK + text[head:])
    result = subprocess.run(
        [
            _chromium(),
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            # WebGL on the CPU (SwiftShader) without the deprecation warning.
            "--enable-unsafe-swiftshader",
            "--window-size=800,600",
            "--virtual-time-budget=3000",
            "--enable-logging=stderr",
            "--v=0",
            f"--screenshot={screenshot}",
            hooked.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert screenshot.exists(), result.stderr[-2000:]
    errors = [line for line in result.stderr.splitlines() if MARKER in line]
    return np.asarray(Image.open(screenshot).convert("RGB"), dtype=float), errors


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """One pass (three legs, two turns) of variant a, replayed at 10 fps."""
    out = tmp_path_factory.mktemp("replay")
    argv = ["simulate", "point", "--out", str(out), "--passes", "1"]
    argv += ["--no-velocity-pass", "--no-batch", "--quiet"]
    assert main([*argv, "--replay", "--replay-fps", "10"]) == 0
    return out / "replay.html"


@pytest.mark.slow
def test_replay_is_self_contained(replay):
    text = replay.read_text()
    # Meshcat's viewer is inlined, nothing is fetched: the page opens offline.
    assert "<script src=" not in text.replace(" ", "")
    assert "http://" not in text.split("<body", 1)[1][:2000]
    # The viewer (~2.3 MB) dominates; the animation adds little.
    assert replay.stat().st_size < 4e6


@pytest.mark.slow
def test_replay_renders_the_scene_without_console_errors(replay, tmp_path):
    pixels, errors = render(replay, tmp_path / "replay.png")
    assert errors == []
    assert pixels.shape == (600, 800, 3)
    # Not blank: Meshcat's grey background gradient alone has a standard
    # deviation of about 20 levels; the check wants the scene's own colours.
    assert pixels.std() > 5.0
    red, green, blue = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    # The refined path (orange) and the target path (green) are drawn; the
    # world axes, the only other strong colours, are hidden in the replay.
    orange = (red > 150) & (green > 40) & (green < 140) & (blue < 60)
    greenish = (green > 100) & (green > red + 40) & (green > blue + 40)
    assert np.count_nonzero(orange) > 20
    assert np.count_nonzero(greenish) > 20


# ------------------------------------------------------------- robot replays
def _quick_scenario_file(kind, folder):
    """The scenario shortened as ``kinrefine figures --quick`` shortens it
    (analysis/figures.py: one pass at twice the pace, no velocity pass, a
    30 s session), written as a scenario file."""
    from kinrefine.analysis.figures import _changed, _faster, _quick_changes
    from kinrefine.diagrams.scenario_files import dump_scenario, scenario_schema

    scenario = scenario_schema(kind)()
    if kind == "panda-pih":
        changes = _quick_changes(scenario, [_faster(scenario.passes[0])], False)
        changes["guide_speed_profile"] = _faster(scenario.guide_speed_profile)
    else:
        changes = _quick_changes(scenario, [_faster(scenario.passes[0][:1])], False)
    return dump_scenario(_changed(scenario, changes), folder / "quick.yaml")


def _replay_of_file(path, folder):
    """(replay.html, frames, metrics) of ``kinrefine simulate --scenario
    path --replay`` at 10 fps, written to ``folder``."""
    argv = ["simulate", "--scenario", str(path), "--out", str(folder), "--quiet"]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main([*argv, "--replay", "--replay-fps", "10"]) == 0
    out = stdout.getvalue()
    frames = int(out.split("replay at 10 fps: ")[1].split(" frames")[0])
    metrics = json.loads((folder / "metrics.json").read_text())
    return folder / "replay.html", frames, metrics


def _replay_of_text(tmp_path_factory, name, text):
    """:func:`_replay_of_file` of a scenario file holding ``text``."""
    folder = tmp_path_factory.mktemp(name)
    path = folder / "quick.yaml"
    path.write_text(text)
    return _replay_of_file(path, folder)


@pytest.fixture
def pih_replay(tmp_path):
    return _replay_of_file(_quick_scenario_file("panda-pih", tmp_path), tmp_path)


@pytest.fixture
def grinding_replay(tmp_path):
    return _replay_of_file(_quick_scenario_file("panda-grinding", tmp_path), tmp_path)


def _path_pixels(pixels):
    """Pixels of the refined (orange) and target (green) paths.  Lines are
    drawn unlit, in their exact colours (PATH_COLOURS: (217, 89, 13) and
    (26, 153, 51)); the bounds exclude the lit geometry near them: the
    shoe's brown (red below 170), the triad's lit red (green below 60) and
    green (blue equal to red)."""
    red, green, blue = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    orange = (red > 190) & (green > 60) & (green < 120) & (blue < 40)
    target = (green > 128) & (green < 178) & (blue - red > 12) & (blue - red < 40)
    return np.count_nonzero(orange), np.count_nonzero(target & (red < 60))


def _check_robot_replay(html, frames, metrics, parts, tmp_path, min_path_pixels=20):
    text = html.read_text()
    assert "<script src=" not in text.replace(" ", "")
    # The viewer (~2.3 MB), the arm's collision meshes as OBJ and the scene
    # (~0.3 MB), the animation (~2 kB a frame at ~12 moving frames): 3.0 MB
    # measured at 10 fps; 4 MB leaves room for other shoes and holes.
    assert html.stat().st_size < 4e6
    # One frame per 0.1 s of every part (the session and the replays it
    # ran), plus the 1 s holds between parts; the parts' logs each start and
    # end on a tick, so each adds at most one frame more.
    simulated = metrics["simulation"]["simulated_time_s"]
    expected = 10.0 * (simulated + (parts - 1) * 1.0)
    assert abs(frames - expected) <= parts + 1, (frames, expected)
    pixels, errors = render(html, tmp_path / "replay.png")
    assert errors == []
    assert pixels.shape == (600, 800, 3)
    assert pixels.std() > 5.0
    # The paths are a few hundred pixels long, partly behind the tool:
    # measured 51 orange and 41 green pixels (peg-in-hole), 103 and 36
    # (grinding) at 15 fps, the camera and the last frame alike at 10.
    orange, green = _path_pixels(pixels)
    assert orange > min_path_pixels and green > min_path_pixels, (orange, green)


@pytest.mark.slow
def test_panda_pih_replay_renders_robot_hole_and_paths(pih_replay, tmp_path):
    html, frames, metrics = pih_replay
    # The session (attempt and the pass) and the final replay.
    _check_robot_replay(html, frames, metrics, 2, tmp_path)


@pytest.mark.slow
def test_panda_grinding_replay_renders_robot_shoe_and_paths(grinding_replay, tmp_path):
    html, frames, metrics = grinding_replay
    # The first shoe's replay is not drawn (another shoe); the simulated
    # time counts it, so it is taken off.
    first = metrics["first_shoe_replay"]["duration_s"]
    metrics["simulation"]["simulated_time_s"] -= first
    # The original policy's replay, the session and the final replay.
    _check_robot_replay(html, frames, metrics, 3, tmp_path)


# Shortened for the test: one leg over the obstacle's near half at 1.5
# times the pace, an operator who waits 0.5 s, the insertion in 1 s: 4 s of
# session and 1.2 s of insertion, about 20 s of wall time.
DUAL_LWR_POLES_QUICK = """dual-lwr-poles:
  passes: [[[0.6, 0.3]]]
  operator: {patience: 0.5}
  insertion_duration_s: 1.0
  insertion_settle_s: 0.2
"""


@pytest.fixture(scope="module")
def dual_lwr_poles_replay(tmp_path_factory):
    return _replay_of_text(tmp_path_factory, "dual_lwr_poles", DUAL_LWR_POLES_QUICK)


@pytest.mark.slow
def test_dual_lwr_poles_replay_renders_both_arms_socket_and_paths(
    dual_lwr_poles_replay, tmp_path
):
    html, frames, metrics = dual_lwr_poles_replay
    assert "insertion" in metrics
    # The session and the insertion.  Both arms are drawn from the LWR 4's
    # primitives (light grey, not their KUKA orange: that is the refined
    # path's colour); the paths of the absolute frame are 15 cm across
    # beside the arms' 1.2 m, so fewer of their pixels show: measured 16
    # orange and 58 green.
    _check_robot_replay(html, frames, metrics, 2, tmp_path, min_path_pixels=8)


# Shortened for the test: after the failing attempt, one leg back up to
# progress 0.8, then the final replay: about 12 s simulated, 20 s of wall
# time.  (Independent of the scenario's own pass plan, which is being tuned.)
# The operator who knows the path: with the perceived one (2 mm bias) the
# refined path's pixels in view at the bore's entry, where the camera looks,
# were 8 in one run and 16 in another, too near the check's bound.
UR10_ASSEMBLY_QUICK = """ur10-assembly:
  passes: [[[0.8, 0.2]]]
  max_session_time: 10.0
  operator:
    perception: {bias_mm: 0.0, noise_mm: 0.0}
"""


@pytest.fixture(scope="module")
def ur10_assembly_replay(tmp_path_factory):
    return _replay_of_text(tmp_path_factory, "ur10_assembly", UR10_ASSEMBLY_QUICK)


@pytest.mark.slow
def test_ur10_assembly_replay_renders_robot_housing_and_paths(
    ur10_assembly_replay, tmp_path
):
    html, frames, metrics = ur10_assembly_replay
    # The session (the attempt and the leg) and the final replay.  The
    # camera looks at the bore's entry, where the paths part by millimetres
    # (before it the refined path lies under the intended one): measured 11
    # orange and 49-55 green pixels over four renders of one replay.
    _check_robot_replay(html, frames, metrics, 2, tmp_path, min_path_pixels=8)

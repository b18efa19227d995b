"""The viewer in a real browser: headless Chromium with software WebGL, driven over DevTools.

Locally these tests skip when no Chromium is installed; under CI (``CI`` set) a missing
Chromium is a failure. Install it with ``apt-get install chromium`` (Debian) or point
``TSMC_PIN_CHROMIUM`` at a Chromium or Chrome executable.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from _chromium import Chromium, Page, find_chromium

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.viz.page import SceneRecorder, scene_html
from tsmc_pin.viz.server import import_meshcat

meshcat = import_meshcat()

pytestmark = pytest.mark.browser

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / "demo_arm_description" / "urdf"
WIDTH, HEIGHT = 960, 600

#: (id, URDF, locked joints): the paper arm's primitives, meshes with continuous joints, and
#: meshes with a locked gripper.
ARMS = [
    ("paper", tp.PAPER_URDF, None),
    ("ur_like", PACKAGE / "ur_like.urdf", None),
    ("panda_hand", PACKAGE / "panda_like_hand.urdf", {"panda_finger_joint1": 0.02}),
]


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    executable = find_chromium()
    if executable is None:
        message = (
            "no Chromium found (install Debian's 'chromium' or set TSMC_PIN_CHROMIUM): "
            "the browser tests cannot run"
        )
        if os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no"):
            pytest.fail(f"{message}, and under CI they must", pytrace=False)
        pytest.skip(message)
    with Chromium(executable) as chromium:
        yield chromium
    if Path("/proc").is_dir():
        assert chromium.leftovers() == [], "Chromium left processes behind"


def motion(model: tp.PinocchioModel, duration: float, offset: float) -> tuple:
    t = np.arange(0.0, duration + 5e-4, 1e-3)
    lower, upper = model.position_limits
    bounded = np.isfinite(lower) & np.isfinite(upper)
    middle = np.where(bounded, (np.where(bounded, lower, 0) + np.where(bounded, upper, 0)) / 2, 0)
    amplitude = np.where(bounded, np.where(bounded, upper - lower, 0) / 4, 2.0)
    x = middle + amplitude * np.sin(np.outer(t, 1.0 + 0.3 * np.arange(model.nv)) + offset)
    return t, np.array([model.configuration(row) for row in x])


def open_page(browser: Chromium, path: Path) -> Page:
    page = browser.new_page(WIDTH, HEIGHT)
    page.goto(path.resolve().as_uri())
    page.wait_for("window.tsmcPinScene !== undefined")
    page.next_frames(3)
    return page


def show_at(page: Page, time_s: float, *, paths: bool = True) -> np.ndarray:
    """Screenshot (H, W, 3) of the page paused at display time ``time_s``."""
    page.evaluate(
        "viewer.animator.pause();"
        f"viewer.animator.seek({time_s});"
        'viewer.scene_tree.find(["meshcat", "tsmc_pin", "paths"]).object.visible = '
        f"{'true' if paths else 'false'};"
        'viewer.gui.domElement.style.display = "none";'  # the control panel differs
        "viewer.set_dirty(); true"
    )
    page.next_frames(3)
    return np.asarray(page.screenshot(), dtype=np.int16)


def empty_scene(path: Path, export: viz.HtmlExport, caption_source: str) -> Path:
    """The same page (camera, background, caption) with nothing drawn."""
    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    top, bottom = viz.ViewerStyle().background
    vis["/Background"].set_property("top_color", list(top))
    vis["/Background"].set_property("bottom_color", list(bottom))
    viz.set_camera(vis, export.camera_target, export.camera_position)
    caption = caption_source.split('<div id="tsmc-pin-caption">', 1)[1].split("</div>", 1)[0]
    import html

    path.write_text(scene_html(recorder.commands, caption=html.unescape(caption)))
    return path


def changed(image: np.ndarray, baseline: np.ndarray) -> np.ndarray:
    """Mask of the pixels that differ clearly between two screenshots."""
    return np.abs(image - baseline).max(axis=2) > 40


@pytest.mark.parametrize(("name", "urdf", "locked"), ARMS, ids=[a[0] for a in ARMS])
def test_exported_html_plays_the_arm_in_chromium(
    browser: Chromium, tmp_path: Path, name: str, urdf: Path, locked: dict | None
) -> None:
    model = tp.PinocchioModel.from_urdf(urdf, locked_joints=locked)
    t, q = motion(model, 4.0, 0.0)
    _, q_ref = motion(model, 4.0, 0.15)
    export = viz.export_html(model, t, q, tmp_path / f"{name}.html", q_ref=q_ref)
    _, geometry = viz.visual_model(model)
    moving = sum(g.parentJoint != 0 for g in geometry.geometryObjects)

    page = open_page(browser, export.path)
    # Playing from the start, with nobody touching it.
    state = page.evaluate(
        "({actions: viewer.animator.actions.length, duration: viewer.animator.duration,"
        " playing: viewer.animator.playing, time: viewer.animator.time,"
        " webgl: !!viewer.renderer.getContext(), panel: !viewer.gui.closed,"
        " slider: viewer.animator.time_scrubber !== null})"
    )
    assert state["panel"] is True and state["slider"] is True  # play, pause, time slider
    assert state["actions"] == 2 * moving  # the arm and its ghost
    assert state["duration"] == pytest.approx(export.duration, abs=1e-3)
    assert state["playing"] is True and state["webgl"] is True
    time.sleep(0.5)
    page.next_frames(2)
    assert page.evaluate("viewer.animator.time") > state["time"]

    # The pose follows the recording: the arm is drawn, and it moves.
    early = show_at(page, 0.5, paths=False)
    late = show_at(page, 2.5, paths=False)
    with_paths = show_at(page, 2.5, paths=True)
    assert page.errors() == []
    outside = [u for u in page.requests() if not u.startswith(("file:", "data:", "blob:"))]
    assert outside == []

    baseline_page = open_page(
        browser, empty_scene(tmp_path / "empty.html", export, export.path.read_text())
    )
    baseline_page.evaluate('viewer.gui.domElement.style.display = "none"')
    baseline_page.next_frames(2)
    baseline = np.asarray(baseline_page.screenshot(), dtype=np.int16)
    assert baseline_page.errors() == []

    arm = changed(late, baseline)
    rows, cols = np.nonzero(arm)
    assert rows.size > 0.002 * arm.size, f"the arm covers only {rows.size} pixels"
    extent = max(rows.max() - rows.min(), cols.max() - cols.min())
    assert extent > 0.25 * min(WIDTH, HEIGHT), f"the arm spans only {extent} px: a speck"
    centre = np.array([rows.mean() / HEIGHT, cols.mean() / WIDTH])
    assert np.all((centre > 0.15) & (centre < 0.85)), f"the arm is off-centre: {centre}"
    assert changed(early, late).sum() > 0.001 * arm.size, "the arm did not move"
    assert changed(with_paths, late).sum() > 100, "no end-effector path drawn"

    Path(os.environ.get("TSMC_PIN_SCREENSHOTS", tmp_path)).mkdir(parents=True, exist_ok=True)
    from PIL import Image

    shots = Path(os.environ.get("TSMC_PIN_SCREENSHOTS", tmp_path))
    Image.fromarray(with_paths.astype(np.uint8)).save(shots / f"{name}.png")
    Image.fromarray(baseline.astype(np.uint8)).save(shots / f"{name}_empty.png")


def test_live_viewer_serves_the_scene_to_chromium(
    browser: Chromium, paper_pinocchio: tp.PinocchioModel
) -> None:
    t, q = motion(paper_pinocchio, 2.0, 0.0)
    with viz.LiveViewer(paper_pinocchio) as live:
        live.show(viz.Trajectory(t, q, q))
        page = browser.new_page(WIDTH, HEIGHT)
        page.goto(live.url)
        page.wait_for("viewer.animator.actions.length > 0")
        children = page.evaluate(
            'Object.keys(viewer.scene_tree.find(["meshcat", "tsmc_pin"]).children).sort()'
        )
        assert children == ["arm", "paths", "reference"]
        assert page.evaluate("viewer.animator.playing") is True
        errors = [e for e in page.errors() if "favicon.ico" not in e]
        assert errors == []
        hosts = {u.split("/")[2] for u in page.requests() if u.startswith(("http:", "ws:"))}
        assert hosts == {live.url.split("/")[2]}


@pytest.mark.parametrize("urdf", [None, PACKAGE / "ur_like.urdf"], ids=["paper", "ur_like"])
def test_view_html_from_the_command_line_plays_in_chromium(
    browser: Chromium, tmp_path: Path, urdf: Path | None
) -> None:
    from tsmc_pin.cli import main

    out = tmp_path / "arm.html"
    argv = ["view", "--html", str(out)] + ([] if urdf is None else ["--urdf", str(urdf)])
    assert main(argv) == 0  # simulates the default run first
    page = open_page(browser, out)
    assert page.evaluate("viewer.animator.playing") is True
    assert page.evaluate("viewer.animator.actions.length") > 0
    early = show_at(page, 0.2)
    late = show_at(page, 1.7)
    assert changed(early, late).sum() > 0.001 * early[..., 0].size, "the arm did not move"
    assert page.errors() == []

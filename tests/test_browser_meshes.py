"""The viewer in Chromium on every mesh format real descriptions use (issue 11, item 1).

Pages of arms made of generated files of each family (:mod:`_mesh_fixtures`: Collada with
several materials per file, PNG and JPEG textures and units; OBJ with a material library and
mixed texture coordinates, without one, with a missing one, with vertex colours; binary, ASCII
and millimetre STL; glTF with an external buffer and a texture, GLB with two materials) and of
the manufacturers' files of example-robot-data (the UR5's and the Panda's Collada), and the
live viewer on a Collada arm. Each: no JavaScript error and no failed command, the animation
playing, the camera framing the arm, the ghost and the tip paths drawn, the files' own colours
and textures on screen. And a page with one command that throws still plays, listing it.

Screenshots compare the page with parts of the scene hidden (the whole scene, the ghost, the
paths), so each part is measured by the pixels it changes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
import test_browser
from _chromium import Chromium, Page
from _mesh_fixtures import KINDS, format_arm, obj_mixed
from test_browser import HEIGHT, WIDTH, changed, motion, open_page

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.viz.page import scene_html
from tsmc_pin.viz.visuals import load_visuals

pytestmark = pytest.mark.browser

browser = test_browser.browser  # the same fixture: one Chromium for the module

FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
GHOST_OPACITY = viz.ViewerStyle().ghost_rgba[3]

#: JavaScript: what is drawn under a node of the scene tree (meshes, textures, materials).
STATS = """(function (names) {
  var node = viewer.scene_tree.find(names);
  var out = {meshes: 0, textured: 0, loaded: 0, vertexColours: 0, colours: [], opacities: []};
  if (!node) { return out; }
  node.object.traverse(function (o) {
    if (!o.isMesh) { return; }
    out.meshes += 1;
    var m = o.material;
    if (m.map) { out.textured += 1; if (m.map.image && m.map.image.width > 0) out.loaded += 1; }
    if (m.vertexColors) { out.vertexColours += 1; }
    out.colours.push(m.color.getHex());
    out.opacities.push(m.transparent ? m.opacity : 1);
  });
  return out;
})"""


def stats(page: Page, *names: str) -> dict:
    return page.evaluate(f"{STATS}({list(('meshcat', 'tsmc_pin', *names))!r})")


def shot(page: Page, time_s: float, hide: tuple[str, ...] = ()) -> np.ndarray:
    """Screenshot (H, W, 3) paused at ``time_s`` with the named parts of ``/meshcat/tsmc_pin``
    hidden ("" hides all of it)."""
    page.evaluate(
        f"(function () {{ viewer.animator.pause(); viewer.animator.seek({time_s});"
        "var root = viewer.scene_tree.find(['meshcat', 'tsmc_pin']);"
        f"var hide = {list(hide)!r};"
        "root.object.visible = hide.indexOf('') < 0;"
        "['arm', 'reference', 'paths'].forEach(function (k) {"
        "  if (root.children[k]) root.children[k].object.visible = hide.indexOf(k) < 0; });"
        "viewer.gui.domElement.style.display = 'none';"
        "var note = document.getElementById('tsmc-pin-failed'); if (note) note.remove();"
        "viewer.set_dirty(); return true; })()"
    )
    page.next_frames(3)
    return np.asarray(page.screenshot(), dtype=np.int16)


def hue(image: np.ndarray, name: str, mask: np.ndarray) -> int:
    """Pixels of ``mask`` clearly of one hue: "red", "green", "blue" or "yellow"."""
    r, g, b = (image[..., k].astype(float) for k in range(3))
    if name == "red":
        found = (r > 90) & (g < 0.45 * r) & (b < 0.45 * r)
    elif name == "green":
        found = (g > 90) & (r < 0.45 * g) & (b < 0.45 * g)
    elif name == "blue":
        found = (b > 90) & (r < 0.45 * b) & (g < 0.6 * b)
    elif name == "yellow":
        found = (r > 90) & (g > 0.6 * r) & (b < 0.4 * np.minimum(r, g))
    else:
        raise AssertionError(name)
    return int((found & mask).sum())


def check_scene(page: Page, *, colours: tuple[str, ...] = ()) -> dict:
    """The checks every page passes (the animation paused at chosen times); returns what was
    measured."""
    late = shot(page, 1.5, ("reference", "paths"))
    baseline = shot(page, 1.5, ("",))
    with_ghost = shot(page, 1.5, ("paths",))
    full = shot(page, 1.5)
    early = shot(page, 0.4, ("reference", "paths"))
    arm = changed(late, baseline)
    rows, cols = np.nonzero(arm)
    shots = os.environ.get("TSMC_PIN_SCREENSHOTS")
    if shots:
        from PIL import Image

        Path(shots).mkdir(parents=True, exist_ok=True)
        title = page.evaluate("document.title").replace("tsmc_pin: ", "").replace("/", "_")
        Image.fromarray(full.astype(np.uint8)).save(Path(shots) / f"meshes_{title}.png")
    assert rows.size > 0.002 * arm.size, f"the arm covers only {rows.size} pixels"
    extent = max(rows.max() - rows.min(), cols.max() - cols.min())
    assert extent > 0.25 * min(WIDTH, HEIGHT), f"the arm spans only {extent} px: not framed"
    centre = np.array([rows.mean() / HEIGHT, cols.mean() / WIDTH])
    assert np.all((centre > 0.15) & (centre < 0.85)), f"the arm is off-centre: {centre}"
    ghost = int(changed(with_ghost, late).sum())
    paths = int(changed(full, with_ghost).sum())
    assert ghost > 100, f"no ghost drawn ({ghost} pixels)"
    assert paths > 100, f"no tip path drawn ({paths} pixels)"
    assert changed(early, late).sum() > 0.001 * arm.size, "the arm did not move"
    for name in colours:
        assert hue(late, name, arm) > 30, f"no {name} on the arm"
    return {"arm": int(rows.size), "ghost": ghost, "paths": paths}


def export(model: tp.PinocchioModel, path: Path) -> viz.HtmlExport:
    t, q = motion(model, 2.0, 0.0)
    _, q_ref = motion(model, 2.0, 0.4)
    return viz.export_html(model, t, q, path, q_ref=q_ref)


def open_scene(browser: Chromium, path: Path, meshes: int) -> Page:
    """The page, once its ``meshes`` arm meshes are drawn and their textures loaded (three.js
    adds an object only once its images are decoded)."""
    page = open_page(browser, path)
    page.wait_for(
        f"(function () {{ var s = {STATS}(['meshcat', 'tsmc_pin', 'arm']);"
        f" return s.meshes >= {meshes} && s.loaded === s.textured; }})()"
    )
    page.next_frames(2)
    return page


def assert_plays(page: Page, moving: int) -> None:
    state = page.evaluate(
        "({actions: viewer.animator.actions.length, playing: viewer.animator.playing,"
        " time: viewer.animator.time, scene: window.tsmcPinScene})"
    )
    assert state["scene"]["failed"] == []
    assert state["actions"] == 2 * moving  # the arm and its ghost
    assert state["playing"] is True
    time.sleep(0.3)
    page.next_frames(2)
    assert page.evaluate("viewer.animator.time") != state["time"], "the animation does not play"


#: For each family: meshes of the arm (one per material), textured ones, vertex-coloured
#: ones, and the hues the screen must show.
EXPECTED = {
    "collada": (7, 2, 0, ("red", "blue", "green", "yellow")),
    "obj": (6, 1, 1, ("green", "blue", "red", "yellow")),
    "stl": (3, 0, 0, ("red", "blue", "yellow")),
    "gltf": (3, 1, 0, ("green", "red", "blue")),
}


@pytest.mark.parametrize("kind", KINDS)
def test_every_mesh_format_plays_framed_with_its_ghost_paths_and_colours(
    browser: Chromium, tmp_path: Path, kind: str
) -> None:
    model = tp.PinocchioModel.from_urdf(format_arm(tmp_path / kind, kind))
    page_file = export(model, tmp_path / f"{kind}.html").path
    meshes, textured, coloured, colours = EXPECTED[kind]
    page = open_scene(browser, page_file, meshes)
    assert_plays(page, model.nv)
    arm = stats(page, "arm")
    assert (arm["meshes"], arm["textured"], arm["vertexColours"]) == (meshes, textured, coloured)
    ghost = stats(page, "reference")
    assert ghost["meshes"] == model.nv and ghost["textured"] == 0  # one mesh per link
    assert ghost["opacities"] == pytest.approx([GHOST_OPACITY] * ghost["meshes"])
    check_scene(page, colours=colours)
    assert page.errors() == []
    assert [u for u in page.requests() if not u.startswith(("file:", "data:", "blob:"))] == []


def _robot_data() -> Path:
    from test_urdf_arms import _robot_data_share

    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    return share


MANUFACTURERS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", None),
    "panda": ("panda_description/urdf/panda.urdf", FINGERS),
}


@pytest.mark.parametrize("name", sorted(MANUFACTURERS))
def test_manufacturers_collada_arms_play_in_chromium(
    browser: Chromium, tmp_path: Path, name: str
) -> None:
    share = _robot_data()
    relative, locked = MANUFACTURERS[name]
    urdf = share / "example-robot-data" / "robots" / relative
    model = tp.PinocchioModel.from_urdf(urdf, [share], locked)
    visuals = load_visuals(model)
    files = visuals.files
    assert {Path(u).suffix for u in files.meshes} == {".dae"} and not files.placeholders
    geometry = visuals.geometry
    scene_page = export(model, tmp_path / f"{name}.html").path
    page = open_scene(browser, scene_page, geometry.ngeoms)
    moving = sum(g.parentJoint != 0 for g in geometry.geometryObjects)
    state = page.evaluate("viewer.animator.actions.length")
    assert state == 2 * moving
    assert_plays(page, moving)
    arm = stats(page, "arm")
    assert arm["meshes"] > geometry.ngeoms  # several materials per file, each its own mesh
    assert len(set(arm["colours"])) > 1  # the files' own colours
    check_scene(page)
    assert page.errors() == []


def test_live_viewer_draws_a_collada_arm(browser: Chromium) -> None:
    share = _robot_data()
    urdf = share / "example-robot-data" / "robots" / MANUFACTURERS["ur5"][0]
    model = tp.PinocchioModel.from_urdf(urdf, [share])
    t, q = motion(model, 2.0, 0.0)
    _, q_ref = motion(model, 2.0, 0.4)
    with viz.LiveViewer(model) as live:
        live.show(viz.Trajectory(t, q, q_ref))
        _, geometry = viz.visual_model(model)
        page = browser.new_page(WIDTH, HEIGHT)
        page.goto(live.url)
        page.wait_for(  # the server sends its scene tree in its own order
            "(function () { var root = viewer.scene_tree.find(['meshcat', 'tsmc_pin']);"
            " return viewer.animator.actions.length > 0 && root.children.paths !== undefined"
            " && root.children.paths.children.desired !== undefined && "
            f"{STATS}(['meshcat', 'tsmc_pin', 'arm']).meshes > {geometry.ngeoms}; }})()"
        )
        page.next_frames(3)
        assert page.evaluate("viewer.animator.playing") is True
        children = page.evaluate(
            'Object.keys(viewer.scene_tree.find(["meshcat", "tsmc_pin"]).children).sort()'
        )
        assert children == ["arm", "paths", "reference"]
        ghost = stats(page, "reference")
        assert ghost["meshes"] == sum(g.parentJoint != 0 for g in geometry.geometryObjects)
        assert ghost["opacities"] == pytest.approx([GHOST_OPACITY] * ghost["meshes"])
        check_scene(page)
        assert [e for e in page.errors() if "favicon.ico" not in e] == []


def test_a_command_that_throws_is_listed_and_the_rest_plays(
    browser: Chromium, tmp_path: Path
) -> None:
    import umsgpack

    model = tp.PinocchioModel.from_urdf(format_arm(tmp_path / "arm", "stl"))
    t, q = motion(model, 2.0, 0.0)
    _, q_ref = motion(model, 2.0, 0.4)
    recorder, _, _ = viz.record_scene(model, viz.Trajectory(t, q, q_ref))
    commands, labels = recorder.commands, recorder.labels
    target = "set_object /meshcat/tsmc_pin/arm/visuals/l2_0"
    index = labels.index(target)
    # What meshcat's own OBJ loader makes of a file whose objects differ in their attributes:
    # mergeBufferGeometries returns null, and meshcat throws on it.
    commands[index] = umsgpack.packb(
        {
            "type": "set_object",
            "path": "/meshcat/tsmc_pin/arm/visuals/l2_0",
            "object": {
                "metadata": {"version": 4.5, "type": "Object"},
                "geometries": [
                    {"uuid": "g", "type": "_meshfile", "format": "obj", "data": obj_mixed(None)}
                ],
                "materials": [{"uuid": "m", "type": "MeshPhongMaterial"}],
                "object": {"uuid": "o", "type": "Mesh", "geometry": "g", "material": "m"},
            },
        }
    )
    path = tmp_path / "one_bad.html"
    path.write_text(scene_html(commands, labels=labels, title="tsmc_pin: one_bad"))
    page = open_page(browser, path)
    page.next_frames(2)
    failed = page.evaluate("window.tsmcPinScene.failed")
    assert [(f["index"], f["command"]) for f in failed] == [(index, target)]
    assert "uuid" in failed[0]["error"]
    assert page.evaluate("document.getElementById('tsmc-pin-failed').textContent").startswith(
        "1 of "
    )
    errors = page.errors()
    assert any(target in e for e in errors)  # reported on the console, naming the command
    assert page.evaluate("viewer.animator.playing") is True
    assert stats(page, "arm")["meshes"] == 2  # the other links
    check_scene(page)

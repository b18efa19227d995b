"""Pages of the other description formats in Chromium (issue 11, items 4-6): an MJCF arm drawn
from MuJoCo's compiled meshes, and a real xacro arm (rtb-data's Trossen px100) whose mimic
finger follows its master. Each: no JavaScript error and no failed command, the animation
playing, the camera framing the arm, the ghost and the tip paths drawn (the checks of
:mod:`test_browser_meshes`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import test_browser
import test_browser_meshes
from _chromium import Chromium, Page
from _required import missing, require
from test_browser_meshes import STATS, assert_plays, check_scene, export, open_scene

import tsmc_pin as tp
from tsmc_pin import viz

pytestmark = pytest.mark.browser

browser = test_browser.browser  # one Chromium for the module
_ = test_browser_meshes  # the helpers above come from there


def _world_position(page: Page, node: str, time_s: float) -> np.ndarray:
    """Where the arm's node ``node`` is at ``time_s`` of the animation, in the page."""
    position = page.evaluate(
        f"(function () {{ viewer.animator.pause(); viewer.animator.seek({time_s});"
        f" var n = viewer.scene_tree.find(['meshcat', 'tsmc_pin', 'arm', 'visuals', {node!r}]);"
        " n.object.updateWorldMatrix(true, false);"
        " var e = n.object.matrixWorld.elements; return [e[12], e[13], e[14]]; })()"
    )
    return np.asarray(position, dtype=float)


def test_an_mjcf_arm_plays_with_mujocos_meshes(browser: Chromium, tmp_path: Path) -> None:
    require("mujoco")
    from test_mjcf import PACKAGE, PANDA_URDF, urdf_to_mjcf

    arm = tmp_path / "mjcf" / "panda_like.xml"
    arm.parent.mkdir()
    arm.write_text(urdf_to_mjcf(PANDA_URDF, str(PACKAGE / "meshes")))
    model = tp.PinocchioModel.from_file(arm, [PACKAGE.parent], {"panda_joint7": 0.0})
    visuals = viz.load_visuals(model)
    page = open_scene(browser, export(model, tmp_path / "mjcf.html").path, visuals.geometry.ngeoms)
    moving = sum(g.parentJoint != 0 for g in visuals.geometry.geometryObjects)
    assert_plays(page, moving)
    drawn = page.evaluate(f"{STATS}(['meshcat', 'tsmc_pin', 'arm'])")
    assert drawn["meshes"] == visuals.geometry.ngeoms  # every compiled mesh, none left out
    check_scene(page)
    assert page.errors() == []


def test_a_xacro_arm_plays_and_its_mimic_finger_follows(browser: Chromium, tmp_path: Path) -> None:
    require("xacro")
    from test_xacro import _rtb_xacro

    root = _rtb_xacro()
    if root is None:
        missing("rtb-data is not installed")
    assert root is not None
    model = tp.PinocchioModel.from_file(root / "trossen_descriptions/urdf/px100.urdf.xacro", [root])
    assert model.mimic is not None
    visuals = viz.load_visuals(model)
    page = open_scene(browser, export(model, tmp_path / "px100.html").path, 1)
    moving = sum(g.parentJoint != 0 for g in visuals.geometry.geometryObjects)
    assert_plays(page, moving)
    check_scene(page)
    # The finger on the mimic joint moves in the page, as its master does.
    (mimic, (master, _, _)), *_ = model.mimic_joints().items()
    names = {g.name: visuals.model.names[g.parentJoint] for g in visuals.geometry.geometryObjects}
    follower = next(name for name, joint in names.items() if joint == mimic)
    leader = next(name for name, joint in names.items() if joint == master)
    for node in (follower, leader):
        moved = _world_position(page, node, 0.4) - _world_position(page, node, 1.5)
        assert np.linalg.norm(moved) > 1e-3, node
    assert page.errors() == []

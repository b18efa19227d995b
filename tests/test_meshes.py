"""Mesh reports: package:// and relative meshes of the shipped arms, missing and refused ones."""

from __future__ import annotations

from pathlib import Path

import pytest

import tsmc_pin as tp
from tsmc_pin.descriptions import visuals as meshes
from tsmc_pin.testing import arms

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / arms.PACKAGE


@pytest.mark.parametrize(
    ("urdf", "count"),
    [
        (PACKAGE / "urdf" / "panda_like.urdf", 18),  # 9 links, visual + collision
        (PACKAGE / "urdf" / "panda_like_hand.urdf", 22),
        (PACKAGE / "urdf" / "ur_like.urdf", 14),
        (EXAMPLES / "scara_like" / "scara_like.urdf", 10),
    ],
    ids=["panda_like", "panda_like_hand", "ur_like", "scara_like"],
)
def test_shipped_meshes_all_resolve(urdf: Path, count: int) -> None:
    found = meshes.mesh_references(urdf)
    assert len(found) == count
    assert all(ref.ok for ref in found), [ref for ref in found if not ref.ok]
    assert {ref.element for ref in found} == {"visual", "collision"}
    for ref in found:
        assert ref.path is not None and ref.path.is_file()
        assert ref.path.suffix == ".stl" and ref.path.stat().st_size < 6000
    assert meshes.missing_meshes(urdf) == []


def test_shipped_meshes_are_closed_binary_stl() -> None:
    trimesh = pytest.importorskip("trimesh")
    files = sorted(EXAMPLES.rglob("*.stl"))
    assert len(files) == 22
    for path in files:
        mesh = trimesh.load(path)
        assert mesh.is_watertight, path.name
        assert mesh.volume > 0, path.name


def test_package_uri_resolves_in_the_ros_layout() -> None:
    ref = meshes.mesh_references(PACKAGE / "urdf" / "ur_like.urdf")[0]
    assert ref.uri == f"package://{arms.PACKAGE}/meshes/ur_base.stl"
    assert ref.path == (PACKAGE / "meshes" / "ur_base.stl").resolve()


def _urdf_with_mesh(folder: Path, uri: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = arms.planar_2dof_urdf().replace(
        '<cylinder radius="0.03" length="0.4"/>', f'<mesh filename="{uri}"/>'
    )
    path = folder / "arm.urdf"
    path.write_text(text)
    return path


def test_missing_and_refused_meshes_are_reported(tmp_path: Path) -> None:
    (tmp_path / "secret.stl").write_bytes(b"x")
    cases = {
        "meshes/none.stl": "missing",
        "package://nopkg/meshes/a.stl": "missing",
        "../secret.stl": "refused",
        str(tmp_path / "secret.stl"): "refused",
        "http://example.com/a.stl": "refused",
        "package://pkg/../../secret.stl": "refused",
    }
    for index, (uri, status) in enumerate(cases.items()):
        urdf = _urdf_with_mesh(tmp_path / f"case{index}" / "robot", uri)
        (urdf.parent / "pkg").mkdir(exist_ok=True)
        problems = meshes.missing_meshes(urdf)
        assert [p.status for p in problems] == [status, status], uri
        assert problems[0].link == "link1" and problems[0].reason


def test_package_dirs_find_a_package_elsewhere(tmp_path: Path) -> None:
    store = tmp_path / "store" / "my_pkg" / "meshes"
    store.mkdir(parents=True)
    (store / "a.stl").write_bytes(b"solid")
    urdf = _urdf_with_mesh(tmp_path / "robot", "package://my_pkg/meshes/a.stl")
    missing = meshes.missing_meshes(urdf)
    assert missing and missing[0].status == "missing" and "--package-dir" in missing[0].hint
    assert meshes.missing_meshes(urdf, [tmp_path / "store"]) == []
    found = meshes.mesh_references(urdf, [tmp_path / "store"])[0]
    assert found.path == (store / "a.stl").resolve()


def test_package_search_dirs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    urdf = PACKAGE / "urdf" / "panda_like.urdf"
    dirs = meshes.package_search_dirs(urdf, [EXAMPLES / "scara_like"])
    # Only the folders the user names (and ROS paths): never a parent of the URDF.
    assert dirs == [(EXAMPLES / "scara_like").resolve()]


def test_an_unreadable_urdf_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(tp.UrdfError, match="no such file"):
        meshes.mesh_references(tmp_path / "none.urdf")

"""Hostile and broken URDFs: each is refused with a specific message, by both loaders.

The fixtures live in tests/data/hostile (one broken thing each, described in its comment);
the cases that need the test's own files (a secret, a FIFO, a huge file, symbolic links) are
built here. Every case goes through :meth:`PinocchioModel.from_urdf` and
:func:`tsmc_pin.descriptions.load_yourdfpy`; tests/test_cli_errors.py runs the same table
through the command line.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import tsmc_pin as tp
from tsmc_pin import descriptions as urdf_mod
from tsmc_pin.descriptions import checks as checks_mod
from tsmc_pin.descriptions import load_yourdfpy, resolve_mesh_path
from tsmc_pin.descriptions import visuals as visuals_mod

HOSTILE = Path(__file__).parent / "data" / "hostile"

#: fixture -> pattern the refusal's reason must match. The same table drives the CLI tests.
REFUSALS: dict[str, str] = {
    "billion_laughs": "declares a DOCTYPE or entities",
    "external_entity": "declares a DOCTYPE or entities",
    "parameter_entity": "declares a DOCTYPE or entities",
    "undefined_entity": "not well-formed XML: Entity 'secret' not defined",
    "not_xml": "not well-formed XML",
    "truncated_xml": "not well-formed XML",
    "not_utf8": r"not UTF-8 text \(byte \d+\)",
    "empty": "the file is empty",
    "whitespace": r"the file is empty \(only white space\)",
    "wrong_root_element": r"root element is <sdf>: tsmc_pin reads URDF \(<robot>\), xacro and MJCF",
    "unnamed_robot": "<robot> element has no name",
    "no_links": "has no <link>",
    "unnamed_link": "link number 2 has no name",
    "duplicate_link": "two links are named 'l1'",
    "duplicate_joint": "two joints are named 'j1'",
    "missing_child_link": "joint 'j2' names child link 'nolink', which does not exist",
    "missing_parent_link": "joint 'j2' names parent link 'nolink', which does not exist",
    "joint_without_parent": "joint 'j1' has no <parent> element",
    "self_loop": "joint 'j1' connects link 'l1' to itself",
    "two_roots": r"2 root links \('base', 'stray'\)",
    "cycle": "the joints form a cycle",
    "two_parents": "link 'l2' has two parents: joints 'j2' and 'j3'",
    "floating_root": "joint 'j1' is floating: tsmc_pin controls fixed-base arms only",
    "planar_joint": "joint 'j1' is planar",
    "unknown_joint_type": "joint 'j1' has type 'spherical'",
    "only_fixed_joints": "no moving joint",
    "mimic_carries_master": "joint 'j1' mimics 'j2', which it carries",
    "revolute_without_limit": "joint 'j1' is revolute but has no <limit>",
    "no_inertia": "joint 'j1' moves no mass or inertia: the mass matrix is singular",
    "massless_last_joint": "joint 'j2' moves no mass or inertia",
    "negative_mass": r"<mass value=\"-1\"> of link 'l1' is negative",
    "nan_mass": r"<mass value=\"nan\"> of link 'l1' is not finite",
    "inf_mass": r"<mass value=\"inf\"> of link 'l1' is not finite",
    "overflow_mass": r"<mass value=\"1e999\"> of link 'l1' is not finite \(it overflows",
    "text_mass": r"<mass value=\"heavy\"> of link 'l1' is not a number",
    "underscore_mass": r"<mass value=\"1_000\"> of link 'l1' is not a number",
    "negative_inertia": "inertia tensor of link 'l1' is not positive semi-definite",
    "not_psd_inertia": "inertia tensor of link 'l1' is not positive semi-definite",
    "nan_inertia": r"<inertia ixx=\"nan\"> of link 'l1' is not finite",
    "missing_inertia_attribute": "<inertia> of link 'l1' has no izz",
    "nan_origin": r"<origin xyz=\"nan 0 0\"> of joint 'j1' is not finite",
    "huge_length": r"<origin xyz=\"0 0 1e308\"> of joint 'j1' is out of range",
    "short_origin": r"<origin xyz=\"1 0\"> of joint 'j1' must be 3 numbers, got 2",
    "nan_axis": r"<axis xyz=\"nan 0 1\"> of joint 'j1' is not finite",
    "zero_axis": "the axis of joint 'j1' is the zero vector",
    "nan_limit": r"<limit lower=\"nan\"> of joint 'j1' is not finite",
    "inverted_limits": "joint 'j1' has lower limit 2 > upper limit 1",
    "negative_effort": r"<limit effort=\"-10\"> of joint 'j1' is negative",
    "negative_box": r"<box size=\"0.1 -0.1 0.1\"> of link 'l1' is negative",
}

#: Visual files the dynamics do not need (tests/data/hostile/visual): both loaders accept the
#: arm and log a warning naming the file, which is never read. fixture -> warning pattern.
VISUAL_WARNINGS: dict[str, str] = {
    "mesh_missing": "link 'l1': mesh 'meshes/nowhere.stl' not found",
    "mesh_outside": "points outside the URDF's folder and the package folders",
    "mesh_absolute": "mesh 'file:///etc/passwd' points outside",
    "mesh_remote": "uses the http:// scheme; tsmc_pin reads only local files",
    "mesh_package_escape": "points outside its package folder",
    "mesh_package_hidden": "is not a valid package:// URI",
    "texture_outside": "link 'l1': texture '/etc/shadow' points outside",
    "gazebo_mesh_outside": "a <robot> child: mesh '.*' points outside",
}
VISUAL = HOSTILE / "visual"

#: Cases yourdfpy may accept: it builds kinematics only, so a singular mass matrix and a mimic
#: joint Pinocchio cannot build (yourdfpy handles mimics) are fine there.
KINEMATICS_OK = {"no_inertia", "massless_last_joint", "mimic_carries_master"}

BASE_ARM = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
    {visual}
  </link>
  <joint name="j1" type="continuous">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
  </joint>
</robot>
"""


def _mesh_arm(filename: str) -> str:
    return BASE_ARM.format(
        visual=f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'
    )


def test_every_fixture_has_an_expected_message() -> None:
    on_disk = {p.stem for p in HOSTILE.glob("*.urdf")}
    assert on_disk == set(REFUSALS)
    assert {p.stem for p in VISUAL.glob("*.urdf")} == set(VISUAL_WARNINGS)


@pytest.mark.parametrize("name", sorted(VISUAL_WARNINGS))
def test_visual_files_never_block_the_dynamics(
    name: str, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(visuals_mod, "_WARNED", set())  # warned once per process otherwise
    with caplog.at_level("WARNING", logger="tsmc_pin.descriptions"):
        model = tp.PinocchioModel.from_urdf(VISUAL / f"{name}.urdf")
        robot = load_yourdfpy(VISUAL / f"{name}.urdf")
    assert model.nv == 1 and robot.base_link == "base"
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1, warnings  # once, although both loaders met it
    assert re.search(VISUAL_WARNINGS[name], warnings[0]), warnings[0]
    assert re.search("the dynamics do not need it|tsmc_pin does not use it", warnings[0])


@pytest.mark.parametrize("name", sorted(REFUSALS))
def test_pinocchio_loader_refuses(name: str) -> None:
    path = HOSTILE / f"{name}.urdf"
    with pytest.raises(tp.UrdfError) as err:
        tp.PinocchioModel.from_urdf(path)
    assert re.search(REFUSALS[name], err.value.reason), err.value.reason
    assert err.value.path == str(path.resolve())
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name", sorted(set(REFUSALS) - KINEMATICS_OK))
def test_yourdfpy_loader_refuses(name: str) -> None:
    with pytest.raises(tp.UrdfError) as err:
        load_yourdfpy(HOSTILE / f"{name}.urdf")
    assert re.search(REFUSALS[name], err.value.reason), err.value.reason


@pytest.mark.parametrize("name", sorted(KINEMATICS_OK))
def test_yourdfpy_reads_what_only_dynamics_refuses(name: str) -> None:
    robot = load_yourdfpy(HOSTILE / f"{name}.urdf")
    assert robot.base_link == "base"


def test_unreadable_names(tmp_path: Path) -> None:
    with pytest.raises(tp.UrdfError, match="cannot read: File name too long"):
        tp.PinocchioModel.from_urdf(tmp_path / ("a" * 5000))
    with pytest.raises(tp.UrdfError, match="no such file"):
        tp.PinocchioModel.from_urdf("arm\x00.urdf")


def test_triangle_inequality_violation_is_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    # No rigid body has principal moments (0.1, 0.1, 1), but many real URDFs do (PR2's
    # sensor mount, Allegro, Romeo in example-robot-data) and M stays positive definite.
    path = HOSTILE / "accepted" / "triangle_inequality.urdf"
    with caplog.at_level("WARNING", logger="tsmc_pin.descriptions"):
        model = tp.PinocchioModel.from_urdf(path)
    assert model.nv == 1
    assert any(
        "link 'l1' violates the triangle inequality" in r.getMessage()
        and "0.1 + 0.1 < 1" in r.getMessage()
        for r in caplog.records
    )


def test_a_bad_inertia_that_never_moves_is_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # TIAGo's antennas are welded to the root: their (non-PSD) inertia never enters M(q).
    text = (HOSTILE / "not_psd_inertia.urdf").read_text()
    welded = text.replace('type="revolute"', 'type="fixed"').replace(
        "</robot>",
        '<link name="l2"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" '
        'iyy="0.1" iyz="0" izz="0.1"/></inertial></link><joint name="j2" type="continuous">'
        '<parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/></joint></robot>',
    )
    with caplog.at_level("WARNING", logger="tsmc_pin.descriptions"):
        model = tp.PinocchioModel.from_urdf(_write(tmp_path, welded))
    assert model.joint_names == ("j2",)
    assert any("the link never moves, so it is ignored" in r.getMessage() for r in caplog.records)


def test_an_empty_texture_filename_means_no_texture(tmp_path: Path) -> None:
    # iCub writes <texture filename=""/>.
    text = (VISUAL / "texture_outside.urdf").read_text().replace("/etc/shadow", "")
    assert tp.PinocchioModel.from_urdf(_write(tmp_path, text)).nv == 1


def test_tiny_inertias_get_an_absolute_tolerance(tmp_path: Path) -> None:
    # iCub writes a zero tensor as ixy = +-2.4e-35: not a negative moment.
    text = (HOSTILE / "nan_inertia.urdf").read_text()
    text = text.replace('ixx="nan" ixy="0"', 'ixx="0" ixy="2.40741e-35"').replace(
        'iyy="nan"', 'iyy="0"'
    )
    text = text.replace('izz="nan"', 'izz="0"')  # so the relative tolerance is ~1e-41
    model = tp.PinocchioModel.from_urdf(_write(tmp_path, text))
    assert model.nv == 1


def test_package_uri_with_an_empty_host(tmp_path: Path) -> None:
    # package:///NAME/REST, as Talos writes it in example-robot-data.
    mesh = tmp_path / "pkgs" / "my_arm" / "meshes" / "l1.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_text("solid x\nendsolid x\n")
    found = resolve_mesh_path("package:///my_arm/meshes/l1.stl", tmp_path, [tmp_path / "pkgs"])
    assert found == mesh.resolve()
    with pytest.raises(tp.UrdfError, match="not a valid package"):
        resolve_mesh_path("package:///", tmp_path, [tmp_path / "pkgs"])


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(tp.UrdfError, match="no such file"):
        tp.PinocchioModel.from_urdf(tmp_path / "nothing.urdf")
    with pytest.raises(tp.UrdfError, match="it is a folder"):
        tp.PinocchioModel.from_urdf(tmp_path)
    with pytest.raises(tp.UrdfError, match="no such file"):
        load_yourdfpy(tmp_path / "nothing.urdf")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_a_fifo_is_not_read(tmp_path: Path) -> None:
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)  # opening it for reading would block forever
    with pytest.raises(tp.UrdfError, match="not a regular file"):
        tp.PinocchioModel.from_urdf(fifo)


def test_huge_file_is_refused_without_reading_it(tmp_path: Path) -> None:
    huge = tmp_path / "huge.urdf"
    with open(huge, "wb") as stream:  # a sparse file: nothing is written to disk
        stream.truncate(urdf_mod.MAX_URDF_BYTES + 1)
    with pytest.raises(tp.UrdfError, match=r"MiB, more than the limit of 20 MiB"):
        tp.PinocchioModel.from_urdf(huge)
    with pytest.raises(tp.UrdfError, match="more than the limit"):
        load_yourdfpy(huge)


def _write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _chain(links: int, moving: int) -> str:
    parts = ['<robot name="chain"><link name="l0"/>']
    for i in range(1, links):
        kind = "continuous" if i <= moving else "fixed"
        parts.append(
            f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" '
            f'iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
            f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/></joint>'
        )
    parts.append("</robot>")
    return "".join(parts)


def test_too_many_tags_are_refused_before_parsing(tmp_path: Path) -> None:
    # 20 MiB of tiny elements would make lxml build a tree of half a gigabyte first.
    text = '<robot name="r">' + "<a/>" * (urdf_mod.MAX_XML_TAGS + 1) + "</robot>"
    with pytest.raises(tp.UrdfError, match=r"XML tags, more than the limit of 200000"):
        tp.PinocchioModel.from_urdf(_write(tmp_path, text))


def test_too_many_links_are_refused_before_urdfdom_overflows_its_stack(tmp_path: Path) -> None:
    # urdfdom walks the tree recursively: a chain of ~5000 links kills the process (SIGSEGV).
    path = _write(tmp_path, _chain(urdf_mod.MAX_LINKS + 1, 3))
    with pytest.raises(tp.UrdfError, match=f"{urdf_mod.MAX_LINKS + 1} links, more than"):
        tp.PinocchioModel.from_urdf(path)


def test_too_many_degrees_of_freedom_are_refused(tmp_path: Path) -> None:
    # Pinocchio's Data holds nv^3 tensors: 1.8 GB at nv = 300.
    path = _write(tmp_path, _chain(urdf_mod.MAX_DOF + 2, urdf_mod.MAX_DOF + 1))
    with pytest.raises(tp.UrdfError, match=f"{urdf_mod.MAX_DOF + 1} degrees of freedom"):
        tp.PinocchioModel.from_urdf(path)


def test_the_largest_accepted_chain_loads(tmp_path: Path) -> None:
    path = _write(tmp_path, _chain(urdf_mod.MAX_LINKS, 6))
    model = tp.PinocchioModel.from_urdf(path)
    assert model.nv == 6


def test_deep_xml_nesting_is_refused_by_the_parser(tmp_path: Path) -> None:
    deep = '<robot name="r"><link name="a">' + "<x>" * 5000 + "</x>" * 5000 + "</link></robot>"
    with pytest.raises(tp.UrdfError, match="not well-formed XML"):
        tp.PinocchioModel.from_urdf(_write(tmp_path, deep))


def test_a_doctype_in_lower_case_is_refused_too(tmp_path: Path) -> None:
    text = '<!doctype robot SYSTEM "file:///etc/passwd"><robot name="r"><link name="a"/></robot>'
    with pytest.raises(tp.UrdfError, match="declares a DOCTYPE"):
        tp.PinocchioModel.from_urdf(_write(tmp_path, text))


# External entities: the referenced file is never read.


def _xxe(secret: Path) -> str:
    return (
        '<?xml version="1.0"?>\n'
        f'<!DOCTYPE robot [ <!ENTITY secret SYSTEM "file://{secret}"> ]>\n'
        '<robot name="arm"><link name="base"/>'
        '<link name="&secret;"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
        '<joint name="j" type="continuous"><parent link="base"/><child link="&secret;"/>'
        "</joint></robot>\n"
    )


def test_external_entity_content_appears_nowhere(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-7d1f0c")
    path = _write(tmp_path, _xxe(secret))
    for load in (tp.PinocchioModel.from_urdf, load_yourdfpy):
        with pytest.raises(tp.UrdfError, match="DOCTYPE") as err:
            load(path)
        assert "TOP-SECRET" not in str(err.value) and "TOP-SECRET" not in (err.value.hint or "")
    out, errors = capfd.readouterr()
    assert "TOP-SECRET" not in out + errors


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_external_entity_file_is_never_opened(tmp_path: Path) -> None:
    # The entity points at a FIFO: opening it for reading blocks until a writer comes, so a
    # loader that followed the entity would hang and the subprocess time out.
    fifo = tmp_path / "secret.fifo"
    os.mkfifo(fifo)
    path = _write(tmp_path, _xxe(fifo))
    script = textwrap.dedent(
        f"""
        import tsmc_pin as tp
        from tsmc_pin.descriptions import load_yourdfpy
        for load in (tp.PinocchioModel.from_urdf, load_yourdfpy):
            try:
                load({str(path)!r})
            except tp.UrdfError as err:
                print("refused:", err.reason)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("refused: the file declares a DOCTYPE") == 2


# Meshes.


def test_mesh_inside_the_folder_resolves(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "l1.stl"
    mesh.write_text("solid x\nendsolid x\n")
    path = _write(tmp_path, _mesh_arm("meshes/l1.stl"))
    assert tp.PinocchioModel.from_urdf(path).nv == 1
    assert resolve_mesh_path("meshes/l1.stl", tmp_path) == mesh.resolve()
    assert resolve_mesh_path(f"file://{mesh}", tmp_path) == mesh.resolve()


def test_package_uri_resolves_in_a_package_dir(tmp_path: Path) -> None:
    package = tmp_path / "pkgs" / "my_arm" / "meshes"
    package.mkdir(parents=True)
    (package / "l1.stl").write_text("solid x\nendsolid x\n")
    urdf_dir = tmp_path / "elsewhere"
    urdf_dir.mkdir()
    path = _write(urdf_dir, _mesh_arm("package://my_arm/meshes/l1.stl"))
    with pytest.raises(tp.UrdfError, match="not found") as err:
        resolve_mesh_path("package://my_arm/meshes/l1.stl", urdf_dir)
    assert "--package-dir" in err.value.hint
    model = tp.PinocchioModel.from_urdf(path, package_dirs=[tmp_path / "pkgs"])
    assert model.package_dirs == ((tmp_path / "pkgs").resolve(),)
    found = resolve_mesh_path("package://my_arm/meshes/l1.stl", urdf_dir, [tmp_path / "pkgs"])
    assert found == (package / "l1.stl").resolve()
    # A package dir may also be the package folder itself.
    inside = resolve_mesh_path(
        "package://my_arm/meshes/l1.stl", urdf_dir, [tmp_path / "pkgs" / "my_arm"]
    )
    assert inside == found


def test_relative_mesh_may_use_a_package_dir(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "l1.stl").write_text("solid x\nendsolid x\n")
    urdf_dir = tmp_path / "robot"
    urdf_dir.mkdir()
    _write(urdf_dir, _mesh_arm("../shared/l1.stl"))
    with pytest.raises(tp.UrdfError, match="points outside"):
        resolve_mesh_path("../shared/l1.stl", urdf_dir)
    found = resolve_mesh_path("../shared/l1.stl", urdf_dir, [shared])
    assert found == shared / "l1.stl"


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="needs symbolic links")
def test_a_symlink_is_followed_inside_the_folders_only(tmp_path: Path) -> None:
    # Containment holds for the name as written (lexically normalised) and for its target: a
    # downloaded description may ship `meshes -> ~/Pictures` (colcon's --symlink-install,
    # whose links leave the install folder, is tested in tests/test_hostile_meshes.py).
    outside = tmp_path / "outside.stl"
    outside.write_text("solid x\nendsolid x\n")
    urdf_dir = tmp_path / "robot"
    (urdf_dir / "meshes").mkdir(parents=True)
    (urdf_dir / "meshes" / "real.stl").write_text("solid x\nendsolid x\n")
    (urdf_dir / "inside.stl").symlink_to(urdf_dir / "meshes" / "real.stl")
    assert resolve_mesh_path("inside.stl", urdf_dir) == urdf_dir / "inside.stl"
    (urdf_dir / "link.stl").symlink_to(outside)
    with pytest.raises(tp.UrdfError, match=r"symbolic link out of .*outside\.stl; not read"):
        resolve_mesh_path("link.stl", urdf_dir)
    (urdf_dir / "private").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(tp.UrdfError, match="symbolic link out of"):
        resolve_mesh_path("private/outside.stl", urdf_dir)
    (urdf_dir / "up").symlink_to(tmp_path)
    with pytest.raises(tp.UrdfError, match="points outside"):  # lexically: robot/../x
        resolve_mesh_path("up/../../outside.stl", urdf_dir)


@pytest.mark.parametrize(
    ("uri", "pattern"),
    [
        ("", "empty filename"),
        ("package://", "not a valid package:// URI"),
        ("package://arm", "not a valid package:// URI"),
        ("package://../x.stl", "not a valid package:// URI"),
        ("https://127.0.0.1:9/x.stl", "https:// scheme"),
        ("ftp://127.0.0.1/x.stl", "ftp:// scheme"),
        ("file://otherhost/x.stl", "on another host"),
        ("/etc/passwd", "points outside"),
        ("~/.ssh/id_rsa", "points outside"),
        ("sub/../../x.stl", "points outside"),
        ("a" * 300 + ".stl", "cannot be looked up: File name too long"),  # found by the fuzz
        ("x\x00y.stl", "cannot be looked up: embedded null byte"),
    ],
)
def test_resolve_mesh_path_refuses(tmp_path: Path, uri: str, pattern: str) -> None:
    with pytest.raises(tp.UrdfError, match=pattern):
        resolve_mesh_path(uri, tmp_path, [])


def test_yourdfpy_gets_the_checked_meshes(tmp_path: Path) -> None:
    import trimesh

    mesh = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    mesh.export(tmp_path / "l1.stl")
    robot = load_yourdfpy(_write(tmp_path, _mesh_arm("l1.stl")), load_meshes=True)
    geometry = robot.link_map["l1"].visuals[0].geometry.mesh
    assert geometry.filename == "l1.stl"
    assert len(robot.scene.geometry) == 1


# Pinocchio's own complaints still become UrdfError.


def test_urdfdom_errors_on_stderr_become_urdf_errors(
    monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    # Skip our checks to hand urdfdom a mass it cannot read: it prints an error, drops the
    # inertial and returns a model anyway. The loader must refuse it, not pass it on.
    monkeypatch.setattr(checks_mod, "_check_link_values", lambda path, link, moves=True: None)
    with pytest.raises(tp.UrdfError, match=r"urdfdom\) refuses it: Inertial: mass \[nan\]"):
        tp.PinocchioModel.from_urdf(HOSTILE / "nan_mass.urdf")
    _, errors = capfd.readouterr()
    assert "Inertial" not in errors  # captured, not leaked to the terminal


def test_non_finite_dynamics_are_refused_even_past_the_number_checks(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # Found by the fuzz: xyz="0 0 1e308" is finite, but Pinocchio's M is NaN. The magnitude
    # cap refuses it; without the cap, the check of the built model does.
    text = (HOSTILE / "nan_origin.urdf").read_text()
    text = text.replace('<origin xyz="0.1 0 0"/>', '<origin xyz="0.1 0 1e308"/>')
    text = text.replace('<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>')
    text = text.replace('xyz="nan 0 0"', 'xyz="0 0 0"')
    path = _write(tmp_path, text)
    with pytest.raises(tp.UrdfError, match="out of range"):
        tp.PinocchioModel.from_urdf(path)
    monkeypatch.setattr(checks_mod, "MAX_MAGNITUDE", float("inf"))
    with pytest.raises(tp.UrdfError, match="mass matrix or the gravity torques are not finite"):
        tp.PinocchioModel.from_urdf(path)


def test_pinocchio_exceptions_become_urdf_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    import pinocchio as pin

    def broken(text: str) -> None:
        raise ValueError("The XML stream does not contain a valid URDF model.")

    monkeypatch.setattr(pin, "buildModelFromXML", broken)
    with pytest.raises(tp.UrdfError, match="Pinocchio cannot build a model: The XML stream"):
        tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


def test_the_paper_arm_passes_every_check() -> None:
    path, root, meshes = urdf_mod.check_urdf_file(tp.PAPER_URDF)
    assert path == Path(tp.PAPER_URDF).resolve()
    assert root.get("name") == "planar_3dof"
    assert meshes == {}
    assert "<!--" not in urdf_mod.canonical_text(root)


def test_loading_from_many_threads_keeps_stderr(capfd: pytest.CaptureFixture[str]) -> None:
    # Each load redirects file descriptor 2 to capture urdfdom; concurrent loads must not
    # leave stderr pointing at another load's temporary file.
    import threading

    errors: list[BaseException] = []

    def load() -> None:
        try:
            for _ in range(5):
                tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
        except BaseException as err:  # pragma: no cover - reported below
            errors.append(err)

    threads = [threading.Thread(target=load) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    os.write(2, b"still-stderr\n")
    assert "still-stderr" in capfd.readouterr().err


def _robot_data_share() -> Path | None:
    import importlib.metadata

    if os.environ.get("EXAMPLE_ROBOT_DATA_SHARE"):
        return Path(os.environ["EXAMPLE_ROBOT_DATA_SHARE"])
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if share.is_dir() else None


#: Why a real URDF may be refused: none of these is the checks being too strict.
REAL_REFUSALS = (
    "which is not a joint",  # Alex's hands: mimic joints of joints that do not exist
    "moves no mass",  # Romeo's hands: massless fingers (lock LHand and RHand)
    "no moving joint",  # a drone body
    "<robot> element has no name",  # urdfdom refuses it too
    "is not positive semi-definite",  # a moving link with a negative principal moment
)


def test_real_urdfs_load_or_are_refused_for_a_real_reason() -> None:
    # The checks against every URDF of example-robot-data (69 files): none is
    # refused for a number or a mesh, nothing raises anything but a toolkit error.
    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    robots = sorted((share / "example-robot-data" / "robots").glob("*/*/*.urdf"))
    assert len(robots) > 50
    loaded, refused = [], {}
    for path in robots:
        try:
            loaded.append(tp.PinocchioModel.from_urdf(path, [share]).nv)
        except tp.UrdfError as err:
            refused[path.name] = err.reason
    unexpected = {n: r for n, r in refused.items() if not any(k in r for k in REAL_REFUSALS)}
    assert unexpected == {}
    assert len(loaded) > 0.7 * len(robots)


def test_a_xacro_file_without_the_xacro_package_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    xacro = tmp_path / "arm.urdf.xacro"
    xacro.write_text(
        '<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:property name="l" value="0.5"/>'
        '<xacro:macro name="link" params="n"><link name="${n}"/></xacro:macro>'
        '<xacro:link n="base"/></robot>'
    )
    monkeypatch.setitem(sys.modules, "xacro", None)  # as if not installed
    with pytest.raises(tp.UrdfError, match="xacro package is not installed") as raised:
        tp.PinocchioModel.from_urdf(xacro)
    assert raised.value.hint is not None and "pip install xacro" in raised.value.hint
    assert "xacro arm.urdf.xacro > robot.urdf" in raised.value.hint

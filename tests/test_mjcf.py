"""MJCF files through the same door as URDF (issue 11.6).

The shipped Panda-like URDF is written here as MJCF (nested bodies, explicit inertials,
actuators for the efforts, its STL meshes by ``meshdir``): loaded by tsmc_pin it has the
URDF's M, C q̇ + G, limits and placements, and MuJoCo's own M and bias. Files whose inertias
come from geometry (gymnasium's pusher and reacher, a test dependency) match MuJoCo where
Pinocchio's own MJCF reader does not. Effort limits come from the actuators. The hardening:
no entities, includes and meshes only inside the allowed folders, files MuJoCo would read
from disk never reach it.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from _required import missing, require
from lxml import etree

import tsmc_pin as tp
from tsmc_pin.cli import main

mujoco = require("mujoco")

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / "demo_arm_description"
PANDA_URDF = PACKAGE / "urdf" / "panda_like.urdf"


def _floats(element: etree._Element | None, key: str, default: str) -> list[float]:
    text = default if element is None else element.get(key, default)
    return [float(x) for x in text.split()]


def urdf_to_mjcf(urdf: Path, meshdir: str, gear_from: int = 4) -> str:
    """The URDF's tree as MJCF: a body per link at its joint's origin (URDF rpy is MJCF's
    extrinsic XYZ Euler), the link's inertial given in full, one actuator per moving joint:
    motors with ``ctrlrange = ±effort`` for the first ``gear_from`` joints, then motors with
    ``gear = effort`` and ``ctrlrange = ±1``, the last with ``forcerange`` instead."""
    root = etree.parse(str(urdf)).getroot()
    links = {link.get("name"): link for link in root.iter("link")}
    children: dict[str, list[etree._Element]] = {}
    child_links = set()
    for joint in root.iter("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)
        child_links.add(joint.find("child").get("link"))
    meshes: dict[str, str] = {}
    actuators: list[str] = []

    def body(link_name: str, joint: etree._Element | None) -> str:
        link = links[link_name]
        origin = None if joint is None else joint.find("origin")
        xyz = " ".join(map(repr, _floats(origin, "xyz", "0 0 0")))
        rpy = " ".join(map(repr, _floats(origin, "rpy", "0 0 0")))
        out = [f'<body name="{link_name}" pos="{xyz}" euler="{rpy}">']
        if joint is not None and joint.get("type") != "fixed":
            axis = " ".join(map(repr, _floats(joint.find("axis"), "xyz", "1 0 0")))
            limit = joint.find("limit")
            kind = "slide" if joint.get("type") == "prismatic" else "hinge"
            attrs = f'name="{joint.get("name")}" type="{kind}" axis="{axis}"'
            if limit is not None and joint.get("type") != "continuous":
                attrs += f' range="{limit.get("lower")} {limit.get("upper")}" limited="true"'
            out.append(f"<joint {attrs}/>")
            effort = float(limit.get("effort"))
            number = len(actuators)
            if number < gear_from:
                actuators.append(
                    f'<motor joint="{joint.get("name")}" ctrllimited="true" '
                    f'ctrlrange="{-effort} {effort}"/>'
                )
            elif number < 6:
                actuators.append(
                    f'<motor joint="{joint.get("name")}" gear="{effort}" ctrllimited="true" '
                    'ctrlrange="-1 1"/>'
                )
            else:
                actuators.append(
                    f'<motor joint="{joint.get("name")}" gear="2" forcelimited="true" '
                    f'forcerange="{-effort / 2} {effort / 2}"/>'
                )
        inertial = link.find("inertial")
        if inertial is not None:
            import pinocchio as pin

            io = inertial.find("origin")
            i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
            tensor = np.array(
                [
                    [i["ixx"], i["ixy"], i["ixz"]],
                    [i["ixy"], i["iyy"], i["iyz"]],
                    [i["ixz"], i["iyz"], i["izz"]],
                ]
            )
            rotation = pin.rpy.rpyToMatrix(np.array(_floats(io, "rpy", "0 0 0")))
            t = rotation @ tensor @ rotation.T  # MJCF's fullinertia is in the body frame
            full = " ".join(
                repr(float(x)) for x in (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])
            )
            out.append(
                f'<inertial pos="{" ".join(map(repr, _floats(io, "xyz", "0 0 0")))}" '
                f'mass="{inertial.find("mass").get("value")}" fullinertia="{full}"/>'
            )
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None:
                name = Path(mesh.get("filename")).stem
                meshes[name] = Path(mesh.get("filename")).name
                out.append(
                    f'<geom type="mesh" mesh="{name}" contype="0" conaffinity="0" group="1"/>'
                )
        for joint_below in children.get(link_name, []):
            out.append(body(joint_below.find("child").get("link"), joint_below))
        out.append("</body>")
        return "\n".join(out)

    top = next(name for name in links if name not in child_links)
    bodies = "\n".join(body(j.find("child").get("link"), j) for j in children.get(top, []))
    assets = "".join(f'<mesh name="{n}" file="{f}"/>' for n, f in sorted(meshes.items()))
    return (
        f'<mujoco model="{root.get("name")}">'
        f'<compiler angle="radian" eulerseq="XYZ" meshdir="{meshdir}" '
        'inertiafromgeom="false" autolimits="true"/>'
        f"<asset>{assets}</asset><worldbody>{bodies}</worldbody>"
        f"<actuator>{''.join(actuators)}</actuator></mujoco>"
    )


@pytest.fixture()
def panda_mjcf(tmp_path: Path) -> Path:
    path = tmp_path / "mjcf" / "panda_like.xml"
    path.parent.mkdir()
    path.write_text(urdf_to_mjcf(PANDA_URDF, str(PACKAGE / "meshes")))
    return path


def test_an_mjcf_arm_equals_the_same_arms_urdf(panda_mjcf: Path, rng: np.random.Generator) -> None:
    urdf = tp.PinocchioModel.from_file(PANDA_URDF)
    mjcf = tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE])
    assert mjcf.description_format == "mjcf" and urdf.description_format == "urdf"
    assert mjcf.joint_names == urdf.joint_names
    np.testing.assert_allclose(mjcf.position_limits, urdf.position_limits, atol=1e-12)
    np.testing.assert_allclose(mjcf.effort_limits, urdf.effort_limits, rtol=1e-12)  # actuators
    for _ in range(100):
        x = rng.uniform(*urdf.position_limits)
        v = rng.uniform(-3, 3, urdf.nv)
        q = urdf.configuration(x)
        scale = np.abs(urdf.mass_matrix(q)).max()
        np.testing.assert_allclose(mjcf.mass_matrix(q), urdf.mass_matrix(q), atol=1e-13 * scale)
        bias = np.abs(urdf.nonlinear_effects(q, v)).max()
        np.testing.assert_allclose(
            mjcf.nonlinear_effects(q, v), urdf.nonlinear_effects(q, v), atol=1e-13 * bias
        )
        ours, theirs = mjcf.frame_placements(q), urdf.frame_placements(q)
        for link in ("panda_link1", "panda_link4", "panda_link7"):
            np.testing.assert_allclose(ours[link], theirs[link], atol=1e-13)


def _mujoco_terms(path: Path, model: tp.PinocchioModel, q: np.ndarray, v: np.ndarray):  # type: ignore[no-untyped-def]
    """MuJoCo's own M and bias on the file (MuJoCo reading it from disk: the files are ours)."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    qpos = [m.joint(n).qposadr[0] for n in model.joint_names]
    dofs = [m.joint(n).dofadr[0] for n in model.joint_names]
    d.qpos[:] = m.qpos0
    d.qpos[qpos] += model.tangent_coordinates(q)
    d.qvel[dofs] = v
    mujoco.mj_fwdPosition(m, d)
    mujoco.mj_fwdVelocity(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return full[np.ix_(dofs, dofs)], d.qfrc_bias[dofs].copy()


def _gymnasium(name: str) -> Path:
    spec = importlib.util.find_spec("gymnasium")
    if spec is None or spec.origin is None:
        missing("gymnasium is not installed")
    return Path(spec.origin).parent / "envs" / "mujoco" / "assets" / name


@pytest.mark.parametrize("name", ["panda", "pusher_v5.xml", "pusher.xml", "reacher.xml"])
def test_m_and_bias_equal_mujocos_own(
    name: str, panda_mjcf: Path, rng: np.random.Generator
) -> None:
    path = panda_mjcf if name == "panda" else _gymnasium(name)
    model = tp.PinocchioModel.from_file(path, [PACKAGE])
    for _ in range(50):
        lower, upper = model.position_limits
        x = rng.uniform(
            np.where(np.isfinite(lower), lower, -3), np.where(np.isfinite(upper), upper, 3)
        )
        v = rng.uniform(-2, 2, model.nv)
        q = model.configuration(x)
        mass, bias = _mujoco_terms(path, model, q, v)
        np.testing.assert_allclose(
            model.mass_matrix(q), mass, rtol=0, atol=1e-13 * np.abs(mass).max()
        )
        np.testing.assert_allclose(
            model.nonlinear_effects(q, v), bias, rtol=0, atol=1e-13 * max(np.abs(bias).max(), 1e-12)
        )
    report = tp.verify(path, package_dirs=[PACKAGE], samples=40)
    names = [c.name for c in report.checks]
    assert "MJCF: M(q) (CRBA) vs MuJoCo's mj_fullM on the same file" in names
    assert "FK: Pinocchio vs MuJoCo, every body placement" in names
    assert report.passed, [(c.name, c.error, c.tolerance) for c in report.checks if not c.passed]


def test_pinocchios_own_mjcf_reader_is_wrong_where_inertias_come_from_geometry() -> None:
    # Why tsmc_pin compiles with MuJoCo: on gymnasium's pusher Pinocchio's reader gives
    # bodies no mass and keeps the default gravity (pin 4.1). If this fails, it was fixed.
    import pinocchio as pin

    path = _gymnasium("pusher_v5.xml")
    theirs = pin.buildModelFromMJCF(str(path))
    ours = tp.PinocchioModel.from_file(path)
    assert sum(i.mass == 0 for i in theirs.inertias[1:]) >= 5
    assert np.all(ours.masses > 0)
    assert (
        np.linalg.norm(theirs.gravity.linear) > 9 and np.linalg.norm(ours.model.gravity.linear) == 0
    )


def _write(tmp_path: Path, body: str, name: str = "arm.xml", extra: str = "") -> Path:
    path = tmp_path / "arm" / name
    path.parent.mkdir(exist_ok=True)
    path.write_text(
        '<mujoco model="arm"><compiler angle="radian" autolimits="true"/>'
        f"{extra}<worldbody>{body}</worldbody></mujoco>"
    )
    return path


LINK = (
    '<body name="l{i}" pos="0 0 0.2"><joint name="j{i}" axis="0 1 0" range="-2 2"/>'
    '<inertial pos="0 0 0.1" mass="1" diaginertia="0.01 0.01 0.002"/>{inner}</body>'
)


def chain(n: int, inner: str = "") -> str:
    text = inner
    for i in range(n, 0, -1):
        text = LINK.format(i=i, inner=text)
    return text


def test_effort_limits_come_from_the_actuators(tmp_path: Path) -> None:
    actuators = (
        "<actuator>"
        '<motor joint="j1" gear="50" ctrlrange="-1 1"/>'  # |gear| x ctrlrange x gain
        '<position joint="j2" kp="100" ctrlrange="-1 1" forcerange="-7 7" gear="2"/>'
        '<position joint="j3" kp="100" ctrlrange="-1 1"/>'  # a servo with no force bound
        '<motor joint="j4" gear="-3" ctrlrange="-2 2"/><motor joint="j4" gear="1" '
        'ctrlrange="-1 1"/>'  # two on one joint add up
        "</actuator>"
    )
    body = chain(5).replace(
        'name="j1" axis="0 1 0"', 'name="j1" axis="0 1 0" actuatorfrcrange="-30 30"'
    )
    path = _write(tmp_path, body).read_text().replace("</mujoco>", actuators + "</mujoco>")
    (tmp_path / "arm" / "arm.xml").write_text(path)
    model = tp.PinocchioModel.from_file(tmp_path / "arm" / "arm.xml")
    np.testing.assert_allclose(model.effort_limits, [30.0, 14.0, math.inf, 7.0, math.inf])
    with pytest.raises(tp.ModelError, match="no effort limit in the URDF for j3, j5"):
        tp.torque_limits_from_urdf(model)


def test_a_scenes_objects_are_left_out_and_a_free_arm_is_refused(tmp_path: Path) -> None:
    obj = '<body name="box" pos="1 0 0"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>'
    path = _write(tmp_path, chain(3) + obj)
    text = path.read_text().replace(
        "</mujoco>", '<actuator><motor joint="j1"/></actuator></mujoco>'
    )
    path.write_text(text)
    model = tp.PinocchioModel.from_file(path)
    assert model.joint_names == ("j1", "j2", "j3")  # the actuated tree; the box is not the arm
    floating = _write(
        tmp_path,
        '<body name="base"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        f"{chain(2)}</body>",
        "free.xml",
    )
    floating.write_text(
        floating.read_text().replace(
            "</mujoco>", '<actuator><motor joint="j1"/></actuator></mujoco>'
        )
    )
    with pytest.raises(tp.UrdfError, match="is a free joint: tsmc_pin controls fixed-base arms"):
        tp.PinocchioModel.from_file(floating)


def test_locked_joints_and_the_commands(
    tmp_path: Path, panda_mjcf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    locked = tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE], {"panda_joint7": 0.3})
    assert locked.nv == 6 and locked.locked_joints == {"panda_joint7": 0.3}
    with pytest.raises(tp.UrdfError, match="cannot lock 'nope'"):
        tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE], {"nope": 0.0})
    mjcf, pkg = str(panda_mjcf), str(PACKAGE)
    assert main(["inspect", "--description", mjcf, "--package-dir", pkg]) == 0
    out = capsys.readouterr().out
    assert out.startswith("MJCF ") and "panda_joint4" in out and "nq = 7, nv = 7" in out
    run = tmp_path / "run.json"
    assert main(["simulate", "--urdf", mjcf, "--package-dir", pkg, "--duration", "1",
                 "--torque-limit", "urdf", "--json", str(run)]) == 0  # fmt: skip
    assert run.is_file()
    page = tmp_path / "arm.html"
    assert main(["view", "--urdf", mjcf, "--package-dir", pkg, "--html", str(page)]) == 0
    assert page.stat().st_size > 100_000


def test_the_viewer_draws_the_compiled_geoms(panda_mjcf: Path) -> None:
    import pinocchio as pin

    from tsmc_pin.viz.visuals import visual_model

    model = tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE], {"panda_joint7": 0.0})
    full, geometry = visual_model(model)
    assert tuple(full.names) == tuple(model.model.names)
    visuals = etree.parse(str(PANDA_URDF)).getroot().findall("link/visual/geometry/mesh")
    assert geometry.ngeoms == len(visuals)  # every visual mesh of the URDF, as MuJoCo has it
    urdf = tp.PinocchioModel.from_file(PANDA_URDF, locked_joints={"panda_joint7": 0.0})
    urdf_full, urdf_geometry = visual_model(urdf)
    q = model.configuration(np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5]))
    data, gdata = full.createData(), geometry.createData()
    pin.framesForwardKinematics(full, data, q)
    pin.updateGeometryPlacements(full, data, geometry, gdata)
    udata, ugdata = urdf_full.createData(), urdf_geometry.createData()
    pin.framesForwardKinematics(urdf_full, udata, q)
    pin.updateGeometryPlacements(urdf_full, udata, urdf_geometry, ugdata)
    # MuJoCo re-centres each mesh at its centroid and moves the geom by as much: the
    # geometry sits where the URDF's does (its vertices' world positions agree).
    ours = {o.name.split("_geom")[0]: i for i, o in enumerate(geometry.geometryObjects)}
    assert "panda_link4" in ours
    shape = geometry.geometryObjects[ours["panda_link4"]].geometry

    def world(placement, points):  # type: ignore[no-untyped-def]
        return np.asarray(points) @ placement.rotation.T + placement.translation

    ours_points = world(gdata.oMg[ours["panda_link4"]], np.asarray(shape.vertices()))
    theirs = next(
        i for i, o in enumerate(urdf_geometry.geometryObjects) if o.name.startswith("panda_link4")
    )
    import coal

    mesh = coal.MeshLoader().load(urdf_geometry.geometryObjects[theirs].meshPath)
    points = world(ugdata.oMg[theirs], np.asarray(mesh.vertices()))
    gaps = np.linalg.norm(points[None, :, :] - ours_points[:, None, :], axis=2).min(axis=1)
    assert gaps.max() < 1e-6


# Hardening.


def test_entities_and_files_outside_are_refused(tmp_path: Path) -> None:
    secret = tmp_path / "secret.stl"
    secret.write_bytes((PACKAGE / "meshes" / "panda_link1.stl").read_bytes())
    cases = {
        "doctype": (
            '<!DOCTYPE m [<!ENTITY e SYSTEM "/etc/passwd">]><mujoco>&e;</mujoco>',
            "DOCTYPE",
        ),
        "include": (f'<mujoco><include file="{tmp_path}/other.xml"/></mujoco>', "<include file="),
        "mesh_outside": (
            f'<mujoco><asset><mesh name="s" file="{secret}"/></asset><worldbody>'
            '<body><joint/><geom type="mesh" mesh="s"/></body></worldbody></mujoco>',
            "mesh .* is outside the file's folder .* and MuJoCo computes the inertia of body",
        ),
        "plugin": ('<mujoco><extension><plugin plugin="x"/></extension></mujoco>', "uses <plugin>"),
        "model": (
            f'<mujoco><asset><model name="m" file="{secret}"/></asset></mujoco>',
            "uses <model>",
        ),
    }
    (tmp_path / "other.xml").write_text("<mujoco/>")
    for name, (text, reason) in cases.items():
        path = tmp_path / "arm" / f"{name}.xml"
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
        with pytest.raises(tp.UrdfError) as raised:
            tp.PinocchioModel.from_file(path)
        import re

        assert re.search(reason, raised.value.reason), (name, raised.value.reason)


def test_files_mujoco_would_read_from_disk_never_reach_it(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    # MuJoCo reads any file not handed to it from the disk: tsmc_pin hands it every mesh and
    # drops textures, so what MuJoCo gets names no file on disk at all.
    seen: list[str] = []
    original = mujoco.MjModel.from_xml_string

    def spy(text: str, assets: dict[str, bytes] | None = None):  # type: ignore[no-untyped-def]
        root = etree.fromstring(text.encode())
        for element in root.iter():
            for key, value in element.attrib.items():
                if key.startswith("file"):
                    seen.append(value)
                    assert assets is not None and value in assets
        return original(text, assets)

    monkeypatch.setattr(mujoco.MjModel, "from_xml_string", spy)
    inside = tmp_path / "arm" / "meshes"
    inside.mkdir(parents=True)
    (inside / "l1.stl").write_bytes((PACKAGE / "meshes" / "panda_link1.stl").read_bytes())
    (tmp_path / "arm" / "part.xml").write_text(
        '<mujoco><asset><mesh file="l1.stl"/></asset></mujoco>'  # an include, inlined
    )
    extra = (
        '<compiler meshdir="meshes"/><include file="part.xml"/>'
        f'<asset><texture name="t" type="cube" fileright="/etc/passwd" fileleft="/etc/passwd" '
        f'fileup="/etc/passwd" filedown="/etc/passwd" filefront="/etc/passwd" '
        f'fileback="/etc/passwd"/><material name="m" texture="t"/>'
        f'<mesh name="gone" file="{tmp_path}/nowhere.stl"/></asset>'
    )
    body = chain(2).replace(
        "<inertial",
        '<geom type="mesh" mesh="l1" material="m"/><geom type="mesh" mesh="gone"/><inertial',
        1,
    )
    path = _write(tmp_path, body, extra=extra)
    with caplog.at_level(logging.WARNING, logger="tsmc_pin"):
        model = tp.PinocchioModel.from_file(path)
    assert model.nv == 2 and seen == ["mesh0.stl"]
    assert "<texture 't'> dropped" in caplog.text and "<mesh 'gone'> dropped" in caplog.text


def test_a_broken_mesh_is_refused_before_mujoco_reads_it(tmp_path: Path) -> None:
    meshes = tmp_path / "arm"
    meshes.mkdir()
    (meshes / "lying.stl").write_bytes(b"\0" * 80 + (2**31).to_bytes(4, "little") + b"\0" * 50)
    text = (
        '<mujoco><asset><mesh name="m" file="lying.stl"/></asset><worldbody><body>'
        '<joint/><geom type="mesh" mesh="m"/></body></worldbody></mujoco>'
    )
    (meshes / "arm.xml").write_text(text)
    with pytest.raises(tp.UrdfError, match=r"mesh 'lying.stl': .*header"):
        tp.PinocchioModel.from_file(meshes / "arm.xml")


def test_without_mujoco_pinocchios_reader_only_where_it_is_exact(
    tmp_path: Path, panda_mjcf: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with_mujoco = tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE])
    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if not installed
    explicit = tp.PinocchioModel.from_file(panda_mjcf, [PACKAGE])
    q = explicit.configuration(np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.1]))
    np.testing.assert_allclose(explicit.mass_matrix(q), with_mujoco.mass_matrix(q), atol=1e-13)
    with pytest.raises(
        tp.UrdfError, match="Pinocchio's MJCF reader cannot read this file"
    ) as raised:
        tp.PinocchioModel.from_file(_gymnasium("pusher_v5.xml"))
    assert raised.value.hint is not None and "pip install mujoco" in raised.value.hint
    no_inertial = _write(
        tmp_path,
        chain(2).replace(
            '<inertial pos="0 0 0.1" mass="1" diaginertia="0.01 0.01 0.002"/>',
            '<geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.02"/>',
        ),
    )
    with pytest.raises(tp.UrdfError, match="has no <inertial>: MuJoCo computes"):
        tp.PinocchioModel.from_file(no_inertial)

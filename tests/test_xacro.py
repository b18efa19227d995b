"""xacro files, expanded in-process and treated as untrusted input (issue 11.5).

A benign xacro package expands to exactly what stock xacro makes of it; arguments come from
``xacro_args`` / ``--xacro-arg``; ``$(find)`` looks in the package folders only; every way
stock xacro lets a file read other files, reach Python's internals or run away is refused in
one line, and nothing outside the allowed folders is read.
"""

from __future__ import annotations

import importlib.util
import threading
from pathlib import Path

import numpy as np
import pytest
from _required import missing, require

import tsmc_pin as tp
from tsmc_pin.cli import main

require("xacro")

LINK_MACRO = """<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="arm_link" params="name mass length">
    <link name="${name}">
      <inertial><origin xyz="0 0 ${length/2}"/><mass value="${mass}"/>
        <inertia ixx="${mass*length**2/12}" ixy="0" ixz="0" iyy="${mass*length**2/12 + 0.001}"
                 iyz="0" izz="${mass*0.001}"/></inertial>
      <visual><geometry><box size="0.05 0.05 ${length}"/></geometry></visual>
    </link>
  </xacro:macro>
</robot>
"""

ARM = """<?xml version="1.0"?>
<robot name="xarm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="dof" default="3"/>
  <xacro:property name="n" value="$(arg dof)"/>
  <xacro:property name="p" value="${xacro.load_yaml('$(find my_arm)/config/params.yaml')}"/>
  <xacro:include filename="$(find my_arm)/urdf/link.xacro"/>
  <xacro:include filename="$(dirname)/extras/*.xacro"/>
  <link name="base"/>
  <xacro:macro name="chain" params="i parent">
    <xacro:arm_link name="l${i}" mass="${p['mass'] - 0.3*i}" length="${p['length']}"/>
    <joint name="j${i}" type="revolute"><parent link="${parent}"/><child link="l${i}"/>
      <origin xyz="0 0 ${p['length'] if i > 1 else 0.1}" rpy="${radians(5) * i} 0 0"/>
      <axis xyz="0 ${i % 2} ${(i + 1) % 2}"/>
      <limit lower="${-p['range']}" upper="${p['range']}" effort="$(eval 10 * 5)"
             velocity="${max([2.0, 1.5])}"/></joint>
    <xacro:if value="${i &lt; n}"><xacro:chain i="${i+1}" parent="l${i}"/></xacro:if>
  </xacro:macro>
  <xacro:chain i="1" parent="base"/>
  <xacro:tool parent="l${n}"/>
</robot>
"""

TOOL = """<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="tool" params="parent">
    <link name="tool0"/>
    <joint name="tool_joint" type="fixed"><parent link="${parent}"/><child link="tool0"/>
      <origin xyz="0 0 0.3"/></joint>
  </xacro:macro>
</robot>
"""


def make_package(root: Path) -> Path:
    """A ROS package ``my_arm`` with a xacro arm, a macro file, a YAML file and a glob include."""
    package = root / "my_arm"
    (package / "urdf" / "extras").mkdir(parents=True)
    (package / "config").mkdir()
    (package / "package.xml").write_text("<package><name>my_arm</name></package>")
    (package / "urdf" / "link.xacro").write_text(LINK_MACRO)
    (package / "urdf" / "extras" / "tool.xacro").write_text(TOOL)
    (package / "config" / "params.yaml").write_text("mass: 2.0\nlength: 0.3\nrange: !degrees 90\n")
    arm = package / "urdf" / "arm.urdf.xacro"
    arm.write_text(ARM)
    return arm


def _stock_expansion(path: Path, tmp_path: Path, mappings: dict[str, str]) -> Path:
    """What stock xacro makes of the (trusted) file, with ament pointed at the package."""
    import xacro
    from xacro import substitution_args

    original = substitution_args._eval_find
    substitution_args._eval_find = lambda pkg: str(path.parent.parent)
    xacro.substitution_args_context["filename"] = str(path)  # what $(dirname) reads
    try:
        doc = xacro.process_file(str(path), mappings=dict(mappings))
    finally:
        substitution_args._eval_find = original
        xacro.substitution_args_context.pop("filename", None)
    out = tmp_path / "stock.urdf"
    out.write_text(doc.toxml())
    return out


@pytest.mark.parametrize("dof", ["3", "5"])
def test_a_xacro_package_expands_as_stock_xacro_does(tmp_path: Path, dof: str) -> None:
    arm = make_package(tmp_path / "ws")
    args = {"dof": dof} if dof != "3" else None
    model = tp.PinocchioModel.from_file(arm, xacro_args=args)
    assert model.description_format == "xacro" and model.nv == int(dof)
    stock = tp.PinocchioModel.from_file(_stock_expansion(arm, tmp_path, args or {}))
    assert model.joint_names == stock.joint_names
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(-1, 1, model.nq)
        np.testing.assert_array_equal(model.mass_matrix(q), stock.mass_matrix(q))
    np.testing.assert_allclose(model.position_limits[1], np.pi / 2)  # !degrees 90 from YAML
    assert model.effort_limits[0] == 50.0  # $(eval 10 * 5)
    assert model.end_effector_frame() == "tool0"  # the glob include


TOP = """<?xml version="1.0"?>
<robot name="top" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="$(find my_arm)/urdf/link.xacro"/>
  <link name="base"/>
  <xacro:arm_link name="l1" mass="2" length="0.3"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""


def test_an_include_from_a_linked_package_needs_its_target_named(tmp_path: Path) -> None:
    # ws/src/my_arm -> ~/repos/my_arm (ROS 1 practice): the include goes through a link out of
    # the folders named, an error that names the folder to pass; with it, the include is read.
    make_package(tmp_path / "repos")
    src = tmp_path / "ws" / "src"
    src.mkdir(parents=True)
    (src / "my_arm").symlink_to(tmp_path / "repos" / "my_arm", target_is_directory=True)
    top = tmp_path / "robot" / "top.urdf.xacro"
    top.parent.mkdir()
    top.write_text(TOP)
    with pytest.raises(tp.UrdfError, match="symbolic link out of") as refused:
        tp.PinocchioModel.from_file(top, package_dirs=[src])
    assert f"--package-dir {tmp_path / 'repos'}" in str(refused.value)
    model = tp.PinocchioModel.from_file(top, package_dirs=[src, tmp_path / "repos"])
    assert list(model.joint_names) == ["j1"]


def test_xacro_arguments_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arm = str(make_package(tmp_path / "ws"))
    assert main(["inspect", "--description", arm, "--xacro-arg", "dof:=4"]) == 0
    assert "nq = 4, nv = 4" in capsys.readouterr().out
    assert main(["verify", "--urdf", arm, "--xacro-arg", "dof:=2", "--samples", "20"]) == 0
    assert "passed" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["verify", "--urdf", arm, "--xacro-arg", "dof=2"])
    assert "NAME:=VALUE" in capsys.readouterr().err


def test_the_viewer_reads_the_same_expansion(tmp_path: Path) -> None:
    from tsmc_pin.viz.visuals import visual_model

    arm = make_package(tmp_path / "ws")
    model = tp.PinocchioModel.from_file(arm, xacro_args={"dof": "4"})
    full, geometry = visual_model(model)
    assert tuple(full.names) == tuple(model.model.names) and geometry.ngeoms == 4


def test_find_uses_the_package_folders_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    make_package(tmp_path / "ws")
    elsewhere = tmp_path / "elsewhere.urdf.xacro"  # not inside the package: $(find) must look
    elsewhere.write_text(
        '<robot name="e" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:include filename="$(find my_arm)/urdf/link.xacro"/><link name="base"/>'
        '<xacro:arm_link name="l1" mass="1" length="0.2"/><joint name="j1" type="continuous">'
        '<parent link="base"/><child link="l1"/></joint></robot>'
    )
    with pytest.raises(tp.UrdfError, match=r"\$\(find my_arm\): no package") as raised:
        tp.PinocchioModel.from_file(elsewhere)
    assert "--package-dir" in raised.value.reason
    assert tp.PinocchioModel.from_file(elsewhere, [tmp_path / "ws"]).nv == 1
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    assert tp.PinocchioModel.from_file(elsewhere).nv == 1
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    share = tmp_path / "install" / "share"
    share.mkdir(parents=True)
    (share / "my_arm").symlink_to(tmp_path / "ws" / "my_arm")  # colcon installs link into src
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    assert tp.PinocchioModel.from_file(elsewhere).nv == 1


def _xacro(tmp_path: Path, body: str, name: str = "evil.urdf.xacro") -> Path:
    path = tmp_path / "pkg" / name
    path.parent.mkdir(exist_ok=True)
    path.write_text(
        f'<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><link name="base"/>{body}'
        "</robot>"
    )
    return path


SECRET = "s3cr3t-in-a-file-outside"

#: Files and expressions stock xacro 2.1 accepts and tsmc_pin refuses: case -> (body, reason).
HOSTILE = {
    # python.vars and python.type reach object.__subclasses__(), hence code execution
    "subclasses": (
        "<link name=\"${len(python.vars(python.type)['__subclasses__'](python.int.mro()[1]))}\"/>",
        "holds a string with '__'",
    ),
    "vars_by_key": ("<link name=\"${python['vars']}\"/>", "'vars' is not available"),
    "vars_by_dict": ("<link name=\"${dict(python)['vars']}\"/>", "vars"),
    "class_attribute": ('<link name="${int.mro()}"/>', "attribute 'mro' of a type"),
    "frame": ('<link name="${(x for x in [1]).gi_frame}"/>', "attribute 'gi_frame'"),
    "format_spec": ("<link name=\"${'x'.format}\"/>", "attribute 'format' of a str"),
    "dunder_name": ('<link name="${__import__}"/>', "names starting with '_'"),
    # $(eval) runs Python's eval with the real built-ins: open() reads files
    "eval_open": (
        '<xacro:property name="o" value="${\'open\' + python.str(python.tuple([0, 0]))[0] '
        "+ '&quot;SECRET&quot;' + python.str(python.tuple([0, 0]))[-1] + '.read' "
        '+ python.str(python.tuple())}"/><link name="$(eval ${o})"/>',
        "name 'open' is not defined",
    ),
    "walrus": ('<link name="${(y := 1)}"/>', "uses NamedExpr"),
    # files outside the allowed folders
    "include_outside": ('<xacro:include filename="SECRET"/>', "is outside the description's"),
    "include_glob": ('<xacro:include filename="OUTSIDE/*"/>', "include pattern"),
    "yaml_outside": ("<link name=\"${xacro.load_yaml('SECRET')}\"/>", "is outside"),
    "env": ('<link name="$(env HOME)"/>', r"\$\(env HOME\): tsmc_pin does not read"),
    # work without end
    "pow": ('<link name="${10**10**10}"/>', "is too large"),
    "repeat": ("<link name=\"${'a' * 10**9}\"/>", "is too long"),
    "range": ('<link name="${len(list(range(10**9)))}"/>', "a range of 1000000000"),
    "nested": (
        '<link name="${len([i for i in range(10**6) for j in range(10**6)])}"/>',
        "more than 1000000 steps",
    ),
    "lambda_recursion": (
        '<link name="${(lambda f, n: f(f, n))(lambda f, n: 1 if n == 0 else '
        'f(f, n - 1) + f(f, n - 1), 60)}"/>',
        "more than 1000000 steps",
    ),
    "macro_recursion": (
        '<xacro:macro name="m" params=""><xacro:m/></xacro:macro><xacro:m/>',
        "recurse without end",
    ),
    "macro_explosion": (
        '<xacro:macro name="m" params="n"><xacro:if value="${n > 0}"><xacro:m n="${n-1}"/>'
        '<xacro:m n="${n-1}"/></xacro:if></xacro:macro><xacro:m n="40"/>',
        "more than 10000 macro calls",
    ),
    # xacro's own failures, in one line
    "fatal": ("<link name=\"${xacro.fatal('my own failure')}\"/>", "xacro: my own failure"),
    "syntax": ('<link name="${1 +}"/>', "invalid syntax"),
    "undefined": ('<link name="${nothing}"/>', "name 'nothing' is not defined"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_xacro_is_refused_in_one_line(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "outside" / "secret.txt"
    secret.parent.mkdir()
    secret.write_text(SECRET)
    body, reason = HOSTILE[case]
    body = body.replace("SECRET", str(secret)).replace("OUTSIDE", str(secret.parent))
    path = _xacro(tmp_path, body)
    with pytest.raises(tp.UrdfError) as raised:
        tp.PinocchioModel.from_file(path)
    import re

    assert re.search(reason, raised.value.reason), raised.value.reason
    assert "\n" not in raised.value.reason and SECRET not in raised.value.reason
    assert main(["inspect", "--urdf", str(path)]) == 2  # cannot be read at all
    captured = capsys.readouterr()
    assert captured.err.startswith("tsmc-pin: error: ") and SECRET not in captured.err


def test_an_included_file_is_checked_like_a_urdf(tmp_path: Path) -> None:
    inner = tmp_path / "pkg" / "inner.xacro"
    inner.parent.mkdir()
    inner.write_text('<!DOCTYPE r [<!ENTITY e "x">]><robot>&e;</robot>')
    path = _xacro(tmp_path, '<xacro:include filename="inner.xacro"/>')
    with pytest.raises(tp.UrdfError, match="declares a DOCTYPE or entities"):
        tp.PinocchioModel.from_file(path)
    # the expansion itself goes through the URDF checks
    negative = _xacro(
        tmp_path,
        '<xacro:property name="m" value="${-2 * 1.5}"/><link name="l1"><inertial>'
        '<mass value="${m}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
        '</inertial></link><joint name="j1" type="continuous"><parent link="base"/>'
        '<child link="l1"/></joint>',
        "negative.urdf.xacro",
    )
    with pytest.raises(tp.UrdfError, match=r"<mass value=\"-3.0\"> of link 'l1' is negative"):
        tp.PinocchioModel.from_file(negative)


def test_optenv_gives_its_default_and_stock_xacro_is_restored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import xacro
    from xacro import substitution_args

    monkeypatch.setenv("TSMC_TEST_SECRET", SECRET)
    path = _xacro(
        tmp_path,
        '<link name="l1"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" '
        'iyz="0" izz="1"/></inertial></link><joint name="j$(optenv TSMC_TEST_SECRET 1)" '
        'type="continuous"><parent link="base"/><child link="l1"/></joint>',
    )
    before = (xacro.safe_eval, xacro.parse, substitution_args._eval, dict(xacro._global_symbols))
    assert tp.PinocchioModel.from_file(path).joint_names == ("j1",)
    after = (xacro.safe_eval, xacro.parse, substitution_args._eval, dict(xacro._global_symbols))
    assert before == after and "type" in xacro._global_symbols["python"]


def test_expansions_in_threads_do_not_mix(tmp_path: Path) -> None:
    arm = make_package(tmp_path / "ws")
    found: dict[str, int] = {}

    def load(dof: str) -> None:
        found[dof] = tp.PinocchioModel.from_file(arm, xacro_args={"dof": dof}).nv

    threads = [threading.Thread(target=load, args=(str(n),)) for n in (2, 3, 4, 5, 6)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert found == {str(n): n for n in (2, 3, 4, 5, 6)}


def _rtb_xacro() -> Path | None:
    spec = importlib.util.find_spec("rtbdata")
    if spec is None or spec.origin is None:
        return None
    folder = Path(spec.origin).parent / "xacro"
    return folder if folder.is_dir() else None


TROSSEN = ["px100", "rx150", "wx250s", "vx300s"]


@pytest.mark.parametrize("name", TROSSEN)
def test_real_xacro_arms_load_with_their_mimic_grippers(name: str) -> None:
    root = _rtb_xacro()
    if root is None:
        missing("rtb-data is not installed")
    path = root / "trossen_descriptions" / "urdf" / f"{name}.urdf.xacro"
    model = tp.PinocchioModel.from_file(path, [root])
    assert model.mimic is not None  # the gripper's second finger follows the first
    report = tp.verify(path, package_dirs=[root], samples=20)
    assert report.passed, [(c.name, c.error, c.tolerance) for c in report.checks if not c.passed]


def test_kuka_xacros_with_placeholder_inertials_load_and_warn(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = _rtb_xacro()
    if root is None:
        missing("rtb-data is not installed")
    kuka = root / "kuka_description"
    packages = tmp_path / "packages"  # rtb-data's folders are not named like the packages
    packages.mkdir()
    for folder in kuka.glob("kuka_*"):
        (packages / f"{folder.name}_support").symlink_to(folder)
    (packages / "kuka_resources").symlink_to(kuka / "kuka_resources")
    import logging

    with caplog.at_level(logging.WARNING, logger="tsmc_pin"):
        model = tp.PinocchioModel.from_file(
            kuka / "kuka_kr16" / "urdf" / "kr16_2.xacro", [packages]
        )
    assert model.nv == 6
    assert "look like placeholder values" in caplog.text
    with pytest.raises(tp.UrdfError, match=r"xacro: name 'deg' is not defined"):
        # an old file: <property> without the xacro: prefix, which xacro 2 ignores
        tp.PinocchioModel.from_file(kuka / "kuka_kr210" / "urdf" / "kr210l150.xacro", [packages])

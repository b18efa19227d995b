"""Red-team round three: the session's new features (reference kinds, xacro, MJCF, lockstep
sweeps, ode3, locked joints in sweeps) fed odd numbers and hostile files. Each case asserts
what the user sees: one line naming what is wrong, exit 2, before any work."""

from __future__ import annotations

from pathlib import Path

import pytest

from tsmc_pin.cli import main

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROOT / "urdf/examples/demo_arm_description/urdf/panda_like.urdf"
TARGET = ["0.8", "0.3", "-0.5", "-1.5", "0.6", "1.2", "-0.4"]
POINTS = "0 -0.3 0 -2.2 0 2 0.8; 0.5 0.1 0.1 -2 0 2.1 1.2"


def _refused(argv: list[str], capfd) -> str:
    """The one error line of a command that must exit 2 (hint lines aside)."""
    assert main(argv) == 2
    err = capfd.readouterr().err.strip().splitlines()
    lines = [line for line in err if not line.startswith("hint:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("tsmc-pin: error: "), lines
    assert "Traceback" not in "\n".join(err) and "Warning" not in "\n".join(err)
    return lines[0]


# Reference parameters at the edges of the floats.


def test_an_end_time_of_1e308_is_refused_as_too_long(capfd):
    # was: internal error, OverflowError: cannot convert float infinity to integer (exit 1)
    line = _refused(
        [
            "simulate",
            "--urdf",
            str(PANDA),
            "--reference",
            "point-to-point",
            "--target",
            *TARGET,
            "--end-time",
            "1e308",
        ],
        capfd,
    )
    assert "the reference's duration = '1e+308 s'" in line
    assert "20000000 steps" in line


@pytest.mark.parametrize("jerk", ["1e-300", "1e-12"])
def test_waypoints_with_a_jerk_limit_ruckig_cannot_use_are_refused(jerk, capfd):
    # was: internal error RuckigError with Ruckig's whole input, or
    # "ValueError: -101 is not a valid Result" (exit 1)
    line = _refused(
        [
            "simulate",
            "--urdf",
            str(PANDA),
            "--reference",
            "waypoints",
            "--points",
            POINTS,
            "--max-jerk",
            jerk,
        ],
        capfd,
    )
    assert "a state Ruckig can reach" in line
    assert "inp.current_position" not in line


@pytest.mark.parametrize("option", ["--max-velocity", "--max-acceleration", "--max-jerk"])
def test_limits_of_1e308_are_refused_naming_the_option(option, capfd):
    # was: a raw "RuntimeWarning: overflow encountered in divide" and a refusal of
    # "acceleration = [inf ...]", an option nobody gave; or a RuckigError (exit 1)
    line = _refused(
        [
            "simulate",
            "--urdf",
            str(PANDA),
            "--reference",
            "waypoints",
            "--points",
            POINTS,
            option,
            "1e308",
        ],
        capfd,
    )
    assert f"{option} = 1e+308 is not allowed" in line
    assert "1e+09" in line


def test_joint_limits_from_python_refuse_a_huge_velocity():
    import tsmc_pin as tp

    model = tp.PinocchioModel.from_urdf(PANDA)
    with pytest.raises(tp.ParameterError, match="velocity = 1e\\+308"):
        tp.JointLimits.from_model(model, velocity=1e308)


# xacro expressions that build huge values from small text (each was 0.4 to 3 GB of memory and
# 2 to 30 s, or minutes of CPU for factorial(10**7); ten times the numbers exhaust memory).

XACRO = """<?xml version="1.0"?>
<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="p" value="{expression}"/>
  <link name="base"><visual><geometry><box size="1 1 1"/></geometry>
    <material name="m${{p}}"/></visual></link>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""


def _xacro(tmp_path: Path, expression: str) -> Path:
    path = tmp_path / "arm.urdf.xacro"
    path.write_text(XACRO.format(expression=expression.replace('"', "&quot;")))
    return path


@pytest.mark.parametrize(
    ("expression", "message"),
    [
        ("${'x'.center(10**9)}", "a string of 1000000000 characters is too long"),
        ("${'x'.rjust(10**9)}", "a string of 1000000000 characters is too long"),
        ("${'0'.zfill(10**9)}", "a string of 1000000000 characters is too long"),
        ("${('a'*10**6).replace('a', 'a'*100)}", "a string of 100000000 characters"),
        ("${'%*s' % (10**9, 'x')}", "characters is too long"),
        ("${'%.1000000000f' % 1.0}", "characters is too long"),
        (
            "${(lambda f: f(f, 'a', 40))(lambda f, s, n: s if n == 0 else f(f, s+s, n-1))}",
            "a sequence of 16777216 items is too long",
        ),
        ("${factorial(10**7) % 7}", "factorial(10000000,) is too large"),
        ("${math.comb(10**6, 5*10**5)}", "comb(1000000, 500000) is too large"),
        ("${python.str([[0]*10**4]*10**4)}", "characters is too long"),
        ("${[[0]*10**4]*10**4}", "a value of more than 10000000 items is too long"),
        ("${python.sum([[0]*10**4]*10**4, [])}", "a sequence of 100000000 items is too long"),
    ],
)
def test_xacro_expressions_that_would_exhaust_memory_are_refused(
    tmp_path, capfd, expression, message
):
    line = _refused(["inspect", "--urdf", str(_xacro(tmp_path, expression))], capfd)
    assert "xacro: " in line and message in line, line


def test_the_bounded_xacro_functions_give_what_stock_xacro_gives(tmp_path):
    import xacro
    from lxml import etree

    from tsmc_pin.descriptions.xacro_files import expand_xacro

    expression = (
        "${python.sum([1.5, 2.5])}_${factorial(5)}_${'%5.2f' % 3.14159}_${'ab'.center(6)}_"
        "${','.join(['a', 'b'])}_${'a-b'.replace('-', '+')}_${python.sum([[1], [2]], [])}_"
        "${python.str((1, 'x'))}_${comb(5, 2)}_${'%s-%d' % ('a', 3)}"
    )
    path = _xacro(tmp_path, expression)
    ours = etree.fromstring(expand_xacro(path.resolve(), path.read_text()).encode())
    stock = etree.fromstring(xacro.process_file(str(path)).toxml().encode())
    name = ours.find("link/visual/material").get("name")
    assert name == stock.find("link/visual/material").get("name")
    assert name == "m4.0_120_ 3.14_  ab  _a,b_a+b_[1, 2]_(1, 'x')_10_a-3"


# MJCF files whose few bytes make MuJoCo compile for minutes.

MJCF = """<mujoco model="m">
  {assets}
  <worldbody>
    <body name="l1"><joint name="j1" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
      {inside}
    </body>
  </worldbody>
  <actuator><motor joint="j1" ctrlrange="-1 1"/></actuator>
</mujoco>
"""
NESTED = (
    '<replicate count="1000" euler="0 0 1"><replicate count="1000" offset="0.1 0 0">'
    '<body><geom type="sphere" size="0.01"/></body></replicate></replicate>'
)


@pytest.mark.parametrize(
    ("inside", "message"),
    [
        # was: 432 s and 14.8 GB of memory in MuJoCo's compiler, deaf to SIGTERM
        (NESTED, "makes more than 10000 elements"),
        (
            '<replicate count="30000" offset="0.001 0 0"><geom type="sphere" size="0.01"/>'
            "</replicate>",
            "<replicate count='30000'> makes more than 10000 elements",
        ),
        (
            '<replicate count="1e400"><geom type="sphere" size="0.01"/></replicate>',
            "makes more than 10000 elements",
        ),
        (
            '<flexcomp type="grid" count="100 100 100" spacing=".1 .1 .1" name="f"/>',
            "<flexcomp count='100 100 100'> makes more than 10000 elements",
        ),
    ],
)
def test_mjcf_elements_that_multiply_are_bounded_before_mujoco(tmp_path, capfd, inside, message):
    pytest.importorskip("mujoco")
    path = tmp_path / "arm.xml"
    path.write_text(MJCF.format(assets="", inside=inside))
    line = _refused(["simulate", "--urdf", str(path)], capfd)
    assert message in line, line


def test_a_small_replicate_still_loads(tmp_path):
    pytest.importorskip("mujoco")
    import tsmc_pin as tp

    path = tmp_path / "arm.xml"
    inside = '<replicate count="10" offset="0.01 0 0"><geom type="sphere" size="0.01"/></replicate>'
    path.write_text(MJCF.format(assets="", inside=inside))
    model = tp.PinocchioModel.from_file(path)
    assert model.nv == 1


def test_one_mjcf_file_included_a_thousand_times_is_refused_quickly(tmp_path, capfd):
    # was: 1000 copies inlined, each insert walking the siblings (204 s for 200 copies)
    pytest.importorskip("mujoco")
    (tmp_path / "big.xml").write_text("<mujoco>" + "<default/>" * 1000 + "</mujoco>")
    includes = '<include file="big.xml"/>' * 999
    path = tmp_path / "arm.xml"
    path.write_text(MJCF.format(assets=includes, inside=""))
    line = _refused(["simulate", "--urdf", str(path)], capfd)
    assert "the MJCF file and its includes hold more than 200000 elements" in line


def test_an_f_string_width_in_a_xacro_expression_is_bounded():
    from tsmc_pin.descriptions import xacro_files

    runtime = xacro_files._Runtime(xacro_files._Budget(), (dict,))
    symbols = {"a": "x", "b": 3.14159}
    assert xacro_files.guarded_eval("f'{a!r:>6}|{b:.2f}|{a}'", symbols, runtime) == "   'x'|3.14|x"
    with pytest.raises(xacro_files.XacroRefused, match="1000000001 characters is too long"):
        xacro_files.guarded_eval("f'{a:>1000000000}'", symbols, runtime)


# Recorded CSV files as spreadsheets and hostile writers make them.

JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
READY = "0,-0.3,0,-2.2,0,2,0.8"


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path, capfd):
    # was: `the header needs exactly one time column 't' (got ['\ufefft', ...])`: Excel's
    # "CSV UTF-8" starts with one
    path = tmp_path / "rec.csv"
    rows = "".join(f"{k * 0.1:.1f},{READY}\n" for k in range(10))
    path.write_text("\ufefft," + ",".join(JOINTS) + "\n" + rows, encoding="utf-8")
    assert (
        main(
            [
                "simulate",
                "--urdf",
                str(PANDA),
                "--reference",
                "file",
                "--path",
                str(path),
                "--duration",
                "0.05",
            ]
        )
        == 0
    )


def test_a_csv_header_of_millions_of_columns_is_refused_at_once(tmp_path, capfd):
    # was: 16.5 s and 980 MB before the refusal, and without a t column the message held
    # the whole header (44 MB on one line)
    path = tmp_path / "wide.csv"
    path.write_text(",".join(f"c{i}" for i in range(1_000_000)) + "\n")
    line = _refused(
        ["simulate", "--urdf", str(PANDA), "--reference", "file", "--path", str(path)], capfd
    )
    assert "line 1 has 1000000 columns, more than the 22 of a model of 7 joints" in line
    assert len(line) < 300


@pytest.mark.parametrize(
    ("option", "value"), [("--linear-speed", "5e-324"), ("--angular-speed", "5e-324")]
)
def test_a_task_space_speed_of_the_smallest_float_is_refused_naming_it(option, value, capfd):
    # was: internal error, OverflowError (5e-324); 1e-300 was refused as `--ik-step = 0.01`
    line = _refused(
        [
            "simulate",
            "--urdf",
            str(PANDA),
            "--reference",
            "task-space",
            "--positions",
            "0.5",
            "0",
            "0.4",
            option,
            value,
        ],
        capfd,
    )
    assert f"{option} = 5e-324 is not allowed: expected at most 200000 IK samples" in line

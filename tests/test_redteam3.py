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

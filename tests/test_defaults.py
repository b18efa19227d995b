"""Defaults for any arm: reference inside the limits, gains that track 2 to 30 DOF, torque
limits, mass scales."""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin
import pytest

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC
from tsmc_pin.references import Sinusoid
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.references import checks as ref_checks
from tsmc_pin.references import limits as ref_limits
from tsmc_pin.scenario import defaults
from tsmc_pin.simulation import simulate
from tsmc_pin.testing import arms

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / arms.PACKAGE / "urdf"


def chain(dof: int) -> tp.PinocchioModel:
    return tp.PinocchioModel(pin.buildModelFromXML(arms.serial_chain_urdf(dof)))


@pytest.fixture(scope="module")
def panda() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(PACKAGE / "panda_like.urdf")


@pytest.fixture(scope="module")
def ur() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(PACKAGE / "ur_like.urdf")


def test_joint_kinds(ur: tp.PinocchioModel) -> None:
    scara = tp.PinocchioModel.from_urdf(EXAMPLES / "scara_like" / "scara_like.urdf")
    assert ref_limits.joint_kinds(ur) == ("revolute",) * 4 + ("continuous",) * 2
    assert ref_limits.joint_kinds(scara) == ("revolute", "revolute", "prismatic", "revolute")
    assert ref_limits.joint_kinds(tp.PaperModel()) == ("continuous",) * 3  # no limits known


def test_default_reference_stays_inside_the_limits(panda: tp.PinocchioModel) -> None:
    ref = ref_arm.default_reference(panda)
    assert ref.size == panda.nv
    lower, upper = panda.position_limits
    t = np.linspace(0, 30, 30001)
    x, v, _ = ref.sample(t)
    assert np.all(x >= lower) and np.all(x <= upper)
    # Centred: the middle of the swing is the middle of the range.
    np.testing.assert_allclose((x.max(0) + x.min(0)) / 2, (lower + upper) / 2, atol=1e-3)
    # Each joint moves differently: distinct frequencies and phases.
    assert len(np.unique(np.round(ref.omega, 9))) == panda.nv
    assert len(np.unique(np.round(ref.phase, 9))) == panda.nv
    # Within half the URDF speed limits.
    assert np.all(np.abs(v).max(0) <= 0.5 * ref_limits.velocity_limits(panda) + 1e-12)
    assert ref_checks.reference_limit_violations(panda, ref, 30.0) == []


def test_default_reference_of_continuous_and_prismatic_joints(ur: tp.PinocchioModel) -> None:
    ref = ref_arm.default_reference(ur)
    np.testing.assert_allclose(ref.amplitude[4:], ref_arm.CONTINUOUS_AMPLITUDE)
    np.testing.assert_allclose(ref.offset[4:], 0.0)
    scara = tp.PinocchioModel.from_urdf(EXAMPLES / "scara_like" / "scara_like.urdf")
    quill = ref_arm.default_reference(scara)
    assert quill.offset[2] == pytest.approx(0.1)
    assert quill.amplitude[2] == pytest.approx(0.03)  # 0.3 of the 0.1 m half-range


def test_long_chains_swing_each_joint_less() -> None:
    ref = ref_arm.default_reference(chain(30))
    assert np.abs(ref.amplitude).sum() == pytest.approx(ref_arm.MAX_TOTAL_SWING)
    short = ref_arm.default_reference(chain(2))
    # Limits +-2.6 rad: 0.3 of the half-range, under the 0.8 rad cap.
    np.testing.assert_allclose(short.amplitude, ref_arm.AMPLITUDE_FRACTION * 2.6)


def test_default_reference_slows_down_for_speed_limits(
    panda: tp.PinocchioModel, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="tsmc_pin.references"):
        fast = ref_arm.default_reference(panda, omega=20.0)
    peak = np.abs(fast.amplitude * fast.omega)
    np.testing.assert_allclose(peak, 0.5 * ref_limits.velocity_limits(panda))
    assert "speed limits" in caplog.text
    with pytest.raises(tp.ParameterError, match="omega"):
        ref_arm.default_reference(panda, omega=0.0)


def test_reference_outside_the_limits_is_refused_or_clipped(
    panda: tp.PinocchioModel, caplog: pytest.LogCaptureFixture
) -> None:
    # panda_joint4 lives in [-3.0718, -0.0698]: a swing about 0 leaves it.
    ref = Sinusoid(offset=np.full(7, 0.0), amplitude=0.5, omega=1.0)
    with pytest.raises(tp.ParameterError, match="panda_joint4") as err:
        ref_checks.check_reference_limits(panda, ref, 5.0)
    assert "clip" in err.value.hint
    assert "panda_joint6" in err.value.hint  # [-0.0175, 3.7525] is left too
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.references"):
        clipped = ref_checks.check_reference_limits(panda, ref, 5.0, mode="clip")
    assert "panda_joint4" in caplog.text
    assert isinstance(clipped, Sinusoid)
    assert ref_checks.reference_limit_violations(panda, clipped, 10.0) == []
    lower, upper = panda.position_limits
    # The part of the swing [-0.5, 0.5] inside [-3.0718, -0.0698].
    assert clipped.offset[3] - abs(clipped.amplitude[3]) == pytest.approx(-0.5)
    assert clipped.offset[3] + abs(clipped.amplitude[3]) == pytest.approx(upper[3])
    assert clipped.offset[5] - abs(clipped.amplitude[5]) == pytest.approx(lower[5])
    np.testing.assert_array_equal(clipped.amplitude[[0, 1, 2, 4, 6]], 0.5)  # untouched
    # A reference that fits comes back unchanged.
    inside = ref_arm.default_reference(panda)
    assert ref_checks.check_reference_limits(panda, inside, 5.0) is inside
    with pytest.raises(tp.ParameterError, match="mode"):
        ref_checks.check_reference_limits(panda, inside, 5.0, mode="wrap")


def test_any_callable_reference_is_saturated(panda: tp.PinocchioModel) -> None:
    def ramp(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.full(7, -1.0 + t), np.ones(7), np.zeros(7)

    clipped = ref_checks.check_reference_limits(panda, ramp, 4.0, mode="clip", dt=1e-2)
    assert ref_checks.reference_limit_violations(panda, clipped, 4.0, dt=1e-2) == []
    x, v, _ = clipped(3.0)
    _, upper = panda.position_limits
    assert x[3] == pytest.approx(upper[3]) and v[3] == 0.0
    assert x[0] == pytest.approx(2.0) and v[0] == 1.0


def test_torque_limits_from_urdf(panda: tp.PinocchioModel) -> None:
    np.testing.assert_array_equal(defaults.torque_limits_from_urdf(panda), [87] * 4 + [12] * 3)
    with pytest.raises(tp.ModelError, match="joint1, joint2, joint3"):
        defaults.torque_limits_from_urdf(tp.PaperModel())


def test_torque_demand_is_checked_against_the_efforts(panda: tp.PinocchioModel) -> None:
    ref = ref_arm.default_reference(panda)
    demand = ref_checks.check_reference_torques(panda, ref, 5.0)
    assert np.all(demand.ratio < 1) and demand.ratio.max() > 0.1
    q = panda.configuration(ref(1.0)[0])
    at_rest = np.abs(panda.gravity(q))
    assert np.all(demand.peak >= at_rest * 0.5)
    with pytest.raises(tp.ParameterError, match="torque of joint") as err:
        ref_checks.check_reference_torques(panda, ref, 5.0, torque_limits=1.0)
    assert "needs" in err.value.hint and "panda_joint2" in err.value.hint


def test_mass_scales(panda: tp.PinocchioModel) -> None:
    n = len(panda.body_names)
    np.testing.assert_array_equal(defaults.mass_scales(panda, 1.1), [1.1] * n)
    np.testing.assert_array_equal(defaults.mass_scales(panda, "0.9"), [0.9] * n)
    per_link = [1.0, 1.1, 0.9, 1.0, 1.2, 0.8, 1.05]
    np.testing.assert_array_equal(defaults.mass_scales(panda, per_link), per_link)
    np.testing.assert_array_equal(
        defaults.mass_scales(panda, ",".join(map(str, per_link))), per_link
    )
    by_name = defaults.mass_scales(panda, {"panda_link3": 1.2})
    assert by_name[2] == 1.2 and by_name.sum() == pytest.approx(n + 0.2)
    random = defaults.mass_scales(panda, "10%", seed=4)
    assert np.all(np.abs(random - 1) <= 0.1) and len(np.unique(random)) == n
    np.testing.assert_array_equal(random, defaults.mass_scales(panda, "±10%", seed=4))
    assert not np.array_equal(random, defaults.mass_scales(panda, "+-10%", seed=5))
    for bad, match in [
        ("150%", "percentage"),
        ("heavy", "factor"),
        (0.0, "> 0"),
        ([1.0, 2.0], "7 numbers"),
        ({"elbow": 1.1}, "links of the model"),
    ]:
        with pytest.raises(tp.ParameterError, match=match):
            defaults.mass_scales(panda, bad)


def test_default_gains_are_valid_tsmc_gains(panda: tp.PinocchioModel) -> None:
    gains = defaults.default_gains(panda)
    assert set(gains) == {"beta", "gamma", "k1", "k2", "rho"}
    controller = TSMC(panda, **gains)
    assert controller.k1[0] == gains["k1"]
    gains["k1"] = -1.0  # a copy: the defaults stay
    assert defaults.default_gains()["k1"] == defaults.DEFAULT_GAINS["k1"]


@pytest.mark.parametrize("dof", [2, 3, 7, 15, 30])
def test_default_gains_track_serial_chains(dof: int) -> None:
    model = chain(dof)
    ref = ref_arm.default_reference(model)
    result = simulate(model, TSMC(model, **defaults.default_gains(model)), ref, 3.0)
    assert result.max_abs_error_final().max() < 1e-3


def test_paper_gains_track_worse_under_the_zero_order_hold() -> None:
    """The reason for the defaults: at a 1 ms hold, the paper's gains leave ~10x the error."""
    model = chain(7)
    ref = ref_arm.default_reference(model)
    ours = simulate(model, TSMC(model, **defaults.DEFAULT_GAINS), ref, 3.0)
    paper = simulate(model, TSMC(model, **defaults.PAPER_GAINS), ref, 3.0)
    assert paper.max_abs_error_final().max() > 1e-3
    assert paper.max_abs_error_final().max() > 4 * ours.max_abs_error_final().max()


def test_a_joint_without_range_is_held_with_a_warning(
    tmp_path, caplog: pytest.LogCaptureFixture
) -> None:
    text = arms.planar_2dof_urdf().replace(
        'lower="-2.8" upper="2.8" effort="30"', 'lower="0" upper="0" effort="30"'
    )
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    model = tp.PinocchioModel.from_urdf(path)
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.references"):
        ref = ref_arm.default_reference(model)
    assert ref.amplitude[1] == 0.0 and ref.amplitude[0] > 0
    assert "joint2 has no range" in caplog.text


@pytest.mark.parametrize("dof", [2, 30])
def test_without_the_hold_any_gains_track_any_chain(dof: int) -> None:
    """Continuous control (re-evaluated at every RK4 stage): the law linearizes exactly, so
    even the paper's low gains track 2 and 30 joints alike, to integration accuracy."""
    model = chain(dof)
    ref = ref_arm.default_reference(model)
    result = simulate(model, TSMC(model, **defaults.PAPER_GAINS), ref, 3.0, control="continuous")
    assert result.max_abs_error_final().max() < 1e-6

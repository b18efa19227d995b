"""Result: shapes, metrics, summary, save/load round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tsmc_pin import PAPER_URDF, PinocchioModel
from tsmc_pin.controllers import TSMC, ComputedTorque
from tsmc_pin.errors import InputError, OutputError, ParameterError
from tsmc_pin.fileio import to_jsonable
from tsmc_pin.references import PAPER_REFERENCE
from tsmc_pin.result import Result
from tsmc_pin.simulation import simulate


@pytest.fixture(scope="module")
def result():
    arm = PinocchioModel.from_urdf(PAPER_URDF)
    return simulate(
        arm.with_mass_scale(1.1),
        TSMC(arm),
        PAPER_REFERENCE,
        1.0,
        q0=0.0,
        v0=0.0,
        noise=1e-4,
        seed=0,
    )


def test_metrics_follow_from_the_arrays(result):
    dt = np.diff(result.t)[:, None]
    trapezoid = np.sum(0.5 * (np.abs(result.e[1:]) + np.abs(result.e[:-1])) * dt, axis=0)
    np.testing.assert_allclose(result.iae(), trapezoid, rtol=1e-12)
    np.testing.assert_allclose(result.e, result.q - result.x_ref, atol=1e-15)
    assert np.all(result.iae() > 0) and result.s is not None
    np.testing.assert_allclose(result.torque_max(), np.max(np.abs(result.tau[:-1]), axis=0))
    tail = result.tau[500:-1]
    np.testing.assert_allclose(
        result.chattering(0.5), np.sum(np.abs(np.diff(tail, axis=0)), axis=0), rtol=1e-12
    )
    assert np.all(result.chattering(0.5) < result.chattering())


def test_summary_is_json_with_every_metric(result):
    summary = result.summary()
    json.dumps(to_jsonable(summary), allow_nan=False)  # strict JSON once NaN -> null
    for key in (
        "iae",
        "ise",
        "rms_error",
        "max_abs_error_final",
        "settling_time",
        "chattering",
        "torque_max",
        "joint_names",
        "nq",
        "nv",
    ):
        assert key in summary
    assert summary["joint_names"] == ["joint1", "joint2", "joint3"]
    assert len(summary["iae"]) == summary["nv"] == 3


def test_save_and_load_round_trip(result, tmp_path):
    path = result.save(tmp_path / "run.npz")
    assert path.exists() and path.with_suffix(".json").exists()
    loaded = Result.load(path)
    for name in ("t", "q", "v", "x", "e", "q_ref", "x_ref", "v_ref", "a_ref", "tau", "s"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    assert loaded.joint_names == result.joint_names
    assert loaded.metadata["controller"]["name"] == "tsmc"
    summary = json.loads(path.with_suffix(".json").read_text())
    assert summary["iae"] == pytest.approx(result.iae().tolist())
    assert not list(tmp_path.glob("*.tmp"))  # written atomically, nothing left behind


def test_save_appends_npz_and_result_without_s(tmp_path):
    arm = PinocchioModel.from_urdf(PAPER_URDF)
    r = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 0.05)
    path = r.save(tmp_path / "ctc")
    assert path.name == "ctc.npz"
    assert Result.load(path).s is None


def test_load_refuses_missing_and_foreign_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        Result.load(tmp_path / "missing.npz")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(InputError, match="not a tsmc_pin result"):
        Result.load(foreign)
    junk = tmp_path / "junk.npz"
    junk.write_text("hello")
    with pytest.raises(InputError):
        Result.load(junk)
    truncated = tmp_path / "truncated.npz"  # what a non-atomic writer leaves when killed
    np.savez(truncated, t=np.zeros(1000), q=np.ones(1000))
    truncated.write_bytes(truncated.read_bytes()[:900])
    with pytest.raises(InputError, match="not a tsmc_pin result"):
        Result.load(truncated)


def test_save_into_a_folder_path_is_refused(result, tmp_path):
    folder = tmp_path / "dir.npz"
    folder.mkdir()
    with pytest.raises(OutputError):
        result.save(folder)


def test_inconsistent_arrays_are_refused(result):
    with pytest.raises(ParameterError):
        Result(
            t=result.t,
            q=result.q,
            v=result.v[:-1],
            x=result.x,
            e=result.e,
            q_ref=result.q_ref,
            x_ref=result.x_ref,
            v_ref=result.v_ref,
            a_ref=result.a_ref,
            tau=result.tau,
        )

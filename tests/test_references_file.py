"""Recorded trajectories from CSV files and saved results, read as untrusted input."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest
from _references import READY, panda

import tsmc_pin as tp
from tsmc_pin.references import build_reference, csv_reference, from_file, result_reference

NAMES = panda().joint_names


def _motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An analytic motion near READY and its exact derivatives."""
    w = 1.0 + 0.2 * np.arange(7)
    q = READY + 0.3 * np.sin(w * t[:, None])
    return q, 0.3 * w * np.cos(w * t[:, None]), -0.3 * w * w * np.sin(w * t[:, None])


def _write(path, header, rows) -> str:
    body = "\n".join(",".join(f"{x:.15g}" for x in row) for row in rows)
    path.write_text(",".join(header) + "\n" + body + "\n")
    return str(path)


@pytest.mark.parametrize(
    ("columns", "tolerance"),
    # (position error, velocity error, acceleration error) between the samples, 20 ms apart.
    [("q", (2e-6, 3e-4, 5e-2)), ("qv", (2e-8, 3e-6, 2e-3)), ("qva", (2e-10, 5e-8, 5e-5))],
)
def test_splines_recover_the_motion_between_the_samples(tmp_path, columns, tolerance) -> None:
    t = np.arange(0.0, 3.0 + 1e-9, 0.02) + 1718000000.0  # a recording's clock: starts at 0
    q, v, a = _motion(t - t[0])
    header, parts = ["time", *NAMES], [t[:, None], q]
    if "v" in columns:
        header += [f"v:{n}" for n in NAMES]
        parts.append(v)
    if "a" in columns:
        header += [f"a:{n}" for n in NAMES]
        parts.append(a)
    path = _write(tmp_path / "run.csv", header, np.hstack(parts))
    reference = csv_reference(path, panda(), smoothing=0.0 if columns == "q" else None)
    assert reference.duration == pytest.approx(3.0)
    inner = np.linspace(0.2, 2.8, 997)  # away from the natural spline's free ends
    got = reference.sample(inner)
    for value, exact, bound in zip(got, _motion(inner), tolerance):
        assert np.abs(value - exact).max() < bound


def test_columns_in_any_order_are_mapped_to_the_model(tmp_path) -> None:
    t = np.arange(0.0, 1.0, 0.05)
    q, _, _ = _motion(t)
    order = [6, 2, 0, 5, 1, 4, 3]
    header = [f"q:{NAMES[j]}" if j % 2 else NAMES[j] for j in order] + ["t"]
    path = _write(tmp_path / "shuffled.csv", header, np.hstack([q[:, order], t[:, None]]))
    reference = csv_reference(path, panda(), smoothing=0.0)
    np.testing.assert_allclose(reference.sample(t)[0], q, atol=1e-12)


def test_smoothing_by_cross_validation_filters_noise(tmp_path, rng) -> None:
    t = np.arange(0.0, 4.0, 0.01)
    q, v, _ = _motion(t)
    noisy = q + rng.normal(0.0, 1e-3, q.shape)
    path = _write(tmp_path / "noisy.csv", ["t", *NAMES], np.hstack([t[:, None], noisy]))
    smooth = csv_reference(path, panda())
    inner = (t > 0.3) & (t < 3.7)
    velocity = smooth.sample(t[inner])[1]
    # Differencing the noisy samples would give errors of 1e-3 / 0.01 = 0.1 rad/s.
    assert np.abs(velocity - v[inner]).max() < 0.05
    assert np.abs(smooth.sample(t[inner])[0] - q[inner]).std() < 1e-3


def test_a_saved_result_replays_its_motion_or_its_reference(tmp_path) -> None:
    model = panda()
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    table = {"kind": "point-to-point", "start": list(READY), "target": list(READY + 0.2)}
    reference = build_reference(model, table)
    result = tp.simulate(model.with_mass_scale(1.1), controller, reference, 1.5, dt=2e-3)
    path = result.save(tmp_path / "run.npz")
    replayed = result_reference(path, model, signal="reference")
    t = np.linspace(0, 1.5, 301)
    for a, b in zip(replayed.sample(t), reference.sample(t)):
        np.testing.assert_allclose(a, b, atol=1e-6)
    state = build_reference(model, {"kind": "file", "path": str(path), "signal": "state"})
    np.testing.assert_allclose(state.sample(result.t)[0], result.x, atol=1e-12)
    np.testing.assert_allclose(state.sample(result.t)[1], result.v, atol=1e-12)
    with pytest.raises(tp.InputError, match="the result has 7 joints, the model 3"):
        result_reference(path, tp.PaperModel("corrected"))


def test_relative_paths_are_relative_to_the_scenario_folder(tmp_path) -> None:
    t = np.arange(0.0, 1.0, 0.05)
    _write(tmp_path / "run.csv", ["t", *NAMES], np.hstack([t[:, None], _motion(t)[0]]))
    reference = build_reference(panda(), {"kind": "file", "path": "run.csv"}, base_dir=tmp_path)
    assert reference.duration == pytest.approx(0.95)


def test_ending_in_motion_is_warned_about(tmp_path, caplog) -> None:
    t = np.arange(0.0, 1.0, 0.05)
    path = _write(tmp_path / "run.csv", ["t", *NAMES], np.hstack([t[:, None], _motion(t)[0]]))
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.references.from_file"):
        csv_reference(path, panda())
    assert "ends moving" in caplog.text


GOOD_HEADER = ",".join(["t", *NAMES])
GOOD_ROW = ",".join(["0", *(f"{x:g}" for x in READY)])


def _rows(count: int = 6, start: float = 0.0) -> list[str]:
    return [",".join([f"{start + 0.1 * k:g}", *(f"{x:g}" for x in READY)]) for k in range(count)]


HOSTILE = {
    "empty": ("", "the file has no header line"),
    "comments only": ("# nothing\n\n", "the file has no header line"),
    "no time column": (",".join(NAMES) + "\n" + GOOD_ROW[2:], "exactly one time column 't'"),
    "two time columns": ("t,time," + ",".join(NAMES) + "\n", "exactly one time column"),
    "duplicate column": (GOOD_HEADER + ",panda_joint1\n", "column 'panda_joint1' appears twice"),
    "q: and bare name": (GOOD_HEADER + ",q:panda_joint1\n", "two columns give q: of joint"),
    "unknown joint": (GOOD_HEADER + ",elbow\n", "'elbow' is not a joint of the model"),
    "missing joint": (
        ",".join(["t", *NAMES[:-1]]) + "\n",
        "no position column for joint panda_joint7",
    ),
    "some velocities": (GOOD_HEADER + ",v:panda_joint1\n", "no v: column for joint panda_joint2"),
    "a without v": (
        GOOD_HEADER + "," + ",".join(f"a:{n}" for n in NAMES) + "\n",
        "a: columns need v:",
    ),
    "short line": (
        GOOD_HEADER + "\n" + GOOD_ROW[:-4] + "\n",
        "line 2 has 7 values, the header names 8",
    ),
    "nan": (GOOD_HEADER + "\n" + GOOD_ROW.replace("-2.2", "nan") + "\n", "'nan' is not a number"),
    "inf": (GOOD_HEADER + "\n" + GOOD_ROW.replace("-2.2", "-inf") + "\n", "'-inf' is not a number"),
    "overflow": (GOOD_HEADER + "\n" + GOOD_ROW.replace("-2.2", "1e999") + "\n", "too large"),
    "underscore": (
        GOOD_HEADER + "\n" + GOOD_ROW.replace("-2.2", "-2_2") + "\n",
        "'-2_2' is not a number",
    ),
    "hex": (
        GOOD_HEADER + "\n" + GOOD_ROW.replace("0,", "0x10,", 1) + "\n",
        "'0x10' is not a number",
    ),
    "word": (
        GOOD_HEADER + "\n" + GOOD_ROW.replace("-2.2", "elbow") + "\n",
        "'elbow' is not a number",
    ),
    "time back": (
        GOOD_HEADER + "\n" + "\n".join(_rows()[:3] + _rows(1)) + "\n",
        "line 5: time 0 s does not increase",
    ),
    "time repeated": (
        GOOD_HEADER + "\n" + "\n".join(_rows(2) + _rows(2, 0.0)[1:]) + "\n",
        "does not increase",
    ),
    "not utf-8": (b"t,\xff\xfe\n", "not UTF-8 text (byte 2)"),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_csv_files_are_refused_in_one_line(tmp_path, case) -> None:
    content, message = HOSTILE[case]
    path = tmp_path / "hostile.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(tp.InputError) as caught:
        csv_reference(path, panda())
    assert message in str(caught.value)
    assert "\n" not in str(caught.value) and str(path) in str(caught.value)


def test_files_that_are_not_regular_or_too_large_are_refused_before_reading(
    tmp_path, monkeypatch
) -> None:
    with pytest.raises(tp.InputError, match="no such file"):
        csv_reference(tmp_path / "missing.csv", panda())
    with pytest.raises(tp.InputError, match="it is a folder"):
        csv_reference(tmp_path, panda())
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(tp.InputError, match="FIFO, not a regular CSV file"):  # no blocking open
        csv_reference(fifo, panda())
    with pytest.raises(tp.InputError, match="device, not a regular CSV file"):
        csv_reference("/dev/zero", panda())
    big = tmp_path / "big.csv"
    big.write_text(GOOD_HEADER + "\n" + "\n".join(_rows(50)) + "\n")
    monkeypatch.setattr(from_file, "MAX_CSV_BYTES", 1000)
    with pytest.raises(tp.InputError, match=r"more than the limit of 1000 bytes for a CSV file"):
        csv_reference(big, panda())
    monkeypatch.setattr(from_file, "MAX_CSV_BYTES", 10**6)
    monkeypatch.setattr(from_file, "MAX_ROWS", 10)
    with pytest.raises(tp.InputError, match="50 samples, more than the limit of 10"):
        csv_reference(big, panda())


def test_samples_outside_the_joint_limits_or_too_few_are_refused(tmp_path) -> None:
    outside = _rows(6)
    outside[3] = outside[3].replace("-2.2", "0.5")  # panda_joint4 is in [-3.07, -0.07]
    path = tmp_path / "outside.csv"
    path.write_text(GOOD_HEADER + "\n" + "\n".join(outside) + "\n")
    with pytest.raises(
        tp.InputError,
        match=r"line 5: panda_joint4 = 0.5 is outside its limits \[-3.0718, -0.0698\]",
    ):
        csv_reference(path, panda())
    path.write_text(GOOD_HEADER + "\n" + "\n".join(_rows(4)) + "\n")
    with pytest.raises(
        tp.InputError, match="4 samples; a reference needs at least 5 from positions"
    ):
        csv_reference(path, panda())


def test_result_files_are_checked_too(tmp_path) -> None:
    with pytest.raises(tp.InputError, match="no such file"):
        result_reference(tmp_path / "none.npz", panda())
    fake = tmp_path / "fake.npz"
    fake.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(tp.InputError, match="not a tsmc_pin result file"):
        result_reference(fake, panda())
    with pytest.raises(tp.ParameterError, match="signal"):
        result_reference(fake, panda(), signal="measured")  # type: ignore[arg-type]
    with pytest.raises(
        tp.ParameterError, match=r"path = .*expected a \.csv file or a result's \.npz"
    ):
        build_reference(panda(), {"kind": "file", "path": str(tmp_path / "run.txt")})
    with pytest.raises(tp.ParameterError, match=r"signal .* nothing for a CSV file"):
        build_reference(panda(), {"kind": "file", "path": "x.csv", "signal": "state"})

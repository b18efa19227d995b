"""Hostile input files: scenario and sweep TOML, result archives (issue 10, items 9, 13, 14, 16).

Every fixture is generated here. A bad file gets one line on stderr and exit 2 before any work,
never a hang, a MemoryError, an internal error (exit 1) or raw library output. The readers are
also fuzzed: seeded mutations of valid files and hypothesis-generated documents; any exception
that is not a :class:`~tsmc_pin.TsmcPinError` is a bug.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.fileio import MAX_TOML_BYTES, read_input, read_toml
from tsmc_pin.result import INFLATION_FLOOR, Result
from tsmc_pin.scenario import ScenarioConfig, load_scenario
from tsmc_pin.sweep import SweepConfig, check_size

REPO = Path(__file__).resolve().parents[1]
TSMC_PIN = [sys.executable, "-m", "tsmc_pin"]
#: What raw library output on stderr looks like: tracebacks, warnings with their source line.
RAW = re.compile(r"Traceback|Warning:|^\s+\S.*\(|^\s{2,}\S", re.MULTILINE)


def _run(
    argv: list[str], cwd: Path, timeout: float = 60, **env: str
) -> subprocess.CompletedProcess:
    """``tsmc-pin argv`` in a subprocess (a hang fails the test through the timeout)."""
    return subprocess.run(
        [*TSMC_PIN, *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env={**os.environ, **env},
    )


def _one_error_line(stderr: str, pattern: str) -> str:
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert lines and lines[0].startswith("tsmc-pin"), stderr
    assert "error: " in lines[0], stderr
    assert all(line.startswith("hint: ") for line in lines[1:]), stderr
    assert "Traceback" not in stderr and "internal error" not in stderr
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def _toml(tmp_path: Path, text: str, name: str = "file.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# 10.9: files that block or exhaust memory.


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--config", "{f}"],
        ["sweep", "--config", "{f}"],
        ["view", "--result", "{f}", "--html", "out.html"],
    ],
    ids=["simulate-config", "sweep-config", "view-result"],
)
def test_a_fifo_is_refused_at_once(argv: list[str], tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    done = _run([a.replace("{f}", str(fifo)) for a in argv], tmp_path, timeout=30)
    assert done.returncode == 2, done.stderr
    _one_error_line(done.stderr, r"pipe: it is a FIFO, not a regular (TOML|result) file")
    assert not (tmp_path / "out.html").exists()


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_a_device_is_refused_without_reading(command: str, tmp_path: Path) -> None:
    done = _run([command, "--config", "/dev/zero"], tmp_path, timeout=30)
    assert done.returncode == 2, done.stderr
    _one_error_line(done.stderr, r"/dev/zero: it is a character device, not a regular TOML")


def test_a_folder_and_a_missing_file_are_named(tmp_path: Path) -> None:
    with pytest.raises(tp.InputError, match="it is a folder, not a regular TOML file"):
        load_scenario(tmp_path)
    with pytest.raises(tp.InputError, match="no such file"):
        SweepConfig.from_toml(tmp_path / "none.toml")
    with pytest.raises(tp.InputError, match="it is a folder, not a regular result file"):
        Result.load(tmp_path)


def test_a_huge_toml_is_refused_before_it_is_read(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with open(big, "wb") as stream:  # 50 MB, sparse: nothing is written or read
        stream.truncate(50_000_000)
    with pytest.raises(tp.InputError, match=r"47.7 MiB, more than the limit of 1 MiB"):
        load_scenario(big)
    done = _run(["sweep", "--config", str(big)], tmp_path)
    assert done.returncode == 2
    _one_error_line(done.stderr, r"more than the limit of 1 MiB for a TOML file")
    # Just below the cap is read (and then judged as TOML).
    near = _toml(tmp_path, "# " + "x" * (MAX_TOML_BYTES - 3) + "\n", "near.toml")
    assert read_toml(near) == {}


def test_read_input_stops_at_the_cap_even_when_the_size_is_not_reported(tmp_path: Path) -> None:
    path = tmp_path / "grows"
    path.write_bytes(b"a" * 100)
    assert read_input(path, what="test file", max_bytes=100) == b"a" * 100
    with pytest.raises(tp.InputError, match="100 bytes, more than the limit of 99 bytes for a"):
        read_input(path, what="test file", max_bytes=99)
    proc = Path("/proc/self/status")  # size 0 in stat, content when read
    if proc.exists():
        with pytest.raises(tp.InputError, match="larger than the limit of 16 bytes"):
            read_input(proc, what="test file", max_bytes=16)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (b"[simulation]\nduration = 1.0\n\xff\xfe", r"not UTF-8 text \(byte 28\)"),
        (b"[simulation\n", r"not valid TOML: .*line 1"),
        (b"[simulation]\nq0 = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deeply"),
        (b"[simulation]\nq0 = " + b"[" * 20 + b"1" + b"]" * 20 + b"\n", "nested 22 levels deep"),
    ],
    ids=["not-utf8", "not-toml", "5000-deep", "22-deep"],
)
def test_unreadable_toml_is_refused(tmp_path: Path, text: bytes, pattern: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(text)
    for reader in (load_scenario, SweepConfig.from_toml):
        with pytest.raises(tp.InputError, match=pattern):
            reader(path)


# Result archives.


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A genuine result file of a short run on the paper arm."""
    folder = tmp_path_factory.mktemp("result")
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    result = tp.simulate(model, tp.ComputedTorque(model), tp.PAPER_REFERENCE, 0.05)
    return result.save(folder / "run.npz")


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _npy(array: Any) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=True)
    return buffer.getvalue()


def _archive(path: Path, members: dict[str, bytes], *, compress: bool = True) -> Path:
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", method) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def _with(saved: Path, tmp_path: Path, **replace: bytes) -> Path:
    members = _members(saved)
    members.update({f"{name}.npy": data for name, data in replace.items()})
    return _archive(tmp_path / "forged.npz", members)


def _header(**fields: Any) -> bytes:
    base = {"format_version": 1, "joint_names": ["joint1", "joint2", "joint3"], "metadata": {}}
    return _npy(np.array(json.dumps({**base, **fields})))


def test_the_genuine_file_loads(saved: Path) -> None:
    result = Result.load(saved)
    assert result.nv == 3 and len(result.t) == 51 and result.joint_names[0] == "joint1"


@pytest.mark.parametrize(
    ("forge", "pattern"),
    [
        (lambda: {"header": _npy(np.array(json.dumps([1, 2])))}, "the header is a JSON list"),
        (lambda: {"header": _header(joint_names=5)}, "joint_names is not a list of names"),
        (lambda: {"header": _header(joint_names=[1, 2, 3])}, "joint_names is not a list"),
        (lambda: {"header": _header(joint_names=["a"])}, "joint_names"),
        (lambda: {"header": _header(metadata=[1])}, "metadata is not an object"),
        (lambda: {"header": _header(format_version=99)}, "format_version 99"),
        (lambda: {"header": _npy(np.array("[" * 100_000))}, "the header is not JSON"),
        (lambda: {"header": _npy(np.zeros(3))}, "the header is a float64 array"),
        (lambda: {"q": _npy(np.zeros((51, 3), dtype=complex))}, "q is a complex128 array"),
        (lambda: {"q": _npy(np.zeros((51, 3), dtype=np.float32))}, "q is a float32 array"),
        (lambda: {"q": _npy(np.zeros(51))}, r"q is a float64 array of shape \(51,\)"),
        (lambda: {"q": _npy(np.array([{"a": 1}] * 3, dtype=object))}, "pickled data"),
        (lambda: {"t": _npy(np.zeros(51))}, "t is not an increasing list of finite times"),
        (lambda: {"t": _npy(np.full(51, np.nan))}, "t is not an increasing list"),
        (lambda: {"q": _npy(np.full((51, 3), np.inf))}, "q is not finite"),
        (lambda: {"v": _npy(np.zeros((50, 3)))}, r"v = \[50 3\] .*an array of shape \(51, ...\)"),
    ],
    ids=lambda value: value if isinstance(value, str) else "",
)
def test_forged_results_are_refused(
    saved: Path, tmp_path: Path, forge: Any, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _with(saved, tmp_path, **forge())
    with pytest.raises(tp.InputError, match=pattern):
        Result.load(path)
    assert main(["view", "--result", str(path), "--html", str(tmp_path / "o.html")]) == 2
    _one_error_line(capsys.readouterr().err, "not a tsmc_pin result file")
    assert not (tmp_path / "o.html").exists()


def test_a_header_claiming_a_huge_shape_is_refused_before_decoding(
    saved: Path, tmp_path: Path
) -> None:
    header = bytearray(_npy(np.zeros((1, 3))))
    text = header.decode("latin-1").replace("(1, 3)", "(1000000000000, 3)")
    path = _with(saved, tmp_path, q=text.encode("latin-1"))
    with pytest.raises(tp.InputError, match=r"q declares 21.8 TiB in a member of \d+ bytes"):
        Result.load(path)


def test_a_decompression_bomb_is_refused_before_inflating(saved: Path, tmp_path: Path) -> None:
    size = INFLATION_FLOOR + (8 << 20)  # 72 MiB of zeros pack into ~70 kB
    rows = size // (8 * 3)
    members = _members(saved)
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            if name != "q.npy":
                archive.writestr(name, data)
        with archive.open("q.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(
                member, {"descr": "<f8", "fortran_order": False, "shape": (rows, 3)}
            )
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                member.write(chunk)
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(tp.InputError, match=r"KiB that inflate to 72 MiB, more than 200 times"):
        Result.load(bomb)


def test_a_zip_claiming_gigabytes_is_refused_by_the_memory_limit(
    saved: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _with(saved, tmp_path)
    data = bytearray(path.read_bytes())
    # Rewrite the uncompressed size of q's central-directory entry to 3 GiB.
    offset = 0
    while (offset := data.find(b"PK\x01\x02", offset)) >= 0:
        length = int.from_bytes(data[offset + 28 : offset + 30], "little")
        if data[offset + 46 : offset + 46 + length] == b"q.npy":
            data[offset + 24 : offset + 28] = (3 << 30).to_bytes(4, "little")
        offset += 4
    forged = tmp_path / "claims.npz"
    forged.write_bytes(bytes(data))
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "2GiB")
    with pytest.raises(tp.ResourceLimitError, match=r"reading .*claims.npz .* more than the limit"):
        Result.load(forged)
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "64GiB")
    with pytest.raises(tp.InputError, match="more than 200 times: a decompression bomb"):
        Result.load(forged)


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        (b"hello", "not a .npz archive"),
        (b"PK\x03\x04" + bytes(100), "not a .npz archive"),
        (b"", "not a .npz archive"),
    ],
)
def test_junk_result_files_are_refused(tmp_path: Path, content: bytes, pattern: str) -> None:
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    with pytest.raises(tp.InputError, match=pattern):
        Result.load(path)


def test_a_result_without_its_arrays_or_header_is_refused(saved: Path, tmp_path: Path) -> None:
    members = _members(saved)
    del members["header.npy"]
    with pytest.raises(tp.InputError, match="no header"):
        Result.load(_archive(tmp_path / "a.npz", members))
    members = _members(saved)
    del members["tau.npy"]
    with pytest.raises(tp.InputError, match=r"missing \['tau'\]"):
        Result.load(_archive(tmp_path / "b.npz", members))
    many = {f"x{i}.npy": b"" for i in range(70)}
    with pytest.raises(tp.InputError, match=r"81 members, more than 64"):
        Result.load(_archive(tmp_path / "c.npz", {**_members(saved), **many}))


# ---------------------------------------------------------------------------------------------
# 10.13: wrong TOML types; unknown keys name the allowed ones.

SCENARIO_TYPES = [
    ("[simulation]\nduration = true\n", r"\[simulation\] duration = True .*\(a boolean is not a"),
    ("[simulation]\ndt = true\n", r"\[simulation\] dt = True .*expected a number"),
    ("[simulation]\ntorque_limits = true\n", r"torque_limits = True .*'urdf', a number"),
    ('[uncertainty]\nnoise = "1e-4"\n', r"noise = '1e-4' .*a number \(not a string\)"),
    ("[uncertainty]\nseed = 1.0\n", r"\[uncertainty\] seed = 1.0 .*an integer"),
    ("[uncertainty]\nseed = true\n", r"\[uncertainty\] seed = True"),
    ("[model]\npackage_dirs = [5, {}]\n", r"package_dirs = \[5, \{\}\] .*list of folders"),
    ("[model]\nurdf = 3\n", r"\[model\] urdf = 3 .*a path"),
    ("[model]\nlocked_joints = { finger = 'open' }\n", r"locked_joints = .*name = number"),
    ("[controller]\nk1 = '35'\n", r"\[controller\] k1 = '35' .*a number or a list"),
    ("[controller]\nk1 = []\n", r"\[controller\] k1 = \[\] .*a number or a list"),
    ("[controller]\nname = 3\n", r"\[controller\] name = 3 .*a string"),
    ("[reference]\nomega = [1, [2]]\n", r"\[reference\] omega = \[1, \[2\]\]"),
    ("[simulation]\ncheck_torques = 1\n", r"check_torques = 1 .*true or false"),
    ("[simulation]\nduration = 1979-05-27\n", r"\[simulation\] duration = datetime"),
    ("[uncertainty]\nmass_scale = [true]\n", r"mass_scale = \[True\] .*a factor"),
    ("simulation = 3\n", r"\[simulation\] = 3 is not allowed: expected a table"),
]


@pytest.mark.parametrize(("text", "pattern"), SCENARIO_TYPES)
def test_scenario_types_are_checked(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(tp.ParameterError, match=pattern):
        load_scenario(_toml(tmp_path, text))


SWEEP_TYPES = [
    ("[sweep]\nsamples = true\n", r"^samples = True .*an integer"),
    ("[sweep]\nsamples = 3e7\n", r"^samples = 30000000.0 .*an integer"),
    ("[sweep]\nname = 5\n", r"^name = 5 .*a string"),
    ("[sweep]\nnominal = 'yes'\n", r"^nominal = 'yes' .*true or false"),
    ("[simulation]\nduration = true\n", r"^duration = True .*a number"),
    ("[simulation]\ntorque_limits = [1, 2]\n", r"^torque_limits = \[1 2\] .*a number"),
    ("[uncertainty]\nnoise = '1e-4'\n", r"^noise = '1e-4' .*not a string"),
    ("[uncertainty]\nmass_scale = [0.9, 1.0, 1.1]\n", r"^mass_scale = .*\[low, high\]"),
    ("[model]\npackage_dirs = 5\n", r"^package_dirs = 5 .*list of folders"),
    ("[model]\nscale_inertia = 0\n", r"^scale_inertia = 0 .*true or false"),
    ("[grid]\nk1 = ['a']\n", r"^grid 'k1' = \['a'\]"),
    ("[gains]\nk1 = true\n", r"^gain 'k1' = True"),
    ("[controller]\nk1 = {}\n", r"^gain 'k1' = \{\}"),
    ("grid = [1]\n", r"^\[grid\] = \[1\] is not allowed: expected a table"),
]


@pytest.mark.parametrize(("text", "pattern"), SWEEP_TYPES)
def test_sweep_types_are_checked(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(tp.ParameterError, match=pattern):
        SweepConfig.from_toml(_toml(tmp_path, text))


@pytest.mark.parametrize(
    ("reader", "text", "pattern"),
    [
        (load_scenario, "[simulation]\ndurration = 1\n", r"\[simulation\] key = 'durration'"),
        (load_scenario, "[simulation]\ndurration = 1\n", r"check_torques, control, dt, duration"),
        (load_scenario, "[controller]\nk3 = 1\n", r"beta, gamma, k, k1, k2, kd, kp, law, name"),
        (load_scenario, "[simulate]\n", r"table = '\[simulate\]' .*\[model\], \[controller\]"),
        (SweepConfig.from_toml, "[sweep]\nsampels = 3\n", r"keep_trajectories, name, nominal"),
        (SweepConfig.from_toml, "[robot]\n", r"\[sweep\], \[model\], .*\[gains\], \[grid\]"),
    ],
)
def test_unknown_keys_name_the_allowed_ones(
    tmp_path: Path, reader: Any, text: str, pattern: str
) -> None:
    with pytest.raises(tp.ParameterError, match=pattern):
        reader(_toml(tmp_path, text))


def test_the_shipped_files_pass_the_schema() -> None:
    for path in sorted((REPO / "examples").glob("*.toml")):
        text = path.read_text()
        reader = SweepConfig.from_toml if "[sweep]" in text else load_scenario
        assert reader(path) is not None, path


def test_the_api_refuses_booleans_and_strings_too(paper_pinocchio: tp.PinocchioModel) -> None:
    controller = tp.ComputedTorque(paper_pinocchio)
    for kwargs in ({"duration": True}, {"duration": "1"}, {"dt": True}, {"noise": "1e-4"}):
        args = {"duration": 0.01, **kwargs}
        with pytest.raises(tp.ParameterError):
            tp.simulate(paper_pinocchio, controller, tp.PAPER_REFERENCE, **args)
    with pytest.raises(tp.ParameterError, match="torque_limits"):
        tp.simulate(paper_pinocchio, controller, tp.PAPER_REFERENCE, 0.01, torque_limits=True)
    with pytest.raises(tp.ParameterError, match="package_dirs"):
        ScenarioConfig(package_dirs=[5])  # type: ignore[list-item]
    for bad in ({"duration": True}, {"noise": "1e-4"}, {"torque_limits": True}, {"q0": ["a"]}):
        with pytest.raises(tp.ParameterError):
            SweepConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(tp.ParameterError, match="grid 'k1'"):
        SweepConfig(grid={"k1": [True, 2.0]})


# ---------------------------------------------------------------------------------------------
# 10.14: bad input exits 2 with one line, before any work.


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("[simulation]\nq0 = [[1, 2], [3]]\n", r"\[simulation\] q0 = \[\[1, 2\], \[3\]\]"),
        ('[simulation]\ntorque_limits = [1, "a", 3]\n', r"torque_limits = \[1, 'a', 3\]"),
        ("[simulation]\ntorque_limits = {}\n", r"torque_limits = \{\} is not allowed"),
        ("[model]\npackage_dirs = 5\n", r"package_dirs = 5 is not allowed"),
        ("[simulation]\nduration = 1e300\n", r"at most 20000000 steps"),
        ("[simulation]\nq0 = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("[simulation]\ntorque_limits = 0\n", r"torque_limits = 0 is not allowed: expected > 0"),
        ("[uncertainty]\nnoise = 1e300\n", r"noise = 1e\+300 is not allowed: expected \[0, 1\]"),
    ],
    ids=["ragged", "mixed", "table", "dirs", "1e300", "deep", "zero-limit", "noise"],
)
def test_bad_scenarios_exit_2_in_one_line(
    tmp_path: Path, text: str, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _toml(tmp_path, text)
    status = main(["simulate", "--config", str(path), "--json", str(tmp_path / "m.json")])
    captured = capsys.readouterr()
    assert status == 2, captured.err
    _one_error_line(captured.err, pattern)
    assert "Simulating" not in captured.out
    assert not (tmp_path / "m.json").exists()


def test_zmq_url_garbage_exits_2_before_simulating(tmp_path: Path) -> None:
    done = _run(["view", "--zmq-url", "garbage"], tmp_path)
    assert done.returncode == 2
    _one_error_line(done.stderr, r"--zmq-url: 'garbage' is not a ZeroMQ address")
    assert "Simulating" not in done.stdout


@pytest.mark.parametrize(
    ("url", "ok"),
    [
        ("tcp://127.0.0.1:6000", True),
        ("tcp://localhost:6000", True),
        ("tcp://[::1]:6000", True),
        ("ipc:///tmp/meshcat", True),
        ("tcp://127.0.0.1:0", False),
        ("tcp://127.0.0.1:70000", False),
        ("tcp://127.0.0.1", False),
        ("http://127.0.0.1:6000", False),
        ("tcp://a b:1", False),
        ("", False),
    ],
)
def test_zmq_address_syntax(url: str, ok: bool) -> None:
    import argparse

    from tsmc_pin.cli.view import zmq_address

    if ok:
        assert zmq_address(url) == url
    else:
        with pytest.raises(argparse.ArgumentTypeError):
            zmq_address(url)


def _renamed_paper_urdf(tmp_path: Path, **names: str) -> Path:
    text = Path(tp.PAPER_URDF).read_text(encoding="utf-8")
    for old, new in names.items():
        text = text.replace(f'"{old}"', f'"{new}"')
    path = tmp_path / "renamed.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_mathtext_joint_name_is_drawn_as_text_and_json_is_written(tmp_path: Path) -> None:
    urdf = _renamed_paper_urdf(tmp_path, joint1=r"$\undefinedmacro{x}$", joint2="$a$ $$ \\")
    argv = ["simulate", "--urdf", str(urdf), "--duration", "0.05"]
    argv += ["--plots", str(tmp_path / "figs"), "--json", str(tmp_path / "m.json")]
    done = _run(argv, tmp_path)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "error.png",
        "sliding.png",
        "torque.png",
        "tracking.png",
    ]
    summary = json.loads((tmp_path / "m.json").read_text())
    assert summary["joint_names"][0] == r"$\undefinedmacro{x}$"
    assert not RAW.search(done.stderr), done.stderr


def test_a_sweep_name_with_mathtext_plots(tmp_path: Path) -> None:
    # A name is a file name too (no backslash): a double superscript is as bad for mathtext.
    config = SweepConfig(name="$x^^2$", samples=2, duration=0.02)
    result = tp.run_sweep(config, workers=1)
    written = result.save(tmp_path / "out")
    assert "iae_histogram.png" in {p.name for p in written}


# ---------------------------------------------------------------------------------------------
# 10.16: the CLI prints only its own one-line messages.


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["--noise", "1e300"], r"noise = 1e\+300 is not allowed: expected \[0, 1\]"),
        (["--torque-limit", "0"], r"--torque-limit = 0.0 is not allowed: expected > 0"),
        (["--torque-limit", "1", "0", "1"], r"--torque-limit = \[1. 0. 1.\] is not allowed"),
        (["--control", "continuous", "--noise", "2"], r"noise = 2.0 is not allowed"),
    ],
)
def test_expected_conditions_are_checks_not_warnings(
    tmp_path: Path, argv: list[str], pattern: str
) -> None:
    done = _run(["simulate", "--duration", "0.05", *argv], tmp_path)
    assert done.returncode == 2
    _one_error_line(done.stderr, pattern)
    assert "RuntimeWarning" not in done.stderr and not RAW.search(done.stderr), done.stderr


def test_a_complex_result_is_refused_without_complex_warning(saved: Path, tmp_path: Path) -> None:
    members = _members(saved)
    for name in ("q", "q_ref", "x", "v"):
        data = np.lib.format.read_array(io.BytesIO(members[f"{name}.npy"]))
        members[f"{name}.npy"] = _npy(data.astype(complex) + 1j)
    path = _archive(tmp_path / "complex.npz", members)
    done = _run(["view", "--result", str(path), "--html", str(tmp_path / "o.html")], tmp_path)
    assert done.returncode == 2
    _one_error_line(done.stderr, "is a complex128 array")
    assert "ComplexWarning" not in done.stderr


def test_missing_glyphs_are_one_log_line(tmp_path: Path) -> None:
    urdf = _renamed_paper_urdf(tmp_path, joint2="关节二😀", joint3="ジョイント")
    argv = ["simulate", "--urdf", str(urdf), "--duration", "0.05", "--plots", str(tmp_path)]
    done = _run(argv, tmp_path)
    assert done.returncode == 0
    # The progress bar shows when the run is slow (a loaded machine): it is not a warning.
    lines = [
        line
        for line in done.stderr.splitlines()
        if line.strip() and not line.startswith("simulating:")
    ]
    assert len(lines) == 1, done.stderr
    assert re.fullmatch(
        r"WARNING tsmc_pin.plots: [5-9] characters of the joint names or the title have no glyph "
        r"in the font and are drawn as boxes in the figures",
        lines[0],
    ), done.stderr


_NATIVE = r"""
import logging, os, sys, warnings
import numpy as np
from tsmc_pin.cli._stderr import CurrentStderr, native_stderr_to_log, warnings_to_log
logging.basicConfig(level=logging.{level}, stream=CurrentStderr(),
                    format="%(levelname)s %(name)s: %(message)s")
with native_stderr_to_log(), warnings_to_log():
    os.write(2, b"eigen: too many iterations in Jacobi transform.\n")  # as C++ code does
    print("our own line", file=sys.stderr)
    np.array([1.0]) / np.array([0.0])  # numpy's RuntimeWarning, with its source line
    warnings.warn("a\nmulti-line\nwarning", UserWarning)
print("after", file=sys.stderr)
os.write(2, b"native after\n")
"""


@pytest.mark.parametrize("level", ["WARNING", "DEBUG"])
def test_native_stderr_and_warnings_become_log_lines(tmp_path: Path, level: str) -> None:
    done = subprocess.run(
        [sys.executable, "-c", _NATIVE.replace("{level}", level)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    expected = [
        "our own line",
        "WARNING py.warnings: RuntimeWarning: divide by zero encountered in divide",
        "WARNING py.warnings: UserWarning: a multi-line warning",
    ]
    if level == "DEBUG":
        expected.append(
            "DEBUG tsmc_pin.native: native stderr: eigen: too many iterations in Jacobi transform."
        )
    assert lines == [*expected, "after", "native after"], done.stderr


# ---------------------------------------------------------------------------------------------
# Fuzzing: any exception that is not a TsmcPinError is a bug.

_SCENARIO_KEYS = {
    "model": ["urdf", "package_dirs", "locked_joints"],
    "controller": ["name", "law", "k1", "beta", "gamma", "kp"],
    "reference": ["offset", "amplitude", "omega", "phase", "limits"],
    "simulation": [
        "duration",
        "dt",
        "integrator",
        "control",
        "torque_limits",
        "q0",
        "check_torques",
    ],
    "uncertainty": ["mass_scale", "noise", "seed"],
    "sweep": ["name", "samples", "seed", "nominal"],
    "grid": ["k1", "rho", "kp"],
    "gains": ["k2", "gamma"],
}
_SCALARS = st.one_of(
    st.booleans(),
    st.integers(-(2**64), 2**64),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e-3, 0.5, 1.5, 35.0, 1e300, -1.0]),
    st.text(max_size=8),
    st.sampled_from(["urdf", "10%", "clip", "rk4", "tsmc", "ctc", "derived", "continuous"]),
    st.datetimes(),
)
_VALUES = st.recursive(
    _SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)
_DOCUMENTS = st.dictionaries(
    st.sampled_from([*_SCENARIO_KEYS, "robot"]),
    st.one_of(
        st.dictionaries(
            st.sampled_from(sorted({k for keys in _SCENARIO_KEYS.values() for k in keys} | {"x"})),
            _VALUES,
            max_size=4,
        ),
        _SCALARS,
    ),
    max_size=4,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(document=_DOCUMENTS)
def test_fuzz_scenario_and_sweep_documents(document: dict[str, Any]) -> None:
    for build in (
        lambda: ScenarioConfig.from_dict(document).build(),
        lambda: check_size(SweepConfig.from_dict(document), 1),
    ):
        try:
            build()
        except tp.TsmcPinError:
            pass


def _mutations(data: bytes, seed: int, count: int) -> list[bytes]:
    """Seeded byte-level mutations: flips, deletions, insertions, truncations, duplications."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        buffer = bytearray(data)
        for _ in range(int(rng.integers(1, 6))):
            kind = int(rng.integers(5))
            at = int(rng.integers(len(buffer) + 1))
            if kind == 0 and buffer:
                buffer[min(at, len(buffer) - 1)] = int(rng.integers(256))
            elif kind == 1:
                del buffer[at : at + int(rng.integers(1, 16))]
            elif kind == 2:
                buffer[at:at] = bytes(rng.choice(list(b"[]{}=\"'.,#\n-+e0123456789tfx"), 4))
            elif kind == 3:
                del buffer[at:]
            else:
                buffer[at:at] = buffer[max(0, at - 32) : at]
        out.append(bytes(buffer))
    return out


@pytest.mark.parametrize(
    "example", ["panda_like_gripper.toml", "paper_monte_carlo.toml", "paper_gain_grid.toml"]
)
def test_fuzz_mutated_example_files(example: str, tmp_path: Path) -> None:
    source = (REPO / "examples" / example).read_bytes()
    is_sweep = b"[sweep]" in source
    path = tmp_path / example  # relative paths stay relative to the examples' copies
    for text in _mutations(source, seed=len(example), count=60):
        path.write_bytes(text)
        try:
            if is_sweep:
                SweepConfig.from_toml(path)
            else:
                load_scenario(path)
        except tp.TsmcPinError:
            pass


def test_fuzz_mutated_result_files(saved: Path, tmp_path: Path) -> None:
    source = saved.read_bytes()
    path = tmp_path / "mutated.npz"
    accepted = 0
    for text in _mutations(source, seed=10, count=150):
        path.write_bytes(text)
        try:
            Result.load(path)
            accepted += 1
        except tp.TsmcPinError:
            pass
    assert accepted < 150  # the mutations do break files


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(["t", "q", "v", "e", "tau", "header"]),
    dtype=st.sampled_from(["<f8", ">f8", "<i8", "<U3", "|b1", "<c16", "<f4", "|O"]),
    shape=st.lists(st.integers(0, 60), max_size=3).map(tuple),
)
def test_fuzz_result_members(saved: Path, name: str, dtype: str, shape: tuple[int, ...]) -> None:
    import tempfile

    array = np.zeros(shape, dtype=dtype)
    with tempfile.TemporaryDirectory() as folder:
        path = _with(saved, Path(folder), **{name: _npy(array)})
        try:
            Result.load(path)
        except tp.TsmcPinError:
            pass


def test_csv_tables_are_read_through_the_safe_reader(tmp_path: Path) -> None:
    from tsmc_pin.sweep import read_csv

    good = tmp_path / "runs.csv"
    good.write_text("run,iae\n0,0.5\n1,0.25\n")
    assert read_csv(good) == [{"run": 0, "iae": 0.5}, {"run": 1, "iae": 0.25}]
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(tp.InputError, match="it is a FIFO, not a regular CSV file"):
        read_csv(fifo)
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b'run,iae\n0,"' + b"x" * 200_000 + b'"\n')  # beyond csv's field limit
    with pytest.raises(tp.InputError, match="not a CSV table of runs"):
        read_csv(bad)
    bad.write_bytes(b"run,iae\n0,\xff\n")
    with pytest.raises(tp.InputError, match="not a CSV table of runs"):
        read_csv(bad)
    # Rows of the wrong length, a quote left open, a column twice: refused, nothing dropped
    # (they were a TypeError, or a value lost without a word).
    for text, reason in [
        ("a,b\n1\n", r"line 2: 1 values for 2 columns"),
        ("a,b\n1,2,3\n", r"line 2: 3 values for 2 columns"),
        ('a,b\n"1\n', r"not a CSV table of runs \(.*\)"),
        ("a,a\n1,2\n", r"the column 'a' twice"),
    ]:
        bad.write_text(text)
        with pytest.raises(tp.InputError, match=reason):
            read_csv(bad)
    bad.write_bytes(b"\xef\xbb\xbfrun,iae\n1_0,2\n")  # a BOM; 1_0 is text, not 10
    assert read_csv(bad) == [{"run": "1_0", "iae": 2}]
    bad.write_text("a,b\n1,2\n\n3,4\n\n")  # blank lines (a hand-edited file) are no rows
    assert read_csv(bad) == [{"a": 1, "b": 2}, {"a": 3, "b": 4}]


def test_a_reference_whose_acceleration_overflows_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _toml(tmp_path, "[reference]\nomega = 1e308\n[simulation]\nduration = 0.1\n")
    assert main(["simulate", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err, r"Sinusoid amplitude \* omega\^2 = .*a finite peak acceleration")
    assert "RuntimeWarning" not in err

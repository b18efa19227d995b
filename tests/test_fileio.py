"""Atomic output: a failure mid-write leaves neither a partial file nor a temporary file."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin import fileio as tio


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_write_json_is_strict_and_complete(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "report.json"  # parents are created
    data = {"x": np.float64(1.5), "v": np.arange(3), "bad": float("nan"), "ok": np.bool_(True)}
    assert tio.write_json(target, data) == target
    assert json.loads(target.read_text()) == {"x": 1.5, "v": [0, 1, 2], "bad": None, "ok": True}
    assert _leftovers(target.parent) == ["report.json"]


def test_failure_inside_the_block_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError, match="disk on fire"):
        with tio.atomic_open(target, "w") as stream:
            stream.write('{"half": ')
            raise RuntimeError("disk on fire")
    assert _leftovers(tmp_path) == []


def test_failure_keeps_the_previous_file(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    tio.write_json(target, {"version": 1})
    with pytest.raises(TypeError):
        tio.write_json(target, {"version": object()})  # not serializable
    with pytest.raises(KeyboardInterrupt):
        with tio.atomic_open(target, "w") as stream:
            stream.write("{")
            raise KeyboardInterrupt
    assert json.loads(target.read_text()) == {"version": 1}
    assert _leftovers(tmp_path) == ["out.json"]


def test_npz_failure_mid_write_leaves_nothing(tmp_path: Path) -> None:
    class Exploding:
        """An array-like that fails while numpy is writing the archive."""

        def __array__(self, dtype: object = None, copy: object = None) -> np.ndarray:
            raise OSError(28, "No space left on device")

    target = tmp_path / "run.npz"
    with pytest.raises(tp.OutputError, match="No space left on device"):
        tio.save_npz(target, t=np.arange(1000.0), q=Exploding())
    assert _leftovers(tmp_path) == []


def test_an_interrupt_inside_a_member_open_comes_out_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A second Ctrl-C may land between ZipFile.open marking the archive as being written and the
    # member handle existing: numpy's savez then raised "Can't close the ZIP file while there is
    # an open writing handle" in place of the KeyboardInterrupt, and printed a traceback at exit.
    import gc
    import zipfile

    opened = []

    def interrupted(self: object, *args: object) -> None:
        opened.append(args)
        if len(opened) == 2:
            raise KeyboardInterrupt
        original(self, *args)

    original = zipfile._ZipWriteFile.__init__  # type: ignore[attr-defined]
    monkeypatch.setattr(zipfile._ZipWriteFile, "__init__", interrupted)  # type: ignore[attr-defined]
    unraisable: list[object] = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    target = tmp_path / "run.npz"
    with pytest.raises(KeyboardInterrupt):
        tio.save_npz(target, t=np.arange(10.0), q=np.ones((10, 3)))
    gc.collect()
    assert len(opened) == 2 and unraisable == [] and _leftovers(tmp_path) == []


def test_save_npz_keeps_the_name_and_round_trips(tmp_path: Path) -> None:
    target = tmp_path / "run.data"  # numpy.savez would append .npz to a path
    arrays = {"t": np.linspace(0, 1, 11), "q": np.random.default_rng(0).normal(size=(11, 3))}
    assert tio.save_npz(target, **arrays) == target
    with np.load(target) as loaded:
        for name, value in arrays.items():
            np.testing.assert_array_equal(loaded[name], value)
    assert _leftovers(tmp_path) == ["run.data"]


def test_save_figure_writes_png_and_refuses_unknown_suffix(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots()
    axes.plot([0, 1], [1, 0])
    try:
        png = tio.save_figure(figure, tmp_path / "plot.png", dpi=50)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with pytest.raises(tp.OutputError, match="image format") as err:
            tio.save_figure(figure, tmp_path / "plot.unknown")
        assert ".png" in err.value.hint
    finally:
        plt.close(figure)
    assert _leftovers(tmp_path) == ["plot.png"]


def test_save_figure_failure_leaves_nothing(tmp_path: Path) -> None:
    class Figure:
        class canvas:
            @staticmethod
            def get_supported_filetypes() -> dict[str, str]:
                return {"png": "Portable Network Graphics"}

        def savefig(self, stream: object, **kwargs: object) -> None:
            stream.write(b"\x89PNG partial")  # type: ignore[attr-defined]
            raise ValueError("renderer crashed")

    with pytest.raises(ValueError, match="renderer crashed"):
        tio.save_figure(Figure(), tmp_path / "plot.png")
    assert _leftovers(tmp_path) == []


def test_write_text_for_html(tmp_path: Path) -> None:
    page = tio.write_text(tmp_path / "viewer.html", "<html>é</html>")
    assert page.read_text(encoding="utf-8") == "<html>é</html>"


def test_written_files_get_normal_permissions(tmp_path: Path) -> None:
    target = tio.write_json(tmp_path / "report.json", {})
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask


def test_missing_parent_is_created_or_named(tmp_path: Path) -> None:
    target = tmp_path / "new" / "deeper" / "out.json"
    with pytest.raises(tp.OutputError, match="does not exist") as err:
        with tio.atomic_path(target, create_parents=False):
            pass  # pragma: no cover - never reached
    assert err.value.path == str(target)
    assert not (tmp_path / "new").exists()
    with tio.atomic_path(target) as temp:
        temp.write_text("{}")
    assert target.read_text() == "{}"


def test_output_errors_name_the_path(tmp_path: Path) -> None:
    with pytest.raises(tp.OutputError, match="it is a folder"):
        tio.write_json(tmp_path, {})
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(tp.OutputError, match=r"cannot write .*file/out\.json"):
        tio.write_json(blocker / "out.json", {})
    with pytest.raises(tp.OutputError, match="cannot create the folder"):
        tio.write_json(blocker / "sub" / "out.json", {})
    assert isinstance(tp.OutputError("x", "y"), OSError)


def test_unwritable_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Tests run as root, which ignores folder permissions: fake the refusal instead.
    def refuse(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tio.tempfile, "mkstemp", refuse)
    with pytest.raises(tp.OutputError, match="Permission denied") as err:
        tio.write_json(tmp_path / "out.json", {})
    assert err.value.path == str(tmp_path / "out.json")
    assert _leftovers(tmp_path) == []


def test_atomic_open_refuses_reading_modes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs 'w'"):
        with tio.atomic_open(tmp_path / "x", "r"):
            pass  # pragma: no cover - never reached


def test_killed_writer_leaves_no_partial_target(tmp_path: Path) -> None:
    # A process killed (SIGKILL, no cleanup at all) in the middle of writing leaves at most a
    # hidden temporary file, never a truncated target.
    target = tmp_path / "big.npz"
    script = textwrap.dedent(
        f"""
        import os, sys
        from tsmc_pin.fileio import atomic_open
        with atomic_open({str(target)!r}, "wb") as stream:
            stream.write(b"x" * 100000)
            stream.flush()
            os.kill(os.getpid(), 9)
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert done.returncode == -9
    assert not target.exists()
    names = _leftovers(tmp_path)
    assert len(names) == 1 and names[0].startswith(".big.npz.") and names[0].endswith(".tmp")

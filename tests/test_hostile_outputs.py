"""Hostile outputs (issue 10, items 4 to 7): names from files in paths and on the terminal,
outputs checked before the work, special and protected files, multi-file outputs as one unit.

Every fixture is made here, in tmp_path. The few cases that need root (a device node made with
mknod, files of another owner) skip without it.
"""

from __future__ import annotations

import json
import os
import stat
import sys
from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin import io as tio
from tsmc_pin.errors import OutputError
from tsmc_pin.sweep import NOMINAL, SweepConfig, SweepResult

ROOT = Path(__file__).resolve().parents[1]
TSMC_PIN = [sys.executable, "-m", "tsmc_pin"]
IS_ROOT = os.geteuid() == 0
OTHER_UID = 54321  # a user that owns nothing on the machine


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------------------------------------
# 10.6 Special, protected and linked files; standard streams.


def test_a_fifo_is_refused_and_stays_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match=r"it is a FIFO \(named pipe\), not a regular file"):
        tio.write_json(fifo, {"x": 1})  # without the check, opening it would block forever
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _files(tmp_path) == ["out.json"]


def test_a_read_only_file_is_refused_even_for_root(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_text('{"old": true}')
    target.chmod(0o444)
    with pytest.raises(OutputError, match=r"it is read-only \(mode 0444\)") as err:
        tio.write_json(target, {"new": True})
    assert "chmod u+w" in (err.value.hint or "")
    assert target.read_text() == '{"old": true}'
    assert stat.S_IMODE(target.stat().st_mode) == 0o444
    assert _files(tmp_path) == ["report.json"]


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o664, 0o755])
def test_replacing_a_file_keeps_its_mode(tmp_path: Path, mode: int) -> None:
    target = tmp_path / "report.json"
    target.write_text("{}")
    target.chmod(mode)
    tio.write_json(target, {"new": 1})
    assert json.loads(target.read_text()) == {"new": 1}
    assert stat.S_IMODE(target.stat().st_mode) == mode
    tp.Result.save(_tiny_result(), tmp_path / "run.npz")
    (tmp_path / "run.npz").chmod(mode)
    tp.Result.save(_tiny_result(), tmp_path / "run.npz")
    assert stat.S_IMODE((tmp_path / "run.npz").stat().st_mode) == mode


@pytest.mark.skipif(not IS_ROOT, reason="only root can give a file to another user")
def test_replacing_a_file_keeps_its_owner(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_text("{}")
    os.chown(target, OTHER_UID, OTHER_UID)
    tio.write_json(target, {"new": 1})
    info = target.stat()
    assert (info.st_uid, info.st_gid) == (OTHER_UID, OTHER_UID)


def test_a_link_to_a_regular_file_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "data" / "report.json"
    real.parent.mkdir()
    real.write_text("{}")
    real.chmod(0o600)
    link = tmp_path / "report.json"
    link.symlink_to(Path("data") / "report.json")
    tio.write_json(link, {"through": True})
    assert link.is_symlink() and os.readlink(link) == os.path.join("data", "report.json")
    assert json.loads(real.read_text()) == {"through": True}
    assert stat.S_IMODE(real.stat().st_mode) == 0o600
    assert _files(tmp_path) == ["data", "report.json"] and _files(real.parent) == ["report.json"]


def test_dangling_links_and_loops_are_refused(tmp_path: Path) -> None:
    dangling = tmp_path / "d.json"
    dangling.symlink_to(tmp_path / "elsewhere" / "x.json")
    with pytest.raises(OutputError, match="which does not exist"):
        tio.write_json(dangling, {})
    assert not (tmp_path / "elsewhere").exists() and dangling.is_symlink()
    loop = tmp_path / "loop.json"
    loop.symlink_to(tmp_path / "loop.json")
    with pytest.raises(OutputError, match="symbolic link that cannot be followed"):
        tio.write_json(loop, {})
    assert _files(tmp_path) == ["d.json", "loop.json"]


@pytest.mark.skipif(not IS_ROOT, reason="making a link owned by another user needs root")
def test_a_link_planted_by_another_user_in_a_sticky_folder_is_not_followed(
    tmp_path: Path,
) -> None:
    shared = tmp_path / "tmp"
    shared.mkdir()
    shared.chmod(0o1777)  # like /tmp
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    planted = shared / "report.json"
    planted.symlink_to(victim)
    os.lchown(planted, OTHER_UID, OTHER_UID)
    with pytest.raises(OutputError, match=r"owned by another user .* it is not followed"):
        tio.write_json(planted, {"x": 1})
    assert victim.read_text() == "precious"
    own = shared / "mine.json"  # a link of our own in the same folder is followed
    own.symlink_to(victim)
    tio.write_json(own, {"x": 1})
    assert json.loads(victim.read_text()) == {"x": 1}


# ---------------------------------------------------------------------------------------------
# 10.7 Multi-file outputs are one unit.


def _tiny_result() -> tp.Result:
    t = np.linspace(0.0, 0.01, 3)
    z = np.zeros((3, 2))
    return tp.Result(t, z, z, z, z, z, z, z, z, z, s=z, joint_names=("a", "b"))


def _pair(folder: Path) -> tuple[Path, Path, tuple[bytes, bytes]]:
    npz, sidecar = tp.Result.files(folder / "run.npz")
    _tiny_result().save(npz)
    return npz, sidecar, (npz.read_bytes(), sidecar.read_bytes())


def _other_result() -> tp.Result:
    base = _tiny_result()
    return tp.Result(
        **{n: getattr(base, n) + 1.0 for n in tp.result.ARRAYS}, joint_names=("a", "b")
    )


def test_a_sidecar_that_cannot_be_written_keeps_the_old_pair(tmp_path: Path) -> None:
    npz, sidecar, old = _pair(tmp_path)
    sidecar.chmod(0o444)
    with pytest.raises(OutputError, match=r"run\.json: it is read-only"):
        _other_result().save(npz)
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_a_sidecar_write_that_fails_midway_keeps_the_old_pair(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    npz, sidecar, old = _pair(tmp_path)

    def disk_full(self: Path, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", disk_full)  # the sidecar is the second file
    with pytest.raises(OutputError, match=r"run\.json: No space left on device"):
        _other_result().save(npz)
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]  # no temporary file either


def test_a_rename_that_fails_rolls_the_unit_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    npz, sidecar, old = _pair(tmp_path)
    real_replace = os.replace
    calls: list[str] = []

    def second_fails(src: object, dst: object) -> None:
        calls.append(os.fspath(dst))  # type: ignore[arg-type]
        if len(calls) == 2:  # the .npz is published, the .json rename fails
            raise OSError(5, "Input/output error", os.fspath(src))  # type: ignore[arg-type]
        real_replace(src, dst)  # type: ignore[arg-type]

    monkeypatch.setattr(tio.os, "replace", second_fails)
    with pytest.raises(OutputError, match="Input/output error"):
        _other_result().save(npz)
    monkeypatch.undo()
    assert (npz.read_bytes(), sidecar.read_bytes()) == old  # the .npz was put back
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_a_new_pair_that_fails_leaves_no_half(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_full(self: Path, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(OutputError):
        _tiny_result().save(tmp_path / "run.npz")
    assert _files(tmp_path) == []


def test_deferred_interrupts_deliver_ctrl_c_when_the_block_ends() -> None:
    import signal

    reached = []
    with pytest.raises(KeyboardInterrupt):
        with tio.deferred_interrupts():
            signal.raise_signal(signal.SIGINT)  # Ctrl-C: held back
            reached.append("end of the block")
        reached.append("after the block")  # pragma: no cover - the interrupt comes first
    assert reached == ["end of the block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_ctrl_c_while_the_unit_is_renamed_waits_until_all_are_published(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import signal

    files = [tmp_path / "a.txt", tmp_path / "b.txt"]
    for file in files:
        file.write_text("old")
    real_replace = os.replace

    def interrupted_replace(src: object, dst: object) -> None:
        real_replace(src, dst)  # type: ignore[arg-type]
        signal.raise_signal(signal.SIGINT)  # Ctrl-C right after the first rename

    monkeypatch.setattr(tio.os, "replace", interrupted_replace)
    with pytest.raises(KeyboardInterrupt):
        with tio.atomic_paths(files) as temps:
            for temp in temps:
                temp.write_text("new")
    monkeypatch.undo()
    assert [f.read_text() for f in files] == ["new", "new"]  # both, not one
    assert _files(tmp_path) == ["a.txt", "b.txt"]  # no backup or temporary file left


def test_an_interrupt_while_writing_a_unit_publishes_nothing(tmp_path: Path) -> None:
    npz, sidecar, old = _pair(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with tio.atomic_paths([npz, sidecar]) as (first, _):
            first.write_bytes(b"half")
            raise KeyboardInterrupt
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_figures_are_one_unit_and_a_stale_figure_goes(tmp_path: Path) -> None:
    from tsmc_pin.plots import plot_result

    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    with_s = tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 0.05)
    assert len(plot_result(with_s, tmp_path)) == 4
    without_s = tp.Result(**{n: getattr(with_s, n) for n in tp.result.ARRAYS if n != "s"})
    written = plot_result(without_s, tmp_path)
    assert [p.name for p in written] == ["tracking.png", "error.png", "torque.png"]
    assert _files(tmp_path) == ["error.png", "torque.png", "tracking.png"]  # no old sliding.png


def test_a_joint_name_with_matplotlib_math_is_drawn_as_text(tmp_path: Path) -> None:
    from tsmc_pin.plots import plot_result

    base = _tiny_result()
    names = ("$\\undefinedmacro{x}$", "a$b")
    hostile = tp.Result(**{n: getattr(base, n) for n in tp.result.ARRAYS}, joint_names=names)
    assert len(plot_result(hostile, tmp_path, title="$\\alsobad$")) == 4


def _sweep(config: SweepConfig, rows: int, trajectories: bool = False) -> SweepResult:
    result = SweepResult(config)
    for run in range(rows + 1):
        sample = NOMINAL if run == 0 else run - 1
        row = {
            "run": run,
            "point": 0,
            "sample": sample,
            "status": "ok",
            "iae": 1.0 + run,
            "max_abs_e": 0.1,
        }
        (result.nominal if sample == NOMINAL else result.rows).append(row)
        if trajectories:
            result.trajectories[run] = {"e": np.full(3, float(run))}
    return result


def test_a_sweep_folder_holds_one_sweep(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old = _sweep(SweepConfig(name="old", grid={"k1": (10.0, 20.0)}), 3, trajectories=True)
    old.save(out)
    assert _files(out) == [
        "gain_heatmap.png",
        "iae_histogram.png",
        "nominal.csv",
        "runs.csv",
        "sweep.json",
        "trajectories.npz",
    ]
    (out / "notes.txt").write_text("mine")  # not a file of the sweep: left alone
    new = _sweep(SweepConfig(name="new"), 2)
    written = new.save(out, plots=False)
    assert [p.name for p in written] == ["runs.csv", "nominal.csv", "sweep.json"]
    assert _files(out) == ["nominal.csv", "notes.txt", "runs.csv", "sweep.json"]
    assert json.loads((out / "sweep.json").read_text())["config"]["name"] == "new"


def test_a_sweep_whose_data_cannot_be_written_keeps_the_old_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _sweep(SweepConfig(name="old"), 3).save(out, plots=False)
    before = {name: (out / name).read_bytes() for name in _files(out)}
    (out / "sweep.json").chmod(0o444)
    with pytest.raises(OutputError, match=r"sweep\.json: it is read-only"):
        _sweep(SweepConfig(name="new"), 5).save(out, plots=False)
    assert {name: (out / name).read_bytes() for name in _files(out)} == before


def test_a_figure_that_fails_costs_neither_the_data_nor_leaves_an_old_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    _sweep(SweepConfig(name="old"), 3).save(out)
    assert "iae_histogram.png" in _files(out)

    def broken(self: SweepResult, *args: object) -> None:
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(SweepResult, "_histogram", broken)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        _sweep(SweepConfig(name="new"), 5).save(out)
    assert _files(out) == ["nominal.csv", "runs.csv", "sweep.json"]
    assert json.loads((out / "sweep.json").read_text())["config"]["name"] == "new"


def test_a_sweep_title_with_matplotlib_math_is_drawn_as_text(tmp_path: Path) -> None:
    result = _sweep(SweepConfig(name="$x^$ {$}$", grid={"k1": (1.0, 2.0)}), 4)  # bad mathtext
    names = [p.name for p in result.save(tmp_path / "out")]
    assert names[-2:] == ["iae_histogram.png", "gain_heatmap.png"]


def test_atomic_paths_refuses_the_same_file_twice(tmp_path: Path) -> None:
    link = tmp_path / "b.json"
    link.symlink_to(tmp_path / "a.json")
    (tmp_path / "a.json").write_text("{}")
    with pytest.raises(OutputError, match="the same file would be written twice"):
        with tio.atomic_paths([tmp_path / "a.json", link]):
            pass  # pragma: no cover - refused before
    assert _files(tmp_path) == ["a.json", "b.json"]

"""References from the command line and from scenario and sweep files, and the task-space
errors of a run: `--reference KIND` with its parameters as options (made from the registry),
the refusals before any work, `[reference] kind` in TOML files, the tool arrays of a result
(summary, --json, figures, the viewer's paths) and the tool columns of a sweep's rows."""

from __future__ import annotations

import base64
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from _references import PANDA, READY, panda

import tsmc_pin as tp
import tsmc_pin.simulation
from tsmc_pin import metrics
from tsmc_pin.cli import _reference as cli_reference
from tsmc_pin.cli import main
from tsmc_pin.references import REFERENCES, from_file, registry
from tsmc_pin.references.registry import ParameterSpec, ReferenceSpec
from tsmc_pin.result import Result
from tsmc_pin.scenario import Scenario, load_scenario

TARGET = [0.8, 0.3, -0.5, -1.5, 0.6, 1.2, -0.4]
WAYPOINTS = [
    READY.tolist(),
    [0.5, 0.1, 0.1, -2.0, 0.0, 2.1, 1.2],
    [0.8, 0.3, 0.2, -1.8, 0.0, 2.2, 1.5],
]
#: A short line of the tool (the ready pose puts it at (0.484, 0, 0.413) m).
LINE = [[0.53, 0.05, 0.35]]
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _words(point) -> list[str]:
    return [repr(float(x)) for x in point]


def _json(argv: list[str], capfd) -> dict:
    assert main([*argv, "--json", "-"]) == 0
    return json.loads(capfd.readouterr().out)


def _one_error_line(capfd) -> str:
    err = capfd.readouterr().err.strip().splitlines()
    lines = [line for line in err if not line.startswith("hint:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("tsmc-pin: error: ")
    return lines[0]


# The options, made from the registry.


def test_every_parameter_of_every_kind_is_an_option_named_as_its_key() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    cli_reference.add_reference_arguments(parser)
    flags = {flag for action in parser._actions for flag in action.option_strings}
    for spec in REFERENCES.values():
        for parameter in spec.all_parameters:
            assert "--" + parameter.name.replace("_", "-") in flags
    assert {"--reference", "--target", "--end-time", "--points", "--positions", "--path"} <= flags


def test_a_kind_registered_later_gets_its_options(monkeypatch, capfd) -> None:
    def build(model, values):
        return tp.Constant(READY + values["level"])

    spec = ReferenceSpec(
        "level", "every joint at one level", (ParameterSpec("level", "number", "the level"),), build
    )
    monkeypatch.setitem(registry._REGISTRY, "level", spec)
    report = _json(
        ["simulate", "--urdf", str(PANDA), "--reference", "level", "--level", "0.01",
         "--duration", "0.05"], capfd,
    )  # fmt: skip
    assert report["duration"] == pytest.approx(0.05)
    # and the option is checked by its spec: a level outside the limits is refused
    assert main(["simulate", "--urdf", str(PANDA), "--reference", "level", "--level", "9"]) == 2


def test_one_name_with_two_meanings_is_refused_when_the_options_are_made(monkeypatch) -> None:
    spec = ReferenceSpec(
        "clash", "a", (ParameterSpec("target", "number", "a number this time"),), lambda m, v: None
    )
    monkeypatch.setitem(registry._REGISTRY, "clash", spec)
    with pytest.raises(ValueError, match="'target' means different things"):
        cli_reference.parameters()


@pytest.mark.parametrize(
    ("uses", "expected"),
    [
        ([["0", "1", "2"], ["3", "4", "5"]], [[0, 1, 2], [3, 4, 5]]),
        ([["0 1 2; 3 4 5"]], [[0, 1, 2], [3, 4, 5]]),
        ([["[0,", "1,", "2];", "[3,4,5]"]], [[0, 1, 2], [3, 4, 5]]),
        ([["0 1 2;"], ["-3e-1", "4", "5"]], [[0, 1, 2], [-0.3, 4, 5]]),
    ],
)
def test_points_are_one_per_use_or_separated_by_semicolons(uses, expected) -> None:
    assert cli_reference.points("--points", uses) == expected


@pytest.mark.parametrize("bad", [[["0", "x", "2"]], [["0 1 nan"]], [["1e999 0 0"]], [[";"]]])
def test_points_that_are_not_finite_numbers_are_refused(bad) -> None:
    with pytest.raises(tp.ParameterError, match=r"^--points = "):
        cli_reference.points("--points", bad)


# Round trips: the command line, a scenario file and Python give the same run.


def _python_iae(table: dict, **scenario) -> list[float]:
    run = Scenario(urdf=PANDA, reference=table, torque_check="warn", **scenario).build()
    return run.simulate().iae().tolist()


def test_point_to_point_from_the_command_line_is_the_python_and_the_file_run(
    tmp_path, capfd
) -> None:
    argv = ["simulate", "--urdf", str(PANDA), "--reference", "point-to-point",
            "--start", *_words(READY), "--target", *_words(TARGET), "--profile", "trapezoidal",
            "--end-time", "2"]  # fmt: skip
    report = _json(argv, capfd)
    table = {"kind": "point-to-point", "start": READY.tolist(), "target": TARGET,
             "profile": "trapezoidal", "end_time": 2.0}  # fmt: skip
    assert report["iae"] == _python_iae(table)
    assert report["duration"] == pytest.approx(2.5)  # the move and 0.5 s at rest
    assert report["task_space"] is None
    scenario = tmp_path / "p2p.toml"
    scenario.write_text(
        f'[model]\nurdf = "{PANDA}"\n[reference]\nkind = "point-to-point"\n'
        f'start = {READY.tolist()}\ntarget = {TARGET}\nprofile = "trapezoidal"\nend_time = 2\n'
    )
    assert _json(["simulate", "--config", str(scenario)], capfd)["iae"] == report["iae"]


def test_waypoints_as_repeated_options_or_one_matrix_are_the_same_run(capfd) -> None:
    base = ["simulate", "--urdf", str(PANDA), "--reference", "waypoints"]
    repeated = [word for point in WAYPOINTS for word in ("--points", *_words(point))]
    matrix = ["--points", "; ".join(" ".join(_words(point)) for point in WAYPOINTS)]
    first = _json(base + repeated + ["--stop"], capfd)
    second = _json(base + matrix + ["--stop"], capfd)
    assert first["iae"] == second["iae"]
    expected = _python_iae({"kind": "waypoints", "points": WAYPOINTS, "stop": True})
    assert first["iae"] == expected
    assert _json(base + matrix + ["--no-stop"], capfd)["iae"] != expected


def test_a_recorded_csv_from_the_command_line(tmp_path, capfd) -> None:
    model = panda()
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    q = READY + 0.1 * np.sin(2.0 * t[:, None]) * (1.0 - np.cos(np.pi * t[:, None]))
    lines = ["t," + ",".join(model.joint_names)]
    lines += [",".join(f"{x:.9g}" for x in row) for row in np.column_stack([t, q])]
    path = tmp_path / "rec.csv"
    path.write_text("\n".join(lines) + "\n")
    report = _json(["simulate", "--urdf", str(PANDA), "--reference", "file", "--path",
                    str(path), "--smoothing", "0"], capfd)  # fmt: skip
    assert report["iae"] == _python_iae({"kind": "file", "path": str(path), "smoothing": 0.0})
    assert report["duration"] == pytest.approx(1.5)


def test_view_draws_the_reference_of_the_options(tmp_path, capfd) -> None:
    page = tmp_path / "p2p.html"
    argv = ["view", "--urdf", str(PANDA), "--reference", "point-to-point", "--target",
            *_words(TARGET), "--end-time", "2", "--html", str(page), "--fps", "10"]  # fmt: skip
    assert main(argv) == 0
    assert "point-to-point reference" in capfd.readouterr().out
    assert page.stat().st_size > 10_000


# Refusals: one line naming the option, exit 2, before any simulation.


def _no_run(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the run started before the options were checked")

    monkeypatch.setattr(tsmc_pin.simulation, "simulate", refuse)


@pytest.mark.parametrize(
    ("options", "pattern"),
    [
        (["--reference", "point-to-point"], r"--target = 'missing' .*point-to-point reference"),
        (["--reference", "point-to-point", "--target", "0.1", "0.2"], r"--target = .*7 numbers"),
        (["--target", *map(str, TARGET)], r"--target = .* expected --reference point-to-point"),
        (["--reference", "waypoints", "--target", *map(str, TARGET)],
         r"--target = .* an option of --reference waypoints: --points"),
        (["--reference", "waypoints", "--points", "0 0 0 0 0 0 0"], r"--points = .* at least 2"),
        (["--reference", "waypoints", "--points", "0 0 0 0 0 0 0; 1 x"], r"--points = .*'x'"),
        (["--reference", "point-to-point", "--target", "9", "0", "0", "-2", "0", "2", "0"],
         r"--target of joint panda_joint1 = 9"),
        (["--reference", "point-to-point", "--target", *map(str, TARGET), "--end-time", "0"],
         r"--end-time = 0"),
        (["--reference", "point-to-point", "--target", *map(str, TARGET), "--end-time", "0.01"],
         r"--end-time = 0.01 .* shortest"),
        (["--reference", "task-space", "--positions", "1.5 0 0.5"],
         r"--positions: frame 'panda_tcp' cannot reach target 0"),
        (["--reference", "task-space", "--positions", "0.5 0 0.5", "--orientations",
          "0 0 0; 1 1 1"], r"--orientations = .* one per position"),
        (["--reference", "task-space", "--positions", "0.5 0 0.5", "--frame", "nowhere"],
         r"--frame = 'nowhere'"),
        (["--reference", "file", "--path", "rec.txt"], r"--path = 'rec.txt' .* \.csv"),
        (["--reference", "file", "--path", "rec.csv", "--signal", "state"],
         r"--signal = 'state' .* nothing for a CSV"),
    ],
)  # fmt: skip
def test_bad_reference_options_are_refused_in_one_line(
    options, pattern, tmp_path, monkeypatch, capfd
) -> None:
    (tmp_path / "rec.csv").write_text("t," + ",".join(panda().joint_names) + "\n")
    monkeypatch.chdir(tmp_path)
    _no_run(monkeypatch)
    assert main(["simulate", "--urdf", str(PANDA), *options]) == 2
    assert re.search(pattern, _one_error_line(capfd)), pattern


def test_recorded_files_go_through_the_safe_reader(tmp_path, monkeypatch, capfd) -> None:
    _no_run(monkeypatch)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)  # opening it to read would block without O_NONBLOCK
    assert main(["simulate", "--urdf", str(PANDA), "--reference", "file", "--path", str(fifo)]) == 2
    assert "it is a FIFO, not a regular CSV file" in _one_error_line(capfd)
    result = tmp_path / "run.npz"
    result.write_bytes(b"PK" + b"\0" * 4000)
    monkeypatch.setattr(from_file, "MAX_RESULT_BYTES", 1000)
    argv = ["simulate", "--urdf", str(PANDA), "--reference", "file", "--path", str(result)]
    assert main(argv) == 2
    assert "more than the limit of 1000 bytes for a result file" in _one_error_line(capfd)


def test_reference_options_beside_a_file_are_refused(tmp_path, monkeypatch, capfd) -> None:
    _no_run(monkeypatch)
    scenario = tmp_path / "run.toml"
    scenario.write_text(f'[model]\nurdf = "{PANDA}"\n')
    assert main(["simulate", "--config", str(scenario), "--reference", "constant"]) == 2
    assert "(got --reference)" in _one_error_line(capfd)
    saved = tmp_path / "saved.npz"
    saved.write_bytes(b"")
    assert main(["view", "--urdf", str(PANDA), "--result", str(saved), "--end-time", "1"]) == 2
    assert "--result = " in (line := _one_error_line(capfd)) and "(got --end-time)" in line


# Scenario and sweep files name a kind.


def test_scenario_files_take_paths_relative_to_the_file(tmp_path, monkeypatch) -> None:
    folder = tmp_path / "experiment"
    (folder / "data").mkdir(parents=True)
    model = panda()
    t = np.linspace(0.0, 0.5, 11)
    rows = [",".join(map(str, [ti, *READY])) for ti in t]
    (folder / "data" / "rec.csv").write_text("t," + ",".join(model.joint_names) + "\n"
                                             + "\n".join(rows) + "\n")  # fmt: skip
    scenario = folder / "run.toml"
    scenario.write_text(f'[model]\nurdf = "{PANDA}"\n[reference]\nkind = "file"\n'
                        'path = "data/rec.csv"\n')  # fmt: skip
    monkeypatch.chdir(tmp_path)  # the file's folder, not the working directory, resolves it
    run = load_scenario(scenario, allowed_dirs=[Path(PANDA).parent]).build()
    assert run.reference.duration == pytest.approx(0.5)
    np.testing.assert_allclose(run.reference(0.2)[0], READY, atol=1e-9)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ('kind = "spline"', r"\[reference\] kind = 'spline' .* point-to-point"),
        ('kind = "point-to-point"\ntarget = [0.1]\nspeed = 2',
         r"\[reference\] key = 'speed' .* keys of the point-to-point reference"),
        ('kind = "point-to-point"\ntarget = "far"', r"\[reference\] target = 'far'"),
        ('kind = "waypoints"\npoints = [[0, 0]]', r"\[reference\] points = "),
    ],
)  # fmt: skip
def test_scenario_files_refuse_bad_reference_tables(text, pattern, tmp_path, capfd) -> None:
    scenario = tmp_path / "run.toml"
    scenario.write_text(f'[model]\nurdf = "{PANDA}"\n[reference]\n{text}\n')
    assert main(["simulate", "--config", str(scenario)]) == 2
    assert re.search(pattern, _one_error_line(capfd)), pattern


@pytest.mark.parametrize(
    "name",
    ["panda_like_point_to_point", "panda_like_waypoints", "panda_like_task_space",
     "panda_like_from_csv"],
)  # fmt: skip
def test_the_example_scenario_of_each_kind_builds(name) -> None:
    run = load_scenario(EXAMPLES / f"{name}.toml").build()
    end = run.reference.duration
    assert math.isfinite(end) and run.options.duration == pytest.approx(end + 0.5, abs=1e-3)


def test_a_sweep_file_names_a_kind_and_its_rows_have_the_tool_errors(tmp_path) -> None:
    from tsmc_pin.sweep import SweepConfig, run_sweep
    from tsmc_pin.sweep.runs import base_run

    sweep = tmp_path / "ts.toml"
    sweep.write_text(
        f'[sweep]\nname = "ts"\nsamples = 2\n[model]\nurdf = "{PANDA}"\n'
        "[simulation]\nduration = 1.5\n"
        f'[reference]\nkind = "task-space"\nstart = {READY.tolist()}\npositions = {LINE}\n'
        "linear_speed = 0.3\n"
    )
    config = SweepConfig.from_toml(sweep)
    result = run_sweep(config, workers=1, progress=False)
    nominal = base_run(config).simulate().task_space_summary()
    columns = ("tool_position_iae", "tool_position_max", "tool_orientation_iae",
               "tool_orientation_max")  # fmt: skip
    (row,) = result.nominal
    assert {key: row[key] for key in columns} == {
        key: nominal[key.removeprefix("tool_")] for key in columns
    }
    assert len(result.rows) == 2
    for row in result.rows:  # the mass error moves the tool more than the nominal run
        assert row["tool_position_max"] > 10 * nominal["position_max"] > 0
    with pytest.raises(tp.ParameterError, match=r"offset .* unset with a reference kind"):
        SweepConfig(reference={"kind": "constant"}, offset=0.1)
    with pytest.raises(tp.ParameterError, match=r"\[reference\] key = 'speed'"):
        SweepConfig(reference={"kind": "constant", "speed": 1})


# The task-space errors of a run.


@pytest.fixture(scope="module")
def task_run(tmp_path_factory):
    """A task-space run from the command line: its JSON, printed summary and saved result."""
    folder = tmp_path_factory.mktemp("task")
    argv = ["simulate", "--urdf", str(PANDA), "--reference", "task-space",
            "--start", *_words(READY), "--positions", *_words(LINE[0]),
            "--linear-speed", "0.3", "--mass-scale", "1.05",
            "--json", str(folder / "metrics.json"), "--save", str(folder / "run.npz"),
            "--plots", str(folder / "figures"), "--html", str(folder / "run.html")]  # fmt: skip
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return folder, out.getvalue()


def test_the_tool_errors_are_in_the_json_and_the_printed_summary(task_run) -> None:
    folder, text = task_run
    report = json.loads((folder / "metrics.json").read_text())
    result = Result.load(folder / "run.npz")
    task = report["task_space"]
    assert task == result.task_space_summary()
    assert task["frame"] == "panda_tcp" == result.metadata["task_space"]["frame"]
    # The numbers are those of task_space_error on the saved arrays.
    model = panda()
    reference = tp.build_reference(
        model,
        {"kind": "task-space", "start": READY.tolist(), "positions": LINE, "linear_speed": 0.3},
    )
    error = tp.task_space_error(result, model, reference=reference)
    assert task["position_max"] == pytest.approx(float(np.max(error.position)), rel=1e-12)
    assert task["orientation_max"] == pytest.approx(float(np.max(error.orientation)), rel=1e-12)
    np.testing.assert_allclose(result.tool_ref, error.desired, rtol=0, atol=1e-15)
    iae = metrics.iae(result.t, error.position[:, None])[0]
    assert task["position_iae"] == pytest.approx(iae, rel=1e-12)
    assert 1e-7 < task["position_max"] < 1e-2 and 1e-7 < task["orientation_max"] < 1e-1
    assert "tool panda_tcp" in text
    (line,) = [row for row in text.splitlines() if row.startswith("position ")]
    assert f"{task['position_max']:.3e}" in line


def test_the_figures_of_a_task_space_run_show_the_tool(task_run) -> None:
    folder, _ = task_run
    names = sorted(path.name for path in (folder / "figures").iterdir())
    assert "tool.png" in names and "tool_error.png" in names


def _paths(page: str) -> dict[str, np.ndarray]:
    """The line objects of the replay's paths, by name, as (N, 3) points."""
    found = {}
    for blob in re.findall(r'^"([A-Za-z0-9+/=]+)"', page, flags=re.MULTILINE):
        command = umsgpack.unpackb(base64.b64decode(blob))
        path = command.get("path", "")
        if command.get("type") == "set_object" and "/tsmc_pin/paths/" in path:
            array = command["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
            found[path.rsplit("/", 1)[1]] = np.frombuffer(array.data, np.float32).reshape(-1, 3)
    return found


def test_the_replay_draws_the_desired_and_the_actual_tool_paths(task_run) -> None:
    folder, _ = task_run
    result = Result.load(folder / "run.npz")
    paths = _paths((folder / "run.html").read_text())
    assert set(paths) == {"actual", "desired"}
    for name, recorded in (("actual", result.tool), ("desired", result.tool_ref)):
        np.testing.assert_allclose(paths[name][0], recorded[0], atol=1e-6)
        np.testing.assert_allclose(paths[name][-1], recorded[-1], atol=1e-6)
    assert np.linalg.norm(paths["desired"][-1] - LINE[0]) < 1e-6  # the target itself


def test_view_of_a_saved_task_space_run_draws_its_tool_paths(task_run, tmp_path) -> None:
    folder, _ = task_run
    result = Result.load(folder / "run.npz")
    page = tmp_path / "again.html"
    argv = ["view", "--urdf", str(PANDA), "--result", str(folder / "run.npz"), "--html", str(page)]
    assert main(argv) == 0
    paths = _paths(page.read_text())
    np.testing.assert_allclose(paths["desired"][-1], result.tool_ref[-1], atol=1e-6)
    np.testing.assert_allclose(paths["actual"][-1], result.tool[-1], atol=1e-6)


def test_the_paths_are_those_of_the_reference_frame_not_the_end_effector(tmp_path) -> None:
    model = panda()
    table = {"kind": "task-space", "start": READY.tolist(), "positions": [[0.45, 0.05, 0.55]],
             "frame": "panda_link7", "orientation": "free", "linear_speed": 0.3}  # fmt: skip
    result = Scenario(urdf=PANDA, reference=table).build(model).simulate()
    assert result.task_frame == "panda_link7"
    assert result.task_space_summary()["orientation_max"] is None  # free
    export = tp.export_result_html(result, model, tmp_path / "r.html", fps=10)
    paths = _paths(export.path.read_text())
    np.testing.assert_allclose(paths["desired"][-1], [0.45, 0.05, 0.55], atol=1e-6)
    tcp = tp.references.task_space.frame_path(model, result.q_ref[-1:], "panda_tcp")[0][0]
    assert np.linalg.norm(paths["desired"][-1] - tcp) > 0.05


def test_a_joint_reference_keeps_the_end_effector_paths(tmp_path) -> None:
    result = Scenario(urdf=PANDA, duration=0.2).build(panda()).simulate()
    assert result.tool is None and result.summary()["task_space"] is None
    paths = _paths(tp.export_result_html(result, panda(), tmp_path / "j.html", fps=10)
                   .path.read_text())  # fmt: skip
    tip = tp.references.task_space.frame_path(panda(), result.q[:1])[0][0]
    np.testing.assert_allclose(paths["actual"][0], tip, atol=1e-6)


class _Exploding(tp.Controller):
    """A torque that turns NaN after 100 steps."""

    name = "exploding"

    def __init__(self, model):
        super().__init__(model)
        self.calls = 0

    def _torque(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        return np.full(self.model.nv, np.nan if self.calls > 100 else 0.0)


def test_the_tool_arrays_survive_a_clipped_reference_and_a_divergence() -> None:
    model = panda()
    reference = tp.build_reference(
        model,
        {"kind": "task-space", "start": READY.tolist(), "positions": LINE, "linear_speed": 0.3},
    )
    lower, upper = model.position_limits
    clipped = reference.clipped(lower, upper)  # what limits = "clip" makes of it
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    result = tp.simulate(model, controller, clipped, 0.3)
    assert result.task_frame == "panda_tcp"
    np.testing.assert_allclose(result.tool_ref, reference.tool_path(result.t)[0], atol=1e-15)
    with pytest.raises(tp.SimulationDiverged) as caught:
        tp.simulate(model, _Exploding(model), reference, 0.3)
    partial = caught.value.result
    assert partial is not None and partial.tool.shape == (len(partial.t), 3)
    assert np.all(np.isfinite(partial.tool_error[:, 0]))


def test_results_with_some_tool_arrays_or_bad_ones_are_refused(task_run, tmp_path) -> None:
    folder, _ = task_run
    result = Result.load(folder / "run.npz")
    import dataclasses

    with pytest.raises(tp.ParameterError, match="tool arrays"):
        dataclasses.replace(result, tool_error=None)
    with pytest.raises(tp.ParameterError, match="tool_ref"):
        dataclasses.replace(result, tool_ref=result.tool_ref[:, :2])
    # A file whose tool path is not finite is refused when loaded.
    bad = dataclasses.replace(result, tool=np.full_like(result.tool, np.nan))
    bad.save(tmp_path / "bad.npz")
    with pytest.raises(tp.InputError, match="tool is not finite"):
        Result.load(tmp_path / "bad.npz")

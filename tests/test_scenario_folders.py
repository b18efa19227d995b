"""The paths a scenario or sweep file names lie in the folders the user chose, or are refused
unread (tsmc_pin.scenario.folders)."""

from __future__ import annotations

import os
import re
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.errors import ParameterError
from tsmc_pin.scenario import ScenarioConfig, load_scenario
from tsmc_pin.sweep import SweepConfig

_opened: list[str] | None = None


def _audit(event: str, args: tuple[object, ...]) -> None:
    if _opened is not None and event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        _opened.append(os.fsdecode(args[0]))


sys.addaudithook(_audit)  # inert unless a test collects (audit hooks cannot be removed)


@pytest.fixture
def opened() -> Iterator[list[str]]:
    """Every file opened in this process while the test runs."""
    global _opened
    _opened = []
    try:
        yield _opened
    finally:
        _opened = None


@pytest.fixture
def secret(tmp_path: Path) -> Path:
    """A file outside the project, with a first line worth stealing."""
    outside = tmp_path / "private"
    outside.mkdir()
    path = outside / "secret.csv"
    path.write_text("t,the_secret_value\n0,1\n")
    return path


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "home"
    folder.mkdir()
    monkeypatch.setenv("HOME", str(folder))
    return folder


@pytest.fixture
def experiment(tmp_path: Path, home: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The experiment's folder in a project, with the paper arm's URDF beside the files; the
    working directory is the project (neither holds the secret)."""
    project = tmp_path / "project"
    folder = project / "experiment"
    folder.mkdir(parents=True)
    shutil.copy(tp.PAPER_URDF, folder / "arm.urdf")
    monkeypatch.chdir(project)
    monkeypatch.setenv("PWD", str(project))
    return folder


def _scenario(folder: Path, text: str) -> Path:
    path = folder / "run.toml"
    path.write_text(text)
    return path


def _escapes(secret: Path, folder: Path) -> list[str]:
    """The ways a file may name the secret: absolute, with `..`, through a name's `..`."""
    relative = os.path.relpath(secret, folder)
    return [str(secret), relative, f"./{relative}", f"arm.urdf/../{relative}"]


@pytest.mark.parametrize("command", ["simulate", "sweep"])
@pytest.mark.parametrize("key", ["urdf", "package_dirs", "reference"])
def test_a_path_outside_the_folders_is_refused_unread(
    command: str,
    key: str,
    experiment: Path,
    secret: Path,
    opened: list[str],
    capsys: pytest.CaptureFixture[str],
) -> None:
    for name in _escapes(secret, experiment):
        target = name if key != "package_dirs" else os.path.dirname(name) or "."
        table = {
            "urdf": f'[model]\nurdf = "{target}"\n',
            "package_dirs": f'[model]\nurdf = "arm.urdf"\npackage_dirs = ["{target}"]\n',
            "reference": f'[model]\nurdf = "arm.urdf"\n[reference]\nkind = "file"\n'
            f'path = "{target}"\n',
        }[key]
        if command == "sweep":
            table = "[sweep]\nname = 'x'\nsamples = 2\n" + table
        config = _scenario(experiment, table)
        opened.clear()
        argv = [command, "--config", str(config)]
        if command == "sweep":
            argv += ["--output", str(experiment / "out"), "--no-progress"]
        assert main(argv) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        where = {"urdf": "urdf", "package_dirs": "package_dirs", "reference": "path"}[key]
        assert re.match(rf"tsmc-pin: error: \[(model|reference)\] {where} = ", err[0]), err
        assert "(the file's folder)" in err[0] and "(the working directory)" in err[0]
        assert err[1].startswith("hint: ") and len(err) == 2, err
        assert "the_secret_value" not in "\n".join(err)
        assert not any(Path(p).resolve() == secret for p in opened), opened
        assert not (experiment / "out").exists()


def test_a_home_path_is_refused(experiment: Path, home: Path) -> None:
    (home / ".ssh").mkdir()
    config = _scenario(experiment, '[model]\nurdf = "~/.ssh/id_rsa"\n')
    with pytest.raises(ParameterError, match=r"\[model\] urdf = '~/.ssh/id_rsa' is not allowed"):
        load_scenario(config)


@pytest.mark.parametrize("where", ["home", "above home"])
def test_the_home_folder_or_above_is_no_working_directory_root(
    where: str, tmp_path: Path, home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # `tsmc-pin simulate --config Downloads/exp/run.toml` from ~ must not reach ~/.ssh.
    (home / ".ssh").mkdir()
    (home / ".ssh" / "id_rsa").write_text("t,the_secret_value\n")
    folder = home / "Downloads" / "exp"
    folder.mkdir(parents=True)
    config = _scenario(folder, '[reference]\nkind = "file"\npath = "../../.ssh/id_rsa"\n')
    cwd = home if where == "home" else tmp_path
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("PWD", str(cwd))
    with pytest.raises(ParameterError, match="the file's folder\\); it lies outside") as refused:
        load_scenario(config)
    assert "working directory" not in str(refused.value)
    monkeypatch.chdir(home / "Downloads")  # a folder below home that holds the file: a root
    monkeypatch.setenv("PWD", str(home / "Downloads"))
    with pytest.raises(ParameterError, match=r"\(the working directory\); it lies outside"):
        load_scenario(config)


def test_the_working_directory_counts_only_when_it_holds_the_file(
    experiment: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    elsewhere = tmp_path / "project" / "other"
    elsewhere.mkdir()
    (elsewhere / "arm.urdf").write_bytes((experiment / "arm.urdf").read_bytes())
    config = _scenario(experiment, '[model]\nurdf = "../other/arm.urdf"\n')
    assert load_scenario(config).urdf == str(elsewhere / "arm.urdf")  # from the project
    monkeypatch.chdir(elsewhere)  # does not hold the file
    monkeypatch.setenv("PWD", str(elsewhere))
    with pytest.raises(ParameterError, match="outside"):
        load_scenario(config)


def test_paths_in_the_files_folder_or_the_working_directory_are_read(
    experiment: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = _scenario(experiment, '[model]\nurdf = "arm.urdf"\n')
    assert load_scenario(config).urdf == str(experiment / "arm.urdf")
    # A project root holding the file's folder and the arm (as the shipped examples are run).
    project = tmp_path / "repository"
    (project / "examples").mkdir(parents=True)
    (project / "urdf").mkdir()
    shutil.copy(tp.PAPER_URDF, project / "urdf" / "arm.urdf")
    config = _scenario(project / "examples", '[model]\nurdf = "../urdf/arm.urdf"\n')
    with pytest.raises(ParameterError, match="outside"):
        load_scenario(config)  # from elsewhere
    monkeypatch.chdir(project)
    assert Path(load_scenario(config).urdf).resolve() == project / "urdf" / "arm.urdf"
    monkeypatch.chdir(project / "examples")
    with pytest.raises(ParameterError, match="outside"):
        SweepConfig.from_toml(config)
    folder = SweepConfig.from_toml(config, allowed_dirs=[project / "urdf"])
    assert Path(str(folder.urdf)).resolve() == project / "urdf" / "arm.urdf"


def test_allow_dir_names_a_folder_on_the_command_line(
    experiment: Path, secret: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shutil.copy(tp.PAPER_URDF, secret.parent / "arm.urdf")
    config = _scenario(experiment, f'[model]\nurdf = "{secret.parent / "arm.urdf"}"\n'
                       "[simulation]\nduration = 0.01\n")  # fmt: skip
    assert main(["simulate", "--config", str(config)]) == 2
    capsys.readouterr()
    assert main(["simulate", "--config", str(config), "--allow-dir", str(secret.parent)]) == 0
    assert "IAE" in capsys.readouterr().out
    assert main(["simulate", "--allow-dir", str(secret.parent)]) == 2
    assert "--allow-dir = " in capsys.readouterr().err


def test_a_link_out_of_the_folders_is_refused(experiment: Path, secret: Path) -> None:
    # A downloaded experiment may ship `data -> ~/.ssh`: the target must be inside too.
    (experiment / "data").symlink_to(secret.parent, target_is_directory=True)
    text = '[model]\nurdf = "arm.urdf"\n[reference]\nkind = "file"\npath = "data/secret.csv"\n'
    with pytest.raises(ParameterError, match=r"through a symbolic link, to .*private"):
        load_scenario(_scenario(experiment, text))
    # `link/../x` is checked as the kernel opens it (the link's target's parent), not as `x`.
    (experiment / "secret.csv").write_text("t,j\n")
    text = text.replace("data/secret.csv", "data/../secret.csv")
    with pytest.raises(ParameterError, match="through a symbolic link"):
        load_scenario(_scenario(experiment, text))
    # A link whose target stays inside the folders is followed.
    (experiment / "recorded").mkdir()
    (experiment / "latest").symlink_to(experiment / "recorded", target_is_directory=True)
    text = text.replace("data/../secret.csv", "latest/run.csv")
    assert load_scenario(_scenario(experiment, text)).reference["path"] == str(
        experiment / "latest" / "run.csv"
    )


def test_the_checked_path_is_the_one_handed_on(experiment: Path) -> None:
    # Absolute and normalised: a Dask worker in another working directory opens the same file.
    (experiment / "sub").mkdir()
    config = load_scenario(_scenario(experiment, '[model]\nurdf = "sub/../arm.urdf"\n'))
    assert config.urdf == str(experiment / "arm.urdf")
    sweep = SweepConfig.from_toml(_scenario(experiment, '[model]\nurdf = "./arm.urdf"\n'))
    assert sweep.urdf == str(experiment / "arm.urdf")


def test_a_working_directory_reached_through_a_link_is_the_users(
    experiment: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # HPC homes are often links (/home/me -> /gpfs/me): the shell's $PWD names the folder.
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "project", target_is_directory=True)
    (tmp_path / "project" / "urdf").mkdir()
    shutil.copy(tp.PAPER_URDF, tmp_path / "project" / "urdf" / "arm.urdf")
    _scenario(experiment, '[model]\nurdf = "../urdf/arm.urdf"\n')
    monkeypatch.chdir(link)
    monkeypatch.setenv("PWD", str(link))
    config = load_scenario(link / "experiment" / "run.toml")
    assert config.urdf == str(link / "urdf" / "arm.urdf")


def test_the_shipped_descriptions_may_be_named_from_anywhere(
    tmp_path: Path, home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(home)
    config = _scenario(tmp_path, f'[model]\nurdf = "{tp.PAPER_URDF}"\n')
    assert load_scenario(config).urdf == str(tp.PAPER_URDF)
    outside = _scenario(tmp_path, f'[model]\nurdf = "{tp.urdf_dir()}/../pyproject.toml"\n')
    with pytest.raises(ParameterError, match="outside") as refused:
        load_scenario(outside)
    assert "shipped descriptions" not in str(refused.value)  # not where a user's file goes


def test_from_dict_without_a_file_takes_the_callers_paths(secret: Path) -> None:
    config = ScenarioConfig.from_dict({"model": {"urdf": str(secret)}}, base_dir="/nowhere")
    assert config.urdf == str(secret)
    sweep = SweepConfig.from_dict({"model": {"urdf": "a.urdf"}}, base_dir=secret.parent)
    assert sweep.urdf == str(secret.parent / "a.urdf")


def _home_case(tmp_path: Path) -> tuple[Path, Path]:
    """A home folder holding a private key and a downloaded experiment that reaches for it."""
    home = tmp_path / "realhome"
    (home / ".ssh").mkdir(parents=True)
    (home / ".ssh" / "keys.csv").write_text("t,the_secret_value\n")
    folder = home / "Downloads" / "exp"
    folder.mkdir(parents=True)
    config = _scenario(folder, '[reference]\nkind = "file"\npath = "../../.ssh/keys.csv"\n')
    return home, config


def test_a_home_reached_through_a_link_is_still_the_home(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home, _ = _home_case(tmp_path)
    alias = tmp_path / "alias"
    alias.symlink_to(home, target_is_directory=True)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(alias)
    monkeypatch.setenv("PWD", str(alias))
    with pytest.raises(ParameterError, match="it lies outside") as refused:
        load_scenario(alias / "Downloads" / "exp" / "run.toml")
    assert "working directory" not in str(refused.value)


@pytest.mark.parametrize("value", ["", "~", "relative/home"])
def test_an_unusable_home_falls_back_to_the_accounts(
    value: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pwd

    home, config = _home_case(tmp_path)
    monkeypatch.setenv("HOME", value)
    monkeypatch.setattr(pwd, "getpwuid", lambda uid: SimpleNamespace(pw_dir=str(home)))
    monkeypatch.chdir(home)
    monkeypatch.setenv("PWD", str(home))
    with pytest.raises(ParameterError, match="it lies outside") as refused:
        load_scenario(config)
    assert "working directory" not in str(refused.value)


def test_an_allowed_folder_must_exist_and_have_a_name(
    experiment: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _scenario(experiment, '[model]\nurdf = "arm.urdf"\n')
    for value in ("", "  ", str(experiment / "missing"), str(experiment / "arm.urdf")):
        with pytest.raises(ParameterError, match=r"allowed_dirs = .* expected an existing folder"):
            load_scenario(config, allowed_dirs=[value])
        with pytest.raises(SystemExit) as stop:
            main(["simulate", "--config", str(config), "--allow-dir", value])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "argument --allow-dir" in err and len(err.strip().splitlines()) == 1


def test_a_relative_file_name_is_the_shells_through_a_linked_working_directory(
    experiment: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    project = experiment.parent
    (project / "urdf").mkdir()
    shutil.copy(tp.PAPER_URDF, project / "urdf" / "arm.urdf")
    _scenario(experiment, '[model]\nurdf = "../urdf/arm.urdf"\n')
    link = tmp_path / "plink"
    link.symlink_to(project, target_is_directory=True)
    monkeypatch.chdir(link)
    monkeypatch.setenv("PWD", str(link))
    config = load_scenario("experiment/run.toml")
    assert config.urdf == str(link / "urdf" / "arm.urdf")


def test_a_relative_name_with_dots_under_a_linked_working_directory_is_the_systems(
    tmp_path: Path, home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # cwd = link -> project/sub: `../x/run.toml` is project/x/run.toml to the system (the
    # shell's name, tmp/x/run.toml, is another folder): relative paths follow the system's.
    project = tmp_path / "project"
    (project / "sub").mkdir(parents=True)
    (project / "x").mkdir()
    shutil.copy(tp.PAPER_URDF, project / "x" / "arm.urdf")
    _scenario(project / "x", '[model]\nurdf = "arm.urdf"\n')
    link = tmp_path / "link"
    link.symlink_to(project / "sub", target_is_directory=True)
    monkeypatch.chdir(link)
    monkeypatch.setenv("PWD", str(link))
    assert load_scenario("../x/run.toml").urdf == str(project / "x" / "arm.urdf")

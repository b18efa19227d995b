"""Sweeps on an arm with locked joints (a gripper's fingers), as scenario files have them."""

from __future__ import annotations

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.scenario import Scenario
from tsmc_pin.sweep import SweepConfig, run_sweep

HAND = (  # the shipped copy: a sweep file in a test's folder may name it
    tp.urdf_dir() / "examples/demo_arm_description/urdf/panda_like_hand.urdf"
)
LOCKS = {"panda_finger_joint1": 0.02}


def test_a_sweep_locks_the_joints_it_is_given():
    config = SweepConfig(
        name="hand", urdf=str(HAND), locked_joints=LOCKS, samples=2, seed=1, duration=0.1
    )
    sweep = run_sweep(config, workers=1)
    assert [row["status"] for row in sweep.rows] == ["ok", "ok"]
    # The nominal run is the scenario's run on the same locked arm.
    nominal = Scenario(urdf=HAND, locked_joints=LOCKS, duration=0.1).simulate()
    assert nominal.q.shape[1] == 7  # the two fingers are not degrees of freedom
    assert sweep.nominal[0]["iae"] == pytest.approx(float(np.sum(nominal.iae())), rel=1e-12)
    assert config.to_dict()["locked_joints"] == LOCKS


def test_locked_joints_from_a_sweep_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        f'[sweep]\nname = "hand"\nsamples = 1\n[model]\nurdf = "{HAND}"\n'
        "locked_joints = { panda_finger_joint1 = 0.02 }\n[simulation]\nduration = 0.05\n"
    )
    config = SweepConfig.from_toml(path)
    assert dict(config.locked_joints) == LOCKS


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('{ panda_finger_joint1 = "a" }', "locked_joints"),
        ("{ panda_finger_joint1 = true }", "locked_joints"),
        ("{ no_such_joint = 0.0 }", "no_such_joint"),
    ],
)
def test_bad_locked_joints_in_a_sweep_file_are_one_line_exit_2(tmp_path, capsys, table, message):
    path = tmp_path / "s.toml"
    path.write_text(
        f'[sweep]\nname = "hand"\nsamples = 1\n[model]\nurdf = "{HAND}"\n'
        f"locked_joints = {table}\n[simulation]\nduration = 0.05\n"
    )
    assert main(["sweep", "--config", str(path), "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) <= 2, err  # the line and a hint
    assert not (tmp_path / "out").exists()

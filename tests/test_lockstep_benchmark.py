"""benchmarks/lockstep.py runs and checks what it claims (no timing is asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_quick_lockstep_benchmark_checks_its_numbers(tmp_path):
    out = tmp_path / "lockstep.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "lockstep.py"), "--quick", "--monte-carlo",
         "--json", str(out), "--against", str(ROOT)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    jobs = report["jobs"]
    assert [(j["arm"], j["shared_plant"]) for j in jobs] == [
        ("paper", False), ("paper", True), ("panda", False), ("panda", True)
    ]  # fmt: skip
    for job in jobs:
        assert job["serial_equals_lockstep"] is True  # Pinocchio's ABA: bit for bit
        assert job["compiled_iae_diff"] < 1e-12  # the compiled dynamics, in rad s
        assert {"serial", "lockstep", "lockstep-pin"} <= set(job["methods"])
        assert all(m["runs_per_cpu_s"] > 0 for m in job["methods"].values())
        if report["machine"]["mujoco"] is not None:  # the same equations, two libraries
            assert job["mujoco_iae_rel_diff"] < 1e-8
    mc = report["monte_carlo"]
    assert mc["runs"] == 9 and mc["identical_across_workers"] is True
    assert mc["rows_checked"] == 4
    assert mc["rows_max_rel_diff"] < 1e-12  # noisy runs; the nominal is noise-free:
    assert mc["nominal_max_rel_diff"] < 1e-4  # see tests/test_sweep_lockstep.py
    assert list(mc["workers"]) == ["1", "2", "2:processes"]
    assert all(w["wall_s"] > 0 and w["cpu_s"] > 0 for w in mc["workers"].values())
    assert all(w["speedup_vs_first"] > 0 for w in mc["workers"].values())
    backends = [w["backend"] for w in mc["workers"].values()]
    assert backends[0] == "serial" and backends[2] == "processes"
    # As run_sweep chooses: threads for batches of 16 runs or more on the compiled kernels.
    from tsmc_pin.sweep import SweepConfig, local_workers

    config = SweepConfig.from_toml(ROOT / "examples" / "paper_monte_carlo.toml")
    assert backends[1] == local_workers(config.replace(samples=8), workers=2)
    one_run = report["one_run"]  # this tree against itself
    assert {"paper/pinocchio", "paper/closed-form", "panda/pinocchio"} <= set(one_run)
    assert all(one_run[case]["us_per_step_this"] > 0 for case in ("paper/pinocchio",))

"""The benchmark script runs and writes a complete JSON report (no timing is asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_quick_benchmark_writes_valid_json(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "step/floor" in done.stdout
    report = json.loads(out.read_text())
    assert report["quick"] is True
    assert {"cpu", "cores", "pinocchio", "numpy"} <= set(report["machine"])
    arms = report["arms"]
    kernels = ["numba", "numpy"] if report["jit_available"] else ["numpy"]
    assert [(a["nv"], a["controller_model"], a["kernels"]) for a in arms] == [
        row
        for kind in kernels
        for row in ((3, "pinocchio", kind), (3, "closed-form", kind), (7, "pinocchio", kind))
    ]
    for row in arms + report["dof"]:
        for key in ("floor_us", "law_us", "step_us", "step_over_floor", "real_time_factor"):
            assert row[key] > 0, (row["arm"], key)
        assert row["step_over_floor"] == pytest.approx(row["step_us"] / row["floor_us"])
    assert [row["nv"] for row in report["dof"]] == [2, 7]
    # 10001 samples x (q, v, x, e, q_ref, x_ref, v_ref, a_ref, tau, s: 7 each, and t) doubles
    assert report["memory"]["result_10s_7dof_bytes"] == 10001 * (10 * 7 + 1) * 8
    sweep = report["sweep"]
    assert sweep["identical"] is True
    assert sweep["workers_1_per_s"] > 0 and sweep["workers_2_per_s"] > 0
    assert sweep["workers_2_processes_per_s"] > 0
    assert sweep["workers_1_backend"] == "serial"
    assert sweep["workers_2_processes_backend"] == "processes"

"""Resource bounds (issue 10, item 10): requests are estimated before any work and refused
beyond the limits, with a message naming the limit and how to lift it; documented uses pass.

The memory estimates are checked against peaks measured with tracemalloc (they must not be
below what is really used, nor absurdly above it). No test asserts a timing.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tracemalloc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import tsmc_pin as tp
from tsmc_pin import bounds, viz
from tsmc_pin.cli import main
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.references import checks as ref_checks
from tsmc_pin.scenario import defaults
from tsmc_pin.simulation import MAX_STEPS, check_run_size
from tsmc_pin.sweep import SweepConfig, check, check_size
from tsmc_pin.testing.arms import serial_chain_urdf

REPO = Path(__file__).resolve().parents[1]
UR_LIKE = REPO / "urdf" / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"
PANDA_LIKE = REPO / "urdf" / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"


@pytest.fixture(autouse=True)
def _default_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test starts from the defaults, whatever the caller's environment says."""
    monkeypatch.delenv(bounds.MEMORY_VARIABLE, raising=False)
    monkeypatch.delenv(bounds.TIME_VARIABLE, raising=False)


@pytest.fixture()
def smallest_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """The smallest default memory limit (a machine of 4 GiB or less)."""
    monkeypatch.setenv(bounds.MEMORY_VARIABLE, f"{bounds.MIN_DEFAULT_MEMORY}")


def _peak(work: Callable[[], Any]) -> tuple[Any, int]:
    """Run ``work``; return its value (or exception) and the traced peak in bytes."""
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    try:
        value: Any = work()
    except Exception as err:  # the refusals are what is measured
        value = err
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return value, peak


@pytest.fixture(scope="module")
def chain30(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("chain") / "chain30.urdf"
    path.write_text(serial_chain_urdf(30))
    return path


# ---------------------------------------------------------------------------------------------
# The limits and their variables.


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("8GiB", 8 * 2**30),
        ("8 GB", 8e9),
        ("512M", 512 * 2**20),
        ("1.5g", 1.5 * 2**30),
        ("2e9", 2e9),
        ("unlimited", math.inf),
    ],
)
def test_memory_variable(monkeypatch: pytest.MonkeyPatch, text: str, value: float) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", text)
    assert bounds.max_memory() == value


@pytest.mark.parametrize(
    ("text", "value"),
    [("3600", 3600), ("90m", 5400), ("48h", 172800), ("7d", 604800), ("none", math.inf)],
)
def test_time_variable(monkeypatch: pytest.MonkeyPatch, text: str, value: float) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_TIME", text)
    assert bounds.max_time() == value


@pytest.mark.parametrize("text", ["lots", "-1G", "0", "8 parsecs", "1e999"])
def test_bad_variables_are_refused(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", text)
    with pytest.raises(tp.ParameterError, match="TSMC_PIN_MAX_MEMORY"):
        bounds.max_memory()
    monkeypatch.setenv("TSMC_PIN_MAX_TIME", text)
    with pytest.raises(tp.ParameterError, match="TSMC_PIN_MAX_TIME"):
        bounds.max_time()


def test_the_defaults() -> None:
    assert bounds.max_time() == 24 * 3600
    assert bounds.max_memory() == max(2**30, bounds.machine_memory() / 4)
    assert 2**28 < bounds.machine_memory() < 2**50


def test_a_refusal_names_the_limit_and_how_to_lift_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "4GiB")
    estimate = bounds.Estimate("this thing", 5 * 2**30, 1.0, "5 parts")
    with pytest.raises(tp.ResourceLimitError) as info:
        bounds.check(estimate)
    error = info.value
    assert str(error) == (
        "this thing (5 parts) needs about 5 GiB of memory, more than the limit of 4 GiB "
        "(TSMC_PIN_MAX_MEMORY)"
    )
    assert error.hint is not None and "TSMC_PIN_MAX_MEMORY=8GiB" in error.hint
    assert (error.resource, error.needed, error.limit) == ("memory", 5 * 2**30, 4 * 2**30)
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "8GiB")
    assert bounds.check(estimate) is estimate  # lifted
    monkeypatch.setenv("TSMC_PIN_MAX_TIME", "10m")
    with pytest.raises(tp.ResourceLimitError, match=r"would take at least 20 min, more than the "):
        bounds.check(bounds.Estimate("this thing", 1.0, 1200.0, ""))


# ---------------------------------------------------------------------------------------------
# The estimates against what is really used.


@pytest.mark.parametrize(
    ("urdf", "kwargs"),
    [
        (None, {"noise": 1e-4, "seed": 0}),
        (None, {"noise": 1e-4, "seed": 0, "control": "continuous", "torque_limits": 1e4}),
        (UR_LIKE, {}),  # nq != nv: the general loop
        (UR_LIKE, {"noise": 1e-4, "seed": 1, "disturbance": lambda t: [0.0] * 6}),
        (PANDA_LIKE, {"noise": 1e-4, "seed": 2, "integrator": "euler"}),
    ],
    ids=["paper", "paper-continuous", "ur", "ur-disturbed", "panda-euler"],
)
def test_the_simulation_estimate_covers_the_measured_peak(urdf: Path | None, kwargs: dict) -> None:
    model = tp.PinocchioModel.from_urdf(urdf or tp.PAPER_URDF)
    controller = tp.TSMC(model, **defaults.default_gains(model))
    reference = ref_arm.default_reference(model)
    tp.simulate(model, controller, reference, 0.01, **kwargs)  # compile and cache first
    result, peak = _peak(lambda: tp.simulate(model, controller, reference, 1.5, **kwargs))
    estimate = bounds.simulation(len(result.t) - 1, model.nq, model.nv).memory
    arrays = estimate - bounds.BASE_BYTES
    assert 0.5 * arrays < peak <= arrays, (peak, arrays)


@pytest.mark.parametrize("urdf", [None, "chain12"])
def test_the_verification_estimate_covers_the_measured_peak(
    urdf: str | None, tmp_path: Path
) -> None:
    chain12 = tmp_path / "chain12.urdf"
    chain12.write_text(serial_chain_urdf(12))
    path = chain12 if urdf else None
    samples = 150 if urdf else 800
    model = tp.PinocchioModel.from_urdf(path or tp.PAPER_URDF)
    tp.verify(path, samples=1)  # the imports and caches of the process, once
    _, cold = _peak(lambda: tp.verify(path, samples=1))
    _, peak = _peak(lambda: tp.verify(path, samples=samples))
    estimate = bounds.verification(samples, model.nq, model.nv).memory
    assert cold <= bounds.BASE_BYTES  # what every verification needs
    assert peak <= estimate, (peak, estimate)
    assert peak - cold <= estimate - bounds.BASE_BYTES  # and what the samples add


def test_the_replay_estimate_covers_the_measured_peak(tmp_path: Path) -> None:
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    result = tp.simulate(model, tp.ComputedTorque(model), tp.PAPER_REFERENCE, 4.0)
    export, peak = _peak(lambda: viz.export_result_html(result, model, tmp_path / "r.html", fps=60))
    estimate = viz.check_replay(model, result.duration, fps=60)
    assert export.frames <= int(estimate.detail.split()[0])
    assert peak <= estimate.memory, (peak, estimate.memory)


def test_a_sweep_keeps_less_than_its_estimate() -> None:
    config = SweepConfig(samples=15, duration=0.1, grid={"k1": [30.0, 40.0]})
    _, peak = _peak(lambda: tp.run_sweep(config, workers=1))  # cold or not
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    estimate = bounds.sweep(
        config.run_count, config.steps, model.nq, model.nv, columns=20, workers=1
    ).memory
    assert peak <= estimate, (peak, estimate)


def test_a_sweep_on_worker_threads_keeps_less_than_its_estimate() -> None:
    # Threads share this process: their batches are counted, not a process each.
    config = SweepConfig(samples=15, duration=0.1, grid={"k1": [30.0, 40.0]})
    result, peak = _peak(lambda: tp.run_sweep(config, workers=2, parallel="threads"))
    assert result.backend == "threads" and result.workers == 2
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    batch = -(-config.run_count // 2)
    threads = bounds.sweep(
        config.run_count,
        config.steps,
        model.nq,
        model.nv,
        columns=20,
        workers=2,
        batch=batch,
        threads=True,
    )
    processes = bounds.sweep(
        config.run_count, config.steps, model.nq, model.nv, columns=20, workers=2, batch=batch
    )
    assert peak <= threads.memory < processes.memory, (peak, threads.memory)
    assert "on 2 worker threads" in threads.detail


# ---------------------------------------------------------------------------------------------
# The refusals of issue 10, item 10: each before anything is allocated.

#: Most memory a refusal may allocate (a model, a config): nothing in proportion to the request.
SMALL = 64 << 20


def test_simulate_20000_s_is_refused_before_allocating() -> None:
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    controller = tp.TSMC(model, **defaults.default_gains(model))
    error, peak = _peak(lambda: tp.simulate(model, controller, tp.PAPER_REFERENCE, 20000.0))
    assert isinstance(error, tp.ResourceLimitError), error
    assert error.needed > 10 * 2**30 and error.variable == "TSMC_PIN_MAX_MEMORY"
    assert "this simulation (20000000 steps of 3 DOF) needs about 13.1 GiB" in str(error)
    assert peak < SMALL


def test_the_step_cap_comes_before_the_reference_checks(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    status, peak = _peak(
        lambda: main(["simulate", "--duration", "1e6", "--torque-limit", "urdf", "--dt", "0.01"])
    )
    assert status == 2 and peak < SMALL
    assert "at most 20000000 steps" in capsys.readouterr().err
    status, peak = _peak(
        lambda: main(["simulate", "--duration", "20000", "--torque-limit", "urdf"])
    )
    assert status == 2 and peak < SMALL
    err = capsys.readouterr().err
    assert "needs about 13.1 GiB of memory" in err and "hint: " in err
    assert "warning" not in err  # the torque demand was not even computed
    with pytest.raises(tp.ParameterError, match="at most 20000000 steps"):
        check_run_size(3, 3, 1e300, 1e-3)
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "unlimited")
    assert check_run_size(3, 3, MAX_STEPS * 1e-3, 1e-3) == MAX_STEPS  # only memory stood in the way


def test_reference_checks_sample_a_bounded_number_of_times(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    times = ref_checks._times(1e7, 1e-2)
    assert len(times) == ref_checks.MAX_CHECK_SAMPLES + 1 and times[-1] == 1e7
    violations, peak = _peak(
        lambda: ref_checks.reference_limit_violations(model, tp.Sinusoid(0.0, 10.0, 1.0), 1e7)
    )
    assert peak < SMALL and len(violations) == 3


@pytest.mark.parametrize(
    ("toml", "argv", "pattern"),
    [
        ("[sweep]\nsamples = 30000000\n", [], r"this sweep \(30000001 runs of 10000 steps"),
        (
            None,
            ["--workers", "1000", "--parallel", "processes"],
            r"on 101 worker processes\) needs about 10.\d GiB",
        ),
        (None, ["--samples", "5000000"], r"5000001 runs"),
    ],
    ids=["samples-3e7", "workers-1000", "samples-option"],
)
def test_large_sweeps_are_refused_before_starting(
    tmp_path: Path, toml: str | None, argv: list[str], pattern: str, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(toml or "[sweep]\nsamples = 100\n")
    out = tmp_path / "out"
    status, peak = _peak(
        lambda: main(["sweep", "--config", str(path), "--output", str(out), *argv])
    )
    captured = capsys.readouterr()
    assert status == 2, captured.err
    assert captured.out == ""  # refused before the sweep's first line
    import re

    first = captured.err.splitlines()[0]
    assert re.search(pattern, first), first
    assert "TSMC_PIN_MAX_MEMORY" in first and captured.err.splitlines()[1].startswith("hint: ")
    assert not out.exists() and peak < SMALL


def _grid(size: int) -> dict[str, tuple[float, ...]]:
    values = tuple(1.0 + 0.01 * i for i in range(size))
    return {"k1": values, "k2": values}


def test_a_1000_by_1000_grid_is_refused_without_listing_it() -> None:
    config = SweepConfig(samples=0, grid=_grid(1000))
    assert config.run_count == 1_000_000
    error, peak = _peak(lambda: check_size(config, 2))
    assert isinstance(error, tp.ResourceLimitError), error
    assert "1000000 runs" in str(error) and peak < SMALL


def test_a_large_grid_is_checked_per_value(monkeypatch: pytest.MonkeyPatch) -> None:
    """When the limits allow it, the pre-check builds a controller per value, not per point."""
    built: list[dict[str, Any]] = []
    import tsmc_pin.sweep.execution as sweep_module

    real = sweep_module.build_controller
    monkeypatch.setattr(
        sweep_module, "build_controller", lambda c, m, g: built.append(dict(g)) or real(c, m, g)
    )
    check(SweepConfig(samples=0, grid=_grid(300)))
    assert len(built) == 1 + 2 * 299
    bad = SweepConfig(samples=0, grid={"k1": (1.0, 2.0), "rho": (0.5, 1.5)})
    with pytest.raises(tp.InvalidGainError, match=r"rho = 1\.5"):
        check(bad)


def test_verify_samples_1e7_is_refused(capsys: pytest.CaptureFixture) -> None:
    status, peak = _peak(lambda: main(["verify", "--samples", "10000000"]))
    assert status == 2 and peak < SMALL
    err = capsys.readouterr().err
    assert "this verification (10000000 samples of 3 DOF) needs about" in err


def test_view_at_240_fps_and_0_001_speed_is_refused_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = ["view", "--fps", "240", "--speed", "0.001", "--html", str(tmp_path / "v.html")]
    status, peak = _peak(lambda: main(argv))
    captured = capsys.readouterr()
    assert status == 2 and peak < SMALL, captured.err
    assert "Simulating" not in captured.out
    assert "this replay (2400002 frames of 14 moving geometries) needs about" in captured.err
    # A rate out of range is refused before simulating too.
    assert main(["view", "--fps", "1000", "--html", str(tmp_path / "v.html")]) == 2
    assert "fps = 1000.0 is not allowed" in capsys.readouterr().err


def test_simulate_html_refuses_a_long_replay_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "512MiB")
    argv = ["simulate", "--duration", "5000", "--dt", "0.01", "--html", str(tmp_path / "r.html")]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "this replay (150002 frames" in captured.err and "Simulating" not in captured.out


def test_the_limit_is_lifted_by_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    config = SweepConfig(samples=0, grid=_grid(1000))
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "unlimited")
    check_size(config, 2)  # memory allowed; a million runs of 10 s are still under 24 h
    monkeypatch.setenv("TSMC_PIN_MAX_TIME", "1h")
    with pytest.raises(
        tp.ResourceLimitError, match=r"would take at least 5.6 h, .*\(TSMC_PIN_MAX_TIME\)"
    ):
        check_size(config, 2)


def test_a_bad_variable_exits_2_in_one_line(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "tsmc_pin", "simulate", "--duration", "0.01"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env={**os.environ, "TSMC_PIN_MAX_MEMORY": "lots"},
    )
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "tsmc-pin: error: TSMC_PIN_MAX_MEMORY = 'lots' is not allowed: expected a size like "
        "8GiB, 512MB or 'unlimited'"
    )


# ---------------------------------------------------------------------------------------------
# Documented uses pass, even with the smallest default limit (1 GiB).


def _estimates_of_documented_uses(chain30: Path, chain128: Path) -> Iterator[tuple[str, Any]]:
    paper = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    yield "replicate", lambda: check_run_size(3, 3, 10.0, 1e-3)
    yield "replicate --html", lambda: viz.check_replay(paper, 10.0)
    for name in ("paper_monte_carlo.toml", "paper_gain_grid.toml"):
        config = SweepConfig.from_toml(REPO / "examples" / name)
        yield name, lambda c=config: check_size(c, 2)
        yield (
            name + " --trajectories",
            lambda c=config: check_size(c.replace(keep_trajectories=True), 2),
        )
    yield "verify", lambda: tp.verify(samples=1) and bounds.check(bounds.verification(1000, 3, 3))
    for path in (chain30, chain128):
        model = tp.PinocchioModel.from_urdf(path)
        yield f"simulate {model.nv} DOF", lambda m=model: check_run_size(m.nq, m.nv, 5.0, 1e-3)
        yield (
            f"verify {model.nv} DOF",
            lambda m=model: bounds.check(bounds.verification(1000, m.nq, m.nv)),
        )
        yield (
            f"sweep {model.nv} DOF",
            lambda p=path: check_size(SweepConfig(urdf=str(p), samples=1000, duration=5.0), 2),
        )
    panda = tp.PinocchioModel.from_urdf(PANDA_LIKE)
    yield "view panda", lambda: viz.check_replay(panda, 5.0, fps=30)
    yield "view 2x slow motion", lambda: viz.check_replay(panda, 10.0, fps=60, speed=0.5)


def test_documented_uses_fit_the_smallest_default(
    smallest_default: None, chain30: Path, tmp_path: Path
) -> None:
    chain128 = tmp_path / "chain128.urdf"
    chain128.write_text(serial_chain_urdf(128))
    for name, estimate in _estimates_of_documented_uses(chain30, chain128):
        try:
            estimate()
        except tp.ResourceLimitError as err:  # pragma: no cover - the failure to report
            pytest.fail(f"{name}: {err}")


def test_eight_workers_fit_the_default_of_a_16_gib_machine(
    monkeypatch: pytest.MonkeyPatch, chain30: Path
) -> None:
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "4GiB")
    for urdf in (None, str(chain30)):
        check_size(SweepConfig(urdf=urdf, samples=1000, duration=10.0), 8)


def test_the_shipped_sweeps_run_under_the_smallest_default(
    smallest_default: None, tmp_path: Path
) -> None:
    config = SweepConfig.from_toml(REPO / "examples" / "paper_gain_grid.toml")
    result = tp.run_sweep(config.replace(samples=1, duration=0.02), workers=1)
    assert result.runs == config.point_count * 2


def test_the_error_pickles_with_its_data() -> None:
    import pickle

    error = tp.ResourceLimitError("this sweep", "time", 7200.0, 3600.0, "TSMC_PIN_MAX_TIME", "x")
    copy = pickle.loads(pickle.dumps(error))
    assert (
        str(copy)
        == str(error)
        == (
            "this sweep (x) would take at least 2.0 h, more than the limit of 1.0 h "
            "(TSMC_PIN_MAX_TIME)"
        )
    )
    assert (copy.what, copy.needed, copy.limit, copy.variable) == (
        "this sweep",
        7200.0,
        3600.0,
        "TSMC_PIN_MAX_TIME",
    )
    assert isinstance(copy, tp.TsmcPinError) and isinstance(copy, ValueError)

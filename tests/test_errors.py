"""The error hierarchy: one base class, data on every error, picklable, one-line messages."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.errors import InputError, RunInterrupted

ERRORS = [
    tp.UrdfError("/robots/arm.urdf", "the file is empty", hint="write a URDF"),
    tp.ModelError("joint 'j1' moves no mass", hint="lock it"),
    tp.ParameterError("dt", -1e-3, "> 0 s", hint="use 1e-3"),
    tp.InvalidGainError("gamma", [1.5, 2.5], "(1, 2)"),
    tp.SimulationError("the controller returned 2 torques for 3 joints"),
    tp.SimulationDiverged(1.25, (np.zeros(2), np.array([np.nan, 0.0])), "v is not finite", "j1"),
    tp.OutputError("/out/run.npz", "No space left on device", hint="free some space"),
    InputError("/runs/old.npz", "not a tsmc_pin result file (missing ['q'])"),
]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_every_error_is_a_toolkit_error_with_a_one_line_message(error: Exception) -> None:
    assert isinstance(error, tp.TsmcPinError)
    assert "\n" not in str(error)
    with pytest.raises(tp.TsmcPinError):
        raise error


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_every_error_pickles_with_its_data(error: Exception) -> None:
    # Sweeps run in worker processes and send errors back through pickle.
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error)
    assert str(copy) == str(error)
    for name, value in vars(error).items():
        if name == "state":
            for a, b in zip(value, copy.state):
                np.testing.assert_array_equal(a, b)
        else:
            assert getattr(copy, name) == value


def test_bad_values_are_value_errors() -> None:
    for error in (tp.UrdfError, tp.ModelError, tp.ParameterError, tp.InvalidGainError):
        assert issubclass(error, ValueError)
    assert issubclass(tp.InvalidGainError, tp.ParameterError)
    assert issubclass(tp.SimulationDiverged, tp.SimulationError)
    assert issubclass(tp.SimulationError, RuntimeError)
    assert issubclass(tp.OutputError, OSError) and issubclass(InputError, OSError)


def test_messages_carry_the_data() -> None:
    assert str(ERRORS[0]) == "/robots/arm.urdf: the file is empty"
    assert ERRORS[0].path == "/robots/arm.urdf" and ERRORS[0].hint == "write a URDF"
    assert str(ERRORS[2]) == "dt = -0.001 is not allowed: expected > 0 s"
    assert (ERRORS[2].name, ERRORS[2].value, ERRORS[2].allowed) == ("dt", -1e-3, "> 0 s")
    assert str(ERRORS[3]) == "gamma = [1.5 2.5] is not allowed: expected (1, 2)"
    diverged = ERRORS[5]
    assert str(diverged) == "simulation diverged at t = 1.25 s at joint 'j1': v is not finite"
    assert (diverged.t, diverged.joint, diverged.result) == (1.25, "j1", None)
    assert str(ERRORS[6]) == "cannot write /out/run.npz: No space left on device"
    assert str(ERRORS[7]) == "cannot read /runs/old.npz: not a tsmc_pin result file (missing ['q'])"


def test_long_and_multi_dimensional_values_are_shortened_onto_one_line() -> None:
    error = tp.ParameterError("M", np.eye(4), "a symmetric matrix")
    assert "\n" not in str(error)
    assert str(error).startswith("M = [[1. 0. 0. 0.] [0. 1. 0. 0.]")
    long = tp.ParameterError("name", "x" * 500, "short")
    assert len(str(long)) < 120 and "..." in str(long)


def test_run_interrupted_is_a_keyboard_interrupt_not_a_toolkit_error() -> None:
    stop = RunInterrupted(3.5, result=["row"])
    assert isinstance(stop, KeyboardInterrupt)
    assert not isinstance(stop, Exception)  # `except Exception` does not swallow Ctrl-C
    assert str(stop) == "interrupted at t = 3.5 s"
    copy = pickle.loads(pickle.dumps(stop))
    assert (copy.t, copy.result) == (3.5, ["row"])
    assert str(RunInterrupted()) == "interrupted"

"""The registry of reference kinds: specs, parameter checks, limits, building by name."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from _references import READY, panda

import tsmc_pin as tp
from tsmc_pin.references import (
    REFERENCES,
    ParameterSpec,
    PointToPoint,
    ReferenceSpec,
    Saturated,
    Sinusoid,
    build_reference,
    reference_spec,
    register,
)

P2P = {"kind": "point-to-point", "target": list(READY + 0.1)}


def test_every_kind_has_a_summary_and_described_parameters() -> None:
    assert list(REFERENCES) == [
        "sinusoid",
        "constant",
        "point-to-point",
        "waypoints",
        "task-space",
        "file",
    ]
    for spec in REFERENCES.values():
        assert spec.summary and "\n" not in spec.summary
        assert spec.parameter_names[-1] == "limits"
        assert len(set(spec.parameter_names)) == len(spec.parameter_names)
        for parameter in spec.all_parameters:
            line = parameter.describe()
            assert parameter.help in line and "\n" not in line
    target = reference_spec("point-to-point").parameter("target")
    assert target.describe() == "final joint positions: one number per joint [rad or m] (required)"
    scale = reference_spec("waypoints").parameter("velocity_scale")
    assert scale.describe().endswith("a number in (0, 1] (default 0.5)")
    assert (
        reference_spec("waypoints")
        .parameter("stop")
        .describe()
        .endswith("true or false (default false)")
    )


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"kind": "spline"}, "kind = 'spline' .* sinusoid, constant, point-to-point"),
        ({"kind": "point-to-point"}, r"\[reference\] target = 'missing' .* needs it"),
        ({**P2P, "speed": 1}, "key = 'speed' .* keys of the point-to-point reference: target"),
        ({**P2P, "a": 1, "b": 2}, r"key = \['a',? 'b'\]"),
        ({**P2P, "end_time": True}, "end_time = True .* a number > 0 \\[s\\]"),
        ({**P2P, "end_time": "2"}, "end_time = '2' .* a number"),
        ({**P2P, "end_time": -1.0}, "end_time = -1.0 .* > 0"),
        ({**P2P, "end_time": [1.0, 2.0]}, "end_time"),
        ({**P2P, "end_time": float("nan")}, "end_time = nan .* finite"),
        ({**P2P, "target": list(READY[:3])}, "target .* 7 numbers, one per joint"),
        ({**P2P, "target": [True] * 7}, "target"),
        ({**P2P, "target": ["0.1"] * 7}, "target"),
        ({**P2P, "profile": "cubic"}, "profile = 'cubic' .* 'quintic' or 'trapezoidal'"),
        ({**P2P, "profile": 1}, "profile"),
        ({**P2P, "velocity_scale": 0}, "velocity_scale = 0 .* in \\(0, 1\\]"),
        ({**P2P, "velocity_scale": 1.5}, "velocity_scale"),
        ({**P2P, "max_velocity": [1.0, 2.0]}, "max_velocity .* a number or 7 numbers"),
        ({**P2P, "max_velocity": -1}, "max_velocity = -1 .* in \\(0, 1e\\+09\\]"),
        ({**P2P, "limits": "warn"}, "limits = 'warn' .* 'refuse' or 'clip'"),
        (
            {"kind": "waypoints", "points": [list(READY)]},
            "points .* at least 2 points of 7 numbers",
        ),
        ({"kind": "waypoints", "points": [list(READY), [0.1, 0.2]]}, "points"),
        (
            {"kind": "waypoints", "points": [list(READY)] * 2, "stop": 1},
            "stop = 1 .* true or false",
        ),
        ({"kind": "waypoints", "points": "here"}, "points"),
        ({"kind": "task-space", "positions": [[0.5, 0.0]]}, "positions .* points of 3 numbers"),
        (
            {"kind": "task-space", "positions": [[0.5, 0, 0.4]], "ik_seed": 1.0},
            "ik_seed = 1.0 .* integer",
        ),
        ({"kind": "task-space", "positions": [[0.5, 0, 0.4]], "ik_seed": -1}, "ik_seed = -1"),
        ({"kind": "task-space", "positions": [[0.5, 0, 0.4]], "frame": ""}, "frame"),
        ({"kind": "task-space", "positions": [[0.5, 0, 0.4]], "ik_step": 2.0}, "ik_step"),
        ({"kind": "file", "path": 3}, "path = 3 .* a non-empty string"),
        ({"kind": "file", "path": "a\0b.csv"}, "path"),
        ({"kind": "sinusoid", "amplitude": [0.1] * 3}, "amplitude .* a number or 7 numbers"),
        ({"kind": "constant", "position": 0.1}, "position = 0.1 .* 7 numbers"),
    ],
)
def test_bad_tables_are_refused_in_one_line(table, message) -> None:
    with pytest.raises(tp.ParameterError, match=message) as caught:
        build_reference(panda(), table)
    assert "\n" not in str(caught.value)


def test_without_a_table_or_kind_the_default_sinusoid() -> None:
    model = panda()
    expected = tp.default_reference(model)
    for table in (None, {}, {"kind": "sinusoid"}):
        reference = build_reference(model, table)
        assert isinstance(reference, Sinusoid)
        t = np.linspace(0, 5, 11)
        for a, b in zip(reference.sample(t), expected.sample(t)):
            np.testing.assert_array_equal(a, b)
    given = build_reference(model, {"offset": list(READY), "amplitude": 0.1, "omega": 2.0})
    np.testing.assert_allclose(given(0.0)[0], READY)


def test_leaving_the_joint_limits_is_refused_or_clipped_with_a_warning(caplog) -> None:
    model = panda()
    table = {"kind": "sinusoid", "offset": list(READY), "amplitude": 1.0}
    with pytest.raises(tp.ParameterError, match="reference of joint panda_joint4"):
        build_reference(model, table)
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.references"):
        clipped = build_reference(model, {**table, "limits": "clip"}, duration=6.0)
    assert "clipped" in caplog.text
    lower, upper = model.position_limits
    x = clipped.sample(np.linspace(0, 6, 601))[0]
    assert np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12)
    # A finite reference is clipped by a Saturated that keeps sample and duration.
    inner = tp.references.JointLimits(
        lower=np.full(7, -10.0),
        upper=np.full(7, 10.0),
        velocity=np.ones(7),
        acceleration=np.ones(7),
        jerk=np.ones(7),
    )
    move = PointToPoint(READY, READY + np.r_[0, 0, 0, 3.0, 0, 0, 0], inner)
    spec = ReferenceSpec("overshoot", "test", (), lambda m, v: move)
    with caplog.at_level(logging.WARNING):
        held = spec.build(model, {"limits": "clip"})
    assert isinstance(held, Saturated) and held.duration == move.duration
    x, v, _ = held.sample(np.linspace(0, move.duration, 2001))
    assert x[:, 3].max() == pytest.approx(upper[3]) and np.all(v[x[:, 3] >= upper[3], 3] == 0)


def test_a_kind_can_be_registered_once() -> None:
    spec = reference_spec("constant")
    with pytest.raises(ValueError, match="registered already"):
        register(spec)


def test_parameter_specs_convert_values() -> None:
    vector = ParameterSpec("gain", "per-joint", "a gain", low=0.0)
    np.testing.assert_array_equal(vector.check(2, 3), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(vector.check(np.array([1, 2, 3]), 3), [1.0, 2.0, 3.0])
    with pytest.raises(tp.ParameterError):
        vector.check(np.array([True, False, True]), 3)
    points = ParameterSpec("p", "points", "points", width=3, min_points=2)
    assert points.check([[0, 0, 0], [1, 2, 3]], 7).shape == (2, 3)
    with pytest.raises(tp.ParameterError, match="at least 2 points of 3 numbers"):
        points.check([[0, 0, 0], [1, 2]], 7)  # ragged
    assert ParameterSpec("n", "integer", "n", low=0, low_inclusive=True).check(np.int64(3), 1) == 3


def test_parameter_names_do_not_shadow_the_runs_own_options() -> None:
    # A scenario's [run] table and `tsmc-pin simulate` already have these; a reference
    # parameter of the same name could not become a --NAME option beside them.
    run = {"duration", "dt", "seed", "noise", "q0", "v0", "controller", "urdf", "config", "kind"}
    for spec in REFERENCES.values():
        assert not run & set(spec.parameter_names), spec.name

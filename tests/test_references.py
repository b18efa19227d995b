"""References: exact derivatives, per-joint parameters, vectorized sampling, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc_pin.errors import ParameterError
from tsmc_pin.references import PAPER_REFERENCE, Constant, Sinusoid


def test_paper_reference_is_0_2_plus_2_sin_2t():
    for t in (0.0, 0.3, 1.7, 9.99):
        x, v, a = PAPER_REFERENCE(t)
        assert x == pytest.approx(0.2 + 2 * np.sin(2 * t), abs=1e-15)
        assert v == pytest.approx(4 * np.cos(2 * t), abs=1e-15)
        assert a == pytest.approx(-8 * np.sin(2 * t), abs=1e-14)
    assert PAPER_REFERENCE.size is None


def test_sinusoid_derivatives_match_finite_differences():
    ref = Sinusoid(
        offset=[0.1, -0.2, 0.0],
        amplitude=[1.0, 0.5, 2.0],
        omega=[1.0, 3.0, 0.5],
        phase=[0.0, 0.4, -1.0],
    )
    assert ref.size == 3
    rng = np.random.default_rng(0)
    h = 1e-6
    for t in rng.uniform(0, 10, 20):
        _, v, a = ref(t)
        xp, vp, _ = ref(t + h)
        xm, vm, _ = ref(t - h)
        np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-7)


def test_sample_equals_pointwise_calls():
    ref = Sinusoid(offset=0.2, amplitude=[1.0, 2.0], omega=2.0)
    times = np.linspace(0, 3, 31)
    xs, vs, as_ = ref.sample(times)
    assert xs.shape == (31, 2)
    for k, t in enumerate(times):
        x, v, a = ref(t)
        np.testing.assert_allclose(xs[k], x, atol=1e-15)
        np.testing.assert_allclose(vs[k], v, atol=1e-15)
        np.testing.assert_allclose(as_[k], a, atol=1e-14)


def test_constant_reference():
    ref = Constant([0.1, 0.2])
    x, v, a = ref(1.0)
    np.testing.assert_array_equal(x, [0.1, 0.2])
    np.testing.assert_array_equal(v, [0.0, 0.0])
    np.testing.assert_array_equal(a, [0.0, 0.0])
    xs, vs, _ = ref.sample(np.arange(4.0))
    assert xs.shape == (4, 2) and np.all(vs == 0)
    assert Constant(0.5).size is None and ref.size == 2


@pytest.mark.parametrize(
    "kwargs",
    [
        {"offset": float("nan")},
        {"amplitude": [1.0, float("inf")]},
        {"omega": "fast"},
        {"amplitude": [1.0, 2.0], "omega": [1.0, 2.0, 3.0]},
        {"phase": [[0.0]]},
    ],
)
def test_sinusoid_refuses_bad_parameters(kwargs):
    with pytest.raises(ParameterError):
        Sinusoid(**kwargs)


def test_reference_parameters_are_immutable():
    ref = Sinusoid(offset=[0.0, 1.0])
    with pytest.raises(AttributeError):
        ref.offset = 2.0  # type: ignore[misc]

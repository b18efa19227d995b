"""Metrics against closed-form values."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc_pin import metrics


@pytest.fixture
def sine():
    t = np.linspace(0.0, 2 * np.pi, 20001)
    return t, np.column_stack([np.sin(t), 0.5 * np.ones_like(t)])


def test_iae_ise_rms_of_known_signals(sine):
    t, e = sine
    np.testing.assert_allclose(metrics.iae(t, e), [4.0, np.pi], rtol=1e-7)
    np.testing.assert_allclose(metrics.ise(t, e), [np.pi, 0.25 * 2 * np.pi], rtol=1e-7)
    np.testing.assert_allclose(metrics.rms(t, e), [np.sqrt(0.5), 0.5], rtol=1e-7)


def test_max_abs_final_uses_the_last_window(sine):
    t, e = sine
    window = metrics.max_abs_final(t, e, window=np.pi / 2)  # last quarter: sin in [-1, 0]
    np.testing.assert_allclose(window, [1.0, 0.5], atol=1e-6)
    short = metrics.max_abs_final(t, e, window=0.1)
    assert short[0] == pytest.approx(np.sin(0.1), rel=1e-3)


def test_settling_time():
    t = np.linspace(0, 10, 1001)
    e = np.column_stack([np.exp(-t), np.zeros_like(t), np.ones_like(t)])
    settled = metrics.settling_time(t, e, tol=1e-2)
    assert settled[0] == pytest.approx(-np.log(1e-2), abs=0.011)
    assert settled[1] == 0.0
    assert np.isnan(settled[2])


def test_total_variation_and_max_abs():
    tau = np.array([[0.0, 1.0], [2.0, 1.0], [-1.0, 1.0], [0.0, -3.0]])
    np.testing.assert_array_equal(metrics.total_variation(tau), [6.0, 4.0])
    np.testing.assert_array_equal(metrics.max_abs(tau), [2.0, 3.0])
    assert metrics.total_variation(tau[:1]).tolist() == [0.0, 0.0]

"""Figures: one PNG per quantity, written atomically, for any number of joints."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc_pin import PAPER_URDF, PinocchioModel
from tsmc_pin.controllers import ComputedTorque
from tsmc_pin.errors import OutputError
from tsmc_pin.plots import plot_result
from tsmc_pin.references import PAPER_REFERENCE
from tsmc_pin.result import Result
from tsmc_pin.simulation import simulate

PNG = b"\x89PNG\r\n\x1a\n"


def test_a_run_without_sliding_variable_gets_three_figures(tmp_path):
    arm = PinocchioModel.from_urdf(PAPER_URDF)
    result = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 0.1)
    paths = plot_result(result, tmp_path / "figs", prefix="ctc_")
    assert [p.name for p in paths] == ["ctc_tracking.png", "ctc_error.png", "ctc_torque.png"]
    assert all(p.read_bytes()[:8] == PNG for p in paths)
    assert not list((tmp_path / "figs").glob("*.tmp"))


def test_many_joints_share_one_panel(tmp_path):
    n, nv = 50, 9
    t = np.linspace(0, 1, n)
    wave = np.sin(np.outer(t, np.arange(1, nv + 1)))
    result = Result(
        t=t,
        q=wave,
        v=wave,
        x=wave,
        e=0.01 * wave,
        q_ref=wave,
        x_ref=wave,
        v_ref=wave,
        a_ref=wave,
        tau=wave,
        s=wave,
    )
    paths = plot_result(result, tmp_path)
    assert len(paths) == 4 and all(p.stat().st_size > 1000 for p in paths)


def test_unwritable_target_is_an_output_error(tmp_path):
    arm = PinocchioModel.from_urdf(PAPER_URDF)
    result = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 0.05)
    (tmp_path / "tracking.png").mkdir()  # a folder where the file should go
    with pytest.raises(OutputError):
        plot_result(result, tmp_path)


def test_an_initial_spike_is_annotated_not_allowed_to_flatten_the_panel():
    import numpy as np
    from matplotlib.figure import Figure

    from tsmc_pin.plots import _fit_after_transient

    t = np.linspace(0.0, 10.0, 1001)
    values = np.sin(t)
    values[0] = 4431.0  # the paper run's first torque
    ax = Figure().subplots()
    ax.plot(t, values)
    _fit_after_transient(ax, t, values)
    low, high = ax.get_ylim()
    assert -1.5 < low < -1.0 and 1.0 < high < 1.5
    assert any("off scale: 4431" in text.get_text() for text in ax.texts)

    calm = Figure().subplots()
    calm.plot(t, np.sin(t))
    before = calm.get_ylim()
    _fit_after_transient(calm, t, np.sin(t))
    assert calm.get_ylim() == before and not calm.texts

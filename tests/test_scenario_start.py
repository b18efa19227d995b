"""Where a run on the paper preset starts when q0 and v0 are not given."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc_pin.scenario import Scenario


@pytest.mark.parametrize(
    "reference",
    [
        {"kind": "point-to-point", "start": [0.3, -0.2, 0.1], "target": [0.5, 0.1, -0.2]},
        {"kind": "waypoints", "points": [[0.3, -0.2, 0.1], [0.5, 0.1, -0.2], [0.0, 0.2, 0.3]]},
    ],
)
def test_a_reference_that_goes_somewhere_starts_at_its_start_on_the_paper_arm(
    reference: dict[str, object],
) -> None:
    run = Scenario(preset="paper", reference=reference, duration=0.05, noise=0.0).build()
    result = run.simulate()
    start = np.asarray(reference.get("start", reference.get("points", [[]])[0]))  # type: ignore[union-attr]
    np.testing.assert_array_equal(result.q[0], start)
    np.testing.assert_array_equal(result.v[0], np.zeros(3))
    assert np.max(np.abs(result.e[0])) == 0.0


@pytest.mark.parametrize("reference", [None, {"offset": 0.2, "amplitude": 2.0, "omega": 2.0}])
def test_a_sinusoid_on_the_paper_arm_starts_at_rest_at_zero_as_in_the_paper(
    reference: dict[str, float] | None,
) -> None:
    result = Scenario(preset="paper", reference=reference, duration=0.05).build().simulate()
    np.testing.assert_array_equal(result.q[0], np.zeros(3))
    assert result.e[0] == pytest.approx(np.full(3, -0.2))


def test_a_given_start_is_kept() -> None:
    reference = {"kind": "point-to-point", "start": [0.3, -0.2, 0.1], "target": [0.5, 0.1, -0.2]}
    result = Scenario(preset="paper", reference=reference, q0=0.0, duration=0.05).build().simulate()
    np.testing.assert_array_equal(result.q[0], np.zeros(3))

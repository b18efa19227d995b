"""The theory of the paper checked against closed-loop runs (``tsmc-pin replicate --evidence``).

:func:`evidence` returns, as one JSON-friendly report:

* ``reaching_law_derived``, ``reaching_law_printed``: noise-free nominal runs of the TSMC (16)
  (q0 = v0 = 0, 2 s): how far ṡ (eq. 12, with the plant's acceleration) is from the reaching
  law of (17), and from (15); the same on 1000 random states; and the finite difference of the
  recorded s on a run that starts on s = 0 with ė = -0.5 rad/s (1 s), against 2ė⁻;
* ``reaching_law_discontinuous``: the same run with the discontinuous law (14), against (17)
  with k sign(s) and against (13);
* ``finite_time``: predicted against measured times to the threshold 1e-2 of the reaching and
  sliding phases (eqs. 6 and 8), at dt = 1 ms and 50 us
  (:func:`~tsmc_pin.experiments.theory.finite_time_report`);
* ``comparison``: TSMC (16), eq. (14) and computed torque on the scenario
  (:func:`~tsmc_pin.experiments.paper.comparison`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers import TSMC, DiscontinuousTSMC, reaching_law_residual
from ..descriptions.resources import PAPER_URDF
from ..models import PinocchioModel
from ..references import PAPER_REFERENCE
from ..simulation import simulate
from .paper import PaperScenario, comparison, paper_scenario
from .theory import finite_time_report, reaching_law_check, surface_start


def evidence(scenario: PaperScenario | None = None) -> dict[str, Any]:
    """Check the reaching laws, the finite-time bounds and compare the controllers.

    Args:
        scenario: The scenario of the controller comparison (default:
            :func:`~tsmc_pin.paper_scenario`); the other checks run on the nominal arm.

    Returns:
        The report described in the module docstring.
    """
    scenario = paper_scenario() if scenario is None else scenario
    nominal = PinocchioModel.from_urdf(PAPER_URDF)
    out: dict[str, Any] = {}
    start = surface_start(3.0, 1.5, -0.5, *PAPER_REFERENCE(0.0)[:2])
    for law in ("derived", "printed"):
        controller = TSMC(nominal, law=law)
        run = simulate(nominal, controller, PAPER_REFERENCE, 2.0, q0=0.0, v0=0.0)
        check = reaching_law_check(run, controller, nominal)
        check["random_states_residual"] = reaching_law_residual(nominal, law, 1000, 0)
        on_surface = simulate(nominal, controller, PAPER_REFERENCE, 1.0, q0=start[0], v0=start[1])
        fd = reaching_law_check(on_surface, controller, nominal)
        check["surface_start_rms_residual_fd"] = fd["rms_residual_fd"]
        check["surface_start_rms_two_e_dot"] = float(
            np.sqrt(np.mean((2 * np.minimum(on_surface.e_dot, 0.0)) ** 2))
        )
        out[f"reaching_law_{law}"] = check
    switching = DiscontinuousTSMC(nominal)
    run = simulate(nominal, switching, PAPER_REFERENCE, 2.0, q0=0.0, v0=0.0)
    out["reaching_law_discontinuous"] = reaching_law_check(run, switching, nominal)
    finite: dict[str, Any] = {}
    for dt in (1e-3, 5e-5):
        controller = TSMC(nominal)
        run = simulate(nominal, controller, PAPER_REFERENCE, 3.5, dt=dt, q0=0.0, v0=0.0)
        finite[f"dt={dt:g}"] = finite_time_report(run, controller, eps_s=1e-2, eps_e=1e-2)
    out["finite_time"] = finite
    out["comparison"] = comparison(scenario)
    return out

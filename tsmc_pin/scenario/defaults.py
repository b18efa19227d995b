r"""Defaults of a scenario on any arm: its duration, the TSMC gains, torque limits from the
description and per-link mass uncertainty.

**Why one set of gains fits every arm, and why it is not the paper's.** The TSMC law (16) is a
feedback linearization: on the nominal model it cancels :math:`M`, :math:`C` and :math:`G`, and
each joint's error obeys the same decoupled law :math:`\ddot e = -r(s) -
(\beta\gamma)^{-1}\mathrm{sig}(\dot e)^{2-\gamma}` whatever the arm, its number of joints or its
masses. In continuous time, gains in joint space are therefore model-independent. A digital
controller holds its torque over a sample (the simulator's zero-order hold), and over that step
:math:`M(q)` and :math:`C\dot q + G` move on while :math:`\tau` does not: each joint sees an
acceleration error of about :math:`\tfrac{1}{2}\,\Delta t\,M^{-1}\tfrac{d}{dt}(\dots)`, largest
on light distal links of fast arms, and the steady tracking error is that error divided by the
reaching gains (measured: proportional to :math:`1/k`; with the control re-evaluated at every
integration stage instead, the paper's gains track 2 to 30 joints alike to about 1e-8 rad). With
the paper's gains (:math:`k_1 = k_2 = 35`, :math:`\beta = 3`) and a 1 ms step, the nominal error
over the last second of the default 5 s run is 8.6e-4 rad on the Panda-like arm and 1.9e-3 to
3.8e-3 rad on chains of 5 to 30 joints; with :data:`DEFAULT_GAINS` (:math:`k_1 = k_2 = 300`,
:math:`\beta = 0.5`) it is 8e-5 rad on the Panda-like arm and at most 4.6e-4 rad on every chain
from 2 to 30 joints, and the error settles (to 1e-3 rad) from a 0.1 rad offset in 0.7 s instead
of 3.3 s. Larger gains lower the error further but amplify measurement noise and, once
:math:`k\beta\gamma|\dot e|^{\gamma-1}\Delta t` approaches 1, destabilize the sampled loop (a
30-joint chain diverges at :math:`k = 3000`, :math:`\beta = 3`); :math:`\beta = 0.5` keeps that
product below 1 up to :math:`|\dot e|` of 20 rad/s. What depends on the arm is (a) the torque
the law asks for, which must stay within the motors' efforts (:func:`check_reference_torques`),
and (b) the model error it must reject. ``tests/test_defaults.py`` checks the tracking on chains
of 2 to 30 joints and on the example arms.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np

from .._validation import as_vector
from ..controllers.tsmc import TSMC_SPEC
from ..errors import ModelError, ParameterError
from ..models.base import DynamicsModel, FloatArray
from ..references.checks import _dof_names

logger = logging.getLogger(__name__)

#: Default duration of a run on the default reference, in [s].
DEFAULT_DURATION = 5.0
#: Time in [s] a run goes on after a reference that ends (a move, waypoints, a recording) when
#: no duration is given: the run lasts the reference's duration plus this.
SETTLE_TIME = 0.5
#: TSMC gains for any arm at a 1 ms control step; see the module docstring for the choice.
DEFAULT_GAINS: Mapping[str, float] = MappingProxyType(TSMC_SPEC.arm_gains)
#: The gains of the paper's Section V, for comparison.
PAPER_GAINS: Mapping[str, float] = MappingProxyType(TSMC_SPEC.default_gains())


def default_gains(model: DynamicsModel | None = None) -> dict[str, float]:
    """TSMC gains that track on any arm at a 1 ms step (see the module docstring).

    Args:
        model: The arm. The gains do not depend on it (the law is a feedback linearization);
            it is accepted so callers need not know that.

    Returns:
        ``{"beta", "gamma", "k1", "k2", "rho"}``, keyword arguments of :class:`~tsmc_pin.TSMC`.
    """
    del model
    return dict(DEFAULT_GAINS)


def torque_limits_from_urdf(model: DynamicsModel) -> FloatArray:
    """The URDF's ``effort`` limits, one per degree of freedom, in [N m] or [N].

    Raises:
        ModelError: If a joint has no effort limit, or a zero one (``effort="0"``: a motor
            that can exert no torque is no limit to simulate with), naming the joints.
    """
    effort = np.asarray(model.effort_limits, dtype=np.float64)
    names = _dof_names(model)
    missing = [name for name, value in zip(names, effort) if not np.isfinite(value)]
    zero = [name for name, value in zip(names, effort) if np.isfinite(value) and value <= 0]
    problems = []
    if missing:
        problems.append(f"no effort limit in the URDF for {', '.join(missing)}")
    if zero:
        problems.append(
            f'a zero effort limit (effort="0") in the URDF for {", ".join(zero)}, which is '
            "no usable torque limit"
        )
    if problems:
        raise ModelError(
            "; ".join(problems),
            hint='give each joint <limit effort="..."/> with its motor\'s torque, or pass the '
            "torque limits explicitly",
        )
    return effort.copy()


_PERCENT = re.compile(r"\s*(?:\+-|±|\+/-)?\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*%\s*")


def mass_scales(
    model: DynamicsModel,
    spec: float | str | Sequence[float] | Mapping[str, float] | FloatArray,
    *,
    seed: int | None = 0,
) -> FloatArray:
    """Per-link mass factors for :meth:`~tsmc_pin.DynamicsModel.with_mass_scale`.

    Args:
        model: The arm; one factor per entry of ``model.body_names``.
        spec: One factor for every link (``1.1``); one per link (a sequence, or a string of
            comma-separated numbers ``"1.1,0.9,1.0"``); a mapping from link name to factor
            (others 1); or a percentage ``"10%"`` (also ``"+-10%"``, ``"±10%"``): independent
            factors drawn uniformly in [1 - p/100, 1 + p/100], seeded.
        seed: Seed of the random factors (a percentage only).

    Returns:
        Factors > 0, one per link.

    Raises:
        ParameterError: If the spec is malformed, of the wrong size, names an unknown link,
            gives a factor <= 0 or a percentage of 100 or more.
    """
    names = model.body_names
    n = len(names)
    if isinstance(spec, str):
        match = _PERCENT.fullmatch(spec)
        if match:
            percent = float(match.group(1))
            if not 0 <= percent < 100:
                raise ParameterError("mass uncertainty", spec, "a percentage in [0, 100)")
            rng = np.random.default_rng(seed)
            return 1.0 + rng.uniform(-percent / 100.0, percent / 100.0, n)
        try:
            values = [float(part) for part in spec.split(",")]
        except ValueError:
            raise ParameterError(
                "mass uncertainty", spec, "a factor, comma-separated factors, or a percentage"
            ) from None
        spec = values[0] if len(values) == 1 else values
    if isinstance(spec, Mapping):
        unknown = [key for key in spec if key not in names]
        if unknown:
            raise ParameterError("mass scale link", unknown, f"links of the model: {list(names)}")
        factors = np.array([float(spec.get(name, 1.0)) for name in names])
    else:
        factors = as_vector("mass scale", spec, n, broadcast=True)
    if not np.all(np.isfinite(factors)) or np.any(factors <= 0):
        raise ParameterError("mass scale", spec, "finite factors > 0")
    return factors

r"""Nonsingular terminal sliding mode controllers: continuous (eq. 16) and discontinuous (eq. 14).

The sliding variable is the nonsingular terminal sliding surface of eq. (11),

.. math::

    s = e + \beta\,\mathrm{sig}(\dot e)^{\gamma}, \qquad
    \mathrm{sig}(y)^{\gamma} = |y|^{\gamma}\,\mathrm{sign}(y), \qquad 1 < \gamma < 2,

and along the closed loop (eq. 12)

.. math::

    \dot s = \dot e + \beta\gamma\,\mathrm{diag}(|\dot e|^{\gamma-1})\,\ddot e, \qquad
    \ddot e = M^{-1}(\tau - C\dot q - G) - \ddot q_d.

**Derivation of the law.** The proof (17) needs the state-weighted reaching law

.. math::

    \dot s = -\beta\gamma\,\mathrm{diag}(|\dot e|^{\gamma-1})\,r(s), \qquad
    r(s) = k_1 s + k_2\,\mathrm{sig}(s)^{\rho} \;\text{(16)} \quad\text{or}\quad
    r(s) = k\,\mathrm{sign}(s) \;\text{(14)}.

Setting the two expressions of :math:`\dot s` equal and dividing by
:math:`\beta\gamma|\dot e|^{\gamma-1}` (using :math:`\dot e / |\dot e|^{\gamma-1} =
\mathrm{sig}(\dot e)^{2-\gamma}`) gives :math:`\ddot e = -r(s) - (\beta\gamma)^{-1}
\mathrm{sig}(\dot e)^{2-\gamma}`, i.e.

.. math::

    \tau = C\dot q + G + M\,\bigl(\ddot q_d - r(s) - (\beta\gamma)^{-1}
           \mathrm{sig}(\dot e)^{2-\gamma}\bigr).

The paper prints :math:`|\dot e|^{2-\gamma}` in place of :math:`\mathrm{sig}(\dot e)^{2-\gamma}`
(eqs. 14 and 16). With it, :math:`\dot s = \dot e - |\dot e| -\beta\gamma|\dot e|^{\gamma-1}
r(s)`: the extra term is zero while :math:`\dot e \ge 0` and :math:`2\dot e` while
:math:`\dot e < 0`, so (17) does not follow. ``law="derived"`` (the default) implements the
derivation, ``law="printed"`` the formula as printed, so the two can be compared
(:func:`reaching_law_residual` measures the difference).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .base import BoundLaw, InverseDynamicsController, gain_to_json, stacked_gains
from .registry import ControllerSpec, GainSpec

Law = Literal["derived", "printed"]
#: The two forms of the |ė| term: the derivation's sig(ė)^(2-γ), and the paper's |ė|^(2-γ).
LAWS: tuple[str, ...] = ("derived", "printed")

Gain = float | Sequence[float] | FloatArray

# The gains, with the paper's values (Section V) as defaults; k of (14) is our choice, = k1.
BETA = GainSpec("beta", "β", "surface gain", 3.0)
GAMMA = GainSpec("gamma", "γ", "surface exponent", 1.5, low=1.0, high=2.0)
K1 = GainSpec("k1", "k1", "linear reaching gain", 35.0, unit="1/s")
K2 = GainSpec("k2", "k2", "power reaching gain", 35.0)
RHO = GainSpec("rho", "ρ", "power reaching exponent", 0.9, low=0.0, high=1.0)
K = GainSpec("k", "k", "switching gain", 35.0, unit="rad/s^2")


class TerminalSlidingMode(InverseDynamicsController):
    r"""Base of the TSM controllers: the surface (11), eq. (12) and the |ė| term.

    The acceleration law is :math:`a = \ddot q_d - r(s) - (\beta\gamma)^{-1}
    \mathrm{sig}(\dot e)^{2-\gamma}` (see the module docstring), with the reaching law
    :math:`r(s)` of a subclass's :meth:`_reach`. Here :meth:`_bind` evaluates :meth:`_reach`
    as it is written; :class:`TSMC` and :class:`DiscontinuousTSMC` evaluate theirs fused into
    the law (a subclass of those two changes the reaching law by writing its own
    :meth:`_bind`; overriding only ``_reach`` there raises :class:`TypeError`).
    """

    def __init__(self, model: DynamicsModel, beta: Gain, gamma: Gain, law: Law) -> None:
        super().__init__(model)
        if law not in LAWS:
            raise ParameterError("law", law, " or ".join(repr(x) for x in LAWS))
        nv = model.nv
        self.law: Law = law
        self.beta = BETA.check(beta, nv)
        self.gamma = GAMMA.check(gamma, nv)
        self._beta_gamma = self.beta * self.gamma
        self._inv_beta_gamma = 1.0 / self._beta_gamma
        self._gamma_minus_one = self.gamma - 1.0
        self._two_minus_gamma = 2.0 - self.gamma
        self._printed = law == "printed"

    @property
    def has_sliding_variable(self) -> bool:
        return True

    def sliding_variable(
        self, q: FloatArray, v: FloatArray, q_ref: FloatArray, v_ref: FloatArray
    ) -> FloatArray:
        """s = e + β sig(ė)^γ (eq. 11), size ``nv``."""
        e = self.error(q, q_ref)
        de = np.asarray(v, dtype=np.float64) - np.asarray(v_ref, dtype=np.float64)
        return e + self.beta * np.copysign(np.abs(de) ** self.gamma, de)

    def sliding_derivative(self, e_dot: FloatArray, e_ddot: FloatArray) -> FloatArray:
        """ṡ = ė + βγ |ė|^(γ−1) ë (eq. 12), from the error's rate and acceleration."""
        return e_dot + self._beta_gamma * np.abs(e_dot) ** self._gamma_minus_one * e_ddot

    def reaching_law(self, e_dot: FloatArray, s: FloatArray) -> FloatArray:
        """The ṡ the proof (17) assumes: −βγ diag(|ė|^(γ−1)) r(s)."""
        return -self._beta_gamma * np.abs(e_dot) ** self._gamma_minus_one * self._reach(s)

    def _reach(self, s: FloatArray) -> FloatArray:
        """The reaching law r(s) of (16) or (14)."""
        raise NotImplementedError(f"{type(self).__name__} defines no reaching law")

    def reaching_equilibrium(self, d: Any) -> FloatArray:
        """The s where the reaching law balances a matched disturbance: r(s) = d.

        With ë = −r(s) − (βγ)⁻¹ sig(ė)^(2−γ) + d, eq. (12) gives
        ṡ = −βγ diag(|ė|^(γ−1)) (r(s) − d): s moves towards this value wherever ė ≠ 0.

        Args:
            d: Matched disturbance in [rad/s^2] (or [m/s^2]), shape ``(..., nv)``.

        Returns:
            r⁻¹(d), same shape; NaN where no s balances ``d``.
        """
        raise NotImplementedError  # pragma: no cover

    def _sliding(self, error: FloatArray) -> FloatArray:
        # The law's s for many rows of (e, ė) at once: the same operations, so the same numbers.
        n = self.model.nv
        de = error[:, n:]
        return error[:, :n] + self.beta * np.copysign(np.abs(de) ** self.gamma, de)

    #: The attributes the TSM laws read, per joint (stacked per sample in a batch).
    _surface_gains: tuple[str, ...] = ("beta", "gamma", "_two_minus_gamma", "_inv_beta_gamma")

    def _own_gains(self, names: Sequence[str]) -> dict[str, FloatArray]:
        return {name: getattr(self, name) for name in names}

    def _surface(
        self,
        gains: dict[str, FloatArray],
        rows: int | None = None,
        s: FloatArray | None = None,
        powers: FloatArray | None = None,
        factors: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, Callable[[], None]]:
        """The first half of every TSM law, written once for all of them.

        On one row (``rows`` None: arrays ``(n,)``, the gains this controller's) or on
        ``rows`` rows of samples (arrays ``(rows, n)``, the gains stacked per row: the same
        operations on every element). Returns ``(error, s, powers, surface)``:
        ``surface()`` reads ``error = (e, ė)``, computes both powers of |ė| (γ and 2 − γ) in
        one call on the ``(..., 2, n)`` array ``powers`` (ė is kept twice for it), signs them
        (only the first for the printed law), scales the two rows by ``factors`` (default
        ``(β, 1)``: ``powers[..., 0, :]`` becomes β sig(ė)^γ, ``powers[..., 1, :]``
        sig(ė)^(2−γ), or |ė|^(2−γ) when printed) and writes ``s = e + β sig(ė)^γ``. ``s``
        and ``powers`` may be views into a caller's array; the arrays are reused between
        calls.
        """
        n = self.model.nv
        lead = () if rows is None else (rows,)
        gamma, beta = gains["gamma"], gains["beta"]
        exponents = np.stack([gamma, gains["_two_minus_gamma"]], axis=-2)
        if factors is None:
            factors = np.stack([beta, np.ones_like(beta)], axis=-2)
        s = np.empty((*lead, n)) if s is None else s
        powers = np.empty((*lead, 2, n)) if powers is None else powers
        buffer = np.empty((*lead, 3 * n))  # (e, ė, ė)
        error, e = buffer[..., : 2 * n], buffer[..., :n]
        de, de_copy = buffer[..., n : 2 * n], buffer[..., 2 * n :]
        de_twice, ade_twice = _view(buffer[..., n:], (*lead, 2, n)), np.empty((*lead, 2, n))
        scaled_sig = powers[..., 0, :]
        printed = self._printed
        add, multiply, absolute, exp, copysign = np.add, np.multiply, np.abs, np.power, np.copysign

        def surface() -> None:
            de_copy[...] = de
            absolute(de_twice, ade_twice)
            exp(ade_twice, exponents, powers)
            if printed:
                copysign(scaled_sig, de, scaled_sig)
            else:
                copysign(powers, de_twice, powers)
            multiply(factors, powers, powers)
            add(e, scaled_sig, s)

        return error, s, powers, surface

    def _bind(self, jit: bool | None = False) -> BoundLaw:
        # The generic law: a_ref − r(s) − sig(ė)^(2−γ) / (βγ) with the subclass's _reach.
        error, s, powers, surface = self._surface(self._own_gains(self._surface_gains))
        reach, inv_beta_gamma, power = self._reach, self._inv_beta_gamma, powers[1]
        acc = np.empty(self.model.nv)

        def acceleration(a_ref: FloatArray) -> FloatArray:
            surface()
            acc[...] = a_ref - reach(s) - inv_beta_gamma * power
            return acc

        return BoundLaw(error, acceleration, acc, s)

    def _compiled(
        self,
        gains: dict[str, FloatArray],
        rows: int | None,
        continuous: bool,
        gain1: FloatArray,
        gain2: FloatArray,
        rho: FloatArray,
    ) -> BoundLaw | None:
        """The law compiled with numba (:mod:`tsmc_pin._jit`) on one row or on ``rows``
        rows (see :meth:`_surface`), or None without numba."""
        laws = _jit.laws()
        if laws is None:
            return None
        n = self.model.nv
        lead = () if rows is None else (rows,)
        law = laws["tsm"] if rows is None else laws["tsm_rows"]
        error, s, acc = np.zeros((*lead, 2 * n)), np.empty((*lead, n)), np.empty((*lead, n))
        beta, gamma = gains["beta"], gains["gamma"]
        two_minus_gamma, inv_beta_gamma = gains["_two_minus_gamma"], gains["_inv_beta_gamma"]
        printed = self._printed

        def acceleration(a_ref: FloatArray) -> FloatArray:
            law(
                error, a_ref, beta, gamma, two_minus_gamma, inv_beta_gamma, printed,
                continuous, gain1, gain2, rho, s, acc,
            )  # fmt: skip
            return acc

        return BoundLaw(error, acceleration, acc, s, compiled=True)


def _view(array: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """``array`` reshaped without a copy (the laws write through their views)."""
    view = array.reshape(shape)
    assert np.shares_memory(view, array)
    return view


def _gemv(rows: int | None) -> Callable[[FloatArray, FloatArray, FloatArray], Any]:
    """``product(matrix, vector, out)``: ``np.dot`` on one row; on rows, the same
    matrix-vector product for each row (one ``np.matmul`` over stacked matrices), so every
    row gets the bits of the one-row product. One matrix product over the rows would sum in
    another order."""
    if rows is None:
        return np.dot
    matmul = np.matmul

    def product(matrix: FloatArray, vector: FloatArray, out: FloatArray) -> Any:
        return matmul(matrix, vector[..., None], out[..., None])

    return product


class _FusedReaching:
    """For TSMC and DiscontinuousTSMC, whose reaching law is fused into their _bind: a
    subclass that overrides ``_reach`` must write its ``_bind`` too."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "_reach" in cls.__dict__ and "_bind" not in cls.__dict__:
            raise TypeError(
                f"{cls.__name__} overrides _reach of {cls.__mro__[1].__name__}, whose reaching "
                "law is fused into its _bind: subclass TerminalSlidingMode to define a "
                "reaching law of your own"
            )


class TSMC(_FusedReaching, TerminalSlidingMode):
    r"""The continuous nonsingular terminal sliding mode controller of eq. (16).

    .. math::

        \tau = C\dot q + G + M\bigl(\ddot q_d - k_1 s - k_2\,\mathrm{sig}(s)^{\rho}
               - (\beta\gamma)^{-1}\mathrm{sig}(\dot e)^{2-\gamma}\bigr)

    (see the module docstring for the derivation and ``law="printed"``). Every gain is a
    scalar or one value per degree of freedom; the defaults are the paper's (Section V).

    Args:
        model: Nominal dynamics model the law is computed on.
        beta: Surface gain β > 0 (eq. 11).
        gamma: Surface exponent γ in (1, 2).
        k1: Linear reaching gain k1 > 0 in [1/s].
        k2: Power reaching gain k2 > 0.
        rho: Power reaching exponent ρ in (0, 1).
        law: ``"derived"`` (sig(ė)^(2−γ)) or ``"printed"`` (|ė|^(2−γ), as the paper prints).

    Raises:
        InvalidGainError: If a gain is outside its range; the message names it and the range.
        ParameterError: If ``law`` is unknown.
    """

    name = "tsmc"

    def __init__(
        self,
        model: DynamicsModel,
        beta: Gain = BETA.default,
        gamma: Gain = GAMMA.default,
        k1: Gain = K1.default,
        k2: Gain = K2.default,
        rho: Gain = RHO.default,
        law: Law = "derived",
    ) -> None:
        super().__init__(model, beta, gamma, law)
        nv = model.nv
        self.k1 = K1.check(k1, nv)
        self.k2 = K2.check(k2, nv)
        self.rho = RHO.check(rho, nv)
        # a_ref − k1 s − k2 sig(s)^ρ − sig(ė)^(2−γ) / (βγ) as one matrix-vector product.
        self._combination = np.hstack(
            [np.eye(nv), -np.diag(self.k1), -np.diag(self.k2), -np.diag(self._inv_beta_gamma)]
        )

    def _reach(self, s: FloatArray) -> FloatArray:
        return self.k1 * s + self.k2 * np.copysign(np.abs(s) ** self.rho, s)

    #: The attributes the law reads, per joint (stacked per sample in a batch).
    _gains = (*TerminalSlidingMode._surface_gains, "k1", "k2", "rho", "_combination")

    def _bind(self, jit: bool | None = False) -> BoundLaw:
        return self._law(self._own_gains(self._gains), None, jit)

    def _bind_rows(
        self, controllers: Sequence[InverseDynamicsController], jit: bool | None = False
    ) -> BoundLaw | None:
        gains = stacked_gains(controllers, self._gains, options=("law",))
        return self._law(gains, len(controllers), jit)

    def _law(self, gains: dict[str, FloatArray], rows: int | None, jit: bool | None) -> BoundLaw:
        """The law on one row or on ``rows`` rows (see :meth:`TerminalSlidingMode._surface`)."""
        k1, k2, rho = gains["k1"], gains["k2"], gains["rho"]
        if _jit.enabled(jit):
            compiled = self._compiled(gains, rows, True, k1, k2, rho)
            if compiled is not None:
                return compiled
        # One product of the combination matrix with terms = (a_ref, s, sig(s)^ρ,
        # sig(ė)^(2−γ)); the surface writes s and both powers of |ė| straight into terms
        # (the first power, β sig(ė)^γ, is then overwritten by sig(s)^ρ).
        n = self.model.nv
        lead = () if rows is None else (rows,)
        terms = np.empty((*lead, 4 * n))
        a_copy, sig_s = terms[..., :n], terms[..., 2 * n : 3 * n]
        error, s, _, surface = self._surface(
            gains, rows, terms[..., n : 2 * n], _view(terms[..., 2 * n :], (*lead, 2, n))
        )
        acc, combination = np.empty((*lead, n)), gains["_combination"]
        absolute, power, copysign, dot = np.abs, np.power, np.copysign, _gemv(rows)

        def acceleration(a_ref: FloatArray) -> FloatArray:
            surface()
            absolute(s, sig_s)
            power(sig_s, rho, sig_s)
            copysign(sig_s, s, sig_s)
            a_copy[...] = a_ref
            dot(combination, terms, acc)
            return acc

        return BoundLaw(error, acceleration, acc, s)

    def reaching_equilibrium(self, d: Any) -> FloatArray:
        """r⁻¹(d) for r(s) = k1 s + k2 sig(s)^ρ (see the base class), by bisection.

        r is odd and strictly increasing, so the root has the sign of d and its magnitude lies
        in [0, min(|d|/k1, (|d|/k2)^(1/ρ))]; 64 halvings of that bracket leave it at the
        last bit (a finite-gain law has an equilibrium for every d: never NaN).
        """
        d = np.asarray(d, dtype=np.float64)
        size = np.abs(d)
        low = np.zeros_like(size)
        high = np.minimum(size / self.k1, (size / self.k2) ** (1.0 / self.rho))
        for _ in range(64):
            mid = 0.5 * (low + high)
            above = self.k1 * mid + self.k2 * mid**self.rho > size
            high = np.where(above, mid, high)
            low = np.where(above, low, mid)
        return np.copysign(0.5 * (low + high), d)

    def parameters(self) -> dict[str, Any]:
        return {
            "beta": gain_to_json(self.beta),
            "gamma": gain_to_json(self.gamma),
            "k1": gain_to_json(self.k1),
            "k2": gain_to_json(self.k2),
            "rho": gain_to_json(self.rho),
            "law": self.law,
        }


class DiscontinuousTSMC(_FusedReaching, TerminalSlidingMode):
    r"""The discontinuous terminal sliding mode controller of eq. (14).

    .. math::

        \tau = C\dot q + G + M\bigl(\ddot q_d - k\,\mathrm{sign}(s)
               - (\beta\gamma)^{-1}\mathrm{sig}(\dot e)^{2-\gamma}\bigr)

    It reaches the surface in finite time under the reaching law (13), weighted as in (17),
    but its switching term chatters under sampling and noise (compare with :class:`TSMC`).

    Args:
        model: Nominal dynamics model the law is computed on.
        beta: Surface gain β > 0.
        gamma: Surface exponent γ in (1, 2).
        k: Switching gain k > 0 in [rad/s^2] (or [m/s^2]).
        law: ``"derived"`` or ``"printed"`` (see :class:`TSMC`).

    Raises:
        InvalidGainError: If a gain is outside its range.
        ParameterError: If ``law`` is unknown.
    """

    name = "tsmc-discontinuous"

    def __init__(
        self,
        model: DynamicsModel,
        beta: Gain = BETA.default,
        gamma: Gain = GAMMA.default,
        k: Gain = K.default,
        law: Law = "derived",
    ) -> None:
        super().__init__(model, beta, gamma, law)
        self.k = K.check(k, model.nv)

    def _reach(self, s: FloatArray) -> FloatArray:
        return self.k * np.sign(s)

    #: The attributes the law reads, per joint (stacked per sample in a batch).
    _gains = (*TerminalSlidingMode._surface_gains, "k")

    def _bind(self, jit: bool | None = False) -> BoundLaw:
        return self._law(self._own_gains(self._gains), None, jit)

    def _bind_rows(
        self, controllers: Sequence[InverseDynamicsController], jit: bool | None = False
    ) -> BoundLaw | None:
        gains = stacked_gains(controllers, self._gains, options=("law",))
        return self._law(gains, len(controllers), jit)

    def _law(self, gains: dict[str, FloatArray], rows: int | None, jit: bool | None) -> BoundLaw:
        """The law on one row or on ``rows`` rows (see :meth:`TerminalSlidingMode._surface`)."""
        gain = gains["k"]
        if _jit.enabled(jit):
            zeros = np.zeros_like(gain)
            compiled = self._compiled(gains, rows, False, gain, zeros, zeros)
            if compiled is not None:
                return compiled
        # The surface scales its two powers into (β sig(ė)^γ, sig(ė)^(2−γ) / (βγ)).
        n = self.model.nv
        lead = () if rows is None else (rows,)
        factors = np.stack([gains["beta"], gains["_inv_beta_gamma"]], axis=-2)
        error, s, powers, surface = self._surface(gains, rows, factors=factors)
        correction = powers[..., 1, :]
        r, acc = np.empty((*lead, n)), np.empty((*lead, n))
        subtract, multiply, sign = np.subtract, np.multiply, np.sign

        def acceleration(a_ref: FloatArray) -> FloatArray:
            surface()
            sign(s, r)  # r = k sign(s)
            multiply(gain, r, r)
            subtract(a_ref, r, acc)
            subtract(acc, correction, acc)
            return acc

        return BoundLaw(error, acceleration, acc, s)

    def reaching_equilibrium(self, d: Any) -> FloatArray:
        """r⁻¹(d) for r(s) = k sign(s): s = 0 (the sliding mode) where |d| < k, else NaN.

        Where |d| < k the switching term outweighs the disturbance on both sides of s = 0,
        so s is driven to 0 (reached in finite time, in the time scale of the weight); where
        |d| ≥ k no s balances it.
        """
        d = np.asarray(d, dtype=np.float64)
        return np.where(np.abs(d) < self.k, 0.0, np.nan)

    def parameters(self) -> dict[str, Any]:
        return {
            "beta": gain_to_json(self.beta),
            "gamma": gain_to_json(self.gamma),
            "k": gain_to_json(self.k),
            "law": self.law,
        }


#: TSMC gains for any arm at a 1 ms control step, not the paper's: see :mod:`tsmc_pin.defaults`.
ARM_GAINS: dict[str, float] = {"beta": 0.5, "gamma": 1.5, "k1": 300.0, "k2": 300.0, "rho": 0.9}

TSMC_SPEC = ControllerSpec(
    "tsmc",
    TSMC,
    "continuous nonsingular terminal sliding mode control, eq. (16)",
    (BETA, GAMMA, K1, K2, RHO),
    laws=LAWS,
    arm_gains=ARM_GAINS,
)
DISCONTINUOUS_TSMC_SPEC = ControllerSpec(
    "tsmc-discontinuous",
    DiscontinuousTSMC,
    "discontinuous terminal sliding mode control, eq. (14)",
    (BETA, GAMMA, K),
    laws=LAWS,
)


def reaching_law_residual(
    model: DynamicsModel,
    law: Law = "derived",
    samples: int = 1000,
    seed: int = 0,
    *,
    max_speed: float = 5.0,
) -> float:
    """Largest |ṡ_achieved − ṡ_(17)| of :class:`TSMC` over seeded random states.

    For each sample (configuration uniform in [−π, π] per joint in tangent coordinates,
    velocities and reference velocities uniform in ±``max_speed``, reference accelerations
    uniform in ±4 ``max_speed``), the law's torque is applied to ``model`` itself (a nominal,
    noise-free plant), the acceleration comes from :meth:`DynamicsModel.forward_dynamics`,
    ṡ_achieved from eq. (12), and ṡ_(17) = −βγ diag(|ė|^(γ−1)) (k1 s + k2 sig(s)^ρ).
    The paper's gains are used.

    Args:
        model: The model (both the controller's and the plant's).
        law: ``"derived"`` (the residual is rounding error) or ``"printed"`` (it is 2|ė| where
            ė < 0).
        samples: Number of random states.
        seed: Seed of :func:`numpy.random.default_rng`.
        max_speed: Largest sampled joint speed in [rad/s].

    Returns:
        The largest absolute residual over the samples and joints, in [1/s] (units of ṡ).

    Raises:
        ParameterError: If ``samples`` < 1 or ``law`` is unknown.
    """
    if int(samples) < 1:
        raise ParameterError("samples", samples, "an integer >= 1")
    controller = TSMC(model, law=law)
    rng = np.random.default_rng(seed)
    nv = model.nv
    worst = 0.0
    for _ in range(int(samples)):
        q = model.configuration(rng.uniform(-np.pi, np.pi, nv))
        q_ref = model.configuration(rng.uniform(-np.pi, np.pi, nv))
        v = rng.uniform(-max_speed, max_speed, nv)
        v_ref = rng.uniform(-max_speed, max_speed, nv)
        a_ref = rng.uniform(-4 * max_speed, 4 * max_speed, nv)
        tau = controller.torque(q, v, q_ref, v_ref, a_ref)
        a = model.forward_dynamics(q, v, tau)
        e_dot = v - v_ref
        achieved = controller.sliding_derivative(e_dot, a - a_ref)
        assert controller.s is not None  # set by torque()
        target = controller.reaching_law(e_dot, controller.s)
        worst = max(worst, float(np.max(np.abs(achieved - target))))
    return worst

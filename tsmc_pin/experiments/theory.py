r"""Checks that a simulated run obeys the theory of Sections III and IV.

**Reaching law.** Along the closed loop the sliding variable must obey the law the proof (17)
uses, :math:`\dot s = -\beta\gamma\,\mathrm{diag}(|\dot e|^{\gamma-1})\,r(s)`.
:func:`reaching_law_check` measures :math:`\dot s` two ways on a :class:`~tsmc_pin.Result`:
from the plant's true acceleration at each sample (eq. 12 with the applied torque), and by
central finite differences of the recorded :math:`s`.

**Finite time.** The convergence has two phases, each with its own bound:

1. *Reaching* (:math:`s \to 0`). Per joint, in the time scale
   :math:`\theta_i(t) = \int_0^t \beta_i\gamma_i|\dot e_i|^{\gamma_i-1}\,dt`, the reaching law
   is exactly the fast TSM of (5)/(6) with :math:`x = s_i`, :math:`\alpha = k_1`,
   :math:`\beta = k_2`, :math:`\gamma = \rho`:
   :math:`d s_i / d\theta = -k_1 s_i - k_2\,\mathrm{sig}(s_i)^{\rho}`, so :math:`s_i = 0` once
   :math:`\theta_i = T_r = \frac{1}{k_1(1-\rho)}\ln\frac{k_1|s_i(0)|^{1-\rho}+k_2}{k_2}`
   (eq. 6, second form; eq. 8 with :math:`V = \tfrac12 s_i^2` gives the same value). In real
   time the bound holds only divided by the smallest weight :math:`\beta\gamma|\dot e|^{\gamma-1}`,
   which vanishes where :math:`\dot e = 0`: the paper's (17) has no real-time bound, and the
   check is made in :math:`\theta`.
2. *Sliding* (:math:`e \to 0` on :math:`s = 0`). Then :math:`\dot e = -\beta^{-1/\gamma}
   \mathrm{sig}(e)^{1/\gamma}`, the TSM (5) with :math:`\beta' = \beta^{-1/\gamma}`,
   :math:`\gamma' = 1/\gamma`, reaching :math:`e = 0` in real time
   :math:`T_s = \frac{|e_r|^{1-1/\gamma}}{\beta^{-1/\gamma}(1 - 1/\gamma)}` (eq. 6, first form)
   from the error :math:`e_r` at the reaching instant.

Both phases only approach exact zero in continuous time; a sampled run is compared at a small
threshold ε with the predicted time to reach ε, :math:`T(x_0) - T(\varepsilon)`.

**Model error: a matched disturbance and a finite-gain equilibrium.** The plant
:math:`M\ddot q + h = \tau` (:math:`h = C\dot q + G`) differs from the controller's model
:math:`\hat M, \hat h`. Under the applied torque the plant's acceleration is the model's plus

.. math::

    d = M^{-1}(\tau - h) - \hat M^{-1}(\tau - \hat h)
      = -\hat M^{-1}\bigl[(M - \hat M)\,\ddot q + (h - \hat h)\bigr],

(the second form from :math:`M\ddot q + h = \tau = \hat M \hat M^{-1}(\tau - \hat h) + \hat h`,
with :math:`\ddot q` the plant's acceleration). The law (16) makes
:math:`\hat M^{-1}(\tau - \hat h) = \ddot q_d - r(s) - (\beta\gamma)^{-1}
\mathrm{sig}(\dot e)^{2-\gamma}` (on the measured state), so
:math:`\ddot e = -r(s) - (\beta\gamma)^{-1}\mathrm{sig}(\dot e)^{2-\gamma} + d` and eq. (12)
gives

.. math::

    \dot s = -\beta\gamma\,\mathrm{diag}(|\dot e|^{\gamma-1})\,\bigl(r(s) - d\bigr).

:math:`d` enters exactly where the control does (the input map :math:`M^{-1}` of a fully
actuated arm is invertible): it is a *matched* disturbance. Since r is strictly increasing
(slope ≥ k1), s is driven towards :math:`s^* = r^{-1}(d)`
(:meth:`~tsmc_pin.controllers.TSMC.reaching_equilibrium`); the weight
:math:`\beta\gamma|\dot e|^{\gamma-1}` only sets how fast. On the shifted surface
:math:`e + \beta\,\mathrm{sig}(\dot e)^{\gamma} = s^*` the error follows :math:`s^*` instead
of reaching 0. :func:`disturbance_equilibrium` computes d, :math:`s^*` and that error from a run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.tsmc import TSMC, TerminalSlidingMode
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from ..result import Result


def fast_tsm_time(x0: Any, alpha: Any, beta: Any, gamma: Any) -> FloatArray:
    """Eq. (6), second form: time for ẋ = −αx − β sig(x)^γ to go from x0 to 0."""
    x0, alpha, beta, gamma = (np.asarray(a, dtype=np.float64) for a in (x0, alpha, beta, gamma))
    return np.log((alpha * np.abs(x0) ** (1 - gamma) + beta) / beta) / (alpha * (1 - gamma))


def tsm_time(x0: Any, beta: Any, gamma: Any) -> FloatArray:
    """Eq. (6), first form: time for ẋ = −β sig(x)^γ to go from x0 to 0."""
    x0, beta, gamma = (np.asarray(a, dtype=np.float64) for a in (x0, beta, gamma))
    return np.abs(x0) ** (1 - gamma) / (beta * (1 - gamma))


def lyapunov_time_bound(v0: float, alpha: float, beta: float, gamma: float) -> float:
    """Eq. (8): settling-time bound of V̇ + αV + βV^γ ≤ 0 from V(0) = v0."""
    return float(np.log((alpha * v0 ** (1 - gamma) + beta) / beta) / (alpha * (1 - gamma)))


def reaching_law_check(
    result: Result, controller: TerminalSlidingMode, plant: DynamicsModel
) -> dict[str, float]:
    """Measure how well ṡ along ``result`` follows the reaching law of (17).

    Meant for a noise-free run (the recorded s is then the true one).

    Args:
        result: A run of ``controller`` on ``plant``.
        controller: The TSM controller that produced it (TSMC or DiscontinuousTSMC).
        plant: The plant it ran on.

    Returns:
        ``max_residual_exact``: max |ṡ_achieved − ṡ_(17)| with ṡ_achieved from eq. (12) and the
        plant's acceleration under the applied torque, at every sample; ``relative_exact`` the
        same divided by max |ṡ_(17)|; ``rms_relative_fd``: RMS of the central-difference ṡ of the
        recorded s minus ṡ_(17), divided by the RMS of ṡ_(17) (a discretization-limited
        figure, O(dt) under zero-order hold); ``rms_residual_fd`` the same without the
        division, in [1/s]. On a run that starts on the surface with ė < 0 (see
        :func:`surface_start`) the printed law's finite-difference residual is the RMS of 2ė,
        the derived law's is O(dt). ``max_residual_unweighted``: max |ṡ_achieved − (−r(s))|,
        against the reaching laws as printed, (13) ṡ = −k sign(s) and (15)
        ṡ = −k1 s − k2 sig(s)^ρ, which omit the weight βγ|ė|^(γ−1).

    Raises:
        ParameterError: If the result has no sliding variable or too few samples.
    """
    if result.s is None or len(result.t) < 3:
        raise ParameterError("result", result, "a run of a TSM controller with >= 3 samples")
    n = len(result.t) - 1  # the last row's torque was not applied
    achieved = np.empty((n, result.nv))
    target = np.empty((n, result.nv))
    for k in range(n):
        a = plant.forward_dynamics(result.q[k], result.v[k], result.tau[k])
        e_dot = result.v[k] - result.v_ref[k]
        achieved[k] = controller.sliding_derivative(e_dot, a - result.a_ref[k])
        target[k] = controller.reaching_law(e_dot, result.s[k])
    exact = float(np.max(np.abs(achieved - target)))
    unweighted = float(np.max(np.abs(achieved + controller._reach(result.s[:n]))))
    scale = float(np.max(np.abs(target))) or 1.0
    dt = np.diff(result.t)
    fd = (result.s[2:] - result.s[:-2]) / (dt[1:] + dt[:-1])[:, None]
    fd_error = fd - target[1:n]
    rms_target = float(np.sqrt(np.mean(target[1:n] ** 2))) or 1.0
    rms_fd = float(np.sqrt(np.mean(fd_error**2)))
    return {
        "max_residual_exact": exact,
        "relative_exact": exact / scale,
        "rms_residual_fd": rms_fd,
        "rms_relative_fd": rms_fd / rms_target,
        "max_residual_unweighted": unweighted,
    }


def surface_start(
    beta: float, gamma: float, e_dot0: float, x_ref0: Any, v_ref0: Any
) -> tuple[FloatArray, FloatArray]:
    """Initial (x0, v0) on the surface s = 0 with error rate ``e_dot0`` on every joint.

    ``e0 = -β sig(ė0)^γ`` makes ``s(0) = e0 + β sig(ė0)^γ = 0``. With ``e_dot0 < 0`` the whole
    sliding phase has ė < 0, where the printed law (16) departs from the reaching law.
    """
    e0 = -beta * np.copysign(abs(e_dot0) ** gamma, e_dot0)
    x0 = np.asarray(x_ref0, dtype=np.float64) + e0
    v0 = np.asarray(v_ref0, dtype=np.float64) + e_dot0
    return x0, v0


def finite_time_report(
    result: Result, controller: TSMC, eps_s: float = 1e-6, eps_e: float = 1e-6
) -> list[dict[str, Any]]:
    """Per joint: measured reaching and sliding times against eqs. (6)/(8).

    Args:
        result: A noise-free run of ``controller`` on the nominal plant.
        controller: The continuous TSMC that produced it.
        eps_s: Threshold on |s| that counts as "reached".
        eps_e: Threshold on |e| that counts as "converged".

    Returns:
        One dict per joint with ``s0``; ``theta_reach_predicted`` (θ-time from s0 to eps_s),
        ``theta_reach_bound`` (θ-time to exact 0, eqs. 6/8), ``theta_reach_measured``,
        ``t_reach_measured`` [s]; ``e_reach`` (the error at the reaching instant);
        ``t_slide_predicted`` (real time from e_reach to eps_e), ``t_slide_bound`` (to exact 0,
        eq. 6) and ``t_slide_measured`` [s]. Times are NaN when the threshold is never met.
    """
    if result.s is None:
        raise ParameterError("result", result, "a run of a TSM controller")
    e_dot = result.e_dot
    weight = controller._beta_gamma * np.abs(e_dot) ** controller._gamma_minus_one
    dt = np.diff(result.t)[:, None]
    theta = np.vstack(
        [np.zeros((1, result.nv)), np.cumsum(0.5 * (weight[1:] + weight[:-1]) * dt, 0)]
    )
    rows = []
    for j, name in enumerate(result.joint_names):
        k1, k2, rho = controller.k1[j], controller.k2[j], controller.rho[j]
        beta, gamma = controller.beta[j], controller.gamma[j]
        s0 = float(result.s[0, j])
        row: dict[str, Any] = {"joint": name, "s0": s0}
        row["theta_reach_bound"] = float(fast_tsm_time(s0, k1, k2, rho))
        row["theta_reach_predicted"] = float(
            fast_tsm_time(s0, k1, k2, rho) - fast_tsm_time(eps_s, k1, k2, rho)
        )
        reached = np.flatnonzero(np.abs(result.s[:, j]) <= eps_s)
        if reached.size:
            kr = int(reached[0])
            row["theta_reach_measured"] = float(theta[kr, j])
            row["t_reach_measured"] = float(result.t[kr])
            e_r = float(result.e[kr, j])
            row["e_reach"] = e_r
            b_slide, g_slide = beta ** (-1.0 / gamma), 1.0 / gamma
            row["t_slide_bound"] = float(tsm_time(e_r, b_slide, g_slide))
            row["t_slide_predicted"] = (
                float(tsm_time(e_r, b_slide, g_slide) - tsm_time(eps_e, b_slide, g_slide))
                if abs(e_r) > eps_e
                else 0.0
            )
            converged = np.flatnonzero(np.abs(result.e[kr:, j]) <= eps_e)
            row["t_slide_measured"] = (
                float(result.t[kr + converged[0]] - result.t[kr]) if converged.size else np.nan
            )
        else:
            row.update(
                theta_reach_measured=np.nan,
                t_reach_measured=np.nan,
                e_reach=np.nan,
                t_slide_bound=np.nan,
                t_slide_predicted=np.nan,
                t_slide_measured=np.nan,
            )
        rows.append(row)
    return rows


def matched_disturbance(result: Result, plant: DynamicsModel, model: DynamicsModel) -> FloatArray:
    """The matched disturbance of a model error along a run.

    ``d_k = FD_plant(q_k, v_k, tau_k) − FD_model(q_k, v_k, tau_k)`` on the true state of each
    sample and the torque applied from it: what the plant's acceleration has that the
    controller's model does not (see the module docstring; it equals
    −M̂⁻¹[(M − M̂) q̈ + (h − ĥ)]).

    Args:
        result: A run on ``plant`` of a controller computed on ``model``.
        plant: The plant it ran on.
        model: The controller's model.

    Returns:
        d in [rad/s^2] (or [m/s^2]), shape ``(N − 1, nv)``: one row per applied torque (the
        last sample's torque is never applied).

    Raises:
        ParameterError: If the result has fewer than 2 samples or does not fit the models.
    """
    plant_acceleration, model_acceleration = _accelerations(result, plant, model)
    return plant_acceleration - model_acceleration


def _accelerations(
    result: Result, plant: DynamicsModel, model: DynamicsModel
) -> tuple[FloatArray, FloatArray]:
    """Plant's and model's forward dynamics under each applied torque, at the true states."""
    if len(result.t) < 2:
        raise ParameterError("result", result, "a run with >= 2 samples")
    for name, m in (("plant", plant), ("model", model)):
        if (m.nq, m.nv) != (result.nq, result.nv):
            raise ParameterError(
                name, m, f"a model with nq = {result.nq}, nv = {result.nv} (the run's)"
            )
    n = len(result.t) - 1
    a_plant, a_model = np.empty((n, result.nv)), np.empty((n, result.nv))
    for k in range(n):
        q, v, tau = result.q[k], result.v[k], result.tau[k]
        a_plant[k] = plant.forward_dynamics(q, v, tau)
        a_model[k] = model.forward_dynamics(q, v, tau)
    return a_plant, a_model


@dataclass(frozen=True, eq=False)
class DisturbanceEquilibrium:
    """A run's sliding variable against the equilibrium r(s) = d of its matched disturbance.

    Every array has one row per applied torque (``N − 1`` rows, ``nv`` columns but ``t``).

    Attributes:
        t: Sample times in [s].
        d: Matched disturbance (:func:`matched_disturbance`) in [rad/s^2].
        s: Sliding variable e + β sig(ė)^γ on the true state.
        s_equilibrium: r⁻¹(d), where the reaching law balances d (NaN: no balance).
        weight: βγ|ė|^(γ−1), the rate at which s approaches ``s_equilibrium``.
        law_residual: ṡ − (−weight (r(s) − d)), ṡ from eq. (12) with the plant's acceleration:
            rounding error in a noise-free run, the effect of the noise otherwise.
        e: Tracking error of the run.
        e_equilibrium: The error the surface s = ``s_equilibrium`` alone produces, i.e.
            ė = sig((s_equilibrium − e)/β)^(1/γ) integrated (forward Euler on the run's
            samples) from the run's error at ``start``; equal to ``e`` before.
        start: Time in [s] from which ``e_equilibrium`` is integrated.
    """

    t: FloatArray
    d: FloatArray
    s: FloatArray
    s_equilibrium: FloatArray
    weight: FloatArray
    law_residual: FloatArray
    e: FloatArray
    e_equilibrium: FloatArray
    start: float

    def summary(self, start: float | None = None) -> list[dict[str, float]]:
        """Per joint, over t ≥ ``start`` (default: :attr:`start`).

        Returns:
            One dict per joint: ``max_abs_d``; ``rms_s``, ``rms_s_equilibrium``, ``rms_gap``
            (RMS of s − s_equilibrium) and ``relative_gap`` (``rms_gap / rms_s_equilibrium``);
            ``correlation`` of s with s_equilibrium; ``max_abs_e``, ``max_abs_e_equilibrium``,
            ``rms_e`` and ``relative_e_gap`` (RMS of e − e_equilibrium over RMS of e);
            ``max_abs_law_residual``.
        """
        start = self.start if start is None else float(start)
        window = self.t >= start - 1e-12
        if not np.any(window):
            raise ParameterError("start", start, f"<= the run's last sample {self.t[-1]:g} s")

        def rms(x: FloatArray) -> float:
            return float(np.sqrt(np.mean(x**2)))

        rows = []
        for j in range(self.d.shape[1]):
            d, s, s_eq = (a[window, j] for a in (self.d, self.s, self.s_equilibrium))
            e, e_eq = self.e[window, j], self.e_equilibrium[window, j]
            gap, e_gap = rms(s - s_eq), rms(e - e_eq)
            rows.append(
                {
                    "max_abs_d": float(np.max(np.abs(d))),
                    "rms_s": rms(s),
                    "rms_s_equilibrium": rms(s_eq),
                    "rms_gap": gap,
                    "relative_gap": gap / rms(s_eq) if rms(s_eq) > 0 else float("nan"),
                    "correlation": _correlation(s, s_eq),
                    "max_abs_e": float(np.max(np.abs(e))),
                    "max_abs_e_equilibrium": float(np.max(np.abs(e_eq))),
                    "rms_e": rms(e),
                    "relative_e_gap": e_gap / rms(e) if rms(e) > 0 else float("nan"),
                    "max_abs_law_residual": float(np.max(np.abs(self.law_residual[window, j]))),
                }
            )
        return rows


def _correlation(x: FloatArray, y: FloatArray) -> float:
    """Pearson correlation; NaN when either is constant (or not finite)."""
    x, y = x - np.mean(x), y - np.mean(y)
    norm = float(np.sqrt(np.sum(x**2) * np.sum(y**2)))
    return float(np.sum(x * y) / norm) if norm > 0 else float("nan")


def disturbance_equilibrium(
    result: Result,
    plant: DynamicsModel,
    controller: TerminalSlidingMode,
    start: float = 3.0,
) -> DisturbanceEquilibrium:
    """Compare a run's sliding variable with the equilibrium r⁻¹(d) of its model error.

    See the module docstring: ṡ = −βγ diag(|ė|^(γ−1)) (r(s) − d), so s approaches
    r⁻¹(d) at a rate set by the weight, and the error follows the surface s = r⁻¹(d).

    Args:
        result: A run of ``controller`` on ``plant`` (revolute or prismatic joints).
        plant: The plant it ran on.
        controller: The TSM controller (its ``model`` is the nominal one).
        start: Time in [s] from which the error of the shifted surface is integrated
            (after the transient: 3 s for the paper's run, whose sliding phase reaches
            0.01 rad at 2.4 s).

    Returns:
        The arrays and their :meth:`DisturbanceEquilibrium.summary`.

    Raises:
        ParameterError: If the run is too short, has continuous joints, does not fit the
            models, or ``start`` is outside it.
    """
    if result.nq != result.nv:
        raise ParameterError("result", result, "a run on revolute or prismatic joints only")
    a_plant, a_model = _accelerations(result, plant, controller.model)
    d = a_plant - a_model
    n = d.shape[0]
    t = result.t[:n]
    if not t[0] <= start <= t[-1]:
        raise ParameterError("start", start, f"in [{t[0]:g}, {t[-1]:g}] s (the run)")
    e, e_dot = result.e[:n], result.e_dot[:n]
    beta, gamma = controller.beta, controller.gamma
    s = e + beta * np.copysign(np.abs(e_dot) ** gamma, e_dot)
    s_eq = controller.reaching_equilibrium(d)
    weight = controller._beta_gamma * np.abs(e_dot) ** controller._gamma_minus_one
    s_dot = controller.sliding_derivative(e_dot, a_plant - result.a_ref[:n])  # eq. (12)
    law_residual = s_dot + weight * (controller._reach(s) - d)
    k0 = int(np.searchsorted(t, start - 1e-12))
    e_eq = e.copy()
    for k in range(k0, n - 1):
        x = (s_eq[k] - e_eq[k]) / beta
        e_eq[k + 1] = e_eq[k] + (t[k + 1] - t[k]) * np.copysign(np.abs(x) ** (1.0 / gamma), x)
    return DisturbanceEquilibrium(
        t=t,
        d=d,
        s=s,
        s_equilibrium=s_eq,
        weight=weight,
        law_residual=law_residual,
        e=e,
        e_equilibrium=e_eq,
        start=float(t[k0]),
    )

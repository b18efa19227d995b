"""Cross-validation of the closed-form model against Pinocchio, model checks, and the errata.

Three kinds of checks, over seeded random states (configurations uniform over the joint
ranges, velocities from gentle to large):

* **closed form vs Pinocchio** (paper arm only): every entry M_ij (CRBA), C_i (RNEA with zero
  acceleration minus gravity), G_i, the Coriolis matrix (``computeCoriolisMatrix``) and the
  forward dynamics (ABA) of :class:`~tsmc_pin.PaperModel` ``("corrected")``;
* **model checks** on any Pinocchio model: Property I (M symmetric positive definite, with the
  bounds mu1, mu2 of eq. 2 estimated over the samples), Property II (Ṁ - 2C skew-symmetric,
  with Ṁ from Pinocchio's RNEA derivatives, independently of C), RNEA/ABA consistency, and
  forward kinematics of every link against yourdfpy (and the closed-form planar FK);
* **errata**: the ``"printed"`` closed form, term by term, against the corrected terms (which
  agree with Pinocchio), plus the errors in the paper's other equations found by derivation.

Tolerances are relative: a check passes when its max absolute error is at most
``rtol * max(1, max |reference|)``.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import ParameterError
from .models.base import FloatArray
from .models.paper_model import CORIOLIS_FACTORS, GRAVITY_FACTORS, MASS_FACTORS, PaperModel
from .models.pinocchio_model import PinocchioModel
from .parameters import PaperParameters
from .resources import PAPER_URDF

logger = logging.getLogger(__name__)

#: Relative tolerance of the exact identities (closed form vs Pinocchio, RNEA/ABA, FK).
RTOL = 1e-12
#: Largest joint speed sampled, in [rad/s]; a third of the samples go up to it.
MAX_SPEED = 50.0


@dataclass(frozen=True)
class Check:
    """One verified identity.

    Attributes:
        name: What was compared, e.g. ``"closed form vs Pinocchio: M (CRBA)"``.
        max_abs_error: Largest absolute difference over the samples.
        tolerance: Absolute tolerance it was held to.
        passed: ``max_abs_error <= tolerance``.
        max_rel_error: Largest difference relative to ``max(1, |reference|)``.
        detail: Extra measured figures (bounds, worst entry, ...).
    """

    name: str
    max_abs_error: float
    tolerance: float
    passed: bool
    max_rel_error: float | None = None
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Erratum:
    """A term of the paper that is wrong.

    Attributes:
        term: The term as the paper names it (``"a2"``, ``"C1"``, ``"eq. (16)"``...).
        equation: The paper's equation number.
        printed: What the paper prints.
        corrected: What is right.
        max_abs_error_printed: Measured max error of the printed term (None when it is not a
            number, e.g. a sign convention in the text).
        found: ``"pinocchio"`` (measured against Pinocchio) or ``"derivation"``.
        note: Why, and which entries it affects.
    """

    term: str
    equation: str
    printed: str
    corrected: str
    max_abs_error_printed: float | None
    found: str
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class VerificationReport:
    """Everything :func:`verify` measured."""

    urdf: str
    samples: int
    seed: int
    checks: list[Check] = field(default_factory=list)
    errata: list[Erratum] = field(default_factory=list)
    entries: list[dict[str, Any]] = field(default_factory=list)
    bounds: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when every check passed (errata are findings, not failures)."""
        return all(check.passed for check in self.checks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "urdf": self.urdf,
            "samples": self.samples,
            "seed": self.seed,
            "checks": [c.to_dict() for c in self.checks],
            "errata": [e.to_dict() for e in self.errata],
            "entries": self.entries,
            "bounds": self.bounds,
        }


def sample_states(
    model: PinocchioModel | PaperModel, samples: int, seed: int
) -> tuple[FloatArray, FloatArray]:
    """Seeded random states: positions in [-pi, pi] (or the joint range), mixed-scale speeds.

    Returns:
        ``(Q, V)`` of shapes ``(samples, nq)`` and ``(samples, nv)``.
    """
    rng = np.random.default_rng(seed)
    lower, upper = model.position_limits
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    x = rng.uniform(lower, upper, size=(samples, model.nv))
    speeds = np.array([1.0, 10.0, MAX_SPEED])[np.arange(samples) % 3]
    v = rng.uniform(-1.0, 1.0, size=(samples, model.nv)) * speeds[:, None]
    q = np.array([model.configuration(xi) for xi in x])
    return q, v


def verify(
    urdf: str | Path | None = None,
    *,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    samples: int = 1000,
    seed: int = 0,
    params: PaperParameters | None = None,
) -> VerificationReport:
    """Run the checks and return the report.

    Args:
        urdf: A URDF to check; None for the paper arm, which adds the closed-form comparison
            and the errata.
        package_dirs: Folders for ``package://`` URIs.
        locked_joints: Joints to lock, name -> position in [rad] or [m] (e.g. a gripper;
            mimic joints follow their locked master).
        samples: Number of random states.
        seed: Seed of the random states.
        params: Paper-arm parameters (Table I by default; must match the URDF).

    Raises:
        ParameterError: If ``samples`` is not a positive integer or ``seed`` negative.
        UrdfError: If the URDF cannot be loaded.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError("samples", samples, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    paper = urdf is None
    path = Path(PAPER_URDF if urdf is None else urdf)
    model = PinocchioModel.from_urdf(path, package_dirs=package_dirs, locked_joints=locked_joints)
    report = VerificationReport(urdf=str(path), samples=int(samples), seed=int(seed))
    q, v = sample_states(model, samples, seed)
    rng = np.random.default_rng(seed + 1)
    tau = rng.uniform(-50.0, 50.0, size=(samples, model.nv))
    if paper:
        closed = PaperModel("corrected", params)
        _closed_form_checks(report, model, closed, q, v, tau)
    _property_checks(report, model, q, v)
    _dynamics_consistency(report, model, q, v, tau)
    _kinematics_checks(
        report, model, path, package_dirs, q, PaperModel("corrected", params) if paper else None
    )
    if paper:
        report.errata = find_errata(model, q, v, params)
    return report


# Closed form vs Pinocchio.


def _closed_form_checks(
    report: VerificationReport,
    model: PinocchioModel,
    closed: PaperModel,
    q: FloatArray,
    v: FloatArray,
    tau: FloatArray,
) -> None:
    ref = {
        "M": np.array([model.mass_matrix(qi) for qi in q]),
        "C": np.array([model.coriolis(qi, vi) for qi, vi in zip(q, v)]),
        "G": np.array([model.gravity(qi) for qi in q]),
        "Cmat": np.array([model.coriolis_matrix(qi, vi) for qi, vi in zip(q, v)]),
        "FD": np.array([model.forward_dynamics(qi, vi, ti) for qi, vi, ti in zip(q, v, tau)]),
    }
    ours = {
        "M": np.array([closed.mass_matrix(qi) for qi in q]),
        "C": np.array([closed.coriolis(qi, vi) for qi, vi in zip(q, v)]),
        "G": np.array([closed.gravity(qi) for qi in q]),
        "Cmat": np.array([closed.coriolis_matrix(qi, vi) for qi, vi in zip(q, v)]),
        "FD": np.array([closed.forward_dynamics(qi, vi, ti) for qi, vi, ti in zip(q, v, tau)]),
    }
    names = {
        "M": "closed form vs Pinocchio: M(q) (CRBA)",
        "C": "closed form vs Pinocchio: C(q,q̇)q̇ (RNEA)",
        "G": "closed form vs Pinocchio: G(q) (RNEA)",
        "Cmat": "closed form vs Pinocchio: C(q,q̇) matrix (computeCoriolisMatrix)",
        "FD": "closed form vs Pinocchio: forward dynamics (ABA)",
    }
    for key, name in names.items():
        report.checks.append(_compare(name, ours[key], ref[key]))
    for i in range(3):
        for j in range(3):
            report.entries.append(_entry(f"M{i + 1}{j + 1}", ours["M"][:, i, j], ref["M"][:, i, j]))
    for i in range(3):
        report.entries.append(_entry(f"C{i + 1}", ours["C"][:, i], ref["C"][:, i]))
    for i in range(3):
        report.entries.append(_entry(f"G{i + 1}", ours["G"][:, i], ref["G"][:, i]))


def _compare(name: str, value: FloatArray, reference: FloatArray, rtol: float = RTOL) -> Check:
    error = np.abs(value - reference)
    scale = max(1.0, float(np.max(np.abs(reference))))
    max_abs = float(np.max(error))
    rel = float(np.max(error / np.maximum(1.0, np.abs(reference))))
    tolerance = rtol * scale
    return Check(name, max_abs, tolerance, bool(max_abs <= tolerance), rel)


def _entry(name: str, value: FloatArray, reference: FloatArray) -> dict[str, Any]:
    error = np.abs(value - reference)
    return {
        "entry": name,
        "max_abs_error": float(np.max(error)),
        "max_rel_error": float(np.max(error / np.maximum(1.0, np.abs(reference)))),
        "max_abs_value": float(np.max(np.abs(reference))),
    }


# Properties I and II, and the consistency of Pinocchio's algorithms.


def mass_matrix_derivative(model: PinocchioModel, q: FloatArray, v: FloatArray) -> FloatArray:
    """Ṁ(q, v) = sum_i dM/dq_i v_i from Pinocchio's RNEA derivatives, without using C.

    With zero velocity, RNEA gives tau = M(q) a + G(q), so d(tau)/dq at ``a = e_j`` minus
    d(tau)/dq at ``a = 0`` is d(M e_j)/dq; applied to ``v`` it gives column j of Ṁ.
    """
    zero = np.zeros(model.nv)
    base = pin.computeRNEADerivatives(model.model, model.data, q, zero, zero)[0].copy()
    mdot = np.empty((model.nv, model.nv))
    for j in range(model.nv):
        unit = np.zeros(model.nv)
        unit[j] = 1.0
        dtau_dq = pin.computeRNEADerivatives(model.model, model.data, q, zero, unit)[0]
        mdot[:, j] = (dtau_dq - base) @ v
    return mdot


def _property_checks(
    report: VerificationReport, model: PinocchioModel, q: FloatArray, v: FloatArray
) -> None:
    masses = np.array([model.mass_matrix(qi) for qi in q])
    asym = np.abs(masses - np.transpose(masses, (0, 2, 1)))
    scale = max(1.0, float(np.max(np.abs(masses))))
    report.checks.append(
        Check(
            "Property I: M(q) symmetric",
            float(asym.max()),
            RTOL * scale,
            bool(asym.max() <= RTOL * scale),
        )
    )
    eigen = np.linalg.eigvalsh(masses)
    mu1, mu2 = float(eigen.min()), float(eigen.max())
    norms = np.linalg.norm(masses, ord=2, axis=(1, 2))
    report.bounds = {
        "mu1": mu1,
        "mu2": mu2,
        "norm_min": float(norms.min()),
        "norm_max": float(norms.max()),
    }
    report.checks.append(
        Check(
            "Property I: M(q) positive definite (min eigenvalue > 0)",
            max(0.0, -mu1),
            0.0,
            bool(mu1 > RTOL * mu2),  # numerically singular counts as not definite
            detail=f"mu1 = {mu1:.6g}, mu2 = {mu2:.6g} (eq. 2, over the samples)",
        )
    )
    skew = []
    mdot_scale = 1.0
    for qi, vi in zip(q, v):
        mdot = mass_matrix_derivative(model, qi, vi)
        s = mdot - 2.0 * model.coriolis_matrix(qi, vi)
        skew.append(np.abs(s + s.T).max())
        mdot_scale = max(mdot_scale, float(np.abs(mdot).max()))
    worst = float(max(skew))
    report.checks.append(
        Check(
            "Property II: Ṁ - 2C skew-symmetric (Ṁ from RNEA derivatives)",
            worst,
            RTOL * 10 * mdot_scale,
            bool(worst <= RTOL * 10 * mdot_scale),
            detail=f"max |Ṁ| = {mdot_scale:.4g}",
        )
    )


def _dynamics_consistency(
    report: VerificationReport,
    model: PinocchioModel,
    q: FloatArray,
    v: FloatArray,
    tau: FloatArray,
) -> None:
    back = np.empty_like(tau)
    accel = np.empty_like(tau)
    via_crba = np.full_like(tau, np.nan)  # stays NaN (check fails) where M is singular
    condition = 1.0
    for k, (qi, vi, ti) in enumerate(zip(q, v, tau)):
        accel[k] = model.forward_dynamics(qi, vi, ti)
        back[k] = model.inverse_dynamics(qi, vi, accel[k])
        mass = model.mass_matrix(qi)
        condition = max(condition, float(np.linalg.cond(mass)))
        try:
            via_crba[k] = np.linalg.solve(mass, ti - model.nonlinear_effects(qi, vi))
        except np.linalg.LinAlgError:
            logger.warning("M(q) is singular at q = %s", qi)
    report.checks.append(_compare("RNEA(q, q̇, ABA(q, q̇, τ)) = τ", back, tau, RTOL * 10))
    diff = np.abs(via_crba - accel)
    worst = float(np.max(diff)) if np.all(np.isfinite(diff)) else float("inf")
    tol = RTOL * condition * max(1.0, float(np.abs(accel).max()))
    report.checks.append(
        Check(
            "ABA = M⁻¹(τ - C q̇ - G) from CRBA and RNEA",
            worst,
            tol,
            bool(worst <= tol),
            detail=f"tolerance scaled by the largest condition number of M, {condition:.3g}",
        )
    )


def _kinematics_checks(
    report: VerificationReport,
    model: PinocchioModel,
    path: Path,
    package_dirs: Sequence[str | Path] | None,
    q: FloatArray,
    closed: PaperModel | None,
) -> None:
    from .urdf import load_yourdfpy

    robot = load_yourdfpy(path, package_dirs)
    n = min(len(q), 200)
    worst = 0.0
    worst_link = ""
    reach = 1.0
    for qi in q[:n]:
        x = model.tangent_coordinates(qi)
        cfg = _yourdfpy_configuration(model, robot, x)
        robot.update_cfg(cfg)
        for link, placement in model.frame_placements(qi).items():
            if link not in robot.link_map:
                continue
            other = robot.get_transform(frame_to=link)
            error = float(np.abs(placement - other).max())
            reach = max(reach, float(np.abs(placement[:3, 3]).max()))
            if error > worst:
                worst, worst_link = error, link
    report.checks.append(
        Check(
            "FK: Pinocchio vs yourdfpy, every link placement",
            worst,
            RTOL * 10 * reach,
            bool(worst <= RTOL * 10 * reach),
            detail=f"{n} configurations; worst link {worst_link or '-'}",
        )
    )
    if closed is None:
        return
    frames = ("link1", "link2", "link3", "tip")
    worst = 0.0
    for qi in q[:n]:
        ours = closed.joint_positions(qi)
        theirs = np.array([model.frame_position(qi, f) for f in frames])
        robot.update_cfg(dict(zip(closed.joint_names, qi)))
        yours = np.array([robot.get_transform(frame_to=f)[:3, 3] for f in frames])
        worst = max(worst, float(np.abs(ours - theirs).max()), float(np.abs(ours - yours).max()))
    report.checks.append(
        Check(
            "FK: closed-form planar vs Pinocchio vs yourdfpy (joints and tip)",
            worst,
            RTOL * 10,
            bool(worst <= RTOL * 10),
            detail=f"{n} configurations",
        )
    )


def _yourdfpy_configuration(model: PinocchioModel, robot: Any, x: FloatArray) -> dict[str, float]:
    cfg = {name: float(value) for name, value in model.locked_joints.items()}
    for joint_id, joint in enumerate(model.model.joints[1:], start=1):
        name = model.model.names[joint_id]
        if name in robot.joint_map and joint.nv == 1:
            cfg[name] = float(x[joint.idx_v])
    return {k: v for k, v in cfg.items() if k in robot.actuated_joint_names}


# Errata.

#: How the paper prints each wrong term, and the correction, keyed by (entry, column).
_PRINTED_TERMS: dict[tuple[str, str], tuple[str, str]] = {
    ("C1", "sin(q3)"): (
        "-b3 q̇3 (2q̇1 + q̇2 + q̇3) sin(q3)",
        "-b3 q̇3 (2q̇1 + 2q̇2 + q̇3) sin(q3)",
    ),
    ("C2", "sin(q2)"): ("-b1 q̇1² sin(q2)", "+b1 q̇1² sin(q2)"),
    ("C2", "sin(q2+q3)"): ("-b2 q̇1² sin(q2 + q3)", "+b2 q̇1² sin(q2 + q3)"),
    ("C2", "sin(q3)"): (
        "-b2 (2q̇1 + q̇2 + q̇3) + sin(q3)  [read as -b2 (2q̇1 + q̇2 + q̇3) sin(q3)]",
        "-b3 q̇3 (2q̇1 + 2q̇2 + q̇3) sin(q3)",
    ),
    ("C3", "sin(q2+q3)"): ("-b2 q̇1² sin(q2 + q3)", "+b2 q̇1² sin(q2 + q3)"),
    ("C3", "sin(q3)"): ("-b3 (q̇1 + q̇2)² sin(q3)", "+b3 (q̇1 + q̇2)² sin(q3)"),
    ("G2", "cos(q1+q2)"): ("k1 cos(q1 + q2)", "k2 cos(q1 + q2)"),
}

_NOTES: dict[tuple[str, str], str] = {
    ("C1", "sin(q3)"): "the b3 term's velocity factor: ∂M13/∂q3 enters with q̇2 as well as q̇1",
    ("C2", "sin(q2)"): "sign: the centrifugal force of joint 1 on joint 2 is +b1 q̇1² sin q2",
    ("C2", "sin(q2+q3)"): "sign, as for the b1 term",
    ("C2", "sin(q3)"): "garbled: coefficient b3 (not b2), a missing factor q̇3, 2q̇2 (not q̇2), "
    "and a stray '+'",
    ("C3", "sin(q2+q3)"): "sign: centrifugal terms on joint 3 are positive",
    ("C3", "sin(q3)"): "sign, as for the b2 term",
    ("G2", "cos(q1+q2)"): "G2 = ∂V/∂q2 has k2 = (m2 Lc2 + m3 L2) g, not k1",
}


def find_errata(
    model: PinocchioModel,
    q: FloatArray,
    v: FloatArray,
    params: PaperParameters | None = None,
) -> list[Erratum]:
    """Compare the printed closed form with Pinocchio term by term; add the derivation errata.

    A printed entry is wrong when it differs from Pinocchio beyond the tolerance; it is then
    localized to its wrong terms by comparing each printed term with the corrected term (the
    corrected terms add up to Pinocchio's value to machine precision).
    """
    printed = PaperModel("printed", params)
    corrected = PaperModel("corrected", params)
    errata: list[Erratum] = []

    # The coefficients: a2 is the only one printed wrong.
    for name, value in printed.coefficients.items():
        error = abs(value - corrected.coefficients[name])
        if error > RTOL * max(1.0, abs(value)):
            affected = [
                f"M{i + 1}{j + 1}"
                for i in range(3)
                for j in range(i, 3)
                if abs(printed._mass_table[i, j, 0] - corrected._mass_table[i, j, 0]) > 0
            ]
            entry_error = max(
                float(
                    np.max(
                        np.abs(
                            [
                                printed.mass_matrix(qi)[int(e[1]) - 1, int(e[2]) - 1]
                                - model.mass_matrix(qi)[int(e[1]) - 1, int(e[2]) - 1]
                                for qi in q
                            ]
                        )
                    )
                )
                for e in affected
            )
            errata.append(
                Erratum(
                    term=name,
                    equation="(19)",
                    printed="J2 + m2 Lc2² + m3 (L2² + Lc3²)",
                    corrected="J2 + J3 + m2 Lc2² + m3 (L2² + Lc3²)",
                    max_abs_error_printed=entry_error,
                    found="pinocchio",
                    note=f"J3 is missing: link 3 turns with joint 2, so its inertia belongs in "
                    f"a2. Makes {', '.join(affected)} wrong by J3 = {error:g} kg m²",
                )
            )

    def by_terms(
        entry: str, ours: FloatArray, theirs: FloatArray, ref: FloatArray, factors: Sequence[str]
    ) -> None:
        entry_error = float(np.max(np.abs(ours.sum(axis=1) - ref)))
        if entry_error <= RTOL * max(1.0, float(np.max(np.abs(ref)))):
            return
        for column, factor in enumerate(factors):
            term_error = float(np.max(np.abs(ours[:, column] - theirs[:, column])))
            if term_error <= RTOL * max(1.0, float(np.max(np.abs(theirs[:, column])))):
                continue
            shown, right = _PRINTED_TERMS.get((entry, factor), ("?", "?"))
            errata.append(
                Erratum(
                    term=f"{entry}, {factor} term",
                    equation="(19)",
                    printed=shown,
                    corrected=right,
                    max_abs_error_printed=term_error,
                    found="pinocchio",
                    note=_NOTES.get((entry, factor), "")
                    + f"; the printed {entry} is off by up to {entry_error:.4g}",
                )
            )

    c_printed = np.array([printed.coriolis_terms(qi, vi) for qi, vi in zip(q, v)])
    c_right = np.array([corrected.coriolis_terms(qi, vi) for qi, vi in zip(q, v)])
    c_ref = np.array([model.coriolis(qi, vi) for qi, vi in zip(q, v)])
    g_printed = np.array([printed.gravity_terms(qi) for qi in q])
    g_right = np.array([corrected.gravity_terms(qi) for qi in q])
    g_ref = np.array([model.gravity(qi) for qi in q])
    for i in range(3):
        by_terms(f"C{i + 1}", c_printed[:, i], c_right[:, i], c_ref[:, i], CORIOLIS_FACTORS)
    for i in range(3):
        by_terms(f"G{i + 1}", g_printed[:, i], g_right[:, i], g_ref[:, i], GRAVITY_FACTORS)
    # The mass matrix's cosine terms are printed right; a check keeps it that way.
    m_printed = np.array([printed.mass_matrix_terms(qi) for qi in q])
    m_right = np.array([corrected.mass_matrix_terms(qi) for qi in q])
    for i in range(3):
        for j in range(i, 3):
            for column in range(1, len(MASS_FACTORS)):
                if np.max(np.abs(m_printed[:, i, j, column] - m_right[:, i, j, column])) > 0:
                    errata.append(
                        Erratum(
                            f"M{i + 1}{j + 1}, {MASS_FACTORS[column]} term",
                            "(19)",
                            "?",
                            "?",
                            None,
                            "pinocchio",
                        )
                    )
    errata.extend(derivation_errata(model, q, v))
    return errata


def derivation_errata(model: PinocchioModel, q: FloatArray, v: FloatArray) -> list[Erratum]:
    """Errors in the paper's other equations, found by derivation (measured where possible)."""
    rng = np.random.default_rng(7)
    printed_form = 0.0
    for qi, vi in zip(q[:100], v[:100]):
        x = rng.standard_normal(model.nv)
        mdot = mass_matrix_derivative(model, qi, vi)
        c = model.coriolis_matrix(qi, vi)
        printed_form = max(printed_form, abs(float(x @ (0.5 * mdot - 2.0 * c) @ x)))
    from .controllers import reaching_law_residual

    samples = min(len(q), 1000)
    printed_law = reaching_law_residual(model, "printed", samples, 0)
    derived_law = reaching_law_residual(model, "derived", samples, 0)
    return [
        Erratum(
            term="Property II",
            equation="(4)",
            printed="xᵀ [½ Ṁ(q) − 2C(q, q̇)] x = 0, ∀x ≠ 0",
            corrected="xᵀ [Ṁ(q) − 2C(q, q̇)] x = 0 (equivalently ½Ṁ − C), ∀x",
            max_abs_error_printed=printed_form,
            found="derivation",
            note="½Ṁ − 2C is not skew-symmetric; the measured figure is max |xᵀ(½Ṁ − 2C)x| on "
            "Pinocchio's M and C for random unit-normal x",
        ),
        Erratum(
            term="reaching law",
            equation="(15) vs (16), (17)",
            printed="ṡ = −k1 s − k2 sig(s)^ρ",
            corrected="ṡ = −βγ diag(|ė|^(γ−1)) (k1 s + k2 sig(s)^ρ)",
            max_abs_error_printed=None,
            found="derivation",
            note="law (16) and the proof (17) give the state-weighted law; reaching (15) "
            "exactly would need |ė|^(1−γ), which is singular at ė = 0",
        ),
        Erratum(
            term="discontinuous reaching law",
            equation="(13) vs (14)",
            printed="(14) reaches ṡ = −k sign(s)",
            corrected="ṡ = −βγ diag(|ė|^(γ−1)) k sign(s)",
            max_abs_error_printed=None,
            found="derivation",
            note="(14) is (16) with k sign(s) in place of k1 s + k2 sig(s)^ρ, so it gives the "
            "state weighting of (15)/(17), not (13); `tsmc-pin replicate --evidence` measures "
            "max |ṡ − ṡ(13)| = 280 on the nominal run from rest",
        ),
        Erratum(
            term="control law, |ė| term",
            equation="(14), (16)",
            printed="... + β⁻¹γ⁻¹ |ė|^(2−γ)",
            corrected="... + β⁻¹γ⁻¹ sig(ė)^(2−γ)",
            max_abs_error_printed=printed_law,
            found="derivation",
            note="with |ė| the term cancels ė in ṡ (12) only while ė ≥ 0; for ė < 0 it "
            "leaves 2ė, so (17) does not follow. The figure is max |ṡ − ṡ(17)| of the printed "
            f"law over {samples} random states (speeds up to 5 rad/s); the derived law gives "
            f"{derived_law:.2g}",
        ),
        Erratum(
            term="Lyapunov derivative",
            equation="(17)",
            printed="V̇ = −sᵀK_x s − sᵀK_y sig(s)^ρ < 0",
            corrected="V̇ ≤ 0: K_x, K_y are only positive semi-definite",
            max_abs_error_printed=None,
            found="derivation",
            note="K_x = βγ diag(|ė|^(γ−1)) k1 vanishes where ė_i = 0; finite-time reaching "
            "needs the extra argument (Feng et al. 2002) that ė = 0, s ≠ 0 is not an attractor",
        ),
    ]

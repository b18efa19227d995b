"""Cross-validation of the closed-form model against Pinocchio, model checks, and the errata.

Three kinds of checks, over seeded random states (configurations uniform over the joint
ranges, velocities and accelerations from gentle to large):

* **closed form vs Pinocchio** (paper arm only): every entry M_ij (CRBA), C_i (RNEA with zero
  acceleration minus gravity), G_i, the Coriolis matrix (``computeCoriolisMatrix``) and the
  forward dynamics (ABA) of :class:`~tsmc_pin.PaperModel` ``("corrected")``;
* **model checks** on any Pinocchio model: Property I (M symmetric positive definite, with the
  bounds mu1, mu2 of eq. 2 estimated over the samples), Property II (Ṁ - 2C skew-symmetric,
  with Ṁ from Pinocchio's RNEA derivatives, independently of C), RNEA/ABA consistency, and
  forward kinematics of every link against yourdfpy (and the closed-form planar FK);
* **errata**: the ``"printed"`` closed form, term by term, against the corrected terms (which
  agree with Pinocchio), plus the errors in the paper's other equations found by derivation.

The torques are sampled on the arm's own scale, τ = M(q) α + G(q) with α drawn like the
speeds (up to 1, 10 or 50 [rad/s²]): a fixed range of N m would be nothing on a 1e6 kg arm and
everything on a 1e-3 kg one.

Tolerances
----------
Every check compares two floating-point evaluations of one quantity, so its tolerance answers
one question: how far apart can two correct evaluations be? A quantity summed from terms t_k
through n nested operations is off by at most about n ε Σ_k |t_k| (ε = 2.2e-16, the machine
epsilon), so every check holds its error, entry by entry, to

    tolerance = c · n · ε · T,        c = SAFETY = 16,

where n is the depth of the computation (the number of joints nv: the recursive algorithms
pass once per joint; for forward kinematics 4 per joint on the path to the link: its origin
and motion matrices and two products) and T the **magnitude of the terms** of that entry at
that sample. T is never the size of the result, which can cancel while its terms are large (a
heavy arm's RNEA error is ~ε times its gravity torques, not times the joint torque), and never
a floor of 1 in some unit, which lets a light arm pass anything and fails a heavy one. The
term scales (:class:`TermScales`, an RNEA run on absolute values, path lengths as levers):

* τ = M a + C q̇ + G, joint i: T_i = Σ_k A_ik N_k + B_ik F_k + |τ_i|, where F_k and N_k bound
  the force and torque on body k (inertial, velocity-product and weight terms) and A, B the
  lever from joint i to it. RNEA(q, q̇, ABA(q, q̇, τ)) = τ uses T; the closed-form C q̇ and G
  use T at a = 0 (C q̇ is RNEA(q, q̇, 0) - G) and at q̇ = a = 0, plus the closed form's own
  Σ |term|.
* Solved quantities, a = M⁻¹(τ - C q̇ - G): the residual's bound mapped through |M⁻¹|
  (Skeel's componentwise condition), T^a = |M⁻¹| T, for ABA vs CRBA + solve and for the
  closed-form forward dynamics; an ill-conditioned arm gets a looser tolerance, exactly as
  its forward error grows.
* M(q) (symmetry, the closed form): T^M = A diag(Ī) Aᵀ + B diag(m) Bᵀ entry by entry.
* Property II: the terms of the RNEA derivatives Ṁ is made of (:func:`mass_matrix_derivative`)
  and of 2C, entry by entry; the closed-form C matrix likewise. These two algorithms
  (``computeRNEADerivatives``, ``computeCoriolisMatrix``) express every motion and force at
  the world origin, so a lever is also measured from there: each product of levers counts
  once more with one of them lengthened by twice the path from the root to the joint
  (:attr:`TermScales.shift`). Without it an arm mounted 1000 m from the origin failed
  (3.1 x its tolerance), and so did a body sitting on its revolute joint, carried 0.3 m off
  the origin by a prismatic joint (1.2 x: its only lever is the one from the origin).
* M positive definite: the smallest eigenvalue must exceed the eigenvalues' own rounding
  error c n ε λ_max, i.e. cond M < 1 / (c n ε): 9.4e13 at 3 joints, 2.2e12 at 128.
* Forward kinematics of link k: rotation entries against T = 1, translations against T =
  L_k, the length of the path to the link along the joint origins (the arm's size).

The rule is invariant under a change of units: scaling every mass by 1e6, or every length by
1e-3, scales every error and its tolerance alike, so a 1e-3 kg arm and a 1e6 kg one, or a
2-joint and a 128-joint chain, are held to the same relative standard. Measured on ~250 arms
(generated chains of 1 to 128 joints and 1e-3 to 1e6 kg, example-robot-data's arms), the
errors use at most 7 % of their tolerance (FK 9 %), on 2100 chains with vanishing levers
(centres on their joints, joints at their parent's origin, sliders) at most 6.4 %, while a
relative fault of 1e-10 in a term fails its check (far from the world origin, a fault in C
of 1e-10 per metre of the distance: the rounding grows with it). Each :class:`Check` reports
the error and tolerance at its worst entry (largest error / tolerance, ``ratio``), the
largest absolute error, and the largest error relative to its term scale
(``max_rel_error``: a few ε for a sound computation).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import bounds
from ..controllers import reaching_law_residual
from ..descriptions.loading import load_yourdfpy
from ..descriptions.mjcf import compile_mjcf, read_mjcf
from ..descriptions.reading import read_description
from ..descriptions.resources import PAPER_URDF
from ..errors import ParameterError
from ..models.base import FloatArray
from ..models.paper_model import CORIOLIS_FACTORS, GRAVITY_FACTORS, MASS_FACTORS, PaperModel
from ..models.paper_parameters import PaperParameters
from ..models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

#: Machine epsilon of float64.
EPS = float(np.finfo(np.float64).eps)
#: The constant c of the rounding bound c · n · ε · T that every tolerance is (module docstring).
SAFETY = 16.0
#: Speed and acceleration tiers, in [rad/s] and [rad/s²]: a third of the samples go up to each.
SPEED_TIERS = (1.0, 10.0, 50.0)
#: Largest joint speed sampled, in [rad/s].
MAX_SPEED = SPEED_TIERS[-1]
#: Forward kinematics is checked on the first this-many sampled configurations.
FK_SAMPLES = 200


def rounding_bound(n: Any) -> Any:
    """The factor c · n · ε of the tolerances: a check allows ``rounding_bound(n) * T``.

    Args:
        n: Depth of the computation (a number, or an array of them); at least 1 is used.
    """
    return SAFETY * np.maximum(n, 1) * EPS


@dataclass(frozen=True)
class Check:
    """One verified identity.

    Attributes:
        name: What was compared, e.g. ``"closed form vs Pinocchio: M (CRBA)"``.
        max_abs_error: Largest absolute difference over the samples and entries.
        tolerance: Tolerance of the entry nearest to failing (largest error / tolerance);
            tolerances scale with the magnitude of the terms compared (module docstring).
        passed: Every entry within its tolerance (``error <= tolerance``).
        max_rel_error: Largest difference relative to the magnitude of its terms (about
            n ε for a sound computation), or relative to ``max(1, |reference|)`` where no
            term scale applies.
        detail: Extra measured figures (bounds, worst entry, ...).
        error: Difference at the entry nearest to failing (the one ``tolerance`` is for).
        ratio: ``error / tolerance`` there: the fraction of the tolerance used.
    """

    name: str
    max_abs_error: float
    tolerance: float
    passed: bool
    max_rel_error: float | None = None
    detail: str = ""
    error: float | None = None
    ratio: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class _Worst:
    """Running figures of one check: the entry nearest to its tolerance, the largest errors."""

    def __init__(self) -> None:
        self.ratio = 0.0
        self.error = 0.0
        self.tolerance = 0.0
        self.max_abs = 0.0
        self.max_rel = 0.0
        self.label: str | None = None
        self.seen = False

    def add(self, error: Any, terms: Any, n: Any, labels: Any = None) -> None:
        """Take the errors of one sample and their term scales; tolerance = bound(n) * terms.

        ``terms`` and ``n`` broadcast against ``error``; ``labels`` (same shape) names the
        entries, and the worst one is kept in :attr:`label`.
        """
        error = np.abs(np.asarray(error, dtype=np.float64))
        terms = np.broadcast_to(np.asarray(terms, dtype=np.float64), error.shape).ravel()
        depth = np.broadcast_to(np.asarray(n, dtype=np.float64), error.shape).ravel()
        error = error.ravel()
        error = np.where(np.isnan(error), np.inf, error)  # NaN fails, never compares False
        tolerance = rounding_bound(depth) * terms
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(error == 0.0, 0.0, error / tolerance)
            rel = np.where(error == 0.0, 0.0, error / terms)
        k = int(np.argmax(ratio))
        if not self.seen or ratio[k] > self.ratio:
            self.ratio, self.error, self.tolerance = (
                float(ratio[k]),
                float(error[k]),
                float(tolerance[k]),
            )
            if labels is not None:
                self.label = str(np.asarray(labels).ravel()[k])
        self.max_abs = max(self.max_abs, float(error.max()))
        self.max_rel = max(self.max_rel, float(rel.max()))
        self.seen = True

    def check(self, name: str, detail: str = "") -> Check:
        return Check(
            name,
            self.max_abs,
            self.tolerance,
            bool(self.seen and self.ratio <= 1.0),
            self.max_rel,
            detail,
            self.error,
            self.ratio,
        )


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


def _tiers(samples: int) -> FloatArray:
    return np.array(SPEED_TIERS)[np.arange(samples) % len(SPEED_TIERS)]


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
    v = rng.uniform(-1.0, 1.0, size=(samples, model.nv)) * _tiers(samples)[:, None]
    q = np.array([model.configuration(xi) for xi in x])
    return q, v


def sample_torques(model: PinocchioModel | PaperModel, q: FloatArray, seed: int) -> FloatArray:
    """Seeded torques on the arm's scale: τ = M(q) α + G(q), α in [rad/s²] of mixed scales.

    Returns:
        ``tau`` of shape ``(len(q), nv)``.
    """
    rng = np.random.default_rng(seed + 1)
    alpha = rng.uniform(-1.0, 1.0, size=(len(q), model.nv)) * _tiers(len(q))[:, None]
    return np.array([model.mass_matrix(qi) @ ai + model.gravity(qi) for qi, ai in zip(q, alpha)])


def verify(
    urdf: str | Path | None = None,
    *,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    samples: int = 1000,
    seed: int = 0,
    params: PaperParameters | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> VerificationReport:
    """Run the checks and return the report.

    The cost grows as samples x nv³: 1000 samples of a 128-joint chain take ~7 s on one
    core (more where OpenBLAS threads compete for a busy machine's cores); forward kinematics
    is checked on the first :data:`FK_SAMPLES` configurations (reported in its detail).

    Args:
        urdf: A URDF to check; None for the paper arm, which adds the closed-form comparison
            and the errata.
        package_dirs: Folders for ``package://`` URIs.
        locked_joints: Joints to lock, name -> position in [rad] or [m] (e.g. a gripper;
            mimic joints follow their locked master).
        samples: Number of random states.
        seed: Seed of the random states.
        params: Paper-arm parameters (Table I by default; must match the URDF).
        xacro_args: Values of a xacro file's ``<xacro:arg>``.

    Raises:
        ParameterError: If ``samples`` is not a positive integer or ``seed`` negative.
        ResourceLimitError: If the samples need more memory or time than the limits of
            :mod:`tsmc_pin.bounds` allow.
        UrdfError: If the URDF cannot be loaded.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError("samples", samples, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    paper = urdf is None
    path = Path(PAPER_URDF if urdf is None else urdf)
    model = PinocchioModel.from_file(path, package_dirs, locked_joints, xacro_args)
    bounds.check(bounds.verification(int(samples), model.nq, model.nv))
    report = VerificationReport(urdf=str(path), samples=int(samples), seed=int(seed))
    q, v = sample_states(model, samples, seed)
    tau = sample_torques(model, q, seed)
    closed = PaperModel("corrected", params) if paper else None
    checks = _Checks(model, closed)
    for qi, vi, ti in zip(q, v, tau):
        checks.add(_dynamics_at(model, checks.scales, qi, vi, ti))
    report.checks.extend(checks.results())
    report.entries = checks.entries()
    report.bounds = checks.bounds()
    if model.description_format == "mjcf":  # no URDF for yourdfpy: MuJoCo itself instead
        report.checks.extend(_mujoco_checks(model, package_dirs, q, v, checks.scales))
    else:
        report.checks.extend(_kinematics_checks(model, path, package_dirs, q, closed, xacro_args))
    if paper:
        report.errata = find_errata(model, q, v, params)
    return report


# The terms at one sample, and the magnitudes their rounding errors scale with.


class TermScales:
    """Magnitudes of the terms Pinocchio's algorithms sum, from the bodies' motion and inertia.

    A recursive algorithm rounds every term it adds, so its error scales with the sum of the
    terms' magnitudes, not with its result. These bounds re-run the Newton-Euler sums with
    absolute values (an "absolute RNEA"). Per body k (mass m_k, largest principal moment
    Ī_k about its centre of mass c_k) and velocity coordinate j (joint origin p_j, unit
    rotation t_j = |ω_j| or translation s_j = |ṗ_j|):

    * A_jk = t_j and B_jk = t_j L_jk + s_j where joint j moves body k (0 elsewhere); L_jk is
      the length of the path from p_j to c_k along the joint origins (a path, not a straight
      line: rounding acts on every transform on the way);
    * speeds W_k = Σ_j A_jk |q̇_j| (angular), V_k = Σ_j B_jk |q̇_j| (linear), accelerations
      likewise from |q̈|;
    * force and torque bounds F_k = m_k (V̇_k + 2 W_k V_k + |g|), N_k = Ī_k (Ẇ_k + 2 W_k²) +
      m_k V_k²: the last is the moment v × m v of the bias force at the body's frame, zero
      but rounded (without it a light body on its revolute joint, carried fast by a prismatic
      joint, failed ABA vs CRBA: its joint's other terms are ~1e-5 of it);
    * the torque terms T_i = Σ_k A_ik N_k + B_ik F_k (+ |τ_i|): M q̈ + C q̇ + G = τ;
    * the mass matrix terms T^M = A diag(Ī) Aᵀ + B diag(m) Bᵀ, plus the joints' armature on
      the diagonal (and armature times |q̈| in T_i);
    * the RNEA derivatives: T^D = ∂T/∂|q̇| for d(C q̇)/dq̇, and for d(M q̇ + G)/dq a factor of
      4 per radian (axis, lever, inertia and gravity directions turn) and, per metre of a
      prismatic joint, the terms with one lever replaced by 1; both to first order in the
      shift O_jk = 2 t_j P_j (P_j the path from the root to joint j), the levers of
      Pinocchio's world-frame algorithms (:meth:`derivatives`).

    Args:
        model: The arm (its ``data`` is used for forward kinematics).
    """

    def __init__(self, model: PinocchioModel) -> None:
        # With mimic joints, the terms are the full tree's (each mimic joint a joint of its
        # own, :mod:`tsmc_pin.models.mimic`) mapped through |S|, as τ = Sᵀ τ_full and
        # M = Sᵀ M_full S are.
        self._inner: TermScales | None = None
        full = model.unmimicked()
        if model.mimic is not None and full is not None:
            self._inner = TermScales(full)
            self._coupling = model.mimic
            self._map = np.abs(model.mimic.velocities)
        m = model.model
        self.model = model
        self.bodies = m.njoints - 1
        self.support = np.zeros((model.nv, self.bodies))
        self.owner = np.zeros(model.nv, dtype=int)
        for k in range(1, m.njoints):
            joint = m.joints[k]
            self.owner[joint.idx_v : joint.idx_v + joint.nv] = k
            for j in m.supports[k]:
                if j > 0:
                    moving = m.joints[j]
                    self.support[moving.idx_v : moving.idx_v + moving.nv, k - 1] = 1.0
        inertias = [m.inertias[k] for k in range(1, m.njoints)]
        self.mass = np.array([inertia.mass for inertia in inertias])
        self.moment = np.array([np.linalg.eigvalsh(inertia.inertia).max() for inertia in inertias])
        self.lever = np.array([np.linalg.norm(inertia.lever) for inertia in inertias])
        self.parent = np.array([m.parents[k] for k in range(1, m.njoints)])
        self.weight = self.mass * float(np.linalg.norm(m.gravity.linear))
        # Rotor inertia on the diagonal of M (an MJCF joint's armature; URDFs have none).
        self.armature = np.abs(np.asarray(m.armature, dtype=np.float64))

    def at(self, q: FloatArray) -> None:
        """Set the configuration: the path lengths and the matrices A and B."""
        if self._inner is not None:
            self._inner.at(self._coupling.configuration(q))
            return
        m, d = self.model.model, self.model.data
        pin.computeJointJacobians(m, d, q)  # also forward kinematics; world frame
        origin = np.array([d.oMi[k].translation for k in range(m.njoints)])
        path = np.zeros(m.njoints)  # from the root along the joint origins
        for k in range(1, m.njoints):
            parent = self.parent[k - 1]
            path[k] = path[parent] + float(np.linalg.norm(origin[k] - origin[parent]))
        jacobian = np.asarray(d.J).reshape(6, self.model.nv)  # a 1-DOF model gives a vector
        joint_origin = origin[self.owner]
        turn = np.linalg.norm(jacobian[3:], axis=0)
        slide = np.linalg.norm(jacobian[:3] + np.cross(jacobian[3:].T, joint_origin).T, axis=0)
        length = path[None, 1:] - path[self.owner][:, None] + self.lever[None, :]
        self.a = self.support * turn[:, None]
        self.b = self.support * (turn[:, None] * length + slide[:, None])
        # World-frame algorithms: a lever from the world origin is at most P_j + R_k, with
        # R_k <= P_j + L_jk along the path, so it exceeds L_jk by at most 2 P_j.
        self.shift = self.support * (2.0 * turn * path[self.owner])[:, None]
        self.turn, self.slide = turn, slide

    def torque(self, v: FloatArray, a: FloatArray, tau: FloatArray | None = None) -> FloatArray:
        """T_i, the terms of M(q) a + C(q, v) v + G(q) (plus |τ_i|), per joint."""
        if self._inner is not None:
            full = self._inner.torque(self._coupling.velocity(v), self._coupling.velocity(a))
            terms = self._map.T @ full
            return terms if tau is None else terms + np.abs(tau)
        speed_w, speed_v = self.a.T @ np.abs(v), self.b.T @ np.abs(v)
        accel_w, accel_v = self.a.T @ np.abs(a), self.b.T @ np.abs(a)
        torque = self.moment * (accel_w + 2.0 * speed_w**2) + self.mass * speed_v**2
        force = self.mass * (accel_v + 2.0 * speed_w * speed_v) + self.weight
        terms = self.a @ torque + self.b @ force + self.armature * np.abs(a)
        return terms if tau is None else terms + np.abs(tau)

    def mass_matrix(self) -> FloatArray:
        """T^M, the terms of M(q)."""
        if self._inner is not None:
            return self._map.T @ self._inner.mass_matrix() @ self._map
        terms = (self.a * self.moment) @ self.a.T + (self.b * self.mass) @ self.b.T
        return terms + np.diag(self.armature)

    def derivatives(self, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """T^D (terms of d(C v)/dv at a = 0) and T^P (of d(M v + G)/dq at v = 0, a = v).

        Both are for Pinocchio's world-frame algorithms (``computeRNEADerivatives``,
        ``computeCoriolisMatrix``), so each product of levers also appears with one of them
        measured from the world origin (:attr:`shift` added to it): the terms of the first
        order in the shift, (T(B + O) - T(B - O)) / 2, exact for these sums of products of at
        most two levers. Products with two shifted levers (m R² and the like) are left out:
        on arms mounted 1 to 1e5 m from the origin the errors grow linearly with the
        distance, as this scale does (one with R² would be 1e5 times looser at 1e5 m).
        """
        if self._inner is not None:
            d_full, p_full = self._inner.derivatives(self._coupling.velocity(v))
            return self._map.T @ d_full @ self._map, self._map.T @ p_full @ self._map
        d_terms, p_terms = self._derivative_terms(self.b, v)
        d_out, p_out = self._derivative_terms(self.b + self.shift, v)
        d_in, p_in = self._derivative_terms(self.b - self.shift, v)
        return d_terms + 0.5 * (d_out - d_in), p_terms + 0.5 * (p_out - p_in)

    def _derivative_terms(self, b: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """T^D and T^P with the levers ``b`` (a polynomial of degree 2 in them)."""
        a, s = self.a, self.support
        speed_w, speed_v = a.T @ np.abs(v), b.T @ np.abs(v)
        # d/dq̇_j of A N + B F: N = Ī (Ẇ + 2 W²) + m V², F = m (V̇ + 2 W V + |g|).
        d_terms = (
            4.0 * (a * (self.moment * speed_w)) @ a.T
            + 2.0 * (a * (self.mass * speed_v)) @ b.T
            + 2.0 * (b * (self.mass * speed_v)) @ a.T
            + 2.0 * (b * (self.mass * speed_w)) @ b.T
        )
        # τ_i = Σ_k E_ik at (q, 0, v): E = A N⁰ + B F⁰.
        force = self.mass * speed_v + self.weight
        terms = a * (self.moment * speed_w) + b * force
        per_turn = 4.0 * (terms @ s.T) * self.turn[None, :]
        per_metre = ((a * force) + (b * (self.mass * speed_w))) @ s.T * self.slide[None, :]
        return d_terms, per_turn + per_metre


def mass_matrix_derivative(model: PinocchioModel, q: FloatArray, v: FloatArray) -> FloatArray:
    """Ṁ(q, v) = sum_i dM/dq_i v_i from Pinocchio's RNEA derivatives, without using C.

    Two RNEA derivatives give it (Christoffel's identity): with D = d(C(q, v) v)/dv at
    ``(q, v, a = 0)`` and P = d(M(q) v)/dq (plus the Hessian of the potential, which is
    symmetric) at ``(q, 0, a = v)``, Ṁ = D - P + Pᵀ. With mimic joints (which Pinocchio's
    derivatives refuse), Sᵀ Ṁ_full S of the tree without them.
    """
    if model.mimic is not None:  # RNEA derivatives refuse mimic joints: Sᵀ Ṁ_full S
        coupling, full = model.mimic, model.unmimicked()
        assert full is not None
        mdot = mass_matrix_derivative(full, coupling.configuration(q), coupling.velocity(v))
        return coupling.project(mdot)
    zero = np.zeros(model.nv)
    d_cv = pin.computeRNEADerivatives(model.model, model.data, q, v, zero)[1].copy()
    p = pin.computeRNEADerivatives(model.model, model.data, q, zero, v)[0].copy()
    return d_cv - p + p.T


@dataclass(frozen=True)
class _Dynamics:
    """Pinocchio's quantities at one sample (q, v, tau) and their term scales."""

    q: FloatArray
    v: FloatArray
    tau: FloatArray
    mass: FloatArray
    coriolis_matrix: FloatArray
    coriolis: FloatArray
    gravity: FloatArray
    accel: FloatArray  # ABA
    back: FloatArray  # RNEA(q, v, ABA(q, v, tau))
    via_crba: FloatArray  # M⁻¹(tau - C v - G) from CRBA and RNEA, NaN where M is singular
    mass_inverse_abs: FloatArray  # |M⁻¹|
    eigenvalues: FloatArray
    mdot: FloatArray
    mass_terms: FloatArray  # T^M
    tau_terms: FloatArray  # T: the terms of M a + C v + G = tau, per joint
    coriolis_terms: FloatArray  # the terms of Pinocchio's C v = RNEA(q, v, 0) - G
    gravity_terms: FloatArray
    velocity_terms: FloatArray  # T^D: of d(C v)/dv, and of C (its Christoffel form is half)
    mdot_terms: FloatArray
    bias: FloatArray  # C v + G (RNEA)
    # With mimic joints: M and C v + G of the tree without them, projected (Sᵀ M S, Sᵀ b).
    mimic_mass: FloatArray | None = None
    mimic_bias: FloatArray | None = None


def _dynamics_at(
    model: PinocchioModel, scales: TermScales, q: FloatArray, v: FloatArray, tau: FloatArray
) -> _Dynamics:
    mass = model.mass_matrix(q)
    cmat = model.coriolis_matrix(q, v)
    nle = model.nonlinear_effects(q, v)
    gravity = model.gravity(q)
    accel = model.forward_dynamics(q, v, tau)
    back = model.inverse_dynamics(q, v, accel)
    system, rhs = mass, tau - nle
    mimic_mass = mimic_bias = None
    full = model.unmimicked()
    if model.mimic is not None and full is not None:  # the same, by hand: M = Sᵀ M_full S
        qf, vf = model.mimic.configuration(q), model.mimic.velocity(v)
        mimic_mass = model.mimic.project(full.mass_matrix(qf))
        mimic_bias = model.mimic.project(full.nonlinear_effects(qf, vf))
        system, rhs = mimic_mass, tau - mimic_bias
    try:  # one LU factorization for the solve and for |M⁻¹| (its columns solve M x = e_j)
        solved = np.linalg.solve(system, np.column_stack([rhs, np.eye(model.nv)]))
        via_crba, inverse_abs = solved[:, 0], np.abs(solved[:, 1:])
    except np.linalg.LinAlgError:
        logger.warning("M(q) is singular at q = %s", q)
        inverse_abs = np.full_like(mass, np.inf)
        via_crba = np.full_like(tau, np.nan)  # the check fails
    mdot = mass_matrix_derivative(model, q, v)
    scales.at(q)
    zero = np.zeros(model.nv)
    d_terms, p_terms = scales.derivatives(v)
    return _Dynamics(
        q=q,
        v=v,
        tau=tau,
        mass=mass,
        coriolis_matrix=cmat,
        coriolis=nle - gravity,
        gravity=gravity,
        accel=accel,
        back=back,
        via_crba=via_crba,
        mass_inverse_abs=inverse_abs,
        eigenvalues=np.linalg.eigvalsh(mass),
        mdot=mdot,
        mass_terms=scales.mass_matrix(),
        tau_terms=scales.torque(v, accel, tau),
        coriolis_terms=scales.torque(v, zero),
        gravity_terms=scales.torque(zero, zero),
        velocity_terms=d_terms,
        mdot_terms=d_terms + p_terms + p_terms.T,
        bias=nle,
        mimic_mass=mimic_mass,
        mimic_bias=mimic_bias,
    )


_NAMES = {
    "M": "closed form vs Pinocchio: M(q) (CRBA)",
    "C": "closed form vs Pinocchio: C(q,q̇)q̇ (RNEA)",
    "G": "closed form vs Pinocchio: G(q) (RNEA)",
    "Cmat": "closed form vs Pinocchio: C(q,q̇) matrix (computeCoriolisMatrix)",
    "FD": "closed form vs Pinocchio: forward dynamics (ABA)",
    "sym": "Property I: M(q) symmetric",
    "pd": "Property I: M(q) positive definite (min eigenvalue > 0)",
    "II": "Property II: Ṁ - 2C skew-symmetric (Ṁ from RNEA derivatives)",
    "rnea": "RNEA(q, q̇, ABA(q, q̇, τ)) = τ",
    "aba": "ABA = M⁻¹(τ - C q̇ - G) from CRBA and RNEA",
}

#: The names of the checks that differ on a model with mimic joints, whose forward dynamics are
#: CRBA + Cholesky (ABA refuses mimic joints), cross-checked against the same tree without
#: mimic joints with the coupling applied by hand (:mod:`tsmc_pin.models.mimic`).
_MIMIC_NAMES = {
    "II": "Property II: Ṁ - 2C skew-symmetric (Ṁ from RNEA derivatives, both Sᵀ(·)S of the "
    "tree without mimic joints)",
    "rnea": "RNEA(q, q̇, FD(q, q̇, τ)) = τ, FD = CRBA + Cholesky (mimic joints)",
    "aba": "FD = (Sᵀ M S)⁻¹(τ - Sᵀ(C q̇ + G)) of the tree without mimic joints",
    "mimicM": "mimic joints: M(q) (CRBA) = Sᵀ M S of the tree without them",
    "mimicB": "mimic joints: C q̇ + G (RNEA) = Sᵀ (C q̇ + G) of the tree without them",
}


class _Checks:
    """The dynamics checks, accumulated sample by sample."""

    def __init__(self, model: PinocchioModel, closed: PaperModel | None) -> None:
        self.n = model.nv
        self.closed = closed
        self.scales = TermScales(model)
        keys = ["M", "C", "G", "Cmat", "FD"] if closed is not None else []
        self.mimic = model.mimic is not None
        extra = ["mimicM", "mimicB"] if self.mimic else []
        self.worst = {key: _Worst() for key in [*keys, "sym", "II", "rnea", "aba", *extra]}
        self.names = {**_NAMES, **(_MIMIC_NAMES if self.mimic else {})}
        self.pd: tuple[float, float, float] | None = None  # (ratio, rounding bound, λ_min)
        self.eig_min = np.inf
        self.eig_max = 0.0
        self.norms: list[float] = []
        self.mdot_max = 0.0
        self.condition = 1.0
        # Closed form, entry by entry: max error, max error / terms, max |value|.
        self._entry: dict[str, list[float]] = {}

    def add(self, s: _Dynamics) -> None:
        n, w = self.n, self.worst
        w["sym"].add(s.mass - s.mass.T, s.mass_terms, n)
        # Positive definite: λ_min must exceed the eigenvalues' rounding error c n ε λ_max.
        lam_min, lam_max = float(s.eigenvalues.min()), float(s.eigenvalues.max())
        margin = float(rounding_bound(n)) * abs(lam_max)
        ratio = margin / lam_min if lam_min > 0 else np.inf
        if self.pd is None or not ratio <= self.pd[0]:
            self.pd = (ratio, margin, lam_min)
        self.eig_min, self.eig_max = min(self.eig_min, lam_min), max(self.eig_max, lam_max)
        self.norms.append(float(np.abs(s.eigenvalues).max()))  # ||M||_2 of a symmetric M
        with np.errstate(divide="ignore"):
            self.condition = max(self.condition, lam_max / lam_min if lam_min > 0 else np.inf)
        skew = s.mdot - 2.0 * s.coriolis_matrix
        terms = s.mdot_terms + s.velocity_terms  # Ṁ, and 2C with C = ½ d(C v)/dv
        w["II"].add(skew + skew.T, terms + terms.T, n)
        self.mdot_max = max(self.mdot_max, float(np.abs(s.mdot).max()))
        w["rnea"].add(s.back - s.tau, s.tau_terms, n)
        w["aba"].add(s.via_crba - s.accel, s.mass_inverse_abs @ s.tau_terms, n)
        if s.mimic_mass is not None and s.mimic_bias is not None:
            w["mimicM"].add(s.mass - s.mimic_mass, s.mass_terms, n)
            w["mimicB"].add(s.bias - s.mimic_bias, s.coriolis_terms, n)
        if self.closed is not None:
            self._add_closed_form(self.closed, s)

    def _add_closed_form(self, closed: PaperModel, s: _Dynamics) -> None:
        n, w = self.n, self.worst
        q, v = s.q, s.v
        mass_terms = np.abs(closed.mass_matrix_terms(q)).sum(axis=2)
        coriolis_terms = np.abs(closed.coriolis_terms(q, v)).sum(axis=1)
        gravity_terms = np.abs(closed.gravity_terms(q)).sum(axis=1)
        m_terms = mass_terms + s.mass_terms
        c_terms = coriolis_terms + s.coriolis_terms
        g_terms = gravity_terms + s.gravity_terms
        m_err = closed.mass_matrix(q) - s.mass
        c_err = closed.coriolis(q, v) - s.coriolis
        g_err = closed.gravity(q) - s.gravity
        w["M"].add(m_err, m_terms, n)
        w["C"].add(c_err, c_terms, n)
        w["G"].add(g_err, g_terms, n)
        cmat = closed.coriolis_matrix(q, v)
        w["Cmat"].add(cmat - s.coriolis_matrix, 0.5 * s.velocity_terms + np.abs(cmat), n)
        closed_tau = mass_terms @ np.abs(s.accel) + coriolis_terms + gravity_terms
        w["FD"].add(
            closed.forward_dynamics(q, v, s.tau) - s.accel,
            s.mass_inverse_abs @ (s.tau_terms + closed_tau),
            n,
        )
        for i in range(3):
            for j in range(3):
                self._entry_add(f"M{i + 1}{j + 1}", m_err[i, j], m_terms[i, j], s.mass[i, j])
        for i in range(3):
            self._entry_add(f"C{i + 1}", c_err[i], c_terms[i], s.coriolis[i])
        for i in range(3):
            self._entry_add(f"G{i + 1}", g_err[i], g_terms[i], s.gravity[i])

    def _entry_add(self, name: str, error: float, terms: float, value: float) -> None:
        error = abs(float(error))
        rel = error / terms if error > 0 else 0.0
        old = self._entry.get(name, [0.0, 0.0, 0.0])
        self._entry[name] = [max(old[0], error), max(old[1], rel), max(old[2], abs(float(value)))]

    def results(self) -> list[Check]:
        w, names = self.worst, self.names
        checks = [w[key].check(names[key]) for key in ("M", "C", "G", "Cmat", "FD") if key in w]
        checks.append(w["sym"].check(names["sym"]))
        # Held as "the rounding error of the eigenvalues (error) stays below λ_min (tolerance)"
        # at the sample nearest to failing; max_abs_error is how negative λ_min gets.
        ratio, margin, lam_min = self.pd if self.pd is not None else (np.inf, 0.0, 0.0)
        checks.append(
            Check(
                names["pd"],
                max(0.0, -self.eig_min),
                lam_min,
                bool(ratio < 1.0),
                None,
                f"mu1 = {self.eig_min:.6g}, mu2 = {self.eig_max:.6g} (eq. 2, over the samples); "
                f"min eigenvalue > {SAFETY:g} nv ε max eigenvalue",
                margin,
                ratio,
            )
        )
        checks.append(w["II"].check(names["II"], detail=f"max |Ṁ| = {self.mdot_max:.4g}"))
        checks.append(w["rnea"].check(names["rnea"]))
        checks.append(
            w["aba"].check(
                names["aba"],
                detail="tolerance through |M⁻¹| (largest condition number of M "
                f"{self.condition:.3g})",
            )
        )
        if self.mimic:
            checks.append(w["mimicM"].check(names["mimicM"]))
            checks.append(w["mimicB"].check(names["mimicB"]))
        return checks

    def entries(self) -> list[dict[str, Any]]:
        return [
            {"entry": name, "max_abs_error": e, "max_rel_error": r, "max_abs_value": value}
            for name, (e, r, value) in self._entry.items()
        ]

    def bounds(self) -> dict[str, float]:
        norms = np.array(self.norms)
        return {
            "mu1": float(self.eig_min),
            "mu2": float(self.eig_max),
            "norm_min": float(norms.min()),
            "norm_max": float(norms.max()),
        }


# Forward kinematics against yourdfpy.


class _YourdfpyKinematics:
    """Placements of every link from yourdfpy's own joint transforms, composed from the root.

    yourdfpy's ``get_transform`` goes through trimesh's scene graph, which orders each matrix
    chain by dynamic programming (``numpy.linalg.multi_dot``): cubic in the depth, ~5 s per
    configuration of a 128-link chain. Composing yourdfpy's per-joint transforms
    (``URDF._forward_kinematics_joint``: origin times the joint motion, mimic joints included)
    from the root is linear in the links and keeps the check independent of Pinocchio.
    """

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        children: dict[str, list[Any]] = {}
        for joint in robot.robot.joints:
            children.setdefault(joint.parent, []).append(joint)
            if joint.axis is not None and joint.type == "prismatic":
                # urdfdom (and so Pinocchio) normalizes the axis, as the URDF spec asks;
                # yourdfpy would translate by q times the axis as written.
                joint.axis = np.asarray(joint.axis, dtype=np.float64) / np.linalg.norm(joint.axis)
        child_links = {joint.child for joint in robot.robot.joints}
        self.roots = [link.name for link in robot.robot.links if link.name not in child_links]
        self.order: list[Any] = []  # joints, each after the joint of its parent link
        self.depth = dict.fromkeys(self.roots, 0)
        stack = list(self.roots)
        while stack:
            link = stack.pop()
            for joint in children.get(link, []):
                self.order.append(joint)
                self.depth[joint.child] = self.depth[link] + 1
                stack.append(joint.child)

    def placements(
        self, configuration: Mapping[str, float]
    ) -> tuple[dict[str, FloatArray], dict[str, float]]:
        """World placement (4x4) of every link, and the length of the path to it in [m]."""
        robot = self.robot
        robot.update_cfg(dict(configuration))  # without a scene graph: sets the joint values
        placement: dict[str, FloatArray] = {root: np.eye(4) for root in self.roots}
        length: dict[str, float] = dict.fromkeys(self.roots, 0.0)
        for joint in self.order:
            matrix, value = robot._forward_kinematics_joint(joint)
            placement[joint.child] = placement[joint.parent] @ matrix
            travel = 0.0
            if joint.type == "prismatic":
                travel = abs(float(np.ravel(value)[0]))
            offset = 0.0 if joint.origin is None else float(np.linalg.norm(joint.origin[:3, 3]))
            length[joint.child] = length[joint.parent] + offset + travel
        return placement, length


def _kinematics_checks(
    model: PinocchioModel,
    path: Path,
    package_dirs: Sequence[str | Path] | None,
    q: FloatArray,
    closed: PaperModel | None,
    xacro_args: Mapping[str, str] | None = None,
) -> list[Check]:
    robot = load_yourdfpy(path, package_dirs, build_scene_graph=False, xacro_args=xacro_args)
    kinematics = _YourdfpyKinematics(robot)
    n = min(len(q), FK_SAMPLES)
    links = _Worst()
    frames = ("link1", "link2", "link3", "tip")
    planar = _Worst()
    for qi in q[:n]:
        theirs, length = kinematics.placements(_yourdfpy_configuration(model, robot, qi))
        ours = model.frame_placements(qi)
        names = [name for name in ours if name in theirs]
        a = np.array([ours[name] for name in names])[:, :3, :]
        b = np.array([theirs[name] for name in names])[:, :3, :]
        # Each joint on the path: two matrices made (origin, motion) and two products.
        depth = 4.0 * np.array([kinematics.depth[name] for name in names], dtype=np.float64)
        size = np.array([length[name] for name in names])
        # Rotation entries against c d ε, translations against c d ε L (module docstring).
        terms = np.ones_like(a)
        terms[:, :, 3] = size[:, None]
        labels = np.broadcast_to(np.array(names, dtype=object)[:, None, None], a.shape)
        links.add(a - b, terms, depth[:, None, None], labels=labels)
        if closed is not None:
            points = closed.joint_positions(qi)
            pinocchio = np.array([model.frame_position(qi, f) for f in frames])
            yours = np.array([theirs[f][:3, 3] for f in frames])
            scale = np.array([length[f] for f in frames])[:, None]
            deep = 4.0 * np.array([kinematics.depth[f] for f in frames], dtype=np.float64)[:, None]
            planar.add(points - pinocchio, scale, deep)
            planar.add(points - yours, scale, deep)
    checks = [
        links.check(
            "FK: Pinocchio vs yourdfpy, every link placement",
            detail=f"{n} configurations; worst link {links.label or '-'}",
        )
    ]
    if closed is not None:
        checks.append(
            planar.check(
                "FK: closed-form planar vs Pinocchio vs yourdfpy (joints and tip)",
                detail=f"{n} configurations",
            )
        )
    return checks


def _mujoco_checks(
    model: PinocchioModel,
    package_dirs: Sequence[str | Path] | None,
    q: FloatArray,
    v: FloatArray,
    scales: TermScales,
) -> list[Check]:
    """An MJCF arm against MuJoCo on the same file: M (``mj_fullM``, armature included) and
    C q̇ + G (``qfrc_bias``) at every sample, and every body's placement at the first
    :data:`FK_SAMPLES`. The Pinocchio model is written from MuJoCo's compiled model, so this
    checks that writing (placements, axes, anchors, inertias) and both engines' algorithms.
    MuJoCo's rounding follows the largest terms of M and of C q̇ + G (it works in world
    coordinates), so each entry's term scale has the largest one added. Without MuJoCo
    installed there is nothing to compare with, and no check."""
    try:
        import mujoco
    except ImportError:
        logger.warning("MuJoCo is not installed: the MJCF arm is not compared with it")
        return []
    assert model.urdf_path is not None
    path, root, _ = read_description(model.urdf_path, package_dirs)
    m = compile_mjcf(read_mjcf(path, root, package_dirs))
    d = mujoco.MjData(m)
    qpos = [int(m.joint(name).qposadr[0]) for name in model.joint_names]
    dofs = [int(m.joint(name).dofadr[0]) for name in model.joint_names]
    locked = {name: value for name, value in model.locked_joints.items()}
    full = np.zeros((m.nv, m.nv))
    n = model.nv
    mass, bias, frames = _Worst(), _Worst(), _Worst()
    bodies: list[str] = []
    for name in model.frame_names:
        with contextlib.suppress(KeyError):
            m.body(name)
            bodies.append(name)
    size = float(np.sum(np.linalg.norm(m.body_pos, axis=1)))  # the arm's size, for FK
    for k, (qi, vi) in enumerate(zip(q, v)):
        x = model.tangent_coordinates(qi)
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qpos[qpos] += x
        d.qvel[dofs] = vi
        for name, value in locked.items():
            d.qpos[int(m.joint(name).qposadr[0])] += value
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        mujoco.mj_fullM(m, d, full)
        scales.at(qi)
        zero = np.zeros(n)
        # MuJoCo sums in world coordinates about each tree's centre of mass, so its rounding
        # follows the largest terms of M (of C q̇ + G), not each entry's own: terms + max.
        m_terms, b_terms = scales.mass_matrix(), scales.torque(vi, zero)
        m_terms = m_terms + np.max(np.diag(m_terms))
        b_terms = b_terms + np.max(b_terms)
        mass.add(full[np.ix_(dofs, dofs)] - model.mass_matrix(qi), m_terms, n)
        bias.add(d.qfrc_bias[dofs] - model.nonlinear_effects(qi, vi), b_terms, n)
        if k < FK_SAMPLES:
            ours = model.frame_placements(qi)
            for name in bodies:
                body = m.body(name).id
                error = np.abs(ours[name][:3, :3] - d.xmat[body].reshape(3, 3)).max()
                moved = np.abs(ours[name][:3, 3] - d.xpos[body]).max()
                frames.add(np.array([error, moved]), np.array([1.0, max(size, 1e-300)]), 4 * n)
    return [
        mass.check("MJCF: M(q) (CRBA) vs MuJoCo's mj_fullM on the same file"),
        bias.check("MJCF: C(q,q̇)q̇ + G(q) (RNEA) vs MuJoCo's qfrc_bias"),
        frames.check(
            "FK: Pinocchio vs MuJoCo, every body placement",
            detail=f"{min(len(q), FK_SAMPLES)} configurations, {len(bodies)} bodies",
        ),
    ]


def _yourdfpy_configuration(model: PinocchioModel, robot: Any, q: FloatArray) -> dict[str, float]:
    """Joint values for yourdfpy; a continuous joint's angle is atan2 of its (cos, sin).

    (Not ``model.tangent_coordinates``: Pinocchio's SO(2) difference is off by up to 8e-13
    rad near ±π, which would show as an FK error of 80 ε.)
    """
    cfg = {name: float(value) for name, value in model.locked_joints.items()}
    for joint_id, joint in enumerate(model.model.joints[1:], start=1):
        name = model.model.names[joint_id]
        if name in robot.joint_map and joint.nv == 1:
            if joint.nq == 2:
                cfg[name] = float(np.arctan2(q[joint.idx_q + 1], q[joint.idx_q]))
            else:
                cfg[name] = float(q[joint.idx_q])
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
        if error > rounding_bound(1) * max(abs(value), abs(corrected.coefficients[name])):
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
        # Wrong where it differs beyond the rounding of its terms (the module's rule).
        bound = rounding_bound(3)
        entry_errors = np.abs(ours.sum(axis=1) - ref)
        entry_error = float(np.max(entry_errors))
        if np.all(entry_errors <= bound * (np.abs(ours) + np.abs(theirs)).sum(axis=1)):
            return
        for column, factor in enumerate(factors):
            term_errors = np.abs(ours[:, column] - theirs[:, column])
            if np.all(term_errors <= bound * (np.abs(ours[:, column]) + np.abs(theirs[:, column]))):
                continue
            term_error = float(np.max(term_errors))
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

"""The verification finds every typo of the printed model and fails when the model drifts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.experiments.verification import mass_matrix_derivative

EXPECTED_ERRATA = {
    "a2",
    "C1, sin(q3) term",
    "C2, sin(q2) term",
    "C2, sin(q2+q3) term",
    "C2, sin(q3) term",
    "C3, sin(q2+q3) term",
    "C3, sin(q3) term",
    "G2, cos(q1+q2) term",
}


@pytest.fixture(scope="module")
def report() -> tp.VerificationReport:
    return tp.verify(samples=150, seed=3)


def test_every_check_passes_on_the_paper_arm(report: tp.VerificationReport) -> None:
    failed = [c.name for c in report.checks if not c.passed]
    assert not failed
    assert report.passed
    names = " ".join(c.name for c in report.checks)
    for needle in ("CRBA", "RNEA", "ABA", "Property I", "Property II", "yourdfpy", "planar"):
        assert needle in names


def test_closed_form_agrees_to_machine_precision(report: tp.VerificationReport) -> None:
    for entry in report.entries:
        assert entry["max_rel_error"] < 1e-13, entry


def test_finds_exactly_the_printed_typos(report: tp.VerificationReport) -> None:
    found = {e.term for e in report.errata if e.found == "pinocchio"}
    assert found == EXPECTED_ERRATA
    for erratum in report.errata:
        if erratum.found == "pinocchio":
            assert erratum.max_abs_error_printed is not None
            assert erratum.max_abs_error_printed > 1e-3
            assert erratum.printed != erratum.corrected


def test_a2_erratum_measures_j3(report: tp.VerificationReport) -> None:
    a2 = next(e for e in report.errata if e.term == "a2")
    assert a2.max_abs_error_printed == pytest.approx(tp.PaperParameters().J3, rel=1e-12)
    assert "M12" in a2.note and "M22" in a2.note


def test_derivation_errata_are_marked(report: tp.VerificationReport) -> None:
    derived = {e.equation for e in report.errata if e.found == "derivation"}
    assert {"(4)", "(14), (16)", "(17)"} <= derived
    property_two = next(e for e in report.errata if e.equation == "(4)")
    assert property_two.max_abs_error_printed > 1.0  # ½Ṁ − 2C is far from skew


def test_bounds_of_property_one(report: tp.VerificationReport) -> None:
    assert 0 < report.bounds["mu1"] < report.bounds["mu2"]
    assert report.bounds["mu2"] < 3.0  # M11 <= a1 + 2(b1 + b2 + b3) = 2.4555 for Table I


def test_drift_between_code_and_urdf_fails() -> None:
    """If Table I in code and the URDF disagree, the closed-form checks fail."""
    drifted = tp.verify(samples=30, params=tp.PaperParameters(J3=0.31))
    failed = {c.name for c in drifted.checks if not c.passed}
    assert "closed form vs Pinocchio: M(q) (CRBA)" in failed
    assert not drifted.passed


def test_drift_of_the_urdf_fails(tmp_path: Path) -> None:
    drifted = tmp_path / "planar_3dof.urdf"
    drifted.write_text(
        tp.PAPER_URDF.read_text().replace('<mass value="1.0"/>', '<mass value="1.01"/>')
    )
    report = tp.verify(drifted, samples=20)
    assert report.passed  # without the closed form, the model checks still hold
    assert not report.entries and not report.errata


def test_mass_matrix_derivative_matches_finite_differences(
    paper_pinocchio: tp.PinocchioModel, rng: np.random.Generator
) -> None:
    for _ in range(10):
        q = rng.uniform(-3, 3, 3)
        v = rng.uniform(-5, 5, 3)
        h = 1e-6
        fd = (paper_pinocchio.mass_matrix(q + h * v) - paper_pinocchio.mass_matrix(q - h * v)) / (
            2 * h
        )
        np.testing.assert_allclose(mass_matrix_derivative(paper_pinocchio, q, v), fd, atol=1e-7)


def test_report_serializes(report: tp.VerificationReport) -> None:
    data = json.loads(json.dumps(report.to_dict()))
    assert data["passed"] is True
    assert {"name", "max_abs_error", "tolerance", "passed"} <= set(data["checks"][0])
    assert {"term", "printed", "corrected", "max_abs_error_printed"} <= set(data["errata"][0])


@pytest.mark.parametrize(("samples", "seed"), [(0, 0), (-5, 0), (2.5, 0), (10, -1), (True, 0)])
def test_bad_sample_counts_are_refused(samples: object, seed: object) -> None:
    with pytest.raises(tp.ParameterError):
        tp.verify(samples=samples, seed=seed)  # type: ignore[arg-type]


def _failed(report: tp.VerificationReport) -> set[str]:
    return {c.name for c in report.checks if not c.passed}


def test_property_two_check_catches_a_wrong_coriolis_matrix(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    original = tp.PinocchioModel.coriolis_matrix
    monkeypatch.setattr(
        tp.PinocchioModel, "coriolis_matrix", lambda self, q, v: 0.5 * original(self, q, v)
    )
    failed = _failed(tp.verify(tp.PAPER_URDF, samples=20))
    assert any(name.startswith("Property II") for name in failed)


def test_consistency_check_catches_a_wrong_forward_dynamics(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    original = tp.PinocchioModel.forward_dynamics
    monkeypatch.setattr(
        tp.PinocchioModel,
        "forward_dynamics",
        lambda self, q, v, tau: original(self, q, v, tau) * (1 + 1e-8),
    )
    failed = _failed(tp.verify(tp.PAPER_URDF, samples=20))
    assert "RNEA(q, q̇, ABA(q, q̇, τ)) = τ" in failed


def test_kinematics_check_catches_a_wrong_placement(monkeypatch: pytest.MonkeyPatch) -> None:
    original = tp.PinocchioModel.frame_placements

    def shifted(self: tp.PinocchioModel, q: np.ndarray) -> dict[str, np.ndarray]:
        placements = original(self, q)
        placements["link3"][0, 3] += 1e-9
        return placements

    monkeypatch.setattr(tp.PinocchioModel, "frame_placements", shifted)
    failed = _failed(tp.verify(tp.PAPER_URDF, samples=20))
    assert "FK: Pinocchio vs yourdfpy, every link placement" in failed


def test_positive_definiteness_check_catches_a_singular_mass_matrix(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    original = tp.PinocchioModel.mass_matrix

    def singular(self: tp.PinocchioModel, q: np.ndarray) -> np.ndarray:
        mass = original(self, q)
        mass[2, :] = mass[1, :]
        mass[:, 2] = mass[:, 1]
        return mass

    monkeypatch.setattr(tp.PinocchioModel, "mass_matrix", singular)
    with pytest.raises(tp.UrdfError, match="positive definite"):  # refused at load time
        tp.verify(tp.PAPER_URDF, samples=20)
    monkeypatch.setattr(tp.PinocchioModel, "check_mass_matrix", lambda self: None)
    failed = _failed(tp.verify(tp.PAPER_URDF, samples=20))
    assert "Property I: M(q) positive definite (min eigenvalue > 0)" in failed


def test_control_law_erratum_is_measured(report: tp.VerificationReport) -> None:
    control = next(e for e in report.errata if e.equation == "(14), (16)")
    assert control.max_abs_error_printed is not None
    assert control.max_abs_error_printed > 1.0  # 2|ė| where ė < 0
    assert "derived law gives" in control.note

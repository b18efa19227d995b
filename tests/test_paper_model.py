"""The closed form of eq. (19): corrected agrees with Pinocchio, printed keeps the paper's typos."""

from __future__ import annotations

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.models.paper_model import coefficients


def random_states(rng: np.random.Generator, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-np.pi, np.pi, size=(n, 3))
    v = rng.uniform(-1, 1, size=(n, 3)) * rng.choice([1.0, 10.0, 50.0], size=(n, 1))
    return q, v


def test_corrected_matches_pinocchio(
    paper_closed_form: tp.PaperModel,
    paper_pinocchio: tp.PinocchioModel,
    rng: np.random.Generator,
) -> None:
    q, v = random_states(rng)
    tau = rng.uniform(-20, 20, size=q.shape)
    for qi, vi, ti in zip(q, v, tau):
        scale = max(1.0, float(np.abs(vi).max()) ** 2)
        np.testing.assert_allclose(
            paper_closed_form.mass_matrix(qi), paper_pinocchio.mass_matrix(qi), rtol=0, atol=1e-14
        )
        np.testing.assert_allclose(
            paper_closed_form.coriolis(qi, vi),
            paper_pinocchio.coriolis(qi, vi),
            rtol=0,
            atol=1e-14 * scale,
        )
        np.testing.assert_allclose(
            paper_closed_form.gravity(qi), paper_pinocchio.gravity(qi), rtol=0, atol=1e-13
        )
        np.testing.assert_allclose(
            paper_closed_form.coriolis_matrix(qi, vi),
            paper_pinocchio.coriolis_matrix(qi, vi),
            rtol=0,
            atol=1e-14 * scale,
        )
        np.testing.assert_allclose(
            paper_closed_form.forward_dynamics(qi, vi, ti),
            paper_pinocchio.forward_dynamics(qi, vi, ti),
            rtol=1e-12,
            atol=1e-11 * scale,
        )


def test_coriolis_matrix_times_velocity_is_the_vector(
    paper_closed_form: tp.PaperModel, rng: np.random.Generator
) -> None:
    q, v = random_states(rng, 50)
    for qi, vi in zip(q, v):
        np.testing.assert_allclose(
            paper_closed_form.coriolis_matrix(qi, vi) @ vi,
            paper_closed_form.coriolis(qi, vi),
            rtol=1e-13,
            atol=1e-12,
        )


def test_term_tables_add_up_to_the_entries(rng: np.random.Generator) -> None:
    for variant in ("corrected", "printed"):
        model = tp.PaperModel(variant)
        q, v = random_states(rng, 20)
        for qi, vi in zip(q, v):
            np.testing.assert_allclose(model.mass_matrix_terms(qi).sum(-1), model.mass_matrix(qi))
            np.testing.assert_allclose(model.coriolis_terms(qi, vi).sum(-1), model.coriolis(qi, vi))
            np.testing.assert_allclose(model.gravity_terms(qi).sum(-1), model.gravity(qi))


def test_printed_differs_exactly_where_the_paper_is_wrong(
    paper_pinocchio: tp.PinocchioModel, rng: np.random.Generator
) -> None:
    printed = tp.PaperModel("printed")
    q, v = random_states(rng, 100)
    wrong_m = np.zeros((3, 3), dtype=bool)
    wrong_c = np.zeros(3, dtype=bool)
    wrong_g = np.zeros(3, dtype=bool)
    for qi, vi in zip(q, v):
        wrong_m |= np.abs(printed.mass_matrix(qi) - paper_pinocchio.mass_matrix(qi)) > 1e-9
        wrong_c |= np.abs(printed.coriolis(qi, vi) - paper_pinocchio.coriolis(qi, vi)) > 1e-9
        wrong_g |= np.abs(printed.gravity(qi) - paper_pinocchio.gravity(qi)) > 1e-9
    # a2 lacks J3: M12 (= M21) and M22 are wrong, everything else in M is right.
    expected_m = np.zeros((3, 3), dtype=bool)
    expected_m[0, 1] = expected_m[1, 0] = expected_m[1, 1] = True
    np.testing.assert_array_equal(wrong_m, expected_m)
    np.testing.assert_array_equal(wrong_c, [True, True, True])
    np.testing.assert_array_equal(wrong_g, [False, True, False])


def test_printed_a2_lacks_j3() -> None:
    params = tp.PaperParameters()
    printed = coefficients(params, "printed")
    corrected = coefficients(params, "corrected")
    assert corrected["a2"] - printed["a2"] == pytest.approx(params.J3, abs=1e-15)
    for name in corrected:
        if name != "a2":
            assert printed[name] == corrected[name], name


def test_printed_has_no_coriolis_matrix() -> None:
    with pytest.raises(tp.ModelError, match="prints only the vector"):
        tp.PaperModel("printed").coriolis_matrix(np.zeros(3), np.ones(3))


def test_unknown_variant_is_refused() -> None:
    with pytest.raises(tp.ParameterError, match="variant"):
        tp.PaperModel("typo")  # type: ignore[arg-type]


def test_mass_scale_agrees_between_models(
    paper_pinocchio: tp.PinocchioModel, rng: np.random.Generator
) -> None:
    scale = [1.1, 0.9, 1.05]
    closed = tp.PaperModel().with_mass_scale(scale)
    pinocchio = paper_pinocchio.with_mass_scale(scale)
    np.testing.assert_allclose(pinocchio.masses, [0.55, 0.9, 0.21])
    np.testing.assert_allclose(closed.masses, pinocchio.masses)
    q, v = random_states(rng, 30)
    for qi, vi in zip(q, v):
        np.testing.assert_allclose(closed.mass_matrix(qi), pinocchio.mass_matrix(qi), atol=1e-14)
        np.testing.assert_allclose(
            closed.nonlinear_effects(qi, vi),
            pinocchio.nonlinear_effects(qi, vi),
            rtol=1e-13,
            atol=1e-11,
        )


def test_mass_scale_can_scale_inertia_too(paper_pinocchio: tp.PinocchioModel) -> None:
    closed = tp.PaperModel().with_mass_scale(2.0, scale_inertia=True)
    pinocchio = paper_pinocchio.with_mass_scale(2.0, scale_inertia=True)
    q = np.array([0.3, 0.2, -0.4])
    np.testing.assert_allclose(closed.mass_matrix(q), 2 * tp.PaperModel().mass_matrix(q))
    np.testing.assert_allclose(pinocchio.mass_matrix(q), closed.mass_matrix(q), atol=1e-14)


@pytest.mark.parametrize("scale", [0.0, -1.0, np.nan, [1.0, 1.0], "heavy"])
def test_mass_scale_refuses_bad_factors(scale: object) -> None:
    with pytest.raises(tp.ParameterError, match="mass_scale"):
        tp.PaperModel().with_mass_scale(scale)  # type: ignore[arg-type]


def test_planar_kinematics(paper_closed_form: tp.PaperModel) -> None:
    positions = paper_closed_form.joint_positions(np.array([np.pi / 2, -np.pi / 2, 0.0]))
    np.testing.assert_allclose(
        positions, [[0, 0, 0], [0, 0, 0.5], [0.5, 0, 0.5], [0.8, 0, 0.5]], atol=1e-15
    )

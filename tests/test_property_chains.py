"""Property-based tests over random serial chains, written as URDF text and loaded for real.

hypothesis draws chains of 1-6 joints (revolute, continuous, prismatic, fixed; at least one
moving), random axes, joint placements, link inertias that are physically valid (positive
principal moments obeying the triangle inequality, in a random frame) and centres of mass.
For each chain:

* the loader accepts it, and the model invariants hold at random states: M symmetric positive
  definite, RNEA(q, v, ABA(q, v, tau)) = tau, ABA = M^-1 (tau - C v - G), Property II
  (Ṁ - 2C skew-symmetric, Ṁ from RNEA derivatives), finite torques;
* ``tsmc_pin.experiments.verification`` passes every check on it (including FK against yourdfpy);
* a TSMC simulation either finishes with finite arrays or raises a toolkit error, never a raw
  exception or a silent NaN.

Examples are derandomized (the same every run) and few, so the file stays fast.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC
from tsmc_pin.experiments.verification import mass_matrix_derivative
from tsmc_pin.references import Sinusoid
from tsmc_pin.simulation import simulate

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def unit_axes(draw: st.DrawFn) -> tuple[float, float, float]:
    """Principal axes half the time (Pinocchio's RX/RY/RZ), arbitrary unit vectors otherwise."""
    if draw(st.booleans()):
        axis = [0.0, 0.0, 0.0]
        axis[draw(st.integers(0, 2))] = draw(st.sampled_from([-1.0, 1.0]))
        return (axis[0], axis[1], axis[2])
    x, y, z = draw(st.tuples(finite, finite, finite).filter(lambda v: math.hypot(*v) > 0.2))
    norm = math.hypot(x, y, z)
    return (x / norm, y / norm, z / norm)


@st.composite
def inertias(draw: st.DrawFn) -> dict[str, float]:
    """A link: mass [kg], centre of mass [m], principal moments [kg m^2] in a random frame."""
    a = draw(st.floats(1e-3, 0.2))
    b = draw(st.floats(1e-3, 0.2))
    c = draw(st.floats(abs(a - b) + 1e-4, a + b))  # the triangle inequality, strictly
    return {
        "mass": draw(st.floats(0.05, 5.0)),
        "com": draw(st.tuples(finite, finite, finite)),
        "moments": (a, b, c),
        "rpy": draw(st.tuples(angle, angle, angle)),
    }


@st.composite
def chains(draw: st.DrawFn) -> list[dict]:
    n = draw(st.integers(1, 6))
    kinds = draw(
        st.lists(
            st.sampled_from(["revolute", "revolute", "continuous", "prismatic", "fixed"]),
            min_size=n,
            max_size=n,
        ).filter(lambda ks: any(k != "fixed" for k in ks))
    )
    return [
        {
            "type": kind,
            "axis": draw(unit_axes()),
            "xyz": draw(st.tuples(finite, finite, finite)),
            "rpy": draw(st.tuples(angle, angle, angle)),
            "link": draw(inertias()),
        }
        for kind in kinds
    ]


def _rotation(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def chain_urdf(joints: list[dict]) -> str:
    """URDF text of the chain; the inertia tensor is written in the link frame (rotated)."""
    fmt = "{:.17g}".format
    parts = ['<?xml version="1.0"?>', '<robot name="random_chain">', '<link name="link0"/>']
    for i, joint in enumerate(joints, start=1):
        link = joint["link"]
        rot = _rotation(link["rpy"])
        tensor = rot @ np.diag(link["moments"]) @ rot.T
        inertia = " ".join(
            f'{name}="{fmt(tensor[r, c])}"'
            for name, (r, c) in {
                "ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2),
                "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2),
            }.items()
        )  # fmt: skip
        parts.append(
            f'<link name="link{i}"><inertial>'
            f'<origin xyz="{" ".join(map(fmt, link["com"]))}" rpy="0 0 0"/>'
            f'<mass value="{fmt(link["mass"])}"/><inertia {inertia}/></inertial></link>'
        )
        limit = ""
        if joint["type"] == "revolute":
            limit = '<limit lower="-2.5" upper="2.5" effort="100" velocity="5"/>'
        elif joint["type"] == "prismatic":
            limit = '<limit lower="-0.5" upper="0.5" effort="100" velocity="1"/>'
        parts.append(
            f'<joint name="joint{i}" type="{joint["type"]}">'
            f'<parent link="link{i - 1}"/><child link="link{i}"/>'
            f'<origin xyz="{" ".join(map(fmt, joint["xyz"]))}" '
            f'rpy="{" ".join(map(fmt, joint["rpy"]))}"/>'
            f'<axis xyz="{" ".join(map(fmt, joint["axis"]))}"/>{limit}</joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


def _load(tmp_path: Path, joints: list[dict]) -> tuple[Path, tp.PinocchioModel]:
    path = tmp_path / "chain.urdf"
    path.write_text(chain_urdf(joints))
    return path, tp.PinocchioModel.from_urdf(path)


def _states(model: tp.PinocchioModel, rng: np.random.Generator, count: int = 5):  # type: ignore[no-untyped-def]
    lower, upper = model.position_limits
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    for _ in range(count):
        q = model.configuration(rng.uniform(lower, upper))
        v = rng.uniform(-2.0, 2.0, model.nv)
        tau = rng.uniform(-20.0, 20.0, model.nv)
        yield q, v, tau


@SETTINGS
@given(joints=chains())
def test_model_invariants_hold_on_random_chains(tmp_path: Path, joints: list[dict]) -> None:
    _, model = _load(tmp_path, joints)
    moving = sum(j["type"] != "fixed" for j in joints)
    assert model.nv == moving
    assert model.nq == moving + sum(j["type"] == "continuous" for j in joints)
    rng = np.random.default_rng(len(joints))
    for q, v, tau in _states(model, rng):
        mass = model.mass_matrix(q)
        scale = max(1.0, float(np.abs(mass).max()))
        np.testing.assert_allclose(mass, mass.T, atol=1e-12 * scale)
        assert np.linalg.eigvalsh(mass).min() > 0
        a = model.forward_dynamics(q, v, tau)
        assert np.all(np.isfinite(a))
        back = model.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(back, tau, atol=1e-8 * max(1.0, float(np.abs(tau).max())))
        via_crba = np.linalg.solve(mass, tau - model.nonlinear_effects(q, v))
        cond = np.linalg.cond(mass)
        np.testing.assert_allclose(
            via_crba, a, atol=1e-12 * cond * max(1.0, float(np.abs(a).max()))
        )
        mdot = mass_matrix_derivative(model, q, v)
        skew = mdot - 2.0 * model.coriolis_matrix(q, v)
        np.testing.assert_allclose(
            skew + skew.T, 0.0, atol=1e-9 * max(1.0, float(np.abs(mdot).max()))
        )
        gravity = model.gravity(q)
        assert np.all(np.isfinite(gravity)) and np.all(np.isfinite(model.coriolis(q, v)))


@settings(SETTINGS, max_examples=15)
@given(joints=chains())
def test_verify_passes_on_random_chains(tmp_path: Path, joints: list[dict]) -> None:
    path, _ = _load(tmp_path, joints)
    report = tp.verify(path, samples=12, seed=1)
    failed = [(c.name, c.max_abs_error, c.tolerance) for c in report.checks if not c.passed]
    assert failed == []


@settings(SETTINGS, max_examples=25)
@given(joints=chains(), scale=st.floats(0.5, 2.0), amplitude=st.floats(0.0, 1.0))
def test_simulation_tracks_or_raises_a_toolkit_error(
    tmp_path: Path, joints: list[dict], scale: float, amplitude: float
) -> None:
    _, model = _load(tmp_path, joints)
    plant = model.with_mass_scale(scale)
    reference = Sinusoid(0.0, amplitude * 0.3, 2.0)
    try:
        result = simulate(plant, TSMC(model), reference, 0.2, dt=1e-3, q0=0.0, v0=0.0)
    except tp.TsmcPinError as err:  # a refusal or a divergence: fine, but it must say why
        assert str(err)
        if isinstance(err, tp.SimulationDiverged):
            assert np.all(np.isfinite(err.result.q))
        return
    for name in ("q", "v", "tau", "e"):
        assert np.all(np.isfinite(getattr(result, name))), name
    # TSMC on the nominal-but-scaled plant, starting on the reference: the error stays small.
    assert np.max(np.abs(result.e)) < 0.5


def test_the_chain_writer_makes_valid_inertias() -> None:
    joints = [
        {
            "type": "revolute",
            "axis": (0.0, 0.0, 1.0),
            "xyz": (0.0, 0.0, 0.0),
            "rpy": (0.0, 0.0, 0.0),
            "link": {"mass": 1.0, "com": (0.1, 0, 0), "moments": (0.1, 0.1, 0.2),
                     "rpy": (0.3, -0.2, 1.0)},
        }
    ]  # fmt: skip
    text = chain_urdf(joints)
    assert text.count("<joint") == 1 and 'type="revolute"' in text
    model = tp.PinocchioModel(__import__("pinocchio").buildModelFromXML(text))
    inertia = model.model.inertias[1].inertia
    np.testing.assert_allclose(np.linalg.eigvalsh(inertia), [0.1, 0.1, 0.2], atol=1e-12)


@pytest.mark.parametrize("kind", ["revolute", "continuous", "prismatic"])
def test_a_single_joint_of_each_kind(tmp_path: Path, kind: str) -> None:
    joint = {
        "type": kind,
        "axis": (0.0, 1.0, 0.0),
        "xyz": (0.0, 0.0, 0.1),
        "rpy": (0.0, 0.0, 0.0),
        "link": {"mass": 2.0, "com": (0.3, 0, 0), "moments": (0.01, 0.02, 0.02),
                 "rpy": (0.0, 0.0, 0.0)},
    }  # fmt: skip
    _, model = _load(tmp_path, [joint])
    q = model.neutral()
    # About y with the mass 0.3 m along x: M = Iyy + m d^2; along y (prismatic): M = m.
    expected = 2.0 if kind == "prismatic" else 0.02 + 2.0 * 0.3**2
    assert model.mass_matrix(q)[0, 0] == pytest.approx(expected, rel=1e-12)

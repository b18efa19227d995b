"""``verify`` tolerances scale with the terms compared: no false failures, no blind spots.

Valid arms from 1e-3 kg to 1e6 kg a link and from 1 to 128 joints pass (generated chains, a
heavy industrial arm with gravity torques of ~2e4 N m, example-robot-data's arms, hypothesis
chains); every check still fails on a fault of 1e-11 to 1e-10 relative, on light and heavy
arms alike (the old tolerances, a fixed 1e-12 x max(1, |reference|), passed those faults on
light arms and failed valid heavy ones). The term scales bound the quantities they scale and
are invariant under a change of units.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tsmc_pin as tp
from tsmc_pin.testing.arms import cylinder_inertia, serial_chain_urdf

verify_module = importlib.import_module(
    "tsmc_pin.experiments.verification"
)  # tp.verify is the function
TermScales = verify_module.TermScales

RNEA = "RNEA(q, q̇, ABA(q, q̇, τ)) = τ"
ABA = "ABA = M⁻¹(τ - C q̇ - G) from CRBA and RNEA"
SYMMETRIC = "Property I: M(q) symmetric"
PROPERTY_II = "Property II: Ṁ - 2C skew-symmetric (Ṁ from RNEA derivatives)"
FK = "FK: Pinocchio vs yourdfpy, every link placement"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def _chain(tmp_path: Path, dof: int, link_mass: float, length: float = 1.2) -> Path:
    text = serial_chain_urdf(dof, total_mass=dof * link_mass, total_length=length, effort=1e12)
    return _write(tmp_path, f"chain_{dof}_{link_mass:g}", text)


def _failed(report: tp.VerificationReport) -> set[str]:
    return {c.name for c in report.checks if not c.passed}


def _assert_passes(report: tp.VerificationReport) -> None:
    failed = [(c.name, c.error, c.tolerance) for c in report.checks if not c.passed]
    assert failed == []
    for check in report.checks:
        assert check.ratio is not None and check.ratio <= 1.0
        assert check.error is not None and check.error <= check.tolerance


def heavy_industrial_urdf(payload: float = 300.0) -> str:
    """A 6-DOF arm of the KUKA KR 210 R2700's size: 2.7 m reach, ~1.3 t, gravity ~2e4 N m."""
    # joint (xyz of its origin in the parent link, axis), link (mass, com, cylinder r, length,
    # cylinder axis).
    joints = [
        ((0, 0, 0.0), (0, 0, 1)),
        ((0.35, 0, 0.675), (0, 1, 0)),
        ((0, 0, 1.15), (0, 1, 0)),
        ((1.0, 0, -0.041), (1, 0, 0)),
        ((0.2, 0, 0), (0, 1, 0)),
        ((0.215, 0, 0), (1, 0, 0)),
    ]
    links = [
        (400.0, (0.15, 0, 0.35), 0.35, 0.7, 2),
        (250.0, (0, 0, 0.575), 0.2, 1.15, 2),
        (300.0, (0.45, 0, 0.0), 0.18, 1.0, 0),
        (60.0, (0.1, 0, 0), 0.12, 0.2, 0),
        (30.0, (0.1, 0, 0), 0.1, 0.2, 0),
        (payload, (0.25, 0, 0), 0.2, 0.3, 0),
    ]
    parts = ['<?xml version="1.0"?>', '<robot name="heavy_industrial">', '<link name="base"/>']
    parent = "base"
    for i, ((xyz, axis), (mass, com, radius, length, along)) in enumerate(
        zip(joints, links), start=1
    ):
        ixx, iyy, izz = cylinder_inertia(mass, radius, length, along)
        parts.append(
            f'<joint name="a{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{" ".join(map(str, xyz))}" rpy="0 0 0"/>'
            f'<axis xyz="{" ".join(map(str, axis))}"/>'
            '<limit lower="-2.9" upper="2.9" effort="50000" velocity="2"/></joint>'
        )
        parts.append(
            f'<link name="l{i}"><inertial><origin xyz="{" ".join(map(str, com))}" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" '
            f'izz="{izz}"/></inertial></link>'
        )
        parent = f"l{i}"
    parts.append("</robot>")
    return "\n".join(parts)


# Valid arms pass.


@pytest.mark.parametrize("link_mass", [1e-3, 1.0, 1e6])
@pytest.mark.parametrize("dof", [2, 7, 64])
def test_light_heavy_and_long_chains_pass(tmp_path: Path, dof: int, link_mass: float) -> None:
    report = tp.verify(_chain(tmp_path, dof, link_mass), samples=30 if dof < 64 else 12)
    _assert_passes(report)
    rnea = next(c for c in report.checks if c.name == RNEA)
    assert rnea.max_rel_error is not None and rnea.max_rel_error < 1e-14  # a few ε


def test_the_issue_cases_pass_with_their_default_sample_count(tmp_path: Path) -> None:
    """1e6 kg links (3.5e-8 against 5e-10 before) and a uniform 64-link chain (5.3e-10)."""
    _assert_passes(tp.verify(_chain(tmp_path, 7, 1e6), samples=1000))
    _assert_passes(tp.verify(_write(tmp_path, "c64", serial_chain_urdf(64)), samples=150))


def test_a_millimetre_arm_passes(tmp_path: Path) -> None:
    _assert_passes(tp.verify(_chain(tmp_path, 7, 1e-3, length=1.2e-3), samples=40))


def test_a_heavy_industrial_arm_passes(tmp_path: Path) -> None:
    path = _write(tmp_path, "heavy", heavy_industrial_urdf())
    model = tp.PinocchioModel.from_urdf(path)
    q, _ = verify_module.sample_states(model, 200, 0)
    gravity = max(float(np.abs(model.gravity(qi)).max()) for qi in q)
    assert gravity > 1.5e4  # the KR 210's order of magnitude
    report = tp.verify(path, samples=300)
    _assert_passes(report)
    rnea = next(c for c in report.checks if c.name == RNEA)
    assert rnea.max_rel_error is not None and rnea.max_rel_error < 1e-14
    # The ABA check's tolerance is no longer 1e-2 on a heavy arm: it follows its errors.
    aba = next(c for c in report.checks if c.name == ABA)
    assert aba.tolerance < 1e-9


def test_a_128_joint_chain_verifies(tmp_path: Path) -> None:
    """The documented maximum completes (the FK check was ~10 s a configuration here)."""
    report = tp.verify(_write(tmp_path, "c128", serial_chain_urdf(128)), samples=25)
    _assert_passes(report)
    fk = next(c for c in report.checks if c.name == FK)
    assert "25 configurations" in fk.detail


MANUFACTURER = [
    ("panda_description/urdf/panda.urdf", {"panda_finger_joint1": 0.02}),
    ("ur_description/urdf/ur5_robot.urdf", None),
    ("ur_description/urdf/ur10_robot.urdf", None),
    ("kinova_description/robots/kinova.urdf", None),
    ("xarm_description/urdf/xarm7.urdf", None),
    ("z1_description/urdf/z1.urdf", None),
]


def _robot_data_share() -> Path | None:
    import importlib.metadata
    import os

    if os.environ.get("EXAMPLE_ROBOT_DATA_SHARE"):
        return Path(os.environ["EXAMPLE_ROBOT_DATA_SHARE"])
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if share.is_dir() else None


@pytest.mark.parametrize(
    ("relative", "locked"), MANUFACTURER, ids=[m[0].split("/")[-1] for m in MANUFACTURER]
)
def test_real_arms_pass_with_tight_tolerances(relative: str, locked: dict | None) -> None:
    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    path = share / "example-robot-data" / "robots" / relative
    report = tp.verify(path, package_dirs=[share], locked_joints=locked, samples=60)
    _assert_passes(report)
    for name in (RNEA, ABA, PROPERTY_II):
        check = next(c for c in report.checks if c.name == name)
        assert check.max_rel_error is not None and check.max_rel_error < 1e-13


finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def scaled_chains(draw: st.DrawFn) -> str:
    """URDF text of a chain of 1-8 joints of any kind, with link masses 1e-3 to 1e6 kg."""
    scale = 10.0 ** draw(st.floats(-3.0, 6.0))
    n = draw(st.integers(1, 8))
    kinds = draw(st.lists(st.sampled_from(["revolute", "continuous", "prismatic"]), min_size=n,
                          max_size=n))  # fmt: skip
    parts = ['<?xml version="1.0"?>', '<robot name="scaled">', '<link name="l0"/>']
    fmt = "{:.17g}".format
    for i, kind in enumerate(kinds, start=1):
        axis = draw(st.tuples(finite, finite, finite).filter(lambda v: math.hypot(*v) > 0.2))
        a = draw(st.floats(1e-3, 0.2))
        b = draw(st.floats(1e-3, 0.2))
        c = draw(st.floats(abs(a - b) + 1e-4, a + b))
        mass = draw(st.floats(0.05, 5.0)) * scale
        com = draw(st.tuples(finite, finite, finite))
        xyz = draw(st.tuples(finite, finite, finite))
        rpy = draw(st.tuples(angle, angle, angle))
        limit = ""
        if kind == "revolute":
            limit = '<limit lower="-2.5" upper="2.5" effort="1e12" velocity="5"/>'
        elif kind == "prismatic":
            limit = '<limit lower="-0.5" upper="0.5" effort="1e12" velocity="1"/>'
        parts.append(
            f'<link name="l{i}"><inertial><origin xyz="{" ".join(map(fmt, com))}" rpy="0 0 0"/>'
            f'<mass value="{fmt(mass)}"/><inertia ixx="{fmt(a * scale)}" ixy="0" ixz="0" '
            f'iyy="{fmt(b * scale)}" iyz="0" izz="{fmt(c * scale)}"/></inertial></link>'
        )
        parts.append(
            f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="{" ".join(map(fmt, xyz))}" rpy="{" ".join(map(fmt, rpy))}"/>'
            f'<axis xyz="{" ".join(map(fmt, axis))}"/>{limit}</joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(text=scaled_chains())
def test_random_chains_of_any_mass_pass(tmp_path: Path, text: str) -> None:
    path = _write(tmp_path, "scaled", text)
    try:
        tp.PinocchioModel.from_urdf(path)
    except tp.UrdfError:  # e.g. a prismatic joint along which no mass moves: refused, fine
        return
    _assert_passes(tp.verify(path, samples=20, seed=2))


# Every check still fails, on small faults, on light and heavy arms.


@pytest.fixture(params=[None, 1e-3, 1e6], ids=["paper", "light", "heavy"])
def arm(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    if request.param is None:
        return tp.PAPER_URDF
    return _chain(tmp_path, 7, request.param)


def _scaled(original, factor: float):  # type: ignore[no-untyped-def]
    return lambda self, *args: original(self, *args) * factor


def test_a_1e_11_fault_in_aba_fails_rnea_consistency(
    arm: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fd = tp.PinocchioModel.forward_dynamics
    monkeypatch.setattr(tp.PinocchioModel, "forward_dynamics", _scaled(fd, 1 + 1e-11))
    assert RNEA in _failed(tp.verify(arm, samples=30))


def test_a_1e_11_fault_in_the_nonlinear_effects_fails_aba_vs_crba(
    arm: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    nle = tp.PinocchioModel.nonlinear_effects
    monkeypatch.setattr(tp.PinocchioModel, "nonlinear_effects", _scaled(nle, 1 + 1e-11))
    assert ABA in _failed(tp.verify(arm, samples=30))


def test_a_1e_10_fault_in_the_coriolis_matrix_fails_property_two(
    arm: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cmat = tp.PinocchioModel.coriolis_matrix
    monkeypatch.setattr(tp.PinocchioModel, "coriolis_matrix", _scaled(cmat, 1 + 1e-10))
    assert PROPERTY_II in _failed(tp.verify(arm, samples=30))


def test_a_1e_12_asymmetry_fails_property_one(arm: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    original = tp.PinocchioModel.mass_matrix

    def lopsided(self: tp.PinocchioModel, q: np.ndarray) -> np.ndarray:
        mass = original(self, q)
        mass[0, 1] *= 1 + 1e-12
        return mass

    monkeypatch.setattr(tp.PinocchioModel, "mass_matrix", lopsided)
    assert SYMMETRIC in _failed(tp.verify(arm, samples=10))


def test_a_1e_11_fault_in_a_placement_fails_fk(arm: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    original = tp.PinocchioModel.frame_placements

    def stretched(self: tp.PinocchioModel, q: np.ndarray) -> dict[str, np.ndarray]:
        placements = original(self, q)
        for placement in placements.values():
            placement[:3, 3] *= 1 + 1e-11
        return placements

    monkeypatch.setattr(tp.PinocchioModel, "frame_placements", stretched)
    assert FK in _failed(tp.verify(arm, samples=10))


@pytest.mark.parametrize("name", ["J3", "m2", "L1"])
def test_a_1e_11_drift_of_the_closed_form_fails(name: str) -> None:
    defaults = tp.PaperParameters()
    drifted = tp.PaperParameters(**{name: getattr(defaults, name) * (1 + 1e-11)})
    failed = _failed(tp.verify(samples=30, params=drifted))
    assert any(n.startswith("closed form vs Pinocchio") for n in failed), failed


# The term scales.


def _states(model: tp.PinocchioModel, count: int, seed: int):  # type: ignore[no-untyped-def]
    q, v = verify_module.sample_states(model, count, seed)
    tau = verify_module.sample_torques(model, q, seed)
    return zip(q, v, tau)


EXAMPLES = Path(tp.PAPER_URDF).parent / "examples"


@pytest.mark.parametrize(
    "arm",
    [
        serial_chain_urdf(7),
        heavy_industrial_urdf(),
        tp.PAPER_URDF,
        EXAMPLES / "demo_arm_description/urdf/panda_like.urdf",
        EXAMPLES / "demo_arm_description/urdf/ur_like.urdf",  # continuous joints
        EXAMPLES / "scara_like/scara_like.urdf",  # a prismatic joint
    ],
    ids=["chain7", "heavy", "paper", "panda_like", "ur_like", "scara"],
)
def test_term_scales_bound_the_quantities(tmp_path: Path, arm: str | Path) -> None:
    """A sum is never larger than the sum of its terms' magnitudes."""
    path = arm if isinstance(arm, Path) else _write(tmp_path, "arm", arm)
    model = tp.PinocchioModel.from_urdf(path, [EXAMPLES])
    scales = TermScales(model)
    slack = 1 + 1e-9
    for q, v, tau in _states(model, 20, 4):
        scales.at(q)
        zero = np.zeros(model.nv)
        a = model.forward_dynamics(q, v, tau)
        assert np.all(np.abs(model.gravity(q)) <= scales.torque(zero, zero) * slack)
        assert np.all(np.abs(model.coriolis(q, v)) <= scales.torque(v, zero) * slack)
        assert np.all(np.abs(tau) <= scales.torque(v, a) * slack)
        assert np.all(np.abs(model.mass_matrix(q)) <= scales.mass_matrix() * slack)
        d_terms, p_terms = scales.derivatives(v)
        mdot = verify_module.mass_matrix_derivative(model, q, v)
        assert np.all(np.abs(mdot) <= (d_terms + p_terms + p_terms.T) * slack)
        assert np.all(np.abs(model.coriolis_matrix(q, v)) <= 0.5 * d_terms * slack)


def test_term_scales_follow_the_units(tmp_path: Path) -> None:
    """Masses x 1e6: every term scale x 1e6 exactly; the verdicts do not change."""
    light = tp.PinocchioModel.from_urdf(_chain(tmp_path, 5, 1e-3))
    heavy = tp.PinocchioModel.from_urdf(_chain(tmp_path, 5, 1e3))
    for model_a, model_b in [(light, heavy)]:
        sa, sb = TermScales(model_a), TermScales(model_b)
        for (q, v, tau_a), (_, _, tau_b) in zip(_states(model_a, 5, 1), _states(model_b, 5, 1)):
            sa.at(q)
            sb.at(q)
            accel = model_a.forward_dynamics(q, v, tau_a)
            np.testing.assert_allclose(tau_b, 1e6 * tau_a, rtol=1e-12)
            np.testing.assert_allclose(
                sb.torque(v, accel, tau_b), 1e6 * sa.torque(v, accel, tau_a), rtol=1e-12
            )
            np.testing.assert_allclose(sb.mass_matrix(), 1e6 * sa.mass_matrix(), rtol=1e-12)
    reports = [tp.verify(_chain(tmp_path, 5, m), samples=30) for m in (1e-3, 1e3)]
    for a, b in zip(reports[0].checks, reports[1].checks):
        assert a.passed and b.passed
        if a.name in (RNEA, PROPERTY_II):
            assert 1e5 < b.tolerance / a.tolerance < 1e7


def test_continuous_joints_near_pi_are_compared_exactly(tmp_path: Path) -> None:
    """Pinocchio's SO(2) difference is off by ~1e-13 rad near ±π; FK reads (cos, sin)."""
    text = serial_chain_urdf(3).replace('type="revolute"', 'type="continuous"')
    model = tp.PinocchioModel.from_urdf(_write(tmp_path, "cont", text))
    robot = __import__("tsmc_pin.descriptions", fromlist=["load_yourdfpy"]).load_yourdfpy(
        tmp_path / "cont.urdf", build_scene_graph=False
    )
    x = np.array([math.pi - 2.2e-5, -math.pi + 1e-7, 3.0])
    q = model.configuration(x)
    cfg = verify_module._yourdfpy_configuration(model, robot, q)
    for i, name in enumerate(("joint1", "joint2", "joint3")):
        assert math.cos(cfg[name]) == pytest.approx(q[2 * i], abs=1e-16)
        assert math.sin(cfg[name]) == pytest.approx(q[2 * i + 1], abs=5e-16)


def test_fast_kinematics_equal_yourdfpys_scene_graph(tmp_path: Path) -> None:
    """The composed joint transforms are yourdfpy's FK (mimic, fixed and prismatic joints)."""
    from tsmc_pin import urdf_dir
    from tsmc_pin.descriptions import load_yourdfpy

    root = urdf_dir() / "examples"
    for relative in (
        "demo_arm_description/urdf/panda_like_hand.urdf",
        "scara_like/scara_like.urdf",
        "demo_arm_description/urdf/ur_like.urdf",
    ):
        path = root / relative
        graph = load_yourdfpy(path, [root])
        fast = verify_module._YourdfpyKinematics(
            load_yourdfpy(path, [root], build_scene_graph=False)
        )
        rng = np.random.default_rng(3)
        for _ in range(5):
            cfg = {
                name: float(rng.uniform(-0.5, 0.5)) * (0.04 if "finger" in name else 1.0)
                for name in graph.actuated_joint_names
            }
            graph.update_cfg(cfg)
            placements, lengths = fast.placements(cfg)
            assert set(placements) == set(graph.link_map)
            for link, placement in placements.items():
                np.testing.assert_allclose(placement, graph.get_transform(link), atol=1e-15)
                assert lengths[link] >= np.linalg.norm(placement[:3, 3]) - 1e-12

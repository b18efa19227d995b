"""Mimic joints follow their master: the master is a degree of freedom, the mimic joint is not.

The dynamics of a model with mimic joints are cross-checked against the same tree without
them, with the coupling applied by hand (``M_r = Sᵀ M S``, ``b_r = Sᵀ b``, the matrix ``S``
written here from the URDF's numbers, not from tsmc_pin); forward dynamics go through CRBA +
Cholesky where ABA refuses; ``verify`` holds and each of its checks can still fail; the viewer
moves the mimicking links; ``--lock`` still locks a master with its mimics.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC
from tsmc_pin.models import mimic as mimic_module
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.scenario import defaults
from tsmc_pin.simulation import simulate

verification = importlib.import_module("tsmc_pin.experiments.verification")

HAND = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like_hand.urdf"


def _link(name: str, mass: float, com: tuple[float, float, float], size: float) -> str:
    i = mass * size**2 / 6
    return (
        f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
        f'<mass value="{mass}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i * 1.2}" iyz="0" '
        f'izz="{i * 0.8}"/></inertial></link>'
    )


def _joint(
    name: str, kind: str, parent: str, child: str, xyz: str, axis: str, mimic: str = ""
) -> str:
    limit = '<limit lower="-1.5" upper="1.5" effort="50" velocity="3"/>'
    if kind == "prismatic":
        limit = '<limit lower="-0.05" upper="0.05" effort="100" velocity="0.5"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0.1 -0.2 0.3"/><axis xyz="{axis}"/>{limit}{mimic}</joint>'
    )


#: The couplings of the generated gripper: mimic joint -> (joint its <mimic> names, k, c).
#: ``a_inner`` sorts before its master ``finger`` (Pinocchio visits siblings by name), ``slide``
#: is prismatic and mimics a revolute joint, ``tip`` mimics a mimic joint (a chain).
COUPLINGS = {
    "a_inner": ("finger", -1.5, 0.1),
    "slide": ("finger", 0.02, 0.001),
    "tip": ("a_inner", 0.5, -0.2),
}


def gripper_urdf() -> str:
    """A 2-DOF arm with a 1-DOF gripper moving three mimic joints."""
    parts = ['<robot name="gripper_arm">', '<link name="base"/>']
    parts += [
        _link("upper", 2.0, (0.0, 0.0, 0.2), 0.4),
        _link("fore", 1.2, (0.15, 0.0, 0.0), 0.3),
        _link("palm", 0.5, (0.0, 0.02, 0.03), 0.1),
        _link("finger_link", 0.08, (0.02, 0.0, 0.0), 0.05),
        _link("inner_link", 0.06, (0.0, 0.02, 0.0), 0.05),
        _link("slide_link", 0.05, (0.0, 0.0, 0.01), 0.04),
        _link("tip_link", 0.03, (0.01, 0.01, 0.0), 0.03),
    ]
    parts += [
        _joint("shoulder", "revolute", "base", "upper", "0 0 0.1", "0 0 1"),
        _joint("elbow", "revolute", "upper", "fore", "0 0 0.4", "0 1 0"),
        '<joint name="wrist" type="fixed"><parent link="fore"/><child link="palm"/>'
        '<origin xyz="0.3 0 0"/></joint>',
        _joint("finger", "revolute", "palm", "finger_link", "0.05 0.02 0", "0 0 1"),
    ]
    for name, link, parent, axis in (
        ("a_inner", "inner_link", "palm", "1 0 0"),
        ("slide", "slide_link", "palm", "0 1 0"),
        ("tip", "tip_link", "inner_link", "0 1 1"),
    ):
        master, k, c = COUPLINGS[name]
        kind = "prismatic" if name == "slide" else "revolute"
        mimic = f'<mimic joint="{master}" multiplier="{k}" offset="{c}"/>'
        parts.append(_joint(name, kind, parent, link, "0.05 -0.02 0.01", axis, mimic))
    parts.append("</robot>")
    return "\n".join(parts)


@pytest.fixture()
def gripper(tmp_path: Path) -> Path:
    path = tmp_path / "gripper_arm.urdf"
    path.write_text(gripper_urdf())
    return path


def _by_hand(full: pin.Model, model: tp.PinocchioModel) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, c)`` and ``S`` from the URDF's numbers: q_full = Q q + c, v_full = S v."""
    resolved = {}
    for name, (master, k, c) in COUPLINGS.items():
        while master in COUPLINGS:  # compose the chain down to the moving joint
            inner, k2, c2 = COUPLINGS[master]
            master, k, c = inner, k * k2, k * c2 + c
        resolved[name] = (master, k, c)
    dof = {name: i for i, name in enumerate(model.joint_names)}
    s = np.zeros((full.nv, model.nv))
    c = np.zeros(full.nv)
    for index in range(1, full.njoints):
        name = full.names[index]
        row = full.joints[index].idx_v
        if name in resolved:
            master, k, offset = resolved[name]
            s[row, dof[master]], c[row] = k, offset
        else:
            s[row, dof[name]] = 1.0
    return s, c


def test_the_master_is_a_dof_and_the_mimic_joints_are_not(gripper: Path) -> None:
    model = tp.PinocchioModel.from_urdf(gripper)
    assert (model.nq, model.nv) == (3, 3)
    assert model.joint_names == ("shoulder", "elbow", "finger")
    assert len(model.joint_types) == 3 and len(model.effort_limits) == 3
    assert model.mimic is not None
    assert set(model.mimic_joints()) == {"a_inner", "slide", "tip"}
    assert model.mimic_joints()["tip"] == ("finger", pytest.approx(-0.75), pytest.approx(-0.15))
    # every body keeps its mass (a mass scale per link, mimic links included)
    assert len(model.body_names) == len(model.masses) == 6


def test_dynamics_equal_the_tree_without_mimic_joints_coupled_by_hand(
    gripper: Path, rng: np.random.Generator
) -> None:
    model = tp.PinocchioModel.from_urdf(gripper)
    full = pin.buildModelFromXML(gripper.read_text())  # every mimic joint a joint of its own
    data = full.createData()
    s, c = _by_hand(full, model)
    for _ in range(50):
        q = rng.uniform(-1.2, 1.2, model.nq)
        v = rng.uniform(-3.0, 3.0, model.nv)
        tau = rng.uniform(-5.0, 5.0, model.nv)
        qf, vf = s @ q + c, s @ v
        mass = s.T @ pin.crba(full, data, qf) @ s
        bias = s.T @ pin.nonLinearEffects(full, data, qf, vf)
        gravity = s.T @ pin.computeGeneralizedGravity(full, data, qf)
        coriolis = s.T @ pin.computeCoriolisMatrix(full, data, qf, vf) @ s
        scale = np.abs(mass).max()
        np.testing.assert_allclose(model.mass_matrix(q), mass, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(model.nonlinear_effects(q, v), bias, atol=1e-12 * scale)
        np.testing.assert_allclose(model.gravity(q), gravity, atol=1e-12 * scale)
        np.testing.assert_allclose(model.coriolis_matrix(q, v), coriolis, atol=1e-12 * scale)
        np.testing.assert_allclose(model.coriolis_matrix(q, v) @ v, bias - gravity, atol=1e-11)
        accel = np.linalg.solve(mass, tau - bias)
        np.testing.assert_allclose(model.forward_dynamics(q, v, tau), accel, rtol=1e-10)
        np.testing.assert_allclose(model.inverse_dynamics(q, v, accel), tau, atol=1e-10)
        # and the mimicking links are where the coupled tree puts them
        pin.framesForwardKinematics(full, data, qf)
        placements = model.frame_placements(q)
        for link in ("inner_link", "slide_link", "tip_link"):
            expected = data.oMf[full.getFrameId(link)].homogeneous
            np.testing.assert_allclose(placements[link], expected, atol=1e-14)


def test_pinocchios_own_coriolis_matrix_is_wrong_with_mimic_joints(gripper: Path) -> None:
    # Why tsmc_pin takes Sᵀ C S: Pinocchio's computeCoriolisMatrix on the mimic model does not
    # even give C v (pin 4.1). If this starts failing, Pinocchio fixed it.
    model = tp.PinocchioModel.from_urdf(gripper)
    q, v = np.array([0.3, -0.5, 0.7]), np.array([1.0, -2.0, 1.5])
    theirs = pin.computeCoriolisMatrix(model.model, model.data, q, v) @ v
    assert np.abs(theirs - model.coriolis(q, v)).max() > 1e-6
    with pytest.raises(RuntimeError, match="Mimic"):
        pin.aba(model.model, model.data, q, v, np.zeros(3))


def test_forward_dynamics_are_crba_and_cholesky_only_where_aba_refuses(gripper: Path) -> None:
    mimic = tp.PinocchioModel.from_urdf(gripper)
    forward, _ = mimic._dynamics_kernels()
    assert forward.func is mimic_module.crba_forward_dynamics
    q, v, tau = np.array([0.2, 0.4, -0.3]), np.array([0.5, -1.0, 2.0]), np.array([1.0, 2.0, 0.1])
    np.testing.assert_array_equal(forward(q, v, tau), mimic.forward_dynamics(q, v, tau))
    plain = tp.PinocchioModel.from_urdf(HAND, locked_joints={"panda_finger_joint1": 0.02})
    assert plain.mimic is None and plain._dynamics_kernels()[0].func is pin.aba
    # A mass matrix that cannot be factorized gives NaN (the simulator stops: diverged).
    broken = mimic.model.copy()
    for index in range(1, broken.njoints):
        broken.inertias[index] = pin.Inertia.Zero()  # M = 0: no Cholesky factor
    nan = mimic_module.crba_forward_dynamics(broken, broken.createData(), q, v, tau)
    assert np.isnan(nan).all()


def test_verify_holds_and_names_the_mimic_checks(gripper: Path) -> None:
    report = tp.verify(gripper, samples=60)
    assert report.passed, [(c.name, c.error, c.tolerance) for c in report.checks if not c.passed]
    names = [c.name for c in report.checks]
    assert verification._MIMIC_NAMES["rnea"] in names
    assert verification._MIMIC_NAMES["mimicM"] in names
    assert verification._NAMES["rnea"] not in names  # no ABA on this model
    for check in report.checks:
        assert check.ratio is not None and check.ratio < 0.1, check


def _failed(report: tp.VerificationReport) -> set[str]:
    return {c.name for c in report.checks if not c.passed}


def _scaled(original, factor: float):  # type: ignore[no-untyped-def]
    return lambda self, *args: original(self, *args) * factor


@pytest.mark.parametrize(
    ("method", "factor", "check"),
    [
        ("forward_dynamics", 1 + 1e-11, "rnea"),
        ("nonlinear_effects", 1 + 1e-11, "aba"),
        ("coriolis_matrix", 1 + 1e-10, "II"),
    ],
)
def test_every_mimic_check_still_fails_on_a_small_fault(
    gripper: Path, monkeypatch: pytest.MonkeyPatch, method: str, factor: float, check: str
) -> None:
    original = getattr(tp.PinocchioModel, method)
    monkeypatch.setattr(tp.PinocchioModel, method, _scaled(original, factor))
    assert verification._MIMIC_NAMES[check] in _failed(tp.verify(gripper, samples=30))


def test_a_wrong_coupling_fails_the_cross_check(
    gripper: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    between = mimic_module.MimicCoupling.between.__func__  # type: ignore[attr-defined]

    def off(cls, model, full):  # type: ignore[no-untyped-def]
        coupling = between(cls, model, full)
        return mimic_module.MimicCoupling(
            coupling.full, coupling.positions, coupling.offsets, coupling.velocities * (1 + 1e-9)
        )

    monkeypatch.setattr(mimic_module.MimicCoupling, "between", classmethod(off))
    failed = _failed(tp.verify(gripper, samples=20))
    assert verification._MIMIC_NAMES["mimicM"] in failed
    assert verification._MIMIC_NAMES["mimicB"] in failed


def test_an_asymmetry_and_a_placement_fault_still_fail(
    gripper: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = tp.PinocchioModel.mass_matrix

    def lopsided(self: tp.PinocchioModel, q: np.ndarray) -> np.ndarray:
        mass = original(self, q).copy()
        mass[0, 1] *= 1 + 1e-12
        return mass

    monkeypatch.setattr(tp.PinocchioModel, "mass_matrix", lopsided)
    assert verification._NAMES["sym"] in _failed(tp.verify(gripper, samples=10))
    monkeypatch.undo()
    placements = tp.PinocchioModel.frame_placements

    def stretched(self: tp.PinocchioModel, q: np.ndarray) -> dict[str, np.ndarray]:
        found = placements(self, q)
        found["tip_link"][:3, 3] *= 1 + 1e-11  # the link of the chained mimic joint
        return found

    monkeypatch.setattr(tp.PinocchioModel, "frame_placements", stretched)
    assert "FK: Pinocchio vs yourdfpy, every link placement" in _failed(
        tp.verify(gripper, samples=10)
    )


def test_the_gripper_tracks_and_its_mimic_joints_follow(gripper: Path) -> None:
    model = tp.PinocchioModel.from_urdf(gripper)
    reference = ref_arm.default_reference(model)
    plant = model.with_mass_scale(defaults.mass_scales(model, "10%", seed=1))
    assert plant.mimic is not None
    q, v = np.array([0.2, -0.3, 0.4]), np.array([1.0, 0.5, -1.0])
    np.testing.assert_allclose(plant.coriolis_matrix(q, v) @ v, plant.coriolis(q, v), atol=1e-12)
    controller = TSMC(model, **defaults.default_gains(model))
    nominal = simulate(model, controller, reference, 2.0)
    assert nominal.complete and nominal.max_abs_error_final().max() < 1e-3
    perturbed = simulate(plant, controller, reference, 2.0)  # a matched mass error persists
    assert perturbed.complete and perturbed.max_abs_error_final().max() < 2e-2


def test_locks_follow_the_master_and_a_lone_mimic_lock_is_refused(gripper: Path) -> None:
    locked = tp.PinocchioModel.from_urdf(gripper, locked_joints={"finger": 0.2})
    assert locked.mimic is None and locked.nv == 2  # ABA again
    assert locked.locked_joints["a_inner"] == pytest.approx(-1.5 * 0.2 + 0.1)
    assert locked.locked_joints["tip"] == pytest.approx(0.5 * (-1.5 * 0.2 + 0.1) - 0.2)
    with pytest.raises(tp.UrdfError, match="'tip' mimics 'finger' and is locked while"):
        tp.PinocchioModel.from_urdf(gripper, locked_joints={"tip": 0.1})
    # Locking an arm joint keeps the gripper coupled; locking on a loaded model completes too.
    arm = tp.PinocchioModel.from_urdf(gripper, locked_joints={"shoulder": 0.3})
    assert arm.nv == 2 and arm.mimic is not None
    assert tp.verify(gripper, locked_joints={"shoulder": 0.3}, samples=20).passed
    model = tp.PinocchioModel.from_urdf(gripper)
    reduced = model.locked({"finger": 0.2})
    assert reduced.mimic is None and reduced.locked_joints["slide"] == pytest.approx(0.005)
    np.testing.assert_allclose(
        reduced.mass_matrix(np.array([0.1, 0.2])), locked.mass_matrix(np.array([0.1, 0.2]))
    )
    with pytest.raises(tp.ParameterError, match="lock 'finger' instead"):
        model.locked({"slide": 0.01})
    still = model.locked({"elbow": -0.4})
    assert still.mimic is not None and still.joint_names == ("shoulder", "finger")
    np.testing.assert_allclose(
        still.mass_matrix(np.array([0.1, 0.2])),
        tp.PinocchioModel.from_urdf(gripper, locked_joints={"elbow": -0.4}).mass_matrix(
            np.array([0.1, 0.2])
        ),
    )


def test_what_pinocchio_cannot_build_is_refused_with_the_lock_to_use(tmp_path: Path) -> None:
    text = gripper_urdf()
    continuous = tmp_path / "continuous.urdf"
    continuous.write_text(
        text.replace(
            '<joint name="finger" type="revolute">', '<joint name="finger" type="continuous">'
        )
    )
    with pytest.raises(tp.UrdfError, match=r"\(continuous\)") as err:
        tp.PinocchioModel.from_urdf(continuous)
    assert err.value.hint is not None and "--lock finger=" in err.value.hint
    assert tp.PinocchioModel.from_urdf(continuous, locked_joints={"finger": 0.1}).nv == 2
    cycle = tmp_path / "cycle.urdf"
    cycle.write_text(
        text.replace(
            '<mimic joint="finger" multiplier="-1.5"', '<mimic joint="tip" multiplier="-1.5"'
        )
    )
    with pytest.raises(tp.UrdfError, match="the mimic joints form a cycle"):
        tp.PinocchioModel.from_urdf(cycle)


def test_the_viewer_moves_the_mimicking_links(gripper: Path) -> None:
    from tsmc_pin.viz.visuals import visual_model

    model = tp.PinocchioModel.from_urdf(gripper)
    full, geometry = visual_model(model)
    assert full.nq == model.nq  # the mimic joints are the viewer's too
    data = full.createData()
    q = np.array([0.2, -0.1, 0.6])
    pin.framesForwardKinematics(full, data, q)
    ours = model.frame_placements(q)
    for link in ("inner_link", "slide_link", "tip_link"):
        np.testing.assert_allclose(data.oMf[full.getFrameId(link)].homogeneous, ours[link])
    hand = tp.PinocchioModel.from_urdf(HAND)
    full, geometry = visual_model(hand)
    gdata, data = geometry.createData(), full.createData()
    gaps = []
    for opening in (0.0, 0.04):
        q = hand.neutral()
        q[-1] = opening
        pin.framesForwardKinematics(full, data, q)
        pin.updateGeometryPlacements(full, data, geometry, gdata)
        where = {o.name: gdata.oMg[i].translation for i, o in enumerate(geometry.geometryObjects)}
        gaps.append(np.linalg.norm(where["panda_leftfinger_0"] - where["panda_rightfinger_0"]))
    assert gaps[0] == pytest.approx(0.0, abs=1e-12) and gaps[1] == pytest.approx(0.08, abs=1e-12)


def _robot_data_share() -> Path | None:
    if os.environ.get("EXAMPLE_ROBOT_DATA_SHARE"):
        return Path(os.environ["EXAMPLE_ROBOT_DATA_SHARE"])
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if share.is_dir() else None


#: example-robot-data descriptions with moving mimic joints: file, nv, mimic joints.
MIMIC_ROBOTS = [
    ("panda_description/urdf/panda.urdf", 8, 1),
    ("baxter_description/urdf/baxter.urdf", 17, 2),
    ("pr2_description/urdf/pr2.urdf", 20, 10),
    ("talos_data/robots/talos_full_v2.urdf", 32, 12),  # mimic joints sort before masters
    ("tiago_pro_description/robots/tiago_pro.urdf", 23, 10),
]


@pytest.mark.parametrize(
    ("relative", "nv", "mimics"), MIMIC_ROBOTS, ids=[r[0].split("/")[-1] for r in MIMIC_ROBOTS]
)
def test_real_grippers_load_unlocked_and_verify(relative: str, nv: int, mimics: int) -> None:
    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    path = share / "example-robot-data" / "robots" / relative
    model = tp.PinocchioModel.from_urdf(path, [share])
    assert model.nv == nv and len(model.mimic_joints()) == mimics
    report = tp.verify(path, package_dirs=[share], samples=30)
    assert report.passed, [(c.name, c.error, c.tolerance) for c in report.checks if not c.passed]


def test_no_real_description_is_refused_for_its_mimic_joints_any_more() -> None:
    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    robots = sorted((share / "example-robot-data" / "robots").glob("*/*/*.urdf"))
    refused = {}
    for path in robots:
        try:
            tp.PinocchioModel.from_urdf(path, [share])
        except tp.UrdfError as err:
            refused[path.name] = err.reason
    # Alex's hands name masters that do not exist; nothing else is about mimic joints.
    about_mimics = {n for n, r in refused.items() if "mimic" in r}
    assert about_mimics <= {"alex_psyonic_hands.urdf"}
    assert all("which is not a joint" in refused[n] for n in about_mimics)
    assert len(robots) - len(refused) >= 63 or len(robots) != 69

"""The MuJoCo plant: the same arm as Pinocchio's with the mismatch off, and the mismatch when
asked (damping, friction, armature, actuator limits, contacts, integrators)."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from _required import require

import tsmc_pin as tp
from tsmc_pin.errors import ModelError, ParameterError, SimulationDiverged, UrdfError
from tsmc_pin.simulation import ModelPlant, MujocoOptions, MujocoPlant, SimulationOptions
from tsmc_pin.simulation.integrators import SCHEMES

mujoco = require("mujoco")

from tsmc_pin.experiments.mujoco_check import (  # noqa: E402
    TRAJECTORY_ATOL,
    dynamics_checks,
    mujoco_checks,
)

ARMS = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf"
PANDA_LIKE = ARMS / "panda_like.urdf"
UR_LIKE = ARMS / "ur_like.urdf"


@pytest.fixture(scope="module")
def paper():
    return tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


@pytest.fixture(scope="module")
def panda():
    return tp.PinocchioModel.from_urdf(PANDA_LIKE)


@pytest.fixture(scope="module")
def ur():
    return tp.PinocchioModel.from_urdf(UR_LIKE)


def _tsmc(model):
    return tp.TSMC(model.copy(), **tp.default_gains(model))


def _both(model, plant, controller, reference, duration=2.0, **settings):
    settings.setdefault("noise", 1e-4)
    settings.setdefault("seed", 0)
    a = tp.simulate(model, controller, reference, duration, **settings)
    b = tp.simulate(plant, controller, reference, duration, **settings)
    return a, b


# Lazy import and the integrator names.


def test_import_tsmc_pin_does_not_import_mujoco():
    code = (
        "import sys, tsmc_pin, tsmc_pin.simulation.mujoco_plant; "
        "from tsmc_pin.simulation import SimulationOptions; "
        "SimulationOptions(duration=1.0, integrator='implicitfast'); "
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_missing_mujoco_is_one_clear_error(monkeypatch, paper):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ModelError, match="mujoco package") as info:
        MujocoPlant(paper)
    assert "tsmc_pin[mujoco]" in info.value.hint


def test_engine_integrators_are_declared_and_refused_by_the_pinocchio_plant(paper):
    assert {"implicit", "implicitfast"} <= set(SCHEMES)
    assert SCHEMES["implicit"].plants == "MuJoCo plant"
    assert MujocoPlant.integrators == ("rk4", "euler", "implicit", "implicitfast")
    options = SimulationOptions(duration=1.0, integrator="implicit")
    assert options.continuous is False
    with pytest.raises(ParameterError, match="'rk4' or 'euler'") as info:
        ModelPlant(paper).check(options)
    assert "MuJoCo plant" in info.value.hint
    with pytest.raises(ParameterError, match="integrator"):
        SimulationOptions(duration=1.0, integrator="verlet")
    with pytest.raises(ParameterError, match="integrator") as info:
        tp.simulate(paper, _tsmc(paper), tp.default_reference(paper), 0.01, integrator="implicit")
    assert "MuJoCo plant" in info.value.hint


# With the mismatch off: the same dynamics, the same runs.


@pytest.mark.parametrize("arm", ["paper", "panda", "ur"])
def test_mass_matrix_and_bias_equal_pinocchios_to_round_off(arm, request):
    model = request.getfixturevalue(arm)
    plant = MujocoPlant(model)
    mass, bias = dynamics_checks(plant, model, samples=300, seed=3)
    for check in (mass, bias):
        assert check.passed, check
        assert check.max_rel_error < 1e-14, check  # 1e-12 is the tolerance; round-off is less


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["paper", "panda", "ur"])
def test_verify_checks_pass_on_the_shipped_arms(arm, request):
    model = request.getfixturevalue(arm)
    checks = mujoco_checks(model, samples=200)
    assert [c.passed for c in checks] == [True] * 4, checks
    loops = [c for c in checks if "closed loop" in c.name]
    assert [("rk4" in loops[0].name), ("euler" in loops[1].name)] == [True, True]
    assert all(c.tolerance == TRAJECTORY_ATOL for c in loops)
    assert all(c.max_abs_error < 1e-12 for c in loops), loops


def test_paper_scenario_on_either_plant_is_the_same_run_to_1e_9_over_10_s():
    scenario = tp.paper_scenario()  # masses +10 %, noise 1e-4, closed-form controller
    pinocchio = scenario.run()
    mujoco_run = tp.simulate(
        MujocoPlant(scenario.plant()),
        scenario.build_controller(),
        tp.PAPER_REFERENCE,
        scenario.duration,
        q0=scenario.q0,
        v0=scenario.v0,
        noise=scenario.noise,
        seed=scenario.seed,
    )
    assert np.max(np.abs(mujoco_run.x - pinocchio.x)) < 1e-9
    assert np.max(np.abs(mujoco_run.v - pinocchio.v)) < 1e-9
    np.testing.assert_allclose(mujoco_run.iae(), pinocchio.iae(), rtol=1e-9)


def test_the_result_is_the_one_of_the_pinocchio_plant(panda, tmp_path):
    reference = tp.default_reference(panda)
    a, b = _both(panda, MujocoPlant(panda), _tsmc(panda), reference, 0.5, torque_limits=50.0)
    assert b.metadata["loop"] == a.metadata["loop"]
    assert set(b.metadata) == set(a.metadata) | {"plant_engine"}
    assert b.metadata["plant"].startswith(f"MuJoCo {mujoco.__version__} plant of")
    assert b.metadata["plant_engine"]["damping"] == [0.0] * 7
    assert b.metadata["plant_engine"]["actuator_limits"] == [None] * 7
    assert b.metadata["clipped_fraction"] == a.metadata["clipped_fraction"]
    for name in ("t", "q", "v", "x", "e", "tau", "s", "q_ref"):
        assert getattr(a, name).shape == getattr(b, name).shape
    assert a.joint_names == b.joint_names
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    loaded = tp.Result.load(b.save(tmp_path / "mujoco.npz"))
    np.testing.assert_array_equal(loaded.q, b.q)
    assert loaded.metadata["plant_engine"] == json.loads(json.dumps(b.metadata["plant_engine"]))


def test_a_plant_pickles_for_worker_processes(panda):
    import pickle

    plant = MujocoPlant(panda, damping=0.5, contacts="self")
    copy = pickle.loads(pickle.dumps(plant))
    assert copy.damping.tolist() == [0.5] * 7 and copy.options == plant.options
    a, b = _both(plant, copy, _tsmc(panda), tp.default_reference(panda), 0.2)
    np.testing.assert_array_equal(a.x, b.x)


def test_continuous_joints_run_through_the_general_loop(ur):
    a, b = _both(ur, MujocoPlant(ur), _tsmc(ur), tp.default_reference(ur), 3.0)
    assert b.metadata["loop"] == a.metadata["loop"] == "general"
    assert ur.nq == 8 and b.q.shape[1] == 8
    for joint in ur.model.joints[1:]:
        if joint.nq == 2:  # continuous: (cos, sin) on the unit circle
            c, s = b.q[:, joint.idx_q], b.q[:, joint.idx_q + 1]
            np.testing.assert_allclose(np.hypot(c, s), 1.0, rtol=0, atol=1e-15)
    assert np.max(np.abs(b.x - a.x)) < 1e-12


@pytest.mark.parametrize("control", ["zoh", "continuous"])
def test_disturbance_and_per_stage_control_are_sampled_where_pinocchios_are(paper, control):
    plant = MujocoPlant(paper.with_mass_scale(1.1))
    assert plant.fractions(SimulationOptions(1.0)) == (0.0, 0.5, 1.0)
    assert plant.fractions(SimulationOptions(1.0, integrator="implicitfast")) == (0.0,)

    def disturbance(t):
        return 2.0 * np.sin(5.0 * t) * np.ones(3)

    a = tp.simulate(
        paper.with_mass_scale(1.1), tp.TSMC(tp.PaperModel("corrected")), tp.PAPER_REFERENCE,
        3.0, noise=1e-4, seed=0, disturbance=disturbance, control=control,
    )  # fmt: skip
    b = tp.simulate(
        plant, tp.TSMC(tp.PaperModel("corrected")), tp.PAPER_REFERENCE,
        3.0, noise=1e-4, seed=0, disturbance=disturbance, control=control,
    )  # fmt: skip
    assert np.max(np.abs(b.x - a.x)) < 1e-12
    assert mujoco.get_mjcb_control() is None  # the stage hook is gone after the run


def test_inputs_held_over_the_step_when_asked(paper):
    plant = MujocoPlant(paper, stage_inputs=False)
    assert plant.fractions(SimulationOptions(1.0)) == (0.0,)

    def disturbance(t):
        return 2.0 * np.sin(5.0 * t) * np.ones(3)

    controller, reference = _tsmc(paper), tp.default_reference(paper)
    staged, held = (
        tp.simulate(p, controller, reference, 2.0, noise=1e-4, seed=0, disturbance=disturbance)
        for p in (MujocoPlant(paper), plant)
    )
    assert 1e-9 < np.max(np.abs(held.x - staged.x)) < 1e-4  # a zero-order hold of d at 1 kHz
    assert held.metadata["plant_engine"]["stage_inputs"] is False
    with pytest.raises(ParameterError, match="control") as info:
        tp.simulate(plant, controller, reference, 0.1, control="continuous")
    assert "stage_inputs=True" in info.value.hint


def test_a_control_callback_of_the_application_is_kept(paper):
    calls = []

    def theirs(m, d):
        calls.append(d.time)

    plant = MujocoPlant(paper)
    # (with a control callback set, MuJoCo's bindings cannot compile: build models first)
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    mujoco.set_mjcb_control(theirs)
    try:
        tp.simulate(
            plant, _tsmc(paper), tp.default_reference(paper), 0.01,
            disturbance=lambda t: np.ones(3),
        )  # fmt: skip
        assert calls == []  # not called for the plant's data
        assert mujoco.get_mjcb_control() is theirs
        mujoco.mj_step(m, mujoco.MjData(m))
        assert calls == [0.0]  # still called for its own models
    finally:
        mujoco.set_mjcb_control(None)


def test_staged_runs_in_threads_give_the_sequential_numbers(paper):
    plant = MujocoPlant(paper.with_mass_scale(1.1))

    def run(amplitude):
        return tp.simulate(
            plant, tp.TSMC(tp.PaperModel("corrected")), tp.PAPER_REFERENCE, 1.0,
            disturbance=lambda t: amplitude * np.sin(5.0 * t) * np.ones(3),
        ).x  # fmt: skip

    amplitudes = [0.0, 1.0, 2.0, 3.0]
    alone = [run(a) for a in amplitudes]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(run, amplitudes))
    for x, y in zip(alone, together):
        np.testing.assert_array_equal(x, y)
    assert mujoco.get_mjcb_control() is None
    assert threading.active_count() >= 1


def test_without_noise_the_tsmc_amplifies_round_off(paper):
    """Started on the reference without noise, the TSMC's |ė|^(γ-1) (not Lipschitz at
    ė = 0) turns 1e-16 into 1e-11; computed torque keeps it at round-off."""
    plant, reference = MujocoPlant(paper), tp.default_reference(paper)
    a, b = _both(paper, plant, _tsmc(paper), reference, noise=0.0)
    c, d = _both(paper, plant, tp.ComputedTorque(paper.copy()), reference, noise=0.0)
    assert np.max(np.abs(b.x - a.x)) < TRAJECTORY_ATOL
    assert np.max(np.abs(d.x - c.x)) < 1e-13


# Integrators.


def test_mujoco_integrators_against_tsmc_pins(paper):
    plant, controller = MujocoPlant(paper), _tsmc(paper)
    reference = tp.default_reference(paper)
    settings = dict(noise=1e-4, seed=0)  # see test_without_noise_the_tsmc_amplifies_round_off
    ours = {
        i: tp.simulate(paper, controller, reference, 2.0, integrator=i, **settings)
        for i in ("rk4", "euler")
    }
    theirs = {
        i: tp.simulate(plant, controller, reference, 2.0, integrator=i, **settings)
        for i in ("rk4", "euler", "implicit", "implicitfast")
    }
    assert theirs["implicit"].metadata["integrator"] == "implicit"
    assert np.max(np.abs(theirs["rk4"].x - ours["rk4"].x)) < 1e-12
    assert np.max(np.abs(theirs["euler"].x - ours["euler"].x)) < 1e-12
    # implicitfast drops the Coriolis derivative: Euler when nothing else depends on v
    assert np.max(np.abs(theirs["implicitfast"].x - ours["euler"].x)) < 1e-12
    gap = np.max(np.abs(theirs["implicit"].x - ours["euler"].x))
    assert 1e-9 < gap < 1e-2  # the Coriolis derivative changes the first-order step a little


# The mismatch.


class _Damped(tp.PinocchioModel):
    """The Pinocchio plant with viscous damping b v (its ABA on tau - b v)."""

    def __init__(self, model, damping):
        super().__init__(pin.Model(model.model), urdf_path=model.urdf_path)
        self.b = np.asarray(damping, dtype=float)

    def forward_dynamics(self, q, v, tau):
        return pin.aba(self.model, self.data, q, v, tau - self.b * v)

    def _dynamics_kernels(self, jit=None):
        return self.forward_dynamics, self.inverse_dynamics


def test_damping_is_viscous_torque_per_joint_by_name(paper):
    plant = MujocoPlant(paper, damping={"joint2": 0.8}, armature=0.0)
    np.testing.assert_array_equal(plant.damping, [0.0, 0.8, 0.0])
    a, b = _both(_Damped(paper, [0.0, 0.8, 0.0]), plant, _tsmc(paper), tp.default_reference(paper))
    assert np.max(np.abs(b.x - a.x)) < 1e-12
    undamped = tp.simulate(
        paper, _tsmc(paper), tp.default_reference(paper), 2.0, noise=1e-4, seed=0
    )
    assert np.max(np.abs(undamped.x - b.x)) > 1e-6  # the damping did something


def test_armature_is_the_inertia_pinocchio_adds_with_model_armature(paper):
    added = np.array([0.05, 0.1, 0.02])
    plant = MujocoPlant(paper, armature=added)
    rotor = pin.Model(paper.model)
    rotor.armature = added
    with_rotor = tp.PinocchioModel(rotor)
    q = np.array([0.3, -0.4, 1.1])
    mass, _ = plant.mass_and_bias(q, np.zeros(3))
    np.testing.assert_allclose(mass, with_rotor.mass_matrix(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(mass - paper.mass_matrix(q), np.diag(added), atol=1e-14)
    a, b = _both(with_rotor, plant, _tsmc(paper), tp.default_reference(paper))
    assert np.max(np.abs(b.x - a.x)) < 1e-12


def _one_joint_urdf(tmp_path: Path, dynamics: str = "") -> Path:
    path = tmp_path / "turntable.urdf"
    path.write_text(
        f"""<robot name="turntable">
  <link name="base"/>
  <link name="table"><inertial><mass value="2"/><origin xyz="0 0 0"/>
    <inertia ixx="0.3" iyy="0.3" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="spin" type="revolute"><parent link="base"/><child link="table"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="7" velocity="3"/>{dynamics}</joint>
</robot>"""
    )
    return path


def _open_loop(plant, torque, seconds=1.0, dt=1e-3, v0=0.0):
    stepper = plant.stepper(SimulationOptions(duration=seconds, dt=dt))
    stepper.x[:] = [0.0, v0]
    out = np.empty(2)
    for _ in range(round(seconds / dt)):
        stepper.step(out, np.array([torque]))
    return out


def test_coulomb_friction_holds_below_its_level_and_slides_above(tmp_path):
    table = tp.PinocchioModel.from_urdf(_one_joint_urdf(tmp_path))
    plant = MujocoPlant(table, friction=1.0)
    sliding = _open_loop(plant, 2.0)
    assert sliding[1] == pytest.approx((2.0 - 1.0) / 0.5 * 1.0, rel=2e-3)  # v = (τ - f) t / I
    held = _open_loop(plant, 0.5)
    assert abs(held[1]) < 2e-3  # a soft constraint: a creep, not the free 1 rad/s
    free = _open_loop(MujocoPlant(table), 0.5)
    assert free[1] == pytest.approx(0.5 / 0.5, rel=1e-12)
    stopping = _open_loop(plant, 0.0, seconds=0.4, v0=1.0)  # 1 rad/s stops in I v / f = 0.5 s
    assert stopping[1] == pytest.approx(1.0 - 1.0 / 0.5 * 0.4, abs=0.02)


def test_actuator_limits_clamp_the_plant_input_the_controller_does_not_see(panda):
    reference, settings = tp.default_reference(panda), dict(noise=1e-4, seed=0)
    free = tp.simulate(panda, _tsmc(panda), reference, 1.0, **settings)
    limits = 0.9 * np.max(np.abs(free.tau), axis=0)
    clipped = tp.simulate(panda, _tsmc(panda), reference, 1.0, torque_limits=limits, **settings)
    plant = MujocoPlant(panda, actuator_limits=limits)
    limited = tp.simulate(plant, _tsmc(panda), reference, 1.0, **settings)
    assert "clipped_fraction" not in limited.metadata
    assert np.all(np.max(np.abs(limited.tau), axis=0) > limits)  # the command, as it was
    assert min(clipped.metadata["clipped_fraction"]) > 0.1
    assert np.max(np.abs(limited.x - clipped.x)) < TRAJECTORY_ATOL
    described = MujocoPlant(panda, description=True)
    np.testing.assert_array_equal(described.actuator_limits, [87, 87, 87, 87, 12, 12, 12])
    assert MujocoPlant(panda, description=True, actuator_limits={"panda_joint7": 3.0}) \
        .actuator_limits.tolist() == [np.inf] * 6 + [3.0]  # fmt: skip


def test_the_descriptions_damping_and_friction_only_when_asked(tmp_path):
    path = _one_joint_urdf(tmp_path, '<dynamics damping="0.4" friction="0.2"/>')
    table = tp.PinocchioModel.from_urdf(path)
    assert MujocoPlant(table).damping.tolist() == [0.0]
    described = MujocoPlant(table, description=True, damping=0.1)
    assert described.damping.tolist() == [pytest.approx(0.5)]
    assert described.friction.tolist() == [pytest.approx(0.2)]
    assert described.actuator_limits.tolist() == [7.0]
    assert described.mj_model.dof_damping.tolist() == [pytest.approx(0.5)]
    # with it, the plant slows down: v' = (τ - b v - f) / I
    assert _open_loop(described, 1.0)[1] < _open_loop(MujocoPlant(table), 1.0)[1] - 0.1


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"damping": -1.0}, "damping"),
        ({"friction": float("nan")}, "friction"),
        ({"armature": [0.1, "x"]}, "armature"),
        ({"actuator_limits": 0.0}, "actuator_limits"),
        ({"damping": {"joint1": -0.1}}, "damping"),
        ({"damping": True}, "damping"),
        ({"contacts": ("floor", "ceiling")}, "contacts"),
        ({"floor_height": float("inf")}, "floor_height"),
        ({"joint_limits": "yes"}, "joint_limits"),
    ],
)
def test_options_are_checked(changes, match):
    with pytest.raises(ParameterError, match=match):
        MujocoOptions(**changes)


def test_options_are_checked_against_the_arm(paper):
    with pytest.raises(ParameterError, match=r"3 \(one per joint"):
        MujocoPlant(paper, damping=[0.1, 0.2])
    with pytest.raises(ParameterError, match="a joint name"):
        MujocoPlant(paper, friction={"elbow": 1.0})
    with pytest.raises(ParameterError, match="MuJoCo plant option"):
        MujocoPlant(paper, dampin=0.1)
    with pytest.raises(ModelError, match="PinocchioModel"):
        MujocoPlant(tp.PaperModel("corrected"))
    assert MujocoOptions(contacts="floor").contacts == ("floor",)
    assert not MujocoOptions().mismatch and MujocoOptions(armature={"joint1": 0.1}).mismatch


# Contacts.


def test_contacts_need_collision_geometry(paper, panda):
    with pytest.raises(ModelError, match="collision geometry"):
        MujocoPlant(tp.PinocchioModel(pin.Model(panda.model)), contacts="floor")
    plant = MujocoPlant(panda, contacts=("self",))
    assert plant.mj_model.ngeom == 9  # the collision meshes of link0 .. link7 and the hand
    assert plant.mj_model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT == 0
    assert MujocoPlant(panda).mj_model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    mass, bias = dynamics_checks(plant, panda, samples=50, seed=1)
    assert mass.passed and bias.passed  # the geometry adds no mass


@pytest.mark.parametrize("filename", ["meshes/missing.stl", "../outside/tri.stl", "http://x/a.stl"])
def test_a_collision_mesh_not_read_is_no_contact_shape(filename, tmp_path, caplog):
    # Missing, outside the folders or remote: the checker warns and never reads it; the plant
    # is built without that shape (it was a KeyError, an internal error, before).
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "tri.stl").write_text("solid t\nendsolid t\n")
    text = tp.PAPER_URDF.read_text().replace(
        '<link name="base_link">',
        f'<link name="base_link"><collision><geometry><mesh filename="{filename}"/>'
        "</geometry></collision>",
        1,
    )
    urdf = tmp_path / "arm" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(text)
    arm = tp.PinocchioModel.from_urdf(urdf)
    with caplog.at_level(logging.WARNING):
        plant = MujocoPlant(arm, contacts=("floor", "self"))
    assert "no contact shape of the MuJoCo plant" in caplog.text
    base = MujocoPlant(tp.PinocchioModel.from_urdf(tp.PAPER_URDF), contacts=("floor", "self"))
    assert plant.mj_model.ngeom == base.mj_model.ngeom  # the floor and the arm's own shapes


PLY_TETRAHEDRON = """ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
element face 4
property list uchar int vertex_indices
end_header
0 0 0
0.1 0 0
0 0.1 0
0 0 0.1
3 0 2 1
3 0 1 3
3 0 3 2
3 1 2 3
"""


@pytest.mark.parametrize("suffix", [".ply", ".zip", ".3mf"])
def test_collision_mesh_formats_converted_from_their_bytes_alone(suffix, tmp_path):
    # An archive could inflate without bound (a 1 MB zip of 1 GiB took 3.3 GB): refused.
    folder = tmp_path / "arm"
    folder.mkdir()
    (folder / f"c{suffix}").write_text(PLY_TETRAHEDRON if suffix == ".ply" else "PK")
    text = tp.PAPER_URDF.read_text().replace(
        '<link name="base_link">',
        f'<link name="base_link"><collision><geometry><mesh filename="c{suffix}"/>'
        "</geometry></collision>",
        1,
    )
    (folder / "arm.urdf").write_text(text)
    arm = tp.PinocchioModel.from_urdf(folder / "arm.urdf")
    if suffix == ".ply":
        assert MujocoPlant(arm, contacts="floor").mj_model.nmesh == 1
    else:
        with pytest.raises(UrdfError, match=f"format '\\{suffix}' is not converted"):
            MujocoPlant(arm, contacts="floor")


def test_self_contacts_are_none_at_home_and_the_dynamics_unchanged(panda):
    plant = MujocoPlant(panda, contacts=("self",))
    a, b = _both(panda, plant, _tsmc(panda), tp.default_reference(panda), 1.0)
    assert np.max(np.abs(b.x - a.x)) < 1e-12


def test_a_floor_in_the_way_stops_the_arm_and_is_reported(panda, caplog):
    reference = tp.default_reference(panda)
    free = tp.simulate(panda, _tsmc(panda), reference, 1.0)
    tip = max(
        panda.frame_placements(q)[panda.end_effector_frame()][2, 3] for q in free.q[::50]
    )  # the hand's highest point along the run
    plant = MujocoPlant(panda, contacts="floor", floor_height=tip - 0.05)
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.simulation.mujoco_plant"):
        blocked = tp.simulate(plant, _tsmc(panda), reference, 1.0)
    assert "initial state has" in caplog.text or np.max(np.abs(blocked.e)) > 1e-3
    assert np.max(np.abs(blocked.e)) > 100 * np.max(np.abs(free.e))
    assert np.all(np.isfinite(blocked.q))


# Divergence and MuJoCo's warnings.


def test_divergence_is_reported_and_warnings_go_to_logging(paper, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant(paper)
    with caplog.at_level(logging.WARNING, logger="tsmc_pin.simulation.mujoco_plant"):
        with pytest.raises(SimulationDiverged) as info:
            tp.simulate(
                plant, _tsmc(paper), tp.default_reference(paper), 1.0,
                disturbance=lambda t: np.full(3, 1e30),
            )  # fmt: skip
    assert info.value.result is not None and info.value.t < 0.1
    assert "MuJoCo:" in caplog.text
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert list(tmp_path.iterdir()) == []


# MJCF.

MJCF = """<mujoco model="three_link">
  <default><joint damping="0.3" armature="0.02" frictionloss="0.1"/></default>
  <worldbody>
    <geom type="plane" size="2 2 0.1"/>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-3 3"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04"/>
      <body name="link2" pos="0 0 0.3" euler="0.2 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" ref="0.3"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.035"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="slide" axis="1 0 0" range="-0.1 0.1"/>
          <geom type="box" size="0.05 0.03 0.02" pos="0.05 0 0"/>
          <body name="tool" pos="0.1 0 0"><geom type="sphere" size="0.03"/></body>
        </body>
      </body>
    </body>
    <body name="ball" pos="1 0 0.5">
      <freejoint name="ball_free"/><geom type="sphere" size="0.05"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" gear="10" ctrlrange="-2 2"/>
    <position joint="j2" kp="50"/>
    <motor joint="j3" forcerange="-20 20"/>
  </actuator>
  EXTRA
</mujoco>"""


def _mjcf(tmp_path, extra="", text=MJCF):
    path = tmp_path / "arm.xml"
    path.write_text(text.replace("EXTRA", extra))
    return path


def test_mjcf_plant_and_its_pinocchio_model_are_one_arm(tmp_path):
    plant = MujocoPlant.from_mjcf(_mjcf(tmp_path))
    model = plant.model
    assert model.joint_names == ("j1", "j2", "j3")  # the ball's free joint is the scene's
    masses = [mujoco.MjModel.from_xml_path(str(tmp_path / "arm.xml")).body(b).mass[0] for b in (
        "link1", "link2", "link3")]  # fmt: skip
    assert model.masses[:2] == pytest.approx(masses[:2])  # inertia from the geometry
    mass, bias = dynamics_checks(plant, model, samples=200, seed=2)
    assert mass.passed and bias.passed
    controller = tp.ComputedTorque(model.copy())
    a, b = _both(model, plant, controller, tp.default_reference(model))
    assert np.max(np.abs(b.x - a.x)) < 1e-12  # joint j2's ref (qpos0 = 0.3) is x = 0
    assert plant.damping.tolist() == [0.0] * 3  # the file's passive forces: only when asked
    described = MujocoPlant.from_mjcf(tmp_path / "arm.xml", description=True)
    assert described.damping.tolist() == [0.3] * 3
    assert described.friction.tolist() == [0.1] * 3
    assert described.actuator_limits.tolist() == [20.0, np.inf, 20.0]  # gear x ctrl, force
    assert described.mj_model.nu == 3  # the file's actuators are gone; a motor per joint
    assert described.mj_model.actuator(2).name == "tsmc_motor_j3"


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ('<equality><joint joint1="j1" joint2="j3"/></equality>', "equality constraints"),
        ("<tendon/>", None),  # an empty tendon section compiles to no tendon: accepted
    ],
)
def test_mjcf_refusals(tmp_path, extra, match):
    if match is None:
        assert MujocoPlant.from_mjcf(_mjcf(tmp_path, extra)).model.nv == 3
        return
    with pytest.raises(ModelError, match=match):
        MujocoPlant.from_mjcf(_mjcf(tmp_path, extra))


def test_mjcf_files_are_read_by_the_description_reader(tmp_path):
    """The MJCF plant reads its file as every command does (tsmc_pin.descriptions.mjcf): an
    include or a mesh only inside the allowed folders, handed to MuJoCo from memory."""
    (tmp_path / "outside.xml").write_text("<mujoco/>")
    inner = tmp_path / "arm"
    inner.mkdir()
    with pytest.raises(UrdfError, match="outside"):
        MujocoPlant.from_mjcf(_mjcf(inner, '<include file="../outside.xml"/>'))
    with pytest.raises(UrdfError, match="no such file"):
        MujocoPlant.from_mjcf(_mjcf(tmp_path, '<include file="other.xml"/>'))


def test_mjcf_refusals_of_the_file_and_the_joints(tmp_path):
    with pytest.raises(UrdfError, match="no such file"):
        MujocoPlant.from_mjcf(tmp_path / "none.xml")
    (tmp_path / "robot.xml").write_text("<robot name='r'><link name='a'/></robot>")
    with pytest.raises(UrdfError, match="not MJCF"):
        MujocoPlant.from_mjcf(tmp_path / "robot.xml")
    with pytest.raises(ModelError, match="no joint named 'elbow'"):
        MujocoPlant.from_mjcf(_mjcf(tmp_path), joints=["j1", "elbow"])
    with pytest.raises(ModelError, match="free joint"):
        MujocoPlant.from_mjcf(_mjcf(tmp_path), joints=["j1", "ball_free"])


def test_a_broken_collision_mesh_is_a_urdf_error(tmp_path):
    (tmp_path / "flat.stl").write_text("solid x\nendsolid x\n")
    path = _one_joint_urdf(tmp_path)
    text = path.read_text().replace(
        "</inertial></link>",
        '</inertial><collision><geometry><mesh filename="flat.stl"/></geometry></collision></link>',
    )
    path.write_text(text)
    table = tp.PinocchioModel.from_urdf(path)
    with pytest.raises(ModelError, match=r"STL file '0_flat\.stl'"):
        MujocoPlant(table, contacts="floor")


# The benchmark script (no time is asserted).


@pytest.mark.slow
def test_the_benchmark_script_writes_every_case(tmp_path):
    out = tmp_path / "bench.json"
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "mujoco_plant.py"
    done = subprocess.run(
        [sys.executable, str(script), "--quick", "--duration", "0.05", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    cases = [(r["case"], r["kernels"]) for r in report["rows"]]
    assert len(cases) == len(set(cases)) and len(cases) in (8, 16)
    for row in report["rows"]:
        assert row["pinocchio_step_us"] > 0 and row["mujoco_step_us"] > 0
        assert row["ratio"] == pytest.approx(row["mujoco_step_us"] / row["pinocchio_step_us"])
    assert report["machine"]["mujoco"] == mujoco.__version__


def test_a_collision_mesh_over_the_bound_is_refused_before_reading(tmp_path, monkeypatch):
    from tsmc_pin.simulation import mujoco_model

    monkeypatch.setattr(mujoco_model, "MAX_MESH_BYTES", 100)
    (tmp_path / "big.stl").write_bytes(b"\0" * 101)
    path = _one_joint_urdf(tmp_path)
    path.write_text(
        path.read_text().replace(
            "</inertial></link>",
            '</inertial><collision><geometry><mesh filename="big.stl"/></geometry></collision>'
            "</link>",
        )
    )
    with pytest.raises(UrdfError, match="101 bytes, more than 100"):
        MujocoPlant(tp.PinocchioModel.from_urdf(path), contacts="floor")

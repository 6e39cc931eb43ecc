"""The MJCF model: structure, Table 1 inertials, named elements, stability (Menagerie-style checks)."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robot_mjcf import ROBOT_XML, SCENE_XML
from wmr_sim.model import load_model
from wmr_sim.params import DEFAULT

# Paper, Table 1 (kg; kg m^2), typed here from the paper, not from the model.
TABLE1 = {
    "frame": (2.3, (4.835e-3, 5.45e-3, 9.226e-3)),
    "left_motor": (0.37, (1.92e-4, 1.92e-4, 4e-5)),
    "right_motor": (0.37, (1.92e-4, 1.92e-4, 4e-5)),
    "left_odometer": (0.0042, (3.66e-7, 3.66e-7, 7.21e-7)),
    "right_odometer": (0.0042, (3.66e-7, 3.66e-7, 7.21e-7)),
    "left_wheel": (0.136, (2.1e-4, 1.1e-4, 1.1e-4)),
    "right_wheel": (0.136, (2.1e-4, 1.1e-4, 1.1e-4)),
    "caster_ball": (0.00419, (1.67e-7, 1.67e-7, 1.67e-7)),
}


@pytest.fixture(scope="module")
def model():
    m, ix = load_model()
    return m, ix


def test_files_exist_and_robot_compiles_alone():
    assert ROBOT_XML.is_file() and SCENE_XML.is_file()
    m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    assert m.nbody == 9  # world + 8 bodies


def test_eight_named_bodies_with_table1_inertials(model):
    m, _ = model
    names = {m.body(i).name for i in range(1, m.nbody)}
    assert names == set(TABLE1)
    for name, (mass, inertia) in TABLE1.items():
        b = m.body(name)
        assert b.mass[0] == pytest.approx(mass, rel=1e-12), name
        assert np.allclose(b.inertia, inertia, rtol=1e-12), (name, b.inertia)


def test_total_mass(model):
    m, _ = model
    expected = 2.3 + 2 * 0.37 + 2 * 0.0042 + 2 * 0.136 + 0.00419   # Table 1
    assert mujoco.mj_getTotalmass(m) == pytest.approx(expected)


def test_named_joints_actuators_and_degrees_of_freedom(model):
    m, ix = model
    for j in ("left_wheel", "right_wheel"):
        assert m.joint(j).type[0] == mujoco.mjtJoint.mjJNT_HINGE
    for j in ("left_odometer_slide", "right_odometer_slide"):
        jt = m.joint(j)
        assert jt.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
        assert jt.stiffness[0] > 0 and m.qpos_spring[jt.qposadr[0]] < 0   # spring with preload (pushes down)
    for j in ("left_odometer", "right_odometer"):
        assert m.joint(j).type[0] == mujoco.mjtJoint.mjJNT_HINGE
    assert m.joint("caster_ball").type[0] == mujoco.mjtJoint.mjJNT_BALL
    assert {m.actuator(i).name for i in range(m.nu)} == {"left_wheel_motor", "right_wheel_motor"}
    # Odometer hinges carry no actuator.
    assert set(m.actuator_trnid[:, 0]) == {m.joint("left_wheel").id, m.joint("right_wheel").id}


def test_wheel_axis_is_lateral_and_odometers_in_line(model):
    m, ix = model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for side, sign in (("left", 1), ("right", -1)):
        axis = d.xaxis[m.joint(f"{side}_wheel").id]
        assert np.allclose(axis, [0, 1, 0], atol=1e-12)
        odo_axis = d.xaxis[m.joint(f"{side}_odometer").id]
        assert np.allclose(odo_axis, [0, 1, 0], atol=1e-12)
        # Odometer measures the path of its wheel: same lateral position.
        assert d.xpos[m.body(f"{side}_odometer").id][1] == pytest.approx(d.xpos[m.body(f"{side}_wheel").id][1])
        assert sign * d.xpos[m.body(f"{side}_wheel").id][1] > 0


def test_radii_copies_agree_with_params(model):
    _, ix = model
    assert ix.wheel_radius == pytest.approx(0.05)                      # Table 2 outer radius
    assert ix.odometer_radius == pytest.approx(DEFAULT.odometer.radius, abs=5e-5)   # 18.8 mm


def _warnings(d):
    return {k: d.warning[v].number for k, v in mujoco.mjtWarning.__members__.items()
            if k != "mjNWARNING" and d.warning[v].number}


def test_rest_stability_drift_below_1mm_over_10s(model):
    m, ix = model
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, nstep=int(0.5 / m.opt.timestep))        # settle on the contacts
    p0 = d.qpos[ix.root_qpos:ix.root_qpos + 3].copy()
    mujoco.mj_step(m, d, nstep=int(10.0 / m.opt.timestep))
    drift = np.linalg.norm(d.qpos[ix.root_qpos:ix.root_qpos + 3] - p0)
    assert drift < 1e-3, drift
    assert not _warnings(d)


def test_random_voltages_raise_no_mujoco_warning():
    from wmr_sim.plants import MujocoPlant
    plant = MujocoPlant()
    rng = np.random.default_rng(1234)
    n = 1000                          # 10 s at 100 Hz
    volts = rng.uniform(-12.0, 12.0, size=(n, 2))
    plant.reset()
    with plant.session():
        for k in range(n):
            plant.set_voltage(*volts[k])
            plant.advance(10)         # raises SimulationDiverged on any warning
    assert not _warnings(plant.data)
    assert np.all(np.isfinite(plant.data.qpos))

"""The robot description against the seed's tables, and the generated model files."""

import json
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from aaubot.robot.description import MOTORS, MotorSize, default_description
from aaubot.robot.joints import DUAL_MOTOR, JOINT_NAMES, Joint
from aaubot.robot.model_files import MJCF_NAME, REPO_MODELS_DIR, URDF_NAME, mjcf_text, urdf_text
from aaubot.robot.wiring import MOTORS_BY_INDEX, motor_by_node

DESC = default_description()


def test_total_mass_is_the_seeds_simulation_mass():
    # Table C.2 without the 14 motor bodies sums to 68.46 kg; the seed simulates 68.47 kg:
    # 0.015 kg covers the seed's rounding of the printed masses (two decimals each).
    assert DESC.total_mass_kg == pytest.approx(68.47, abs=0.015)
    assert DESC.total_mass_kg == pytest.approx(68.46, abs=1e-9)  # exact sum of the table


@pytest.mark.parametrize("number,upper,lower", [
    (1, 0, -90), (2, 15, -10), (3, 19, -19), (4, 1, -95), (5, 11, -17), (6, 11, -81),
    (7, 27, -19), (8, 27, -19), (9, 81, -11), (10, 11, -17), (11, 95, -1), (12, 19, -19),
    (13, 15, -10), (14, 0, -90), (15, 28, -19), (16, 11, -13), (17, 56, -1), (18, 6, -33),
    (19, 6, -33)])
def test_limits_are_table_5_3(number, upper, lower):
    j = DESC.joint(number)
    assert np.degrees(j.upper_rad) == pytest.approx(upper, abs=1e-12)
    assert np.degrees(j.lower_rad) == pytest.approx(lower, abs=1e-12)


def test_motor_table_5_2_and_counts():
    assert sum(j.actuated for j in DESC.joints) == 17
    assert sum(j.n_motors for j in DESC.joints) == 23 == len(MOTORS_BY_INDEX)
    assert {j.joint for j in DESC.joints if j.dual_motor} == set(DUAL_MOTOR)
    assert DESC.joint(3).gear_ratio == 320 and DESC.joint(3).gear_ratio_c1 == 211
    assert DESC.joint(6).gear_ratio == 257 and DESC.joint(6).gear_ratio_c1 == 342
    assert DESC.joint(2).motor is MotorSize.W60 and DESC.joint(2).motor_c1 is MotorSize.W90
    assert DESC.joint(18).max_velocity_rad_s == 7.31
    # Table 5.2's max link velocity is the motor's nominal speed through the gear (Table 5.1):
    # 7000 rpm / 320 = 2.29 rad/s; the table prints two decimals (0.01 rad/s).
    for j in DESC.joints:
        if j.actuated:
            assert MOTORS[j.motor].nominal_speed_rad_s / j.gear_ratio == pytest.approx(
                j.max_velocity_rad_s, abs=0.011), j.name


def test_reflected_inertia_is_n_jm_g_squared():
    # Knee: two 150 W motors (J_m = 138 g cm^2) through G = 133.
    assert DESC.joint(4).reflected_rotor_inertia_kg_m2 == pytest.approx(2 * 138e-7 * 133**2,
                                                                       rel=1e-12)


def test_wiring_is_table_k1():
    assert motor_by_node(0x16).joint is Joint.RIGHT_ANKLE_PITCH  # 3 + 19
    assert motor_by_node(0x1F).joint is Joint.LEFT_ANKLE_PITCH  # 12 + 19
    assert motor_by_node(0x13).can_bus == 2 and motor_by_node(0x12).can_bus == 3
    assert [m.index for m in MOTORS_BY_INDEX] == list(range(23))


def test_model_info_json_keys():
    out = subprocess.run([sys.executable, "-m", "aaubot.cli", "model", "info", "--json"],
                         check=True, capture_output=True, text=True).stdout
    doc = json.loads(out)
    assert doc["total_mass_kg"] == pytest.approx(68.46)
    assert [j["number"] for j in doc["joints"]] == list(range(1, 20))
    for key in ("number", "name", "axis", "actuated", "lower_deg", "upper_deg",
                "max_velocity_rad_s", "gear_ratio", "dual_motor"):
        assert key in doc["joints"][0]
    assert doc["joints"][8]["name"] == "left_hip_pitch" and doc["joints"][8]["upper_deg"] == 81


def _mujoco():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = mujoco.MjModel.from_xml_string(mjcf_text())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(10):
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), "MuJoCo raised warnings"
    return m


def test_urdf_and_mjcf_agree():
    """Same link masses, inertias, CoMs, joint names, axes and limits in both files."""
    m = _mujoco()
    pm = pin.buildModelFromXML(urdf_text(), pin.JointModelFreeFlyer())
    assert pin.computeTotalMass(pm) == pytest.approx(sum(m.body_mass), rel=1e-12)
    for link in DESC.links:
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link.name)
        assert m.body_mass[bid] == pytest.approx(link.inertial.mass_kg, rel=1e-12)
        fid = pm.getFrameId(link.name, pin.FrameType.BODY)
        inertia = pm.inertias[pm.frames[fid].parentJoint]
        if link.parent is not None:  # the pelvis shares nothing: its joint is the free-flyer
            assert inertia.mass == pytest.approx(link.inertial.mass_kg, rel=1e-12)
            np.testing.assert_allclose(inertia.lever, m.body_ipos[bid], atol=1e-12)
            # MuJoCo stores principal moments + a frame; the description is diagonal already.
            np.testing.assert_allclose(np.sort(np.diag(inertia.inertia)),
                                       np.sort(m.body_inertia[bid]), rtol=1e-9)
    for spec in DESC.joints:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
        assert jid >= 0, spec.name
        np.testing.assert_allclose(m.jnt_axis[jid], spec.model_axis, atol=1e-12)
        np.testing.assert_allclose(m.jnt_range[jid], [spec.lower_rad, spec.upper_rad], atol=1e-12)
        pj = pm.joints[pm.getJointId(spec.name)]
        np.testing.assert_allclose(pm.lowerPositionLimit[pj.idx_q], spec.lower_rad, atol=1e-12)
        np.testing.assert_allclose(pm.upperPositionLimit[pj.idx_q], spec.upper_rad, atol=1e-12)
        if spec.actuated:
            assert m.dof_armature[m.jnt_dofadr[jid]] == pytest.approx(
                spec.reflected_rotor_inertia_kg_m2, rel=1e-12)
    assert set(JOINT_NAMES) <= {pm.names[i] for i in range(pm.njoints)}


def test_checked_in_model_files_are_fresh():
    for name, text in ((URDF_NAME, urdf_text()), (MJCF_NAME, mjcf_text())):
        path = REPO_MODELS_DIR / name
        assert path.exists(), f"{path} missing: run aaubot model export"
        assert path.read_text() == text, (
            f"{path} is stale: run `aaubot model export --urdf models/{URDF_NAME} "
            f"--mjcf models/{MJCF_NAME}`")


def test_unknown_joint_names_the_valid_ones():
    from aaubot.errors import UnknownJoint

    with pytest.raises(UnknownJoint, match="left_hip_pitch"):
        Joint.parse("left_hip_pich")
    with pytest.raises(UnknownJoint):
        Joint.parse(20)
    assert Joint.parse("left-hip-pitch") is Joint.LEFT_HIP_PITCH and Joint.parse(9) is Joint(9)

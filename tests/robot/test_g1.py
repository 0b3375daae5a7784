"""The compiled G1 model matches robots/g1/g1.toml; the robot stands under balanced PD."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from switch_app.robot import g1
from switch_app.robot.stand import StandController

# SDK order, written out here independently of the config (README of ../shared/motions).
SDK_ORDER = (
    [
        f"{s}_{j}_joint"
        for s in ("left", "right")
        for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
    ]
    + ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
    + [
        f"{s}_{j}_joint"
        for s in ("left", "right")
        for j in (
            "shoulder_pitch",
            "shoulder_roll",
            "shoulder_yaw",
            "elbow",
            "wrist_roll",
            "wrist_pitch",
            "wrist_yaw",
        )
    ]
)


@pytest.fixture(scope="module")
def cfg():
    return g1.robot_cfg()


def test_joint_order_is_sdk_order(model, cfg):
    assert list(cfg.joint_names) == SDK_ORDER
    hinge = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(1, model.njnt)]
    assert hinge == SDK_ORDER
    assert model.nq == 36 and model.nv == 35 and model.nu == 29
    # qpos address of hinge i is 7 + i: the CSV's columns map straight onto qpos[7:].
    assert [int(model.jnt_qposadr[i]) for i in range(1, model.njnt)] == list(range(7, 36))


def test_actuator_gains_follow_armature(model, cfg):
    w = 2 * math.pi * 10.0
    # 7520-14 (hip pitch): 0.489e-4 * (4.5 * 3.1818)^2 + 0.098e-4 * 3.1818^2 + 0.533e-4
    arm_7520_14 = 0.489e-4 * (4.5 * (1 + 48 / 22)) ** 2 + 0.098e-4 * (1 + 48 / 22) ** 2 + 0.533e-4
    assert cfg.armature[0] == pytest.approx(arm_7520_14)
    assert cfg.kp[0] == pytest.approx(arm_7520_14 * w**2)  # ~40.18 N m/rad, BeyondMimic's value
    assert cfg.kp[0] == pytest.approx(40.18, abs=0.01)
    assert cfg.kp[3] == pytest.approx(99.10, abs=0.01)  # knee, 7520-22
    assert cfg.kp[4] == pytest.approx(28.50, abs=0.01)  # ankle: two 5020s
    for i, name in enumerate(cfg.joint_names):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert model.actuator_trnid[a, 0] == mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_JOINT, name
        )
        assert model.actuator_gainprm[a, 0] == pytest.approx(cfg.kp[i])
        assert model.actuator_biasprm[a, 1] == pytest.approx(-cfg.kp[i])
        assert model.actuator_biasprm[a, 2] == pytest.approx(-cfg.kd[i])
        assert cfg.kd[i] == pytest.approx(2 * 2.0 * cfg.armature[i] * w)
        assert model.dof_armature[model.jnt_dofadr[model.actuator_trnid[a, 0]]] == pytest.approx(
            cfg.armature[i]
        )
        assert model.actuator_forcerange[a, 1] == pytest.approx(cfg.effort_limit[i])
        assert cfg.action_scale[i] == pytest.approx(0.25 * cfg.effort_limit[i] / cfg.kp[i])


def test_limits(model, cfg):
    eff = dict(zip(cfg.joint_names, cfg.effort_limit, strict=True))
    vel = dict(zip(cfg.joint_names, cfg.velocity_limit, strict=True))
    assert eff["left_knee_joint"] == 139.0 and vel["left_knee_joint"] == 20.0
    assert eff["left_ankle_pitch_joint"] == 50.0 and eff["waist_roll_joint"] == 50.0
    assert eff["left_wrist_yaw_joint"] == 5.0 and vel["left_wrist_yaw_joint"] == 22.0
    assert np.all(model.jnt_limited[1:])
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    assert np.all((cfg.default_joint_pos >= lo) & (cfg.default_joint_pos <= hi))


def test_bodies_and_feet_exist(model, cfg):
    names = g1.robot_body_names(model)
    assert len(names) == 30 and names[0] == cfg.root_body
    for b in (*cfg.tracked_bodies, *cfg.feet, cfg.anchor_body):
        assert b in names
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, cfg.head_site["name"]) >= 0
    foot = re.compile(cfg.foot_geoms)
    feet = [
        g
        for g in range(model.ngeom)
        if foot.search(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
    ]
    assert len(feet) == 14
    assert all(model.geom_condim[g] == 3 and model.geom_priority[g] == 1 for g in feet)


def test_home_keyframe_puts_feet_on_floor(model, cfg):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    np.testing.assert_allclose(data.qpos[7:], cfg.default_joint_pos)
    np.testing.assert_allclose(data.ctrl, cfg.default_joint_pos)
    mujoco.mj_kinematics(model, data)
    assert abs(g1.lowest_foot_point(model, data, cfg)) < 1e-6


def test_robot_stands_still_for_5s_under_balanced_pd(model, cfg):
    """5 s at the default pose: PD targets + ankle/torso balance corrections (see stand.py)."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    q0 = data.qpos.copy()
    ctl = StandController(model)
    mujoco.mj_forward(model, data)
    steps = int(5.0 / model.opt.timestep)
    root_at_3s = None
    for k in range(steps):
        data.ctrl[:] = ctl.targets(data, cfg.default_joint_pos)
        mujoco.mj_step(model, data)
        assert data.qpos[2] > q0[2] - 0.05, f"fell at t={k * model.opt.timestep:.2f}s"
        if k == int(3.0 / model.opt.timestep):
            root_at_3s = data.qpos[:3].copy()
    assert np.abs(data.qpos[:2] - q0[:2]).max() < 0.05  # settles within 5 cm of the start
    assert np.abs(data.qpos[:3] - root_at_3s).max() < 2e-3  # and is still for the last 2 s
    assert np.abs(data.qvel).max() < 0.02
    assert np.abs(data.qpos[7:] - q0[7:]).max() < 0.15  # knees sag ~0.1 rad under gravity


def test_plain_pd_alone_cannot_stand(model, cfg):
    """Document the physics: soft BeyondMimic gains make joint PD alone fall within ~2 s."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mass = float(model.body_subtreemass[1])
    mujoco.mj_forward(model, data)
    h = data.subtree_com[1, 2]
    ankle_k = cfg.kp[[4, 5, 10, 11]][[0, 2]].sum()  # both ankle pitch joints
    assert ankle_k < mass * 9.81 * h  # statically unstable inverted pendulum
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.qpos[2] < 0.5

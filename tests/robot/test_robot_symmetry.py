"""The left-right mirror maps agree with MuJoCo's kinematics of the G1."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from switch_app.robot import g1
from switch_app.robot.symmetry import mirror_for, name_permutation


@pytest.fixture(scope="module")
def mirror():
    c = g1.robot_cfg()
    return mirror_for(c.joint_names, (*c.tracked_bodies, c.head_site["name"]))


def test_mirror_is_an_involution(mirror):
    q = np.random.default_rng(0).normal(size=(5, 29))
    np.testing.assert_allclose(mirror.joints(mirror.joints(q)), q)
    p = np.random.default_rng(1).normal(size=(5, len(mirror.body_perm), 3))
    np.testing.assert_allclose(mirror.keypoints(mirror.keypoints(p)), p)


def test_default_pose_is_symmetric(mirror):
    q0 = g1.robot_cfg().default_joint_pos
    np.testing.assert_allclose(mirror.joints(q0), q0, atol=1e-12)


def test_mirrored_joints_give_mirrored_bodies(model, mirror):
    """FK of mirrored joint angles = mirror image (y -> -y, left <-> right) of every body."""
    names = g1.robot_body_names(model)
    ids = g1.body_ids(model, names)
    perm = name_permutation(names)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    rng = np.random.default_rng(2)
    d = mujoco.MjData(model)
    for _ in range(5):
        q = rng.uniform(0.3 * lo, 0.3 * hi)  # inside both sides' ranges
        pos = []
        for joints in (q, mirror.joints(q)):
            d.qpos[:] = 0
            d.qpos[3] = 1.0
            d.qpos[7:] = joints
            mujoco.mj_kinematics(model, d)
            pos.append(d.xpos[ids].copy())
        np.testing.assert_allclose(pos[1], pos[0][perm] * [1, -1, 1], atol=1e-4)


def test_mirrored_ranges_match(model, mirror):
    """A roll/yaw joint's range mirrors its counterpart's: [a, b] <-> [-b, -a]."""
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    s, p = mirror.joint_sign, mirror.joint_perm
    mlo = np.where(s > 0, lo[p], -hi[p])
    mhi = np.where(s > 0, hi[p], -lo[p])
    np.testing.assert_allclose(mlo, lo, atol=1e-6)
    np.testing.assert_allclose(mhi, hi, atol=1e-6)


def test_unpaired_name_is_refused():
    with pytest.raises(ValueError, match="left_foo"):
        name_permutation(["left_foo", "pelvis"])

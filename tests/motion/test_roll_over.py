"""roll_over and the eight-skill ``builtin-roll`` library (motion.roll_over, motion.builtin)."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.motion import quality
from switch_app.motion.builtin import BUILTIN_SKILLS, SKILL_NAMES, builtin_library
from switch_app.motion.clip import MotionError
from switch_app.motion.kinematics import gravity_b, tilt_gap
from switch_app.motion.manifest import load_library
from switch_app.robot import g1

MAX_PENETRATION = 0.01  # m, as for the other built-in skills
MAX_FLOOR_GAP = 0.02  # m: the body lies on the floor throughout, it never jumps
MAX_JOINT_ACCEL = 50.0  # rad/s^2


@pytest.fixture(scope="module")
def library():
    return load_library("builtin-roll")


@pytest.fixture(scope="module")
def clip(library):
    return library["roll_over"]


@pytest.fixture(scope="module")
def geometry(clip):
    return quality.clip_geometry(clip, g1.load_model(copy=False))


def test_builtin_roll_is_builtin_and_roll_over(library):
    assert library.name == "builtin-roll"
    assert library.skill_names == (*SKILL_NAMES, "roll_over") == BUILTIN_SKILLS["builtin-roll"]
    seven = builtin_library()
    for a, b in zip(seven.clips, library.clips, strict=False):
        assert a.content_hash() == b.content_hash(), a.name  # the shipped seven, unchanged


def test_unknown_built_in_library_is_refused():
    with pytest.raises(MotionError, match="builtin-roll"):
        load_library("builtin-rol")


def test_roll_over_turns_a_face_down_body_onto_get_ups_first_frame(library, clip):
    g = gravity_b(clip.root_quat_w)
    assert g[0, 0] > 0.95  # face down: gravity along the pelvis' forward axis
    # The roll angle about the long axis, 0 face down, 180 deg on the back, unwrapped.
    roll = np.degrees(np.unwrap(np.arctan2(g[:, 1], g[:, 0])))
    assert abs(roll[-1]) > 175.0
    assert np.abs(roll).max() < 200.0  # it does not roll on past the back
    np.testing.assert_allclose(clip.qpos()[-1], library["get_up"].qpos()[0], atol=1e-12)
    assert tilt_gap(g[-1], gravity_b(library["get_up"].root_quat_w[:1])[0]) < 1e-9
    assert 5.0 < clip.duration < 12.0
    assert clip.tags == ("ground",)


def test_roll_over_lies_on_the_floor_without_sinking(geometry):
    assert geometry.lowest_z.min() > -MAX_PENETRATION
    assert geometry.lowest_z.max() < MAX_FLOOR_GAP


def test_roll_over_is_smooth_and_inside_the_joint_limits(clip):
    assert quality.max_joint_accel(clip.joint_pos, clip.fps) < MAX_JOINT_ACCEL
    assert quality.joint_limit_excess(clip.joint_pos, g1.load_model(copy=False)) < 1e-9
    q = clip.root_quat_w
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.9)  # one quaternion sign throughout

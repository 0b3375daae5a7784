"""Features and the state distance d: invariances, terms, robot-state FK path."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_synthetic_clip
from scipy.spatial.transform import Rotation

from switch_app.graph import GraphCfg, StateFeaturizer, clip_features, feature_distance
from switch_app.graph.features import distance_terms, feature_dim, yaw_from_quat_wxyz
from switch_app.motion.kinematics import clip_from_qpos, wxyz_to_xyzw, xyzw_to_wxyz

CFG = GraphCfg()


def _moved(clip, yaw: float, dxy: tuple[float, float], dz: float = 0.0):
    """Rebuild a clip (with FK) after a global yaw about z and an x-y(-z) translation."""
    rz = Rotation.from_euler("z", yaw)
    pos = rz.apply(clip.root_pos_w) + np.array([dxy[0], dxy[1], dz])
    quat = xyzw_to_wxyz((rz * Rotation.from_quat(wxyz_to_xyzw(clip.root_quat_w))).as_quat())
    return clip_from_qpos(clip.name, clip.fps, pos, quat, clip.joint_pos)


@pytest.fixture(scope="module")
def clip():
    return make_synthetic_clip("a", frames=20, phase=0.3)


def test_feature_shape(clip):
    f = clip_features(clip, CFG)
    assert f.shape == (20, feature_dim()) == (20, 100)
    # The pelvis is the first tracked body: its local position is (0, 0, root height).
    np.testing.assert_allclose(
        f[:, 58:61], np.c_[np.zeros((20, 2)), clip.root_pos_w[:, 2]], atol=1e-9
    )


def test_d_is_zero_on_identical_frames(clip):
    f = clip_features(clip, CFG)
    assert np.all(feature_distance(f, f) == 0.0)


@pytest.mark.parametrize("yaw,dxy", [(0.0, (3.0, -2.0)), (1.1, (0.0, 0.0)), (-2.5, (10.0, 4.0))])
def test_d_invariant_to_global_xy_translation_and_yaw(clip, yaw, dxy):
    f0 = clip_features(clip, CFG)
    f1 = clip_features(_moved(clip, yaw, dxy), CFG)
    np.testing.assert_allclose(f1, f0, atol=1e-9)
    other = clip_features(make_synthetic_clip("b", frames=20, phase=1.0), CFG)
    np.testing.assert_allclose(feature_distance(f1, other), feature_distance(f0, other), atol=1e-8)


def test_root_height_is_kept(clip):
    f0 = clip_features(clip, CFG)
    f1 = clip_features(_moved(clip, 0.0, (0.0, 0.0), dz=0.1), CFG)
    # 14 tracked bodies each 0.1 m higher: the body term of d grows by 14 * 0.1 = 1.4.
    np.testing.assert_allclose(feature_distance(f0, f1), 1.4, atol=1e-9)


def test_terms_sum_to_d_and_scales_weight_them(clip):
    other = make_synthetic_clip("b", frames=20, phase=1.0)
    a, b = clip_features(clip, CFG)[5], clip_features(other, CFG)[5]
    terms = distance_terms(a, b)
    assert sum(terms.values()) == pytest.approx(float(feature_distance(a, b)))
    scaled = GraphCfg(joint_pos_scale=2.0, joint_vel_scale=0.5, body_pos_scale=3.0)
    d = feature_distance(clip_features(clip, scaled)[5], clip_features(other, scaled)[5])
    expect = 2.0 * terms["joint_pos"] + 0.5 * terms["joint_vel"] + 3.0 * terms["body_pos"]
    assert float(d) == pytest.approx(expect)


def _zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    return xyzw_to_wxyz(Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat())


@pytest.mark.parametrize("pitch", [0.0, 0.4, -0.4, 1.5, -1.5, np.pi / 2, -np.pi / 2])
def test_yaw_from_quat_is_the_facing_direction_at_any_pitch(pitch):
    # Intrinsic yaw-pitch-roll (ZYX) without roll: the heading is the first angle, also lying
    # flat on the back (pitch -pi/2) or the front (+pi/2), where the body x axis is vertical.
    assert yaw_from_quat_wxyz(_zyx(0.7, pitch, 0.0)) == pytest.approx(0.7, abs=1e-9)


def test_yaw_from_quat_of_small_tilts_is_close_to_the_euler_yaw():
    assert yaw_from_quat_wxyz(_zyx(0.7, 0.2, -0.1)) == pytest.approx(0.7, abs=0.03)


@pytest.mark.parametrize("pitch", [-np.pi / 2 + 0.05, np.pi / 2 - 0.05])
def test_yaw_from_quat_of_a_lying_body_ignores_its_roll(pitch):
    """A robot lying on its back (front) rolled a few degrees keeps its heading.

    The yaw of the body x axis alone swings by tens of degrees there (the session-5 bug:
    the scheduler turned get_up's reference 50-90 deg away from a fallen robot).
    """
    for roll in (-0.3, -0.1, -0.03, 0.03, 0.1, 0.3):
        q = _zyx(0.7, pitch, 0.0)
        rolled = xyzw_to_wxyz(  # roll about the body's long (z) axis, lying on the floor
            (Rotation.from_quat(wxyz_to_xyzw(q)) * Rotation.from_rotvec([0, 0, roll])).as_quat()
        )
        assert yaw_from_quat_wxyz(rolled) == pytest.approx(0.7, abs=0.05)
        w, x, y, z = rolled
        old = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        assert abs(old - 0.7) > 0.3  # the x-axis yaw it replaces


def test_robot_state_features_match_clip_features(clip, model):
    """A robot standing exactly on a clip frame (any heading) has that frame's features."""
    moved = _moved(clip, 0.8, (1.0, 2.0))
    featurize = StateFeaturizer(model, CFG)
    for t in (0, 7, 19):
        qvel = np.concatenate([np.zeros(6), moved.joint_vel[t]])
        np.testing.assert_allclose(
            featurize(moved.qpos()[t], qvel), clip_features(clip, CFG)[t], atol=1e-8
        )

"""Tests for switch_app.reference.frame's vector helpers."""

import mujoco
import numpy as np
import pytest

from switch_app.reference.frame import cross3, quat_rotate


@pytest.mark.parametrize(
    ("shape_a", "shape_b"),
    [((3,), (3,)), ((5, 3), (3,)), ((1, 3), (4, 14, 3)), ((4, 14, 3), (4, 14, 3))],
)
def test_cross3_is_np_cross_bit_for_bit(shape_a, shape_b):
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=shape_a), rng.normal(size=shape_b)
    assert np.array_equal(cross3(a, b), np.cross(a, b))


def test_quat_rotate_matches_mujoco():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(6, 3))
    want = np.empty_like(v)
    for i in range(len(q)):
        mujoco.mju_rotVecQuat(want[i], v[i], q[i])
    np.testing.assert_allclose(quat_rotate(q, v), want, atol=1e-12)

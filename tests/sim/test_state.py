"""Tests for switch_app.sim.state's heading-frame transforms."""

import numpy as np
import pytest

from switch_app.reference.frame import yaw_of, yaw_quat
from switch_app.sim.state import heading_inv, to_local


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_heading_inv_cache_returns_each_inputs_own_result():
    rng = np.random.default_rng(0)
    qs = [_random_quats(rng, n) for n in (1, 1, 3, 8, 1, 5)]
    for q in qs * 2:  # the second pass is served from the cache where it still holds them
        np.testing.assert_array_equal(heading_inv(q), yaw_quat(-yaw_of(q)))
    q = qs[0].copy()
    first = heading_inv(q)
    q[0, 3] += 0.1  # same array object, new content: not the cached answer
    assert not np.array_equal(heading_inv(q), first)


def test_heading_inv_result_is_read_only():
    out = heading_inv(np.array([[1.0, 0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError):
        out[0, 0] = 0.0


def test_to_local_removes_the_heading():
    yaw = np.array([0.7])
    root_q = yaw_quat(yaw)
    pos = np.array([[[1.0 + np.cos(0.7), 2.0 + np.sin(0.7), 0.5]]])
    local = to_local(pos, np.array([[1.0, 2.0, 0.8]]), root_q)
    np.testing.assert_allclose(local, [[[1.0, 0.0, 0.5]]], atol=1e-12)

"""Observation layout and the reference lookahead (``ObsCfg.lookahead``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_synthetic_clip, make_synthetic_env

from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar, keypoint_names
from switch_app.robot import g1
from switch_app.robot.symmetry import mirror_for
from switch_app.sim import observations as obs_terms
from switch_app.sim.observations import ObsCfg
from switch_app.sim.symmetry import group_mirror


def test_without_a_lookahead_the_layout_is_the_one_older_policies_carry():
    lay = obs_terms.layout(ObsCfg(), 15)
    assert "lookahead" not in lay["cfg"]  # v77's checkpoint has no such key
    assert [n for n, _ in lay["guidance"]][-1] == "root_ori_error_mat6"
    ahead = obs_terms.layout(ObsCfg(lookahead=[10, 25]), 15)
    assert ahead["cfg"]["lookahead"] == (10, 25)
    assert ahead["guidance"][len(lay["guidance"]) :] == [
        ("ahead10_joint_pos", 29),
        ("ahead10_root", 5),
        ("ahead25_joint_pos", 29),
        ("ahead25_root", 5),
    ]


@pytest.mark.parametrize("bad", [(0,), (5, 5), (-3,)])
def test_a_lookahead_needs_distinct_steps_of_one_or_more(bad):
    with pytest.raises(ValueError, match="ObsCfg.lookahead"):
        ObsCfg(lookahead=bad)


def test_the_env_observes_the_reference_steps_ahead():
    env = make_synthetic_env(2, obs=ObsCfg(lookahead=(3, 7)))
    plain = make_synthetic_env(2)
    try:
        obs, _ = env.observations()
        base, _ = plain.observations()
        g = sum(n for _, n in plain.obs_layout()["guidance"])
        lay = env.obs_layout()
        dim = sum(n for _, n in lay["guidance"]) + 3 * sum(n for _, n in lay["proprio"])
        assert obs.shape[1] == base.shape[1] + 2 * 34 == dim
        np.testing.assert_allclose(obs[:, :g], base[:, :g], atol=1e-6)
        np.testing.assert_allclose(obs[:, g + 68 :], base[:, g:], atol=1e-6)
        table = env.source.table
        for i, k in enumerate((3, 7)):
            block = obs[:, g + 34 * i : g + 34 * (i + 1)]
            np.testing.assert_allclose(block[:, :29], table.joint_pos[[k, k]], atol=1e-6)
            # the synthetic clip stands still: the root ahead is where it is now, same heading
            np.testing.assert_allclose(
                block[:, 29:32], table.root_pos_w[[0, 0]] * [0, 0, 1], atol=1e-5
            )
            np.testing.assert_allclose(block[:, 32:], [[1.0, 0.0]] * 2, atol=1e-6)
        assert not np.allclose(obs[0, g : g + 29], obs[0, g + 34 : g + 63])  # the arms swing
    finally:
        env.close()
        plain.close()


def _mirror_frame(ref: ReferenceFrame, m) -> ReferenceFrame:
    """The mirror image (y -> -y, left <-> right) of a reference frame's root and joints."""
    w, x, y, z = np.moveaxis(ref.root_quat_w, -1, 0)
    return dataclasses.replace(
        ref,
        joint_pos=m.joints(ref.joint_pos),
        root_pos_w=ref.root_pos_w * [1.0, -1.0, 1.0],
        root_quat_w=np.stack([w, -x, y, -z], -1),
    )


def test_the_lookahead_mirrors_as_the_symmetry_rules_say():
    table = FrameTable(MotionLibrary("t", (make_synthetic_clip("a", 30),)))
    m = mirror_for(g1.robot_cfg().joint_names, keypoint_names())
    now = apply_planar(table.gather(np.array([0])), np.array([0.4]), np.array([[1.0, -2.0]]))
    ahead = apply_planar(table.gather(np.array([12])), np.array([0.9]), np.array([[1.3, -1.6]]))
    ahead = dataclasses.replace(ahead, joint_pos=ahead.joint_pos + np.linspace(-0.2, 0.3, 29))
    got = obs_terms.lookahead(_mirror_frame(now, m), [_mirror_frame(ahead, m)])
    want = group_mirror([("ahead12_joint_pos", 29), ("ahead12_root", 5)], m)(
        obs_terms.lookahead(now, [ahead])
    )
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert abs(want[0, 30]) > 0.05 and abs(want[0, 33]) > 0.05  # y and sin: the signs matter

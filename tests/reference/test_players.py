"""Reference frames, planar alignment, buffer targets and RSI start offsets."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_synthetic_clip

from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, apply_planar, keypoint_names, yaw_of
from switch_app.reference.players import (
    TrajectoryPlayer,
    augmented_trajectory,
    planar_align,
    single_skill_trajectory,
)


@pytest.fixture(scope="module")
def table():
    lib = MotionLibrary("t", (make_synthetic_clip("a", 30), make_synthetic_clip("b", 20, 1.0)))
    return FrameTable(lib)


def test_table_layout(table):
    assert table.num_frames == 50
    assert list(table.skill_start) == [0, 30]
    assert table.body_pos_w.shape == (50, len(keypoint_names()), 3)
    assert table.frame_id(1, 5) == 35
    # The head keypoint sits above the torso.
    torso = keypoint_names().index("torso_link")
    assert np.all(table.body_pos_w[:, -1, 2] > table.body_pos_w[:, torso, 2] + 0.3)


def test_buffer_steps_target_first_non_buffer_successor(table):
    # a[0..10], 3 buffer steps, then b[4..19]; playback starts 2 steps before the hop.
    tr = augmented_trajectory(table, p=0, i=10, q=1, j=4, n_buffer=3, lead=2)
    assert len(tr.frames) == 11 + 3 + 16
    assert list(tr.frames[11:14]) == [34, 34, 34]  # successor b[4] = global 30 + 4
    assert list(tr.kappa[9:16]) == [0, 0, 3, 2, 1, 0, 0]  # kappa counts down inside the buffer
    assert tr.start == 9 and tr.transition == 11
    assert list(tr.segment[10:12]) == [0, 1]


def test_rsi_start_offset_clamps_at_zero(table):
    tr = augmented_trajectory(table, p=0, i=1, q=1, j=0, n_buffer=0, lead=10)
    assert tr.start == 0


def test_planar_align_maps_destination_onto_source(table):
    # Move skill b by yaw 0.7 and a shift, then align: the aligned b root lands on a's root.
    src, dst = table.frame_id(0, 10), table.frame_id(1, 4)
    ref = table.gather(np.array([dst]))
    moved = apply_planar(ref, np.array([0.7]), np.array([[1.0, -2.0]]))
    table2_root = moved.root_pos_w
    assert not np.allclose(table2_root[0, :2], table.root_pos_w[src, :2])
    yaw, xy = planar_align(table, src, dst)
    aligned = apply_planar(ref, np.array([yaw]), xy[None])
    np.testing.assert_allclose(aligned.root_pos_w[0, :2], table.root_pos_w[src, :2], atol=1e-5)
    np.testing.assert_allclose(
        yaw_of(aligned.root_quat_w[0]), yaw_of(table.root_quat_w[src]), atol=1e-5
    )


def test_player_advances_and_finishes(table):
    def sampler(rng):
        return single_skill_trajectory(table, 1, start=15)

    p = TrajectoryPlayer(table, sampler, num_envs=2)
    assert list(p.current().frame) == [45, 45]
    for _ in range(4):
        p.step()
    assert list(p.current().frame) == [49, 49]
    assert p.finished().all()
    p.reset(np.array([0]))
    assert list(p.current().frame) == [45, 49]


def test_before_hop_marks_envs_still_on_their_first_skill(table):
    trajs = [
        single_skill_trajectory(table, 1, start=0),
        augmented_trajectory(table, 0, 20, 1, 5, 2, 3),
    ]
    p = TrajectoryPlayer(table, lambda rng: trajs.pop(0), num_envs=2)
    assert p.before_hop().tolist() == [True, True]  # 3 steps of lead before the hop
    for _ in range(3):
        p.step()
    assert p.before_hop().tolist() == [True, False]  # the buffer has started


def test_player_from_starts_gives_each_env_its_start_again_on_a_full_reset(table):
    player = TrajectoryPlayer.from_starts(table, 1, np.array([0, 7, 15]))
    assert list(player.frames) == [30, 37, 45]  # skill b begins at global frame 30
    player.step()
    player.reset(np.arange(3))
    assert list(player.frames) == [30, 37, 45]


def test_ahead_is_the_target_steps_on_clamped_at_the_end(table):
    trajs = iter([augmented_trajectory(table, 0, 20, 1, 5, n_buffer=3, lead=4)] * 2)
    p = TrajectoryPlayer(table, lambda rng: next(trajs), num_envs=1)
    seen = [p.ahead(k) for k in range(40)]
    for k in range(40):  # what ahead(k) shows now is what current() shows k steps later
        now = p.current()
        np.testing.assert_array_equal(seen[k].frame, now.frame)
        np.testing.assert_allclose(seen[k].root_pos_w, now.root_pos_w, atol=1e-6)
        np.testing.assert_allclose(seen[k].root_quat_w, now.root_quat_w, atol=1e-6)
        p.step()
    assert p.finished().all() and seen[-1].frame.tolist() == [table.frame_id(1, 19)]

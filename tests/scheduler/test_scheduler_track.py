"""Track layout on a hand-built graph: steps, buffer targets, kappa, alignment, allowance."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_synthetic_clip

from switch_app.graph import (
    GraphCfg,
    GraphSearchPlanner,
    Plan,
    PlannedPath,
    Segment,
    TargetSet,
    make_graph,
)
from switch_app.graph.entry import Candidates
from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, apply_planar, yaw_of
from switch_app.scheduler.track import align_to_pose, build_track, compose, describe_track


def hand_graph_buffers():
    """Skills a = nodes 0..3 and b = nodes 4..6; hop 0->5 (d 2, 2 buffers = nodes 7, 8), hop
    2->4 (d 6, none); lambda_sw = 1 (as tests/graph/graph_helpers.py)."""
    cfg = GraphCfg(switch_penalty=1.0, count_buffer_steps=True, hop_distance_weight=1.0)
    return make_graph(("a", "b"), [4, 3], None, [0, 2], [5, 4], [2.0, 6.0], cfg, num_buffers=[2, 0])


@pytest.fixture(scope="module")
def table():
    # Same skill names and lengths as hand_graph_buffers: a = nodes 0..3, b = nodes 4..6.
    clips = (make_synthetic_clip("a", 4), make_synthetic_clip("b", 3, phase=1.0))
    return FrameTable(MotionLibrary("hand", clips))


def _plan_0_to_5():
    # From 0 to T = {5}: hop 0 -> b1 -> b2 -> 5 costs 2 + 1 + 1 + 1 = 5 (d + lambda_sw + 2
    # buffer steps), the other way 0 -> 1 -> 2 -> 4 -> 5 costs 1 + 1 + (6 + 1) + 1 = 10.
    g = hand_graph_buffers()
    t = TargetSet(np.array([5]), "b[5]")
    plan = GraphSearchPlanner().plan(g, t, None, Candidates.single(0))
    assert [(s.kind, s.first_node, s.last_node) for s in plan.path.segments] == [
        ("skill", 0, 0),
        ("buffer", 7, 8),
        ("skill", 5, 5),
    ]
    return g, t, plan


def test_steps_follow_the_path_and_extend_to_the_skill_end(table):
    g, t, plan = _plan_0_to_5()
    tr = build_track(g, table, plan, t, (0.3, np.array([1.0, 2.0])), end="hold", settle_steps=4)
    # a[0], b1, b2 (both target b's node 5), then b[5], b[6]: the run is extended to b's end.
    np.testing.assert_array_equal(tr.node, [0, 7, 8, 5, 6])
    np.testing.assert_array_equal(tr.frame, [0, 5, 5, 5, 6])
    np.testing.assert_array_equal(tr.kappa, [0, 2, 1, 0, 0])
    np.testing.assert_array_equal(tr.seg, [0, 1, 1, 2, 2])
    assert tr.reach == 3 and tr.end == "hold"
    # Allowance d = 2 on the chain, then 2 * (1 - 1/5), 2 * (1 - 2/5) over settle_steps = 4.
    np.testing.assert_allclose(tr.allowance, [0, 2, 2, 1.6, 1.2])


def test_hops_are_aligned_onto_the_previous_frame(table):
    g, t, plan = _plan_0_to_5()
    tr = build_track(g, table, plan, t, (0.3, np.array([1.0, 2.0])))
    roots, yaws = [], []
    for i in range(tr.length):
        yaw, xy = tr.transform(i)
        ref = apply_planar(table.gather(tr.frame[i : i + 1]), np.array([yaw]), xy[None])
        roots.append(ref.root_pos_w[0, :2])
        yaws.append(float(yaw_of(ref.root_quat_w[0])))
    # The buffer steps show b's node 5 placed exactly on a's node 0 (the hop's source).
    np.testing.assert_allclose(roots[1], roots[0], atol=1e-5)
    np.testing.assert_allclose(yaws[1], yaws[0], atol=1e-5)
    # The buffer chain and the skill run after it share one transform.
    assert tr.transform(2)[0] == tr.transform(3)[0]


def test_entry_buffers_hold_the_entry_frame(table):
    g, t, plan = _plan_0_to_5()
    tr = build_track(g, table, plan, t, (0.0, np.zeros(2)), entry_distance=7.0, entry_buffers=2)
    np.testing.assert_array_equal(tr.node[:3], [-1, -1, 0])
    np.testing.assert_array_equal(tr.frame[:3], [0, 0, 0])
    np.testing.assert_array_equal(tr.kappa[:4], [2, 1, 0, 2])
    assert tr.allowance[0] == tr.allowance[1] == 7.0 and tr.allowance[2] < 7.0
    assert tr.reach == 5


def test_unreached_and_cut_paths_end_on_a_frame_and_replan(table):
    g = hand_graph_buffers()
    t = TargetSet(np.array([6]), "b[6]")
    segs = (Segment("skill", 0, 0), Segment("buffer", 7, 8))  # cut inside the buffer chain
    plan = Plan(0, PlannedPath(segs, (0,), 9.0, False, True))
    tr = build_track(g, table, plan, t, (0.0, np.zeros(2)), end="loop")
    np.testing.assert_array_equal(tr.node, [0, 7, 8, 5])  # the chain's target closes it
    assert tr.end == "replan" and tr.reach == -1


def test_describe_track_is_plain_data(table):
    g, t, plan = _plan_0_to_5()
    info = describe_track(g, build_track(g, table, plan, t, (0.0, np.zeros(2))))
    assert info["segments"] == [("a", 0, 0), ("b", 1, 2)]  # node 5 = b's frame 1
    assert info["transitions"] == [
        {
            "from": ("a", 0),
            "to": ("b", 1),
            "distance": 2.0,
            "buffers": 2,
            "height_gap": 0.0,  # a hand-built graph: no root gaps given
            "vz_gap": 0.0,
        }
    ]
    assert info["cost"] == 5.0 and info["reached"] and info["entry"]["skill"] == "a"


def test_align_to_pose_and_compose(table):
    yaw, xy = align_to_pose(table, 5, np.array([3.0, -1.0]), 0.7)
    ref = apply_planar(table.gather(np.array([5])), np.array([yaw]), xy[None])
    np.testing.assert_allclose(ref.root_pos_w[0, :2], [3.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(yaw_of(ref.root_quat_w[0]), 0.7, atol=1e-5)
    # Rotating by pi/2 then shifting: (pi/2, (1, 0)) o (0, (1, 0)) maps (1, 0) to (1, 1).
    y, p = compose((np.pi / 2, np.array([1.0, 0.0])), (0.0, np.array([1.0, 0.0])))
    np.testing.assert_allclose([y, *p], [np.pi / 2, 1.0, 1.0], atol=1e-12)

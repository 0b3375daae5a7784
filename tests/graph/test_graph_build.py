"""Graph construction: buffer rule, hop costs, nearest neighbours, edge table."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import make_synthetic_clip
from scipy.spatial.distance import cdist

from switch_app.graph import GraphCfg, build_graph, hop_cost, num_buffer_nodes
from switch_app.graph.build import nearest_in_skill, source_frames
from switch_app.graph.costs import hop_edge_costs
from switch_app.graph.skill_graph import EDGE_BUFFER, EDGE_CONSECUTIVE, EDGE_HOP
from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import quat_mul


def test_skillmimic_buffer_rule_known_gaps():
    cfg = GraphCfg(buffer_rule="skillmimic", buffer_distance_scale=10.0, max_buffer_nodes=10)
    # s = 10 ** (-d / 10); N = 0 if s > 0.5 else min(-floor(log10 s), 10)
    # d = 0: s = 1 -> 0;  d = 2.9: s = 0.513 -> 0;  d = 3.1: s = 0.490, log10 s = -0.31 -> 1
    # d = 10: log10 s = -1 -> 1;  d = 10.5: -1.05 -> 2;  d = 55: -5.5 -> 6;  d = 1000 -> cap 10
    d = np.array([0.0, 2.9, 3.1, 10.0, 10.5, 55.0, 1000.0])
    np.testing.assert_array_equal(num_buffer_nodes(d, cfg), [0, 0, 1, 1, 2, 6, 10])


def test_linear_and_none_buffer_rules():
    cfg = GraphCfg(buffer_rule="linear", buffer_free_distance=3.0, buffer_distance_scale=10.0)
    # N = ceil((d - 3) / 10) in [0, 10]: 3 -> 0, 3.1 -> 1, 13 -> 1, 13.1 -> 2, 500 -> 10
    d = np.array([0.0, 3.0, 3.1, 13.0, 13.1, 500.0])
    np.testing.assert_array_equal(num_buffer_nodes(d, cfg), [0, 0, 1, 1, 2, 10])
    assert not num_buffer_nodes(d, GraphCfg(buffer_rule="none")).any()
    assert num_buffer_nodes(np.array([500.0]), GraphCfg(max_buffer_nodes=3))[0] == 3


def test_hop_costs_sum_over_the_chain():
    # d = 20, N = 2, lambda_sw = 10. Counting buffer steps: first edge 30, buffer edges 1 + 1 -> 32.
    cfg = GraphCfg(switch_penalty=10.0, count_buffer_steps=True, hop_distance_weight=1.0)
    first, per_buf = hop_edge_costs(np.array([20.0]), np.array([2]), cfg)
    assert (first[0], per_buf[0]) == (30.0, 1.0)
    assert hop_cost(np.array([20.0]), np.array([2]), cfg)[0] == 32.0
    # Not counting: (20 + 10) / 3 = 10 on each of the 3 edges -> 30 = d + lambda_sw.
    cfg = GraphCfg(switch_penalty=10.0, count_buffer_steps=False, hop_distance_weight=1.0)
    first, per_buf = hop_edge_costs(np.array([20.0]), np.array([2]), cfg)
    assert (first[0], per_buf[0]) == (10.0, 10.0)
    assert hop_cost(np.array([20.0]), np.array([2]), cfg)[0] == 30.0


def test_root_gaps_beyond_the_free_ones_cost_per_unit():
    cfg = GraphCfg(switch_penalty=10.0, hop_distance_weight=1.0, hop_height_weight=2500.0)
    cfg = replace(cfg, hop_vz_weight=1500.0, hop_vz_free=0.1)
    d, n = np.array([20.0, 20.0, 20.0, 20.0]), np.array([2, 2, 2, 2])
    dz = np.array([0.03, 0.05, 0.16, 0.0])  # free, at the free gap, 11 cm beyond it, none
    dvz = np.array([0.0, 0.1, 0.0, 0.34])  # ..., 0.24 m/s beyond the free 0.1
    want = [32.0, 32.0, 32.0 + 2500 * 0.11, 32.0 + 1500 * 0.24]
    np.testing.assert_allclose(hop_cost(d, n, cfg, (dz, dvz)), want)
    first, per_buf = hop_edge_costs(d, n, cfg, (dz, dvz))
    np.testing.assert_allclose(first + 2 * per_buf, want)
    np.testing.assert_allclose(hop_cost(d, n, cfg), 32.0)  # no gaps given: no root cost


def test_built_graphs_carry_each_hops_root_gaps(library):
    g = build_graph(library, GraphCfg())
    z = np.concatenate([c.root_pos_w[:, 2] for c in library.clips])
    vz = np.concatenate([np.gradient(c.root_pos_w[:, 2]) * c.fps for c in library.clips])
    np.testing.assert_allclose(g.trans_height_gap, np.abs(z[g.trans_src] - z[g.trans_dst]))
    np.testing.assert_allclose(g.trans_vz_gap, np.abs(vz[g.trans_src] - vz[g.trans_dst]))


def test_source_frames_include_the_last_frame():
    np.testing.assert_array_equal(source_frames(20, 5), [0, 5, 10, 15, 19])
    np.testing.assert_array_equal(source_frames(11, 5), [0, 5, 10])
    np.testing.assert_array_equal(source_frames(3, 1), [0, 1, 2])


def test_nearest_in_skill_matches_brute_force():
    rng = np.random.default_rng(0)
    q, t = rng.normal(size=(37, 6)), rng.normal(size=(50, 6))
    d = cdist(q, t, "cityblock")
    idx, dist = nearest_in_skill(q, t, k=3)
    np.testing.assert_array_equal(idx, np.argsort(d, axis=1, kind="stable")[:, :3])
    np.testing.assert_allclose(dist, np.sort(d, axis=1)[:, :3])


@pytest.fixture(scope="module")
def library():
    clips = (
        make_synthetic_clip("a", frames=20, phase=0.0),
        make_synthetic_clip("b", frames=15, phase=1.5),
        make_synthetic_clip("c", frames=12, phase=3.0),
    )
    return MotionLibrary("synthetic", clips)


def test_build_connects_each_source_frame_to_its_nearest_frame(library):
    cfg = GraphCfg(source_stride=1, max_distance=np.inf, max_root_height_gap=np.inf)
    g = build_graph(library, cfg)
    assert g.num_frames == 47 and g.num_skills == 3
    # Every frame of every skill sources one edge to each of the 2 other skills.
    assert g.num_transitions == 2 * 47
    fs = g.frame_skill
    for s, d, dist in zip(g.trans_src, g.trans_dst, g.trans_distance, strict=True):
        lo, hi = g.skill_offsets[fs[d]], g.skill_offsets[fs[d] + 1]
        all_d = np.abs(g.features[lo:hi].astype(float) - g.features[s]).sum(1)
        assert d - lo == int(np.argmin(all_d)) and dist == pytest.approx(all_d.min())


def test_build_stride_neighbours_and_max_distance(library):
    base = GraphCfg(source_stride=5, neighbours_per_skill=2, max_distance=np.inf)
    g = build_graph(library, base)
    # Sources per skill: a 0,5,10,15,19 (5); b 0,5,10,14 (4); c 0,5,10,11 (4); x 2 skills x 2.
    assert g.num_transitions == (5 + 4 + 4) * 2 * 2
    cut = float(np.median(g.trans_distance))
    g2 = build_graph(library, GraphCfg(source_stride=5, neighbours_per_skill=2, max_distance=cut))
    assert g2.num_transitions == int(np.sum(g.trans_distance <= cut))
    assert np.all(g2.trans_distance <= cut)


def test_edge_table_counts_and_costs(library):
    g = build_graph(library, GraphCfg(source_stride=3, buffer_distance_scale=0.5))
    e = g.edges
    n_consec = g.num_frames - g.num_skills
    assert g.num_buffers > 0
    assert np.count_nonzero(e["kind"] == EDGE_CONSECUTIVE) == n_consec
    assert np.count_nonzero(e["kind"] == EDGE_HOP) == g.num_transitions
    assert np.count_nonzero(e["kind"] == EDGE_BUFFER) == g.num_buffers
    # Per transition, the costs of its hop + buffer edges add up to w_d * d + lambda_sw + N.
    per = np.bincount(e["transition"][e["transition"] >= 0], e["cost"][e["transition"] >= 0])
    hop = g.cfg.hop_distance_weight * g.trans_distance + g.cfg.switch_penalty
    np.testing.assert_allclose(per, hop + g.trans_num_buffers)
    w = np.bincount(e["transition"][e["transition"] >= 0], e["weight"][e["transition"] >= 0])
    np.testing.assert_allclose(w, g.trans_distance)
    assert g.cost_matrix.nnz == len(e["src"])  # no duplicate edges were summed


def test_root_height_gate_drops_edges():
    low = make_synthetic_clip("low", frames=10)
    clips = (make_synthetic_clip("high", frames=10), _lowered(low, 0.3))
    lib = MotionLibrary("gate", clips)
    assert build_graph(lib, GraphCfg(max_root_height_gap=0.25)).num_transitions == 0
    assert build_graph(lib, GraphCfg(max_root_height_gap=0.35)).num_transitions > 0


def test_tilt_gate_drops_hops_between_bodies_turned_over():
    """The same frames turned over (a quarter turn about world x) are near in d, not in tilt."""
    from switch_app.motion.kinematics import clip_from_qpos

    up = make_synthetic_clip("up", frames=10)
    turn = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])  # wxyz, 90 deg about x
    quat = quat_mul(np.broadcast_to(turn, up.root_quat_w.shape), up.root_quat_w)
    over = clip_from_qpos("over", up.fps, up.root_pos_w, quat, up.joint_pos)
    lib = MotionLibrary("tilt", (up, over))
    gated = build_graph(lib, GraphCfg(max_tilt_gap=0.6))
    assert gated.num_transitions == 0
    # sqrt(2) = 1.41 apart: a wider gate keeps them, as every hop before the gate existed.
    assert build_graph(lib, GraphCfg(max_tilt_gap=1.5)).num_transitions > 0


def _lowered(clip, dz):
    from switch_app.motion.kinematics import clip_from_qpos

    pos = clip.root_pos_w - np.array([0.0, 0.0, dz])
    return clip_from_qpos(clip.name, clip.fps, pos, clip.root_quat_w, clip.joint_pos)


def test_hop_distance_weight_scales_only_the_gap():
    cfg = GraphCfg(switch_penalty=10.0, count_buffer_steps=True, hop_distance_weight=3.0)
    first, per_buf = hop_edge_costs(np.array([20.0]), np.array([2]), cfg)
    assert (first[0], per_buf[0]) == (70.0, 1.0)
    assert hop_cost(np.array([20.0]), np.array([2]), cfg)[0] == 72.0
    with pytest.raises(ValueError, match="hop_distance_weight"):
        GraphCfg(hop_distance_weight=-1.0)

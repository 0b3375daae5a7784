"""Plans the default graph config makes on the built-in library (no simulation).

The shipped policy falls when a plan hops out of get_up mid-rise (the root still at 0.3 m)
into another skill's frames; it stands when get_up is played until the robot is up. These
tests pin that property of the default ``GraphCfg`` on the built-in library, so a change of
the hop costs or of the library that brings the mid-rise hop back fails here first.
"""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.graph import (
    build_graph,
    compute_values,
    load_or_build,
    reconstruct_path,
    target_prefix,
)
from switch_app.graph.config import GraphCfg
from switch_app.motion.builtin import builtin_library
from switch_app.scheduler import SchedulerCfg

STOOD_Z = 0.7
"""Root height (m) from which get_up counts as risen (the G1 stands at 0.76)."""


@pytest.fixture(scope="module")
def library():
    return builtin_library()


def _first_exit_heights(library, cfg: GraphCfg, target: str, cache_dir=None) -> list[float]:
    """get_up root height (m) where each plan from its lying / sitting frames first hops."""
    graph, _, _ = load_or_build(library, cfg, cache_dir)
    table = compute_values(graph, target_prefix(graph, target, SchedulerCfg().tau))
    z = np.asarray(library["get_up"].root_pos_w)[:, 2]
    lo = int(graph.skill_offsets[graph.skill_index("get_up")])
    heights = []
    for frame in range(0, 500, 25):  # lying (0-3 s) and sitting (to 10 s), before the rise
        path = reconstruct_path(graph, table, lo + frame)
        assert path.reached, f"get_up[{frame}] -> {target}: no path"
        first = path.segments[0]
        assert graph.frame_skill[first.first_node] == graph.skill_index("get_up")
        heights.append(float(z[first.last_node - lo]))
    return heights


@pytest.mark.parametrize("target", ["stand", "walk", "kungfu"])
def test_default_plans_leave_get_up_only_once_risen(library, target):
    heights = _first_exit_heights(library, GraphCfg(), target)
    assert min(heights) >= STOOD_Z, heights


def test_cheap_hops_leave_get_up_before_it_rises(library, tmp_path):
    """The check can fail: with the paper's cost (w_d = 1), lambda_sw = 10 and no height cost
    the plans to stand hop out of get_up while it still lies or sits. (Session 8's mid-rise
    exit at w_d = 3, get_up's 0.32 m frame to kungfu, no longer appears on this library.)"""
    cfg = GraphCfg(hop_distance_weight=1.0, switch_penalty=10.0, hop_height_weight=0.0)
    heights = _first_exit_heights(library, cfg, "stand", tmp_path)
    assert min(heights) < 0.5, heights


def test_lie_down_hands_over_to_get_up_where_it_ends(library):
    """lie_down sits more upright than get_up and ends 0.04 rad off get_up's first frame: the
    plan from its last frame to get_up hops straight to get_up's start, without buffers."""
    graph, _, _ = load_or_build(library, GraphCfg(), None)
    table = compute_values(graph, target_prefix(graph, "get_up", SchedulerCfg().tau))
    lie = graph.skill_index("lie_down")
    last = int(graph.skill_offsets[lie]) + library["lie_down"].num_frames - 1
    path = reconstruct_path(graph, table, last)
    assert path.reached and len(path.transitions) == 1
    t = path.transitions[0]
    assert graph.trans_num_buffers[t] == 0 and graph.trans_distance[t] < 1.0
    up = int(graph.skill_offsets[graph.skill_index("get_up")])
    assert graph.trans_dst[t] - up < 5  # within get_up's first 0.1 s of lying still


def _first_hop_root(library, cfg: GraphCfg, skill: str, frames, target: str, cache_dir=None):
    """Root (height, vertical velocity) at the first hop's source and destination of plans
    skill[f] -> target: a list of ((z_u, vz_u), (z_v, vz_v)), m and m/s."""
    graph, _, _ = load_or_build(library, cfg, cache_dir)
    table = compute_values(graph, target_prefix(graph, target, SchedulerCfg().tau))
    z = np.concatenate([c.root_pos_w[:, 2] for c in library.clips])
    vz = np.concatenate([np.gradient(c.root_pos_w[:, 2]) * c.fps for c in library.clips])
    out = []
    for f in frames:
        path = reconstruct_path(graph, table, graph.frame_node(skill, f))
        assert path.reached, f"{skill}[{f}] -> {target}: no path"
        u, v = path.segments[0].last_node, graph.reference_frame(path.segments[1].first_node)
        out.append(((float(z[u]), float(vz[u])), (float(z[v]), float(vz[v]))))
    return out


def _first_hop_heights(library, cfg: GraphCfg, skill: str, frames, target: str, cache_dir=None):
    """(root height at the first hop's source, at its destination) of plans skill[f] -> target."""
    hops = _first_hop_root(library, cfg, skill, frames, target, cache_dir)
    return [(u[0], v[0]) for u, v in hops]


HORSE_STANCE = range(150, 222, 6)
"""kungfu frames in its horse stance (root at 0.56 m)."""


@pytest.mark.parametrize("target", ["get_up", "stand"])
def test_plans_from_the_horse_stance_do_not_jump_in_height(library, target):
    """From kungfu's horse stance the first hop bridges at most 5 cm of root height: it waits
    for kungfu to rise rather than drop into lie_down's squat (0.40 m) or jump to standing."""
    for src, dst in _first_hop_heights(library, GraphCfg(), "kungfu", HORSE_STANCE, target):
        assert abs(src - dst) <= GraphCfg().hop_height_free + 1e-6, (src, dst)


def test_without_the_height_cost_the_horse_stance_drops_into_the_squat(library, tmp_path):
    """The check can fail: without the cost the plan to get_up hops 0.56 m -> 0.40 m."""
    cfg = GraphCfg(hop_height_weight=0.0)
    hops = _first_hop_heights(library, cfg, "kungfu", HORSE_STANCE, "get_up", tmp_path)
    assert max(src - dst for src, dst in hops) > 0.15, hops


KUNGFU_STILL = range(100, 222, 6)
"""kungfu frames from its horse stance's start (the drift replans of session 11 put a robot
started later in the stance back at frame 112-124)."""


def test_plans_from_the_horse_stance_do_not_hop_into_a_sinking_reference(library):
    """From kungfu's still stance to get_up the first hop joins root vertical velocities
    within ``hop_vz_free``: not into lie_down frame 63, which passes the stance's height
    sinking at 0.34 m/s."""
    cfg = GraphCfg()
    for (_, vz_u), (_, vz_v) in _first_hop_root(library, cfg, "kungfu", KUNGFU_STILL, "get_up"):
        assert abs(vz_u - vz_v) <= cfg.hop_vz_free + 1e-6, (vz_u, vz_v)


def test_without_the_velocity_cost_the_stance_hops_into_the_descent(library, tmp_path):
    """The check can fail: without the cost a plan hops into lie_down's descent."""
    cfg = GraphCfg(hop_vz_weight=0.0)
    hops = _first_hop_root(library, cfg, "kungfu", KUNGFU_STILL, "get_up", tmp_path)
    assert max(abs(u[1] - v[1]) for u, v in hops) > 0.3, hops


def test_no_built_in_hop_is_dropped_by_the_default_tilt_gate(library):
    """The gate only removes hops that turn a body over; the built-in ones tilt 0.52 at most."""
    ungated = build_graph(library, GraphCfg(max_tilt_gap=np.inf))
    assert build_graph(library).num_transitions == ungated.num_transitions


def test_the_tilt_gate_drops_only_hops_that_turn_the_body_over():
    """On ``builtin-roll`` the gate keeps roll_over's face-down frames apart from get_up's
    supine ones (near in d, which is tilt-free), and drops nothing else."""
    from switch_app.motion.kinematics import gravity_b, tilt_gap
    from switch_app.motion.manifest import load_library

    library = load_library("builtin-roll")
    g = gravity_b(np.concatenate([c.root_quat_w for c in library.clips]))
    ungated = build_graph(library, GraphCfg(max_tilt_gap=np.inf))
    gated = build_graph(library)

    def tilts(graph):
        return tilt_gap(g[graph.trans_src], g[graph.trans_dst])

    assert tilts(ungated).max() > 1.0  # without the gate, a hop turns the body over
    assert tilts(gated).max() <= GraphCfg().max_tilt_gap
    dropped = ungated.num_transitions - gated.num_transitions
    assert dropped == int((tilts(ungated) > GraphCfg().max_tilt_gap).sum()) > 0
    # From lying face down the plan to get_up rolls over first: no hop turns the body.
    table = compute_values(gated, target_prefix(gated, "get_up", SchedulerCfg().tau))
    path = reconstruct_path(gated, table, gated.frame_node("roll_over", 0))
    assert path.reached
    first = path.segments[0]
    assert gated.frame_skill[first.first_node] == gated.skill_index("roll_over")
    assert g[gated.reference_frame(first.last_node), 0] < -0.9  # left on the back


def test_only_roll_over_is_out_of_a_commands_reach_on_builtin_roll():
    """roll_over starts face down and no hop turns the body over: from standing no path
    reaches it (recoveries enter it by state), while from it every skill is reached."""
    from switch_app.graph import commandable_skills
    from switch_app.motion.manifest import load_library

    gated = build_graph(load_library("builtin-roll"))
    tau = SchedulerCfg().tau
    seven = gated.skill_names[:7]
    assert commandable_skills(gated, tau, "stand") == seven
    assert commandable_skills(gated, tau, "roll_over") == (*seven, "roll_over")


def _get_up_exit_frame(library, cfg: GraphCfg, target: str, cache_dir) -> int:
    """get_up's local frame where the plan from its 600th frame (the rise) to target hops."""
    graph, _, _ = load_or_build(library, cfg, cache_dir)
    table = compute_values(graph, target_prefix(graph, target, SchedulerCfg().tau))
    path = reconstruct_path(graph, table, graph.frame_node("get_up", 600))
    assert path.reached
    return int(graph.frame_index[path.segments[0].last_node])


@pytest.mark.parametrize("target", ["kick", "walk"])
def test_a_hold_range_is_played_through_before_the_hop(library, tmp_path, target):
    """Without a hold the plan leaves get_up once it stands (frame 735, before its end);
    with ``get_up@700-745`` held it plays those frames and hops after them."""
    last = library["get_up"].num_frames - 1
    free = _get_up_exit_frame(library, GraphCfg(), target, tmp_path)
    held = _get_up_exit_frame(library, GraphCfg(hold=("get_up@700-745",)), target, tmp_path)
    assert 700 <= free <= 745, free
    assert 745 < held <= last, held


def test_a_hold_range_leaves_the_training_edges_and_the_default_key(library, tmp_path):
    """hold is deployment-only: the same transitions as without it; an empty hold keeps the
    cache key graphs had before the field existed."""
    plain, _, _ = load_or_build(library, GraphCfg(), tmp_path)
    held, _, _ = load_or_build(library, GraphCfg(hold=("get_up@700-745",)), tmp_path)
    assert np.array_equal(plain.trans_src, held.trans_src)
    assert np.array_equal(plain.trans_dst, held.trans_dst)
    assert np.count_nonzero(held.trans_cost - plain.trans_cost) > 0
    assert "hold" not in GraphCfg().to_json()


@pytest.mark.parametrize(
    ("hold", "message"),
    [(("get_up:700-745",), "not a frame range"), (("get_up@745-700",), "lo <= hi")],
)
def test_a_malformed_hold_range_is_refused(hold, message):
    with pytest.raises(ValueError, match=message):
        GraphCfg(hold=hold)


def test_a_hold_range_of_an_unknown_skill_is_refused(library, tmp_path):
    with pytest.raises(ValueError, match="names skill 'backflip'"):
        load_or_build(library, GraphCfg(hold=("backflip@0-10",)), tmp_path)

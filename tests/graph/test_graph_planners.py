"""Planners: hand-computed shortest paths, networkx cross-checks, NN hops, entry index."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from graph_helpers import hand_graph_buffers, hand_graph_no_buffers, random_graph
from scipy.spatial.distance import cdist

from switch_app.graph import (
    PLANNERS,
    Candidates,
    EntryIndex,
    GraphSearchPlanner,
    NearestNeighbourPlanner,
    PlannerCfg,
    TargetSet,
    commandable_skills,
    compute_values,
    make_planner,
    path_usage,
    reconstruct_path,
    target_prefix,
)

INF = math.inf


def _segments(path):
    return [(s.kind, s.first_node, s.last_node) for s in path.segments]


def test_values_no_buffers_hand_computed():
    g = hand_graph_no_buffers()
    t = target_prefix(g, "b", 0.5)  # ceil(0.5 * 2) = 1 frame: node 3
    np.testing.assert_array_equal(t.nodes, [3])
    v = compute_values(g, t)
    # V*(3) = 0; V*(1) = hop 1->3 = 0.5 + 1 = 1.5; V*(0) = min(1 + 1.5, 5 + V*(4)) = 2.5;
    # node 2 (end of a) and node 4 (end of b) have no way to node 3: inf.
    np.testing.assert_allclose(v.v_star, [2.5, 1.5, INF, 0.0, INF])
    np.testing.assert_array_equal(v.next_hop, [1, 3, -1, -1, -1])
    p = reconstruct_path(g, v, 0)
    assert _segments(p) == [("skill", 0, 1), ("skill", 3, 3)]
    assert p.transitions == (1,) and p.reached and p.cost == 2.5


def test_path_usage_counts_the_hops_shortest_paths_take():
    g = hand_graph_no_buffers()
    # Command b (node 3): from 0 and 1 the path hops 1 -> 3 (transition 1); from 2 (a's
    # end) there is no way. Command a: b has no hop back. Hop 0 -> 4 (cost 5) is never taken.
    np.testing.assert_array_equal(path_usage(g, fraction=0.5), [0.0, 2.0])
    g = hand_graph_buffers()
    # Command b (nodes 4, 5 at 0.5): from 0 the buffered hop 0 -> 5 (V* 5); from 1 and 2
    # the hop 2 -> 4; from 3 none.
    np.testing.assert_array_equal(path_usage(g, fraction=0.5), [1.0, 2.0])


def test_commandable_skills_are_those_a_path_reaches_from_the_start_skill():
    g = hand_graph_no_buffers()  # hops go from a to b only
    assert commandable_skills(g, 0.5, "a") == ("a", "b")
    assert commandable_skills(g, 0.5, "b") == ("b",)  # no path back to a's first frames


def test_values_with_buffers_hand_computed():
    g = hand_graph_buffers()
    assert g.num_nodes == 9 and g.trans_first_buffer.tolist() == [7, -1]
    t = TargetSet(np.array([4, 5]), "b[0:2]")
    v = compute_values(g, t)
    # Hop 0->5 with buffers 7, 8: edges 0->7 (2 + 1 = 3), 7->8 (1), 8->5 (1): V*(0) = 5,
    # beating 0->1->2 (2) + hop 2->4 (6 + 1 = 7) = 9. V*(1) = 8, V*(2) = 7, V*(7) = 2, V*(8) = 1;
    # node 3 (end of a) and 6 (end of b) are dead ends.
    np.testing.assert_allclose(v.v_star, [5, 8, 7, INF, 0, 0, INF, 2, 1])
    p = reconstruct_path(g, v, 0)
    assert _segments(p) == [("skill", 0, 0), ("buffer", 7, 8), ("skill", 5, 5)]
    assert p.transitions == (0,) and p.reached and p.nodes().tolist() == [0, 7, 8, 5]


def test_buffer_cost_spread_when_not_counting_steps():
    g = hand_graph_buffers(count_buffer_steps=False)
    v = compute_values(g, TargetSet(np.array([4, 5]), "b[0:2]"))
    # (2 + 1) / 3 = 1 on each of 0->7, 7->8, 8->5: V*(0) = 3, V*(7) = 2, V*(8) = 1.
    np.testing.assert_allclose(v.v_star[[0, 7, 8]], [3, 2, 1])


def test_graph_search_minimises_composite_score():
    g = hand_graph_buffers()
    t = TargetSet(np.array([4, 5]), "b[0:2]")
    cand = Candidates(np.array([1, 0]), np.array([0.2, 0.5]))
    # J(1) = 0.2 + 8 = 8.2, J(0) = 0.5 + 5 = 5.5 -> entry 0.
    entry, path = GraphSearchPlanner().plan(g, t, None, cand)
    assert entry == 0 and path.cost == 5.0
    # With lambda_cost = 20: J(1) = 4 + 8 = 12, J(0) = 10 + 5 = 15 -> entry 1.
    entry, _ = GraphSearchPlanner(PlannerCfg(cost_weight=20.0)).plan(g, t, None, cand)
    assert entry == 1


def test_nn_planner_takes_the_nearest_entry_and_a_short_hop():
    g = hand_graph_buffers()
    t = TargetSet(np.array([4, 5]), "b[0:2]")
    cand = Candidates(np.array([1, 0]), np.array([0.2, 0.5]))
    entry, path = NearestNeighbourPlanner().plan(g, t, None, cand)
    # Nearest is node 1; hops leaving frames 1..3: only 2->4 (cost (2 - 1) + 7 = 8) reaches T.
    assert entry == 1 and path.reached and path.cost == 8.0
    assert _segments(path) == [("skill", 1, 2), ("skill", 4, 4)] and path.transitions == (1,)
    # Already in T: a one-node path.
    entry, path = NearestNeighbourPlanner().plan(g, t, None, Candidates.single(5))
    assert entry == 5 and path.reached and path.cost == 0.0 and _segments(path) == [("skill", 5, 5)]


def test_nn_planner_two_hops_and_unreached():
    # Skills a (0, 1), b (2, 3), c (4, 5); hops a1 -> b2 (d 1) and b3 -> c4 (d 2); target c[0:1].
    from switch_app.graph import GraphCfg, make_graph

    cfg = GraphCfg(switch_penalty=1.0, hop_distance_weight=1.0)
    g = make_graph(
        ("a", "b", "c"), [2, 2, 2], None, [1, 3], [2, 4], [1.0, 2.0], cfg, num_buffers=[0, 0]
    )
    t = target_prefix(g, "c", 0.5)
    entry, path = NearestNeighbourPlanner().plan(g, t, None, Candidates.single(0))
    # 0 -> 1 (1) + hop (2) + 2 -> 3 (1) + hop (3) = 7, over two hops.
    assert path.reached and path.cost == 7.0 and path.transitions == (0, 1)
    assert _segments(path) == [("skill", 0, 1), ("skill", 2, 3), ("skill", 4, 4)]
    _, path = NearestNeighbourPlanner(PlannerCfg(nn_lookahead=0)).plan(
        g, t, None, Candidates.single(0)
    )
    assert not path.reached and path.cost == INF and _segments(path) == [("skill", 0, 1)]


def _nx_graph(g):
    e = g.edges
    h = nx.DiGraph()
    h.add_nodes_from(range(g.num_nodes))
    h.add_weighted_edges_from(
        zip(e["src"].tolist(), e["dst"].tolist(), e["cost"].tolist(), strict=True)
    )
    return h


@pytest.mark.parametrize("seed", range(25))
def test_values_equal_networkx_on_random_graphs(seed):
    rng = np.random.default_rng(seed)
    g = random_graph(rng)
    skill = int(rng.integers(g.num_skills))
    t = target_prefix(g, skill, float(rng.uniform(0.1, 1.0)))
    v = compute_values(g, t)
    ref = nx.multi_source_dijkstra_path_length(_nx_graph(g).reverse(), set(t.nodes.tolist()))
    expect = np.array([ref.get(n, INF) for n in range(g.num_nodes)])
    np.testing.assert_allclose(v.v_star, expect)
    cost = dict(
        ((a, b), c)
        for a, b, c in zip(*(g.edges[k].tolist() for k in ("src", "dst", "cost")), strict=True)
    )
    for entry in np.flatnonzero(np.isfinite(v.v_star)):
        p = reconstruct_path(g, v, int(entry), max_segments=1000)
        nodes = p.nodes().tolist()
        assert p.reached and nodes[0] == entry and t.contains(nodes[-1])
        assert sum(
            cost[(a, b)] for a, b in zip(nodes[:-1], nodes[1:], strict=True)
        ) == pytest.approx(p.cost)


def test_value_cache_and_truncation():
    g = hand_graph_buffers()
    planner = GraphSearchPlanner(PlannerCfg(max_segments=2, value_cache_size=1))
    t = TargetSet(np.array([4, 5]), "b[0:2]")
    first = planner.values(g, t)
    assert planner.values(g, t) is first  # cached
    _, path = planner.plan(g, t, None, Candidates.single(0))
    assert path.truncated and not path.reached and len(path.segments) == 2
    planner.values(g, TargetSet(np.array([4]), "b[0:1]"))  # evicts t (cache size 1)
    assert planner.values(g, t) is not first


def test_registry():
    assert set(PLANNERS) == {"graph", "nn"}
    assert make_planner("nn").name == "nn" and make_planner("graph").name == "graph"
    with pytest.raises(KeyError, match="unknown planner"):
        make_planner("astar")


def test_entry_index_exact_on_small_and_close_on_large():
    rng = np.random.default_rng(3)
    small = rng.normal(size=(100, 12)).astype(np.float32)
    x = rng.normal(size=12)
    c = EntryIndex(small).query(x, k=5)
    d = cdist(x[None], small.astype(float), "cityblock")[0]
    np.testing.assert_array_equal(c.nodes, np.argsort(d)[:5])
    np.testing.assert_allclose(c.distance, np.sort(d)[:5], rtol=1e-6)
    # A low-dimensional cloud embedded in 12-D: the PCA kd-tree finds the exact neighbours.
    big = (rng.normal(size=(3000, 3)) @ rng.normal(size=(3, 12))).astype(np.float32)
    index = EntryIndex(big, dims=4, candidates=64, exact_below=0)
    q = big[17] + 0.01
    np.testing.assert_array_equal(index.query(q, k=4).nodes, index.query(q, k=4, exact=True).nodes)

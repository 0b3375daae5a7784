"""Entry check: the A / B rule, NN preferences and the extra candidates."""

from __future__ import annotations

import numpy as np

from switch_app.graph import Candidates, EntryIndex, TargetSet
from switch_app.scheduler.entry import gather_candidates, select_entry

T = TargetSet(np.array([12]), "t")


def _cands(nodes, dist):
    return Candidates(np.array(nodes, np.int64), np.array(dist, np.float64))


def test_at_or_above_the_limit_defers_to_estop():
    dec = select_entry(_cands([10, 12], [5.0, 6.0]), A=2.0, limit=5.0, planner="graph",
                       current=10, target=T)  # fmt: skip
    assert dec.kind == "estop" and dec.similarity == 5.0


def test_between_a_and_b_hands_all_candidates_to_the_planner():
    dec = select_entry(_cands([10, 12], [3.0, 4.0]), 2.0, 5.0, "graph", 10, T)
    assert dec.kind == "plan"
    np.testing.assert_array_equal(dec.candidates.nodes, [10, 12])


def test_within_a_graph_keeps_only_the_candidates_in_the_roa():
    dec = select_entry(_cands([10, 11, 12], [0.5, 1.5, 3.0]), 2.0, 5.0, "graph", 11, T)
    assert dec.kind == "attach"
    np.testing.assert_array_equal(dec.candidates.nodes, [10, 11])


def test_within_a_nn_prefers_target_then_tracked_then_nearest():
    both = _cands([10, 11, 12], [0.5, 1.0, 1.5])
    assert select_entry(both, 2.0, 5.0, "nn", 11, T).candidates.nodes.tolist() == [12]
    no_t = _cands([10, 11, 12], [0.5, 1.0, 3.0])
    assert select_entry(no_t, 2.0, 5.0, "nn", 11, T).candidates.nodes.tolist() == [11]
    assert select_entry(no_t, 2.0, 5.0, "nn", -1, T).candidates.nodes.tolist() == [10]


def test_gather_adds_the_tracked_frame_and_the_nearest_target_frame():
    # 1-D features: frame i sits at i; x = 0.2, k = 2 -> top-2 = frames 0, 1.
    feats = np.arange(20, dtype=np.float32)[:, None]
    index = EntryIndex(feats)
    c = gather_candidates(
        index, np.array([0.2]), 2, current=7, target=TargetSet(np.array([15, 16]), "t")
    )
    np.testing.assert_array_equal(c.nodes, [0, 1, 7, 15])
    np.testing.assert_allclose(c.distance, [0.2, 0.8, 6.8, 14.8], rtol=1e-6)
    # Nothing is duplicated when the extras are already in the top-k.
    c = gather_candidates(
        index, np.array([0.2]), 2, current=1, target=TargetSet(np.array([0]), "t")
    )
    np.testing.assert_array_equal(c.nodes, [0, 1])


def test_gather_picks_the_targets_nearest_frame_by_the_weighted_distance():
    """T's nearest frame is chosen by the distance the candidates are judged by.

    Pins an inconsistency: it was chosen by plain d, so with velocity down-weighted the
    frame that is nearest by the entry check's own measure could be missing.
    """
    # 2-D features (position, velocity): frame 0 is far off; T = {1, 2}.
    feats = np.array([[50.0, 0.0], [0.0, 3.0], [2.0, 0.0]], np.float32)
    x, w, t = np.array([0.0, 0.0]), np.array([1.0, 0.1]), TargetSet(np.array([1, 2]), "t")
    c = gather_candidates(EntryIndex(feats), x, 1, current=-1, target=t, weights=w)
    # By plain d frame 2 (2.0) beats frame 1 (3.0); weighted, frame 1 (0.3) beats 2 (2.0).
    assert 1 in c.nodes.tolist()
    np.testing.assert_allclose(c.distance[c.nodes.tolist().index(1)], 0.3, rtol=1e-6)

"""Graph-augmented training trajectories: buffer targets, kappa, layout."""

from __future__ import annotations

import numpy as np
from graph_helpers import hand_graph_buffers

from switch_app.graph import augmented_trajectory, sample_augmented_trajectories
from switch_app.graph.sampling import transition_probabilities


def test_trajectory_through_buffers():
    g = hand_graph_buffers()
    tr = augmented_trajectory(g, 0)  # a:0 -> (buffers 7, 8) -> b:5, then b to its end
    np.testing.assert_array_equal(tr.nodes, [0, 7, 8, 5, 6])
    np.testing.assert_array_equal(tr.ref_frame, [0, -1, -1, 5, 6])
    # Buffers are rewarded against their first non-buffer successor b:5 (node 5).
    np.testing.assert_array_equal(tr.target_frame, [0, 5, 5, 5, 6])
    # kappa: steps left to the end of the buffer segment (2 then 1), 0 on frames.
    np.testing.assert_array_equal(tr.kappa, [0, 2, 1, 0, 0])
    assert tr.switch_step == 1 and tr.transition == 0 and len(tr) == 5


def test_trajectory_without_buffers_and_windows():
    g = hand_graph_buffers()
    tr = augmented_trajectory(g, 1)  # a:2 -> b:4 directly
    np.testing.assert_array_equal(tr.nodes, [0, 1, 2, 4, 5, 6])
    assert not tr.kappa.any() and tr.switch_step == 3
    tr = augmented_trajectory(g, 1, frames_before=1, frames_after=1)
    np.testing.assert_array_equal(tr.nodes, [1, 2, 4, 5])
    np.testing.assert_array_equal(tr.ref_frame, tr.nodes)
    assert tr.switch_step == 2


def test_graph_kappa_and_reference_tables():
    g = hand_graph_buffers()
    np.testing.assert_array_equal(g.buffer_target, [5, 5])
    np.testing.assert_array_equal(g.buffer_kappa, [2, 1])
    np.testing.assert_array_equal(g.reference_frame(np.arange(9)), [0, 1, 2, 3, 4, 5, 6, 5, 5])
    np.testing.assert_array_equal(g.kappa(np.arange(9)), [0] * 7 + [2, 1])


def test_sampling_is_seeded_and_weighted():
    g = hand_graph_buffers()
    a = sample_augmented_trajectories(g, np.random.default_rng(0), 20)
    b = sample_augmented_trajectories(g, np.random.default_rng(0), 20)
    assert [t.transition for t in a] == [t.transition for t in b]
    assert {t.transition for t in a} == {0, 1}
    # softmax(-d / T): d = 2 vs 6 at T = 1 -> weights 1 : e^-4.
    p = transition_probabilities(g, temperature=1.0)
    np.testing.assert_allclose(p, np.array([1.0, np.exp(-4.0)]) / (1.0 + np.exp(-4.0)))

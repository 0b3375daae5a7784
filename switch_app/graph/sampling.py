"""Graph-augmented training trajectories: skill p up to i, N buffers, skill q from j (layer: graph).

The paper's augmented motion {s_0^p, ..., s_i^p, s_0, ..., s_0 (N buffers), s_j^q, ..., s_L^q}
as numpy arrays per step: the node id, the reference frame (flat frame index into the graph's
frame table, -1 on buffer nodes, which carry no state of their own), the reward target (the
frame itself, or on a buffer its first non-buffer successor s_j^q) and kappa (0 on frames,
steps left to the end of the buffer segment on buffers: N, N - 1, ..., 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.graph.skill_graph import SkillGraph


@dataclass(frozen=True)
class AugmentedTrajectory:
    """One augmented reference trajectory (L steps at the graph's frame rate)."""

    nodes: np.ndarray
    """(L,) int64 graph node ids."""
    ref_frame: np.ndarray
    """(L,) int64 flat frame index of the reference state, -1 on buffer nodes."""
    target_frame: np.ndarray
    """(L,) int64 flat frame index of the reward target (buffers: first non-buffer successor)."""
    kappa: np.ndarray
    """(L,) int32 steps left to the end of the buffer segment (0 off buffers)."""
    transition: int
    """Transition id (into the graph's transition table) the trajectory crosses."""
    switch_step: int
    """Index of the first step after the source frame s_i^p (first buffer, or s_j^q)."""

    def __len__(self) -> int:
        return len(self.nodes)


def augmented_trajectory(
    graph: SkillGraph,
    transition: int,
    frames_before: int | None = None,
    frames_after: int | None = None,
) -> AugmentedTrajectory:
    """Lay out the trajectory through one transition.

    Args:
        graph: the skill graph.
        transition: transition id i -> j.
        frames_before: frames of skill p before s_i^p (None: from the skill's first frame).
        frames_after: frames of skill q after s_j^q (None: to the skill's last frame).

    """
    src, dst = int(graph.trans_src[transition]), int(graph.trans_dst[transition])
    p_lo = int(graph.skill_offsets[graph.frame_skill[src]])
    q_hi = int(graph.skill_offsets[graph.frame_skill[dst] + 1])
    start = p_lo if frames_before is None else max(p_lo, src - frames_before)
    stop = q_hi if frames_after is None else min(q_hi, dst + frames_after + 1)
    n = int(graph.trans_num_buffers[transition])
    b0 = int(graph.trans_first_buffer[transition])
    buffers = np.arange(b0, b0 + n, dtype=np.int64) if n else np.zeros(0, np.int64)
    nodes = np.concatenate([np.arange(start, src + 1), buffers, np.arange(dst, stop)])
    is_frame = nodes < graph.num_frames
    return AugmentedTrajectory(
        nodes=nodes,
        ref_frame=np.where(is_frame, nodes, -1),
        target_frame=graph.reference_frame(nodes),
        kappa=graph.kappa(nodes),
        transition=int(transition),
        switch_step=src - start + 1,
    )


def transition_probabilities(graph: SkillGraph, temperature: float | None = None) -> np.ndarray:
    """Return (M,) sampling probabilities of transitions: uniform, or softmax(-d / temperature)."""
    m = graph.num_transitions
    if m == 0:
        raise ValueError("graph has no cross-skill transitions to sample")
    if temperature is None:
        return np.full(m, 1.0 / m)
    logits = -(graph.trans_distance - graph.trans_distance.min()) / temperature
    w = np.exp(logits)
    return w / w.sum()


def sample_augmented_trajectories(
    graph: SkillGraph,
    rng: np.random.Generator,
    num: int,
    frames_before: int | None = 50,
    frames_after: int | None = 100,
    temperature: float | None = None,
) -> list[AugmentedTrajectory]:
    """Sample ``num`` augmented trajectories through random transitions (see above)."""
    probs = transition_probabilities(graph, temperature)
    ids = rng.choice(graph.num_transitions, size=num, p=probs)
    return [augmented_trajectory(graph, int(t), frames_before, frames_after) for t in ids]

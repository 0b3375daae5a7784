"""Hand-built and random skill graphs shared by the graph tests (not a conftest: the
shared tests/conftest.py is imported as ``conftest`` by other test folders)."""

from __future__ import annotations

import numpy as np

from switch_app.graph import GraphCfg, make_graph

HAND_CFG = GraphCfg(switch_penalty=1.0, count_buffer_steps=True, hop_distance_weight=1.0)


def hand_graph_no_buffers():
    """Skills a = nodes 0,1,2 and b = nodes 3,4; hops 0->4 (d 4) and 1->3 (d 0.5), no buffers.

    Sorted transitions: id 0 = (0 -> 4), id 1 = (1 -> 3). Costs with lambda_sw = 1:
    consecutive 1, hop 0->4 = 5, hop 1->3 = 1.5.
    """
    return make_graph(
        ("a", "b"),
        [3, 2],
        None,
        src=[1, 0],
        dst=[3, 4],
        distance=[0.5, 4.0],
        cfg=HAND_CFG,
        num_buffers=[0, 0],
    )


def hand_graph_buffers(count_buffer_steps: bool = True):
    """Skills a = nodes 0..3 and b = nodes 4..6; hop 0->5 (d 2, 2 buffers = nodes 7, 8), hop
    2->4 (d 6, none). Transition ids: 0 = (0 -> 5), 1 = (2 -> 4).
    """
    cfg = GraphCfg(switch_penalty=1.0, count_buffer_steps=count_buffer_steps, hop_distance_weight=1)
    return make_graph(
        ("a", "b"),
        [4, 3],
        None,
        src=[0, 2],
        dst=[5, 4],
        distance=[2.0, 6.0],
        cfg=cfg,
        num_buffers=[2, 0],
    )


def _random_graph(rng: np.random.Generator, cfg: GraphCfg | None = None):
    """A random graph: 2-4 skills of 2-8 frames, up to 12 random transitions with d in [0, 30)."""
    cfg = cfg or GraphCfg()
    lengths = rng.integers(2, 9, size=rng.integers(2, 5))
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    skill = np.repeat(np.arange(len(lengths)), lengths)
    f = int(offsets[-1])
    pairs = {(int(a), int(b)) for a, b in rng.integers(0, f, size=(12, 2)) if skill[a] != skill[b]}
    src, dst = (np.array(x, np.int64) for x in zip(*pairs, strict=True)) if pairs else ([], [])
    d = rng.uniform(0.0, 30.0, size=len(pairs))
    names = tuple(f"s{i}" for i in range(len(lengths)))
    return make_graph(names, lengths, None, src, dst, d, cfg)


random_graph = _random_graph

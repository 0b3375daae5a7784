"""Skill graph on real LAFAN1 clips from ../shared/motions (skipped when absent)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from switch_app.graph import (
    Candidates,
    GraphCfg,
    GraphSearchPlanner,
    build_graph,
    target_prefix,
)
from switch_app.motion.library import MotionLibrary


@pytest.fixture(scope="module")
def fall_and_walk():
    from switch_app import paths
    from switch_app.motion.io import JointLimitWarning, import_motion

    if not paths.SHARED_MOTIONS_DIR.exists():
        pytest.skip(f"real G1 clips not found at {paths.SHARED_MOTIONS_DIR}")
    folder = paths.SHARED_MOTIONS_DIR / "lafan1_g1"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", JointLimitWarning)
        fall = import_motion(
            folder / "fallAndGetUp1_subject1.csv", fps=30.0, name="fall", stop=900
        ).clip
        walk = import_motion(folder / "walk1_subject1.csv", fps=30.0, name="walk", stop=600).clip
    return MotionLibrary("lafan_slice", (fall, walk))


def test_lying_frames_do_not_jump_to_standing(shared_motions, fall_and_walk):
    g = build_graph(fall_and_walk, GraphCfg())
    height = np.concatenate([c.root_pos_w[:, 2] for c in fall_and_walk.clips])
    assert height[: g.skill_length(0)].min() < 0.35  # the slice does reach the floor
    gap = np.abs(height[g.trans_src] - height[g.trans_dst])
    assert g.num_transitions > 0 and gap.max() <= 0.25
    # From the lowest frame, the cheapest way to walking first stays in the fall/get-up clip.
    low = int(np.argmin(height[: g.skill_length(0)]))
    _, path = GraphSearchPlanner().plan(
        g, target_prefix(g, "walk", 0.5), None, Candidates.single(low)
    )
    assert path.reached and path.segments[0].length > 1
    assert np.all(np.abs(np.diff(height[path.nodes()[path.nodes() < g.num_frames]])) < 0.3)

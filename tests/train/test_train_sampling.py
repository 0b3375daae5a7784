"""Adaptive start-frame sampler: failures raise their bin's probability; edges and modified RSI."""

from __future__ import annotations

import numpy as np
import pytest
from tiny_run import TINY_EDGES, tiny_library

from switch_app.reference.frame import FrameTable
from switch_app.reference.players import single_skill_trajectory
from switch_app.train.sampling import AdaptiveTrajectorySampler, SamplingCfg, nearest_pose_edges


@pytest.fixture(scope="module")
def table():
    return FrameTable(tiny_library())


def make(table, **kw):
    # 60 frames at dt 0.02 = 1.2 s; bins of 0.4 s -> 3 bins per skill, 6 in all.
    cfg = SamplingCfg(bin_s=0.4, ema_alpha=1.0, kernel_size=1, **kw)
    return AdaptiveTrajectorySampler(table, TINY_EDGES, cfg, dt=0.02)


def test_bins_partition_each_skill(table):
    s = make(table)
    assert s.bins_per_skill.tolist() == [3, 3]
    # 59 possible start frames (the last frame never starts): [0, 19), [19, 39), [39, 59)
    assert s.bin_lo[:3].tolist() == [0, 19, 39] and s.bin_hi[:3].tolist() == [19, 39, 59]
    assert s.bin_of(1, 45) == 5 and s.bin_of(0, 0) == 0
    np.testing.assert_allclose(s.bin_probs, np.full(6, 1 / 6))


def test_failures_raise_their_bins_probability(table):
    s = make(table, uniform_ratio=0.1)
    traj = single_skill_trajectory(table, 1, 0)
    for _ in range(3):
        s.record_failure(traj, 45)  # skill 1, frame 45 -> bin 5
    s.update()
    # All failures in bin 5: p = 0.9 * 1 + 0.1 / 6 there, 0.1 / 6 elsewhere.
    assert s.bin_probs[5] == pytest.approx(0.9 + 0.1 / 6)
    assert s.bin_probs[0] == pytest.approx(0.1 / 6)
    rng = np.random.default_rng(0)
    starts = [s(rng) for _ in range(200)]
    in_bin5 = [t.frames[0] == table.skill_start[1] and 39 <= t.start < 59 for t in starts]
    assert np.mean(in_bin5) > 0.8


def test_kernel_pulls_probability_to_earlier_bins(table):
    s = AdaptiveTrajectorySampler(
        table,
        TINY_EDGES,
        SamplingCfg(bin_s=0.4, ema_alpha=1.0, kernel_size=2, kernel_decay=0.5),
        0.02,
    )
    s.record_failure(single_skill_trajectory(table, 0, 0), 50)  # bin 2
    s.update()
    # weights: bin 2 -> 1, bin 1 -> 0.5 (decay), bin 3 (other skill) -> 0
    w = (s.bin_probs - 0.1 / 6) / 0.9
    np.testing.assert_allclose(w[:4], [0.0, 1 / 3, 2 / 3, 0.0], atol=1e-12)


def test_augmented_start_lead_and_edge_failures(table):
    s = make(table)
    s.aug_prob = 1.0
    rng = np.random.default_rng(1)
    for _ in range(20):
        t = s(rng)
        assert t.transition in (31, 21)  # i + 1 of either edge
        assert 10 <= t.transition - t.start <= 50  # lead 0.2 .. 1.0 s at 50 Hz
    t = s(rng)
    s.record_failure(t, t.transition + 1)  # after the hop: the edge's failure
    s.update()
    k = 0 if t.transition == 31 else 1
    assert s.edge_probs[k] > s.edge_probs[1 - k]
    assert np.allclose(s.bin_probs, 1 / 6)


HOP = {31: 0, 21: 1}
"""Transition step of each TINY_EDGES edge (its i + 1) -> edge index."""


def _fail_edge0_always_edge1_half(s, rng, tries: int = 200) -> None:
    """Draw ``tries`` augmented episodes: edge 0 fails every try, edge 1 every other; update."""
    s.aug_prob = 1.0
    for _ in range(tries):
        t = s(rng)
        if HOP[t.transition] == 0 or rng.random() < 0.5:
            s.record_failure(t, t.transition + 1)
    s.update()  # ema_alpha 1: this iteration's counts


def test_edges_are_weighted_by_failure_rate_not_count(table):
    """An edge failing every try does not take over because it is drawn more (session 4)."""
    s = make(table, uniform_ratio=0.0, edge_weight="rate")
    _fail_edge0_always_edge1_half(s, np.random.default_rng(2))
    rate = s.edge_fail_rate()
    assert rate[0] == pytest.approx(1.0) and 0.35 < rate[1] < 0.65
    assert s.edge_probs[0] / s.edge_probs[1] == pytest.approx(rate[0] / rate[1])
    state = s.state_dict()
    s2 = make(table, uniform_ratio=0.0, edge_weight="rate")
    s2.load_state_dict(state)  # a resumed run draws edges as the saved one did
    np.testing.assert_allclose(s2.edge_probs, s.edge_probs)


def test_learnable_weight_drops_edges_that_always_fail(table):
    """r (1 - r): a hop failed on every try is drawn only from the uniform share."""
    s = make(table, uniform_ratio=0.2, edge_weight="learnable")
    rng = np.random.default_rng(3)
    _fail_edge0_always_edge1_half(s, rng)
    assert s.edge_fail_rate()[0] == pytest.approx(1.0)
    np.testing.assert_allclose(s.edge_probs, [0.1, 0.9])  # 0.2 uniform over 2; 0.8 to edge 1
    draws = [HOP[s(rng).transition] for _ in range(400)]
    assert 0.04 < np.mean(np.equal(draws, 0)) < 0.18


def test_rate_bin_weight_divides_failures_by_steps_played(table):
    """Counts feed back (a bin drawn more fails more); the hazard rate does not (session 7)."""
    by_count, by_rate = (
        make(table, uniform_ratio=0.0),
        make(table, uniform_ratio=0.0, bin_weight="rate"),
    )
    traj = single_skill_trajectory(table, 0, 0)
    for s in (by_count, by_rate):
        # Bin 0 (frames 0-18): 2 falls in 1000 steps played; bin 2 (39-58): 2 falls in 100.
        s.record_steps(np.full(1000, 5))
        s.record_steps(np.full(100, 45))
        s.record_steps(np.full(50, table.skill_start[1] + 5))  # skill 1, bin 3: no falls
        for step in (5, 5, 45, 45):
            s.record_failure(traj, step)
        s.update()
    np.testing.assert_allclose(by_count.bin_probs, [0.5, 0, 0.5, 0, 0, 0])
    np.testing.assert_allclose(by_rate.bin_probs, [1 / 11, 0, 10 / 11, 0, 0, 0])
    state = by_rate.state_dict()
    again = make(table, uniform_ratio=0.0, bin_weight="rate")
    again.load_state_dict(state)  # resumes with the same steps and draws
    np.testing.assert_allclose(again.bin_probs, by_rate.bin_probs)
    del state["bin_steps"]  # a state saved before steps were counted
    again.load_state_dict(state)
    np.testing.assert_allclose(again.bin_probs, np.full(6, 1 / 6))  # no steps: no rate yet


def test_path_ratio_draws_edges_the_scheduler_uses_more(table):
    """A share of the draws follows each edge's path usage, the rest the failure mix."""
    usage = np.array([0.0, 3.0])  # edge 0 is on no shortest path
    s = AdaptiveTrajectorySampler(table, TINY_EDGES, SamplingCfg(path_ratio=0.5), 0.02, usage=usage)
    np.testing.assert_allclose(s.edge_probs, [0.25, 0.75])  # no failures yet: uniform half
    s.aug_prob = 1.0
    rng = np.random.default_rng(4)
    draws = [HOP[s(rng).transition] for _ in range(400)]
    assert 0.68 < np.mean(np.equal(draws, 1)) < 0.82
    off = AdaptiveTrajectorySampler(table, TINY_EDGES, SamplingCfg(), 0.02, usage=usage)
    np.testing.assert_allclose(off.edge_probs, [0.5, 0.5])  # path_ratio 0: usage unused
    with pytest.raises(ValueError, match="one per edge"):
        AdaptiveTrajectorySampler(table, TINY_EDGES, SamplingCfg(), 0.02, usage=np.ones(3))
    with pytest.raises(ValueError, match=r"edge 1 has -1.0 \(1 such edges\)"):
        AdaptiveTrajectorySampler(table, TINY_EDGES, SamplingCfg(), 0.02, usage=[2.0, -1.0])
    with pytest.raises(ValueError, match="path_ratio must lie in"):
        SamplingCfg(path_ratio=1.5)


def test_buffers_off_zeroes_buffer_counts_and_bad_edges_are_refused(table):
    s = AdaptiveTrajectorySampler(table, TINY_EDGES, SamplingCfg(), 0.02, buffers=False)
    assert s.edges[:, 4].tolist() == [0, 0]
    with pytest.raises(ValueError, match="out of range"):
        AdaptiveTrajectorySampler(table, np.array([[0, 60, 1, 0, 0]]), SamplingCfg(), 0.02)
    e = nearest_pose_edges(table, per_pair=2)
    assert e.shape == (4, 5) and set(e[:, 0]) == {0, 1}


def test_edges_from_graph_maps_flat_frames_to_skill_frames():
    from types import SimpleNamespace

    from switch_app.train.sampling import edges_from_graph

    # Two skills of 60 frames: flat frame 30 = (0, 30), flat 70 = (1, 10).
    skill, index = np.repeat([0, 1], 60), np.concatenate([np.arange(60), np.arange(60)])
    g = SimpleNamespace(
        trans_src=np.array([30, 80]),
        trans_dst=np.array([70, 40]),
        trans_num_buffers=np.array([3, 0]),
        frame_skill=skill,
        frame_index=index,
    )
    assert edges_from_graph(g).tolist() == [[0, 30, 1, 10, 3], [1, 20, 0, 40, 0]]


def test_skill_cap_bounds_one_skills_share_of_the_starts(table):
    traj = single_skill_trajectory(table, 1, 0)
    shares = {}
    for cap in (1.0, 0.6, 0.2):
        s = make(table, uniform_ratio=0.1, skill_cap=cap)
        for _ in range(3):
            s.record_failure(traj, 45)  # skill 1, bin 5
        s.update()
        shares[cap] = s.bin_probs.copy()
        assert s.bin_probs.sum() == pytest.approx(1.0)
    assert shares[1.0][3:].sum() == pytest.approx(0.95)
    capped = shares[0.6]
    assert capped[3:].sum() == pytest.approx(0.6) and capped[:3].sum() == pytest.approx(0.4)
    np.testing.assert_allclose(capped[3:] / capped[3:].sum(), shares[1.0][3:] / 0.95)
    np.testing.assert_allclose(capped[:3], np.full(3, 0.4 / 3))
    # Two skills cannot both stay under 0.2: the cap becomes an equal split.
    assert shares[0.2][3:].sum() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="skill_cap"):
        SamplingCfg(skill_cap=0.0)


def test_skill_cap_water_fills_the_excess():
    from switch_app.train.sampling import _capped

    group = np.array([0, 0, 1, 2, 3])
    probs = np.array([0.5, 0.2, 0.2, 0.08, 0.02])  # masses 0.7, 0.2, 0.08, 0.02
    out = _capped(probs, group, 0.3)
    mass = np.bincount(group, weights=out)
    # 0.7 held at 0.3; 0.7 left shared 0.2 : 0.08 : 0.02 -> 0.467 > 0.3, held too; 0.4 left
    # for 0.08 : 0.02 -> 0.32 > 0.3 held; the last gets 0.1.
    np.testing.assert_allclose(mass, [0.3, 0.3, 0.3, 0.1])
    np.testing.assert_allclose(out[:2] / out[:2].sum(), [5 / 7, 2 / 7])


def test_focus_draws_edges_out_of_the_range_and_starts_just_before_it(table):
    # Skill a's range 25-35 holds edge 0 (a 30 -> b 10); skill b's 50-55 holds none.
    s = make(table, focus=("a@25-35", "b@50-55"), focus_ratio=1.0)
    s.aug_prob = 0.5
    rng = np.random.default_rng(0)
    draws = [s(rng) for _ in range(400)]
    hops = [t for t in draws if t.transition >= 0]
    assert hops and all(t.transition == 31 for t in hops)  # only the edge out of a@25-35
    singles = [t for t in draws if t.transition < 0]
    in_b = [t.start for t in singles if t.frames[0] == table.skill_start[1]]
    in_a = [t.start for t in singles if t.frames[0] == table.skill_start[0]]
    # Starts from lead_s[1] (1 s = 50 frames) before lo up to hi, clipped at the first frame.
    assert min(in_b) >= 0 and max(in_b) <= 55 and max(in_a) <= 35
    assert 0.17 < len(hops) / 400 < 0.33  # a gets half the draws, aug_prob half of those
    assert len(in_b) > len(in_a) > 50  # b's range has no edge: all its draws are starts


def test_focus_ratio_zero_or_no_focus_leaves_the_draws_alone(table):
    s, ref = make(table), make(table, focus=("a@25-35",), focus_ratio=0.0)
    for x in (s, ref):
        x.aug_prob = 0.5
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(50):
        a, b = s(r1), ref(r2)
        assert (a.start, a.transition) == (b.start, b.transition)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"focus": ("dance180-195",)}, "expected 'skill@lo-hi'"),
        ({"focus": ("a@40-30",)}, "lo <= hi"),
        ({"focus_ratio": 0.3}, "needs train.sampling.focus"),
        ({"focus": ("a@1-2",), "focus_ratio": 1.5}, r"focus_ratio must lie in \[0, 1\]"),
    ],
)
def test_bad_focus_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        SamplingCfg(**kw)


def test_focus_on_an_unknown_skill_or_past_the_end_names_the_library(table):
    with pytest.raises(ValueError, match="skill 'dance'.*skills: a, b"):
        make(table, focus=("dance@1-5",), focus_ratio=0.5)
    with pytest.raises(ValueError, match="starts past 'a''s last start frame 58"):
        make(table, focus=("a@70-80",), focus_ratio=0.5)

"""Fallen-states files (sim/fallen.py) and lying resets that start from them."""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_lying_start import _get_up_env

from switch_app.motion.kinematics import long_axis_yaw
from switch_app.reference.frame import quat_mul, yaw_of, yaw_quat
from switch_app.sim.env import LyingStartCfg
from switch_app.sim.fallen import (
    FallenStates,
    FallenStatesError,
    load_fallen_states,
    place_on,
    reference_pose,
    save_fallen_states,
    to_reference_frame,
)

SIDE = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
"""Roll of 90 deg about x: lying on the left side."""


def _states(n: int = 5, seed: int = 0) -> FallenStates:
    rng = np.random.default_rng(seed)
    qpos = np.zeros((n, 36))
    qpos[:, :2] = rng.normal(0.0, 0.3, (n, 2))
    qpos[:, 2] = 0.12
    qpos[:, 3:7] = quat_mul(yaw_quat(rng.uniform(-3, 3, n)), np.tile(SIDE, (n, 1)))
    qpos[:, 7:] = rng.normal(0.0, 0.3, (n, 29))
    qvel = rng.normal(0.0, 0.05, (n, 35))
    return FallenStates(qpos, qvel, {"made_by": "test"})


def test_reference_frame_round_trip_and_heading():
    s = _states(1)
    xy, yaw = np.array([1.5, -2.0]), 0.9
    rel_q, rel_v = to_reference_frame(s.qpos[0], s.qvel[0], xy, yaw)
    q, v = place_on(rel_q, rel_v, xy, yaw)
    np.testing.assert_allclose(q, s.qpos[0], atol=1e-12)
    np.testing.assert_allclose(v, s.qvel[0], atol=1e-12)
    # Placed on another root: same offset and heading relative to it, same height and joints.
    q2, v2 = place_on(rel_q, rel_v, np.zeros(2), 0.0)
    turn = yaw_of(q2[3:7]) - (yaw_of(s.qpos[0, 3:7]) - yaw)
    assert np.cos(turn) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q2[:2]), np.linalg.norm(s.qpos[0, :2] - xy))
    np.testing.assert_array_equal(q2[2:3], s.qpos[0, 2:3])
    np.testing.assert_array_equal(q2[7:], s.qpos[0, 7:])
    np.testing.assert_array_equal(v2[3:], s.qvel[0, 3:])  # body-frame angular, joints


def test_save_load_round_trip(tmp_path: Path):
    s = _states()
    save_fallen_states(s, tmp_path / "f.npz")
    back = load_fallen_states(tmp_path / "f.npz")
    np.testing.assert_array_equal(back.qpos, s.qpos)
    np.testing.assert_array_equal(back.qvel, s.qvel)
    assert back.meta["made_by"] == "test" and back.meta["count"] == 5
    assert [p.name for p in tmp_path.iterdir()] == ["f.npz"]  # no temp file left


def test_corrupt_foreign_and_malformed_files_are_refused(tmp_path: Path):
    path = tmp_path / "f.npz"
    with pytest.raises(FallenStatesError, match="no such fallen-states file"):
        load_fallen_states(path)
    save_fallen_states(_states(), path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FallenStatesError, match=f"{path}: unreadable"):
        load_fallen_states(path)
    np.savez(path, qpos=np.zeros((2, 36)))
    with pytest.raises(FallenStatesError, match="missing"):
        load_fallen_states(path)
    s = _states()
    save_fallen_states(s, path)
    with zipfile.ZipFile(path) as z:
        meta = json.loads(str(np.load(z.open("meta.npy"))))
    bad = s.qpos.copy()
    bad[0, 10] += 1.0
    np.savez(path, meta=np.array(json.dumps(meta)), qpos=bad, qvel=s.qvel)
    with pytest.raises(FallenStatesError, match="checksum"):
        load_fallen_states(path)
    with pytest.raises(FallenStatesError, match=r"field 'qvel' has shape \(5, 30\)"):
        save_fallen_states(FallenStates(s.qpos, s.qvel[:, :30]), path)
    with pytest.raises(FallenStatesError, match="not unit"):
        save_fallen_states(FallenStates(s.qpos * 2.0, s.qvel), path)


def test_lying_resets_start_from_fallen_states_placed_on_the_reference(tmp_path: Path):
    s = _states(3)
    rel = [to_reference_frame(q, v, np.zeros(2), 0.0) for q, v in zip(s.qpos, s.qvel, strict=True)]
    stored = FallenStates(np.array([r[0] for r in rel]), np.array([r[1] for r in rel]))
    save_fallen_states(stored, tmp_path / "f.npz")
    lying = LyingStartCfg(fallen_states=str(tmp_path / "f.npz"), fallen_prob=1.0)  # no scatter
    env = _get_up_env(6, lying, seed=3)
    try:
        ref = env.source.current()
        xy, yaw = reference_pose(ref.root_pos_w[0], ref.root_quat_w[0])
        qpos = env.robot_state().qpos
    finally:
        env.close()
    placed = np.array(
        [place_on(q, v, xy, yaw)[0] for q, v in zip(stored.qpos, stored.qvel, strict=True)]
    )
    for q in qpos:  # every env starts from one of the three, on get_up's root
        assert np.abs(placed - q).max(axis=1).min() < 1e-6


def test_face_down_states_are_not_placed_on_a_supine_reference(tmp_path: Path):
    """``fallen_max_tilt_gap`` keeps the fallen states whose root lies as the reference's."""
    env = _get_up_env(1, LyingStartCfg(), seed=0)
    try:
        ref = env.source.current()
        xy, yaw = reference_pose(ref.root_pos_w[0], ref.root_quat_w[0])
        supine = ref.root_quat_w[0].astype(np.float64)
    finally:
        env.close()
    prone = quat_mul(supine, np.array([0.0, 0.0, 0.0, 1.0]))  # half a turn about the long axis
    s = _states(4)
    s.qpos[:, 3:7] = [supine, prone, supine, prone]
    rel = [to_reference_frame(q, v, xy, yaw) for q, v in zip(s.qpos, s.qvel, strict=True)]
    stored = FallenStates(np.array([r[0] for r in rel]), np.array([r[1] for r in rel]))
    save_fallen_states(stored, tmp_path / "f.npz")
    placed = np.array(
        [place_on(q, v, xy, yaw)[0] for q, v in zip(stored.qpos, stored.qvel, strict=True)]
    )

    def starts(gap: float | None) -> np.ndarray:
        """Index of the stored state each of 12 envs starts from (-1: none)."""
        lying = LyingStartCfg(fallen_states=str(tmp_path / "f.npz"), fallen_prob=1.0)
        env = _get_up_env(12, dataclasses.replace(lying, fallen_max_tilt_gap=gap), seed=3)
        try:
            qpos = env.robot_state().qpos
        finally:
            env.close()
        d = np.abs(placed[None] - qpos[:, None]).max(axis=2)
        return np.where(d.min(axis=1) < 1e-6, d.argmin(axis=1), -1)

    assert set(starts(None)) == {0, 1, 2, 3}  # off: face-down states too
    assert set(starts(1.0)) == {0, 2}  # only the supine ones
    assert set(starts(1e-9)) == {-1}  # none close enough: every start scattered (here: clean)


def test_aligned_fallen_states_lie_along_the_reference(tmp_path: Path):
    """``align_long_axis`` turns a placed state so its long axis is the reference's."""
    env = _get_up_env(1, LyingStartCfg(), seed=0)
    try:
        ref = env.source.current()
        xy, yaw = reference_pose(ref.root_pos_w[0], ref.root_quat_w[0])
        ref_axis = long_axis_yaw(ref.root_quat_w[0])
    finally:
        env.close()
    s = _states(1)
    s.qpos[0, 3:7] = ref.root_quat_w[0]
    q, v = to_reference_frame(s.qpos[0], s.qvel[0], xy, yaw)
    turned = quat_mul(yaw_quat(np.array(1.2)), q[3:7])  # stored lying across, 69 deg off
    stored = FallenStates(np.array([[*q[:3], *turned, *q[7:]]]), np.array([v]))
    save_fallen_states(stored, tmp_path / "f.npz")

    def placed_axis(align: bool) -> float:
        lying = LyingStartCfg(
            fallen_states=str(tmp_path / "f.npz"), fallen_prob=1.0, align_long_axis=align
        )
        env = _get_up_env(1, lying, seed=0)
        try:
            return long_axis_yaw(env.robot_state().qpos[0, 3:7])
        finally:
            env.close()

    def off(a: float) -> float:
        return abs((a - ref_axis + np.pi) % (2 * np.pi) - np.pi)

    assert off(placed_axis(False)) == pytest.approx(1.2, abs=0.05)
    assert off(placed_axis(True)) < 1e-6


def test_a_missing_fallen_states_file_names_itself(tmp_path: Path):
    lying = LyingStartCfg(0.2, 0.15, fallen_states=str(tmp_path / "nope.npz"))
    with pytest.raises(FallenStatesError, match="nope.npz: no such fallen-states file"):
        _get_up_env(1, lying, seed=0)

"""Importers: LAFAN1-style CSV and BeyondMimic NPZ, one test per bad input, round trips."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from switch_app.motion import io
from switch_app.motion.clip import MotionError, load_clip, save_clip
from switch_app.motion.kinematics import wxyz_to_xyzw
from switch_app.robot import g1

SDK = g1.robot_cfg().joint_names


def make_qpos(frames: int = 10) -> np.ndarray:
    """(frames, 36) standing qpos (wxyz) with a small left-shoulder swing."""
    q = np.tile(g1.default_qpos(), (frames, 1))
    q[:, 7 + SDK.index("left_shoulder_pitch_joint")] += 0.2 * np.sin(np.arange(frames) / 3)
    return q


def csv_rows(qpos: np.ndarray) -> np.ndarray:
    """Turn (T, 36) qpos with wxyz into CSV rows with xyzw."""
    rows = qpos.copy()
    rows[:, 3:7] = wxyz_to_xyzw(qpos[:, 3:7])
    return rows


def write_csv(path, rows: np.ndarray):
    np.savetxt(path, rows, delimiter=",", fmt="%.6f")
    return path


def write_npz(path, qpos: np.ndarray, fps=50, order=io.ISAACLAB_JOINT_ORDER, **extra):
    """Write a BeyondMimic-style npz with one body (the pelvis) and joints in ``order``."""
    joint = qpos[:, 7:][:, [SDK.index(n) for n in order]]
    arrays = dict(
        fps=np.atleast_1d(fps),
        joint_pos=joint.astype(np.float32),
        joint_vel=np.zeros_like(joint, dtype=np.float32),
        body_pos_w=qpos[:, None, :3].astype(np.float32),
        body_quat_w=qpos[:, None, 3:7].astype(np.float32),
    )
    arrays.update(extra)
    np.savez(path, **arrays)
    return path


def assert_fails(tmp_path, call, match: str) -> None:
    """``call()`` raises MotionError matching ``match`` and writes no file."""
    before = sorted(tmp_path.iterdir())
    with pytest.raises(MotionError, match=match):
        call()
    assert sorted(tmp_path.iterdir()) == before


# --- CSV: bad input --------------------------------------------------------------------------


def test_csv_23dof_file_is_named(tmp_path):
    src = write_csv(tmp_path / "g1_23dof.csv", csv_rows(make_qpos())[:, :30])
    msg = (
        "expected 36 columns (3 root pos + 4 quat xyzw + 29 joints), got 30 in row 1; "
        "is this a 23-DoF clip?"
    )
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), re.escape(msg))


def test_csv_ragged_row_names_the_row(tmp_path):
    lines = [",".join(f"{v:.6f}" for v in r) for r in csv_rows(make_qpos())]
    lines[2] = lines[2].rsplit(",", 1)[0]  # row 3 loses its last column
    src = tmp_path / "ragged.csv"
    src.write_text("\n".join(lines) + "\n")
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), r"got 35 in row 3$")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_csv_non_finite_names_row_and_column(tmp_path, value):
    rows = csv_rows(make_qpos())
    rows[1, 10] = value  # row 2, column 11 = left knee
    src = write_csv(tmp_path / "bad.csv", rows)
    match = r"row 2, column 11 \(left_knee_joint\): value -?(nan|inf); expected a finite number"
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), match)


@pytest.mark.parametrize("text", ["", "\n \n\n"])
def test_csv_empty_file(tmp_path, text):
    src = tmp_path / "empty.csv"
    src.write_text(text)
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), "empty file")


def test_csv_single_frame(tmp_path):
    src = write_csv(tmp_path / "one.csv", csv_rows(make_qpos(1)))
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), "has 1 frame.*expected at least 2")


def test_csv_header_row(tmp_path):
    src = tmp_path / "header.csv"
    header = ",".join(io.csv_column_names())
    src.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in make_qpos(3)))
    match = r"row 1, column 1 \(root_pos_x\): 'root_pos_x' is not a number; .*no.* header"
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), match)


def test_csv_zero_quaternion(tmp_path):
    rows = csv_rows(make_qpos())
    rows[3, 3:7] = 0.0
    src = write_csv(tmp_path / "zero_quat.csv", rows)
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), r"row 4, columns 4-7 .*zero quaternion")


def test_csv_non_unit_quaternion(tmp_path):
    rows = csv_rows(make_qpos())
    rows[5, 3:7] *= 1.2
    src = write_csv(tmp_path / "big_quat.csv", rows)
    match = r"row 6, columns 4-7 .*quaternion norm 1\.2; expected a unit quaternion"
    assert_fails(tmp_path, lambda: io.import_csv(src, 30), match)


def test_csv_slightly_off_quaternion_is_normalised(tmp_path):
    rows = csv_rows(make_qpos())
    rows[:, 3:7] *= 1.02
    clip = io.import_csv(write_csv(tmp_path / "q.csv", rows), 50).clip
    np.testing.assert_allclose(np.linalg.norm(clip.root_quat_w, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("fps", [0, -30, np.nan, np.inf])
def test_csv_bad_fps(tmp_path, fps):
    src = write_csv(tmp_path / "ok.csv", csv_rows(make_qpos()))
    assert_fails(tmp_path, lambda: io.import_csv(src, fps), "fps: expected a positive frame rate")


def test_csv_without_fps_through_import_motion(tmp_path):
    src = write_csv(tmp_path / "ok.csv", csv_rows(make_qpos()))
    assert_fails(tmp_path, lambda: io.import_motion(src), "fps: required for CSV files")


@pytest.mark.parametrize("start, stop", [(0, 11), (-1, 5), (5, 5), (7, 3), (9, None)])
def test_csv_frame_range_out_of_bounds(tmp_path, start, stop):
    src = write_csv(tmp_path / "ten.csv", csv_rows(make_qpos(10)))
    match = r"frame range \[start, stop\) = .* out of bounds: the file has 10 frames"
    assert_fails(tmp_path, lambda: io.import_csv(src, 30, start=start, stop=stop), match)


def test_unknown_suffix(tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text("HIERARCHY\n")
    assert_fails(tmp_path, lambda: io.import_motion(src), r"unknown motion format '\.bvh'")


# --- NPZ: bad input --------------------------------------------------------------------------


def test_npz_unknown_joint_names(tmp_path):
    names = list(SDK)
    names[3] = "left_knee"  # missing the _joint suffix
    src = write_npz(tmp_path / "m.npz", make_qpos(), order=SDK, joint_names=np.array(names))
    match = r"joint_names: unknown joint\(s\) \['left_knee'\]; expected the 29 G1 joint names"
    assert_fails(tmp_path, lambda: io.import_npz(src), match)


def test_npz_duplicate_joint_names(tmp_path):
    names = list(SDK)
    names[1] = names[0]
    src = write_npz(tmp_path / "m.npz", make_qpos(), order=SDK, joint_names=np.array(names))
    match = r"duplicated \['left_hip_pitch_joint'\], missing \['left_hip_roll_joint'\]"
    assert_fails(tmp_path, lambda: io.import_npz(src), match)


def test_npz_missing_field(tmp_path):
    src = tmp_path / "m.npz"
    q = make_qpos()
    np.savez(src, fps=np.array([50]), joint_pos=q[:, 7:], body_pos_w=q[:, None, :3])
    assert_fails(tmp_path, lambda: io.import_npz(src), "body_quat_w: missing field")


def test_npz_23_joints(tmp_path):
    src = tmp_path / "m.npz"
    write_npz(src, make_qpos(), joint_pos=np.zeros((10, 23)))
    match = r"joint_pos: expected 29 joints per frame, got 23; is this a 23-DoF clip\?"
    assert_fails(tmp_path, lambda: io.import_npz(src), match)


def test_npz_non_finite(tmp_path):
    q = make_qpos()
    pos = q[:, None, :3].copy()
    pos[3, 0, 2] = np.nan
    src = write_npz(tmp_path / "m.npz", q, body_pos_w=pos)
    match = r"body_pos_w: value nan at index \(3, 0, 2\) \(frame 3\); expected finite"
    assert_fails(tmp_path, lambda: io.import_npz(src), match)


def test_npz_non_unit_pelvis_quaternion(tmp_path):
    q = make_qpos()
    q[2, 3:7] *= 0.5
    src = write_npz(tmp_path / "m.npz", q)
    assert_fails(tmp_path, lambda: io.import_npz(src), r"body_quat_w\[2, 0\] .*norm 0\.5")


@pytest.mark.parametrize("fps", [[0], [-50], [50, 50]])
def test_npz_bad_fps(tmp_path, fps):
    src = write_npz(tmp_path / "m.npz", make_qpos(), fps=fps)
    assert_fails(tmp_path, lambda: io.import_npz(src), "fps: expected")


def test_npz_frame_range_out_of_bounds(tmp_path):
    src = write_npz(tmp_path / "m.npz", make_qpos(10))
    assert_fails(tmp_path, lambda: io.import_npz(src, start=4, stop=40), "out of bounds")


def test_npz_empty(tmp_path):
    q = make_qpos(10)[:0]
    src = write_npz(tmp_path / "m.npz", q)
    assert_fails(tmp_path, lambda: io.import_npz(src), "empty, no frames")


def test_not_an_npz(tmp_path):
    src = tmp_path / "broken.npz"
    src.write_bytes(b"PK\x03\x04 truncated")
    assert_fails(tmp_path, lambda: io.import_npz(src), "not a readable npz file")


# --- joint limits ----------------------------------------------------------------------------


def _knee_past_limit(tmp_path):
    q = make_qpos(10)
    q[2:5, 7 + SDK.index("left_knee_joint")] = -0.5  # limit -0.087267 rad
    return write_csv(tmp_path / "knee.csv", csv_rows(q))


def test_joint_limits_reported_not_clamped(tmp_path):
    src = _knee_past_limit(tmp_path)
    with pytest.warns(io.JointLimitWarning, match="3 joint values in 3 frames"):
        result = io.import_csv(src, 50, start=1)
    rep = result.limits
    assert (rep.num_values, rep.num_frames, rep.worst_joint) == (3, 3, "left_knee_joint")
    assert rep.worst_excess == pytest.approx(0.5 - 0.087267, abs=1e-6)
    assert rep.worst_frame == 2 and not rep.clamped  # source frame, not clip frame
    assert result.clip.joint_pos[:, SDK.index("left_knee_joint")].min() == pytest.approx(-0.5)


def test_joint_limits_clamped_on_request(tmp_path):
    src = _knee_past_limit(tmp_path)
    with pytest.warns(io.JointLimitWarning, match=r"\(clamped\)"):
        result = io.import_csv(src, 50, clamp=True)
    lo = g1.load_model(copy=False).jnt_range[1:, 0]
    assert result.limits.clamped
    assert np.all(result.clip.joint_pos >= lo - 1e-12)


def test_in_range_motion_gives_no_warning(tmp_path):
    src = write_csv(tmp_path / "ok.csv", csv_rows(make_qpos()))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert io.import_csv(src, 50).limits.ok


# --- round trips -----------------------------------------------------------------------------


def test_isaaclab_order_is_a_permutation_of_sdk_order():
    assert sorted(io.ISAACLAB_JOINT_ORDER) == sorted(SDK)
    assert len(set(io.ISAACLAB_JOINT_ORDER)) == 29


def test_csv_round_trip_reproduces_clip(tmp_path, synthetic_clip):
    src = write_csv(tmp_path / "wave.csv", csv_rows(synthetic_clip.qpos()))
    clip = io.import_csv(src, synthetic_clip.fps, name="wave").clip
    assert clip.num_frames == synthetic_clip.num_frames and clip.name == "wave"
    np.testing.assert_allclose(clip.joint_pos, synthetic_clip.joint_pos, atol=1e-6)
    np.testing.assert_allclose(clip.body_pos_w, synthetic_clip.body_pos_w, atol=1e-5)
    save_clip(clip, tmp_path / "wave.npz")
    assert load_clip(tmp_path / "wave.npz").content_hash() == clip.content_hash()


def test_npz_isaac_order_maps_to_sdk_order(tmp_path):
    q = make_qpos()
    q[:, 7:] += np.linspace(0, 0.05, 29)  # every joint different
    clip = io.import_npz(write_npz(tmp_path / "m.npz", q)).clip
    np.testing.assert_allclose(clip.joint_pos, q[:, 7:], atol=1e-6)
    np.testing.assert_allclose(clip.root_pos_w, q[:, :3], atol=1e-6)


def test_npz_explicit_joint_names(tmp_path):
    q = make_qpos()
    q[:, 7:] += np.linspace(0, 0.05, 29)
    order = tuple(reversed(SDK))
    src = write_npz(tmp_path / "m.npz", q, order=order, joint_names=np.array(order))
    np.testing.assert_allclose(io.import_npz(src).clip.joint_pos, q[:, 7:], atol=1e-6)


def test_csv_resampled_to_policy_rate(tmp_path):
    q = make_qpos(21)
    clip = io.import_csv(write_csv(tmp_path / "fast.csv", csv_rows(q)), 100).clip
    assert clip.fps == 50 and clip.num_frames == 11  # 0.2 s at 50 Hz
    np.testing.assert_allclose(clip.joint_pos, q[::2, 7:], atol=1e-6)


def test_npz_resampled_to_policy_rate(tmp_path):
    clip = io.import_npz(write_npz(tmp_path / "m.npz", make_qpos(21), fps=100)).clip
    assert clip.num_frames == 11


def test_switch_clip_npz_is_loaded_cut_and_renamed(tmp_path, synthetic_clip):
    save_clip(synthetic_clip, tmp_path / "c.npz")
    res = io.import_motion(tmp_path / "c.npz", start=5, stop=15, name="cut", tags=("t",))
    assert (res.clip.name, res.clip.num_frames, res.clip.tags) == ("cut", 10, ("t",))
    np.testing.assert_array_equal(res.clip.joint_pos, synthetic_clip.joint_pos[5:15])

"""Real clips: our FK against another pipeline's body positions, and every shared file imports.

Reads ../shared/motions (skipped when absent); nothing from it is copied into the repo.
Run with ``pytest -s`` to see the error numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.motion import io

MAX_LAG = 3  # frames at 50 Hz searched when aligning two resamplings of the same motion
CSV_FPS = {"lafan1_g1": 30.0, "cmu_g1": 120.0, "unitree_g1": 60.0}  # from shared/motions/README


def match_bodies(ours: np.ndarray, theirs: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Align (T, B, 3) body tracks by lag and nearest body; return lag, matches, errors (m).

    For each lag in [-MAX_LAG, MAX_LAG] frames, each of their bodies is matched to our body with
    the smallest mean distance; the lag with the smallest mean matched distance wins.
    Returns (lag, (B_theirs,) our body index, (T', B_theirs) distances).
    """
    best = None
    for lag in range(-MAX_LAG, MAX_LAG + 1):
        a, b = ours[max(lag, 0) :], theirs[max(-lag, 0) :]
        n = min(len(a), len(b))
        a, b = a[:n], b[:n]
        cost = np.linalg.norm(a[:, :, None] - b[:, None], axis=-1).mean(axis=0)  # (B_ours, B_th)
        match = cost.argmin(axis=0)
        score = cost.min(axis=0).mean()
        if best is None or score < best[0]:
            best = (score, lag, match, np.linalg.norm(a[:, match] - b, axis=-1))
    return best[1], best[2], best[3]


def coincident_bodies(body_pos_w: np.ndarray) -> set[int]:
    """Bodies whose origin always equals an earlier body's (waist_yaw_link = pelvis in the G1).

    Nearest-fit matching cannot tell such bodies apart, so it may pick the earlier one.
    """
    b = body_pos_w.shape[1]
    return {
        i
        for i in range(b)
        for j in range(i)
        if np.abs(body_pos_w[:, i] - body_pos_w[:, j]).max() < 1e-9
    }


def test_csv_fk_matches_npz_of_same_motion(shared_motions):
    """G1_front_kick.csv (120 Hz) through our resampling + FK vs the 50 Hz npz's body_pos_w.

    Measured: lag 0, median 0.0005 mm, max 1.75 mm; the max comes from the npz pipeline clamping
    joints to soft limits (right ankle pitch 0.454 rad where the CSV has 0.524).
    """
    kick = shared_motions / "cmu_g1"
    clip = io.import_csv(kick / "G1_front_kick.csv", 120.0).clip
    with np.load(kick / "G1_front_kick.npz") as z:
        theirs = z["body_pos_w"].astype(np.float64)
    lag, match, err = match_bodies(clip.body_pos_w, theirs)
    median, worst = float(np.median(err)), float(err.max())
    print(
        f"\nCSV FK vs NPZ body_pos_w: lag {lag} frames, {theirs.shape[1]} bodies, "
        f"median {median * 1000:.4f} mm, max {worst * 1000:.3f} mm"
    )
    assert match[0] == clip.body_index("pelvis")
    assert median < 0.01 and worst < 0.02


@pytest.mark.parametrize("rel", ["cmu_g1/G1_front_kick.npz", "unitree_g1/G1_Take_102.bvh_60hz.npz"])
def test_npz_imports_and_fk_reproduces_its_bodies(shared_motions, rel):
    """Full import of both npz files; our FK from their root + joints gives their bodies.

    The 32-body file has two bodies our model lacks (about 4 cm from any of ours); every one of
    our 30 bodies must still be matched.
    """
    result = io.import_npz(shared_motions / rel)
    with np.load(shared_motions / rel) as z:
        theirs = z["body_pos_w"].astype(np.float64)
    assert result.clip.num_frames == len(theirs) and result.limits.ok
    lag, match, err = match_bodies(result.clip.body_pos_w, theirs)
    matched = err.mean(axis=0) < 0.01  # (B_theirs,)
    extra = theirs.shape[1] - int(matched.sum())
    print(
        f"\n{rel}: {theirs.shape[1]} bodies ({extra} without a counterpart), lag {lag}, "
        f"matched median {np.median(err[:, matched]) * 1000:.4f} mm, "
        f"max {err[:, matched].max() * 1000:.4f} mm"
    )
    assert lag == 0 and err[:, matched].max() < 0.02
    ours = set(range(len(result.clip.body_names)))
    assert set(match[matched]) >= ours - coincident_bodies(result.clip.body_pos_w)


def _shared_csvs(root):
    return [(p, CSV_FPS[p.parent.name]) for d in CSV_FPS for p in sorted((root / d).glob("*.csv"))]


def test_every_shared_csv_imports(shared_motions):
    """The first 300 frames of every shared CSV import cleanly at 50 Hz."""
    files = _shared_csvs(shared_motions)
    assert len(files) >= 6
    for path, fps in files:
        clip = io.import_csv(path, fps, stop=300).clip
        assert clip.num_frames == int(np.floor(299 / fps * 50 + 1e-9)) + 1, path
        assert 0.3 < np.median(clip.root_pos_w[:, 2]) < 1.2, path


def test_one_full_lafan1_file(shared_motions):
    """A whole LAFAN1 file (dance, 30 Hz) imports; contacts are labelled; joints in range."""
    path = shared_motions / "lafan1_g1" / "dance1_subject2.csv"
    result = io.import_csv(path, 30.0)
    n_src = result.frames[1]
    assert result.clip.num_frames == int(np.floor((n_src - 1) / 30 * 50 + 1e-9)) + 1
    assert result.limits.ok and result.clip.contact.any()

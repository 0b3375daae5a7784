"""Training log: the per-iteration CSV, its truncation on resume, the curve PNG (layer: train)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from switch_app.atomic import atomic_write


def read_log(path: Path) -> list[dict]:
    """Read ``train_log.csv`` back as rows of floats (for the curve after a resume)."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [
            {k: float(v) if v not in ("", None) else math.nan for k, v in r.items()}
            for r in csv.DictReader(f)
        ]


def truncate_log(path: Path, iteration: int) -> list[dict]:
    """Drop log rows past ``iteration`` (training after the checkpoint that was lost); atomic.

    Pins a bug: resuming appended the new rows after the stale ones, so the log held every
    iteration between the checkpoint and the stop twice.
    """
    if not path.exists():
        return []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames or [], list(reader)
    keep = [r for r in rows if float(r["iteration"]) <= iteration]
    with atomic_write(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(keep)
    return read_log(path)


def append_row(path: Path, row: dict, new: bool) -> None:
    """Append one row to the CSV log, or start a fresh file with it when ``new``.

    A row with columns the file's header lacks (a resumed run that logs more) widens the
    header first, old rows left blank there, by an atomic rewrite; without that the csv
    writer would drop the new columns for the rest of the run.
    """
    fields = list(row)
    if not new and path.exists():
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            old = list(reader.fieldnames or [])
            extra = [k for k in row if k not in old]
            rows = list(reader) if extra else []
        if extra:
            with atomic_write(path, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=old + extra, restval="")
                w.writeheader()
                w.writerows(rows)
        fields = old + extra
    with open(path, "w" if new else "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore", restval="")
        if new:
            w.writeheader()
        w.writerow(row)


def smooth(values: list[float], window: int) -> np.ndarray:
    """Trailing moving average over ``window`` rows, NaNs skipped (per-iteration counts)."""
    v = np.asarray(values, dtype=float)
    ok = ~np.isnan(v)
    kernel = np.ones(window)  # a full convolution cut to len(v): the last ``window`` rows
    total = np.convolve(np.where(ok, v, 0.0), kernel)[: len(v)]
    count = np.convolve(ok.astype(float), kernel)[: len(v)]
    return np.where(count > 0, total / np.maximum(count, 1.0), np.nan)


SKILL_FALLS_PREFIX = "falls_per_min/"
"""Log columns of failures per minute of reference time spent in each skill."""


def plot_training_curves(rows: list[dict], path: Path) -> Path:
    """Write a 2 x 4 PNG of the main curves against env steps; atomic replace."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([r["env_steps"] for r in rows], dtype=float)
    panels = {
        "episode return": ["episode_return"],
        "episode length (steps)": ["episode_length"],
        "tracking error": ["error/mpbpe", "error/g_mpbpe", "error/mpjpe"],
        "losses": ["loss/value", "loss/surrogate"],
        "curricula": [k for k in rows[-1] if k.startswith("curriculum/")],
        "PPO": ["approx_kl", "clip_fraction", "explained_variance"]
        + (["loss/anchor_distance"] if "loss/anchor_distance" in rows[-1] else []),
        "failures per min of each skill (50-iteration mean)": [
            k for k in rows[-1] if k.startswith(SKILL_FALLS_PREFIX)
        ],
        "throughput (steps/s)": ["steps_per_s"],
    }
    fig, axes = plt.subplots(2, 4, figsize=(17, 6.5))
    for ax, (title, keys) in zip(axes.flat, panels.items(), strict=True):
        for k in keys:
            y = [r.get(k, math.nan) for r in rows]
            if k.startswith(SKILL_FALLS_PREFIX):
                y = smooth(y, 50)
            ax.plot(x, y, label=k.split("/")[-1])
        ax.set_title(title)
        ax.set_xlabel("env steps")
        if len(keys) > 1:
            ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(path)
    return path

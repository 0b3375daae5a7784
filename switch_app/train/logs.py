"""Training log: the per-iteration CSV, its truncation on resume, the curve PNG (layer: train)."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np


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
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(keep)
    os.replace(tmp, path)
    return read_log(path)


def plot_training_curves(rows: list[dict], path: Path) -> Path:
    """Write a 2 x 3 PNG of the main curves against env steps; atomic replace."""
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
        "PPO": ["approx_kl", "clip_fraction", "explained_variance"],
    }
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    for ax, (title, keys) in zip(axes.flat, panels.items(), strict=True):
        for k in keys:
            ax.plot(x, [r.get(k, math.nan) for r in rows], label=k.split("/")[-1])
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

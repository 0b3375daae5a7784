"""Balance trace: where in a skill a policy starts to lose its balance, before it falls.

``skill_survival.py`` says where in a clip a start fails, which is where a failure check
trips (root height, keypoints, tilt), often a second after the robot has lost its balance.
This one plays K starts spread over a skill's first seconds with the deterministic policy
(no scheduler, as ``skill_survival.py``) and records, every control step, how far the robot
is from the reference: the root's roll and pitch (ZYX Euler angles, robot minus reference,
deg), the centre of mass and each foot's sideways offset in the reference's heading frame
(forward, left; m), each foot's height and the root's (m). It prints the means over the
starts that fell and over those that played the clip to its end, every ``--every`` seconds
of clip time, and with ``--plot`` draws every start's trace. It also lists each start's
clip time and whether it fell: on session 37's kick, v95 completed 1 of 21 starts before
2.1 s (the lift-off is at 1.9 s) and 3 of the 4 from there. Session 35 found with it that
the default policy (v77) completes the kick with its kicking foot on the floor.

    python benchmarks/balance_trace.py --policy policies/default/checkpoint.pt --skill kick
    python benchmarks/balance_trace.py --policy P --skill kick --plot /tmp/kick.png --json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import env_cfg_from_checkpoint
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy
from switch_app.reference.frame import FrameTable, keypoint_names
from switch_app.reference.players import TrajectoryPlayer
from switch_app.robot import g1
from switch_app.sim.env import TerminationCfg, TrackingEnv
from switch_app.sim.state import vec_to_local

FIELDS = (
    "roll_deg",
    "pitch_deg",
    "com_fwd_m",
    "com_left_m",
    "lfoot_left_m",
    "rfoot_left_m",
    "lfoot_z_m",
    "rfoot_z_m",
    "root_z_m",
)
"""Recorded per step: robot minus reference (feet: the robot config's ``feet``, left, right)."""


def roll_pitch(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the ZYX Euler roll and pitch (rad) of (N, 4) wxyz quaternions."""
    w, x, y, z = q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def trace(policy: Policy, lib_name: str, skill: str, starts: int, first_s: float) -> dict:
    """Roll out ``starts`` starts of ``skill``; return per-start traces and outcomes.

    Returns {dt, begin_s (K,), fell (K,), steps (K,), clip_s (K, T), FIELDS...: (K, T)}; a
    start's entries after it ended are NaN.
    """
    lib = load_library(lib_name)
    if skill not in lib.skill_names:
        raise SystemExit(f"library '{lib_name}' has no skill '{skill}' (has {lib.skill_names})")
    table = FrameTable(lib)
    s = lib.skill_names.index(skill)
    clip = lib.clips[s]
    n = int(table.skill_len[s])
    last = min(max(n - 50, 0), int(round(first_s * clip.fps)))
    begin = np.linspace(0, last, starts).astype(int)
    player = TrajectoryPlayer.from_starts(table, s, begin)
    cfg = replace(
        env_cfg_from_checkpoint(policy.config),
        num_envs=starts,
        seed=0,
        max_episode_s=clip.duration + 1.0,
        termination=TerminationCfg(anchor_tilt_threshold=1.0),
    )
    env = TrackingEnv(cfg, player)
    obs = env.reset_all()
    alive = np.ones(starts, bool)
    fell = np.zeros(starts, bool)
    steps = np.zeros(starts, int)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("clip_s", *FIELDS)}
    feet = [keypoint_names().index(f) for f in g1.robot_cfg().feet]
    while alive.any():
        ref = env.source.current()
        obs, _, done, ex = env.step(policy.act(obs))
        st = env.robot_state()
        steps += alive
        r, p = roll_pitch(st.root_quat_w)
        rr, rp = roll_pitch(ref.root_quat_w)
        # Robot minus reference, in the reference's heading frame (x forward, y left).
        com_d = vec_to_local((st.com_pos_w - ref.com_pos_w)[:, None], ref.root_quat_w)[:, 0]
        foot_d = vec_to_local(st.body_pos_w[:, feet] - ref.body_pos_w[:, feet], ref.root_quat_w)
        vals = {
            "clip_s": (begin + steps) * cfg.dt,
            "roll_deg": np.degrees(np.angle(np.exp(1j * (r - rr)))),
            "pitch_deg": np.degrees(p - rp),
            "com_fwd_m": com_d[:, 0],
            "com_left_m": com_d[:, 1],
            "lfoot_left_m": foot_d[:, 0, 1],
            "rfoot_left_m": foot_d[:, 1, 1],
            "lfoot_z_m": foot_d[:, 0, 2],
            "rfoot_z_m": foot_d[:, 1, 2],
            "root_z_m": st.root_pos_w[:, 2] - ref.root_pos_w[:, 2],
        }
        for k, v in vals.items():
            rows[k].append(np.where(alive, v, np.nan))
        fell |= alive & done & ~ex["time_outs"]
        alive &= ~done
    env.close()
    out = {k: np.stack(v, axis=1) for k, v in rows.items()}
    return {"dt": cfg.dt, "begin_s": begin * cfg.dt, "fell": fell, "steps": steps, **out}


def summary(tr: dict, every: float) -> list[dict]:
    """Return, every ``every`` s of clip time, the mean of each field over fallen / kept starts."""
    t_all = tr["clip_s"]
    out = []
    for t in np.arange(0.0, np.nanmax(t_all) + 1e-9, every):
        at = np.abs(t_all - t) < 0.5 * tr["dt"] + 1e-9  # (K, T): the step at clip time t
        row: dict = {"clip_s": round(float(t), 3)}
        for group, mask in (("fell", tr["fell"]), ("kept", ~tr["fell"])):
            sel = at & mask[:, None]
            row[group] = {"n": int(sel.any(axis=1).sum())}
            if sel.any():
                row[group].update({k: round(float(tr[k][sel].mean()), 4) for k in FIELDS})
        out.append(row)
    return out


def plot(tr: dict, path: Path, title: str) -> None:
    """Draw every start's trace (red: fell, blue: kept) against clip time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(FIELDS), 1, figsize=(8, 2.0 * len(FIELDS)), sharex=True)
    for ax, k in zip(axes, FIELDS, strict=True):
        for i in range(len(tr["fell"])):
            ax.plot(
                tr["clip_s"][i],
                tr[k][i],
                color="tab:red" if tr["fell"][i] else "tab:blue",
                lw=0.8,
                alpha=0.7,
            )
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(k.replace("_", " "))
    axes[-1].set_xlabel("clip time (s)")
    axes[0].set_title(f"{title}: robot minus reference (red fell, blue kept)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True, help="checkpoint.pt")
    ap.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    ap.add_argument("--skill", default="kick", help="skill to play (default: kick)")
    ap.add_argument("--starts", type=int, default=16, help="start frames (default: 16)")
    ap.add_argument(
        "--first-s", type=float, default=2.0, help="spread starts over the clip's first s"
    )
    ap.add_argument("--every", type=float, default=0.2, help="printed rows every s of clip")
    ap.add_argument("--plot", type=Path, help="write a PNG of every start's trace here")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    a = ap.parse_args()
    policy = Policy.load(a.policy)
    motions = a.motions or policy.trained_motions()
    tr = trace(policy, motions, a.skill, a.starts, a.first_s)
    rows = summary(tr, a.every)
    if a.plot:
        plot(tr, a.plot, f"{a.policy.name} {a.skill}")
    if a.json:
        res = {
            "skill": a.skill,
            "motions": motions,
            "starts": a.starts,
            "fell": int(tr["fell"].sum()),
            # Each start's clip time and whether it fell: where in the skill a start has to
            # begin for the policy to complete it.
            "by_start": [
                [round(float(b), 3), bool(f)]
                for b, f in zip(tr["begin_s"], tr["fell"], strict=True)
            ],
            "rows": rows,
        }
        print(json.dumps(res, indent=2))
        return
    print(f"{a.skill} on {motions}: {int(tr['fell'].sum())} of {a.starts} starts fell")
    marks = (f"{b:.2f}{'x' if f else '.'}" for b, f in zip(tr["begin_s"], tr["fell"], strict=True))
    print("starts (clip s; x fell, . completed): " + " ".join(marks))
    print(f"{'clip s':>6} {'group':>5} {'n':>3} " + " ".join(f"{k:>10}" for k in FIELDS))
    for row in rows:
        for g in ("fell", "kept"):
            if len(row[g]) > 1:
                vals = " ".join(f"{row[g][k]:>+10.3f}" for k in FIELDS)
                print(f"{row['clip_s']:>6.1f} {g:>5} {row[g]['n']:>3} {vals}")


if __name__ == "__main__":
    main()

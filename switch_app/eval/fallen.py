"""Collect fallen states from the real runtime: push, fall, damp, recovery entry (layer: eval).

Each episode plays a standing skill from a random frame, pushes the torso once (500 N for
0.2 s, random horizontal direction) and runs on with the online scheduler. Every time the
scheduler starts a recovery (after the e-stop's damping, with the robot at rest) the robot
state it planned from is kept, in the planar frame of the reference root it laid on the robot
(``sim.fallen``). Later e-stops of a failed get-up count as well: those are states the
scheduler hands the policy too. Episodes end after ``per_episode`` recoveries or
``horizon_s``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from switch_app.sim.fallen import FallenStates, reference_pose, to_reference_frame

STANDING = ("stand", "walk", "kick", "kungfu", "dance")
"""Skills a push knocks the robot off (built-in names; others in the library are skipped)."""


@dataclass(frozen=True)
class FallenCollectCfg:
    """How fallen states are collected."""

    count: int = 300
    """States to collect."""
    force: float = 500.0
    """Push force, N (horizontal, random direction)."""
    duration: float = 0.2
    """Push duration, s."""
    push_at: tuple[float, float] = (0.3, 1.5)
    """Range of the push time after the start, s."""
    horizon_s: float = 15.0
    """Longest an episode runs after its push, s."""
    per_episode: int = 3
    """Recovery entries kept per episode at most."""
    skills: tuple[str, ...] = STANDING
    """Skills the episodes start on (those in the library)."""
    seed: int = 0
    """Seed of start skills, frames, push times and directions."""


def collect_fallen_states(
    runtime, cfg: FallenCollectCfg, progress: Callable[[int], None] | None = None
) -> FallenStates:
    """Run push episodes on ``runtime`` until ``cfg.count`` recovery entries are collected.

    ``progress(n)`` is called with the number of new states after each episode.
    """
    from switch_app.eval.runtime import Push

    rng = np.random.default_rng(cfg.seed)
    names = [s for s in cfg.skills if s in runtime.library.skill_names]
    if not names:
        raise ValueError(f"none of the skills {cfg.skills} is in the library")
    qpos, qvel, landed_from, episodes = [], [], [], 0
    dt = runtime.env.cfg.dt
    while len(qpos) < cfg.count:
        episodes += 1
        skill = names[int(rng.integers(len(names)))]
        n_frames = runtime.library[skill].num_frames
        prev = runtime.start_at(skill, int(rng.integers(0, max(1, int(0.8 * n_frames)))))
        t_push, th = rng.uniform(*cfg.push_at), rng.uniform(0.0, 2.0 * np.pi)
        force = (cfg.force * np.cos(th), cfg.force * np.sin(th), 0.0)
        pushed, got = False, 0
        for _ in range(int(np.ceil((cfg.push_at[1] + cfg.horizon_s) / dt))):
            if not pushed and runtime.t >= t_push:
                runtime.submit(Push(force, cfg.duration))
                pushed = True
            snap = runtime.tick()
            if any(e["type"] == "recovery_started" for e in snap["events"]):
                ref = runtime.scheduler.current()
                xy, yaw = reference_pose(ref.root_pos_w[0], ref.root_quat_w[0])
                # The scheduler planned from the state before this tick's step: prev's.
                rq, rv = to_reference_frame(prev["qpos"], prev["qvel"], xy, yaw)
                qpos.append(rq)
                qvel.append(rv)
                landed_from.append(skill)
                got += 1
                if got >= cfg.per_episode or len(qpos) >= cfg.count:
                    break
            prev = snap
        if progress is not None:
            progress(got)
    meta = {
        "episodes": episodes,
        "force": cfg.force,
        "duration": cfg.duration,
        "push_at": list(cfg.push_at),
        "seed": cfg.seed,
        "skills": {s: landed_from.count(s) for s in names},
    }
    return FallenStates(np.array(qpos), np.array(qvel), meta)

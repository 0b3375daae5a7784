"""Per-skill survival: which built-in skills a policy (or the zero action) can track alone.

For every skill, K envs start at frames spread evenly over the clip and play it to its end with
the deterministic policy (no scheduler, no switching; failure: mean keypoint error 0.5 m, root
height 0.3 m off, or the torso tilted 60 deg from the reference's, as in training). It
prints, per skill: the share of starts that reach the clip's end, the mean time survived, and
the mean root-relative body position error and joint error while alive, how far the root
runs under the reference's where that stands or squats (median and 90th percentile over the
alive frames whose reference root is above 0.3 m), and where in the clip (quartiles) and why
the failed starts fell, and how the feet follow the reference's swings: of the steps where a
reference foot is in the air, the share on which the robot's foot is off the floor too
("swing air"; a swing under way at a start is left out) and how much lower it is on
average ("swing dz"), and how far apart sideways the feet stand where the completed starts
end ("end gap", robot / reference: v107 got up with its feet 0.12-0.17 m apart, the
reference's 0.24, and its kick then fell from that stance). A policy can complete a
skill without doing it: the default policy of session 31 (v77) keeps its kicking foot on
the floor and shuffles through walk, which neither completion nor the keypoint error shows.
Use it to find the skill that needs a simpler motion or more training before reading
Table I numbers.

    python benchmarks/skill_survival.py --policy policies/default/checkpoint.pt
    python benchmarks/skill_survival.py --zero-action      # PD + balance prior only
    # get_up from a fallen pose: starts in its first second, limbs scattered as after a fall
    python benchmarks/skill_survival.py --policy ... --skills get_up --first-s 1 --lying-std 0.2
    # get_up from real falls (``switch fallen``; use a file the policy did not train on)
    python benchmarks/skill_survival.py --policy ... --skills get_up --first-s 1 \
        --fallen-states /tmp/heldout.npz
    # ... entered past its lying hold, as the scheduler enters it after a push (frames 100-130)
    python benchmarks/skill_survival.py --policy ... --skills get_up --from-s 2 --first-s 2.6 \
        --fallen-states robots/g1/fallen_states.npz --fallen-max-tilt-gap 1.0 --align-long-axis
    # kick from a narrowed stance, as a robot that got up stands (feet 0.12-0.18 m apart)
    python benchmarks/skill_survival.py --policy ... --skills kick --first-s 1 \
        --stance-roll -0.12 -0.06
    # how much of a score change is noise: the same policy with Gaussian noise on its weights
    python benchmarks/skill_survival.py --policy ... --weight-noise 4e-4 --noise-seed 1 ...
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import env_cfg_from_checkpoint
from switch_app.eval.trials import landing
from switch_app.motion.manifest import BUILTIN, load_library
from switch_app.policy.policy import Policy
from switch_app.reference.frame import FrameTable, keypoint_names
from switch_app.reference.players import TrajectoryPlayer
from switch_app.robot import g1
from switch_app.sim.env import StanceStartCfg, TerminationCfg, TrackingEnv
from switch_app.sim.state import to_local
from switch_app.train.config import PRESETS

TRAIN_LYING = PRESETS["switch"]().env.lying_start
"""Lying-start perturbation of the training preset (tilt, lift, settle time)."""


def survival(
    lib_name: str,
    policy: Policy | None,
    config: dict | None,
    starts: int,
    skills: tuple[str, ...] = (),
    first_s: float | None = None,
    lying_std: float = 0.0,
    anchor_tilt: float | None = 1.0,
    fallen_states: Path | None = None,
    fallen_max_tilt_gap: float | None = None,
    align_long_axis: bool = False,
    from_s: float = 0.0,
    stance_roll: tuple[float, float] | None = None,
) -> dict:
    """Return {skill: {completed, survived_s, to_play_s, mpbpe, mpjpe, root_low_m, fail_clip_s,
    fail_reasons, by_landing}}; ``root_low_m`` is (median, p90) of reference minus robot root
    height.

    K starts per skill; ``fail_clip_s`` is where in the clip each failed start fell;
    ``by_landing`` counts completed and all starts lying on the back, side or front.

    ``first_s`` limits the starts to a clip's first seconds and ``from_s`` keeps them after
    its first ``from_s`` seconds (the scheduler enters get_up from a fall at frames 100-130,
    past its lying hold, where ``first_s`` alone spreads most starts over the hold).
    ``lying_std`` > 0 scatters the joints of starts that lie on the ground
    (``LyingStartCfg``, as in training) with a fixed seed, so the same starts are drawn for
    every policy. ``anchor_tilt`` is the torso-tilt failure of training
    (``TerminationCfg.anchor_tilt_threshold``): without it a robot that sits while its
    reference lies (or the reverse) counts as tracking.
    ``fallen_states`` starts every lying start from one of the file's states instead, with
    ``fallen_max_tilt_gap`` only from those tilted like the start's reference (training's
    ``LyingStartCfg.fallen_max_tilt_gap``: face-down states on a face-down skill), and with
    ``align_long_axis`` turned along the reference's long axis (``LyingStartCfg``).
    ``stance_roll`` (lo, hi) rolls each leg of every double-support start by a draw from that
    range, rad (``StanceStartCfg``; negative brings the feet together), with a fixed seed.
    """
    lib = load_library(lib_name)
    table = FrameTable(lib)
    feet = [keypoint_names().index(f) for f in g1.robot_cfg().feet]  # left, right
    out = {}
    for s, clip in enumerate(lib.clips):
        if skills and clip.name not in skills:
            continue
        n = int(table.skill_len[s])
        last = max(n - 50, 0)  # leave >= 1 s to play
        if first_s is not None:
            last = min(last, int(round(first_s * clip.fps)))
        lo = int(round(from_s * clip.fps))
        if lo > last:
            raise ValueError(
                f"--from-s {from_s}: {clip.name} has its last start at {last / clip.fps:.2f} s"
            )
        begin = np.linspace(lo, last, starts).astype(int)
        player = TrajectoryPlayer.from_starts(table, s, begin)  # env i starts on begin[i]
        # Play to the clip's end: the env's 10 s episode cap would count an early start of a
        # longer clip (walk, dance, lie_down, get_up) as completed when it times out.
        cfg = replace(
            env_cfg_from_checkpoint(config),
            num_envs=starts,
            seed=0,
            max_episode_s=clip.duration + 1.0,
            termination=TerminationCfg(anchor_tilt_threshold=anchor_tilt),
        )
        if lying_std > 0:  # the training preset's perturbation, with this joint spread
            cfg = replace(cfg, lying_start=replace(TRAIN_LYING, joint_std=lying_std))
        if fallen_states is not None:
            lying = replace(
                TRAIN_LYING,
                fallen_states=str(fallen_states.resolve()),
                fallen_prob=1,
                fallen_max_tilt_gap=fallen_max_tilt_gap,
                align_long_axis=align_long_axis,
            )
            cfg = replace(cfg, lying_start=lying)
        if stance_roll is not None:
            cfg = replace(cfg, stance_start=StanceStartCfg(prob=1.0, roll=stance_roll))
        env = TrackingEnv(cfg, player)
        obs = env.reset_all()
        start = env.robot_state()
        # How each start lies (back / side / front, as push trials classify landings); only
        # starts on the ground count (root under 0.3 m), e.g. those from fallen states.
        landed = np.array([landing(q) for q in start.root_quat_w])
        on_floor = start.root_pos_w[:, 2] < 0.3
        alive = np.ones(starts, bool)
        steps = np.zeros(starts, int)
        errs = np.zeros(starts)
        joint_errs = np.zeros(starts)
        low: list[np.ndarray] = []
        fell = np.zeros(starts, bool)
        reasons: dict[str, int] = {}
        swing = [0, 0, 0.0]  # reference-swing foot steps, of them robot foot in the air, sum dz
        # A swing under way at the start is left out, as in switch eval (metrics.begun_swings):
        # the start puts the robot's foot in the air with the reference's. A foot's swings
        # count once its reference foot has been down since the start.
        begun = np.zeros((starts, len(feet)), bool)
        gap = np.full((starts, 2), np.nan)  # (robot, reference) foot gap at each start's end
        while alive.any():
            act = policy.act(obs) if policy is not None else np.zeros((starts, 29))
            ref = env.source.current()  # this step's targets
            ref_z = ref.root_pos_w[:, 2].copy()
            ref_feet_z = ref.body_pos_w[:, feet, 2].copy()
            ref_down = ref.contact.astype(bool)
            begun |= ref_down
            ref_air = ~ref_down & alive[:, None] & begun
            obs, _, done, ex = env.step(act)
            st = env.robot_state()
            swing[0] += int(ref_air.sum())
            swing[1] += int((ref_air & ~st.foot_contact.astype(bool)).sum())
            swing[2] += float((st.body_pos_w[:, feet, 2] - ref_feet_z)[ref_air].sum())
            raised = alive & (ref_z > cfg.termination.sink_min_ref_height)
            low.append((ref_z - st.root_pos_w[:, 2])[raised])
            errs += ex["errors"]["mpbpe"] * alive
            joint_errs += ex["errors"]["mpjpe"] * alive
            steps += alive
            now = alive & done & ~ex["time_outs"]
            for name, hit in ex["reasons"].items():
                reasons[name] = reasons.get(name, 0) + int((now & np.asarray(hit, bool)).sum())
            fell |= now
            ends = alive & done & ex["time_outs"]  # the feet where a completed start stands
            if ends.any():
                gap[ends] = np.stack([_foot_gap(st, feet), _foot_gap(ref, feet)], 1)[ends]
            alive &= ~done
        out[clip.name] = {
            "completed": float(1.0 - fell.mean()),
            "survived_s": float(steps.mean() * cfg.dt),
            "to_play_s": float((n - 1 - begin).mean() * cfg.dt),
            "mpbpe": float((errs / np.maximum(steps, 1)).mean()),
            "mpjpe": float((joint_errs / np.maximum(steps, 1)).mean()),
            "root_low_m": _median_p90(np.concatenate(low)),
            # Where in the clip the failed starts fell (s from the clip's start), and why.
            "fail_clip_s": sorted(((begin + steps)[fell] * cfg.dt).round(2).tolist()),
            "fail_reasons": {k: v for k, v in reasons.items() if v},
            # Steps where a reference foot is in the air (its swing): the share of them the
            # robot's foot is off the floor too, and how much lower it is on average (m).
            # A policy that shuffles or keeps a kicking foot down survives but scores low.
            "swing_steps": swing[0],
            "swing_air": swing[1] / swing[0] if swing[0] else None,
            "swing_dz_m": swing[2] / swing[0] if swing[0] else None,
            # Sideways distance between the feet where completed starts end (robot, ref), m:
            # a robot that gets up with its feet together kicks from that stance.
            "end_gap_m": _mean_pair(gap),
            # Lying starts by how they lie: [completed, starts].
            "by_landing": {
                side: [int((m & ~fell).sum()), int(m.sum())]
                for side in ("back", "side", "front")
                if (m := on_floor & (landed == side)).any()
            },
        }
        env.close()
    return out


def _foot_gap(state, feet: list[int]) -> np.ndarray:
    """(N,) left minus right foot position along the root's heading-frame y, m."""
    local = to_local(state.body_pos_w[:, feet], state.root_pos_w, state.root_quat_w)
    return local[:, 0, 1] - local[:, 1, 1]


def _mean_pair(gap: np.ndarray) -> list[float] | None:
    done = ~np.isnan(gap[:, 0])
    return gap[done].mean(0).round(3).tolist() if done.any() else None


def _median_p90(x: np.ndarray) -> list[float] | None:
    return np.percentile(x, [50, 90]).round(3).tolist() if len(x) else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, help="checkpoint.pt (omit with --zero-action)")
    ap.add_argument("--zero-action", action="store_true", help="PD + balance prior, no policy")
    ap.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    ap.add_argument("--starts", type=int, default=16, help="start frames per skill")
    ap.add_argument("--skills", default="", help="comma-separated skills (default: all)")
    ap.add_argument("--first-s", type=float, help="start only within each clip's first seconds")
    ap.add_argument(
        "--from-s", type=float, default=0.0, help="start only after each clip's first seconds"
    )
    ap.add_argument(
        "--lying-std", type=float, default=0.0, help="scatter lying starts' joints (rad std)"
    )
    ap.add_argument(
        "--anchor-tilt",
        type=float,
        default=1.0,
        help="torso-tilt failure threshold as in training (|g - g_ref|; 0 = off)",
    )
    ap.add_argument(
        "--fallen-states", type=Path, help="start lying starts from this `switch fallen` file"
    )
    ap.add_argument(
        "--fallen-max-tilt-gap",
        type=float,
        help="with --fallen-states: only states tilted like the start's reference (|g - g_ref|)",
    )
    ap.add_argument(
        "--align-long-axis",
        action="store_true",
        help="with --fallen-states: turn each state along the reference's long axis",
    )
    ap.add_argument(
        "--stance-roll",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="roll each leg of double-support starts by U(LO, HI) rad (negative: feet closer)",
    )
    ap.add_argument(
        "--weight-noise",
        type=float,
        default=0.0,
        help="add Gaussian noise of this std to every actor weight and bias (0 = off)",
    )
    ap.add_argument("--noise-seed", type=int, default=0, help="seed of --weight-noise")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.policy is None and not a.zero_action:
        ap.error("give --policy PATH or --zero-action")
    policy, config = None, None
    if a.policy is not None:
        import torch

        policy = Policy.load(a.policy)
        config = torch.load(a.policy, map_location="cpu", weights_only=True).get("config")
        if a.weight_noise > 0:
            gen = torch.Generator().manual_seed(a.noise_seed)
            with torch.no_grad():
                for p in policy.actor.mlp.parameters():
                    p.add_(a.weight_noise * torch.randn(p.shape, generator=gen))
    skills = tuple(x for x in a.skills.split(",") if x)
    tilt = a.anchor_tilt if a.anchor_tilt > 0 else None
    res = survival(
        a.motions or (policy.trained_motions() if policy else BUILTIN),
        policy,
        config,
        a.starts,
        skills,
        a.first_s,
        a.lying_std,
        tilt,
        a.fallen_states,
        a.fallen_max_tilt_gap,
        a.align_long_axis,
        a.from_s,
        tuple(a.stance_roll) if a.stance_roll else None,
    )
    if a.json:
        print(json.dumps(res, indent=2))
        return
    head = (
        f"{'skill':<10} {'completed':>9} {'survived s':>10} {'to play s':>9} {'mpbpe m':>8}"
        f" {'mpjpe rad':>9} {'root low m':>11} {'swing air':>9} {'swing dz m':>10}"
        f" {'end gap m':>11}"
    )
    print(f"{head}  falls at clip s (quartiles), by reason")
    for name, r in res.items():
        at = np.percentile(r["fail_clip_s"], [25, 50, 75]) if r["fail_clip_s"] else []
        where = "/".join(f"{t:.1f}" for t in at) or "-"
        why = ", ".join(f"{k} {v}" for k, v in r["fail_reasons"].items())
        low = "/".join(f"{x:.3f}" for x in r["root_low_m"]) if r["root_low_m"] else "-"
        air = "-" if r["swing_air"] is None else f"{100 * r['swing_air']:.0f}%"
        dz = "-" if r["swing_dz_m"] is None else f"{r['swing_dz_m']:+.3f}"
        gap = "/".join(f"{x:.3f}" for x in r["end_gap_m"]) if r["end_gap_m"] else "-"
        print(
            f"{name:<10} {100 * r['completed']:>8.0f}% {r['survived_s']:>10.2f}"
            f" {r['to_play_s']:>9.2f} {r['mpbpe']:>8.3f} {r['mpjpe']:>9.3f} {low:>11}"
            f" {air:>9} {dz:>10} {gap:>11}  {where} {why}"
        )
        if r["by_landing"]:
            lying = ", ".join(f"{k} {c}/{n}" for k, (c, n) in r["by_landing"].items())
            print(f"{'':<10} lying starts completed: {lying}")


if __name__ == "__main__":
    main()

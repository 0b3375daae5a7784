"""Training loop: rollouts on the tracking env, rsl_rl PPO updates, curricula, logs (layer: train).

``Runner.learn`` mirrors rsl_rl's ``OnPolicyRunner.learn`` (rsl-rl-lib 5.4.2) so it reads top
to bottom: set the curricula for this iteration's progress, collect ``num_steps_per_env`` steps
from every env, compute GAE returns, run the PPO update, feed failures back to the start-frame
sampler, log a CSV row, and checkpoint every ``checkpoint_every_s`` of wall time. The PPO math
itself is rsl_rl's (``PPO.update``/``compute_returns``, GAE commented inline there); here we
only add the diagnostics it does not return (KL, clip fraction, explained variance).

Files under ``out_dir``: ``train_state.pt`` (resume; git-ignored), ``checkpoint.pt`` (shipped
policy), ``config.json``, ``metadata.json``, ``train_log.csv``, ``training_curve.png``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules import GaussianDistribution
from tqdm import tqdm

from switch_app.motion.library import MotionLibrary
from switch_app.policy.policy import SCHEDULER_KEY
from switch_app.reference.frame import FrameTable
from switch_app.reference.players import TrajectoryPlayer
from switch_app.sim.env import TrackingEnv
from switch_app.train import checkpoint as ckpt_io
from switch_app.train.config import PpoCfg, TrainConfig, to_primitive
from switch_app.train.curriculum import curriculum_values
from switch_app.train.logs import (
    SKILL_FALLS_PREFIX,
    append_row,
    plot_training_curves,
    truncate_log,
)
from switch_app.train.sampling import AdaptiveTrajectorySampler
from switch_app.train.vecenv import TrackingVecEnv, mirror_augment

TRAIN_STATE, POLICY_FILE, LOG_FILE, CURVE_FILE = (
    "train_state.pt",
    "checkpoint.pt",
    "train_log.csv",
    "training_curve.png",
)
RESUME_FIELDS = ("obs_layout", "action", "obs_dim", "robot_hash", "library_hash", "graph_hash")
"""Metadata that must match for ``--resume`` (a policy load checks all but the library)."""
WARM_START_FIELDS = ("obs_layout", "action", "obs_dim", "robot_hash")
"""Metadata that must match for ``--init-from``: same robot and interfaces, any motions."""


def rsl_rl_cfg(ppo: PpoCfg) -> dict:
    """Translate PpoCfg into the dict ``PPO.construct_algorithm`` expects (classes, not names)."""
    net = {"activation": ppo.activation, "obs_normalization": ppo.obs_normalization}
    return {
        "algorithm": {
            "class_name": PPO,
            "num_learning_epochs": ppo.num_learning_epochs,
            "num_mini_batches": ppo.num_mini_batches,
            "clip_param": ppo.clip_param,
            "gamma": ppo.gamma,
            "lam": ppo.lam,
            "value_loss_coef": ppo.value_loss_coef,
            "entropy_coef": ppo.entropy_coef,
            "learning_rate": ppo.learning_rate,
            "max_grad_norm": ppo.max_grad_norm,
            "schedule": ppo.schedule,
            "desired_kl": ppo.desired_kl,
            "rnd_cfg": None,
            "symmetry_cfg": _symmetry_cfg(ppo),
        },
        "actor": {
            "class_name": MLPModel,
            "hidden_dims": list(ppo.actor_hidden_dims),
            **net,
            "distribution_cfg": {"class_name": GaussianDistribution, "init_std": ppo.init_std},
        },
        "critic": {"class_name": MLPModel, "hidden_dims": list(ppo.critic_hidden_dims), **net},
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "num_steps_per_env": ppo.num_steps_per_env,
        "multi_gpu": None,
    }


def _symmetry_cfg(ppo: PpoCfg) -> dict | None:
    if not (ppo.symmetry_augmentation or ppo.mirror_loss_coef > 0):
        return None
    return {
        "data_augmentation_func": mirror_augment,
        "use_data_augmentation": ppo.symmetry_augmentation,
        "use_mirror_loss": ppo.mirror_loss_coef > 0,
        "mirror_loss_coeff": ppo.mirror_loss_coef,
    }


class Runner:
    """Owns one training run: sampler, env, PPO, curricula, logs and checkpoints."""

    def __init__(
        self,
        cfg: TrainConfig,
        library: MotionLibrary,
        edges: np.ndarray,
        out_dir: Path,
        graph_hash: str = "",
        edge_usage: np.ndarray | None = None,
    ):
        """Build the run; ``edges`` is (E, 5) ``p, i, q, j, n_buffer`` (ignored without SG).

        ``graph_hash`` identifies the edges (``sampling.edges_hash``: their content, so a
        change of deployment-only graph costs keeps a run resumable). ``edge_usage`` (E,)
        weighs ``cfg.sampling.path_ratio`` of the edge draws (``graph.path_usage``).
        """
        cfg = replace(cfg, env=replace(cfg.env, seed=cfg.seed))
        _check_motion_rate(library, cfg.env.dt)
        torch.manual_seed(cfg.seed)
        self.cfg, self.out_dir = cfg, Path(out_dir)
        self.iteration, self.env_steps = 0, 0
        table = FrameTable(library)
        sg = cfg.ablation.skill_graph
        self.sampler = AdaptiveTrajectorySampler(
            table,
            edges if sg else np.zeros((0, 5), np.int64),
            cfg.sampling,
            cfg.env.dt,
            buffers=cfg.ablation.buffers,
            usage=edge_usage if sg else None,
        )
        self.curriculum = self._apply_curriculum(env=None)
        self.player = TrajectoryPlayer(table, self.sampler, cfg.env.num_envs, seed=cfg.seed)
        self.env = TrackingVecEnv(TrackingEnv(cfg.env, self.player), cfg.device)
        self._apply_curriculum(self.env)
        with contextlib.redirect_stdout(io.StringIO()):  # construct_algorithm prints the nets
            self.alg = PPO.construct_algorithm(
                self.env.get_observations(), self.env, rsl_rl_cfg(cfg.ppo), cfg.device
            )
        for model in (self.alg.actor, self.alg.critic):
            norm = getattr(model, "obs_normalizer", None)
            if norm is not None and hasattr(norm, "until"):
                norm.until = cfg.ppo.normalizer_samples  # rsl_rl stops updating past this count
        self.metadata = self._metadata(library, graph_hash)
        self.history: list[dict] = []
        self._table = table
        self._skill_steps = np.zeros(len(library.skill_names))
        """Env steps whose reference showed each skill, this iteration."""
        self._skill_fails = np.zeros(len(library.skill_names))
        """Failed episodes by the skill their reference showed when they failed."""
        self.anchor: dict[str, torch.Tensor] | None = None
        """The warm start's actor parameters when ``anchor_decay`` > 0 (see :meth:`init_from`)."""

    def _metadata(self, library: MotionLibrary, graph_hash: str) -> dict:
        env = self.env.env
        return {
            "obs_layout": ckpt_io.plain(env.obs_layout()),
            "obs_dim": int(self.env.get_observations()["actor"].shape[1]),
            "action": {
                "dim": env.num_actions,
                "joint_names": list(env.robot_cfg.joint_names),
                "action_scale": env.action_scale.tolist(),
                "default_joint_pos": env.default_joint_pos.tolist(),
                "mode": env.cfg.action_mode,
                "dt": env.cfg.dt,
            },
            "pd": {  # deployment needs the gains the policy was trained with (BeyondMimic)
                "kp": env.robot_cfg.kp.tolist(),
                "kd": env.robot_cfg.kd.tolist(),
                "effort_limit": env.robot_cfg.effort_limit.tolist(),
                "balance_prior": to_primitive(env.cfg.balance_prior),
            },
            "robot_hash": ckpt_io.robot_cfg_hash(env.robot_cfg),
            "library_hash": library.content_hash(),
            "graph_hash": graph_hash,
            "library_name": library.name,
            "skill_names": list(library.skill_names),
            "ablation": to_primitive(self.cfg.ablation),
        }

    # --- curricula -----------------------------------------------------------------------------
    @property
    def progress(self) -> float:
        """Share of the step budget done, in [0, 1]."""
        return min(1.0, self.env_steps / max(1, self.cfg.total_steps))

    def _apply_curriculum(self, env: TrackingVecEnv | None) -> dict[str, float]:
        """Set this progress's curriculum values on the sampler and (when given) the env."""
        a = self.cfg.ablation
        values = curriculum_values(self.cfg.curriculum, self.progress, a.curricula, a.skill_graph)
        self.sampler.aug_prob = values["aug_prob"]
        if env is not None:
            env.env.penalty_scale = values["penalty_scale"]
            env.env.termination_threshold = values["termination_threshold"]
            env.curriculum = values
        return values

    # --- the loop --------------------------------------------------------------------------------
    def learn(self, stop_at: int | None = None) -> dict:
        """Train until ``total_steps``; return a summary (last row, files written).

        ``stop_at`` ends this call after that many env steps in all (for equal-budget probes
        and slices of a long run); the curricula still span ``total_steps``, so a run stopped
        there and resumed is the same run.
        """
        cfg, alg, env = self.cfg, self.alg, self.env
        if cfg.anchor_decay > 0 and self.anchor is None:
            raise ValueError(
                "train.anchor_decay > 0 needs weights to pull to: --init-from a checkpoint, or "
                "--resume a run that was started so"
            )
        batch = env.num_envs * cfg.ppo.num_steps_per_env
        num_iterations = math.ceil(cfg.total_steps / batch)
        if stop_at is not None:
            num_iterations = min(num_iterations, math.ceil(stop_at / batch))
        self._write_config()
        obs = env.get_observations()
        alg.train_mode()
        bar = tqdm(
            total=num_iterations * batch,
            initial=self.env_steps,
            unit="step",
            unit_scale=True,
            disable=not cfg.progress_bar,
            dynamic_ncols=True,
        )
        last_save = time.monotonic()
        try:
            self._loop(obs, num_iterations, batch, bar, last_save)
        except KeyboardInterrupt:  # SIGINT, or SIGTERM via the CLI: save what we have
            print("\nswitch train: interrupted; saving the checkpoints", file=sys.stderr)
        bar.close()
        files = self.save(final=True)
        last = self.history[-1] if self.history else {}
        return {
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "last": last,
            "files": files,
        }

    def _loop(self, obs, num_iterations: int, batch: int, bar, last_save: float) -> None:
        """Run PPO iterations until the budget; checkpoint every ``checkpoint_every_s``."""
        cfg, alg, env = self.cfg, self.alg, self.env
        while self.iteration < num_iterations:
            self.curriculum = self._apply_curriculum(env)
            start = time.perf_counter()
            obs, stats = self._collect(obs)
            collect_s = time.perf_counter() - start
            start = time.perf_counter()
            ev = explained_variance(alg.storage)  # before the update: the rollout's critic
            losses = self._update(actor_frozen=self.env_steps < cfg.critic_warmup_steps)
            shift = policy_shift(alg)
            update_s = time.perf_counter() - start
            self.sampler.update()
            self.iteration += 1
            self.env_steps += batch
            row = self._row(stats, losses, shift, ev, collect_s, update_s)
            self._log(row)
            bar.update(batch)
            bar.set_postfix(ret=f"{row['episode_return']:.2f}", mpbpe=f"{row['error/mpbpe']:.3f}")
            if time.monotonic() - last_save > cfg.checkpoint_every_s:
                self.save()
                last_save = time.monotonic()

    def _update(self, actor_frozen: bool) -> dict:
        """Run rsl_rl's PPO update; with ``actor_frozen`` only the critic's weights move."""
        alg = self.alg
        if not actor_frozen:
            losses = alg.update()
            if self.anchor is not None:
                losses["anchor_distance"] = self._anchor_step()
            return losses
        actor, schedule = alg.get_policy(), alg.schedule
        actor.requires_grad_(False)  # no gradient: Adam skips the actor's weights
        alg.schedule = "fixed"  # KL is 0 here, and the adaptive rate would climb to its cap
        try:
            return alg.update()
        finally:
            actor.requires_grad_(True)
            alg.schedule = schedule

    def _anchor_step(self) -> float:
        """Move the actor's weights ``anchor_decay`` of the way back to the warm start's.

        An anchor entry that is NaN holds no weight back (``widen_inputs``: a new input).

        Returns the L2 distance of the actor's weights from the warm start's afterwards.
        """
        decay, sq = self.cfg.anchor_decay, 0.0
        with torch.no_grad():
            for name, p in self.alg.get_policy().named_parameters():
                a = self.anchor[name]
                free = a.isnan()  # inputs added after the warm start (``widen_inputs``)
                a = torch.where(free, p, a)
                p.lerp_(a, decay)
                sq += float(((p - a) ** 2).sum())
        return math.sqrt(sq)

    def _collect(self, obs):
        """Roll out ``num_steps_per_env`` steps, then compute the GAE returns (rsl_rl)."""
        alg, env = self.alg, self.env
        stats = RolloutStats(env.num_envs)
        with torch.inference_mode():
            for _ in range(self.cfg.ppo.num_steps_per_env):
                frames = self.player.frames[self.player.before_hop()]
                self.sampler.record_steps(frames)  # the steps this action plays, before hops
                t0 = time.perf_counter()
                actions = alg.act(obs)
                t1 = time.perf_counter()
                obs, rewards, dones, extras = env.step(actions)  # done envs come back reset
                t2 = time.perf_counter()
                alg.process_env_step(obs, rewards, dones, extras)
                stats.add(rewards, dones, extras, act_s=t1 - t0, env_s=t2 - t1)
                self._record_failures(extras["episodes"])
                skills = self._table.skill_of[self.player.frames]
                self._skill_steps += np.bincount(skills, minlength=len(self._skill_steps))
            alg.compute_returns(obs)
        return obs, stats

    def _record_failures(self, episodes: list) -> None:
        for _, failed, traj, step in episodes:
            if failed and traj is not None:
                self.sampler.record_failure(traj, step)
                frame = traj.frames[min(int(step), len(traj.frames) - 1)]
                self._skill_fails[self._table.skill_of[frame]] += 1

    def _skill_columns(self) -> dict[str, float]:
        """Failures per minute of reference time in each skill this iteration; resets them."""
        minutes = self._skill_steps * self.cfg.env.dt / 60.0
        rate = np.where(minutes > 0, self._skill_fails / np.maximum(minutes, 1e-9), np.nan)
        self._skill_steps[:], self._skill_fails[:] = 0.0, 0.0
        names = self._table.library.skill_names
        return {f"{SKILL_FALLS_PREFIX}{n}": float(r) for n, r in zip(names, rate, strict=True)}

    def _row(self, stats, losses, shift, ev, collect_s, update_s) -> dict:
        """Build one CSV row: progress, episodes, rewards, errors, curricula, PPO diagnostics."""
        steps = self.env.num_envs * self.cfg.ppo.num_steps_per_env
        row = {
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "progress": self.progress,
            **stats.summary(),
        }
        row.update({f"curriculum/{k}": v for k, v in self.curriculum.items()})
        row.update({f"loss/{k}": float(v) for k, v in losses.items()})
        row.update(shift)
        row.update(self._skill_columns())
        row["explained_variance"] = ev
        row["learning_rate"] = float(self.alg.learning_rate)
        row["action_std"] = float(self.alg.get_policy().output_std.mean())
        row.update(
            {
                "collect_s": collect_s,
                "update_s": update_s,
                "steps_per_s": steps / max(1e-9, collect_s + update_s),
            }
        )
        return row

    # --- logs ----------------------------------------------------------------------------------
    def _log(self, row: dict) -> None:
        self.history.append(row)
        path = self.out_dir / LOG_FILE
        append_row(path, row, new=not path.exists() or self.iteration == 1)
        if self.iteration % max(1, self.cfg.plot_every) == 0:
            plot_training_curves(self.history, self.out_dir / CURVE_FILE)

    def _write_config(self) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        _write_json(self.out_dir / "config.json", to_primitive(self.cfg))
        _write_json(self.out_dir / "metadata.json", self.metadata)

    # --- checkpoints ---------------------------------------------------------------------------
    def training_state(self) -> dict:
        """Return the full training checkpoint dict (see ``checkpoint`` for the format)."""
        alg = self.alg
        return {
            "format": ckpt_io.FORMAT,
            "version": ckpt_io.VERSION,
            "kind": ckpt_io.TRAINING,
            "actor": alg.get_policy().state_dict(),
            "critic": alg.critic.state_dict(),
            "optimizer": alg.optimizer.state_dict(),
            "learning_rate": float(alg.learning_rate),
            "obs_normalizer": ckpt_io.normalizer_stats(alg.get_policy()),
            **({"anchor": self.anchor} if self.anchor is not None else {}),
            "metadata": self.metadata,
            "config": to_primitive(self.cfg),
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "progress": self.progress,
            "sampler": {k: torch.from_numpy(v) for k, v in self.sampler.state_dict().items()},
            "rng": {
                "torch": torch.get_rng_state(),
                "env": ckpt_io.numpy_rng_state(self.env.env.rng),
                "player": ckpt_io.numpy_rng_state(self.player.rng),
            },
        }

    def save(self, final: bool = False) -> dict[str, str]:
        """Write ``train_state.pt`` and the shipped policy; at the end also the curve.

        The shipped ``checkpoint.pt`` is refreshed at every save, so a run that is stopped
        (a session ends) always leaves a policy to commit next to its log.
        """
        state = self.training_state()
        files = {"train_state": str(ckpt_io.save_checkpoint(self.out_dir / TRAIN_STATE, state))}
        policy = ckpt_io.policy_checkpoint(state)
        files["policy"] = str(ckpt_io.save_checkpoint(self.out_dir / POLICY_FILE, policy))
        if final:
            if self.history:
                files["curve"] = str(plot_training_curves(self.history, self.out_dir / CURVE_FILE))
            files["log"] = str(self.out_dir / LOG_FILE)
        return files

    def load(self, path: Path) -> None:
        """Resume from a training checkpoint: weights, optimiser, counters, sampler, RNG.

        Env episodes restart from fresh resets (physics state is not saved).
        """
        ckpt = ckpt_io.load_checkpoint(path, ckpt_io.TRAINING)
        ckpt_io.check_compatible(ckpt, Path(path), self.metadata, RESUME_FIELDS)
        diff = ckpt_io.first_difference(ckpt["config"], to_primitive(self.cfg), "config")
        if diff:
            print(f"note: resuming with a changed config ({diff})", file=sys.stderr)
        for key in ("init_from", SCHEDULER_KEY):  # what the run's start recorded goes on
            if key in ckpt["metadata"]:
                self.metadata[key] = ckpt["metadata"][key]
        alg = self.alg
        alg.get_policy().load_state_dict(ckpt["actor"])
        alg.critic.load_state_dict(ckpt["critic"])
        alg.optimizer.load_state_dict(ckpt["optimizer"])
        self._set_learning_rate(float(ckpt["learning_rate"]))
        if "anchor" in ckpt and self.cfg.anchor_decay > 0:
            self.anchor = {k: v.clone() for k, v in ckpt["anchor"].items()}
        self.iteration, self.env_steps = int(ckpt["iteration"]), int(ckpt["env_steps"])
        self.sampler.load_state_dict({k: v.numpy() for k, v in ckpt["sampler"].items()})
        torch.set_rng_state(ckpt["rng"]["torch"])
        ckpt_io.set_numpy_rng_state(self.env.env.rng, ckpt["rng"]["env"])
        ckpt_io.set_numpy_rng_state(self.player.rng, ckpt["rng"]["player"])
        self.history = truncate_log(self.out_dir / LOG_FILE, self.iteration)
        self.curriculum = self._apply_curriculum(self.env)
        self.env.reset()

    def _set_learning_rate(self, lr: float) -> None:
        """Set PPO's (adaptive) learning rate and the optimiser's, which rsl_rl keeps apart."""
        self.alg.learning_rate = lr
        for group in self.alg.optimizer.param_groups:
            group["lr"] = lr

    def init_from(self, path: Path) -> None:
        """Start this run from another run's weights (``--init-from``): a warm start.

        Takes the actor (with its observation normaliser and action std, unless ``warm_std``
        sets it), from a training checkpoint the critic, and (under the adaptive schedule) the
        learning rate the source ended at, which a shipped checkpoint keeps in its metadata;
        the optimiser's moments, counters, sampler and curricula start afresh.
        The motions may differ (an edited library); the robot and interfaces must match.
        The source is recorded in the metadata as ``init_from``, and the scheduler settings it
        carries (``policy.set_scheduler_settings``) are this run's too: a fine-tune of the
        shipped policy runs with the shipped settings (``set_scheduler_settings`` changes them).
        """
        ckpt = ckpt_io.load_checkpoint(path)
        ckpt_io.check_compatible(ckpt, Path(path), self.metadata, WARM_START_FIELDS)
        self.alg.get_policy().load_state_dict(ckpt["actor"])
        if self.cfg.warm_std is not None:
            self._set_action_std(self.cfg.warm_std)
        if self.cfg.anchor_decay > 0:
            actor = self.alg.get_policy()
            self.anchor = {k: p.detach().clone() for k, p in actor.named_parameters()}
        if "critic" in ckpt:
            self.alg.critic.load_state_dict(ckpt["critic"])
        meta = ckpt["metadata"]
        lr = ckpt.get("learning_rate", meta.get("learning_rate"))  # training or shipped file
        if lr is not None and self.cfg.ppo.schedule == "adaptive":
            # The adaptive LR the source ended at: a fresh start at learning_rate (1e-3) moved
            # the warm policy ~20x further per step than the source's last updates did, and
            # falls per minute of every skill rose 3-10x for the first ~0.4 M steps.
            self._set_learning_rate(float(lr))
        self.metadata["init_from"] = {
            "path": str(path),
            "env_steps": int(ckpt.get("env_steps", 0)),
            "library_hash": meta.get("library_hash", ""),
            "init_from": meta.get("init_from"),  # a chain of warm starts stays traceable
        }
        if SCHEDULER_KEY in meta:  # the settings the source runs with go on with its weights
            self.metadata[SCHEDULER_KEY] = meta[SCHEDULER_KEY]

    def _set_action_std(self, std: float) -> None:
        """Set every action dimension's std of the actor's Gaussian to ``std``."""
        dist = self.alg.get_policy().distribution
        with torch.no_grad():
            if dist.std_type == "scalar":
                dist.std_param.fill_(std)
            else:
                dist.log_std_param.fill_(math.log(std))

    def close(self) -> None:
        """Release the env."""
        self.env.close()


class RolloutStats:
    """Accumulate per-step logs and finished-episode returns over one rollout."""

    def __init__(self, num_envs: int):
        self.sums: dict[str, float] = {}
        self.steps = 0
        self.ret = np.zeros(num_envs)
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.ended = {"failed": 0, "time_out": 0}
        self.timing = {"act_s": 0.0, "env_s": 0.0}

    def add(self, rewards, dones, extras, act_s: float, env_s: float) -> None:
        """Add one step's rewards (N,), dones (N,) and extras."""
        for k, v in extras["log"].items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.steps += 1
        self.ret += rewards.cpu().numpy()
        done = dones.cpu().numpy().astype(bool)
        ids = np.flatnonzero(done)
        self.returns.extend(self.ret[ids].tolist())
        self.lengths.extend(extras["episode_length"][ids].tolist())
        self.ret[ids] = 0.0
        self.timing["act_s"] += act_s
        self.timing["env_s"] += env_s

    def summary(self) -> dict[str, float]:
        """Means over the rollout; terminations as the share of finished episodes per reason."""
        n_ep = len(self.returns)
        out = {
            "episodes": n_ep,
            "episode_return": float(np.mean(self.returns)) if n_ep else math.nan,
            "episode_length": float(np.mean(self.lengths)) if n_ep else math.nan,
        }
        n = len(self.ret)
        for key, total in self.sums.items():
            group, name = key.strip("/").split("/", 1)
            if group == "termination":
                out[f"term/{name}"] = total * n / n_ep if n_ep else 0.0
            elif group != "curriculum":
                out[f"{'rew' if group == 'reward' else group}/{name}"] = total / self.steps
        return {**out, **self.timing}


def explained_variance(storage) -> float:
    """Return 1 - Var(returns - values) / Var(returns) over the rollout (cleanrl's diagnostic)."""
    v, r = storage.values.flatten(), storage.returns.flatten()
    var = torch.var(r)
    return float("nan") if var == 0 else float(1.0 - torch.var(r - v) / var)


def policy_shift(alg: PPO) -> dict[str, float]:
    """Return KL(old || new) and the clip fraction of the updated policy on the rollout batch."""
    st, actor = alg.storage, alg.get_policy()
    obs = st.observations.flatten(0, 1)
    old = tuple(p.flatten(0, 1) for p in st.distribution_params)
    with torch.inference_mode():
        actor.distribution.update(actor.mlp(actor.get_latent(obs)))  # no sampling: keeps RNG
        log_prob = actor.get_output_log_prob(st.actions.flatten(0, 1))
        kl = actor.get_kl_divergence(old, actor.output_distribution_params).mean()
        ratio = torch.exp(log_prob - st.actions_log_prob.flatten())
        clip = ((ratio - 1.0).abs() > alg.clip_param).float().mean()
    return {"approx_kl": float(kl), "clip_fraction": float(clip)}


def _write_json(path: Path, obj: object) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    tmp.replace(path)


def _check_motion_rate(library: MotionLibrary, dt: float) -> None:
    """Refuse clips not at 1 / dt: the players advance one frame per policy step."""
    if abs(library.fps * dt - 1.0) > 1e-6:
        raise ValueError(
            f"library '{library.name}' is at {library.fps} fps but the policy runs at "
            f"{1 / dt:g} Hz; resample the clips or change env.decimation"
        )

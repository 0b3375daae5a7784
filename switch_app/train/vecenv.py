"""rsl_rl ``VecEnv`` adapter around the numpy TrackingEnv (layer: train).

Contract (rsl_rl 5.4.2 ``rsl_rl/env/vec_env.py``), N = ``num_envs``, A = 29:

- ``get_observations() -> TensorDict`` with groups ``actor`` (N, D_a) and ``critic`` (N, D_c),
  float32; ``obs_groups = {"actor": ["actor"], "critic": ["critic"]}``.
- ``step(actions (N, A)) -> (obs, rewards (N,) float32, dones (N,) long, extras)``; done envs
  are already reset, so ``obs`` is the first observation of their new episode.
- ``extras["time_outs"]`` (N,) bool: ended by the reference or the episode limit, not by a
  failure (PPO bootstraps the value there).
- ``extras["log"]``: ``/reward/<term>`` mean weighted term (before dt), ``/error/<name>`` mean
  tracking error, ``/termination/<reason>`` share of envs that ended by it this step,
  ``/curriculum/<name>`` current values; plain floats.
- ``extras["episodes"]``: per finished env, ``(env_id, failed, trajectory, step)``, the
  trajectory it was playing and the step it ended on (for failure-weighted sampling).
"""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from switch_app.sim.env import TrackingEnv
from switch_app.sim.symmetry import env_mirrors


class TrackingVecEnv(VecEnv):
    """Torch view of a TrackingEnv for rsl_rl's PPO."""

    def __init__(self, env: TrackingEnv, device: str = "cpu"):
        self.env, self.device, self.cfg = env, device, env.cfg
        self.num_envs, self.num_actions = env.num_envs, env.num_actions
        self.max_episode_length = env.max_episode_length
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self.curriculum: dict[str, float] = {}
        """Curriculum values the runner set, echoed into ``extras["log"]``."""
        self._obs = self._to_tensordict(*self.env.observations())  # TrackingEnv starts reset
        actor_m, critic_m = env_mirrors(env)
        self.mirror = {
            "actor": (torch.as_tensor(actor_m.perm), torch.as_tensor(actor_m.sign).float()),
            "critic": (torch.as_tensor(critic_m.perm), torch.as_tensor(critic_m.sign).float()),
            "action": (
                torch.as_tensor(env.mirror.joint_perm),
                torch.as_tensor(env.mirror.joint_sign).float(),
            ),
        }
        """(perm, sign) that mirror each observation group and the actions (symmetry)."""

    def _to_tensordict(self, actor: np.ndarray, critic: np.ndarray) -> TensorDict:
        return TensorDict(
            {"actor": torch.from_numpy(actor), "critic": torch.from_numpy(critic)},
            batch_size=[self.num_envs],
        ).to(self.device)

    def get_observations(self) -> TensorDict:
        """Return the current observations (TensorDict with ``actor`` and ``critic``)."""
        return self._obs

    def reset(self) -> TensorDict:
        """Reset every env and return the observations."""
        self.env.reset_all()
        self.episode_length_buf.zero_()
        self._obs = self._to_tensordict(*self.env.observations())
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step every env one policy step; see the module docstring for the outputs."""
        source = self.env.source
        playing = self._playing(source)
        act = actions.detach().to("cpu", torch.float64).numpy()
        obs, reward, done, ex = self.env.step(act)
        self._obs = self._to_tensordict(obs, ex["critic"])
        self.episode_length_buf = torch.from_numpy(self.env.episode_length.copy()).to(self.device)
        failed = done & ~ex["time_outs"]
        extras = {
            "time_outs": torch.from_numpy(ex["time_outs"]).to(self.device),
            "log": self._log(ex, done),
            "episodes": self._episodes(playing, done, failed, ex["episode_length"]),
            "episode_length": ex["episode_length"],
        }
        rewards = torch.from_numpy(reward.astype(np.float32)).to(self.device)
        dones = torch.from_numpy(done.astype(np.int64)).to(self.device)
        return self._obs, rewards, dones, extras

    def _playing(self, source) -> list | None:
        """Snapshot (trajectory, step) of every env before a step resets some of them."""
        if not hasattr(source, "trajectory"):
            return None
        return [(source.trajectory(e), int(source.t[e])) for e in range(self.num_envs)]

    @staticmethod
    def _episodes(playing, done, failed, lengths) -> list[tuple[int, bool, object, int]]:
        ids = np.flatnonzero(done)
        if playing is None:
            return [(int(e), bool(failed[e]), None, int(lengths[e])) for e in ids]
        # The env advanced the reference one step before it judged the failure.
        return [(int(e), bool(failed[e]), playing[e][0], playing[e][1] + 1) for e in ids]

    def _log(self, ex: dict, done: np.ndarray) -> dict[str, float]:
        log = {f"/reward/{k}": float(v.mean()) for k, v in ex["terms"].items()}
        log.update({f"/error/{k}": float(v.mean()) for k, v in ex["errors"].items()})
        n = float(self.num_envs)
        log.update({f"/termination/{k}": float(v.sum()) / n for k, v in ex["reasons"].items()})
        log["/termination/time_out"] = float(ex["time_outs"].sum()) / n
        log.update({f"/curriculum/{k}": float(v) for k, v in self.curriculum.items()})
        return log

    def close(self) -> None:
        """Release the env's rollout threads."""
        self.env.close()


def mirror_augment(
    env: TrackingVecEnv, obs: TensorDict | None = None, actions: torch.Tensor | None = None
) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl_rl ``Symmetry`` data-augmentation function: return [originals; left-right mirrors].

    Mirroring is a permutation and a sign per group (``switch_app.sim.symmetry``); kept in
    torch so that it runs on the update's mini-batches where they are.
    """

    def flip(x: torch.Tensor, key: str) -> torch.Tensor:
        perm, sign = env.mirror[key]
        return x[..., perm.to(x.device)] * sign.to(x.device, x.dtype)

    out_obs = out_act = None
    if obs is not None:
        mirrored = TensorDict({k: flip(obs[k], k) for k in obs.keys()}, batch_size=obs.batch_size)
        out_obs = torch.cat([obs, mirrored], dim=0)
    if actions is not None:
        out_act = torch.cat([actions, flip(actions, "action")], dim=0)
    return out_obs, out_act

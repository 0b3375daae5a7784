"""TrackingEnv: N G1 simulations stepped in C by mujoco.rollout (layer: sim).

One ``step`` = one 50 Hz policy step: PD targets for all envs go to ``mujoco.rollout`` (a C
thread pool, GIL released), which returns the full physics state and the sensors after
``decimation`` physics steps. Observations, rewards, terminations and resets are numpy over
all envs. Targets come only from a ``ReferenceSource``; the env knows no graph or scheduler.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from mujoco import rollout

from switch_app import paths
from switch_app.motion.kinematics import long_axis_yaw
from switch_app.reference.frame import ReferenceFrame, quat_conj, quat_mul, quat_rotate
from switch_app.reference.source import ReferenceSource
from switch_app.robot import g1
from switch_app.robot.symmetry import mirror_for
from switch_app.sim import observations as obs_terms
from switch_app.sim import prior as prior_terms
from switch_app.sim.fallen import load_fallen_states, place_on, reference_pose
from switch_app.sim.model import build_env_model
from switch_app.sim.rewards import RewardCfg, RewardContext, compute_rewards
from switch_app.sim.state import RobotState, gravity_b, tilt_gap, to_local

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_LYING_TRIES = 10
"""Noise draws a lying start gets before it falls back to the clean (lifted) pose."""
_FLOOR_PENETRATION_OK = 0.08
"""Deepest a perturbed lying pose may reach into the floor, m; it is lifted clear of it, and a
deeper one would start the drop from half a metre up."""
_SELF_PENETRATION_OK = 0.005
"""Deepest self-contact a perturbed lying pose may start with, m: deeper, the limbs push
apart in the first step and can launch the robot (seen: a 0.5 m hop)."""
_CTRL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED


@dataclass(frozen=True)
class TerminationCfg:
    """Failure checks; ``body_pos_threshold`` is tightened by the termination curriculum."""

    body_pos_threshold: float = 0.5
    """Mean keypoint position error (heading frame) that ends an episode, m."""
    root_height_threshold: float = 0.3
    """|root z - reference root z| that ends an episode (a fall), m."""
    sink_threshold: float | None = None
    """Root this far *below* a still, raised reference ends an episode, m; None: off. The
    symmetric ``root_height_threshold`` (0.3) let v29 sit on the floor (root 0.20 m) through
    lie_down's held 0.40 m squat, and a global 0.15 (v36) cut get_up's rises short; this one
    only counts where the reference holds its height (``sink_max_ref_speed``) above
    ``sink_min_ref_height``, so a lagging rise or a lying reference never trips it. Like the
    anchor tilt it waits out buffers and ``tilt_grace_steps`` after them: a buffer shows its
    target frame at once (get_up's end -> stand raises the reference 0.15 m in one step), and
    without the wait transitions into stand from a low pose ended at once (stand 30-60 falls
    per minute in session 14's first two runs)."""
    sink_min_ref_height: float = 0.3
    """Reference root height above which ``sink_threshold`` counts, m."""
    sink_max_ref_speed: float = 0.05
    """|Reference CoM vertical speed| under which ``sink_threshold`` counts, m/s. lie_down's
    held squat moves at most 0.04 m/s; get_up's rise from its seat into its squat moves at
    0.06-0.08 m/s, and v29 makes that rise about 1 s late (0.2 m under the reference), which
    0.2 would count as a sink (16 of 24 get_up starts ended there)."""
    anchor_tilt_threshold: float | None = None
    """|g_robot - g_ref| of the anchor body (gravity in its frame, unit vectors) that ends an
    episode; 0.8 is about 47 deg of tilt (BeyondMimic's ``bad_anchor_ori``). None: off.
    Without it a robot that stays lying while its reference sits up (mean keypoint error
    0.27 m, root height 6 cm) is not stopped until the reference rises 8 s later, too late
    for the termination penalty to reach the sit-up or for the sampler to blame it."""
    foot_height_threshold: float | None = None
    """|robot foot z - reference foot z| (either foot) that ends an episode, m; None: off.
    BeyondMimic ends on its end-effectors' height error (``ee_body_pos``, 0.25 m). Without it
    the mean keypoint error let every policy through session 35 keep a kicking foot on the
    floor while the reference's was 0.30 m up (v77: the right foot 0.28-0.30 m under it for
    the whole extension, counted as a completed kick). Counted only where the reference root
    is raised (``sink_min_ref_height``), so lying, rolling and sitting frames, whose feet a
    fallen robot places anywhere, never trip it, and like the anchor tilt it waits out
    buffers and ``tilt_grace_steps``."""
    swing_contact_steps: int | None = None
    """Steps a robot foot may stay on the floor while the reference's is in the air before
    the episode ends; None: off. Walk's swing foot rises 0.05 m (``builtin.LIFT``), far
    under any height threshold, and every policy through session 35 slid its feet instead
    of stepping (skill_survival's swing air: walk 10-13 %, the swing foot 3-4 cm under the
    reference's). 10 (0.2 s) lets a late lift through and ends a shuffle or a kick left on
    the floor. Counted per foot on consecutive steps, only under a raised reference
    (``sink_min_ref_height``) and, like the anchor tilt, after buffers and
    ``tilt_grace_steps``."""
    tilt_grace_steps: int = 25
    """Steps after a buffer segment (reference ``kappa`` > 0) before the anchor tilt (and the
    root sink) counts again (25 = 0.5 s, the scheduler's ``settle_steps``). A cross-skill hop
    may turn the reference torso at once (get_up's leaning rise -> kungfu's upright horse
    stance: 2 buffers), and without the grace that edge failed on its first step every time."""


@dataclass(frozen=True)
class LyingStartCfg:
    """Perturb resets whose reference lies on the ground, so get_up is learned from real falls.

    A robot that fell and was damped lies with its limbs wherever they landed, never in the
    pose of get_up's first frames; trained only from those exact frames, the policy tracked
    them from its own start but diverged in the sit-up when the scheduler entered get_up from
    a real fall (session 3, push recovery 0 / 10). Off by default (``joint_std`` 0); the
    training presets turn it on.
    """

    joint_std: float = 0.0
    """Std of the joint-position noise, rad (clipped to the soft joint range); 0 = off."""
    tilt_std: float = 0.0
    """Std of a random roll and pitch of the root about world x and y, rad."""
    lift: float = 0.08
    """Root raised by this much so the perturbed limbs start above the floor, m; the robot
    drops onto its back in the first steps."""
    max_up_z: float = 0.5
    """A reference counts as lying when its root's up axis has world z below this."""
    fallen_states: str | None = None
    """Fallen-states file (``sim/fallen.py``; relative paths from the repository root): a
    lying reset takes one of its states with probability ``fallen_prob``, placed on the
    reference root as the scheduler places a recovery reference on a fallen robot, instead of
    the scattered reference pose. None: scattered poses only."""
    fallen_prob: float = 0.5
    """Share of lying resets that start from a fallen state when ``fallen_states`` is set."""
    fallen_max_tilt_gap: float | None = None
    """Place only fallen states whose root gravity direction (unit, in the root frame) is
    within this distance of the reference root's (``state.tilt_gap``, as the scheduler's
    ``max_entry_tilt_gap``); a lying reset with none starts scattered.
    The built-in get_up lies on its back only: of 64 held-out falls 18 land face down, and
    none of those gets up (session 19), so on a supine reference such a start only waits for
    the anchor tilt (``anchor_tilt_threshold`` 1.0) to end it. 1.0 (about 60 deg) keeps the
    back and side landings. None: any state (as every policy up to v48 was trained)."""
    align_long_axis: bool = False
    """Turn each placed fallen state about z so that its long axis (root z on the floor) lies
    along the reference's, instead of placing it by the reference's heading alone. The states
    were stored against get_up's supine frames, whose heading lies along their long axis; a
    face-down reference's heading does not (roll_over's heads -162 deg from its long axis), so
    without this the states lay reversed on it and ended at the keypoint check after the
    settle (v54: 35-45 falls per minute of roll_over). False: as every policy up to v55."""
    settle_steps: int = 25
    """Policy steps after a perturbed reset during which the keypoint and tilt terminations
    wait (25 = 0.5 s) while the robot drops and settles. Measured in session 4, 41 % of these
    episodes ended on their first step without the wait; their keypoint error of 0.3-0.6 m
    was mostly the lying robot's ill-defined heading (fixed in session 5; the scattered limbs
    alone start at 0.1-0.2 m)."""


@dataclass(frozen=True)
class StanceStartCfg:
    """Widen or narrow the stance of resets into upright double-support reference frames.

    Every standing reference frame has the feet 0.24 m apart, so a policy trained from those
    frames alone never meets another stance; but a robot that got up stands where its feet
    came to rest, and v107's got up with them 0.11-0.12 m apart (push trials, seed 7). From
    that stance its kick shifted the weight out past the stance foot and fell: kick from
    frame 0 e-stopped with the gap at 0.175 m or less, and passed at 0.206 and 0.237
    (session 39). A perturbed reset rolls each leg about its hip, the ankle rolling back so
    the sole stays flat, and lowers the root to keep the lower sole on the floor. Off by
    default (``prob`` 0): trained with it at 0.4 and 0.8 (v114, v115, 2.5-4.3 M env steps
    resumed from v107), the kick still fell from 13-16 of 16 rolled-in starts
    (``skill_survival.py --stance-roll -0.12 -0.06``), and level seed 4 lost 10 trials.
    """

    prob: float = 0.0
    """Share of resets into upright double-support frames that are perturbed; 0 = off."""
    roll: tuple[float, float] = (-0.12, 0.04)
    """Range each leg's hip roll moves by, rad, drawn per leg; negative rolls the leg in
    (about -0.12 rad brings the feet 0.12 m apart, the stance v107 got up in)."""
    min_up_z: float = 0.9
    """A reference counts as upright when its root's up axis has world z above this."""


@dataclass(frozen=True)
class EnvCfg:
    """Tracking environment settings."""

    num_envs: int = 64
    timestep: float = 0.01
    """Physics dt, s (0.01 x 2 measured stable; 0.005 x 4 is the field's default)."""
    decimation: int = 2
    """Physics steps per policy step."""
    nthread: int = 1
    """Threads for mujoco.rollout."""
    action_mode: str = "residual"
    """``residual``: target = reference joint pos + scale * a; ``default``: default pose + ..."""
    max_episode_s: float = 10.0
    auto_reset: bool = True
    """Reset envs whose episode ended (training); the live runtime decides itself."""
    obs: obs_terms.ObsCfg = field(default_factory=obs_terms.ObsCfg)
    reward: RewardCfg = field(default_factory=RewardCfg)
    termination: TerminationCfg = field(default_factory=TerminationCfg)
    soft_limit_factor: float = 0.9
    """Fraction of joint, velocity and torque ranges that counts as within limits."""
    balance_prior: prior_terms.BalancePriorCfg = field(default_factory=prior_terms.BalancePriorCfg)
    """Analytic ankle/torso balance corrections added to the targets (``enabled`` switch)."""
    init_noise: float = 0.0
    """Std of joint-position noise at reset, rad."""
    lying_start: LyingStartCfg = field(default_factory=LyingStartCfg)
    """Perturbation of resets into lying reference frames (training only)."""
    stance_start: StanceStartCfg = field(default_factory=StanceStartCfg)
    """Perturbation of the stance width of resets into standing frames (training only)."""
    seed: int = 0

    @property
    def dt(self) -> float:
        """Policy step, s."""
        return self.timestep * self.decimation


class TrackingEnv:
    """Batched whole-body tracking env (numpy in, numpy out)."""

    def __init__(self, cfg: EnvCfg, source: ReferenceSource):
        if source.num_envs != cfg.num_envs:
            raise ValueError(f"source has {source.num_envs} envs, EnvCfg.num_envs={cfg.num_envs}")
        self.cfg, self.source = cfg, source
        self.robot_cfg = g1.robot_cfg()
        self.model, self.sensors = build_env_model(self.robot_cfg, cfg.timestep)
        self._datas = [mujoco.MjData(self.model) for _ in range(cfg.nthread)]
        self._rollout = rollout.Rollout(nthread=cfg.nthread)
        self.num_envs, self.num_actions = cfg.num_envs, 29
        self.rng = np.random.default_rng(cfg.seed)
        self.max_episode_length = int(round(cfg.max_episode_s / cfg.dt))
        self._nstate = mujoco.mj_stateSize(self.model, _STATE)
        self._nctrl = mujoco.mj_stateSize(self.model, _CTRL)
        self._init_limits()
        planes = np.flatnonzero(self.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
        self._floor_geom = int(planes[0])
        names = self.robot_cfg.joint_names
        self._stance_joints = tuple(
            7 + names.index(f"{side}_{j}_roll_joint")
            for j in ("hip", "ankle")
            for side in ("left", "right")
        )  # qpos columns: left hip, right hip, left ankle, right ankle roll
        self._groups = self._keypoint_groups()
        self._anchor = self.robot_cfg.tracked_bodies.index(self.robot_cfg.anchor_body)
        c = self.robot_cfg
        keypoints = (*c.tracked_bodies, c.head_site["name"])
        self._prior_idx = prior_terms.prior_index(c.joint_names, keypoints, c.feet)
        self.mirror = mirror_for(c.joint_names, keypoints)
        """Left-right mirror of joints and keypoints (symmetry augmentation)."""
        self.penalty_scale = 1.0
        self.termination_threshold = cfg.termination.body_pos_threshold
        self.xfrc = np.zeros((self.num_envs, self.model.nbody, 6))
        n = self.num_envs
        self.state = np.zeros((n, self._nstate))
        self.sensordata = np.zeros((n, self.model.nsensordata))
        self.action = np.zeros((n, 29))
        self.prev_action = np.zeros((n, 29))
        self.episode_length = np.zeros(n, np.int64)
        self._since_buffer = np.zeros(n, np.int64)
        """Policy steps since the reference last was in a buffer segment (tilt grace)."""
        self._settle_left = np.zeros(n, np.int64)
        """Policy steps left before a perturbed lying start can fail on keypoints or tilt."""
        self._swing_down = np.zeros((n, 2), np.int64)
        """Per foot, consecutive steps on the floor while the reference's foot is in the air."""
        self._models = [self.model] * n  # rollout with skip_checks wants one model per env
        fs = cfg.lying_start.fallen_states
        self.fallen = None if fs is None else load_fallen_states(paths.REPO_ROOT / fs)
        """Fallen states lying resets may start from (None when off)."""
        self._fallen_g = None if self.fallen is None else gravity_b(self.fallen.qpos[:, 3:7])
        """(S, 3) gravity direction in each fallen state's root frame."""
        self._out_state = np.zeros((n, cfg.decimation, self._nstate))
        self._out_sens = np.zeros((n, cfg.decimation, self.model.nsensordata))
        self._hist = np.zeros((n, cfg.obs.history, 29 + 3 + 29 + 29 + 3))
        self.reset_all()

    # --- setup -----------------------------------------------------------------------------
    def _init_limits(self) -> None:
        rng = self.model.jnt_range[1:]
        mid, half = rng.mean(1), 0.5 * (rng[:, 1] - rng[:, 0]) * self.cfg.soft_limit_factor
        self.joint_lo, self.joint_hi = mid - half, mid + half
        f = self.cfg.soft_limit_factor
        self.vel_limit = self.robot_cfg.velocity_limit * f
        self.torque_limit = self.robot_cfg.effort_limit * f
        self.action_scale = self.robot_cfg.action_scale
        self.default_joint_pos = self.robot_cfg.default_joint_pos

    def _keypoint_groups(self) -> dict[str, np.ndarray]:
        c = self.robot_cfg
        names = [*c.tracked_bodies, c.head_site["name"]]
        upper = [names.index(b) for b in c.upper_body]
        feet = [names.index(b) for b in c.feet]
        lower = [i for i in range(len(c.tracked_bodies)) if i not in upper and i not in feet]
        vr = [names.index(b) for b in c.vr_points]
        return {
            k: np.array(v)
            for k, v in {"upper": upper, "lower": lower, "feet": feet, "vr": vr}.items()
        }

    # --- state <-> arrays --------------------------------------------------------------------
    def robot_state(self) -> RobotState:
        """Return the measured state of every env from the last physics step."""
        nq = self.model.nq
        s, sd, L = self.state, self.sensordata, self.sensors
        n, k = self.num_envs, L.num_keypoints
        return RobotState(
            qpos=s[:, 1 : 1 + nq],
            qvel=s[:, 1 + nq : 1 + nq + self.model.nv],
            body_pos_w=sd[:, L.pos].reshape(n, k, 3),
            body_quat_w=sd[:, L.quat].reshape(n, k, 4),
            body_lin_vel_w=sd[:, L.lin_vel].reshape(n, k, 3),
            body_ang_vel_w=sd[:, L.ang_vel].reshape(n, k, 3),
            foot_contact=sd[:, L.touch] > self.cfg.reward.contact_force_threshold,
            joint_torque=sd[:, L.force],
            com_pos_w=sd[:, L.com_pos],
            com_lin_vel_w=sd[:, L.com_vel],
        )

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write qpos (M, 36) and qvel (M, 35) into envs and refresh their sensors."""
        nq, nv = self.model.nq, self.model.nv
        d = self._datas[0]
        for row, e in enumerate(np.asarray(env_ids)):
            mujoco.mj_resetData(self.model, d)
            d.qpos[:], d.qvel[:] = qpos[row], qvel[row]
            mujoco.mj_forward(self.model, d)
            mujoco.mj_getState(self.model, d, self.state[e], _STATE)
            self.sensordata[e] = d.sensordata
        assert self.state.shape[1] >= 1 + nq + nv

    def reference_qpos_qvel(
        self, ref: ReferenceFrame, ids: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Robot state that matches the reference (RSI): qpos (M, 36), qvel (M, 35)."""
        qpos = np.concatenate([ref.root_pos_w[ids], ref.root_quat_w[ids], ref.joint_pos[ids]], 1)
        q = ref.root_quat_w[ids].astype(np.float64)
        ang_b = quat_rotate(quat_conj(q), ref.body_ang_vel_w[ids, 0].astype(np.float64))
        qvel = np.concatenate([ref.body_lin_vel_w[ids, 0], ang_b, ref.joint_vel[ids]], 1)
        if self.cfg.init_noise > 0:
            qpos[:, 7:] += self.rng.normal(0, self.cfg.init_noise, qpos[:, 7:].shape)
        return qpos.astype(np.float64), qvel.astype(np.float64)

    def perturb_lying(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Perturb, in place, the rows whose pose lies on the ground (``LyingStartCfg``).

        Each such row gets either a fallen state put on its root (``fallen_states``) or
        scattered limbs and a tilted root. Returns the (M,) bool mask of perturbed rows (none
        while ``lying_start`` is off).
        """
        c = self.cfg.lying_start
        gravity = gravity_b(qpos[:, 3:7])
        lying = -gravity[:, 2] < c.max_up_z  # world z of the root's z axis
        if self.fallen is not None:
            fallen = lying & (self.rng.random(len(qpos)) < c.fallen_prob)
            for r in np.flatnonzero(fallen):
                if c.fallen_max_tilt_gap is None:
                    i = self.rng.integers(len(self.fallen))
                else:  # yaw-free: placing a state turns it about z only
                    gap = tilt_gap(self._fallen_g, gravity[r])
                    ok = np.flatnonzero(gap < c.fallen_max_tilt_gap)
                    if len(ok) == 0:
                        fallen[r] = False
                        continue
                    i = self.rng.choice(ok)
                xy, yaw = reference_pose(qpos[r, :3], qpos[r, 3:7])
                if c.align_long_axis:  # placing turns by yaw: the state's long axis onto the ref's
                    yaw = long_axis_yaw(qpos[r, 3:7]) - long_axis_yaw(self.fallen.qpos[i, 3:7])
                qpos[r], qvel[r] = place_on(self.fallen.qpos[i], self.fallen.qvel[i], xy, yaw)
        else:
            fallen = np.zeros_like(lying)
        scattered = lying & ~fallen & (c.joint_std > 0)
        for r in np.flatnonzero(scattered):
            for _ in range(_LYING_TRIES):
                q = qpos[r].copy()
                q[7:] = np.clip(
                    q[7:] + self.rng.normal(0.0, c.joint_std, 29), self.joint_lo, self.joint_hi
                )
                h = 0.5 * self.rng.normal(0.0, c.tilt_std, 2)
                tilt = quat_mul(
                    np.array([np.cos(h[0]), np.sin(h[0]), 0.0, 0.0]),
                    np.array([np.cos(h[1]), 0.0, np.sin(h[1]), 0.0]),
                )
                q[3:7] = quat_mul(tilt, q[3:7])
                q[3:7] /= np.linalg.norm(q[3:7])
                floor_depth, self_depth = self._penetration(q)
                if self_depth < _SELF_PENETRATION_OK and floor_depth < _FLOOR_PENETRATION_OK:
                    q[2] += c.lift + floor_depth
                    qpos[r] = q
                    break
            else:  # limbs kept intersecting: start from the clean pose, only lifted
                qpos[r, 2] += c.lift
            qvel[r] = 0.0
        return fallen | scattered

    def perturb_stance(self, qpos: np.ndarray, ref: ReferenceFrame, ids: np.ndarray) -> np.ndarray:
        """Roll, in place, the legs of rows that stand on both feet (``StanceStartCfg``).

        Returns the (M,) bool mask of perturbed rows (none while ``stance_start`` is off).
        """
        c = self.cfg.stance_start
        if c.prob <= 0:
            return np.zeros(len(qpos), dtype=bool)
        upright = -gravity_b(qpos[:, 3:7])[:, 2] > c.min_up_z
        hit = upright & ref.contact[ids].all(axis=1) & (self.rng.random(len(qpos)) < c.prob)
        d, (hl, hr, al, ar) = self._datas[0], self._stance_joints
        for r in np.flatnonzero(hit):
            d.qpos[:] = qpos[r]
            mujoco.mj_kinematics(self.model, d)
            before = g1.lowest_foot_point(self.model, d, self.robot_cfg)
            a = self.rng.uniform(*c.roll, size=2)
            q = qpos[r].copy()
            q[[hl, al]] += (a[0], -a[0])  # left leg out is +roll at the hip
            q[[hr, ar]] += (-a[1], a[1])
            q[7:] = np.clip(q[7:], self.joint_lo, self.joint_hi)
            d.qpos[:] = q
            mujoco.mj_kinematics(self.model, d)
            q[2] -= g1.lowest_foot_point(self.model, d, self.robot_cfg) - before
            qpos[r] = q
        return hit

    def _penetration(self, qpos: np.ndarray) -> tuple[float, float]:
        """Return how deep a pose goes into the floor and into itself, m (0 if it does not)."""
        d = self._datas[0]
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        floor_depth = self_depth = 0.0
        for con in d.contact[: d.ncon]:
            if self._floor_geom in (con.geom1, con.geom2):
                floor_depth = max(floor_depth, -con.dist)
            else:
                self_depth = max(self_depth, -con.dist)
        return floor_depth, self_depth

    # --- episode -----------------------------------------------------------------------------
    def reset_all(self) -> np.ndarray:
        """Reset every env; return actor observations."""
        self._reset(np.arange(self.num_envs))
        return self.observations()[0]

    def _reset(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        self.source.reset(ids)
        ref = self.source.current()
        qpos, qvel = self.reference_qpos_qvel(ref, ids)
        lying = self.perturb_lying(qpos, qvel)
        self.perturb_stance(qpos, ref, ids)
        self._settle_left[ids] = np.where(lying, self.cfg.lying_start.settle_steps, 0)
        self.set_state(ids, qpos, qvel)
        self.action[ids] = 0.0
        self.prev_action[ids] = 0.0
        self.episode_length[ids] = 0
        self._since_buffer[ids] = self.cfg.termination.tilt_grace_steps
        self._swing_down[ids] = 0
        self.xfrc[ids] = 0.0
        p = obs_terms.proprio(
            self._subset_state(ids), self.prev_action[ids], self.default_joint_pos, self.cfg.obs
        )
        self._hist[ids] = p[:, None]

    def _subset_state(self, ids: np.ndarray) -> RobotState:
        s = self.robot_state()
        return RobotState(**{f: getattr(s, f)[ids] for f in s.__dataclass_fields__})

    def targets(self, action: np.ndarray, ref: ReferenceFrame) -> np.ndarray:
        """PD targets (N, 29) for an action: residual around the reference or the default pose."""
        base = ref.joint_pos if self.cfg.action_mode == "residual" else self.default_joint_pos
        out = base + self.action_scale * action
        if self.cfg.balance_prior.enabled:
            out = out + prior_terms.balance_correction(
                self.robot_state(), ref, self._prior_idx, self.cfg.balance_prior
            )
        return out

    def step(
        self, action: np.ndarray, targets: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance one policy step; return (obs, reward (N,), done (N,), extras).

        ``targets`` (N, 29), when given, replaces the PD targets of the action (the runtime's
        damping controller during an e-stop); the action is still recorded as taken.
        """
        action = np.asarray(action, dtype=np.float64)
        self.prev_action, self.action = self.action, action
        self.source.step()
        ref = self.source.current()
        if targets is None:
            targets = self.targets(action, ref)
        ctrl = np.concatenate([targets, self.xfrc.reshape(self.num_envs, -1)], 1)
        ctrl = np.repeat(ctrl[:, None], self.cfg.decimation, axis=1)
        self._rollout.rollout(
            self._models,
            self._datas,
            self.state,
            ctrl,
            control_spec=_CTRL,
            skip_checks=True,
            nstep=self.cfg.decimation,
            state=self._out_state,
            sensordata=self._out_sens,
        )
        self.state, self.sensordata = self._out_state[:, -1].copy(), self._out_sens[:, -1].copy()
        self.episode_length += 1
        robot = self.robot_state()
        failed, reasons = self._failures(robot, ref)
        timeout = (
            self.source.finished() | (self.episode_length >= self.max_episode_length)
        ) & ~failed
        ctx = RewardContext(
            self.action,
            self.prev_action,
            self.joint_lo,
            self.joint_hi,
            self.vel_limit,
            self.torque_limit,
            self._groups,
        )
        reward, parts = compute_rewards(self.cfg.reward, robot, ref, ctx, self.penalty_scale)
        reward = (reward + failed * self.cfg.reward.termination) * self.cfg.dt
        new = obs_terms.proprio(robot, self.action, self.default_joint_pos, self.cfg.obs)
        self._hist = np.concatenate([new[:, None], self._hist[:, :-1]], axis=1)
        extras = {
            "time_outs": timeout,
            "terms": parts,
            "reasons": reasons,
            "errors": self.tracking_errors(robot, ref),
            "episode_length": self.episode_length.copy(),
        }
        done = failed | timeout
        if self.cfg.auto_reset:
            self._reset(np.flatnonzero(done))
        obs, critic = self.observations()
        extras["critic"] = critic
        return obs, reward, done, extras

    def _failures(self, robot: RobotState, ref: ReferenceFrame) -> tuple[np.ndarray, dict]:
        term = self.cfg.termination
        err = self.tracking_errors(robot, ref)["mpbpe"]
        below = ref.root_pos_w[:, 2] - robot.root_pos_w[:, 2]  # > 0: the robot is lower
        bad_state = ~np.all(np.isfinite(self.state), axis=1)
        settling = self._settle_left > 0
        self._settle_left = np.maximum(self._settle_left - 1, 0)
        reasons = {
            "body_pos": ~settling & (err > self.termination_threshold),
            "root_height": np.abs(below) > term.root_height_threshold,
            "nan": bad_state,
        }
        self._since_buffer = np.where(ref.kappa > 0, 0, self._since_buffer + 1)
        settled = (self._since_buffer >= term.tilt_grace_steps) & ~settling
        raised = ref.root_pos_w[:, 2] > term.sink_min_ref_height  # standing or squatting
        if term.sink_threshold is not None:
            still = np.abs(ref.com_lin_vel_w[:, 2]) < term.sink_max_ref_speed
            reasons["root_sink"] = settled & still & raised & (below > term.sink_threshold)
        if term.anchor_tilt_threshold is not None:
            tilted = self.anchor_tilt(robot, ref) > term.anchor_tilt_threshold
            reasons["anchor_tilt"] = settled & tilted
        if term.foot_height_threshold is not None:
            feet = self._groups["feet"]
            dz = np.abs(robot.body_pos_w[:, feet, 2] - ref.body_pos_w[:, feet, 2]).max(axis=1)
            reasons["foot_height"] = settled & raised & (dz > term.foot_height_threshold)
        if term.swing_contact_steps is not None:
            down = ~ref.contact.astype(bool) & robot.foot_contact.astype(bool)
            self._swing_down = np.where(down, self._swing_down + 1, 0)
            late = self._swing_down.max(axis=1) > term.swing_contact_steps
            reasons["swing_contact"] = settled & raised & late
        if bad_state.any():
            self.state[bad_state] = 0.0  # replaced by the reset that follows
        failed = np.logical_or.reduce(list(reasons.values()))
        return failed, reasons

    def anchor_tilt(self, robot: RobotState, ref: ReferenceFrame) -> np.ndarray:
        """(N,) distance between the gravity directions seen by robot and reference anchor."""
        k = self._anchor
        g_robot = gravity_b(robot.body_quat_w[:, k])
        g_ref = gravity_b(ref.body_quat_w[:, k].astype(np.float64))
        return tilt_gap(g_robot, g_ref)

    def tracking_errors(self, robot: RobotState, ref: ReferenceFrame) -> dict[str, np.ndarray]:
        """Per-env errors: mpbpe (root-relative, m), g_mpbpe (global, m), mpjpe (rad)."""
        r = to_local(robot.body_pos_w, robot.root_pos_w, robot.root_quat_w)
        f = to_local(ref.body_pos_w, ref.root_pos_w, ref.root_quat_w)
        return {
            "mpbpe": np.linalg.norm(r - f, axis=-1).mean(-1),
            "g_mpbpe": np.linalg.norm(robot.body_pos_w - ref.body_pos_w, axis=-1).mean(-1),
            "mpjpe": np.abs(robot.joint_pos - ref.joint_pos).mean(-1),
        }

    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (actor obs (N, D_a), critic obs (N, D_c)) as float32."""
        robot, ref = self.robot_state(), self.source.current()
        g = obs_terms.guidance(robot, ref, self.cfg.obs)
        if self.cfg.obs.lookahead:  # guidance's last terms (observations.layout)
            aheads = [self.source.ahead(k) for k in self.cfg.obs.lookahead]
            g = np.concatenate([g, obs_terms.lookahead(ref, aheads)], axis=1)
        actor = np.concatenate([g, self._hist.reshape(self.num_envs, -1)], axis=1)
        critic = np.concatenate([actor, obs_terms.privileged(robot, ref)], axis=1)
        return actor.astype(np.float32), critic.astype(np.float32)

    def obs_layout(self) -> dict:
        """Actor observation layout, stored in checkpoints and checked on load."""
        return obs_terms.layout(self.cfg.obs, self.sensors.num_keypoints)

    def close(self) -> None:
        """Release the rollout thread pool."""
        self._rollout.close()

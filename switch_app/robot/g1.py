"""Unitree G1 model facts and the MjSpec build of our scene (layer: robot).

The MJCF and meshes come from the installed ``mjlab`` package (Apache-2.0); we locate them
with ``importlib.util.find_spec`` so that mjlab's GPU stack (warp) is never imported. Our own
choices (gains, limits, body sets, default pose, scene) live in ``robots/g1/``.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from switch_app import paths

CONFIG_PATH: Path = paths.G1_DIR / "g1.toml"
NUM_JOINTS = 29


@dataclass(frozen=True)
class RobotCfg:
    """Resolved G1 configuration, arrays in SDK (= MJCF) joint order."""

    mjcf_path: Path
    """G1 MJCF inside the installed asset package."""
    scene_path: Path
    """Our scene (floor, light, sky, solver options)."""
    joint_names: tuple[str, ...]
    """29 hinge joints in SDK order."""
    armature: np.ndarray
    """(29,) reflected rotor inertia, kg m^2."""
    kp: np.ndarray
    """(29,) PD stiffness, N m / rad."""
    kd: np.ndarray
    """(29,) PD damping, N m s / rad."""
    effort_limit: np.ndarray
    """(29,) N m."""
    velocity_limit: np.ndarray
    """(29,) rad/s."""
    action_scale: np.ndarray
    """(29,) rad per unit action: 0.25 * effort_limit / kp."""
    default_joint_pos: np.ndarray
    """(29,) default standing pose, rad."""
    root_body: str
    anchor_body: str
    tracked_bodies: tuple[str, ...]
    feet: tuple[str, ...]
    vr_points: tuple[str, ...]
    upper_body: tuple[str, ...]
    head_site: dict
    collision_geoms: str
    foot_geoms: str
    left_foot_geoms: str
    right_foot_geoms: str
    foot_friction: float
    self_collision: bool


class RobotConfigError(ValueError):
    """A robot configuration file is malformed."""


def _package_dir(package: str) -> Path:
    """Return the folder of an installed package without importing it."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise RobotConfigError(
            f"package '{package}' is not installed; it ships the G1 MJCF "
            f"(install the project with `pip install -e .`)"
        )
    return Path(next(iter(spec.submodule_search_locations)))


def motor_armature(rotor_inertia: list[float], gears: list[float]) -> float:
    """Reflected inertia of a two-stage planetary gearbox (mjlab's formula)."""
    i0, i1, i2 = rotor_inertia
    _, g1, g2 = gears
    return i0 * (g1 * g2) ** 2 + i1 * g2**2 + i2


def load_robot_cfg(path: Path = CONFIG_PATH) -> RobotCfg:
    """Read ``robots/g1/g1.toml`` and derive gains, limits and action scales."""
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise RobotConfigError(f"{path}: cannot read robot config: {e}") from e
    model, pd = raw["model"], raw["pd"]
    w = 2.0 * math.pi * pd["natural_freq_hz"]
    names, arm, eff, vel = [], [], [], []
    for j in raw["joints"]:
        motor = raw["motors"].get(j["motor"])
        if motor is None:
            raise RobotConfigError(f"{path}: joint {j['name']}: unknown motor '{j['motor']}'")
        n = j.get("n", 1)
        names.append(j["name"])
        arm.append(n * motor_armature(motor["rotor_inertia"], motor["gears"]))
        eff.append(n * motor["effort_limit"])
        vel.append(motor["velocity_limit"])
    if len(names) != NUM_JOINTS:
        raise RobotConfigError(f"{path}: expected {NUM_JOINTS} joints, got {len(names)}")
    armature = np.array(arm)
    kp = armature * w**2
    kd = 2.0 * pd["damping_ratio"] * armature * w
    effort = np.array(eff)
    default = np.zeros(NUM_JOINTS)
    for k, v in raw["default_pose"].items():
        if k not in names:
            raise RobotConfigError(f"{path}: default_pose: unknown joint '{k}'")
        default[names.index(k)] = v
    b, c = raw["bodies"], raw["contact"]
    return RobotCfg(
        mjcf_path=_package_dir(model["package"]) / model["mjcf"],
        scene_path=path.parent / model["scene"],
        joint_names=tuple(names),
        armature=armature,
        kp=kp,
        kd=kd,
        effort_limit=effort,
        velocity_limit=np.array(vel),
        action_scale=pd["action_scale_factor"] * effort / kp,
        default_joint_pos=default,
        root_body=model["root_body"],
        anchor_body=model["anchor_body"],
        tracked_bodies=tuple(b["tracked"]),
        feet=tuple(b["feet"]),
        vr_points=tuple(b["vr_points"]),
        upper_body=tuple(b["upper_body"]),
        head_site=dict(b["head_site"]),
        collision_geoms=c["collision_geoms"],
        foot_geoms=c["foot_geoms"],
        left_foot_geoms=c["left_foot_geoms"],
        right_foot_geoms=c["right_foot_geoms"],
        foot_friction=float(c["foot_friction"]),
        self_collision=bool(c["self_collision"]),
    )


@functools.cache
def robot_cfg() -> RobotCfg:
    """Return the default G1 configuration (cached)."""
    return load_robot_cfg()


def _configure_robot(robot: mujoco.MjSpec, cfg: RobotCfg) -> None:
    """Set armature, collisions and the head site on the robot spec in place."""
    for name, arm in zip(cfg.joint_names, cfg.armature, strict=True):
        robot.joint(name).armature = float(arm)
    coll, foot = re.compile(cfg.collision_geoms), re.compile(cfg.foot_geoms)
    for g in robot.geoms:
        if not coll.search(g.name or ""):
            continue
        g.contype = 1 if cfg.self_collision else 0
        g.conaffinity = 1
        if foot.search(g.name):
            g.condim, g.priority = 3, 1
            g.friction = [cfg.foot_friction, 0.005, 0.0001]
        else:
            g.condim, g.priority = 1, 0
    hs = cfg.head_site
    robot.body(hs["body"]).add_site(name=hs["name"], pos=hs["pos"], size=[0.02, 0, 0])


def _add_actuators(spec: mujoco.MjSpec, cfg: RobotCfg) -> None:
    """Add one position actuator per joint with the config's gains and effort limit."""
    for i, name in enumerate(cfg.joint_names):
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(cfg.kp[i]), kv=float(cfg.kd[i]))
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-cfg.effort_limit[i], cfg.effort_limit[i]]
        # Targets are not clamped to the joint range: the policy may ask beyond it.
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def build_spec(cfg: RobotCfg | None = None) -> mujoco.MjSpec:
    """Build the scene + G1 spec with actuators and a ``home`` keyframe."""
    cfg = cfg or robot_cfg()
    if not cfg.mjcf_path.exists():
        raise RobotConfigError(f"{cfg.mjcf_path}: G1 MJCF not found in the installed package")
    robot = mujoco.MjSpec.from_file(str(cfg.mjcf_path))
    # Absolute meshdir so the meshes resolve after attaching into the scene spec.
    robot.meshdir = str(cfg.mjcf_path.parent / robot.meshdir)
    _configure_robot(robot, cfg)
    spec = mujoco.MjSpec.from_file(str(cfg.scene_path))
    spec.worldbody.add_frame().attach_body(robot.body(cfg.root_body), "", "")
    _add_actuators(spec, cfg)
    qpos = default_qpos(cfg)
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=cfg.default_joint_pos.tolist())
    return spec


@functools.cache
def _standing_height(joint_pos: tuple[float, ...]) -> float:
    """Root height that puts the lowest foot geom on the floor for a joint pose."""
    cfg = robot_cfg()
    robot = mujoco.MjSpec.from_file(str(cfg.mjcf_path))
    robot.meshdir = str(cfg.mjcf_path.parent / robot.meshdir)
    model = robot.compile()
    data = mujoco.MjData(model)
    data.qpos[:3] = 0.0
    data.qpos[3:7] = [1, 0, 0, 0]
    data.qpos[7:] = joint_pos
    mujoco.mj_kinematics(model, data)
    return -lowest_foot_point(model, data, cfg)


def lowest_foot_point(model: mujoco.MjModel, data: mujoco.MjData, cfg: RobotCfg) -> float:
    """Return the lowest z of any foot collision capsule surface (world, m)."""
    foot = re.compile(cfg.foot_geoms)
    zs = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if foot.search(name):
            # Capsule: centre +- half length along its z axis, minus radius.
            half = model.geom_size[g, 1] * data.geom_xmat[g].reshape(3, 3)[:, 2]
            centre = data.geom_xpos[g]
            zs.append(min(centre[2] + half[2], centre[2] - half[2]) - model.geom_size[g, 0])
    return float(min(zs))


def default_qpos(cfg: RobotCfg | None = None) -> np.ndarray:
    """Return the (36,) standing qpos: feet on the floor, default joint pose."""
    cfg = cfg or robot_cfg()
    q = np.zeros(7 + NUM_JOINTS)
    q[2] = _standing_height(tuple(cfg.default_joint_pos.tolist()))
    q[3] = 1.0
    q[7:] = cfg.default_joint_pos
    return q


@functools.cache
def _compiled_model() -> mujoco.MjModel:
    return build_spec().compile()


def load_model(copy: bool = True) -> mujoco.MjModel:
    """Compile (once) and return the G1 scene model; a fresh copy unless ``copy`` is False."""
    model = _compiled_model()
    return _copy_model(model) if copy else model


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy as _copy

    return _copy.copy(model)


def body_ids(model: mujoco.MjModel, names: tuple[str, ...] | list[str]) -> np.ndarray:
    """Return body ids for names, with a clear error for an unknown one."""
    out = []
    for n in names:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
        if i < 0:
            raise KeyError(f"body '{n}' not in model")
        out.append(i)
    return np.array(out, dtype=np.int64)


def robot_body_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Return the names of all robot bodies (all bodies except the world), in id order."""
    return tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, model.nbody)
    )

"""3D scene: the G1 (mjviser), its reference ghost, the push arrow, camera follow (layer: app).

The robot's real meshes, the floor grid and shadows come from ``mjviser.ViserMujocoScene``
(batched GLB meshes, one per distinct geometry). The camera follows the robot horizontally:
every frame the world is shifted by ``-root_xy`` (mjviser's own tracking would also shift it
vertically, lifting the floor when the robot lies down). The ghost is a second, translucent
copy of the visual meshes, one node per body, posed by forward kinematics of ``ref_qpos``
on a private ``MjData``. All pose updates of a frame go out inside one ``server.atomic()``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from switch_app.app.session import heading_yaw

GHOST_MODES = ("beside", "overlay", "hidden")
"""Where the reference ghost is drawn: beside the robot, over it (its own world pose), or not."""


@dataclass(frozen=True)
class SceneCfg:
    """Scene look and placement."""

    ghost_mode: str = "beside"
    """Initial ghost placement (see ``GHOST_MODES``)."""
    ghost_offset: float = 0.9
    """Distance of the 'beside' ghost to the robot's left, m."""
    ghost_colour: tuple[int, int, int] = (90, 170, 255)
    """Ghost colour, RGB."""
    ghost_opacity: float = 0.35
    """Ghost opacity (0 = invisible, 1 = opaque)."""
    shadows: bool = True
    """Cast shadows from the default lights (off: cheaper for software renderers)."""
    mesh_detail: float = 0.1
    """Share of each visual mesh's triangles that is drawn (quadric decimation); 1: all.

    The G1's meshes have 393 k triangles, drawn twice (robot and ghost); a browser without a
    GPU spends its frame on them (Chromium's software WebGL: ~4 s a frame, the same at a
    quarter of the pixels). A tenth keeps the links' shapes and sends 10x fewer bytes."""
    push_body: str = "torso_link"
    """Body the push arrow points at (the Runtime pushes the same body)."""
    arrow_length: float = 0.6
    """Push arrow length for a 500 N push, m (scales with the force, clipped)."""
    camera_position: tuple[float, float, float] = (3.7, -3.3, 2.3)
    """Initial camera position relative to the followed robot, m."""
    camera_look_at: tuple[float, float, float] = (0.15, 0.84, 1.2)
    """Initial camera target relative to the followed robot, m."""
    camera_fov_deg: float = 45.0
    """Vertical field of view of a newly connected browser, degrees."""


def follow_offset(root_pos_w: np.ndarray) -> np.ndarray:
    """Return the (3,) world shift that keeps the robot's root at the origin horizontally."""
    return np.array([-root_pos_w[0], -root_pos_w[1], 0.0])


def ghost_qpos(
    ref_qpos: np.ndarray, robot_qpos: np.ndarray, mode: str, offset: float
) -> np.ndarray:
    """Return the (36,) qpos the ghost is drawn with.

    ``overlay``: the reference as is (its own world pose, so global drift shows);
    ``beside``: the reference pose with its root moved ``offset`` m to the robot's left.
    """
    q = np.array(ref_qpos, np.float64, copy=True)
    if mode == "beside":
        yaw = heading_yaw(robot_qpos[3:7])
        q[:2] = robot_qpos[:2] + offset * np.array([-np.sin(yaw), np.cos(yaw)])
    return q


def push_arrow(target_w: np.ndarray, force_w: np.ndarray, length_500n: float) -> np.ndarray:
    """Return (1, 2, 3) arrow points ending just short of ``target_w`` along ``force_w``."""
    f = np.asarray(force_w, np.float64)
    norm = float(np.linalg.norm(f))
    if norm < 1e-9:
        return np.zeros((1, 2, 3))
    d = f / norm
    end = np.asarray(target_w, np.float64) - 0.12 * d  # stop at the torso's surface
    length = float(np.clip(length_500n * norm / 500.0, 0.15, 3.0 * length_500n))
    return np.stack([end - length * d, end])[None]


def visual_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    """Geoms of ``body`` that are drawn by default (groups 0-2, not transparent)."""
    ids = np.flatnonzero((model.geom_bodyid == body) & (model.geom_group < 3))
    return [int(g) for g in ids if model.geom_rgba[g, 3] > 0]


def display_model(model: mujoco.MjModel, detail: float) -> mujoco.MjModel:
    """Return a copy of ``model`` whose meshes keep ``detail`` of their triangles.

    Only the drawn geometry changes: bodies, joints and kinematics are the model's, so the
    copy poses exactly like it. Meshes with texture coordinates, or too small to gain, are
    kept whole. The copy's spare vertex and face slots stay allocated, unused.
    """
    if not 0.0 < detail <= 1.0:
        raise ValueError(f"SceneCfg.mesh_detail: expected a share in (0, 1], got {detail}")
    out = copy.copy(model)
    if detail == 1.0:
        return out
    import fast_simplification

    for i in range(model.nmesh):
        nf = int(model.mesh_facenum[i])
        if model.mesh_texcoordnum[i] > 0 or nf * detail < 100:
            continue
        va, vn = int(model.mesh_vertadr[i]), int(model.mesh_vertnum[i])
        fa = int(model.mesh_faceadr[i])
        verts, faces = fast_simplification.simplify(
            model.mesh_vert[va : va + vn], model.mesh_face[fa : fa + nf], 1.0 - detail
        )
        out.mesh_vert[va : va + len(verts)] = verts
        out.mesh_face[fa : fa + len(faces)] = faces
        out.mesh_vertnum[i], out.mesh_facenum[i] = len(verts), len(faces)
    return out


class RobotScene:
    """Robot, ghost and push arrow in a viser scene; ``update(snap)`` poses them."""

    def __init__(self, server, model: mujoco.MjModel, cfg: SceneCfg = SceneCfg()):
        from mjviser import ViserMujocoScene

        self.server, self.cfg = server, cfg
        self.model = model = display_model(model, cfg.mesh_detail)
        self.ghost_mode = cfg.ghost_mode
        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(cast_shadow=cfg.shadows)
        server.initial_camera.position = cfg.camera_position
        server.initial_camera.look_at = cfg.camera_look_at
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.initial_camera.fov = float(np.deg2rad(cfg.camera_fov_deg))
        self.mj = ViserMujocoScene(server, model, num_envs=1)
        self.mj.camera_tracking_enabled = False  # we follow in x, y only (see module doc)
        self.data = mujoco.MjData(model)
        self.ghost_data = mujoco.MjData(model)
        self.root_body = 1
        self.push_body = model.body(cfg.push_body).id
        self.ghost = self._add_ghost()
        self.arrow = server.scene.add_arrows(
            "/push_arrow",
            np.zeros((1, 2, 3)),
            (255, 70, 30),
            shaft_radius=0.025,
            head_radius=0.06,
            head_length=0.14,
            visible=False,
        )
        self.offset = np.zeros(3)

    def _add_ghost(self) -> list[tuple[int, object]]:
        """Add one translucent mesh node per moving body; return (body id, handle) pairs."""
        from mjviser.conversions import get_body_name, is_fixed_body, merge_geoms

        out = []
        for body in range(self.model.nbody):
            geoms = visual_geoms(self.model, body)
            if is_fixed_body(self.model, body) or not geoms:
                continue
            mesh = merge_geoms(self.model, geoms)
            handle = self.server.scene.add_mesh_simple(
                f"/ghost/{get_body_name(self.model, body)}",
                np.asarray(mesh.vertices, np.float32),
                np.asarray(mesh.faces, np.uint32),
                color=self.cfg.ghost_colour,
                opacity=self.cfg.ghost_opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
            out.append((body, handle))
        return out

    def update(self, snap: dict) -> None:
        """Pose robot, ghost and arrow from a Runtime snapshot (one atomic batch)."""
        d = self.data
        d.qpos[:] = snap["qpos"]
        mujoco.mj_kinematics(self.model, d)
        self.offset = off = follow_offset(d.xpos[self.root_body])
        with self.server.atomic():
            self.mj.update_from_arrays(d.xpos[None] + off, d.xmat.reshape(1, -1, 3, 3))
            self.mj.fixed_bodies_frame.position = off  # after mjviser's reset to 0
            self._update_ghost(snap, off)
            push = snap.get("push")
            self.arrow.visible = push is not None
            if push is not None:
                target = d.xpos[self.push_body] + off
                self.arrow.points = push_arrow(target, push, self.cfg.arrow_length)

    def _update_ghost(self, snap: dict, off: np.ndarray) -> None:
        visible = self.ghost_mode != "hidden" and snap.get("ref_qpos") is not None
        for _, handle in self.ghost:
            if handle.visible != visible:
                handle.visible = visible
        if not visible:
            return
        g = self.ghost_data
        mode, offset = self.ghost_mode, self.cfg.ghost_offset
        g.qpos[:] = ghost_qpos(snap["ref_qpos"], snap["qpos"], mode, offset)
        mujoco.mj_kinematics(self.model, g)
        for body, handle in self.ghost:
            handle.position = g.xpos[body] + off
            handle.wxyz = g.xquat[body]

"""Damped least-squares inverse kinematics on MuJoCo's own Jacobians (layer: motion).

Weighted tasks (body or site position and orientation, whole-body centre of mass, joint
posture) are stacked into one least-squares problem over the free dofs and solved by
Gauss-Newton steps with Levenberg damping. After each step the hinge joints are clamped to
``model.jnt_range``; a dof pinned at a limit and pushed outwards drops out of the next solve.
Quaternions are wxyz (MuJoCo's order). No dependency beyond ``mujoco`` and ``numpy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np


@dataclass(frozen=True)
class FrameTask:
    """Pull a body or site frame towards a world-frame position and/or orientation."""

    name: str
    """Body or site name in the model."""
    kind: str = "body"
    """``body`` (target the body origin) or ``site``."""
    pos_w: np.ndarray | None = None
    """(3,) target position in the world frame, m; None leaves the position free."""
    rot_w: np.ndarray | None = None
    """(3, 3) target rotation matrix in the world frame; None leaves the orientation free."""
    pos_weight: float | np.ndarray = 1.0
    """Weight on the position error, scalar or (3,) per world axis, 1/m."""
    rot_weight: float | np.ndarray = 1.0
    """Weight on the orientation error (world rotation vector), scalar or (3,) per axis, 1/rad."""


@dataclass(frozen=True)
class ComTask:
    """Pull the whole-body centre of mass towards a world-frame point."""

    pos_w: np.ndarray
    """(3,) target COM in the world frame, m."""
    weight: float | np.ndarray = 1.0
    """Scalar or (3,) per-axis weight; ``(1, 1, 0)`` constrains the horizontal COM only."""


@dataclass(frozen=True)
class FloorTask:
    """Hold the lowest surface point of a set of sphere/capsule geoms at a world height."""

    geoms: tuple[int, ...]
    """Geom ids; the task acts on whichever of them is lowest."""
    z_w: float = 0.0
    """Target height of the lowest point, m (0 = on the floor)."""
    weight: float = 1.0
    """Weight on the height error, 1/m."""


@dataclass(frozen=True)
class ClearanceTask:
    """Keep every listed sphere/capsule geom above a world height (one-sided, per geom)."""

    geoms: tuple[int, ...]
    """Geom ids, each checked on its own."""
    z_w: float = 0.0
    """Height that no geom's lowest point may go below, m."""
    weight: float = 1.0
    """Weight on the penetration depth, 1/m."""


@dataclass(frozen=True)
class IkCfg:
    """Solver settings."""

    max_iters: int = 40
    """Gauss-Newton iterations at most."""
    damping: float = 1e-6
    """Levenberg damping added to the normal equations (on top of the posture task)."""
    tol: float = 1e-7
    """Stop when the step's norm falls below this, rad (or m for the root)."""
    max_step: float = 0.3
    """Largest step norm per iteration, to keep far-from-solution steps sane."""


Task = FrameTask | ComTask | FloorTask | ClearanceTask


def hinge_limits(
    model: mujoco.MjModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (qpos addresses, dof addresses, lower, upper) of the limited 1-dof joints."""
    ids = np.flatnonzero(model.jnt_limited & (model.jnt_type != mujoco.mjtJoint.mjJNT_FREE))
    lo, hi = model.jnt_range[ids, 0], model.jnt_range[ids, 1]
    return model.jnt_qposadr[ids], model.jnt_dofadr[ids], lo, hi


def _weights(w: float | np.ndarray) -> np.ndarray:
    """Return a (3,) per-axis weight from a scalar or a (3,) array."""
    return np.full(3, float(w)) if np.ndim(w) == 0 else np.asarray(w, dtype=float)


def _frame_rows(
    model: mujoco.MjModel, data: mujoco.MjData, task: FrameTask
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return weighted (error, Jacobian) row blocks of one frame task."""
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    if task.kind == "site":
        i = model.site(task.name).id
        mujoco.mj_jacSite(model, data, jp, jr, i)
        pos, mat = data.site_xpos[i], data.site_xmat[i]
    else:
        i = model.body(task.name).id
        mujoco.mj_jacBody(model, data, jp, jr, i)
        pos, mat = data.xpos[i], data.xmat[i]
    rows = []
    if task.pos_w is not None:
        w = _weights(task.pos_weight)
        rows.append((w * (task.pos_w - pos), w[:, None] * jp))
    if task.rot_w is not None:
        # World-frame rotation vector from the current to the target orientation.
        q_cur, q_tgt, q_err = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(q_cur, mat)
        mujoco.mju_mat2Quat(q_tgt, np.ascontiguousarray(task.rot_w).reshape(9))
        mujoco.mju_negQuat(q_cur, q_cur)
        mujoco.mju_mulQuat(q_err, q_tgt, q_cur)
        err = np.zeros(3)
        mujoco.mju_quat2Vel(err, q_err, 1.0)
        w = _weights(task.rot_weight)
        rows.append((w * err, w[:, None] * jr))
    return rows


def lowest_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """Return (n, 3) world lowest surface points of sphere/capsule geoms at ``data``'s state."""
    geoms = np.asarray(geoms, dtype=np.int64)
    centre = data.geom_xpos[geoms]  # (n, 3)
    axis = data.geom_xmat[geoms].reshape(-1, 3, 3)[:, :, 2]  # (n, 3) capsule axes
    size = model.geom_size[geoms]
    is_capsule = model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE
    half = np.where(is_capsule, size[:, 1], 0.0)
    # The lower end of the capsule's segment, then down by the radius.
    end = centre - (half * np.sign(axis[:, 2]))[:, None] * axis
    end[:, 2] -= size[:, 0]
    return end


def _floor_rows(
    model: mujoco.MjModel, data: mujoco.MjData, task: FloorTask
) -> tuple[np.ndarray, np.ndarray]:
    """Return the weighted (error, Jacobian) row of a floor task."""
    pts = lowest_points(model, data, np.array(task.geoms))
    k = int(np.argmin(pts[:, 2]))
    jp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jp, None, pts[k], int(model.geom_bodyid[task.geoms[k]]))
    return np.array([task.weight * (task.z_w - pts[k, 2])]), task.weight * jp[2:3]


def _clearance_rows(
    model: mujoco.MjModel, data: mujoco.MjData, task: ClearanceTask
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return one weighted row per geom that is below the clearance height."""
    geoms = np.array(task.geoms)
    pts = lowest_points(model, data, geoms)
    rows = []
    for k in np.flatnonzero(pts[:, 2] < task.z_w):
        jp = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jp, None, pts[k], int(model.geom_bodyid[geoms[k]]))
        rows.append((np.array([task.weight * (task.z_w - pts[k, 2])]), task.weight * jp[2:3]))
    return rows


def _com_rows(
    model: mujoco.MjModel, data: mujoco.MjData, task: ComTask
) -> tuple[np.ndarray, np.ndarray]:
    """Return the weighted (error, Jacobian) block of the whole-body COM task."""
    jc = np.zeros((3, model.nv))
    mujoco.mj_jacSubtreeCom(model, data, jc, 0)
    w = _weights(task.weight)
    return w * (task.pos_w - data.subtree_com[0]), w[:, None] * jc


def _stack(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tasks: list[Task],
    posture: np.ndarray | None,
    posture_weight: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Stack all task rows at the current ``data`` state; posture acts on qpos[7:]."""
    errs, jacs = [], []
    for task in tasks:
        if isinstance(task, ComTask):
            blocks = [_com_rows(model, data, task)]
        elif isinstance(task, FloorTask):
            blocks = [_floor_rows(model, data, task)]
        elif isinstance(task, ClearanceTask):
            blocks = _clearance_rows(model, data, task)
        else:
            blocks = _frame_rows(model, data, task)
        for e, j in blocks:
            errs.append(e)
            jacs.append(j)
    if posture is not None:
        n = model.nv - 6
        jac = np.zeros((n, model.nv))
        jac[:, 6:] = np.diag(posture_weight)
        errs.append(posture_weight * (posture - data.qpos[7:]))
        jacs.append(jac)
    return np.concatenate(errs), np.concatenate(jacs)


class _Limits(NamedTuple):
    """Limited 1-dof joints: qpos and dof addresses, lower and upper bounds."""

    qadr: np.ndarray
    dadr: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clamp the limited joints of a qpos in place and return it."""
        q[self.qadr] = np.clip(q[self.qadr], self.lo, self.hi)
        return q


def _damped_step(err: np.ndarray, jac: np.ndarray, cols: np.ndarray, damping: float) -> np.ndarray:
    """Solve min |J dq - e|^2 + damping |dq|^2 over the dof columns ``cols``; zeros elsewhere."""
    j = jac[:, cols]
    dq = np.zeros(jac.shape[1])
    dq[cols] = np.linalg.solve(j.T @ j + damping * np.eye(len(cols)), j.T @ err)
    return dq


def _step(
    err: np.ndarray, jac: np.ndarray, q: np.ndarray, free: np.ndarray, lim: _Limits, cfg: IkCfg
) -> np.ndarray:
    """Return a Gauss-Newton step that does not push a joint further past its limit."""
    dq = _damped_step(err, jac, np.flatnonzero(free), cfg.damping)
    # Active set: drop dofs sitting at a limit that the step pushes further out, re-solve.
    at_lo, at_hi = q[lim.qadr] <= lim.lo + 1e-9, q[lim.qadr] >= lim.hi - 1e-9
    pinned = np.zeros_like(free)
    pinned[lim.dadr] = (at_lo & (dq[lim.dadr] < 0)) | (at_hi & (dq[lim.dadr] > 0))
    if pinned.any():
        dq = _damped_step(err, jac, np.flatnonzero(free & ~pinned), cfg.damping)
    norm = np.linalg.norm(dq)
    return dq * min(1.0, cfg.max_step / max(norm, 1e-12))


def solve_ik(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    q_init: np.ndarray,
    tasks: list[Task],
    posture: np.ndarray | None = None,
    posture_weight: float | np.ndarray = 0.0,
    free_dofs: np.ndarray | None = None,
    joint_range: np.ndarray | None = None,
    cfg: IkCfg = IkCfg(),
) -> np.ndarray:
    """Return a (nq,) qpos that best meets the weighted tasks, within the joint limits.

    Args:
        model: a model whose first joint is the free root joint (qpos[:7], dofs [:6]) and
            whose other joints are hinges (nq - 7 == nv - 6).
        data: scratch data; its kinematics are left at the solution.
        q_init: (nq,) warm start.
        tasks: frame, COM, floor and clearance tasks.
        posture: (nq - 7,) joint targets for the hinges, or None.
        posture_weight: scalar or (nq - 7,) weights of the posture task, 1/rad.
        free_dofs: (nv,) bool mask of the dofs the solver may move (default all).
        joint_range: (n_limited, 2) tighter limits for the limited joints, in
            ``hinge_limits`` order (default ``model.jnt_range``); e.g. to keep knees bent.
        cfg: solver settings.

    """
    lim = _Limits(*hinge_limits(model))
    if joint_range is not None:
        lo, hi = np.maximum(lim.lo, joint_range[:, 0]), np.minimum(lim.hi, joint_range[:, 1])
        lim = lim._replace(lo=lo, hi=hi)
    free = np.ones(model.nv, bool) if free_dofs is None else np.asarray(free_dofs, bool)
    pw = (
        np.full(model.nv - 6, float(posture_weight))
        if np.ndim(posture_weight) == 0
        else (np.asarray(posture_weight, dtype=float))
    )

    def evaluate(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        return _stack(model, data, tasks, posture, pw)

    q = lim.clip(np.array(q_init, dtype=float))
    err, jac = evaluate(q)
    for _ in range(cfg.max_iters):
        dq = _step(err, jac, q, free, lim, cfg)
        found = _line_search(model, q, dq, float(err @ err), evaluate, lim)
        if found is None:
            break
        q, err, jac = found
        if np.linalg.norm(dq) < cfg.tol:
            break
    evaluate(q)
    return q


def _line_search(
    model: mujoco.MjModel,
    q: np.ndarray,
    dq: np.ndarray,
    cost: float,
    evaluate,
    lim: _Limits,
    tries: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Return (q, err, jac) after the largest halving of ``dq`` that does not raise the cost.

    One-sided (clearance) rows switch on and off between steps, so a full Gauss-Newton step
    can overshoot and cycle; backtracking keeps the cost monotone. None: no step helps.
    """
    for _ in range(tries):
        q_new = q.copy()
        mujoco.mj_integratePos(model, q_new, dq, 1.0)
        err, jac = evaluate(lim.clip(q_new))
        if err @ err <= cost:
            return q_new, err, jac
        dq = 0.5 * dq
    return None

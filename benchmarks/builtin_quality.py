"""Print the kinematic-quality figures of the built-in skills, and draw their filmstrips.

Builds the built-in library (keyframes + IK, deterministic) and prints, per skill: duration,
build time, largest stance-foot slide, deepest foot and body penetration, largest floor gap,
joint-limit excess, largest joint acceleration, smallest COM margin over the support (in
static standing frames, and in all standing frames), the smallest ZMP margin (MuJoCo
inverse dynamics) over the standing frames, the smallest whole-body COM margin over all
floor contacts while sitting with the back off the floor, and the distance of the first/last
frame to the default standing pose. The figures come from ``switch_app.motion.quality``, the
functions the tests use. With ``--render DIR`` it writes one filmstrip per skill (side and
front view of the collision capsules, matplotlib; no OpenGL needed)::

    OMP_NUM_THREADS=1 python benchmarks/builtin_quality.py [--json] [--render static/skills]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from switch_app.motion import builtin, quality  # noqa: E402
from switch_app.motion.clip import MotionClip  # noqa: E402
from switch_app.motion.keyframes import rig  # noqa: E402

COLUMNS = (
    ("duration_s", "dur s", "{:.2f}"),
    ("build_s", "build s", "{:.2f}"),
    ("max_foot_slide_cm", "slide cm", "{:.3f}"),
    ("max_foot_penetration_cm", "foot pen cm", "{:.3f}"),
    ("max_body_penetration_cm", "body pen cm", "{:.3f}"),
    ("max_floor_gap_cm", "gap cm", "{:.3f}"),
    ("max_joint_limit_excess_rad", "lim rad", "{:.1e}"),
    ("max_joint_accel_rad_s2", "acc rad/s2", "{:.1f}"),
    ("min_com_margin_cm", "COM cm", "{:.2f}"),
    ("static_frames", "static", "{:d}"),
    ("min_standing_com_margin_cm", "COM all cm", "{:.2f}"),
    ("min_zmp_margin_cm", "ZMP cm", "{:.2f}"),
    ("min_seated_support_margin_cm", "seated cm", "{:.2f}"),
    ("start_pose_dist", "start", "{:.3f}"),
    ("end_pose_dist", "end", "{:.3f}"),
)


def build_timed() -> tuple[dict[str, MotionClip], dict[str, float]]:
    """Build every built-in skill; return the clips and their build times (s)."""
    rig()  # compile the model once, outside the timings
    clips, times = {}, {}
    for name in builtin.SKILL_NAMES:
        t0 = time.perf_counter()
        make = getattr(builtin, name)
        clips[name] = make(clips["lie_down"]) if name == "get_up" else make()
        times[name] = time.perf_counter() - t0
    return clips, times


def table(rows: list[dict]) -> str:
    """Format the figures as a fixed-width table."""
    head = f"{'skill':<9}" + "".join(f"{h:>12}" for _, h, _ in COLUMNS)
    lines = [head, "-" * len(head)]
    for r in rows:
        cells = "".join(f"{fmt.format(r[k]):>12}" for k, _, fmt in COLUMNS)
        lines.append(f"{r['name']:<9}" + cells)
    return "\n".join(lines)


def render_filmstrip(clip: MotionClip, path: Path, panels: int = 8) -> None:
    """Draw ``panels`` evenly spaced frames of a clip: side view above, front view below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = rig()
    model, data = r.model, mujoco.MjData(r.model)
    frames = np.linspace(0, clip.num_frames - 1, panels).round().astype(int)
    fig, axes = plt.subplots(2, panels, figsize=(1.6 * panels, 4.6))
    for k, t in enumerate(frames):
        data.qpos[:] = clip.qpos()[t]
        mujoco.mj_kinematics(model, data)
        _draw_robot(axes[0, k], model, data, r.collision_geoms, axis=0)
        _draw_robot(axes[1, k], model, data, r.collision_geoms, axis=1)
        axes[0, k].set_title(f"{t / clip.fps:.1f} s", fontsize=8)
    fig.suptitle(f"{clip.name} ({clip.duration:.1f} s): side view (x-z), front view (y-z)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _draw_robot(
    ax, model: mujoco.MjModel, data: mujoco.MjData, geoms: tuple[int, ...], axis: int
) -> None:
    """Draw collision capsules/spheres and the kinematic tree projected on (``axis``, z)."""
    for g in geoms:
        c = data.geom_xpos[g]
        half = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
        is_capsule = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        seg = np.stack([c - half, c + half]) if is_capsule else np.stack([c, c])
        width = model.geom_size[g, 0] * 190.0  # radius in m -> line width in points
        ax.plot(seg[:, axis], seg[:, 2], color="#6a9fcf", lw=width, solid_capstyle="round")
    for b in range(2, model.nbody):
        p = model.body_parentid[b]
        ax.plot(data.xpos[[p, b], axis], data.xpos[[p, b], 2], color="k", lw=0.8)
    ax.axhline(0.0, color="#8b5a2b", lw=1.0)
    cx = data.xpos[1, axis]
    ax.set_xlim(cx - 0.75, cx + 0.75)
    ax.set_ylim(-0.05, 1.45)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def main() -> None:
    """Parse the flags, build, print the figures and optionally render the filmstrips."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--render", type=Path, default=None, help="write <skill>.png filmstrips here")
    args = ap.parse_args()
    t0 = time.perf_counter()
    clips, times = build_timed()
    total = time.perf_counter() - t0
    rows = [{**quality.skill_quality(c).as_dict(), "build_s": times[n]} for n, c in clips.items()]
    if args.json:
        print(json.dumps({"build_total_s": total, "skills": rows}, indent=2))
    else:
        print(table(rows))
        print(f"\nbuild total {total:.2f} s (one process, model compiled beforehand)")
    if args.render is not None:
        for name, clip in clips.items():
            render_filmstrip(clip, args.render / f"{name}.png")


if __name__ == "__main__":
    main()

"""TrackPlayer: the cursor over an installed track, world-frame targets (layer: scheduler)."""

from __future__ import annotations

import dataclasses

import numpy as np

from switch_app.graph.skill_graph import SkillGraph
from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar
from switch_app.scheduler.track import Track


def hold_still(ref: ReferenceFrame) -> ReferenceFrame:
    """Return ``ref`` with every velocity target zeroed (a held last frame)."""
    z = np.zeros_like
    return dataclasses.replace(
        ref,
        joint_vel=z(ref.joint_vel),
        body_lin_vel_w=z(ref.body_lin_vel_w),
        body_ang_vel_w=z(ref.body_ang_vel_w),
        com_lin_vel_w=z(ref.com_lin_vel_w),
    )


class TrackPlayer:
    """Replay one track step by step; the last step of a ``hold`` track is held still."""

    def __init__(self, table: FrameTable, track: Track) -> None:
        self.table = table
        self.install(track)

    def install(self, track: Track) -> None:
        """Start ``track`` at its step 0.

        When the track opens with entry buffers, the next :meth:`advance` is skipped so the
        tracker sees every buffer step (kappa n first).
        """
        self.track, self.i = track, 0
        self._skip = track.entry_buffers > 0
        self._ref: ReferenceFrame | None = None

    def advance(self) -> None:
        """Move one step on (clamped at the last step)."""
        if self._skip:
            self._skip = False
        elif self.i < self.track.length - 1:
            self.i += 1
            self._ref = None

    @property
    def holding(self) -> bool:
        """Whether the cursor holds the last frame of a non-looping skill."""
        return self.track.end == "hold" and self.i >= self.track.length - 1

    @property
    def steps_left(self) -> int:
        """Steps between the cursor and the track's last step."""
        return self.track.length - 1 - self.i

    @property
    def frame(self) -> int:
        """Global frame id of the current target."""
        return int(self.track.frame[self.i])

    @property
    def kappa(self) -> int:
        """Buffer steps left at the cursor (0 outside buffers)."""
        return int(self.track.kappa[self.i])

    @property
    def allowance(self) -> float:
        """Return the d added to A and B at the cursor (planned buffer gaps)."""
        return float(self.track.allowance[self.i])

    def frame_node(self, num_frames: int) -> int:
        """Return the graph frame node at the cursor, or -1 on a buffer step."""
        node = int(self.track.node[self.i])
        return node if 0 <= node < num_frames else -1

    def transform(self) -> tuple[float, np.ndarray]:
        """Return the planar transform (yaw, xy) of the cursor's segment."""
        return self.track.transform(self.i)

    def current(self) -> ReferenceFrame:
        """Return the (1,) world-frame target at the cursor (cached until it moves)."""
        if self._ref is None:
            ref = self._target(self.i)
            self._ref = hold_still(ref) if self.holding else ref
        return self._ref

    def _target(self, i: int) -> ReferenceFrame:
        """Return the (1,) world-frame target of track step ``i``."""
        tr = self.track
        ref = self.table.gather(tr.frame[i : i + 1], tr.kappa[i : i + 1])
        yaw, xy = tr.transform(i)
        return apply_planar(ref, np.array([yaw]), xy[None])

    def ahead(self, steps: int) -> ReferenceFrame:
        """Return the (1,) world-frame target ``steps`` advances on (clamped at the track's end).

        An entry buffer's first step is shown twice (``install``), so one advance fewer moves.
        """
        return self._target(min(self.i + max(0, steps - int(self._skip)), self.track.length - 1))

    def describe(self, graph: SkillGraph) -> dict:
        """Return the cursor as plain data: graph node (-1: entry buffer), skill, frame, kappa."""
        return {
            "node": int(self.track.node[self.i]),
            "skill": graph.skill_names[graph.frame_skill[self.frame]],
            "frame": int(graph.frame_index[self.frame]),
            "kappa": self.kappa,
            "step": self.i,
        }

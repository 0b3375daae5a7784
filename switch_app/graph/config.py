"""GraphCfg: every setting that shapes a skill graph and so its cache key (layer: graph)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass
from typing import Literal

BufferRule = Literal["skillmimic", "linear", "none"]

HOLD_COST = 1e6
"""Deployment cost added to a hop out of a ``GraphCfg.hold`` range: more than any path."""

_FRAME_RANGE = re.compile(r"^(?P<skill>[^@\s]+)@(?P<lo>\d+)-(?P<hi>\d+)$")


def parse_frame_range(spec: str, where: str) -> tuple[str, int, int]:
    """Return (skill, lo, hi) of ``skill@lo-hi`` (local frames, lo <= hi); refuse other forms.

    ``where`` names the setting in the error, e.g. ``graph.hold``.
    """
    m = _FRAME_RANGE.match(spec)
    if m is None or int(m["lo"]) > int(m["hi"]):
        raise ValueError(
            f"{where}: {spec!r} is not a frame range; expected 'skill@lo-hi' with lo <= hi, "
            "e.g. 'dance@180-195'"
        )
    return m["skill"], int(m["lo"]), int(m["hi"])


@dataclass(frozen=True)
class GraphCfg:
    """Skill-graph construction settings (features, cross-skill edges, buffers, costs).

    Distances are in the units of the paper's d: rad for joint positions, rad/s for joint
    velocities and m for body positions, summed as L1 norms (each term times its scale).
    """

    joint_pos_scale: float = 1.0
    """Weight of ||q_m - q_n||_1 in d (1 / rad); the paper's plain sum uses 1."""
    joint_vel_scale: float = 1.0
    """Weight of ||qdot_m - qdot_n||_1 in d (s / rad); the paper uses 1."""
    body_pos_scale: float = 1.0
    """Weight of ||p_m - p_n||_1 over the tracked bodies' local positions in d (1 / m)."""
    neighbours_per_skill: int = 1
    """Nearest frames kept per (source frame, other skill) pair; the paper keeps 1."""
    source_stride: int = 5
    """Only every ``source_stride``-th frame of a skill (and its last) sources cross-skill
    edges, in frames (5 frames = 0.1 s at 50 fps)."""
    max_distance: float = 100.0
    """Cross-skill edges with d above this are dropped (d units); ``inf`` keeps all. The
    default is the gap at which the default buffer rule reaches its cap."""
    max_root_height_gap: float = 0.25
    """Cross-skill edges whose root (pelvis) heights differ by more than this are dropped (m);
    ``inf`` disables the gate. The paper's d weighs 1 m of height like 1 rad of one joint, so a
    lying frame and a standing one can be "near" (d ~ 18 in the built-in library); no buffer of
    at most ``max_buffer_nodes`` steps bridges such a gap, a get-up skill must."""
    max_tilt_gap: float = 0.6
    """Cross-skill edges whose roots are tilted apart by more than this are dropped
    (``|g_a - g_b|`` of the unit gravity directions in the two root frames, 0 to 2: 1.0 is 60
    deg); ``inf`` disables the gate. d is yaw- and tilt-free, so a body lying face down and one
    lying on its back with the same joints are near; a buffer cannot turn the body over, a
    roll must. The built-in hops differ by at most 0.52."""
    buffer_rule: BufferRule = "skillmimic"
    """How many buffer nodes a gap d gets: ``skillmimic`` (s = 10**(-d / buffer_distance_scale),
    N = 0 if s > 0.5 else min(-floor(log10 s), max_buffer_nodes)), ``linear``
    (N = ceil((d - buffer_free_distance) / buffer_distance_scale)) or ``none``."""
    buffer_distance_scale: float = 10.0
    """Distance per buffer node (d units): one decade of similarity for ``skillmimic``, one
    node for ``linear``."""
    buffer_free_distance: float = 3.0
    """``linear`` rule only: gaps up to this distance get no buffer nodes (d units)."""
    max_buffer_nodes: int = 10
    """Cap on buffer nodes per cross-skill edge (steps; 10 steps = 0.2 s at 50 fps)."""
    switch_penalty: float = 100.0
    """lambda_sw: deployment cost added to every cross-skill hop (in consecutive-step units,
    as c = 1 per consecutive edge). 100 (2 s of frames): a hop must save more than 2 s of a
    skill's own frames. With 10, Graph-Search from lying to walk made 7 hops bouncing between
    lie_down and get_up frames; with 30 it left get_up mid-rise through kungfu's horse stance
    and kick's last frames (two hops in 0.1 s), which the session-4 policy fails: push
    recovery 0 / 10 at 30, 3 / 10 stood up and resumed the kick at 100 (levels SSR 80 / 80 /
    55 % at 30, 90 / 75 / 55 % at 100, n = 20)."""
    hop_distance_weight: float = 5.0
    """w_d: deployment cost of a hop's gap per d unit (the paper's cost is d: w_d = 1). A
    consecutive frame costs 1, so at 1 a hop pays off whenever its gap is smaller than the
    frames it skips: from get_up to stand the planner left get_up 1.4 s before its end, mid
    rise, for dance's first frame (d = 22.4, 3 buffer steps), where the policy fell; at 3 it
    plays get_up to frame 735 and hops with d = 0.9. Same policy (v14 at 1.98 M), same trials
    (20 per level): SSR 90 / 80 / 75 % at 1, 100 / 85 / 90 % at 3; push recovery 6 / 10 at
    both. At 3 the plan from get_up's lying and sitting frames to stand still left get_up at
    frame 590 (root at 0.32 m, mid-rise) for kungfu's frame 258 (d = 14.6, 2 buffer steps):
    it saved 4 s of frames and cost 23 less than playing get_up to frame 735 and hopping to
    kungfu's end with d = 0.44. The same policy fell on that hop on the 2-core AMD machines of
    session 8. At 5 every plan out of get_up's first 10 s waits until the root is above
    0.7 m (``tests/graph/test_graph_builtin_plans.py``). Same policy, same 50 trials per
    level, one machine kind: SSR 94 / 88 / 84 % at 3, 98 / 90 / 90 % at 5, 96 / 90 / 88 % at
    8; push recovery 18 / 30 at 3 and 5. Training samples hops by failure rate, not by this
    cost."""
    hop_height_free: float = 0.05
    """Root (pelvis) height gap a hop bridges at no extra deployment cost, m."""
    hop_height_weight: float = 2500.0
    """Deployment cost per m of a hop's root-height gap beyond ``hop_height_free`` (in
    consecutive-step units; 0 = off). A hop's buffers last at most 0.2 s, and d weighs the
    height like one joint, so at 0 the planner took kungfu's horse stance (root 0.56 m) into
    lie_down's squat (0.40 m) with 2 buffer steps: a 16 cm drop in 0.06 s that sat the robot
    down hard. From kungfu frames 150-216 commanded to get_up, v29 was e-stopped on that hop
    in 8 of 12 trials, and in 0 of 12 with the hops into lie_down's squat removed (it then
    plays kungfu to its end and enters lie_down standing). 2500 makes the 16 cm gap cost
    275, more than the 2-5 s of frames the hop saves; a 5 cm gap stays free. v29, 50 level
    trials a level at seeds 0 and 1: e-stops 46 -> 34 (hard, seed 0: 18 -> 8), SSR 281 -> 283
    of 300; push recovery unchanged (39 of 60, seeds 7 and 8). Training samples hops by
    failure rate, so this changes no training edge."""
    hop_vz_free: float = 0.1
    """Root vertical-velocity gap a hop bridges at no extra deployment cost, m/s."""
    hop_vz_weight: float = 1500.0
    """Deployment cost per m/s of a hop's root vertical-velocity gap beyond ``hop_vz_free``
    (0 = off). d has the joints' velocities but not the root's, so after the height cost the
    planner still took kungfu's horse stance (still, 0.56 m) into lie_down frame 63, where the
    reference passes 0.56 m sinking at 0.34 m/s: the robot sank faster, landed on its seat and
    tipped back (3 of the failed seed-0 level trials reach get_up only through that fall).
    1500 with 0.1 m/s free makes that 0.34 m/s gap cost 360. v29, 300 level trials (seeds 0,
    1), on top of the height cost: e-stops 34 -> 30, E_g-mpbpe 0.109 -> 0.107 m, SSR 283
    both; push recovery unchanged (39 of 60)."""
    count_buffer_steps: bool = True
    """Deployment cost of a hop with N buffer nodes is d + lambda_sw + N (each buffer step
    costs 1 like a consecutive step) when True, and d + lambda_sw when False."""
    hold: tuple[str, ...] = ()
    """Frame ranges ``skill@lo-hi`` (local frames) the scheduler plays through: a hop out of
    them costs ``HOLD_COST`` more at deployment, so a plan leaves the skill after ``hi``
    (training still samples those hops; they stay in the graph). For a closing segment the
    planner would otherwise skip: kick-v2-restance's get_up ends with a step that sets the
    feet apart again, and every plan out of get_up (in v117's level and push trials) hopped
    at frame 735, before it. Played (``get_up@700-925``), the step cost v117 at 3.29 M its
    pushes: 11 of 30 resumed on seed 7 against 30 without, the e-stops in the step itself."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "hold", tuple(self.hold))  # JSON gives a list
        for spec in self.hold:
            parse_frame_range(spec, "graph.hold")
        if self.neighbours_per_skill < 1 or self.source_stride < 1:
            raise ValueError("neighbours_per_skill and source_stride must be >= 1")
        if self.max_buffer_nodes < 0 or self.buffer_distance_scale <= 0:
            raise ValueError("max_buffer_nodes must be >= 0 and buffer_distance_scale > 0")
        if self.switch_penalty < 0 or math.isnan(self.max_distance):
            raise ValueError("switch_penalty must be >= 0 and max_distance a number")
        if not self.hop_distance_weight >= 0:
            raise ValueError("hop_distance_weight must be >= 0")
        gaps = (self.hop_height_free, self.hop_height_weight, self.hop_vz_free, self.hop_vz_weight)
        if not all(x >= 0 for x in gaps):
            raise ValueError("hop_height_* and hop_vz_* must be >= 0")
        if self.buffer_rule not in ("skillmimic", "linear", "none"):
            raise ValueError(f"unknown buffer_rule '{self.buffer_rule}'")

    def to_json(self) -> str:
        """Return a canonical JSON form (sorted keys) used in the cache key.

        An empty ``hold`` is left out, so the configs of graphs cached before it existed keep
        their keys.
        """
        fields = dataclasses.asdict(self)
        if not fields["hold"]:
            del fields["hold"]
        return json.dumps(fields, sort_keys=True)

    @staticmethod
    def from_json(text: str) -> GraphCfg:
        """Rebuild a config written by :meth:`to_json`."""
        return GraphCfg(**json.loads(text))

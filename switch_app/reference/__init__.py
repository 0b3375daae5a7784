"""Reference frames and sources: the planning-simulation interface (layer: reference)."""

from switch_app.reference.frame import FrameTable as FrameTable
from switch_app.reference.frame import ReferenceFrame as ReferenceFrame
from switch_app.reference.frame import apply_planar as apply_planar
from switch_app.reference.frame import keypoint_names as keypoint_names
from switch_app.reference.players import Trajectory as Trajectory
from switch_app.reference.players import TrajectoryPlayer as TrajectoryPlayer
from switch_app.reference.players import augmented_trajectory as augmented_trajectory
from switch_app.reference.players import planar_align as planar_align
from switch_app.reference.players import single_skill_trajectory as single_skill_trajectory
from switch_app.reference.source import ReferenceSource as ReferenceSource

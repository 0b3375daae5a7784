"""Canonical motion clips, importers, manifests and the built-in skills (layer: motion)."""

from switch_app.motion.clip import MotionClip as MotionClip
from switch_app.motion.clip import MotionError as MotionError
from switch_app.motion.clip import load_clip as load_clip
from switch_app.motion.clip import save_clip as save_clip
from switch_app.motion.kinematics import POLICY_FPS as POLICY_FPS
from switch_app.motion.kinematics import ContactLabelCfg as ContactLabelCfg
from switch_app.motion.kinematics import clip_from_qpos as clip_from_qpos
from switch_app.motion.library import MotionLibrary as MotionLibrary
from switch_app.motion.manifest import load_library as load_library
from switch_app.motion.manifest import save_library as save_library

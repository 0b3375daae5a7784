"""Training presets: what the shipped library needs of them."""

from __future__ import annotations

from switch_app.motion.builtin import builtin_library
from switch_app.train.config import PRESETS


def test_training_episodes_can_play_every_builtin_clip_to_its_end():
    """A start on a fall must reach the end of get_up's rise before the episode times out."""
    longest = max(clip.duration for clip in builtin_library().clips)
    for name, make in PRESETS.items():
        assert make().env.max_episode_s > longest, name

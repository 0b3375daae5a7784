"""MotionLibrary: an ordered set of named skills and its content hash (layer: motion)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from switch_app.motion.clip import MotionClip, MotionError


@dataclass(frozen=True, eq=False)
class MotionLibrary:
    """Skills in a fixed order; skill i is ``clips[i]`` and is named ``clips[i].name``."""

    name: str
    """Library name (``builtin`` or the folder name)."""
    clips: tuple[MotionClip, ...]
    """One clip per skill, all at the same fps."""

    def __post_init__(self) -> None:
        names = [c.name for c in self.clips]
        if len(set(names)) != len(names):
            raise MotionError(f"library '{self.name}': duplicate skill names in {names}")
        if not self.clips:
            raise MotionError(f"library '{self.name}': no skills")
        fps = {c.fps for c in self.clips}
        if len(fps) != 1:
            raise MotionError(f"library '{self.name}': skills have different fps {sorted(fps)}")

    @property
    def skill_names(self) -> tuple[str, ...]:
        """Skill names in library order."""
        return tuple(c.name for c in self.clips)

    @property
    def fps(self) -> float:
        """Common frame rate of all skills."""
        return self.clips[0].fps

    def __getitem__(self, name: str) -> MotionClip:
        for c in self.clips:
            if c.name == name:
                return c
        raise KeyError(f"library '{self.name}' has no skill '{name}' (has {self.skill_names})")

    def __len__(self) -> int:
        return len(self.clips)

    def content_hash(self) -> str:
        """Return a sha256 over the skills' data in order (file names and mtimes play no part)."""
        h = hashlib.sha256()
        for c in self.clips:
            h.update(c.content_hash().encode())
        return h.hexdigest()

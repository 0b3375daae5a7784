"""ReferenceSource: the one interface between planning and simulation (layer: reference).

The tracking env reads its targets only through this protocol, so the same env code trains
on graph-augmented trajectories (``TrajectoryPlayer``) and runs live on the online scheduler.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from switch_app.reference.frame import ReferenceFrame


@runtime_checkable
class ReferenceSource(Protocol):
    """Per-env reference targets advanced one policy step at a time.

    Shapes: N = ``num_envs``; frames as in :class:`ReferenceFrame`.
    """

    num_envs: int

    def reset(self, env_ids: np.ndarray) -> None:
        """Start new references for ``env_ids`` (M,); ``current()`` then gives their start."""
        ...

    def step(self) -> None:
        """Advance every env's reference by one policy step."""
        ...

    def current(self) -> ReferenceFrame:
        """Return the (N,) targets of the current step, in the world frame."""
        ...

    def ahead(self, steps: int) -> ReferenceFrame:
        """Return the (N,) targets ``steps`` policy steps on, as far as they are known now.

        A reference that ends sooner gives its last frame; a scheduler gives what its
        installed track plays (a replan may change it). Only a policy whose observation has
        a lookahead (``ObsCfg.lookahead``) asks.
        """
        ...

    def finished(self) -> np.ndarray:
        """Return (N,) bool: the reference has no further frame (a time-out, not a failure)."""
        ...

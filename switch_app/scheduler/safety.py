"""E-stop bookkeeping: damping time, stationarity and release (layer: scheduler).

Paper Sec. III-C, Problem B: during an e-stop the runtime damps the robot; recovery is
planned once the system is stationary (root angular and linear speed and every joint speed
below thresholds for ``stationary_hold_s``), at least ``estop_min_s`` after the stop, and,
for a user e-stop, after ``Release``.
"""

from __future__ import annotations

import numpy as np

from switch_app.scheduler.config import SchedulerCfg


def is_stationary(qvel: np.ndarray, cfg: SchedulerCfg) -> bool:
    """Return whether a MuJoCo qvel (35,) (root lin 3, root ang 3, joints 29) is still."""
    qvel = np.asarray(qvel, np.float64)
    return bool(
        np.linalg.norm(qvel[3:6]) <= cfg.stationary_ang_vel
        and np.linalg.norm(qvel[0:3]) <= cfg.stationary_lin_vel
        and np.max(np.abs(qvel[6:]), initial=0.0) <= cfg.stationary_joint_vel
    )


class EStopState:
    """One e-stop: when and why it started, whether it is released, how long it was still."""

    def __init__(self, t: float, reason: str, user: bool) -> None:
        self.since = t
        self.reason = reason
        self.user = user
        self.released = not user
        self.still_since: float | None = None
        self.retry_at = -np.inf

    def update(self, qvel: np.ndarray, t: float, cfg: SchedulerCfg) -> bool:
        """Track stationarity at time t (s); return whether recovery may be planned now."""
        if is_stationary(qvel, cfg):
            self.still_since = t if self.still_since is None else self.still_since
        else:
            self.still_since = None
        return (
            self.released
            and self.still_since is not None
            and t - self.still_since >= cfg.stationary_hold_s
            and t - self.since >= cfg.estop_min_s
            and t >= self.retry_at
        )

    def summary(self, t: float) -> dict:
        """Return plain data for snapshots."""
        return {
            "reason": self.reason,
            "user": self.user,
            "released": self.released,
            "elapsed_s": t - self.since,
            "still_s": 0.0 if self.still_since is None else t - self.still_since,
        }

"""E-stop stationarity, minimum damping time, release; config validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from switch_app.scheduler import EStopState, SchedulerCfg, is_stationary, make_planner_cfg

CFG = SchedulerCfg(stationary_hold_s=0.5, estop_min_s=1.0)


def test_is_stationary_checks_root_angular_linear_and_joint_speeds():
    still = np.zeros(35)
    assert is_stationary(still, CFG)
    for i, v in [(4, 0.31), (0, 0.21), (20, -0.51)]:  # ang (rad/s), lin (m/s), joint (rad/s)
        q = still.copy()
        q[i] = v
        assert not is_stationary(q, CFG), i


def test_recovery_needs_min_time_and_a_stationary_hold():
    est = EStopState(t=0.0, reason="tracking_diverged", user=False)
    moving = np.full(35, 1.0)
    assert not est.update(moving, 0.2, CFG)
    assert not est.update(np.zeros(35), 0.4, CFG)  # still since 0.4
    assert not est.update(np.zeros(35), 0.9, CFG)  # held 0.5 s but < estop_min_s
    assert est.update(np.zeros(35), 1.0, CFG)
    assert not est.update(moving, 1.1, CFG)  # moving again resets the hold
    assert not est.update(np.zeros(35), 1.2, CFG)


def test_user_estop_waits_for_release():
    est = EStopState(t=0.0, reason="user", user=True)
    for t in np.arange(0.0, 3.0, 0.1):
        assert not est.update(np.zeros(35), float(t), CFG)
    est.released = True
    assert est.update(np.zeros(35), 3.0, CFG)
    est.retry_at = 3.5
    assert not est.update(np.zeros(35), 3.1, CFG)


def test_cfg_validates_and_overrides_the_planner_cfg():
    with pytest.raises(ValueError):
        SchedulerCfg(A=5.0, B=5.0)
    with pytest.raises(ValueError):
        SchedulerCfg(tau=0.0)
    p = make_planner_cfg(dataclasses.replace(CFG, tau=0.3, k=4, lambda_cost=2.0))
    assert (p.target_fraction, p.top_k, p.cost_weight) == (0.3, 4, 2.0)

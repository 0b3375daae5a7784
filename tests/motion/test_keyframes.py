"""Timeline sampling: minimum-jerk rests at plain keys, via keys passed in motion."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.motion.keyframes import Timeline, min_jerk

DT = 1e-4


def _timeline() -> Timeline:
    """x: 0 -> 1 over 1 s, then 1 -> 3 over 2 s (a key at rest at t = 1)."""
    tl = Timeline({"x": np.zeros(1)})
    tl.move(1.0, x=np.ones(1))
    tl.move(2.0, x=np.array([3.0]))
    return tl


def _x(tl: Timeline, t) -> np.ndarray:
    return tl.sample(np.atleast_1d(np.asarray(t, float)))["x"][:, 0]


def test_plain_keys_are_minimum_jerk_rests():
    tl = _timeline()
    t = np.linspace(0.0, 1.0, 11, endpoint=False)
    np.testing.assert_allclose(_x(tl, t), min_jerk(t), atol=1e-12)
    v = (_x(tl, 1.0 + DT) - _x(tl, 1.0 - DT)) / (2 * DT)
    assert abs(v[0]) < 1e-6


def test_a_via_key_is_reached_in_motion_with_smooth_velocity():
    tl = _timeline()
    tl.pass_through(1.0, "x")
    assert _x(tl, 1.0)[0] == pytest.approx(1.0)  # the via value, exactly at its time
    v = lambda t: (_x(tl, t + DT) - _x(tl, t - DT))[0] / (2 * DT)  # noqa: E731
    assert v(1.0) == pytest.approx(1.0, rel=1e-3)  # Catmull-Rom: (3 - 0) / (3 - 0) per s
    assert v(1.0 - 10 * DT) == pytest.approx(v(1.0 + 10 * DT), rel=1e-2)  # no velocity jump
    a = lambda t: (_x(tl, t + DT) - 2 * _x(tl, t) + _x(tl, t - DT))[0] / DT**2  # noqa: E731
    assert abs(a(1.0 - 5 * DT)) < 0.1 and abs(a(1.0 + 5 * DT)) < 0.1  # zero acceleration
    assert abs(v(DT)) < 1e-3 and abs(v(3.0 - DT)) < 1e-3  # the end keys still rest
    assert _x(tl, 3.0)[0] == pytest.approx(3.0)


def test_pass_through_needs_an_inner_key_at_that_time():
    tl = _timeline()
    for t in (0.0, 3.0, 0.5):
        with pytest.raises(ValueError, match="no inner key"):
            tl.pass_through(t, "x")

"""Runtime in MuJoCo: a switch installs a path; a fall e-stops, damps, recovers via get_up.

No trained policy here (zero residual on PD + balance prior), so the robot cannot get up by
itself; the test asserts the scheduler's decisions, as issue 5 asks before a policy exists.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from switch_app.eval.runtime import EStop, Push, Runtime, SwitchSkill
from switch_app.motion.builtin import builtin_library
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy


@pytest.fixture(scope="module")
def runtime():
    rt = Runtime(builtin_library())
    yield rt
    rt.close()


def _run(rt, n):
    events = []
    for _ in range(n):
        events += rt.tick()["events"]
    return events


def test_switch_push_estop_and_recovery_plan(runtime):
    rt = runtime
    _run(rt, 10)
    rt.submit(SwitchSkill("kick"))
    events = _run(rt, 2)
    installed = [e for e in events if e["type"] == "path_installed"]
    assert installed and installed[-1]["target"].startswith("kick")
    assert installed[-1]["segments"][-1][0] == "kick"
    # A 500 N push from the front knocks the PD-only robot over -> e-stop with damping.
    rt.submit(Push((-500.0, 0.0, 0.0), 0.2))
    events = _run(rt, 150)
    assert any(e["type"] == "estop" for e in events)
    assert rt.snapshot()["qpos"][2] < 0.4
    # Stationary on the floor -> a recovery plan back to kick that goes through get_up.
    events += _run(rt, 200)
    rec = [e for e in events if e["type"] == "path_installed" and e["trigger"] == "recovery"]
    assert rec, [e["type"] for e in events]
    skills = [s[0] for s in rec[0]["segments"]]
    assert "get_up" in skills and skills[-1] == "kick"


def test_damping_overrides_policy_targets(runtime, monkeypatch):
    rt = runtime
    rt.submit(EStop())
    rt.tick()
    assert rt.scheduler.damping
    # During the e-stop the PD targets are the measured joints (only Kd acts), every tick.
    sent, step = [], rt.env.step

    def spy(action, targets=None):
        sent.append((rt.env.robot_state().joint_pos[0].copy(), targets))
        return step(action, targets)

    monkeypatch.setattr(rt.env, "step", spy)
    _run(rt, 5)
    assert len(sent) == 5
    for measured, targets in sent:
        np.testing.assert_array_equal(targets[0], measured)
    # So the robot comes to rest wherever it was (here rolling on the floor after the
    # previous test's get-up attempt: 0.2-0.3 rad/s for the first 2 s, then still).
    _run(rt, 245)
    assert np.abs(rt.snapshot()["qvel"][6:]).mean() < 0.05


def test_commands_from_threads_apply_at_tick_boundaries(runtime):
    rt = runtime
    stop = threading.Event()
    th = threading.Thread(target=rt.run, args=(stop, 20.0), daemon=True)
    th.start()
    for name in ("stand", "dance"):
        threading.Thread(target=rt.submit, args=(SwitchSkill(name),)).start()
    time.sleep(0.3)
    stop.set()
    th.join(timeout=5)
    assert not th.is_alive()
    assert rt.scheduler.snapshot()["commanded_skill"] in ("stand", "dance")


def test_stale_onnx_export_is_refreshed(tmp_path):
    """Pins a bug: --onnx ran a policy.onnx exported from an older checkpoint.pt."""
    import torch

    from switch_app.eval.runtime import _fresh_onnx
    from switch_app.policy.policy import Policy, onnx_metadata

    def save(iteration):
        torch.manual_seed(iteration)
        state = {
            "mlp.0.weight": torch.randn(8, 6),
            "mlp.0.bias": torch.randn(8),
            "mlp.2.weight": torch.randn(29, 8),
            "mlp.2.bias": torch.randn(29),
        }
        ckpt = {"actor": state, "metadata": {}, "iteration": iteration, "env_steps": 10}
        torch.save(ckpt, tmp_path / "checkpoint.pt")
        return Policy.load(tmp_path / "checkpoint.pt")

    onnx = tmp_path / "policy.onnx"
    _fresh_onnx(save(1), onnx)
    mtime = onnx.stat().st_mtime_ns
    _fresh_onnx(Policy.load(tmp_path / "checkpoint.pt"), onnx)
    assert onnx.stat().st_mtime_ns == mtime  # up to date: not exported again
    newer = save(2)
    _fresh_onnx(newer, onnx)
    assert onnx_metadata(onnx)["iteration"] == 2
    newer.use_onnx(onnx)
    x = np.zeros((1, 6), np.float32)
    np.testing.assert_allclose(
        newer.act(x), newer.actor(torch.from_numpy(x)).detach().numpy(), atol=1e-5
    )


def _policy_with(tmp_path, settings):
    import torch

    from switch_app.policy.policy import Policy

    state = {"mlp.0.weight": torch.zeros(8, 6), "mlp.0.bias": torch.zeros(8)}
    state.update({"mlp.2.weight": torch.zeros(29, 8), "mlp.2.bias": torch.zeros(29)})
    torch.save({"actor": state, "metadata": {"scheduler": settings}}, tmp_path / "p.pt")
    return Policy.load(tmp_path / "p.pt")


def test_a_policys_scheduler_settings_fill_the_fields_left_at_default(tmp_path):
    from switch_app.eval.runtime import policy_scheduler
    from switch_app.policy.policy import PolicyError
    from switch_app.scheduler import SchedulerCfg

    pol = _policy_with(tmp_path, {"recovery_B": 24.0, "recovery_B_skills": ["roll_over"], "A": 5})
    cfg, taken = policy_scheduler(SchedulerCfg(A=4.0), pol)  # A passed by the user: it wins
    assert (cfg.recovery_B, cfg.recovery_B_skills, cfg.A) == (24.0, ("roll_over",), 4.0)
    assert taken == {"recovery_B": 24.0, "recovery_B_skills": ("roll_over",)}
    assert policy_scheduler(SchedulerCfg(), _policy_with(tmp_path, {}))[1] == {}
    with pytest.raises(
        PolicyError, match=r"p.pt: metadata 'scheduler': SchedulerCfg has no field 'b'"
    ):
        policy_scheduler(SchedulerCfg(), _policy_with(tmp_path, {"b": 20}))
    with pytest.raises(PolicyError, match=r"'planner_cfg' takes a value or a list"):
        policy_scheduler(SchedulerCfg(), _policy_with(tmp_path, {"planner_cfg": {"top_k": 3}}))
    with pytest.raises(PolicyError, match=r"metadata 'scheduler': need recovery_B > A"):
        policy_scheduler(SchedulerCfg(), _policy_with(tmp_path, {"recovery_B": 2.0}))


def test_from_checkpoint_runs_the_scheduler_with_the_policys_settings(tmp_path):
    import shutil

    from switch_app import paths
    from switch_app.policy.policy import set_scheduler_settings

    ckpt = tmp_path / "checkpoint.pt"
    shutil.copy(paths.POLICIES_DIR / "default" / "checkpoint.pt", ckpt)
    set_scheduler_settings(ckpt, {"stall_replans": 5, "drift_lag_s": 1.0})
    rt = Runtime.from_checkpoint(ckpt, load_library(Policy.load(ckpt).trained_motions()))
    try:
        assert (rt.scheduler.cfg.stall_replans, rt.scheduler.cfg.drift_lag_s) == (5, 1.0)
        assert rt.policy_settings == {"stall_replans": 5, "drift_lag_s": 1.0}
    finally:
        rt.close()


def test_a_library_other_than_the_trained_one_is_noted(tmp_path, runtime):
    """Same skills, other frames (an edited clip, or roll_over recorded on another machine):
    the runtime runs, and says so."""
    import shutil

    import torch

    from switch_app import paths

    ckpt = tmp_path / "checkpoint.pt"
    shutil.copy(paths.POLICIES_DIR / "default" / "checkpoint.pt", ckpt)
    library = load_library(Policy.load(ckpt).trained_motions())
    saved = torch.load(ckpt, weights_only=True)
    saved["metadata"]["library_hash"] = library.content_hash()
    torch.save(saved, ckpt)
    rt = Runtime.from_checkpoint(ckpt, library)
    try:
        assert rt.library_note() is None
        rt.policy.metadata["library_hash"] = "0" * 64
        note = rt.library_note()
        assert f"{library.content_hash()[:8]}" in note and "00000000" in note
        assert str(ckpt) in note
    finally:
        rt.close()
    assert runtime.library_note() is None  # no policy, nothing to compare

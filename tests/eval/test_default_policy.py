"""The shipped default policy does what the README says it does, live through the scheduler.

A regression check on ``policies/default/checkpoint.pt``: a checkpoint that was retrained,
replaced or broken, or a change to the env, scheduler or built-in library the policy no
longer fits, fails here before a user sees a falling robot in ``switch-app``. Each trial is
the eval suite's (MuJoCo, the online scheduler, the failure rule of ``switch eval``), with
the hold after the switch long enough to play the commanded skill to its end.
"""

from __future__ import annotations

import numpy as np
import pytest

from switch_app import paths
from switch_app.eval.levels import TrialPlan
from switch_app.eval.trials import PolicySpec, TrialCfg, TrialTask, run_task
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy

DEFAULT = paths.POLICIES_DIR / "default" / "checkpoint.pt"

pytestmark = pytest.mark.skipif(not DEFAULT.is_file(), reason=f"{DEFAULT} is not there")

MOTIONS = Policy.load(DEFAULT).trained_motions() if DEFAULT.is_file() else "builtin"
"""The built-in library the shipped policy was trained on, which ``switch-app`` runs it on."""
SPEC = PolicySpec("default", str(DEFAULT), MOTIONS)


def library():
    return load_library(MOTIONS)


HELD = ("stand", "kungfu", "kick", "lie_down")
"""Skills the shipped policy (v77 at 3.35 M on builtin-roll, session 31; v73, v66, v29 and v14
before it) switches into from stand live and plays to their end without a fall or an
e-stop (walk and dance, 13 s each, did too for v66; left out for time); the session-3
policy held only stand and kungfu (its lie_down was e-stopped three times). Held is not
performed: v77 keeps its kicking foot on the floor through the kick (session 35,
``benchmarks/balance_trace.py``), which no check here measures."""


@pytest.mark.parametrize("skill", HELD)
def test_default_policy_switches_from_stand_and_plays_the_skill_through(skill):
    clip_s = library()[skill].duration
    start = "walk" if skill == "stand" else "stand"
    plan = TrialPlan("easy", 0, start, 0, (skill,))
    cfg = TrialCfg(settle_s=0.5, timeout_s=3.0, hold_s=clip_s + 0.5, series_trials=0)
    result = run_task(TrialTask(SPEC, plan, cfg))
    assert result.success, (result.failed_at, result.marks)
    assert result.falls == 0 and result.estops == 0
    assert result.duration > clip_s  # the whole clip was played, not just reached


def test_default_policy_gets_up_from_lying_and_stands():
    """get_up from its first (lying) frame, commanded to stand: the whole get-up, then stand."""
    plan = TrialPlan("easy", 0, "get_up", 0, ("stand",))
    clip_s = library()["get_up"].duration
    cfg = TrialCfg(settle_s=0.5, timeout_s=clip_s + 2.0, hold_s=2.0, series_trials=0)
    result = run_task(TrialTask(SPEC, plan, cfg))
    assert result.success, (result.failed_at, result.marks)  # stand reached, nothing failed
    assert result.estops == 0
    # A robot lagging its reference in the rise counts as fallen; then it must have stood up
    # (a policy that keeps up has no fall to stand up from: stood_up is False for it).
    assert result.falls == 0 or result.stood_up


FACE_DOWN_S = 40.0
"""Sim seconds a face-down robot gets to stand: v66 stood after 22-38 s from each of the first
10 face-down training states (session 24); v29, with no roll, from 1 of them."""


def test_default_policy_gets_up_from_face_down_through_roll_over():
    """Dropped face down while standing: e-stop, damping, then a recovery plan through
    roll_over and get_up, and the robot stands again, through the live runtime."""
    from switch_app.eval.runtime import Runtime
    from switch_app.eval.trials import landing
    from switch_app.sim.fallen import load_fallen_states

    library_ = library()
    if "roll_over" not in library_.skill_names:
        pytest.skip(f"the default policy's library ({MOTIONS}) has no roll_over")
    states = load_fallen_states(paths.REPO_ROOT / "robots" / "g1" / "fallen_states.npz")
    front = [landing(q) == "front" for q in states.qpos[:, 3:7]]  # as push-recovery counts
    face_down = np.flatnonzero(front)[:3]
    assert len(face_down) == 3
    rt = Runtime.from_checkpoint(DEFAULT, library_)
    stood, first_plans = [], []
    try:
        for i in face_down:
            rt.start_at("stand", 0)
            rt.env.set_state(np.array([0]), states.qpos[i][None], np.zeros((1, 35)))
            plans, up = [], None
            while rt.t < FACE_DOWN_S and up is None:
                snap = rt.tick()
                plans += [
                    [s[0] for s in e["segments"]]
                    for e in snap["events"]
                    if e["type"] == "path_installed" and e.get("trigger") == "recovery"
                ]
                if rt.t > 5.0 and snap["qpos"][2] > 0.6 and snap["ref_skill"] == "stand":
                    up = rt.t
            first_plans.append(plans[0] if plans else None)
            stood.append(up)
    finally:
        rt.close()
    assert all(p is not None and p[:2] == ["roll_over", "get_up"] for p in first_plans), first_plans
    assert sum(t is not None for t in stood) >= 2, stood

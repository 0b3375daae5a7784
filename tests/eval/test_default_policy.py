"""The shipped default policy does what the README says it does, live through the scheduler.

A regression check on ``policies/default/checkpoint.pt``: a checkpoint that was retrained,
replaced or broken, or a change to the env, scheduler or built-in library the policy no
longer fits, fails here before a user sees a falling robot in ``switch-app``. Each trial is
the eval suite's (MuJoCo, the online scheduler, the failure rule of ``switch eval``), with
the hold after the switch long enough to play the commanded skill to its end.
"""

from __future__ import annotations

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
"""Skills the shipped policy (v66 at 8.76 M on builtin-roll, session 24; v29 and v14 before
it) switches into from stand live and plays to their end without a fall or an e-stop. walk
and dance do too (13 s each, left out for time); the session-3 policy held only stand and
kungfu (its lie_down was e-stopped three times)."""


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

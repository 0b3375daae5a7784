"""``switch fallen``: a real collection with the shipped policy, and its errors."""

from __future__ import annotations

import json

import pytest

from switch_app import paths
from switch_app.cli import main as switch
from switch_app.sim.fallen import load_fallen_states


def test_collects_with_the_default_policy_and_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "f.npz"
    switch.main(
        ["fallen", "--policy", str(paths.POLICIES_DIR / "default"), "--out", str(out),
         "--collect.count", "1", "--collect.skills", "stand", "--json", "--no-progress-bar"]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["count"] == 1 and summary["from_skills"] == {"stand": 1}
    assert summary["on_back"] + summary["on_front"] + summary["on_side"] == 1
    states = load_fallen_states(out)
    assert len(states) == 1 and states.meta["policy"].endswith("checkpoint.pt")


def test_a_missing_checkpoint_is_named(tmp_path):
    with pytest.raises(SystemExit, match="no policy checkpoint at .*nope"):
        switch.main(["fallen", "--policy", str(tmp_path / "nope"), "--out", str(tmp_path / "f")])


def test_the_committed_training_file_loads():
    from switch_app.train.config import FALLEN_STATES

    states = load_fallen_states(paths.REPO_ROOT / FALLEN_STATES)
    assert len(states) >= 100 and states.meta["force"] == 500.0

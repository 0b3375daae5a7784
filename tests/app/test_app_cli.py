"""``switch-app`` argument parsing and its policy errors (the headless run is in test_app_live)."""

from __future__ import annotations

import pytest

from switch_app.cli.app import AppConfig, parse, resolve_policy, run_app


def test_tyro_defaults_parse():
    assert parse([]) == AppConfig()
    cfg = parse(["--policy", "ckpt.pt", "--host", "0.0.0.0", "--port", "9000", "--rerun-spawn"])
    assert (cfg.policy, cfg.host, cfg.port, cfg.rerun_spawn) == ("ckpt.pt", "0.0.0.0", 9000, True)
    assert AppConfig().host == "127.0.0.1" and AppConfig().port == 8080  # local by default
    cfg = parse(["--headless", "--script", "0:kick", "--json", "--no-log", "--motions", "lib"])
    assert cfg.headless and cfg.json and not cfg.log and cfg.motions == "lib"


def test_policy_resolution(tmp_path):
    assert resolve_policy(None) is None and resolve_policy("none") is None
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"x")
    assert resolve_policy(str(run)) == run / "checkpoint.pt"
    with pytest.raises(SystemExit, match="policy file not found: .*missing.pt"):
        resolve_policy(str(tmp_path / "missing.pt"))


def test_corrupt_policy_names_the_file(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(SystemExit, match=f"switch-app: error: {bad}"):
        run_app(AppConfig(policy=str(bad), headless=True, log=False))


def test_bad_script_fails_before_the_runtime():
    with pytest.raises(SystemExit, match="script command 'fly'"):
        run_app(AppConfig(headless=True, script="0:fly", log=False))


def test_the_policys_own_built_in_library_is_the_default():
    from switch_app.cli.app import load_policy_checked

    assert load_policy_checked(None) == "builtin"
    assert load_policy_checked(resolve_policy("default")) == "builtin-roll"  # v66: roll_over too
    assert load_policy_checked(resolve_policy("default"), "lib") == "lib"
    # learning_check was trained on a synthetic library folder: it has to be named.
    with pytest.raises(SystemExit, match="'stand_walk', which is not built in"):
        run_app(AppConfig(policy="learning_check", headless=True, log=False))


def test_a_script_command_no_path_reaches_fails_before_the_run():
    """roll_over starts face down: on builtin-roll only a recovery enters it, so a headless
    command to it would be replanned for the whole run."""
    with pytest.raises(SystemExit, match="'roll_over' at 1 s: no path from the initial skill"):
        run_app(AppConfig(motions="builtin-roll", headless=True, script="1:roll_over", log=False))

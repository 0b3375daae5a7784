"""``switch compare``: two evaluations of the same trials, compared trial by trial (layer: cli).

Examples::

    switch compare runs/eval_old runs/eval_new
    switch compare runs/ev_v77 runs/ev_v78 --json          # folders of per-seed eval folders
    switch compare runs/both/report.json runs/both/report.json --policy-a v77 --policy-b v78

Each side is a ``report.json`` written by ``switch eval --out``, an eval folder, or a folder
of them (one per seed). Trials pair by scenario, seed, level, index and mode; the table
counts the trials B fixed and broke against A, with McNemar's exact p (see
:mod:`switch_app.eval.compare`), and the lines after it re-run the trials they disagree on.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from switch_app.eval.compare import (
    ReportError,
    compare,
    comparison_table,
    load_outcomes,
    policy_label,
    rerun_hints,
)


@dataclass(frozen=True)
class CompareConfig:
    """Compare two evaluations trial by trial: trials fixed and broken, McNemar's exact p."""

    a: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="A")]
    """The baseline: a switch eval report.json, its --out folder, or a folder of them."""
    b: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="B")]
    """The candidate, evaluated with the same seeds and settings."""
    policy_a: str | None = None
    """Policy label to read from A when its reports hold several (eval --policy repeated)."""
    policy_b: str | None = None
    """Policy label to read from B when its reports hold several."""
    trials: bool = True
    """List the trials the two disagree on (start frame, commanded skills)."""
    json: bool = False
    """Print the comparison as JSON instead of text."""


def run_compare(cfg: CompareConfig) -> dict:
    """Pair the trials, print the table (or JSON) and return the comparison as a dict."""
    try:
        a = load_outcomes(cfg.a, cfg.policy_a)
        b = load_outcomes(cfg.b, cfg.policy_b)
        name_a, name_b = policy_label(a, "A"), policy_label(b, "B")
        if name_a == name_b:  # e.g. both "default": the table needs two names
            name_a, name_b = f"A ({name_a})", f"B ({name_b})"
        result = compare(a, b, name_a, name_b)
    except ReportError as e:
        raise SystemExit(f"switch compare: error: {e}") from None
    out = result.to_dict()
    out["rerun"] = rerun_hints(result)
    if cfg.json:
        json.dump(out, sys.stdout, indent=1)
        print()
        return out
    print(f"A = {result.a}: {cfg.a}\nB = {result.b}: {cfg.b}\nseeds {result.seeds}\n")
    print(comparison_table(result))
    only_a, only_b = result.unpaired
    if only_a or only_b:
        print(f"\nnot paired (left out): {only_a} trials only in A, {only_b} only in B")
    if cfg.trials and result.discordant:
        print("\ntrials they disagree on:")
        for d in result.discordant:
            what = "fixed " if d.fixed else "broken"
            mode = "" if d.mode == "scheduler" else f" ({d.mode})"
            print(
                f"  {what} seed {d.seed} {d.level}:{d.index}{mode} from {d.start} -> "
                f"{', '.join(d.targets) or '(push)'}"
            )
        print("\nre-run them with the same switch eval flags and\n  " + "\n  ".join(out["rerun"]))
    return out

"""The ``switch`` console command: every tool mounted as a tyro subcommand (layer: cli).

To add a tool, give its module an ``XConfig`` dataclass (its docstring is the help text) and a
``run_x(cfg)``, then add one entry to ``COMMANDS``:

- a single command:  ``"train": (train.TrainConfig, train.run_train)``  ->  ``switch train ...``
- a group:  ``"graph": CommandGroup(graph.DESCRIPTION, graph.SUBCOMMANDS)``, where
  ``SUBCOMMANDS = {"build": (BuildConfig, run_build), ...}``  ->  ``switch graph build ...``
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Union

import tyro

from switch_app.cli import compare, evaluate, fallen, graph, motions, train, widen
from switch_app.motion.clip import MotionError

Command = tuple[type, Callable[[Any], object]]
"""(config dataclass, runner taking that config)."""


@dataclass(frozen=True)
class CommandGroup:
    """Subcommands under one name, e.g. ``switch motions list``."""

    description: str
    """One-line help for the group."""
    subcommands: dict[str, Command]
    """Subcommand name -> (config dataclass, runner)."""


COMMANDS: dict[str, Command | CommandGroup] = {
    "motions": CommandGroup(motions.DESCRIPTION, motions.SUBCOMMANDS),
    "graph": CommandGroup(graph.DESCRIPTION, graph.SUBCOMMANDS),
    "train": (train.TrainCommandConfig, train.run_train),
    "eval": (evaluate.EvalConfig, evaluate.run_eval),
    "compare": (compare.CompareConfig, compare.run_compare),
    "fallen": (fallen.FallenConfig, fallen.run_fallen),
    "widen": (widen.WidenConfig, widen.run_widen),
}
"""Top-level name -> command or group; see the module docstring to add one."""
DESCRIPTION = (
    "Switch tools for the Unitree G1 skill-graph pipeline; run `switch COMMAND --help` for details."
)


def _group_type(name: str, group: CommandGroup) -> type:
    """Build a dataclass whose one field is the union of the group's subcommand configs."""
    options = tuple(
        Annotated[cfg, tyro.conf.subcommand(sub)] for sub, (cfg, _) in group.subcommands.items()
    )
    field_type = Annotated[Union[options], tyro.conf.arg(name="")]  # noqa: UP007
    return dataclasses.make_dataclass(
        f"{name.title()}Command",
        [("cmd", field_type)],
        frozen=True,
        namespace={"__doc__": group.description},
    )


def _runners() -> dict[type, Callable[[Any], object]]:
    """Map every config class to its runner."""
    out: dict[type, Callable[[Any], object]] = {}
    for entry in COMMANDS.values():
        subs = entry.subcommands.values() if isinstance(entry, CommandGroup) else [entry]
        out.update({cfg: run for cfg, run in subs})
    return out


def parse(args: Sequence[str] | None = None) -> Any:
    """Parse ``switch`` arguments and return the chosen subcommand's config."""
    types = {
        name: _group_type(name, e) if isinstance(e, CommandGroup) else e[0]
        for name, e in COMMANDS.items()
    }
    parsed = tyro.extras.subcommand_cli_from_dict(
        types, prog="switch", description=DESCRIPTION, args=args
    )
    groups = tuple(t for n, t in types.items() if isinstance(COMMANDS[n], CommandGroup))
    return parsed.cmd if isinstance(parsed, groups) else parsed


def main(args: Sequence[str] | None = None) -> None:
    """Entry point of ``switch``: parse, then run the subcommand; motion errors exit cleanly."""
    cfg = parse(args)
    try:
        _runners()[type(cfg)](cfg)
    except MotionError as e:
        raise SystemExit(f"switch: error: {e}") from None


if __name__ == "__main__":
    main()

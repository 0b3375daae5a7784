"""``switch motions``: list a skill library, import motion files into one (layer: cli).

Examples::

    switch motions list builtin
    switch motions list my_lib --json
    switch motions import walk1_subject1.csv --fps 30 --start 0 --stop 600 --name walk --out my_lib
    switch motions import ../shared/motions/cmu_g1/*.npz --out kicks
"""

from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import tyro
from tqdm import tqdm

from switch_app.motion.clip import MotionError
from switch_app.motion.io import ImportResult, JointLimitWarning, import_motion
from switch_app.motion.library import MotionLibrary
from switch_app.motion.manifest import (
    check_out_folder,
    load_library,
    safe_skill_name,
    save_library,
)


@dataclass(frozen=True)
class ListConfig:
    """List the skills of a library: frames, duration, fps and tags."""

    lib: Annotated[tyro.conf.Positional[str], tyro.conf.arg(metavar="LIB")]
    """'builtin' (or 'builtin-roll', with roll_over), a library folder or a library.toml file."""
    json: bool = False
    """Print JSON instead of a table."""


@dataclass(frozen=True)
class ImportConfig:
    """Import CSV/NPZ motion files into a library folder (clip npz files + library.toml)."""

    src: Annotated[tyro.conf.Positional[tuple[Path, ...]], tyro.conf.arg(metavar="SRC...")]
    """Motion files: LAFAN1-style .csv (needs --fps), BeyondMimic/mjlab .npz, Switch clip .npz."""
    out: Path
    """Library folder to write; it must be empty or absent unless --overwrite."""
    fps: float | None = None
    """Frame rate of the .csv sources, Hz; not stored in the files (LAFAN1: 30, CMU: 120)."""
    start: int | None = None
    """First source frame to keep, for every source (None: frame 0)."""
    stop: int | None = None
    """One past the last source frame to keep, for every source (None: the end)."""
    name: str | None = None
    """Skill name, one source only (None: the file name without its suffix)."""
    tags: tuple[str, ...] = ()
    """Tags for every imported skill."""
    clamp: bool = False
    """Clamp joint positions into the model's joint limits (otherwise only reported)."""
    overwrite: bool = False
    """Replace --out if it is a non-empty folder."""


def library_summary(lib: MotionLibrary) -> dict[str, Any]:
    """Return a JSON-ready summary of a library: name, fps, hash and one row per skill."""
    skills = [
        {
            "name": c.name,
            "frames": c.num_frames,
            "duration_s": round(c.duration, 3),
            "fps": c.fps,
            "tags": list(c.tags),
        }
        for c in lib.clips
    ]
    return {
        "name": lib.name,
        "fps": lib.fps,
        "num_skills": len(lib),
        "duration_s": round(sum(c.duration for c in lib.clips), 3),
        "content_hash": lib.content_hash(),
        "skills": skills,
    }


def format_table(summary: dict[str, Any]) -> str:
    """Render a library summary as an aligned text table."""
    header = ("skill", "frames", "duration [s]", "fps", "tags")
    rows = [
        (
            s["name"],
            str(s["frames"]),
            f"{s['duration_s']:.2f}",
            f"{s['fps']:g}",
            ",".join(s["tags"]),
        )
        for s in summary["skills"]
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    title = (
        f"library '{summary['name']}': {summary['num_skills']} skills, "
        f"{summary['duration_s']:.1f} s at {summary['fps']:g} Hz, "
        f"hash {summary['content_hash'][:12]}"
    )
    head = "  ".join(v.ljust(w) for v, w in zip(header, widths, strict=True)).rstrip()
    return "\n".join([title, head, *lines])


def run_list(cfg: ListConfig) -> dict[str, Any]:
    """Print the skills of ``cfg.lib`` as a table or JSON; return the summary."""
    summary = library_summary(load_library(cfg.lib))
    print(json.dumps(summary, indent=2) if cfg.json else format_table(summary))
    return summary


def _check_import(cfg: ImportConfig) -> list[str]:
    """Check the arguments before any slow work; return the skill name of each source."""
    if not cfg.src:
        raise MotionError("import: expected at least one source file (SRC...)")
    if cfg.name is not None and len(cfg.src) > 1:
        raise MotionError(f"import: --name needs exactly one source, got {len(cfg.src)}")
    names = [cfg.name or safe_skill_name(Path(s).stem) for s in cfg.src]
    for i, n in enumerate(names):
        if n in names[:i]:
            j = names.index(n)
            raise MotionError(
                f"import: {cfg.src[j]} and {cfg.src[i]} both give skill name {n!r}; "
                f"import them separately with --name"
            )
    check_out_folder(cfg.out, cfg.overwrite)
    return names


def _import_one(cfg: ImportConfig, src: Path, name: str) -> ImportResult:
    """Import one source with the shared options; print its joint-limit report if any."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", JointLimitWarning)  # reported below instead
        result = import_motion(
            src,
            fps=cfg.fps if Path(src).suffix.lower() == ".csv" else None,
            name=name,
            start=cfg.start,
            stop=cfg.stop,
            clamp=cfg.clamp,
            tags=cfg.tags,
        )
    if not result.limits.ok:
        tqdm.write(f"warning: {result.limits.describe(str(src))}", file=sys.stderr)
    return result


def run_import(cfg: ImportConfig) -> Path:
    """Convert ``cfg.src`` into a library folder ``cfg.out``; return its manifest path.

    Every source is imported before anything is written, so a bad file leaves no output.
    """
    names = _check_import(cfg)
    pairs = list(zip(cfg.src, names, strict=True))
    bar = tqdm(pairs, desc="import", unit="file", disable=len(pairs) < 2)
    results = [_import_one(cfg, Path(src), name) for src, name in bar]
    origins = [
        f"{r.source.name} frames [{r.frames[0]}, {r.frames[1]}) at {r.source_fps:g} Hz"
        for r in results
    ]
    path = save_library(
        cfg.out, [r.clip for r in results], origins=origins, overwrite=cfg.overwrite
    )
    frames = sum(r.clip.num_frames for r in results)
    print(f"wrote {len(results)} skills ({frames} frames at {results[0].clip.fps:g} Hz) to {path}")
    return path


SUBCOMMANDS: dict[str, tuple[type, Callable[[Any], object]]] = {
    "list": (ListConfig, run_list),
    "import": (ImportConfig, run_import),
}
"""Subcommand name -> (config dataclass, runner); mounted by ``switch_app.cli.main``."""
DESCRIPTION = "Import motion files into skill libraries and list their skills."


def main(args: Sequence[str] | None = None) -> None:
    """Parse ``switch motions ...`` arguments and run the subcommand."""
    from switch_app.cli.main import main as switch_main

    switch_main(["motions", *(sys.argv[1:] if args is None else args)])


if __name__ == "__main__":
    main()

"""Repository folders; the only module that knows where they are (lowest layer)."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
ROBOTS_DIR: Path = REPO_ROOT / "robots"
G1_DIR: Path = ROBOTS_DIR / "g1"
POLICIES_DIR: Path = REPO_ROOT / "policies"
GRAPH_CACHE_DIR: Path = REPO_ROOT / "graph_cache"
STATIC_DIR: Path = REPO_ROOT / "static"
SHARED_MOTIONS_DIR: Path = REPO_ROOT.parent / "shared" / "motions"

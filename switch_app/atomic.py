"""Intact files: atomic writes and array checksums (lowest layer).

Caches, clips, fallen states, checkpoints and logs are all written through a temp file in
the target's folder renamed over it, so a crash or a full disk mid-write leaves the old file
(or none), never a truncated one. npz files that must detect corruption store
:func:`array_checksum` of their arrays and compare it on load.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np


@contextlib.contextmanager
def atomic_write(path: Path, mode: str = "wb", **open_kwargs) -> Iterator[IO]:
    """Yield a file open on a temp file next to ``path``; replace ``path`` with it on success.

    The folder is created if needed. On an exception the temp file is removed and ``path``
    is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; the files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def array_checksum(arrays: dict[str, np.ndarray]) -> str:
    """Return the sha256 hex digest of named arrays: name, dtype, shape and bytes, in order."""
    h = hashlib.sha256()
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()

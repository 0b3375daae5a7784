"""atomic_write: the target is replaced whole or left as it was."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from switch_app.atomic import array_checksum, atomic_write


def test_replaces_the_file_and_creates_its_folder(tmp_path: Path):
    path = tmp_path / "sub" / "f.txt"
    with atomic_write(path, "w") as f:
        f.write("one")
    with atomic_write(path, "w") as f:
        f.write("two")
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["f.txt"]
    assert path.stat().st_mode & 0o777 == 0o644  # readable by others, like open() makes it


def test_an_error_mid_write_keeps_the_old_file_and_no_temp(tmp_path: Path):
    path = tmp_path / "f.bin"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_write(path) as f:
        f.write(b"half")
        raise RuntimeError("disk full")
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.bin"]


def test_array_checksum_covers_names_dtypes_shapes_and_values():
    a = np.arange(6.0)
    base = array_checksum({"a": a})
    assert array_checksum({"a": a.copy()}) == base
    assert array_checksum({"b": a}) != base
    assert array_checksum({"a": a.astype(np.float32)}) != base
    assert array_checksum({"a": a.reshape(2, 3)}) != base
    assert array_checksum({"a": a + 1e-12}) != base

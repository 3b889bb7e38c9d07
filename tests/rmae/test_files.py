"""The one atomic write: new content or old, never a torn file or a stray temporary."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rmae import files


def test_writes_creates_the_folder_and_replaces(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b.bin"
    assert files.atomic_write(target, b"one") == target and target.read_bytes() == b"one"
    files.atomic_write(target, b"two")
    assert target.read_bytes() == b"two" and sorted(p.name for p in target.parent.iterdir()) == [
        "b.bin"
    ]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "m.bin"
    files.atomic_write(target, b"good")

    def crash(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="No space left"):
        files.atomic_write(target, b"new")
    assert target.read_bytes() == b"good" and [p.name for p in tmp_path.iterdir()] == ["m.bin"]

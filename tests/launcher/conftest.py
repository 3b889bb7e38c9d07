"""Fixtures of the launcher tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from .launcher_dummies import CRASH, ECHO, STUBBORN


@pytest.fixture
def project(tmp_path: Path) -> Path:
    (tmp_path / "dummy_echo.py").write_text(ECHO)
    (tmp_path / "dummy_crash.py").write_text(CRASH)
    (tmp_path / "dummy_stubborn.py").write_text(STUBBORN)
    return tmp_path

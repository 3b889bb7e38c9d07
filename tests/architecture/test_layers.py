"""The layers of ARCHITECTURE.md, as import-linter checks them: kept by the tree, broken by an
upward import.

An upward import is tried in a copy of one package beside links to the others, so the checkout
itself is never changed.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT = Path(sys.executable).with_name("lint-imports")
PACKAGES = [
    "schemas", "rmae", "robot", "sim_plant", "bus", "hw_gateway", "services", "launcher",
    "experiments", "bench", "cli",
]  # fmt: skip


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT), "--no-cache"],
        cwd=cwd,
        env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=240,
    )


def test_the_tree_keeps_every_contract() -> None:
    res = _lint(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout and "layers: imports point downward KEPT" in res.stdout


@pytest.mark.parametrize(
    ("package", "module", "line", "contract"),
    [
        ("rmae", "_upward.py", "import services.controller.core", "layers: imports point downward"),
        ("robot", "_upward.py", "import sim_plant.plant", "layers: imports point downward"),
        ("services", "controller/_sideways.py", "import services.learner.core", "stands alone"),
        ("services", "detector/_sim.py", "from sim_plant import plant", "needs no simulator"),
    ],
)
def test_an_upward_import_breaks_its_contract(
    tmp_path: Path, package: str, module: str, line: str, contract: str
) -> None:
    for name in PACKAGES:
        if name != package:
            (tmp_path / name).symlink_to(ROOT / name)
    shutil.copytree(
        ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__")
    )
    (tmp_path / package / module).write_text(line + "\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    res = _lint(tmp_path)
    assert res.returncode != 0, res.stdout
    broken = res.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken and line.split()[1].split(".")[0] in broken, res.stdout

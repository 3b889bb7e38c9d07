"""Every relative link in the project's own Markdown files points at a file that exists, and every
in-page anchor at a heading of its target."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _markdown_files() -> list[Path]:
    """The tracked Markdown files; outside a git checkout, every one but the environment's."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        skip = {".venv", "runs", ".git"}
        return [p for p in ROOT.rglob("*.md") if not skip & set(p.relative_to(ROOT).parts)]
    return [ROOT / p for p in out]


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to dashes."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    return {
        _slug(line.lstrip("#"))
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.startswith("#")
    }


def _broken(path: Path) -> list[str]:
    bad = []
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            bad.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target} (no such heading)")
    return bad


def test_the_readme_and_its_documents_are_found() -> None:
    files = {p.relative_to(ROOT).as_posix() for p in _markdown_files()}
    assert {"README.md", "docs/system.md", "experiments/README.md"} <= files


def test_every_relative_link_resolves() -> None:
    broken = {p.relative_to(ROOT).as_posix(): b for p in _markdown_files() if (b := _broken(p))}
    assert not broken, broken


def test_a_broken_link_is_caught(tmp_path: Path) -> None:
    (tmp_path / "there.md").write_text("# A heading\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text(
        "[ok](there.md) [ok](there.md#a-heading) [no](gone.md) [no](there.md#other)\n",
        encoding="utf-8",
    )
    assert _broken(page) == ["gone.md (no such file)", "there.md#other (no such heading)"]

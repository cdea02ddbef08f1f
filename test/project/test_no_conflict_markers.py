"""No tracked text file holds a merge's conflict markers (one once reached docs/nodes.md)."""
from __future__ import annotations

from pathlib import Path
import re
import subprocess

import pytest

REPO = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^(<{7}|>{7})( |$)|^={7}$", re.M)
"""Git's conflict lines: ``<<<<<<< side``, ``=======``, ``>>>>>>> side``."""
TEXT = (".md", ".py", ".pxd", ".yaml", ".yml", ".toml", ".cfg", ".xml", ".txt", ".sh")


def tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True, timeout=60)
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f"not a git checkout ({exc})")
    names = [*out.stdout.splitlines(), "Makefile", ".ci/run"]
    return [REPO / n for n in dict.fromkeys(names) if n.endswith(TEXT) or n in ("Makefile", ".ci/run")]


def test_no_tracked_text_file_holds_conflict_markers():
    found = [f"{path.relative_to(REPO)}:{text.count(chr(10), 0, m.start()) + 1}"
             for path in tracked_text_files() if path.is_file()
             for text in [path.read_text(errors="replace")] for m in MARKER.finditer(text)]
    assert not found, f"conflict markers at {found}"


def test_the_pattern_finds_what_git_writes():
    conflict = "a\n<<<<<<< HEAD\nours\n=======\ntheirs\n>>>>>>> main\nb\n"
    assert len(MARKER.findall(conflict)) == 3
    assert not MARKER.search("a heading\n=========\n<<<<<<<< eight\n")

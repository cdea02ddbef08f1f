"""Another pam_arm source tree beside this one: its packages on the path, its configs, runs alternated with ours.

The A/B figures of bench_ros.py, bench_kernel.py and bench_batch.py compare this tree with
another one in the same run (on a shared machine only ratios within one run mean anything).
"""
from __future__ import annotations

import os
from pathlib import Path
import statistics
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[2]
"""This source tree."""


def tree_environment(tree: Path) -> dict:
    """Return the nodes' environment with the pam_arm packages of source tree ``tree`` first on the path."""
    paths = [str(tree / "src" / pkg) for pkg in ("pam_sim", "pam_interfaces", "pam_controller", "pam_model")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([*paths, os.environ.get("PYTHONPATH", "")])}


def tree_config(tree: Path, config: Path) -> Path:
    """Return the configuration of the same name in source tree ``tree`` (its own schema), else ``config``."""
    own = tree / "config" / config.name
    return own if own.is_file() else config


def tree_problem(tree: Path | None) -> str | None:
    """Why ``tree`` is not a pam_arm source tree (None where it is one, or where none is given)."""
    if tree is None or (tree / "src" / "pam_sim").is_dir():
        return None
    return f"{tree}: not a pam_arm source tree (no src/pam_sim)"


def alternated(tree: Path, code: str, config: Path, runs: int, what: str) -> tuple[float, float]:
    """Median figure of ``code`` in ``runs`` child processes of this tree and of ``tree``, alternated.

    ``code`` runs as ``python -c code CONFIG`` with each tree's configuration of the name of
    ``config`` (:func:`tree_config`) and prints its figure as the last word of its output; the other
    tree's processes come first in each pair. Returns (this tree's median, the other's). A child
    that fails ends the benchmark with its last line (``what`` names the run).
    """
    sides = {"this": (None, config), "tree": (tree_environment(tree), tree_config(tree, config))}
    figures: dict[str, list[float]] = {"this": [], "tree": []}
    for i in range(2 * runs):
        side = "tree" if i % 2 == 0 else "this"
        env, path = sides[side]
        done = subprocess.run([sys.executable, "-c", code, str(path)], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise SystemExit(f"{what} of {tree if side == 'tree' else ROOT} failed: {last}")
        figures[side].append(float(done.stdout.split()[-1]))
    return statistics.median(figures["this"]), statistics.median(figures["tree"])

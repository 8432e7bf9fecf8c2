"""Shared fixtures: the repository root and the Rust reference binaries."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def rust_example(name: str) -> Path:
    """The path of a workspace example, built on demand with the workspace's own features
    (the test build's artifacts are reused; `LOCOTOUCH_TARGET_DIR` overrides `target/`)."""
    target = Path(os.environ.get("LOCOTOUCH_TARGET_DIR", ROOT / "target"))
    exe = target / "debug" / "examples" / name
    if not exe.is_file():
        subprocess.run(
            ["cargo", "build", "--quiet", "--workspace", "--example", name],
            cwd=ROOT,
            check=True,
        )
    return exe


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT

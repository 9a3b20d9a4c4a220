"""Shared helpers: the repository root and the CLI (`cargo xtask`), which several tests compare with."""

from __future__ import annotations

import csv
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def xtask(*args: str) -> str:
    """Runs `cargo xtask ARGS` in the repository and returns its standard output. `.ci/run` names the
    binary that `cargo test --workspace` has just built from the same sources in `SPACEBOT_XTASK`:
    `cargo run -p xtask` alone resolves features for xtask only and would build it a second time."""
    binary = os.environ.get("SPACEBOT_XTASK")
    command = [binary] if binary else ["cargo", "run", "--quiet", "-p", "xtask", "--"]
    done = subprocess.run(
        [*command, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise AssertionError(f"cargo xtask {' '.join(args)} failed:\n{done.stderr}")
    return done.stdout


def read_csv(path: pathlib.Path) -> dict[str, np.ndarray]:
    """A CSV of `cargo xtask simulate` column by column; float() reads Rust's round-trip format back
    to the same bits."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: np.array([float(r[k]) for r in body]) for k, name in enumerate(header)}


@pytest.fixture
def root() -> pathlib.Path:
    return ROOT

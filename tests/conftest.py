"""Shared test set-up: headless rendering, SB3/TensorBoard output kept in a temp dir."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _isolated_tmpdir(tmp_path, monkeypatch):
    """SB3's learn() without a logger writes SB3-* folders to TMPDIR: keep them here."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    yield

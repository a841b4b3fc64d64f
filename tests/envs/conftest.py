from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True)
def _headless_sdl(monkeypatch):
    """Rendering tests run without a display (pygame's dummy video driver)."""
    if not os.environ.get("DISPLAY"):
        monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")

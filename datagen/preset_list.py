"""The built-in render configurations' folder and names, without importing the configuration code (the
``sunlit render`` parser lists them, and registering it must stay cheap)."""

from __future__ import annotations

from pathlib import Path

PRESET_DIR = Path(__file__).with_name("presets")


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))

"""Bounds on command-line numbers, checked while the arguments are parsed (before any file is read), with the
limit in the message: seeds, counts, crops and image widths.

Each ``*_arg`` function returns an argparse ``type=`` callable.
"""

from __future__ import annotations

import argparse

MAX_CROPS = 1024  # four-stage crops per frame: 32 by default; 1024 x 64 frames is already minutes of work
MAX_SKY_WIDTH = 8192  # sunlit sky: about 120 bytes a pixel while rendering (310 MB at 2048), so 4 GB at 8192
MAX_LM_BETA = 1e6  # sunlit sky: the Lalonde-Matthews sun lobe exp(-beta exp(-kappa / gamma)); the shipped default
MAX_LM_KAPPA = 10.0  # is beta 100, kappa 0.025; at kappa 10 the lobe already spreads over the whole sky


def int_arg(lo: int | None = None, hi: int | None = None, what: str = "an integer"):
    """An integer in [lo, hi] (either end open when None)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if lo is not None and v < lo or hi is not None and v > hi:
            if hi is None:
                limit = f">= {lo}"
            elif lo is None:
                limit = f"<= {hi}"
            else:
                limit = f"between {lo} and {hi}"
            raise argparse.ArgumentTypeError(f"must be {limit}, got {v}")
        return v

    parse.__name__ = "integer"
    return parse


def seed_arg():
    return int_arg(0, None, "a seed (an integer >= 0)")

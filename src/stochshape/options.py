"""Types of the command line's options, shared by its parser and the commands that build their own."""

from __future__ import annotations

import argparse

__all__ = ["view_angles", "positive_int"]


def view_angles(text: str) -> tuple[float, float]:
    """``ELEVATION,AZIMUTH`` in degrees, as an argparse type."""
    try:
        elevation, azimuth = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be ELEVATION,AZIMUTH in degrees, e.g. 20,30; got {text!r}") from None
    return elevation, azimuth


def positive_int(text: str) -> int:
    """An integer of at least 1, as an argparse type."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value

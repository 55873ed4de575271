"""The figures block every benchmark prints: a title, then one ``name  value`` line each."""

from __future__ import annotations

import sys


def report(title: str, figures: dict) -> None:
    """Print ``title`` and each figure (floats to 4 significant digits), then flush: a long
    benchmark's lines appear as each measurement ends."""
    print(title)
    for key, value in figures.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:45s} {text}")
    sys.stdout.flush()

"""Shared matplotlib setup: headless backend, one colour per method across all figures, saving.

Every figure function in fig_*.py returns a FigureInfo dict
  {"id", "file" (name relative to the output folder), "title", "caption", "series": {...}}
whose "series" holds exactly the numbers that were drawn; build.py writes them all to figures.json so tests
(and curious readers) can check the data behind each picture.
"""

from __future__ import annotations

import math
import os

import matplotlib

from . import durable

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

plt.rcParams.update({
    "figure.dpi": 100, "savefig.dpi": 100, "font.size": 9, "axes.grid": True, "grid.alpha": 0.3,
    "legend.fontsize": 7, "axes.titlesize": 10, "svg.hashsalt": "posebench",
})

# Distinct hues first (tab10), then two more qualitative sets: neighbours in the list never look alike.
_PALETTE = plt.get_cmap("tab10").colors + plt.get_cmap("Dark2").colors + plt.get_cmap("Set1").colors


class Styles:
    """Stable colour/marker per series key: same method, same look in every figure of one report."""

    def __init__(self, keys):
        self._keys = sorted(set(keys))

    def color(self, key):
        i = self._keys.index(key) if key in self._keys else len(self._keys)
        return _PALETTE[i % len(_PALETTE)]

    def marker(self, key):
        i = self._keys.index(key) if key in self._keys else 0
        return "os^vD<>ph*"[i % 10]


def save(fig, out_dir: str, name: str) -> str:
    try:
        durable.write_with(os.path.join(out_dir, name),
                           lambda tmp: fig.savefig(tmp, bbox_inches="tight", metadata={"Software": None}))
    finally:
        plt.close(fig)
    return name


def clean(xs):
    """Floats for JSON: NaN/inf become None so figures.json stays valid JSON."""
    return [None if x is None or not math.isfinite(float(x)) else float(x) for x in xs]


def slug(*parts) -> str:
    text = "_".join(str(p) for p in parts if p is not None and p != "")
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in text)

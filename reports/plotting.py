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
from .load import method_list

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

plt.rcParams.update({
    "figure.dpi": 100, "savefig.dpi": 100, "font.size": 9, "axes.grid": True, "grid.alpha": 0.3,
    "legend.fontsize": 7, "axes.titlesize": 10, "svg.hashsalt": "posebench",
})

# Colour-blind-safe hues: Okabe-Ito's (its yellow dropped: too pale on white) and five of Paul Tol's muted set.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#000000", "#882255",
           "#999933", "#332288", "#44AA99", "#AA4499")
# (plotly symbol, matplotlib marker) pairs of the same shape. 7 shapes and 12 colours are coprime, so the
# first 84 series all differ in colour, shape or both.
SHAPES = (("circle", "o"), ("square", "s"), ("diamond", "D"), ("triangle-up", "^"), ("cross", "P"),
          ("star", "*"), ("triangle-down", "v"))


def series_order(res):
    """The series names of a Results in the order they get looks: ours, then peers (each sorted), then the
    transition method specs. When colours run out a peer repeats one of ours', never a peer's."""
    from .metrics import is_peer, series_key
    recs = list(res.records) + list(res.streams)
    return (sorted({series_key(r) for r in recs if not is_peer(r)}) + sorted({series_key(r) for r in recs if is_peer(r)})
            + sorted(str(m["method"]) for m in method_list(res.transitions)))


class Styles:
    """Stable colour and marker shape per series key: same method, same look in every figure of one report,
    static (matplotlib) and interactive (plotly) alike. `keys` keep the order given (duplicates dropped); see
    series_order."""

    def __init__(self, keys):
        self._keys = list(dict.fromkeys(map(str, keys)))

    def _index(self, key):
        key = str(key)
        return self._keys.index(key) if key in self._keys else len(self._keys)

    def color(self, key):
        return PALETTE[self._index(key) % len(PALETTE)]

    def marker(self, key):
        """matplotlib marker."""
        return SHAPES[self._index(key) % len(SHAPES)][1]

    def symbol(self, key):
        """plotly marker symbol of the same shape as marker()."""
        return SHAPES[self._index(key) % len(SHAPES)][0]


def number_text(v, _pos=None) -> str:
    """Tick text for a log axis: 20, 500, 5k, 2M (never 10^2 alone)."""
    if v <= 0:
        return ""
    if v >= 1e6:
        return f"{v / 1e6:g}M"
    if v >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:g}"


def log_ticks(axis, lo: float, hi: float):
    """A labelled tick at every decade of [lo, hi] on `axis` (ax.xaxis or ax.yaxis, already log), and at 2
    and 5 times each when the data span two decades or less; returns the decade-rounded limits."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    d0, d1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    if d1 == d0:
        d1 += 1
    subs = (1.0, 2.0, 5.0) if d1 - d0 <= 2 else (1.0,)
    axis.set_major_locator(LogLocator(base=10, subs=subs))
    axis.set_major_formatter(FuncFormatter(number_text))
    axis.set_minor_locator(LogLocator(base=10, subs=tuple(range(2, 10))))
    axis.set_minor_formatter(NullFormatter())
    return 10.0 ** d0, 10.0 ** d1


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

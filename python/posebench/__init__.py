"""posebench: k-nearest-neighbour pose search over motion-capture features, from Python.

    import posebench
    idx = posebench.Index("kdtree(leaf=16)")
    idx.build(X)                       # X: (n, d) float array, copied (copy=False borrows it)
    ids, dists = idx.search(Q, k=10)   # (m, k) int64 ids (-1 padding), float32 TRUE distances (+inf padding)

Every registered method is here, ours and the peers (hnswlib, FAISS, FLANN, nanoflann, ANN):
posebench.methods() lists them, e.g. Index("hnswlib(M=16)"), Index("faiss-ivf"). len(idx) is the
base's size.

Query parameters come from the spec ("bbd(eps=0.2)") or per call (params={"eps": 0.2}, overriding the
spec's). Bad input raises posebench.SearchError (a ValueError) with the search core's message; integer
or object arrays raise TypeError. build(X) keeps a read-only copy of X by default, so writing into X
later changes no answer; build(X, copy=False) borrows a float32 C-contiguous X instead (do not write
into it while the index is used). search() refuses a k whose answer would exceed the CLI's limit of
result bytes. build() and search() release the GIL.

    s = idx.open_stream(k=10)          # time-ordered queries, warm-started where the method can be
    ids, dists = s.next(q)             # q: one pose (d,); exactly search()'s answer for exact methods
    ids, dists = s.run(Q, starts)      # many streams in one call (starts: row offsets), reset at each

Reference: docs/python.md.
"""
from typing import Any, Dict, NamedTuple

import numpy as np

from ._core import DataError, Index, SearchError, Stream, __version__, methods, simd_level
from ._core import load_database as _load_database

__all__ = ["__version__", "Index", "Stream", "SearchError", "DataError", "Database", "methods", "load_database", "simd_level"]


class Database(NamedTuple):
    """A pose database folder (datasets_tools/database.h): features (n, d) float32, frames (n, 2)
    int32 (clip, source frame), manifest (dict), queries {set: {queries, frames, gt_ids, gt_dists, meta}}."""

    features: np.ndarray
    frames: np.ndarray
    manifest: Dict[str, Any]
    queries: Dict[str, Dict[str, Any]]


def load_database(path, with_queries: bool = True) -> Database:
    """Loads a database folder written by `posebench data build`, checking its shapes and features
    checksum; raises DataError naming the file on a bad or missing folder."""
    d = _load_database(path, with_queries)
    return Database(d["features"], d["frames"], d["manifest"], d["queries"])

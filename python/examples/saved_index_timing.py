"""Build vs save vs load time of saved indexes on a pose database (docs/library.md, "Saved indexes").

    .venv/bin/python python/examples/saved_index_timing.py DB_FOLDER [SPEC ...]

For each spec: build over the database's features, save to a temp file, load it back (best of 3; the load
reads the file and checksums the base), and check the loaded index answers the heldout queries exactly
like the built one.
"""
import os
import sys
import tempfile
import time

import numpy as np

import posebench


def main(argv):
    if len(argv) < 2:
        sys.exit(__doc__)
    db = posebench.load_database(argv[1])
    specs = argv[2:] or ["kdtree", "bbd", "lsh", "decoupled"]
    x = db.features
    q = db.queries["heldout"]["queries"] if "heldout" in db.queries else x[:1000]
    print(f"base {x.shape[0]} x {x.shape[1]}")
    with tempfile.TemporaryDirectory() as tmp:
        for spec in specs:
            idx = posebench.Index(spec)
            t = time.perf_counter()
            idx.build(x)
            build = time.perf_counter() - t
            path = os.path.join(tmp, "index.pbi")
            t = time.perf_counter()
            idx.save(path)
            save = time.perf_counter() - t
            load = float("inf")
            for _ in range(3):
                t = time.perf_counter()
                loaded = posebench.Index.load(path, x)
                load = min(load, time.perf_counter() - t)
            same = all(np.array_equal(a, b) for a, b in zip(idx.search(q, 10), loaded.search(q, 10)))
            print(f"{idx.spec}: build {build:.3f} s, save {save:.3f} s, load {load:.3f} s "
                  f"({build / load:.1f}x faster than building), file {os.path.getsize(path) / 1e6:.1f} MB, "
                  f"identical answers: {same}")


if __name__ == "__main__":
    main(sys.argv)

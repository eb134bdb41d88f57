"""The Python bindings (python/src/module.cpp) against the search core as the CLI runs it.

Real data: the `tiny` database (876 x 48) built by the CLI from ../shared/mocap into a temp folder.
The CLI binary is $POSEBENCH_BINARY, else build/release/posebench (`make test` builds it first).
"""
import gc
import json
import os
import subprocess
import threading
import time
import weakref
from pathlib import Path

import numpy as np
import pytest

import posebench

REPO = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("POSEBENCH_BINARY", REPO / "build" / "release" / "posebench"))
DATA = Path(os.environ.get("POSEBENCH_DATA", REPO.parent / "shared" / "mocap"))


def cli(*args, check=True):
    assert BINARY.exists(), f"posebench CLI not found at {BINARY}: build it (make build) or set POSEBENCH_BINARY"
    return subprocess.run([str(BINARY), "-q", "--data", str(DATA), *map(str, args)], capture_output=True,
                          text=True, check=check)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    if not (DATA / "tiny").is_dir():  # as the C++ real-data suites do: no mocap data, skip (and say why)
        pytest.skip(f"no mocap data: {DATA / 'tiny'} is missing (set POSEBENCH_DATA)")
    out = tmp_path_factory.mktemp("db") / "tiny"
    cli("data", "build", "tiny", "--out", out)
    return out


@pytest.fixture(scope="session")
def db(tiny):
    return posebench.load_database(tiny)


def cli_search(tiny, tmp_path, spec, k, queries="heldout"):
    out = tmp_path / "out"
    cli("search", "--index", spec, "--base", tiny / "features.npy",
        "--queries", tiny / "queries" / queries / "queries.npy", "--k", k, "--out", out)
    return np.load(out / "ids.npy"), np.load(out / "dists.npy")


# Exact and approximate methods, with query parameters in the spec: each must equal the CLI bit for bit.
CLI_SPECS = ["brute", "kdtree(leaf=16)", "bbd(eps=0.2)", "lsh(tables=8,bits=10,probes=2)", "ivf(nprobe=4)",
             "decoupled", "paired"]


@pytest.mark.parametrize("spec", CLI_SPECS)
def test_results_equal_posebench_search(tiny, db, tmp_path, spec):
    want_ids, want_d = cli_search(tiny, tmp_path, spec, 10)
    idx = posebench.Index(spec)
    idx.build(db.features)
    ids, d = idx.search(db.queries["heldout"]["queries"], k=10)
    assert ids.dtype == np.int64 and d.dtype == np.float32
    assert ids.shape == want_ids.shape == (db.queries["heldout"]["queries"].shape[0], 10)
    np.testing.assert_array_equal(ids, want_ids)
    assert np.array_equal(d.view(np.uint32), want_d.view(np.uint32))  # bit-identical, not merely close


def test_exact_methods_equal_brute_and_ground_truth(db):
    q = db.queries["perturbed"]["queries"]
    brute = posebench.Index("brute")
    brute.build(db.features)
    bids, bd = brute.search(q, k=10)
    # The database's stored exact ground truth (k = 100) starts with brute force's 10.
    np.testing.assert_array_equal(bids, db.queries["perturbed"]["gt_ids"][:, :10])
    # Exact by the registry's traits (as the C++ sweeps choose them), so approximate peer examples are
    # never constructed here (faiss-ivf's "faiss-ivf(nlist=4)" is refused: nprobe=8 exceeds nlist=4).
    def exact_by_traits(t, spec):
        return t["exact"] == "always" or (t["exact"] == "when_param" and f'{t["exact_param"]}={t["exact_value"]}' in spec)
    # Ours only: they match brute force bit for bit; the exact peers (FAISS's flat index sums otherwise)
    # are checked on distances with a tolerance in test_packaging.py.
    exact = [s for m in posebench.methods() if m["library"] == "posebench" for s in m["traits"]["examples"]
             if exact_by_traits(m["traits"], s) and posebench.Index(s).exact]
    assert len(exact) >= 5, exact
    for spec in exact:
        idx = posebench.Index(spec)
        idx.build(db.features)
        ids, d = idx.search(q, k=10)
        np.testing.assert_array_equal(ids, bids, err_msg=spec)
        np.testing.assert_array_equal(d, bd, err_msg=spec)


def test_padding_when_k_exceeds_base():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((5, 3)).astype(np.float32)
    idx = posebench.Index("kdtree")
    idx.build(x)
    ids, d = idx.search(x[:2], k=8)
    assert ids.shape == (2, 8)
    assert (ids[:, 5:] == -1).all() and np.isinf(d[:, 5:]).all()
    assert sorted(ids[0, :5]) == [0, 1, 2, 3, 4] and ids[0, 0] == 0 and d[0, 0] == 0.0
    want = np.sort(np.sqrt(((x[None, 1] - x) ** 2).sum(1)))  # true (not squared) distances
    np.testing.assert_allclose(d[1, :5], want, rtol=1e-5)


def test_spec_query_params_are_honoured_and_params_override_them(db):
    q = db.queries["heldout"]["queries"]
    brute = posebench.Index("brute")
    brute.build(db.features)
    bids, _ = brute.search(q, k=10)
    loose = posebench.Index("bbd(eps=4)")
    assert loose.query_params["eps"] == "4" and not loose.exact
    loose.build(db.features)
    ids_loose, _ = loose.search(q, k=10)
    assert not np.array_equal(ids_loose, bids)  # eps=4 from the spec is in force (observed: differs)
    ids_over, _ = loose.search(q, k=10, params={"eps": 0})
    np.testing.assert_array_equal(ids_over, bids)  # the call's eps=0 overrides the spec's: exact
    exact = posebench.Index("bbd(eps=0)")
    exact.build(db.features)
    np.testing.assert_array_equal(exact.search(q, k=10)[0], bids)
    np.testing.assert_array_equal(exact.search(q, k=10, params={"eps": 4})[0], ids_loose)
    with pytest.raises(posebench.SearchError, match="eps"):
        loose.search(q, k=10, params={"epsilon": 1})


def test_float32_c_contiguous_is_not_copied_other_floats_are(db):
    # copy=False: the borrow (test_packaging.py checks the default copy).
    x = db.features
    assert x.dtype == np.float32 and x.flags.c_contiguous
    idx = posebench.Index("kdtree")
    idx.build(x, copy=False)
    assert idx.base is x
    ref_ids, ref_d = idx.search(x[:50], k=5)
    for other in (x.astype(np.float64), np.asfortranarray(x), x.astype(">f4")):
        j = posebench.Index("kdtree")
        j.build(other, copy=False)
        assert j.base is not other and not np.shares_memory(j.base, other)
        assert j.base.dtype == np.float32 and j.base.flags.c_contiguous
        np.testing.assert_array_equal(j.base, x)
        ids, d = j.search(x[:50], k=5)
        np.testing.assert_array_equal(ids, ref_ids)
        np.testing.assert_array_equal(d, ref_d)
    ids, _ = idx.search(x[:50].astype(np.float64), k=5)  # queries too
    np.testing.assert_array_equal(ids, ref_ids)


@pytest.mark.parametrize("bad", [np.zeros((4, 3), np.int32), np.zeros((4, 3), np.int64), np.zeros((4, 3), bool),
                                 np.zeros((4, 3), object), np.zeros((4, 3), np.complex64), [[0.0, 1.0]]])
def test_non_float_input_is_a_type_error(bad):
    idx = posebench.Index("brute")
    with pytest.raises(TypeError):
        idx.build(bad)
    idx.build(np.zeros((4, 3), np.float32))
    with pytest.raises(TypeError):
        idx.search(bad, k=1)


def test_index_keeps_its_base_alive():
    x = np.random.default_rng(2).standard_normal((200, 6)).astype(np.float32)
    copy = x.copy()
    alive = weakref.ref(x)
    idx = posebench.Index("kdtree(leaf=4)")
    idx.build(x, copy=False)  # borrowed: the index must keep X itself alive
    del x
    gc.collect()
    assert alive() is not None
    ids, _ = idx.search(copy[:10], k=1)
    np.testing.assert_array_equal(ids[:, 0], np.arange(10))
    del idx
    gc.collect()
    assert alive() is None


def test_search_error_is_a_value_error_with_the_core_message(tmp_path, tiny):
    assert issubclass(posebench.SearchError, ValueError)
    spec = "kdtree(leef=3)"
    with pytest.raises(posebench.SearchError) as err:
        posebench.Index(spec)
    run = cli("search", "--index", spec, "--base", tiny / "features.npy",
              "--queries", tiny / "queries" / "heldout" / "queries.npy", "--out", tmp_path / "o", check=False)
    assert run.returncode != 0
    assert str(err.value) in run.stderr and "valid parameters" in str(err.value)


def test_bad_input_errors():
    x = np.random.default_rng(3).standard_normal((50, 4)).astype(np.float32)
    idx = posebench.Index("kdtree")
    with pytest.raises(posebench.SearchError, match="not built"):
        idx.search(x, k=1)
    with pytest.raises(posebench.SearchError):
        posebench.Index("nosuchmethod")
    idx.build(x)
    with pytest.raises(posebench.SearchError):
        idx.search(x[:, :3], k=1)  # wrong dimension
    with pytest.raises(posebench.SearchError):
        idx.search(x, k=0)
    q = x[:3].copy()
    q[1, 2] = np.nan
    with pytest.raises(posebench.SearchError):
        idx.search(q, k=1)
    with pytest.raises(posebench.SearchError, match="2-D"):
        idx.search(x[0], k=1)
    bad = x.copy()
    bad[7, 0] = np.inf
    with pytest.raises(posebench.SearchError):
        posebench.Index("kdtree").build(bad)
    ids, d = idx.search(np.zeros((0, 4), np.float32), k=3)  # no queries: empty answers
    assert ids.shape == (0, 3) and d.shape == (0, 3)


def test_gil_is_released_during_search(db):
    # While the main thread is inside one long search() call, another Python thread must run.
    # With the GIL held it could not execute a single bytecode between entering and leaving the call.
    idx = posebench.Index("brute")
    idx.build(db.features)
    q = np.tile(db.queries["heldout"]["queries"], (200, 1))
    stamps, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    idx.search(q, k=10, params={"threads": 1})
    t1 = time.perf_counter()
    stop.set()
    t.join()
    lo, hi = t0 + 0.25 * (t1 - t0), t0 + 0.75 * (t1 - t0)
    assert any(lo < s < hi for s in stamps), f"no tick inside the middle of a {t1 - t0:.3f} s search"


def test_concurrent_searches_agree(db):
    idx = posebench.Index("kdtree")
    idx.build(db.features)
    q = db.queries["perturbed"]["queries"]
    want = idx.search(q, k=10)
    got = [None] * 4

    def run(i):
        got[i] = idx.search(q, k=10, params={"threads": 1})

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for ids, d in got:
        np.testing.assert_array_equal(ids, want[0])
        np.testing.assert_array_equal(d, want[1])


def test_methods_lists_the_cli_registry_with_params_and_traits():
    ms = {m["name"]: m for m in posebench.methods()}
    listed = cli("search", "--list").stdout
    every = {line.split()[0] for line in listed.splitlines() if line and not line[0].isspace() and line.endswith("]")}
    assert set(ms) == every  # ours and the peers
    assert {"hnswlib", "faiss-ivf", "faiss-hnsw", "flann-kdtree", "nanoflann", "ann-kd"} <= every
    kd = ms["kdtree"]
    assert kd["library"] == "posebench" and kd["traits"]["exact"] == "always"
    leaf = next(p for p in kd["params"] if p["name"] == "leaf")
    assert leaf["kind"] == "build" and leaf["default"] == "64"
    bbd = ms["bbd"]["traits"]
    assert bbd["exact"] == "when_param" and bbd["exact_param"] == "eps" and bbd["exact_value"] == "0"
    assert any(p["name"] == "eps" and p["kind"] == "query" for p in ms["bbd"]["params"])


def test_load_database_matches_the_files(tiny, db):
    np.testing.assert_array_equal(db.features, np.load(tiny / "features.npy"))
    np.testing.assert_array_equal(db.frames, np.load(tiny / "frames.npy"))
    assert db.frames.dtype == np.int32 and db.frames.shape == (db.features.shape[0], 2)
    assert db.manifest == json.loads((tiny / "manifest.json").read_text())
    h = db.queries["heldout"]
    np.testing.assert_array_equal(h["gt_ids"], np.load(tiny / "queries" / "heldout" / "gt_ids.npy"))
    assert h["meta"]["set"] == "heldout"
    assert posebench.load_database(tiny, with_queries=False).queries == {}


def test_load_database_errors_name_the_file(tmp_path, tiny):
    with pytest.raises(posebench.DataError, match="nowhere"):
        posebench.load_database(tmp_path / "nowhere")
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in ("manifest.json", "frames.npy"):
        (broken / f).write_bytes((tiny / f).read_bytes())
    (broken / "features.npy").write_bytes((tiny / "features.npy").read_bytes()[:1000])  # truncated
    with pytest.raises(posebench.DataError, match="features.npy"):
        posebench.load_database(broken)


@pytest.mark.parametrize("spec", ["kdtree(leaf=8)", "bbd", "lsh", "decoupled"])
def test_saved_index_loads_and_answers_identically(db, tmp_path, spec):
    q = db.queries["heldout"]["queries"]
    idx = posebench.Index(spec)
    idx.build(db.features)
    path = tmp_path / "index.pbi"
    idx.save(path)  # str or os.PathLike
    loaded = posebench.Index.load(str(path), db.features)  # copied, as build() copies
    assert loaded.spec == idx.spec and np.array_equal(loaded.base, db.features)
    assert not np.shares_memory(loaded.base, db.features)
    for params in (None, {"threads": 1}):
        a, b = idx.search(q, k=10, params=params), loaded.search(q, k=10, params=params)
        np.testing.assert_array_equal(a[0], b[0])
        assert np.array_equal(a[1].view(np.uint32), b[1].view(np.uint32))
    other = db.features.copy()
    other[3, 4] += 0.01
    with pytest.raises(posebench.SearchError, match="different base") as err:
        posebench.Index.load(str(path), other)
    assert str(path) in str(err.value)
    with pytest.raises(posebench.SearchError, match="not built"):
        posebench.Index(spec).save(str(tmp_path / "x.pbi"))


def test_cli_save_index_then_load_index_gives_the_same_answers(tiny, db, tmp_path):
    saved = tmp_path / "kd.pbi"
    args = ["search", "--base", tiny / "features.npy", "--queries", tiny / "queries" / "heldout" / "queries.npy",
            "--k", 10]
    cli(*args, "--index", "kdtree(leaf=8)", "--out", tmp_path / "a", "--save-index", saved)
    cli(*args, "--index", "kdtree(leaf=8)", "--out", tmp_path / "b", "--load-index", saved)
    for f in ("ids.npy", "dists.npy"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    timing = json.loads((tmp_path / "b" / "timing.json").read_text())
    assert timing["load_index"] == str(saved) and timing["load_s"] > 0 and timing["build_s"] == 0
    # The file the CLI saved loads in Python too, over the same base.
    py = posebench.Index.load(str(saved), db.features)
    np.testing.assert_array_equal(py.search(db.queries["heldout"]["queries"], k=10)[0],
                                  np.load(tmp_path / "a" / "ids.npy"))
    run = cli(*args, "--index", "kdtree(leaf=16)", "--out", tmp_path / "c", "--load-index", saved, check=False)
    assert run.returncode != 0 and "holds 'kdtree(bounds=box,codes=f32,leaf=8," in run.stderr and str(saved) in run.stderr


# Streams (Index.open_stream, docs/streams.md): time-ordered queries, warm-started by kdtree and bbd(eps=0).
def stream_queries(db, n=300):
    """Base rows in their stored (clip) order with a little noise: coherent streams, as a ragdoll makes."""
    rng = np.random.default_rng(5)
    return (db.features[100:100 + n] + rng.normal(0, 0.01, (n, db.features.shape[1]))).astype(np.float32)


def kdtree_stream(db, k):
    """A kdtree over the database, coherent queries, search()'s ids for them, and a stream of k."""
    idx = posebench.Index("kdtree")
    idx.build(db.features)
    Q = stream_queries(db)
    return idx, Q, idx.search(Q, k=k)[0], idx.open_stream(k=k)


@pytest.mark.parametrize("spec", ["kdtree", "bbd(eps=0)", "brute", "bbd(eps=0.2)"])
def test_stream_answers_equal_search(db, spec):
    idx = posebench.Index(spec)
    idx.build(db.features)
    Q = stream_queries(db)
    want_ids, want_d = idx.search(Q, k=10)
    s = idx.open_stream(k=10)
    ids, dists = s.run(Q)
    assert np.array_equal(ids, want_ids) and np.array_equal(dists.view(np.int32), want_d.view(np.int32))
    one = idx.open_stream(k=10)
    for i in range(0, len(Q), 7):  # one query at a time, skipping rows: still exact, however far it jumps
        got_i, got_d = one.next(Q[i])
        assert got_i.shape == (10,) and np.array_equal(got_i, want_ids[i]) and np.array_equal(got_d, want_d[i])
    assert s.queries == len(Q) and s.k == 10
    if spec in ("kdtree", "bbd(eps=0)"):
        assert s.warm_queries > len(Q) // 2  # observed: all but the first
    else:
        assert s.warm_queries == 0  # no warm start: every query cold through search()


def test_stream_starts_reset_between_streams_and_are_checked(db):
    _, Q, want_ids, s = kdtree_stream(db, 5)
    ids, _ = s.run(Q, starts=np.array([0, 100, 200]))
    assert np.array_equal(ids, want_ids)
    assert s.warm_queries <= len(Q) - 3  # each start is answered cold
    for bad in (np.array([1, 5]), np.array([0, 5, 5]), np.array([0, len(Q)])):
        with pytest.raises(posebench.SearchError, match="starts"):
            s.run(Q, starts=bad)
    with pytest.raises(TypeError, match="starts"):
        s.run(Q, starts=[0, 10])
    with pytest.raises(posebench.SearchError, match="starts is empty"):
        s.run(Q, starts=np.array([], dtype=np.int64))
    with pytest.raises(posebench.SearchError, match="Q has 47 columns, the index 48"):
        s.run(Q[:, :47])


def test_stream_errors_name_the_problem_and_leave_the_stream_usable(db):
    idx = posebench.Index("kdtree")
    with pytest.raises(posebench.SearchError, match="not built"):
        idx.open_stream(k=3)
    idx.build(db.features)
    with pytest.raises(posebench.SearchError, match="k must be at least 1"):
        idx.open_stream(k=0)
    with pytest.raises(posebench.SearchError, match="larger than|exceeds|base"):
        idx.open_stream(k=len(db.features) + 1)
    s = idx.open_stream(k=3)
    with pytest.raises(posebench.SearchError, match="one pose"):
        s.next(db.features[:2])
    with pytest.raises(TypeError):
        s.next(db.features[0].astype(np.int32))
    q = db.features[10].copy()
    q[4] = np.nan
    with pytest.raises(posebench.SearchError):
        s.next(q)
    Q = stream_queries(db, 20)
    Q[7, 3] = np.inf
    with pytest.raises(posebench.SearchError, match="Q row 7"):
        s.run(Q)
    want_ids, _ = idx.search(db.features[10:11], k=3)
    assert np.array_equal(s.next(db.features[10])[0], want_ids[0])  # usable after the errors


def test_stream_keeps_its_index_alive_and_refuses_after_a_rebuild(db):
    idx = posebench.Index("kdtree")
    idx.build(db.features)
    want_ids, _ = idx.search(db.features[:1], k=4)
    s = idx.open_stream(k=4)
    ref = weakref.ref(idx)
    del idx
    gc.collect()
    assert ref() is not None  # the stream holds it
    assert np.array_equal(s.next(db.features[0])[0], want_ids[0])
    other = posebench.Index("kdtree")
    other.build(db.features)
    t = other.open_stream(k=4)
    other.build(db.features[::-1].copy())  # the stream borrowed the old base: it must not read it again
    with pytest.raises(posebench.SearchError, match="built again"):
        t.next(db.features[0])
    with pytest.raises(posebench.SearchError, match="built again"):
        t.reset()


def test_one_stream_used_from_two_threads_is_serialized(db):
    _, Q, want_ids, s = kdtree_stream(db, 10)
    out = [None, None]

    def work(i):
        out[i] = s.run(Q)[0]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert np.array_equal(out[0], want_ids) and np.array_equal(out[1], want_ids)


def test_builds_from_several_threads_keep_the_searched_base_alive():
    # Each thread builds the same index over its own base (copied by default) and drops it. Whichever
    # build wins, the base the index keeps (Index.base) must be the one it searches: each of its rows
    # finds itself at distance 0. Before the fix, a slower thread set its own base after another's
    # build, the searched one was freed, and answers came from garbage (11 of 30 trials).
    rng = np.random.default_rng(5)
    for trial in range(30):
        index = posebench.Index("brute")
        bases = [rng.standard_normal((2000, 48)).astype(np.float32) for _ in range(4)]

        def work(b):
            index.build(b)

        threads = [threading.Thread(target=work, args=(b,)) for b in bases]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        del bases, threads
        gc.collect()
        rng.standard_normal((4, 2000, 48))  # reuse the freed memory, as a dropped array's would be
        kept = np.array(index.base, copy=True)
        ids, dists = index.search(kept[:50], k=1)
        assert np.array_equal(ids[:, 0], np.arange(50)), f"trial {trial}: the index searches a base it did not keep"
        assert np.all(dists[:, 0] == 0), trial


def test_cli_save_index_never_replaces_an_input(tiny, tmp_path):
    # `--save-index DB/features.npy --base DB/features.npy` used to replace the base with the index file.
    import shutil
    base = tmp_path / "features.npy"
    shutil.copy(tiny / "features.npy", base)
    before = base.read_bytes()
    r = cli("search", "--base", base, "--queries", tiny / "queries" / "heldout" / "queries.npy", "--k", 1,
            "--index", "kdtree", "--out", tmp_path / "o", "--save-index", base, check=False)
    assert r.returncode != 0 and "refusing to overwrite" in r.stderr + r.stdout
    assert base.read_bytes() == before


def test_an_object_made_without_init_raises_instead_of_crashing(db):
    # `Index.__new__(Index).search(...)` used to dereference a null C++ object (SIGSEGV).
    q = db.queries["heldout"]["queries"][:2]
    bare = posebench.Index.__new__(posebench.Index)
    for call in (lambda: bare.search(q, 1), lambda: bare.build(db.features), lambda: bare.save("x.pbi"),
                 lambda: len(bare), lambda: bare.spec, lambda: bare.open_stream(1)):
        with pytest.raises(TypeError, match="never initialised"):
            call()
    assert "not initialised" in repr(bare)
    stream = posebench.Stream.__new__(posebench.Stream)
    with pytest.raises(TypeError, match="never initialised"):
        stream.next(q[0])


def test_saved_index_errors_name_a_folder_and_a_damaged_spec(db, tmp_path):
    # A folder gave std::bad_alloc naming nothing; a flipped bit in the spec text (rerank=0.1 -> 0.5)
    # loaded and answered differently, since no checksum covered it.
    with pytest.raises(posebench.SearchError, match="is a folder") as err:
        posebench.Index.load(str(tmp_path), db.features)
    assert str(tmp_path) in str(err.value)
    idx = posebench.Index("lsh(rerank=0.1)")
    idx.build(db.features)
    path = tmp_path / "lsh.pbi"
    idx.save(path)
    raw = path.read_bytes()
    at = raw.index(b"rerank=0.1")
    path.write_bytes(raw[:at] + b"rerank=0.5" + raw[at + len(b"rerank=0.1"):])
    with pytest.raises(posebench.SearchError, match="header's checksum does not match") as err:
        posebench.Index.load(str(path), db.features)
    assert str(path) in str(err.value)


def test_motion_matching_normalisation_matches_numpy(tmp_path):
    """The motion-matching builder's normalisation (datasets_tools/motion_matching.h) recomputed in numpy: the
    base's raw features are the stored rows un-normalised with the manifest's own mean and factor (an exact
    inverse whatever those are), and from them every column's mean and every block's factor, weight over the
    square root of its columns' mean variance, must come out as the manifest says."""
    if not (DATA / "tiny").is_dir():
        pytest.skip(f"no mocap data: {DATA / 'tiny'} is missing (set POSEBENCH_DATA)")
    out = tmp_path / "mm"
    cli("data", "build", "tiny", "--features", "motion-matching", "--rate", 60, "--mm-weight", "hip_velocity=2.5",
        "--out", out)
    manifest = json.loads((out / "manifest.json").read_text())
    f = np.load(out / "features.npy").astype(np.float64)
    mean = np.array(manifest["normalisation"]["mean"])
    factor = np.array(manifest["normalisation"]["factor"])
    raw = f / factor + mean
    assert np.allclose(raw.mean(axis=0), mean, atol=1e-4)
    weights = {"foot_positions": 0.75, "foot_velocities": 1.0, "hip_velocity": 2.5, "trajectory_positions": 1.0,
               "trajectory_directions": 1.5}
    for block in manifest["feature_layout"]:
        cols = slice(block["offset"], block["offset"] + block["size"])
        assert block["weight"] == weights[block["name"]]
        sd = np.sqrt(raw[:, cols].var(axis=0).mean())
        assert np.allclose(factor[cols], weights[block["name"]] / sd, rtol=1e-4), block["name"]

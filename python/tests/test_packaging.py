"""What a user of hnswlib or FAISS expects of the package (issue 35): the version, docstrings and type stubs,
len(), the base copied by default (copy=False borrows it), the CLI's k cap, every registered method (the peers
included) usable from Python, and the shared libraries the built module needs (docs/python.md).
"""
import ast
import os
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

import posebench
from posebench import _core

REPO = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("POSEBENCH_BINARY", REPO / "build" / "release" / "posebench"))
PACKAGE = Path(posebench.__file__).parent


def walk_data(n=3000, d=16, seed=3):
    # Clustered data (like poses: many near neighbours), float32 C-contiguous.
    rng = np.random.default_rng(seed)
    centres = rng.standard_normal((30, d)) * 3
    x = centres[rng.integers(0, 30, n)] + rng.standard_normal((n, d))
    return x.astype(np.float32)


def test_version_is_the_projects():
    text = (REPO / "pyproject.toml").read_text()
    want = re.search(r'^version = "([^"]+)"', text, re.M).group(1)
    assert posebench.__version__ == want == _core.__version__
    cmake = re.search(r"project\(posebench VERSION ([0-9.]+)", (REPO / "CMakeLists.txt").read_text()).group(1)
    assert cmake == want


def test_module_classes_and_methods_have_docstrings():
    for obj in (posebench, _core, posebench.Index, posebench.Stream, posebench.SearchError, posebench.DataError,
                posebench.load_database, posebench.methods, posebench.simd_level):
        assert obj.__doc__ and len(obj.__doc__.strip()) > 20, obj
    for cls in (posebench.Index, posebench.Stream):
        for name, member in vars(cls).items():
            if name.startswith("_") and name not in ("__init__", "__len__"):
                continue
            assert member.__doc__ and member.__doc__.strip(), f"{cls.__name__}.{name}"
    # The stream's class prints under its Python name, not the C++ one.
    assert "posebench._core.Stream" in posebench.Index.open_stream.__doc__
    assert "anonymous" not in posebench.Index.open_stream.__doc__
    assert "copy" in posebench.Index.build.__doc__ and "borrow" in posebench.Index.build.__doc__


def stub_names(path):
    tree = ast.parse(path.read_text())
    top, members = set(), {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            top.add(node.name)
            members[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        elif isinstance(node, ast.FunctionDef):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            top.add(node.target.id)
    return top, members


def test_type_stubs_are_installed_and_match_the_module():
    assert (PACKAGE / "py.typed").is_file()
    top, members = stub_names(PACKAGE / "_core.pyi")
    public = {n for n in dir(_core) if not n.startswith("_")} | {"__version__"}
    assert public == top - {"_Params", "_Answer"}
    for cls in ("Index", "Stream"):
        runtime = {n for n in dir(getattr(_core, cls)) if not n.startswith("_")}
        assert runtime == {n for n in members[cls] if not n.startswith("_")}, cls
    assert "__len__" in members["Index"]
    pkg_top, _ = stub_names(PACKAGE / "__init__.pyi")
    assert {"Database", "load_database"} <= pkg_top
    text = (PACKAGE / "__init__.pyi").read_text()
    for name in posebench.__all__:
        assert name in text, name


def test_len_is_the_base_size():
    idx = posebench.Index("kdtree")
    assert len(idx) == 0
    idx.build(walk_data(1234))
    assert len(idx) == 1234 == idx.size


def test_the_base_is_copied_by_default():
    x = walk_data()
    idx = posebench.Index("kdtree")
    idx.build(x)
    ids, d = idx.search(x[:20], k=3)
    assert not np.shares_memory(idx.base, x)
    assert not idx.base.flags.writeable  # the index's own copy cannot be written into either
    x[:] = 1e6  # writing into X after build changes no answer
    ids2, d2 = idx.search(idx.base[:20], k=3)
    np.testing.assert_array_equal(ids2, ids)
    np.testing.assert_array_equal(d2, d)
    assert np.all(d[:, 0] == 0) and np.all(ids[:, 0] == np.arange(20))


def test_copy_false_borrows_the_base(tmp_path):
    x = walk_data()
    q = x[:20].copy()
    idx = posebench.Index("brute")
    idx.build(x, copy=False)
    assert idx.base is x
    _, before = idx.search(q, k=1)
    assert np.all(before[:, 0] == 0)
    x[:20] += 10.0  # the documented hazard of the borrow: the index reads X as it now is
    _, after = idx.search(q, k=1)
    assert np.all(after[:, 0] > 0)
    # Index.load copies too unless told otherwise.
    kd = posebench.Index("kdtree")
    kd.build(x)
    kd.save(tmp_path / "kd.pbi")
    loaded = posebench.Index.load(tmp_path / "kd.pbi", x)
    assert not np.shares_memory(loaded.base, x) and not loaded.base.flags.writeable
    borrowed = posebench.Index.load(tmp_path / "kd.pbi", x, copy=False)
    assert borrowed.base is x


def test_k_is_capped_as_the_cli_caps_it(tmp_path):
    x = walk_data(500)
    idx = posebench.Index("brute")
    idx.build(x)
    # 4 GiB of results at 12 bytes per neighbour: one query may ask for at most this many.
    max_k = (4 << 30) // 12
    with pytest.raises(posebench.SearchError, match=f"k may be at most {max_k}"):
        idx.search(x[:1], k=10**9)
    with pytest.raises(posebench.SearchError, match=f"k may be at most {max_k // 2}"):
        idx.search(x[:2], k=max_k)
    ids, _ = idx.search(x[:1], k=600)  # k > n still pads
    assert (ids[0, 500:] == -1).all()
    # The CLI's own message for the same request names the same largest k.
    if BINARY.exists():
        np.save(tmp_path / "b.npy", x)
        np.save(tmp_path / "q.npy", x[:1])
        run = subprocess.run([str(BINARY), "-q", "search", "--index", "brute", "--base", str(tmp_path / "b.npy"),
                              "--queries", str(tmp_path / "q.npy"), "--k", str(10**9), "--out", str(tmp_path / "o")],
                             capture_output=True, text=True)
        assert run.returncode != 0 and f"k may be at most {max_k}" in run.stderr


PEERS = {"hnswlib", "faiss", "flann", "nanoflann", "ann"}


def test_every_registered_method_is_available_the_peers_included():
    listed = {m["name"]: m for m in posebench.methods()}
    assert PEERS <= {m["library"] for m in listed.values()}
    # d = 48: 16 joints of 3 coordinates, as decoupled and paired read poses; n small enough for
    # flann-auto's autotuning, whose time grows fast with n.
    x = walk_data(n=800, d=48)
    q = walk_data(100, d=48, seed=9)
    brute = posebench.Index("brute")
    brute.build(x)
    want_ids, want_d = brute.search(q, k=10)
    for name, m in listed.items():
        # The method at its defaults, and every exact example (the oracle sweeps' specs).
        t = m["traits"]
        exact_examples = [e for e in t["examples"] if t["exact"] == "always" or
                          (t["exact"] == "when_param" and f'{t["exact_param"]}={t["exact_value"]}' in e)]
        specs = [name] + exact_examples
        for spec in specs:
            idx = posebench.Index(spec)
            idx.build(x)
            assert len(idx) == len(x)
            ids, d = idx.search(q, k=10)
            assert ids.shape == (100, 10) and ids.dtype == np.int64 and d.dtype == np.float32
            if idx.exact:  # ties: compare distances, not ids
                np.testing.assert_allclose(d, want_d, rtol=1e-5, atol=1e-5, err_msg=spec)
            else:  # every approximate example answers with real base rows at their true distances
                valid = ids >= 0
                assert valid.all(), spec
                true = np.linalg.norm(x[ids] - q[:, None, :], axis=2)
                np.testing.assert_allclose(d, true, rtol=1e-4, atol=1e-4, err_msg=spec)


def recall(ids, want):
    return np.mean([len(set(a) & set(b)) / len(b) for a, b in zip(ids, want)])


@pytest.mark.parametrize("spec,floor", [
    ("hnswlib(M=16)", 0.95),            # observed: 0.996
    ("faiss-ivf", 0.85),                # observed: 0.93
    ("faiss-hnsw", 0.88),               # observed: 0.943
    ("flann-kdtree", 1.0),              # exact at its default eps = 0
    ("nanoflann", 1.0),                 # exact
    ("ann-kd", 1.0),                    # exact at its default eps = 0
])
def test_peers_from_python_meet_their_recall_floors(spec, floor):
    x = walk_data(5000, 24, seed=4)
    q = walk_data(200, 24, seed=5)
    brute = posebench.Index("brute")
    brute.build(x)
    want, _ = brute.search(q, k=10)
    idx = posebench.Index(spec)
    idx.build(x)
    ids, _ = idx.search(q, k=10)
    assert recall(ids, want) >= floor, (spec, recall(ids, want))


def test_shared_library_dependencies_are_the_documented_ones():
    # docs/python.md lists what the (non-manylinux) wheel needs from the system; every one must resolve.
    if not shutil.which("ldd"):
        pytest.skip("no ldd")
    so = Path(_core.__file__)
    out = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    assert "not found" not in out, out
    names = {line.split()[0] for line in out.splitlines() if "=>" in line}
    # FAISS (Debian ships it static only) and FLANN (its static target) are compiled in; ANN is not.
    for lib in ("libann", "libgomp", "libblas", "libstdc++"):
        assert any(n.startswith(lib) for n in names), (lib, sorted(names))
    doc = (REPO / "docs" / "python.md").read_text()
    for n in names:
        stem = n.split(".so")[0]
        if stem in ("libc", "libm", "libpthread", "libdl", "librt"):  # glibc
            continue
        assert f"`{stem}.so" in doc, f"{n} is linked but not listed in docs/python.md"


def test_sdist_holds_the_cpp_core_and_nothing_else(tmp_path):
    # scikit-build-core's own sdist hook (what `python -m build --sdist` calls), from the repository root.
    from scikit_build_core.build import build_sdist
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        name = build_sdist(str(tmp_path))
    finally:
        os.chdir(cwd)
    with tarfile.open(tmp_path / name) as tar:
        files = {m.name.split("/", 1)[1] for m in tar.getmembers() if m.isfile()}
    for need in ("pyproject.toml", "CMakeLists.txt", "LICENSE", "cmake/PosebenchDependencies.cmake", "search/kdtree.cpp",
                 "search/stream.cpp", "datasets_tools/CMakeLists.txt", "bench/peers/hnswlib.cpp",
                 "bench/harness/config.h", "python/CMakeLists.txt", "python/src/module.cpp",
                 "python/posebench/__init__.py", "python/posebench/_core.pyi", "python/posebench/py.typed"):
        assert need in files, need
    for f in files:
        assert not f.startswith(("tests/", "reports/", "build/", ".venv/", "bench/cli/", "bench/pipeline/")), f

// `posebench data export NAME --format ann-benchmarks`: runs the built posebench executable on the `tiny`
// database (built into a temporary cache) and reads the file back with h5py from the project's venv,
// checking the ann-benchmarks layout and that neighbors/distances are the exact answers for test vs train
// (recomputed in numpy). Skips with a message when the executable, the venv or the mocap data is missing.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/brute.h"

namespace fs = std::filesystem;

namespace {

fs::path posebench_executable() {
  // tests/<this test> sits in <build>/tests; the executable in <build>.
  const fs::path self = fs::read_symlink("/proc/self/exe");
  return self.parent_path().parent_path() / "posebench";
}

struct TempDir {
  fs::path path;
  TempDir() : path(fs::temp_directory_path() / ("posebench-export-test-" + std::to_string(::getpid()))) {
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

int sh(const std::string& cmd) { return std::system(cmd.c_str()); }

TEST(PeersExport, AnnBenchmarksLayoutReadsBackWithH5py) {
  const fs::path exe = posebench_executable();
  const fs::path python = fs::path(POSEBENCH_SOURCE_DIR) / ".venv" / "bin" / "python";
  if (!fs::exists(exe)) GTEST_SKIP() << "posebench executable not built at " << exe;
  if (!fs::exists(python) || sh("'" + python.string() + "' -c 'import h5py, numpy' 2>/dev/null") != 0)
    GTEST_SKIP() << "no h5py in " << python;
  std::string data_dir;
  try {
    data_dir = posebench::data::resolve_data_dir();
  } catch (const std::exception& e) {
    GTEST_SKIP() << "no mocap data: " << e.what();
  }
  TempDir tmp;
  ::setenv("POSEBENCH_CACHE", (tmp.path / "cache").c_str(), 1);
  posebench::data::DatabaseSpec spec;
  spec.name = "tiny";
  const std::string db = posebench::data::ensure_database(spec, data_dir, posebench::search::exact_knn);

  const fs::path out = tmp.path / "tiny.hdf5";
  ASSERT_EQ(sh("'" + exe.string() + "' -q data export '" + db + "' --format ann-benchmarks --query-set heldout --out '" +
               out.string() + "'"),
            0);
  ASSERT_TRUE(fs::exists(out));

  const fs::path script = tmp.path / "check.py";
  std::ofstream(script) << R"(import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], 'r')
assert set(f.keys()) == {'train', 'test', 'neighbors', 'distances'}, list(f.keys())
assert f.attrs['distance'] == 'euclidean', f.attrs['distance']
assert f.attrs['point_type'] == 'float'
tr, te, nb, di = f['train'][:], f['test'][:], f['neighbors'][:], f['distances'][:]
assert tr.dtype == np.float32 and te.dtype == np.float32 and di.dtype == np.float32, (tr.dtype, te.dtype, di.dtype)
assert nb.dtype == np.int32, nb.dtype
assert tr.shape[1] == te.shape[1] == 48 and int(f.attrs['dimension']) == 48
assert nb.shape == di.shape == (te.shape[0], 100), (nb.shape, di.shape)
d = np.sqrt(((te[:, None, :].astype(np.float64) - tr[None, :, :]) ** 2).sum(-1))
assert np.allclose(np.sort(d, 1)[:, :100], di, atol=1e-4), 'distances are not the exact 100 nearest'
assert np.allclose(d[np.arange(len(te))[:, None], nb], di, atol=1e-4), 'neighbors do not match distances'
assert (np.diff(di, axis=1) >= 0).all()
print('ok', tr.shape, te.shape)
)";
  EXPECT_EQ(sh("'" + python.string() + "' '" + script.string() + "' '" + out.string() + "'"), 0);

  // Bad input: an unknown format and an unknown query set are errors, and no file is left behind.
  const fs::path bad = tmp.path / "bad.hdf5";
  EXPECT_NE(sh("'" + exe.string() + "' -q data export '" + db + "' --format fvecs --out '" + bad.string() + "' 2>/dev/null"), 0);
  EXPECT_NE(sh("'" + exe.string() + "' -q data export '" + db + "' --query-set nosuch --out '" + bad.string() +
               "' 2>/dev/null"),
            0);
  EXPECT_FALSE(fs::exists(bad));
}

}  // namespace

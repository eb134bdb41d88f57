// The `posebench` executable's data commands and option wiring, run as a user runs them (issue 15):
// global options after the subcommand, databases from your own BVH folder through a joint-map file,
// ann-benchmarks import, results export and merge. Every test works in its own temporary folder with
// its own cache; data comes from the real tiny copies in the data directory and is never written into
// the repository.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <set>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/cli_testing.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/npy.h"

namespace fs = std::filesystem;
namespace pd = posebench::data;
using nlohmann::json;
using posebench::testing::slurp;
using posebench::testing::spit;

namespace {

struct Result {
  int status = 0;
  std::string out;  // stdout and stderr together
  bool ok() const { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }
  int code() const { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }
};

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("posebench_cli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
             std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "cache");
    data_ = pd::resolve_data_dir();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  // Runs the binary with its own cache and NO $POSEBENCH_DATA (so --data is what sets the data dir).
  Result posebench(const std::vector<std::string>& args, const std::map<std::string, std::string>& env = {}) {
    const fs::path log = root_ / ("log-" + std::to_string(++logs_) + ".txt");
    const pid_t pid = fork();
    if (pid == 0) {
      setenv("POSEBENCH_CACHE", (root_ / "cache").c_str(), 1);
      unsetenv("POSEBENCH_DATA");
      setenv("OMP_NUM_THREADS", "1", 1);
      posebench::testing::exec_posebench(args, env, log);
    }
    Result r;
    waitpid(pid, &r.status, 0);
    r.out = slurp(log);
    return r;
  }
  fs::path root_;
  std::string data_;
  int logs_ = 0;
};

// ---------------------------------------------------------------- global options anywhere

TEST_F(Cli, GlobalOptionsAreAcceptedAfterTheSubcommand) {
  // Before the subcommand (always worked) and after it, at either depth: the same database.
  const fs::path a = root_ / "a", b = root_ / "b", c = root_ / "c";
  const Result before = posebench({"--data", data_, "-q", "data", "build", "tiny", "--out", a.string()});
  ASSERT_TRUE(before.ok()) << before.out;
  const Result after = posebench({"data", "build", "tiny", "--out", b.string(), "--data", data_, "-q"});
  ASSERT_TRUE(after.ok()) << after.out;
  const Result middle = posebench({"data", "--data", data_, "build", "-q", "tiny", "--out", c.string()});
  ASSERT_TRUE(middle.ok()) << middle.out;
  EXPECT_EQ(slurp(a / "features.npy"), slurp(b / "features.npy"));
  EXPECT_EQ(slurp(a / "features.npy"), slurp(c / "features.npy"));
  // -q after the subcommand really is quiet: no "[data]" progress lines.
  EXPECT_EQ(after.out.find("[data]"), std::string::npos) << after.out;

  // --data after the subcommand really is used: a missing folder there is the error, named.
  const Result missing = posebench({"data", "build", "tiny", "--out", (root_ / "d").string(), "--data",
                                    (root_ / "no-such-folder").string()});
  EXPECT_EQ(missing.code(), 1) << missing.out;
  EXPECT_NE(missing.out.find("no-such-folder"), std::string::npos) << missing.out;
  EXPECT_FALSE(fs::exists(root_ / "d"));

  // $POSEBENCH_DATA still works, and an option nobody knows is still an error naming it.
  const Result env = posebench({"data", "list"}, {{"POSEBENCH_DATA", data_}});
  EXPECT_TRUE(env.ok()) << env.out;
  EXPECT_NE(env.out.find("data directory: " + data_), std::string::npos) << env.out;
  const Result bogus = posebench({"data", "list", "--bogus", "--data", data_});
  EXPECT_NE(bogus.code(), 0);
  EXPECT_NE(bogus.out.find("--bogus"), std::string::npos) << bogus.out;
}

TEST_F(Cli, DataIsOneCommandWithOneDescriptionOverItsFiveSubcommands) {
  // data.cpp, export.cpp, import.cpp and retarget_report.cpp each add to `data` (bench/cli/command.h:
  // data_command): one command, described once, whatever order the files register in.
  const Result top = posebench({"--help"});
  const std::string description = "pose databases: list the mocap datasets, build pose databases from them, export and "
                                  "import them (ann-benchmarks HDF5), retarget their clips onto the ragdoll";
  EXPECT_NE(top.out.find(description), std::string::npos) << top.out;
  std::size_t data_lines = 0;
  for (std::size_t at = top.out.find("\n  data "); at != std::string::npos; at = top.out.find("\n  data ", at + 1))
    ++data_lines;
  EXPECT_EQ(data_lines, 1u) << top.out;
  const Result data = posebench({"data", "--help"});
  for (const char* sub : {"list", "build", "export", "import", "retarget-report"})
    EXPECT_NE(data.out.find(std::string("\n  ") + sub + " "), std::string::npos) << sub << ": " << data.out;
  const Result none = posebench({"data"});
  EXPECT_NE(none.code(), 0) << "one subcommand is required: " << none.out;
}

// The retarget report over the tiny data: its five BVH clips (the DeepMimic ones are the character's own),
// the figures on stdout and in --json; an unknown dataset is refused by name.
TEST_F(Cli, RetargetReportPrintsAndWritesItsFigures) {
  const fs::path out = root_ / "retarget.json";
  const Result r = posebench({"data", "retarget-report", "tiny", "--data", data_, "--json", out.string()});
  ASSERT_TRUE(r.ok()) << r.out;
  EXPECT_NE(r.out.find("retarget report: tiny at 30 Hz onto the DeepMimic humanoid, 5 clips (0 skipped)"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("planted-ankle slip"), std::string::npos) << r.out;
  const json j = json::parse(slurp(out));
  EXPECT_EQ(j["clips"], 5);
  EXPECT_GT(j["frames"].get<int>(), 500);
  EXPECT_GT(j["error_median_m"].get<double>(), 0.0);
  EXPECT_LT(j["error_median_m"].get<double>(), 0.05);
  EXPECT_LE(j["frames_clamped_fraction"].get<double>(), 0.05);
  const Result bad = posebench({"data", "retarget-report", "nosuch", "--data", data_});
  EXPECT_FALSE(bad.ok());
  EXPECT_NE(bad.out.find("nosuch"), std::string::npos) << bad.out;
}

// ---------------------------------------------------------------- your own mocap

// `text` with every ROOT / JOINT name prefixed by `prefix`, so no built-in family matches.
std::string rename_joints(const std::string& text, const std::string& prefix) {
  std::string out;
  std::size_t at = 0;
  while (at < text.size()) {
    std::size_t end = text.find('\n', at);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(at, end - at);
    const std::size_t word = line.find_first_not_of(" \t");
    for (const char* kw : {"ROOT", "JOINT"}) {
      const std::string k = std::string(kw) + " ";
      if (word != std::string::npos && line.compare(word, k.size(), k) == 0) {
        const std::size_t name = line.find_first_not_of(" \t", word + k.size());
        line.insert(name, prefix);
      }
    }
    out += line;
    if (end < text.size()) out += '\n';
    at = end + 1;
  }
  return out;
}

json renamed_daz_map(const std::string& prefix) {
  const char* canon[] = {"root", "chest", "neck", "head", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder",
                         "r_elbow", "r_wrist", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"};
  const char* daz[] = {"hip", "chest", "neck", "head", "lShldr", "lForeArm", "lHand", "rShldr",
                       "rForeArm", "rHand", "lThigh", "lShin", "lFoot", "rThigh", "rShin", "rFoot"};
  json joints = json::object();
  for (int i = 0; i < 16; ++i) joints[canon[i]] = prefix + daz[i];
  return json{{"format", "posebench-joint-map/1"}, {"units_m", 0.01}, {"skip_frames", 5}, {"up_axis", "y"}, {"joints", joints}};
}

// Two real CMU clips (cmu-daz family) copied into the test's folder, once as they are and once with
// every joint renamed. The renamed ones with the equivalent joint map give byte-identical databases;
// that database then goes through run (by path) and the report, and `data list` shows it.
TEST_F(Cli, OwnMocapThroughAJointMapBuildsRunsAndReports) {
  const fs::path src = root_ / "src" / "sub", ren = root_ / "renamed" / "deeper" / "sub", map = root_ / "rig.json";
  for (const char* clip : {"07_12.bvh", "09_01.bvh"}) {
    const std::string text = slurp(fs::path(data_) / "tiny" / "cmu" / clip);
    ASSERT_FALSE(text.empty()) << clip;
    spit(src / clip, text);
    spit(ren / clip, rename_joints(text, "mx_"));
  }
  spit(map, renamed_daz_map("mx_").dump(2));
  const std::vector<std::string> opts = {"--holdout", "2", "--perturbed-queries", "200", "-q"};
  auto build = [&](std::vector<std::string> args) {
    args.insert(args.end(), opts.begin(), opts.end());
    return posebench(args);
  };

  // The built-in family (detected, no map) and the equivalent map on the renamed rig: identical.
  const fs::path ref = root_ / "ref", own = root_ / "own";
  const Result r1 = build({"data", "build", "mine", "--from", (root_ / "src").string(), "--out", ref.string()});
  ASSERT_TRUE(r1.ok()) << r1.out;
  const Result r2 = build({"data", "build", "mine", "--from", (root_ / "renamed").string(), "--joint-map", map.string(),
                           "--out", own.string()});
  ASSERT_TRUE(r2.ok()) << r2.out;
  for (const char* f : {"features.npy", "frames.npy", "queries/heldout/queries.npy", "queries/heldout/gt_ids.npy",
                        "queries/perturbed/queries.npy", "queries/perturbed/gt_dists.npy"}) {
    ASSERT_TRUE(fs::exists(own / f)) << f;
    EXPECT_EQ(slurp(ref / f), slurp(own / f)) << f;
  }
  const json m = json::parse(slurp(own / "manifest.json"));
  EXPECT_EQ(m.at("joint_map").at("sha256").get<std::string>().size(), 64u);
  EXPECT_EQ(m.at("joint_map").at("map"), renamed_daz_map("mx_"));
  EXPECT_EQ(m.at("joint_map").at("path"), map.string());
  EXPECT_EQ(m.at("sources").size(), 2u);
  EXPECT_EQ(m.at("sources")[0].at("path"), "deeper/sub/07_12.bvh");  // found recursively, relative to --from
  EXPECT_EQ(m.at("sources")[0].at("family"), "joint-map:rig.json");
  EXPECT_EQ(m.at("sources")[0].at("lead_in_skipped"), 5);
  // Your own folder has no MANIFEST.csv: its sources say their licence is not listed, and the count says so too.
  EXPECT_EQ(m.at("sources")[0].at("licence"), "not listed in the data directory's MANIFEST.csv");
  EXPECT_EQ(m.at("licences").at("not listed in the data directory's MANIFEST.csv"), 2);

  // Re-reading a source clip through the manifest (what stream query sets do) gives the database's
  // rows of that clip: the base clip's rows, all kept at keyframes tau = 0.
  {
    const pd::PoseDatabase db = pd::load_database(own.string(), false);
    ASSERT_EQ(m.at("sources")[0].at("role"), "base");
    const pd::Array2D<float> rows = pd::source_clip_features(m, "deeper/sub/07_12.bvh", 30.0);
    std::vector<float> in_db;
    for (std::int64_t i = 0; i < db.size(); ++i)
      if (db.frames(i, 0) == 0) in_db.insert(in_db.end(), db.features.row(i), db.features.row(i) + db.dim());
    EXPECT_EQ(rows.data, in_db);
    EXPECT_GT(rows.rows, 10);
  }

  // Without the map the renamed rig is refused, naming the family it came closest to and the fix.
  const Result nomap = build({"data", "build", "mine", "--from", (root_ / "renamed").string(), "--out", (root_ / "x").string()});
  EXPECT_EQ(nomap.code(), 1);
  EXPECT_NE(nomap.out.find("closest family 'cmu-daz'"), std::string::npos) << nomap.out;
  EXPECT_NE(nomap.out.find("--joint-map"), std::string::npos) << nomap.out;
  // A built-in name cannot be shadowed; a joint map without --from is refused.
  const Result shadow = build({"data", "build", "cmu", "--from", (root_ / "renamed").string(), "--joint-map", map.string()});
  EXPECT_EQ(shadow.code(), 1);
  EXPECT_NE(shadow.out.find("'cmu' is a built-in dataset"), std::string::npos) << shadow.out;
  const Result nofrom = build({"data", "build", "tiny", "--joint-map", map.string(), "--data", data_});
  EXPECT_EQ(nofrom.code(), 1);
  EXPECT_NE(nofrom.out.find("needs its folder (--from DIR)"), std::string::npos) << nofrom.out;
  // A map naming a joint the files lack: the clips are reported with the closest names, nothing written.
  json bad = renamed_daz_map("mx_");
  bad["joints"]["l_wrist"] = "mx_lHnd";
  spit(root_ / "bad.json", bad.dump());
  const Result badmap = build({"data", "build", "mine", "--from", (root_ / "renamed").string(), "--joint-map",
                               (root_ / "bad.json").string(), "--out", (root_ / "y").string()});
  EXPECT_EQ(badmap.code(), 1);
  EXPECT_NE(badmap.out.find("l_wrist -> 'mx_lHnd' (closest: mx_lHand"), std::string::npos) << badmap.out;
  EXPECT_FALSE(fs::exists(root_ / "y"));

  // run by path, then the report.
  const json config = {{"name", "own"}, {"k", 10}, {"threads", {1}}, {"query_sets", {"heldout", "perturbed"}},
                       {"datasets", {{{"name", "mine"}, {"path", own.string()}}}}, {"methods", {"brute", "kdtree"}}};
  spit(root_ / "own.json", config.dump(2));
  const Result run = posebench({"run", "--config", (root_ / "own.json").string(), "--out", (root_ / "results").string(), "-q"});
  ASSERT_TRUE(run.ok()) << run.out;
  const json brute = json::parse(slurp(root_ / "results" / "runs" / "mine__brute.json"));
  ASSERT_EQ(brute.at("status"), "ok") << brute.dump();
  ASSERT_EQ(brute.at("records").size(), 2u);
  for (const auto& r : brute.at("records")) {
    EXPECT_EQ(r.at("status"), "ok");
    EXPECT_EQ(r.at("recall_at_k").get<double>(), 1.0);  // brute against the database's own exact ground truth
    EXPECT_EQ(r.at("n_base").get<long long>(), m.at("n").get<long long>());
  }
  const Result report = posebench({"report", (root_ / "results").string(), "--out", (root_ / "report").string(), "-q"});
  ASSERT_TRUE(report.ok()) << report.out;
  const std::string md = slurp(root_ / "report" / "report.md");
  EXPECT_NE(md.find("mine"), std::string::npos);
  EXPECT_TRUE(fs::exists(root_ / "report" / "index.html"));

  // data list shows it: built into the cache, and the --out ones.
  const Result cached = posebench({"data", "build", "mine", "--from", (root_ / "renamed").string(), "--joint-map", map.string(),
                                   "--holdout", "2", "-q"});
  ASSERT_TRUE(cached.ok()) << cached.out;
  const Result list = posebench({"data", "list", "--data", data_});
  ASSERT_TRUE(list.ok()) << list.out;
  EXPECT_NE(list.out.find("  mine-"), std::string::npos) << list.out;
  EXPECT_NE(list.out.find("from " + (root_ / "renamed").string() + " with joint map " + map.string()), std::string::npos) << list.out;
  EXPECT_NE(list.out.find(own.string()), std::string::npos) << list.out;
}

// Every clip row replaced by the first: a clip that never moves.
std::string frozen_clip(const std::string& bvh) {
  const std::size_t motion = bvh.find("Frame Time:");
  const std::size_t first = bvh.find('\n', motion) + 1, end = bvh.find('\n', first) + 1;
  std::string out = bvh.substr(0, first);
  const std::string row = bvh.substr(first, end - first);
  const std::size_t frames = std::count(bvh.begin() + first, bvh.end(), '\n');
  for (std::size_t i = 0; i < frames; ++i) out += row;
  return out;
}

// Own mocap inputs are bounded and checked before anything is written: .BVH / .Bvh clips are read (they
// were skipped silently); --joint-map /dev/zero is refused by its size (it hung, memory growing); a key
// given twice in a map is refused naming it (the last one won); scales that round the features to zero
// (units_m 1e-300, --position-weight 1e-300, which built an all-zero database with exit 0), clips that
// never move, --keyframes nan (it wrote the database, then failed) and --perturbed-queries 100000000
// (std::bad_alloc) name the option or file; names that are paths (`/abs`, `../../n`, `a/b`) are refused
// before any lock file is written outside the cache.
TEST_F(Cli, OwnMocapInputsAreBoundedAndCheckedBeforeAnyWrite) {
  const fs::path src = root_ / "src";
  spit(src / "07_12.BVH", slurp(fs::path(data_) / "tiny" / "cmu" / "07_12.bvh"));
  spit(src / "sub" / "09_01.Bvh", slurp(fs::path(data_) / "tiny" / "cmu" / "09_01.bvh"));
  const fs::path db = root_ / "db";
  const Result ok = posebench({"data", "build", "mine", "--from", src.string(), "--holdout", "2", "--out", db.string(), "-q"});
  ASSERT_TRUE(ok.ok()) << ok.out;
  EXPECT_EQ(json::parse(slurp(db / "manifest.json")).at("sources").size(), 2u);

  auto expect_refused = [&](std::vector<std::string> extra, const std::string& what, const std::string& name = "mine") {
    const fs::path out = root_ / "refused";
    std::vector<std::string> args = {"data", "build", name, "--from", src.string(), "--holdout", "2", "--out", out.string(), "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    const Result r = posebench(args);
    EXPECT_EQ(r.code(), 1) << what << ": " << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(out)) << what;
  };
  expect_refused({"--joint-map", "/dev/zero"}, "/dev/zero: more than the limit of 1048576 bytes for a joint map file");
  json map = renamed_daz_map("");
  std::string twice = map.dump();
  twice.insert(twice.find("\"units_m\""), "\"units_m\": 0.01, ");
  spit(root_ / "twice.json", twice);
  expect_refused({"--joint-map", (root_ / "twice.json").string()},
                 (root_ / "twice.json").string() + ": duplicate key 'units_m' in the object at the top level");
  map["units_m"] = 1e-300;
  spit(root_ / "tiny-units.json", map.dump());
  expect_refused({"--joint-map", (root_ / "tiny-units.json").string()}, "\"units_m\" must be a positive number of metres per file unit, finite and above 1e-06");
  expect_refused({"--position-weight", "1e-300"}, "--position-weight (position_weight) must be a finite number above 1e-06, got 1e-300");
  expect_refused({"--keyframes", "nan"}, "--keyframes (keyframe_tau) must be a finite number >= 0, got nan");
  expect_refused({"--perturbed-queries", "100000000"}, "--perturbed-queries (perturbed_queries) is 100000000, over the limit of 1000000");

  const fs::path frozen = root_ / "frozen";
  spit(frozen / "07_12.bvh", frozen_clip(slurp(fs::path(data_) / "tiny" / "cmu" / "07_12.bvh")));
  const Result still = posebench({"data", "build", "still", "--from", frozen.string(), "--holdout", "0",
                                  "--out", (root_ / "still").string(), "-q"});
  EXPECT_EQ(still.code(), 1) << still.out;
  EXPECT_NE(still.out.find("database 'still': all"), std::string::npos) << still.out;
  EXPECT_NE(still.out.find("feature rows are identical (zero variance)"), std::string::npos) << still.out;
  EXPECT_FALSE(fs::exists(root_ / "still"));

  // Into the cache (no --out): a name that is a path is refused before its lock file is made.
  for (const std::string name : {"/abs", "../../n", "a/b"}) {
    const Result r = posebench({"data", "build", name, "--from", src.string(), "-q"});
    EXPECT_EQ(r.code(), 1) << name << ": " << r.out;
    EXPECT_NE(r.out.find("database name '" + name + "' must be a plain name"), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(root_ / "cache" / "db" / "a")) << "a folder made for 'a/b'";
  for (const fs::path& dir : {root_, fs::path("/")})
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string f = e.path().filename().string();
      EXPECT_FALSE(e.path().extension() == ".lock" && (f.rfind("abs-", 0) == 0 || f.rfind("n-", 0) == 0))
          << "lock file outside the cache: " << e.path();
    }
}

// ---------------------------------------------------------------- ann-benchmarks import

// A minimal ann-benchmarks file: the four datasets and the distance attribute.
void write_ann_file(const fs::path& path, const pd::Array2D<float>& train, const pd::Array2D<float>& test,
                    const std::vector<std::int32_t>& ids, const pd::Array2D<float>& dists, const std::string& distance,
                    bool with_neighbors = true) {
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  auto put = [&](const char* name, hid_t type, const void* data, std::int64_t rows, std::int64_t cols) {
    const hsize_t dims[2] = {hsize_t(rows), hsize_t(cols)};
    const hid_t sp = H5Screate_simple(2, dims, nullptr);
    const hid_t ds = H5Dcreate2(f, name, type, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data);
    H5Dclose(ds);
    H5Sclose(sp);
  };
  put("train", H5T_NATIVE_FLOAT, train.data.data(), train.rows, train.cols);
  put("test", H5T_NATIVE_FLOAT, test.data.data(), test.rows, test.cols);
  if (with_neighbors) put("neighbors", H5T_NATIVE_INT32, ids.data(), dists.rows, dists.cols);
  put("distances", H5T_NATIVE_FLOAT, dists.data.data(), dists.rows, dists.cols);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  const hid_t sp = H5Screate(H5S_SCALAR);
  const hid_t at = H5Acreate2(f, "distance", t, sp, H5P_DEFAULT, H5P_DEFAULT);
  const char* v = distance.c_str();
  H5Awrite(at, t, &v);
  H5Aclose(at);
  H5Sclose(sp);
  H5Tclose(t);
  H5Fclose(f);
}

// export -> import gives back the database's base, queries and ground truth bit for bit; a second
// round trip changes nothing; the imported folder runs through `run` with brute at recall 1.
TEST_F(Cli, AnnBenchmarksImportRoundTripsWithExportAndRuns) {
  const fs::path db = root_ / "tiny", h5 = root_ / "tiny.hdf5", imp = root_ / "imported";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db.string(), "--data", data_, "-q"}).ok());
  const Result ex = posebench({"data", "export", db.string(), "--query-set", "perturbed", "--out", h5.string(), "-q"});
  ASSERT_TRUE(ex.ok()) << ex.out;
  const Result im = posebench({"data", "import", h5.string(), "--format", "ann-benchmarks", "--out", imp.string()});
  ASSERT_TRUE(im.ok()) << im.out;
  // The set keeps its name (the file's posebench_query_set attribute).
  for (const char* f : {"features.npy", "queries/perturbed/queries.npy", "queries/perturbed/gt_ids.npy",
                        "queries/perturbed/gt_dists.npy"}) {
    ASSERT_TRUE(fs::exists(imp / f)) << f;
    EXPECT_EQ(slurp(db / f), slurp(imp / f)) << f;
  }
  const pd::PoseDatabase loaded = pd::load_database(imp.string());  // loads and checks like any database
  EXPECT_EQ(loaded.manifest.at("source_format"), "ann-benchmarks");
  EXPECT_EQ(loaded.manifest.at("dataset"), "tiny");
  EXPECT_EQ(loaded.frames(3, 0), -1);
  EXPECT_EQ(loaded.frames(3, 1), 3);
  // Round trip of the imported one, with another set name.
  const fs::path h5b = root_ / "again.hdf5", imp2 = root_ / "imported2";
  ASSERT_TRUE(posebench({"data", "export", imp.string(), "--query-set", "perturbed", "--out", h5b.string(), "-q"}).ok());
  const Result im2 = posebench({"data", "import", h5b.string(), "--format", "ann-benchmarks", "--out", imp2.string(),
                                "--query-set", "test", "-q"});
  ASSERT_TRUE(im2.ok()) << im2.out;
  EXPECT_EQ(slurp(imp / "features.npy"), slurp(imp2 / "features.npy"));
  EXPECT_EQ(slurp(imp / "queries/perturbed/gt_ids.npy"), slurp(imp2 / "queries/test/gt_ids.npy"));
  EXPECT_EQ(slurp(imp / "queries/perturbed/gt_dists.npy"), slurp(imp2 / "queries/test/gt_dists.npy"));

  const json config = {{"name", "imported"}, {"k", 10}, {"threads", {1}}, {"query_sets", {"test"}},
                       {"datasets", {{{"name", "again"}, {"path", imp2.string()}}}}, {"methods", {"brute", "kdtree"}}};
  spit(root_ / "c.json", config.dump());
  const Result run = posebench({"run", "--config", (root_ / "c.json").string(), "--out", (root_ / "res").string(), "-q"});
  ASSERT_TRUE(run.ok()) << run.out;
  const json brute = json::parse(slurp(root_ / "res" / "runs" / "again__brute.json"));
  ASSERT_EQ(brute.at("records").size(), 1u) << brute.dump();
  EXPECT_EQ(brute.at("records")[0].at("status"), "ok");
  EXPECT_EQ(brute.at("records")[0].at("recall_at_k").get<double>(), 1.0);
}

// ---------------------------------------------------------------- index cache

TEST_F(Cli, RunIndexCacheLoadsOnTheSecondRunAndTheReportSetsLoadAgainstBuild) {
  const fs::path db = root_ / "tiny";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db.string(), "--data", data_, "-q"}).ok());
  const json config = {{"name", "cached"}, {"k", 10}, {"threads", {1}}, {"query_sets", {"heldout"}},
                       {"datasets", {{{"name", "tiny"}, {"path", db.string()}}}},
                       {"methods", {"kdtree", "hnswlib(M=8,ef_construction=40)"}}};
  spit(root_ / "c.json", config.dump());
  const auto run = [&](const std::string& out, const std::string& cache) {
    const Result r = posebench({"run", "--config", (root_ / "c.json").string(), "--out", (root_ / out).string(),
                                "--index-cache", cache});
    EXPECT_TRUE(r.ok()) << r.out;
    return r;
  };
  const auto record = [&](const std::string& out, const std::string& stem) {
    return json::parse(slurp(root_ / out / "runs" / (stem + ".json"))).at("records").at(0);
  };
  const std::string hnsw = "tiny__hnswlib_M-8_ef_construction-40_order-shuffled_seed-100";
  // "{cache}" is the posebench cache: this test's own ($POSEBENCH_CACHE).
  const Result first = run("r1", "{cache}/indexes");
  EXPECT_NE(first.out.find("index cache: saved to " + (root_ / "cache" / "indexes").string()), std::string::npos)
      << first.out;
  EXPECT_EQ(record("r1", hnsw).at("index_source"), "built");
  const Result second = run("r2", "{cache}/indexes");
  EXPECT_NE(second.out.find("index cache: loading"), std::string::npos) << second.out;
  int runs = 0;
  for (const auto& entry : fs::directory_iterator(root_ / "r1" / "runs")) {
    if (entry.path().extension() != ".json") continue;
    ++runs;
    const std::string stem = entry.path().stem().string();
    ASSERT_TRUE(fs::exists(root_ / "r2" / "runs" / (stem + ".json"))) << stem;
    const json a = record("r1", stem), b = record("r2", stem);
    EXPECT_EQ(b.at("index_source"), "loaded") << stem;
    EXPECT_TRUE(b.at("build_s").is_null()) << stem;
    EXPECT_EQ(a.at("raw_sha256").at("ids.npy"), b.at("raw_sha256").at("ids.npy")) << stem;
    EXPECT_EQ(a.at("raw_sha256").at("dists.npy"), b.at("raw_sha256").at("dists.npy")) << stem;
  }
  EXPECT_EQ(runs, 2);
  // "off" overrides a config's cache: built again, no cache fields.
  json with_cache = config;
  with_cache["index_cache"] = (root_ / "cache" / "indexes").string();
  spit(root_ / "c.json", with_cache.dump());
  run("r3", "off");
  EXPECT_EQ(record("r3", hnsw).at("index_source"), "built");
  EXPECT_FALSE(record("r3", hnsw).contains("index_file"));

  const Result report = posebench({"report", (root_ / "r1").string(), (root_ / "r2").string(), "--out",
                                   (root_ / "report").string(), "-q"});
  ASSERT_TRUE(report.ok()) << report.out;
  const std::string md = slurp(root_ / "report" / "report.md");
  EXPECT_NE(md.find("Saved indexes: load time against build time"), std::string::npos);
  EXPECT_NE(md.find("hnswlib(M=8,ef_construction=40,order=shuffled,seed=100)"), std::string::npos) << md;
}

TEST_F(Cli, AnnBenchmarksImportRefusesFilesItWouldScoreWrongly) {
  // 3 train points on a line, 1 query at 0: neighbours 0, 1, 2 at 0.5, 1.5, 2.5 (hand-computed).
  pd::Array2D<float> train(3, 2), test(1, 2), dists(1, 3);
  train.data = {0.5f, 0, 1.5f, 0, 2.5f, 0};
  test.data = {0, 0};
  dists.data = {0.5f, 1.5f, 2.5f};
  const std::vector<std::int32_t> ids = {0, 1, 2};
  auto import = [&](const std::string& file) {
    return posebench({"data", "import", (root_ / file).string(), "--format", "ann-benchmarks", "--out",
                      (root_ / ("db-" + file)).string(), "-q"});
  };
  auto expect_error = [&](const std::string& file, const std::string& what) {
    const Result r = import(file);
    EXPECT_EQ(r.code(), 1) << file << ": " << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << file << ": " << r.out;
    EXPECT_FALSE(fs::exists(root_ / ("db-" + file))) << file;
  };
  write_ann_file(root_ / "good.hdf5", train, test, ids, dists, "euclidean");
  const Result good = import("good.hdf5");
  ASSERT_TRUE(good.ok()) << good.out;
  EXPECT_EQ(pd::load_database((root_ / "db-good.hdf5").string()).query_set("test").gt_ids.data,
            (std::vector<std::int64_t>{0, 1, 2}));

  write_ann_file(root_ / "angular.hdf5", train, test, ids, dists, "angular");
  expect_error("angular.hdf5", "distance is 'angular'");
  pd::Array2D<float> squared = dists;
  squared.data = {0.25f, 2.25f, 6.25f};
  write_ann_file(root_ / "squared.hdf5", train, test, ids, squared, "euclidean");
  expect_error("squared.hdf5", "the file holds squared distances");
  write_ann_file(root_ / "badid.hdf5", train, test, {0, 1, 3}, dists, "euclidean");
  expect_error("badid.hdf5", "'neighbors' query 0 neighbour 2 is 3, outside train [0, 3)");
  write_ann_file(root_ / "order.hdf5", train, test, {1, 0, 2}, [&] { auto d = dists; d.data = {1.5f, 0.5f, 2.5f}; return d; }(), "euclidean");
  expect_error("order.hdf5", "not ascending at neighbour 1");
  write_ann_file(root_ / "noneighbors.hdf5", train, test, ids, dists, "euclidean", false);
  expect_error("noneighbors.hdf5", "no dataset 'neighbors'");
  spit(root_ / "text.hdf5", "not hdf5");
  expect_error("text.hdf5", "is not an HDF5 file");
  const Result fmt = posebench({"data", "import", (root_ / "good.hdf5").string(), "--format", "fvecs", "--out",
                                (root_ / "z").string()});
  EXPECT_EQ(fmt.code(), 2);  // a usage error (docs/cli.md)
  EXPECT_NE(fmt.out.find("unknown --format 'fvecs'"), std::string::npos) << fmt.out;
}

// A valid file (write_ann_file) whose 'train' is replaced by an unwritten float dataset of `rows` x
// `cols`: the header claims the shape, the file holds a few kilobytes (chunked: no data allocated).
void write_ann_file_claiming(const fs::path& path, hsize_t rows, hsize_t cols, bool chunked) {
  pd::Array2D<float> train(3, 2), test(1, 2), dists(1, 3);
  train.data = {0.5f, 0, 1.5f, 0, 2.5f, 0};
  test.data = {0, 0};
  dists.data = {0.5f, 1.5f, 2.5f};
  write_ann_file(path, train, test, {0, 1, 2}, dists, "euclidean");
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  ASSERT_GE(H5Ldelete(f, "train", H5P_DEFAULT), 0);
  const hsize_t dims[2] = {rows, cols}, chunk[2] = {1, cols};
  const hid_t sp = H5Screate_simple(2, dims, nullptr);
  const hid_t pl = H5Pcreate(H5P_DATASET_CREATE);
  if (chunked) H5Pset_chunk(pl, 2, chunk);
  const hid_t ds = H5Dcreate2(f, "train", H5T_NATIVE_FLOAT, sp, H5P_DEFAULT, pl, H5P_DEFAULT);
  ASSERT_GE(ds, 0);
  H5Dclose(ds);
  H5Pclose(pl);
  H5Sclose(sp);
  H5Fclose(f);
}

// Shapes a few-kilobyte file cannot hold are refused naming the file and the dataset, before any
// allocation: (2^62, 4) used to wrap r * c to 0 and read past an empty buffer (SIGSEGV), (2^40, 16) ended
// in std::bad_alloc, and (2^20, 64) under every cap but unwritten would have allocated and read fill
// values. A 'test' of 0 rows used to be accepted (the run failed later on an empty percentile).
TEST_F(Cli, AnnBenchmarksImportRefusesHugeShapesAndAnEmptyTestSet) {
  auto expect_error = [&](const std::string& file, const std::string& what) {
    const Result r = posebench({"data", "import", (root_ / file).string(), "--out", (root_ / ("db-" + file)).string(), "-q"});
    EXPECT_EQ(r.code(), 1) << file << ": " << r.out;
    EXPECT_NE(r.out.find((root_ / file).string()), std::string::npos) << file << ": " << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << file << ": " << r.out;
    EXPECT_FALSE(fs::exists(root_ / ("db-" + file))) << file;
  };
  write_ann_file_claiming(root_ / "wrap.hdf5", hsize_t(1) << 62, 4, true);
  expect_error("wrap.hdf5", "dataset 'train' has shape (4611686018427387904, 4): dimension 4611686018427387904 exceeds the limit of 2147483647");
  write_ann_file_claiming(root_ / "huge.hdf5", hsize_t(1) << 40, 16, false);
  expect_error("huge.hdf5", "dataset 'train' has shape (1099511627776, 16): dimension 1099511627776 exceeds");
  write_ann_file_claiming(root_ / "wide.hdf5", hsize_t(1) << 30, 1 << 20, true);
  expect_error("wide.hdf5", "needs more than the limit of 68719476736 bytes");
  write_ann_file_claiming(root_ / "unwritten.hdf5", hsize_t(1) << 20, 64, false);
  expect_error("unwritten.hdf5", "dataset 'train' has shape (1048576, 64) (268435456 bytes) but the file stores 0 bytes");

  pd::Array2D<float> train(3, 2), test(0, 2), dists(0, 3);
  train.data = {0.5f, 0, 1.5f, 0, 2.5f, 0};
  write_ann_file(root_ / "notest.hdf5", train, test, {}, dists, "euclidean");
  expect_error("notest.hdf5", "'test' has no rows");
}

// ---------------------------------------------------------------- results export and merge

// RFC 4180 rows (quoted fields, doubled quotes, CRLF line ends).
std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows(1);
  std::string field;
  bool quoted = false, any = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') field += '"', ++i;
      else if (c == '"') quoted = false;
      else field += c;
    } else if (c == '"') {
      quoted = any = true;
    } else if (c == ',') {
      rows.back().push_back(field), field.clear();
    } else if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') {
      rows.back().push_back(field), field.clear();
      rows.emplace_back();
      ++i;
    } else {
      field += c;
    }
  }
  if (rows.back().empty()) rows.pop_back();
  return rows;
}

class Results : public Cli {
 protected:
  // Two shards of one small sweep on the tiny database, and the same sweep unsharded.
  void SetUp() override {
    Cli::SetUp();
    db_ = root_ / "tiny";
    ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db_.string(), "--data", data_, "-q"}).ok());
    const json config = {{"name", "shards"}, {"k", 10}, {"threads", {1}}, {"query_sets", {"heldout", "perturbed"}},
                         {"max_queries", 100},
                         {"datasets", {{{"name", "tiny"}, {"path", db_.string()}}}},
                         {"methods", {"brute", "kdtree", "lsh"}}};
    spit(root_ / "c.json", config.dump());
    for (const char* shard : {"0/2", "1/2"}) {
      const Result r = posebench({"run", "--config", (root_ / "c.json").string(), "--out",
                                  (root_ / ("s" + std::string(1, shard[0]))).string(), "--shard", shard, "-q"});
      ASSERT_TRUE(r.ok()) << r.out;
    }
  }
  fs::path db_;
};

TEST_F(Results, ShardsMergeIntoOneFolderThatReportsAndExportsAsCsv) {
  const fs::path merged = root_ / "merged";
  const Result m = posebench({"results", "merge", (root_ / "s0").string(), (root_ / "s1").string(), "--out", merged.string()});
  ASSERT_TRUE(m.ok()) << m.out;
  // Every file of both shards, byte for byte, but which shard each was (shards/<config>.json): the merged
  // folder is one sweep.
  int files = 0;
  for (const char* s : {"s0", "s1"})
    for (const auto& e : fs::recursive_directory_iterator(root_ / s)) {
      if (!e.is_regular_file()) continue;
      const fs::path rel = fs::relative(e.path(), root_ / s);
      if (*rel.begin() == "shards") {
        EXPECT_FALSE(fs::exists(merged / rel)) << rel;
        continue;
      }
      ++files;
      ASSERT_TRUE(fs::exists(merged / rel)) << rel;
      EXPECT_EQ(slurp(merged / rel), slurp(e.path())) << rel;
    }
  std::set<std::string> runs;
  for (const auto& e : fs::directory_iterator(merged / "runs")) runs.insert(e.path().filename().string());
  EXPECT_EQ(runs.size(), 3u);  // brute, kdtree, lsh: the shards split them 2 + 1
  EXPECT_GT(files, 3);

  // The export never overwrites one of its inputs (a run file) with CSV.
  const fs::path run_file = merged / "runs" / *runs.begin();
  const std::string before = slurp(run_file);
  const Result over = posebench({"results", "export", merged.string(), "--format", "csv", "--out", run_file.string(), "-q"});
  EXPECT_FALSE(over.ok());
  EXPECT_NE(over.out.find("refusing to overwrite"), std::string::npos) << over.out;
  EXPECT_EQ(slurp(run_file), before);

  // CSV: a header and one row per record, every record field a column, values as in the JSON.
  const Result csv = posebench({"results", "export", merged.string(), "--format", "csv", "--out", (root_ / "r.csv").string(), "-q"});
  ASSERT_TRUE(csv.ok()) << csv.out;
  const auto rows = parse_csv(slurp(root_ / "r.csv"));
  ASSERT_GE(rows.size(), 2u);
  const std::vector<std::string>& head = rows[0];
  auto col = [&](const std::string& name) {
    const auto it = std::find(head.begin(), head.end(), name);
    return it == head.end() ? -1 : static_cast<int>(it - head.begin());
  };
  std::size_t records = 0;
  std::map<std::string, json> by_key;  // "file|query_set|query_label" -> record
  for (const auto& run : runs) {
    const json j = json::parse(slurp(merged / "runs" / run));
    for (const auto& r : j.at("records")) {
      ++records;
      for (const auto& [k, v] : r.items())
        if (!v.is_object()) {
          EXPECT_GE(col(k), 0) << k;
        }
      by_key[run + "|" + r.at("query_set").get<std::string>() + "|" + r.at("query_label").get<std::string>()] = r;
    }
  }
  EXPECT_EQ(rows.size(), records + 1);
  EXPECT_EQ(head[0], "file");
  EXPECT_GE(col("build_params.leaf"), 0);  // kdtree's nested build parameters, flattened
  for (std::size_t i = 1; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), head.size()) << i;
    const std::string key = rows[i][col("file")] + "|" + rows[i][col("query_set")] + "|" + rows[i][col("query_label")];
    ASSERT_TRUE(by_key.count(key)) << key;
    const json& r = by_key[key];
    EXPECT_EQ(rows[i][col("method")], r.at("method").get<std::string>());
    EXPECT_EQ(std::stod(rows[i][col("recall_at_k")]), r.at("recall_at_k").get<double>());
    EXPECT_EQ(std::stoll(rows[i][col("n_query")]), r.at("n_query").get<long long>());
  }
  // stdout without --out gives the same bytes.
  const Result out = posebench({"results", "export", merged.string(), "--format", "csv", "-q"});
  EXPECT_EQ(out.out, slurp(root_ / "r.csv"));

  const Result report = posebench({"report", merged.string(), "--out", (root_ / "report").string(), "-q"});
  EXPECT_TRUE(report.ok()) << report.out;
  // Merging into an existing folder is refused.
  const Result again = posebench({"results", "merge", (root_ / "s0").string(), (root_ / "s1").string(), "--out", merged.string()});
  EXPECT_EQ(again.code(), 1);
  EXPECT_NE(again.out.find("already exists"), std::string::npos) << again.out;
}

// A shard is merged only when it is whole and given once: a truncated raw file (its sha256 is in the
// run file) merged without a word; a killed shard (only a run's .partial progress file) merged as fewer
// runs; the same folder twice counted twice; --out inside a shard added files to it.
TEST_F(Results, MergeRefusesDamagedIncompleteRepeatedAndEnclosingShards) {
  const std::string s0 = (root_ / "s0").string(), s1 = (root_ / "s1").string();
  auto merge = [&](std::vector<std::string> args) {
    args.insert(args.begin(), {"results", "merge"});
    return posebench(args);
  };
  auto expect_refused = [&](const Result& r, const std::string& what) {
    EXPECT_EQ(r.code(), 1) << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(root_ / "m")) << what;
  };
  expect_refused(merge({s0, s0, "--out", (root_ / "m").string()}), s0 + " and " + s0 + " are the same folder");
  expect_refused(merge({s0, (root_ / "." / "s0").string(), "--out", (root_ / "m").string()}), "are the same folder");
  const Result inside = merge({s0, s1, "--out", (root_ / "s0" / "merged").string()});
  EXPECT_EQ(inside.code(), 1) << inside.out;
  EXPECT_NE(inside.out.find("is inside the shard " + s0), std::string::npos) << inside.out;
  EXPECT_FALSE(fs::exists(root_ / "s0" / "merged"));

  // A copy of shard 0 in place of shard 1: both are shard 0, and shard 1 is missing.
  fs::copy(root_ / "s0", root_ / "s0copy", fs::copy_options::recursive);
  expect_refused(merge({s0, (root_ / "s0copy").string(), "--out", (root_ / "m").string()}), "are both shard 0 of config 'shards'");
  fs::remove_all(root_ / "s0copy");

  const fs::path partial = root_ / "s1" / "runs" / "tiny__killed.json.partial";
  spit(partial, R"({"phase": "building", "records": []})");
  expect_refused(merge({s0, s1, "--out", (root_ / "m").string()}), "incomplete shard(s): " + partial.string());
  fs::remove(partial);

  // Truncate one raw ids.npy of s1 (a record's answers).
  fs::path ids;
  for (const auto& e : fs::recursive_directory_iterator(root_ / "s1"))
    if (e.path().filename() == "ids.npy") ids = e.path();
  ASSERT_FALSE(ids.empty());
  const std::string bytes = slurp(ids);
  std::ofstream(ids, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() / 2);
  expect_refused(merge({s0, s1, "--out", (root_ / "m").string()}), "raw file " + ids.string() + " does not match the sha256");
  std::ofstream(ids, std::ios::binary | std::ios::trunc) << bytes;
  const Result ok = merge({s0, s1, "--out", (root_ / "m").string(), "-q"});
  EXPECT_TRUE(ok.ok()) << ok.out;
}

TEST_F(Results, ConflictingShardsAreRefusedNamingTheFieldAndTheFiles) {
  fs::path s1run;
  for (const auto& e : fs::directory_iterator(root_ / "s1" / "runs")) s1run = e.path();
  const json original = json::parse(slurp(s1run));
  auto variant = [&](const std::string& name, const std::function<void(json&)>& edit) {
    const fs::path dir = root_ / name;
    fs::copy(root_ / "s1", dir, fs::copy_options::recursive);
    json j = original;
    edit(j);
    spit(dir / "runs" / s1run.filename(), j.dump(1));
    return dir;
  };
  auto merge = [&](const fs::path& other, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"results", "merge", (root_ / "s0").string(), other.string(), "--out",
                                     (root_ / ("m-" + other.filename().string())).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return posebench(args);
  };
  auto refused = [&](const fs::path& other, const std::string& what) {
    const Result r = merge(other);
    EXPECT_EQ(r.code(), 1) << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << r.out;
    EXPECT_NE(r.out.find(other.string()), std::string::npos) << r.out;  // names the shard's file
    EXPECT_FALSE(fs::exists(root_ / ("m-" + other.filename().string())));
  };
  refused(variant("commit", [](json& j) { j["environment"]["git_commit"] = "0000000"; }), "environment.git_commit");
  refused(variant("simd", [](json& j) { j["environment"]["simd"] = "scalar"; }), "environment.simd");
  refused(variant("db", [](json& j) { j["dataset"]["features_sha256"] = "ff"; }), "dataset.features_sha256");
  refused(variant("k", [](json& j) {
            json s = json::parse(j["signature"].get<std::string>());
            s["k"] = 5;
            j["signature"] = s.dump();
          }),
          "signature.k");
  // Another machine: refused unless asked for; the hostname alone never matters.
  const fs::path cpu = variant("cpu", [](json& j) { j["environment"]["cpu_model"] = "Other CPU"; });
  refused(cpu, "environment.cpu_model");
  EXPECT_TRUE(merge(cpu, {"--allow-mixed-hardware", "-q"}).ok());
  EXPECT_TRUE(merge(variant("host", [](json& j) { j["environment"]["hostname"] = "node17"; }), {"-q"}).ok());
  // The same run recorded twice with different results.
  const fs::path twice = root_ / "twice";
  fs::copy(root_ / "s0", twice, fs::copy_options::recursive);
  for (const auto& e : fs::directory_iterator(twice / "runs")) {
    json j = json::parse(slurp(e.path()));
    j["records"][0]["qps"] = 1.0;
    spit(e.path(), j.dump());
  }
  refused(twice, "the same run recorded twice with different results");
  // A shard merged with itself is refused (its runs would count twice; see
  // MergeRefusesDamagedIncompleteRepeatedAndEnclosingShards); a folder that is not a results folder is too.
  EXPECT_FALSE(posebench({"results", "merge", (root_ / "s0").string(), (root_ / "s0").string(), "--out", (root_ / "self").string(), "-q"}).ok());
  const Result notres = posebench({"results", "merge", (root_ / "s0").string(), db_.string(), "--out", (root_ / "x").string()});
  EXPECT_EQ(notres.code(), 1);
  EXPECT_NE(notres.out.find("is not a results folder"), std::string::npos) << notres.out;
}

}  // namespace

// ---------------------------------------------------------------- the gate's baseline per CPU kind

TEST_F(Cli, GateMergesBaselinesPerCpuKindAndNamesAnUnrecordedCpu) {
  // Two result folders "measured" on two machine kinds (the environment each run file records).
  auto results = [&](const std::string& name, const std::string& signature, double kdtree_speedup) {
    const nlohmann::json recs = nlohmann::json::array(
        {{{"dataset", "cmu"}, {"query_set", "heldout"}, {"method", "brute"}, {"spec", "brute"}, {"status", "ok"},
          {"library", "posebench"}, {"recall_at_k", 1.0}, {"mean_dist_ratio", 1.0}, {"speedup_vs_brute_interleaved", 1.0}},
         {{"dataset", "cmu"}, {"query_set", "heldout"}, {"method", "kdtree"}, {"spec", "kdtree"}, {"status", "ok"},
          {"library", "posebench"}, {"recall_at_k", 1.0}, {"mean_dist_ratio", 1.0},
          {"speedup_vs_brute_interleaved", kdtree_speedup}}});
    const nlohmann::json run = {{"schema_version", 1}, {"kind", "search-run"}, {"complete", true},
                                {"environment", {{"cpu_signature", signature}, {"simd", "avx2"}}}, {"records", recs}};
    spit(root_ / name / "runs" / "all.json", run.dump());
    return (root_ / name).string();
  };
  const std::string a = results("a", "AuthenticAMD family 25 model 1", 3.0);
  const std::string b = results("b", "GenuineIntel family 6 model 85", 2.0);
  const std::string baseline = (root_ / "baseline.json").string();

  Result r = posebench({"gate", "--results", a, "--merge"});
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.out.find("--write-baseline"), std::string::npos) << r.out;

  ASSERT_TRUE(posebench({"gate", "--results", a, "--write-baseline", baseline}).ok());
  r = posebench({"gate", "--baseline", baseline, "--results", b});  // kdtree 3x -> 2x: within -50% on another CPU
  EXPECT_TRUE(r.ok()) << r.out;
  EXPECT_NE(r.out.find("note: this CPU (GenuineIntel family 6 model 85, avx2)"), std::string::npos) << r.out;

  r = posebench({"gate", "--results", b, "--write-baseline", baseline, "--merge"});
  ASSERT_TRUE(r.ok()) << r.out;
  EXPECT_NE(r.out.find("(2 environment(s))"), std::string::npos) << r.out;
  r = posebench({"gate", "--baseline", baseline, "--results", a});  // both recorded now: no note, weaker 2x kept
  EXPECT_TRUE(r.ok()) << r.out;
  EXPECT_EQ(r.out.find("note:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2.00x"), std::string::npos) << r.out;
}

// ---------------------------------------------------------------- transitions: bad numbers

TEST_F(Cli, TransitionsRefusesBadNumbersNamingTheOption) {
  // From the command line and from a config file alike, before any data is read or simulated.
  const Result neg = posebench({"transitions", "--data", data_, "--handoff-dist", "-1", "--out", (root_ / "a").string()});
  EXPECT_EQ(neg.code(), 2) << neg.out;  // a bad option value: the usage exit (docs/cli.md)
  EXPECT_NE(neg.out.find("--handoff-dist must be a finite number >= 0"), std::string::npos) << neg.out;
  spit(root_ / "bad.json", R"({"handoff_dist": -0.5})");
  const Result cfg = posebench({"transitions", "--data", data_, "--config", (root_ / "bad.json").string(), "--out",
                                (root_ / "b").string()});
  EXPECT_FALSE(cfg.ok()) << cfg.out;
  EXPECT_NE(cfg.out.find("--handoff-dist must be a finite number >= 0 (got -0.5"), std::string::npos) << cfg.out;
  const Result push = posebench({"transitions", "--data", data_, "--push-scale", "-2", "--out", (root_ / "c").string()});
  EXPECT_FALSE(push.ok()) << push.out;
  EXPECT_NE(push.out.find("--push-scale must be a finite number >= 0"), std::string::npos) << push.out;
  EXPECT_FALSE(fs::exists(root_ / "a") || fs::exists(root_ / "b") || fs::exists(root_ / "c"));
}

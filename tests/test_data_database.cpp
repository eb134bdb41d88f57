// Pose database: sha256 vectors, write/load round trip, atomic replace, load validation, and real builds
// of the `tiny` database (../shared/mocap/tiny): shapes, exact ground truth, determinism, options, a bad
// clip reported and skipped, the cache rebuilt only when a source changes, and missing-data errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "datasets_tools/bvh.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/sha256.h"
#include "search/brute.h"

using namespace posebench::data;
namespace search = posebench::search;
namespace fs = std::filesystem;

namespace {
fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("posebench_test_db_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}
std::string data_dir() { return posebench::data::resolve_data_dir(); }
template <class F>
std::string error_of(F&& f) {
  try { f(); } catch (const std::exception& e) { return e.what(); }
  return "(no error)";
}
PoseDatabase small_db() {
  PoseDatabase db;
  db.features = Array2D<float>(5, 48);
  for (std::size_t i = 0; i < db.features.data.size(); ++i) db.features.data[i] = 0.01f * static_cast<float>(i);
  db.frames = Array2D<std::int32_t>(5, 2);
  for (int i = 0; i < 5; ++i) { db.frames(i, 0) = 0; db.frames(i, 1) = 3 * i; }
  db.manifest = {{"dataset", "unit"}, {"sources", {{{"path", "x.bvh"}}}}};
  QuerySet q;
  q.name = "heldout";
  q.queries = Array2D<float>(2, 48, 0.5f);
  q.frames = Array2D<std::int32_t>(2, 2, -1);
  q.gt_ids = Array2D<std::int64_t>(2, kGroundTruthK, -1);
  q.gt_dists = Array2D<float>(2, kGroundTruthK, 1.0f);
  q.gt_ids(0, 0) = 4;
  q.meta = {{"set", "heldout"}};
  db.query_sets.emplace("heldout", q);
  return db;
}
// Exact k-NN by a plain double-precision scan, independent of the search core.
std::vector<std::pair<double, std::int64_t>> scan(const PoseDatabase& db, const float* q) {
  std::vector<std::pair<double, std::int64_t>> out;
  for (std::int64_t i = 0; i < db.size(); ++i) {
    double s = 0;
    for (std::int64_t c = 0; c < db.dim(); ++c) s += std::pow(double(db.features(i, c)) - q[c], 2);
    out.emplace_back(std::sqrt(s), i);
  }
  std::sort(out.begin(), out.end());
  return out;
}
}  // namespace

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  Sha256 s;  // a million 'a', fed in uneven pieces
  const std::string chunk(999, 'a');
  std::size_t left = 1000000;
  while (left) { const std::size_t n = std::min(left, chunk.size()); s.update(chunk.data(), n); left -= n; }
  EXPECT_EQ(s.hex(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Database, WriteLoadRoundTrip) {
  const fs::path p = scratch("roundtrip");
  const PoseDatabase db = small_db();
  write_database(p.string(), db);
  const PoseDatabase back = load_database(p.string());
  EXPECT_EQ(back.features.data, db.features.data);
  EXPECT_EQ(back.frames.data, db.frames.data);
  EXPECT_EQ(back.manifest["n"], 5);
  EXPECT_EQ(back.manifest["dim"], 48);
  EXPECT_EQ(back.manifest["schema_version"], kDatabaseSchemaVersion);
  EXPECT_EQ(back.manifest["features_sha256"], sha256_file((p / "features.npy").string()));
  const QuerySet& q = back.query_set("heldout");
  EXPECT_EQ(q.gt_ids(0, 0), 4);
  EXPECT_EQ(q.queries.data, db.query_sets.at("heldout").queries.data);
  EXPECT_EQ(back.clip_path(0), "x.bvh");
  EXPECT_NE(error_of([&] { back.query_set("nope"); }).find("has: heldout"), std::string::npos);
  const PoseDatabase no_q = load_database(p.string(), false);
  EXPECT_TRUE(no_q.query_sets.empty());
}

TEST(Database, ReplaceIsAtomicAndLeavesNoTemporaries) {
  const fs::path p = scratch("replace");
  PoseDatabase db = small_db();
  write_database(p.string(), db);
  db.features.data[0] = 42.0f;
  write_database(p.string(), db);
  EXPECT_EQ(load_database(p.string()).features.data[0], 42.0f);
  for (const auto& e : fs::directory_iterator(p.parent_path()))
    EXPECT_EQ(e.path().filename().string().find("replace."), std::string::npos) << e.path();
}

TEST(Database, NeverReplacesAFolderThatIsNotADatabase) {
  const fs::path p = scratch("users_folder");
  fs::create_directories(p);
  std::ofstream(p / "thesis.txt") << "keep";
  try {
    write_database(p.string(), small_db());
    FAIL() << "expected a refusal";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not a posebench database"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::exists(p / "thesis.txt"));
  EXPECT_FALSE(fs::exists(p / "manifest.json"));
  // A file in the way is refused too; an empty folder is used.
  const fs::path f = scratch("a_file");
  std::ofstream(f) << "x";
  EXPECT_THROW(write_database(f.string(), small_db()), DataError);
  const fs::path empty = scratch("empty_folder");
  fs::create_directories(empty);
  write_database(empty.string(), small_db());
  EXPECT_TRUE(fs::exists(empty / "manifest.json"));
}

TEST(Database, FailedWriteLeavesNothing) {
  PoseDatabase db = small_db();
  db.frames = Array2D<std::int32_t>(4, 2);  // wrong row count
  const fs::path p = scratch("bad_write");
  EXPECT_THROW(write_database(p.string(), db), DataError);
  EXPECT_FALSE(fs::exists(p));
  // A parent that is a file: cannot be created; nothing appears.
  const fs::path file = scratch("iamafile");
  std::ofstream(file) << "x";
  EXPECT_THROW(write_database((file / "db").string(), small_db()), std::exception);
  EXPECT_FALSE(fs::exists(file / "db"));
}

TEST(Database, LoadValidatesFolderAndShapes) {
  EXPECT_NE(error_of([] { load_database("/nonexistent/db"); }).find("/nonexistent/db"), std::string::npos);
  const fs::path empty = scratch("empty_db");
  fs::create_directories(empty);
  EXPECT_NE(error_of([&] { load_database(empty.string()); }).find("no manifest.json"), std::string::npos);
  const fs::path p = scratch("tampered");
  write_database(p.string(), small_db());
  {  // manifest says 6 rows
    std::ifstream in(p / "manifest.json");
    auto m = nlohmann::json::parse(in);
    m["n"] = 6;
    std::ofstream(p / "manifest.json") << m.dump();
  }
  EXPECT_NE(error_of([&] { load_database(p.string()); }).find("manifest.json says 6"), std::string::npos);
  const fs::path p2 = scratch("bad_gt");
  PoseDatabase db = small_db();
  db.query_sets.at("heldout").gt_ids(1, 0) = 99;
  write_database(p2.string(), db);
  EXPECT_NE(error_of([&] { load_database(p2.string()); }).find("id 99 outside the base"), std::string::npos);
}

TEST(Database, SpecHashDependsOnEveryOption) {
  DatabaseSpec a;
  std::set<std::string> hashes{a.hash()};
  DatabaseSpec b = a; b.rate_hz = 60; hashes.insert(b.hash());
  b = a; b.velocity_weight = 0.1; hashes.insert(b.hash());
  b = a; b.keyframe_tau = 0.05; hashes.insert(b.hash());
  b = a; b.seed = 2; hashes.insert(b.hash());
  b = a; b.perturb_sigma = 0.02; hashes.insert(b.hash());
  b = a; b.name = "cmu"; hashes.insert(b.hash());
  EXPECT_EQ(hashes.size(), 7u);
  EXPECT_EQ(a.hash().size(), 16u);
}

// ---- real data: the tiny database ----

TEST(TinyDatabase, BuildsWithExactGroundTruthAndHeldoutClipsOutsideTheBase) {
  const fs::path p = scratch("tiny");
  DatabaseSpec spec;
  spec.name = "tiny";
  const BuildSummary s = build_database(spec, data_dir(), p.string(), search::exact_knn);
  EXPECT_EQ(s.clips_total, 7);
  EXPECT_EQ(s.clips_skipped, 0);
  EXPECT_EQ(s.clips_heldout, 1);  // one in eight of 7 clips (phase = seed % 8 = 1)
  EXPECT_EQ(s.source_frames, 1342);
  EXPECT_EQ(s.dim, 48);
  const PoseDatabase db = load_database(p.string());
  EXPECT_EQ(db.size(), s.base_rows);
  EXPECT_GT(db.size(), 800);  // observed 876 at 30 Hz
  const auto& sources = db.manifest["sources"];
  ASSERT_EQ(sources.size(), 7u);
  std::set<std::string> families;
  for (const auto& src : sources) {
    families.insert(src["family"].get<std::string>());
    EXPECT_EQ(src["sha256"], sha256_file(data_dir() + "/" + src["path"].get<std::string>()));
  }
  EXPECT_EQ(families, (std::set<std::string>{"cmu-daz", "cmu-asf", "bandai", "deepmimic"}));
  // Every source carries the licence the data directory's MANIFEST.csv gives its file, and the manifest counts them.
  const std::map<std::string, std::string> licence_of_family = {
      {"cmu-daz", "CMU terms"}, {"cmu-asf", "CMU terms"}, {"bandai", "CC-BY-NC-4.0"}, {"deepmimic", "MIT (DeepMimic repository)"}};
  int counted = 0;
  for (const auto& src : sources)
    EXPECT_EQ(src.value("licence", ""), licence_of_family.at(src["family"].get<std::string>())) << src["path"];
  for (const auto& [licence, n] : db.manifest.at("licences").items()) counted += n.get<int>();
  EXPECT_EQ(counted, 7);
  EXPECT_EQ(db.manifest["licences"].value("CMU terms", 0), 3);
  // Base rows never come from the heldout clip; heldout queries only do.
  std::set<int> heldout_clips;
  for (int i = 0; i < static_cast<int>(sources.size()); ++i)
    if (sources[i]["role"] == "heldout") heldout_clips.insert(i);
  for (std::int64_t i = 0; i < db.size(); ++i) EXPECT_EQ(heldout_clips.count(db.frames(i, 0)), 0u);
  const QuerySet& h = db.query_set("heldout");
  ASSERT_GT(h.queries.rows, 0);
  for (std::int64_t i = 0; i < h.frames.rows; ++i) EXPECT_EQ(heldout_clips.count(h.frames(i, 0)), 1u);
  // Ground truth equals an independent double-precision scan (ids by distance; ties tolerated).
  for (const char* set : {"heldout", "perturbed"}) {
    const QuerySet& q = db.query_set(set);
    EXPECT_EQ(q.gt_ids.cols, 100);
    for (std::int64_t i = 0; i < q.queries.rows; i += 7) {
      const auto ref = scan(db, q.queries.row(i));
      for (int k = 0; k < 100; ++k) {
        EXPECT_NEAR(q.gt_dists(i, k), ref[k].first, 1e-4) << set << " q" << i << " k" << k;
        const std::int64_t id = q.gt_ids(i, k);
        double s = 0;
        for (std::int64_t c = 0; c < db.dim(); ++c) s += std::pow(double(db.features(id, c)) - q.queries(i, c), 2);
        EXPECT_NEAR(std::sqrt(s), ref[k].first, 1e-4);
      }
    }
  }
  // Perturbed queries are their base pose plus noise of about sigma per position column.
  const QuerySet& pq = db.query_set("perturbed");
  EXPECT_EQ(pq.queries.rows, 1000);
  double ss = 0;
  std::int64_t cnt = 0;
  for (std::int64_t i = 0; i < pq.queries.rows; ++i) {
    std::int64_t base = -1;
    for (std::int64_t r = 0; r < db.size() && base < 0; ++r)
      if (db.frames(r, 0) == pq.frames(i, 0) && db.frames(r, 1) == pq.frames(i, 1)) base = r;
    ASSERT_GE(base, 0);
    for (int c = 0; c < 48; ++c, ++cnt) ss += std::pow(pq.queries(i, c) - db.features(base, c), 2);
  }
  EXPECT_NEAR(std::sqrt(ss / cnt), spec.perturb_sigma, 0.002);  // 48k samples: sd of the estimate ~0.0002
}

TEST(TinyDatabase, DeterministicAndOptionsChangeTheRows) {
  DatabaseSpec spec;
  spec.name = "tiny";
  const fs::path a = scratch("det_a"), b = scratch("det_b");
  build_database(spec, data_dir(), a.string(), search::exact_knn);
  build_database(spec, data_dir(), b.string(), search::exact_knn);
  const PoseDatabase da = load_database(a.string()), dbb = load_database(b.string());
  EXPECT_EQ(da.manifest["features_sha256"], dbb.manifest["features_sha256"]);
  EXPECT_EQ(da.query_set("perturbed").queries.data, dbb.query_set("perturbed").queries.data);
  EXPECT_EQ(da.query_set("perturbed").gt_ids.data, dbb.query_set("perturbed").gt_ids.data);

  DatabaseSpec v = spec;
  v.velocity_weight = 0.1;
  v.keyframe_tau = 0.05;
  v.rate_hz = 60;
  const fs::path c = scratch("opts");
  const BuildSummary s = build_database(v, data_dir(), c.string(), search::exact_knn);
  const PoseDatabase dc = load_database(c.string());
  EXPECT_EQ(dc.dim(), 96);
  EXPECT_EQ(dc.manifest["feature_layout"].size(), 2u);
  EXPECT_LE(s.keyframe_max_error, 0.05);
  EXPECT_GT(s.keyframe_max_error, 0.0);
  const std::int64_t resampled = dc.manifest["keyframes"]["total_base_resampled"];
  EXPECT_LT(dc.size(), resampled);  // keyframes dropped rows
  EXPECT_GT(resampled, 2 * da.size() - 50);  // 60 Hz has about twice the 30 Hz rows
}

// Motion-matching features over the tiny data: 27 columns laid out as the manifest says, every block
// normalised so that its spread over the base (the square root of its columns' mean variance) is its
// weight, and the queries normalised with the base's statistics (the perturbed set moves only the
// trajectory blocks of base frames).
TEST(TinyDatabase, MotionMatchingFeaturesAreNormalisedPerBlockToTheirWeights) {
  DatabaseSpec spec;
  spec.name = "tiny";
  spec.rate_hz = 60;
  spec.feature_kind = "motion-matching";
  spec.mm_weights = {{"trajectory_directions", 2.0}};
  const fs::path out = scratch("mm");
  build_database(spec, data_dir(), out.string(), search::exact_knn);
  const PoseDatabase db = load_database(out.string());
  ASSERT_EQ(db.dim(), 27);
  const auto& layout = db.manifest.at("feature_layout");
  ASSERT_EQ(layout.size(), 5u);
  const std::map<std::string, double> weights = {{"foot_positions", 0.75}, {"foot_velocities", 1.0}, {"hip_velocity", 1.0},
                                                 {"trajectory_positions", 1.0}, {"trajectory_directions", 2.0}};
  int offset = 0;
  for (const auto& b : layout) {
    EXPECT_EQ(b.at("offset").get<int>(), offset);
    offset += b.at("size").get<int>();
    const double w = b.at("weight").get<double>();
    EXPECT_DOUBLE_EQ(w, weights.at(b.at("name").get<std::string>()));
    double mean_var = 0;
    for (int c = b.at("offset").get<int>(); c < offset; ++c) {
      double m = 0, v = 0;
      for (std::int64_t i = 0; i < db.size(); ++i) m += db.features(i, c);
      m /= static_cast<double>(db.size());
      for (std::int64_t i = 0; i < db.size(); ++i) v += (db.features(i, c) - m) * (db.features(i, c) - m);
      EXPECT_NEAR(m, 0.0, 1e-3) << b.at("name") << " column " << c;
      mean_var += v / static_cast<double>(db.size()) / b.at("size").get<int>();
    }
    EXPECT_NEAR(std::sqrt(mean_var), w, 1e-3 * w) << b.at("name");
  }
  EXPECT_EQ(offset, 27);
  ASSERT_TRUE(db.manifest.contains("normalisation"));
  EXPECT_EQ(db.manifest["normalisation"]["mean"].size(), 27u);
  // A perturbed query is its base frame with the trajectory moved: feet and hip columns unchanged.
  const QuerySet& p = db.query_set("perturbed");
  for (std::int64_t i = 0; i < 20; ++i) {
    // frames.npy names the source frame nearest each row, which several 60 Hz rows of a slower clip share:
    // the base row is the one of those whose feet and hip columns the query holds exactly.
    const std::int64_t src = [&] {
      for (std::int64_t r = 0; r < db.size(); ++r)
        if (db.frames(r, 0) == p.frames(i, 0) && db.frames(r, 1) == p.frames(i, 1) &&
            std::equal(db.features.row(r), db.features.row(r) + 15, p.queries.row(i)))
          return r;
      return std::int64_t(-1);
    }();
    ASSERT_GE(src, 0) << "perturbed query " << i << " changed its feet or hip columns";
    float moved = 0;
    for (int c = 15; c < 27; ++c) moved += std::abs(p.queries(i, c) - db.features(src, c));
    EXPECT_GT(moved, 0.f) << i;
  }
  EXPECT_TRUE(db.query_sets.count("heldout"));
  // Bad options are refused before any work.
  DatabaseSpec bad = spec;
  bad.mm_weights = {{"no_such_block", 1.0}};
  EXPECT_THROW(build_database(bad, data_dir(), scratch("mm_bad").string(), search::exact_knn), DataError);
  bad = spec;
  bad.velocity_weight = 0.1;
  EXPECT_THROW(build_database(bad, data_dir(), scratch("mm_bad").string(), search::exact_knn), DataError);
  bad = DatabaseSpec{};
  bad.mm_weights = {{"hip_velocity", 1.0}};
  EXPECT_THROW(build_database(bad, data_dir(), scratch("mm_bad").string(), search::exact_knn), DataError);
  EXPECT_NE(spec.hash(), DatabaseSpec{}.hash());
}

TEST(TinyDatabase, DeepMimicClipsMapWithAHeadAboveTheNeck) {
  const std::string dir = data_dir() + "/tiny/deepmimic";
  const auto character = deepmimic::read_character(deepmimic::character_path(dir));
  const Clip clip = deepmimic::read_motion(dir + "/humanoid3d_walk.txt", character);
  const JointMap m = make_joint_map(clip.skeleton);
  EXPECT_EQ(m.family, "deepmimic");
  Eigen::Vector3d p[kCanonicalJoints];
  canonical_positions(forward_kinematics(clip, 0), m, p);
  EXPECT_GT(p[kHead].y() - p[kNeck].y(), 0.1);   // the head point is the neck body's centre, 0.175 m up
  EXPECT_NEAR((p[kHead] - p[kNeck]).norm(), 0.175, 1e-6);
  const double h = p[kHead].y() - std::min(p[kLAnkle].y(), p[kRAnkle].y());
  EXPECT_GT(h, 1.2);  // observed ~1.4 m
  EXPECT_LT(h, 1.7);
}

namespace {
// A private copy of tiny/ so the test can break and change files.
fs::path copy_tiny(const std::string& name) {
  const fs::path root = scratch(name);
  fs::create_directories(root / "tiny");
  fs::copy(fs::path(data_dir()) / "tiny", root / "tiny", fs::copy_options::recursive);
  for (const auto& e : fs::recursive_directory_iterator(root))
    fs::permissions(e.path(), fs::perms::owner_write, fs::perm_options::add);
  fs::permissions(root / "tiny", fs::perms::owner_all, fs::perm_options::add);
  return root;
}
}  // namespace

TEST(TinyDatabase, BadClipIsReportedAndSkipped) {
  const fs::path root = copy_tiny("skipdata");
  {
    const std::string text = read_file_bytes((root / "tiny/cmu/09_01.bvh").string());
    std::ofstream((root / "tiny/cmu/09_01.bvh").string(), std::ios::binary) << text.substr(0, text.size() / 2) << "1 2 x\n";
  }
  std::vector<std::string> lines;
  DatabaseSpec spec;
  spec.name = "tiny";
  const fs::path out = scratch("skipdb");
  const BuildSummary s = build_database(spec, root.string(), out.string(), search::exact_knn, [&](const std::string& l) { lines.push_back(l); });
  EXPECT_EQ(s.clips_skipped, 1);
  EXPECT_EQ(s.clips_total, 7);
  ASSERT_EQ(s.skipped.size(), 1u);
  EXPECT_NE(s.skipped[0].find("09_01.bvh:"), std::string::npos) << s.skipped[0];  // file and line
  bool reported = false;
  for (const auto& l : lines) reported |= l.find("skipping tiny/cmu/09_01.bvh") != std::string::npos;
  EXPECT_TRUE(reported);
  const PoseDatabase db = load_database(out.string());
  EXPECT_EQ(db.manifest["skipped"].size(), 1u);
  EXPECT_EQ(db.manifest["sources"].size(), 6u);
  // 09_01 was the held-out clip (position 1 = seed % 8): the next usable clip takes its place instead of
  // leaving an empty held-out set.
  EXPECT_EQ(s.clips_heldout, 1);
  for (const auto& src : db.manifest["sources"])
    EXPECT_EQ(src["role"] == "heldout", src["path"] == "tiny/cmu/16_01.bvh") << src["path"];
  EXPECT_GT(db.query_set("heldout").queries.rows, 0);
}

namespace {
std::string heldout_path(const PoseDatabase& db) {
  for (const auto& src : db.manifest["sources"])
    if (src["role"] == "heldout") return src["path"];
  return "(none)";
}
bool has_line(const std::vector<std::string>& lines, const std::string& text) {
  return std::any_of(lines.begin(), lines.end(), [&](const std::string& l) { return l == text; });
}
}  // namespace

TEST(TinyDatabase, UnusablePathsAreReportedAndDoNotShiftTheSplit) {
  const fs::path root = copy_tiny("oddpaths");
  const fs::path cmu = root / "tiny/cmu";
  fs::create_symlink("loop.bvh", cmu / "loop.bvh");             // a symlink loop used to abort the build
  fs::create_symlink("nowhere.bvh", cmu / "00_dangling.bvh");   // dropped silently before
  fs::create_directories(cmu / "08_folder.bvh");                 // dropped silently before
  fs::create_symlink(".", cmu / "selfdir");                      // a folder symlink: not followed
  std::vector<std::string> lines;
  DatabaseSpec spec;
  spec.name = "tiny";
  const fs::path out = scratch("oddpathsdb");
  const BuildSummary s = build_database(spec, root.string(), out.string(), search::exact_knn, [&](const std::string& l) { lines.push_back(l); });
  EXPECT_EQ(s.clips_total, 10);
  EXPECT_EQ(s.clips_skipped, 3);
  EXPECT_EQ(s.clips_base + s.clips_heldout, 7);
  const PoseDatabase db = load_database(out.string());
  std::map<std::string, std::string> skipped;
  for (const auto& e : db.manifest["skipped"]) skipped[e["path"]] = e["error"];
  EXPECT_EQ(skipped["tiny/cmu/loop.bvh"], "symlink loop");
  EXPECT_EQ(skipped["tiny/cmu/00_dangling.bvh"], "dangling symlink (target 'nowhere.bvh' missing)");
  EXPECT_EQ(skipped["tiny/cmu/08_folder.bvh"], "a folder, not a .bvh file");
  EXPECT_EQ(skipped["tiny/cmu/selfdir"], "symlink to a folder (not followed)");
  EXPECT_EQ(skipped.size(), 4u);
  EXPECT_TRUE(has_line(lines, "skipping tiny/cmu/loop.bvh: symlink loop"));
  EXPECT_TRUE(has_line(lines, "skipping tiny/cmu/08_folder.bvh: a folder, not a .bvh file"));
  // The same clip is held out as in the clean data.
  EXPECT_EQ(heldout_path(db), "tiny/cmu/09_01.bvh");
}

TEST(TinyDatabase, BrokenDeepMimicCharacterSkipsOnlyTheDeepMimicClips) {
  for (const bool missing : {false, true}) {
    const fs::path root = copy_tiny(missing ? "nochar" : "badchar");
    const fs::path character = root / "tiny/deepmimic/character_humanoid3d.txt";
    if (missing) {
      fs::remove(character);
    } else {
      std::ofstream(character, std::ios::binary | std::ios::trunc) << "{\"Skeleton\": {\"Joints\": [1e400]}}";
    }
    std::vector<std::string> lines;
    DatabaseSpec spec;
    spec.name = "tiny";
    const fs::path out = scratch(missing ? "nochardb" : "badchardb");
    const BuildSummary s = build_database(spec, root.string(), out.string(), search::exact_knn, [&](const std::string& l) { lines.push_back(l); });
    EXPECT_EQ(s.clips_total, 7) << missing;
    EXPECT_EQ(s.clips_skipped, 2) << missing;  // walk and getup; CMU and Bandai clips are built
    EXPECT_EQ(s.clips_base + s.clips_heldout, 5) << missing;
    const PoseDatabase db = load_database(out.string());
    std::map<std::string, std::string> skipped;
    for (const auto& e : db.manifest["skipped"]) skipped[e["path"]] = e["error"];
    ASSERT_EQ(skipped.size(), 3u) << db.manifest["skipped"].dump();
    const std::string why = skipped["tiny/deepmimic/character_humanoid3d.txt"];
    if (missing) {
      EXPECT_NE(why.find("deepmimic: no character file at '" + character.string() + "'"), std::string::npos) << why;
    } else {
      EXPECT_NE(why.find("deepmimic: " + character.string() + ": malformed JSON at Skeleton.Joints[0]: "), std::string::npos)
          << why;
    }
    for (const char* clip : {"tiny/deepmimic/humanoid3d_walk.txt", "tiny/deepmimic/humanoid3d_getup_faceup.txt"}) {
      ASSERT_TRUE(skipped.count(clip)) << clip << " " << db.manifest["skipped"].dump();
      EXPECT_EQ(skipped[clip].rfind("skipped: the DeepMimic character tiny/deepmimic/character_humanoid3d.txt is unusable (", 0),
                0u) << skipped[clip];
    }
    EXPECT_TRUE(std::any_of(lines.begin(), lines.end(), [](const std::string& l) {
      return l.rfind("skipping tiny/deepmimic/character_humanoid3d.txt: deepmimic: ", 0) == 0;
    }));
  }
}

TEST(TinyDatabase, AnEmptyHeldoutSetIsRefusedAndHoldoutZeroMakesNone) {
  DatabaseSpec spec;
  spec.name = "tiny";
  spec.seed = 7;  // position 7 of 7 usable clips: none held out
  const std::string e = error_of([&] { build_database(spec, data_dir(), scratch("noheld").string(), search::exact_knn); });
  EXPECT_EQ(e, "database 'tiny': the held-out query set would be empty: no usable clip is held out (7 usable clips, one in "
               "8 held out from position 7 = seed % 8); use another seed, a smaller holdout, or holdout 0 for no held-out set");
  EXPECT_FALSE(fs::exists(scratch("noheld")));
  spec.holdout_every = 0;
  const fs::path out = scratch("holdout0");
  build_database(spec, data_dir(), out.string(), search::exact_knn);
  const PoseDatabase db = load_database(out.string());
  EXPECT_FALSE(fs::exists(out / "queries/heldout"));
  const std::string q = error_of([&] { db.query_set("heldout"); });
  EXPECT_NE(q.find("no query set 'heldout' (has: perturbed)"), std::string::npos) << q;
}

TEST(TinyDatabase, EnsureBuildsOnceAndRebuildsWhenASourceChanges) {
  const fs::path root = copy_tiny("ensuredata");
  const fs::path cache = scratch("cache");
  ::setenv("POSEBENCH_CACHE", cache.c_str(), 1);
  DatabaseSpec spec;
  spec.name = "tiny";
  int builds = 0;
  auto progress = [&](const std::string& l) { builds += l.rfind("building '", 0) == 0; };
  const std::string p = ensure_database(spec, root.string(), search::exact_knn, progress);
  EXPECT_EQ(p, database_cache_path(spec));
  EXPECT_EQ(p.rfind(cache.string(), 0), 0u);
  EXPECT_EQ(builds, 1);
  ensure_database(spec, root.string(), search::exact_knn, progress);
  EXPECT_EQ(builds, 1);  // up to date: not rebuilt
  // Same bytes, new mtime: re-hashed, still up to date.
  const fs::path walk = root / "tiny/deepmimic/humanoid3d_walk.txt";
  fs::last_write_time(walk, fs::last_write_time(walk) + std::chrono::seconds(5));
  ensure_database(spec, root.string(), search::exact_knn, progress);
  EXPECT_EQ(builds, 1);
  // Changed bytes: rebuilt.
  std::ofstream(walk, std::ios::app) << "\n";
  ensure_database(spec, root.string(), search::exact_knn, progress);
  EXPECT_EQ(builds, 2);
  ::unsetenv("POSEBENCH_CACHE");
}

TEST(DataDir, MissingDataNamesDatasetPathAndSource) {
  const fs::path empty = scratch("nodata");
  fs::create_directories(empty);
  DatabaseSpec spec;
  spec.name = "cmu";
  const std::string e = error_of([&] { build_database(spec, empty.string(), scratch("x").string(), search::exact_knn); });
  EXPECT_NE(e.find("dataset 'cmu' not found"), std::string::npos) << e;
  EXPECT_NE(e.find((empty / "cmu").string()), std::string::npos) << e;
  EXPECT_NE(e.find("mocap.cs.cmu.edu"), std::string::npos) << e;
  const std::string f = error_of([] { resolve_data_dir("/nonexistent/mocap"); });
  EXPECT_NE(f.find("/nonexistent/mocap"), std::string::npos) << f;
  spec.name = "nope";
  EXPECT_NE(error_of([&] { build_database(spec, data_dir(), scratch("y").string(), search::exact_knn); }).find("unknown database 'nope'"),
            std::string::npos);
}

// The builder computes ground truth only through the function it is given: once per query set, over
// the base it writes, with k = kGroundTruthK. Without one it refuses before reading anything.
TEST(TinyDatabase, GroundTruthComesFromTheInjectedExactKnn) {
  DatabaseSpec spec;
  spec.name = "tiny";
  std::vector<std::pair<std::int64_t, std::int64_t>> calls;  // (base rows, queries) per call
  const ExactKnn counting = [&](search::MatrixView base, search::MatrixView queries, int k, std::int64_t* ids,
                                float* dists) {
    EXPECT_EQ(k, kGroundTruthK);
    calls.emplace_back(base.rows, queries.rows);
    search::exact_knn(base, queries, k, ids, dists);
  };
  const fs::path out = scratch("injected");
  build_database(spec, data_dir(), out.string(), counting);
  const PoseDatabase db = load_database(out.string());
  ASSERT_EQ(calls.size(), 2u);
  EXPECT_EQ(calls[0], std::make_pair(db.size(), db.query_set("heldout").queries.rows));
  EXPECT_EQ(calls[1], std::make_pair(db.size(), db.query_set("perturbed").queries.rows));

  const fs::path none = scratch("no_knn");
  const std::string e = error_of([&] { build_database(spec, data_dir(), none.string(), ExactKnn{}); });
  EXPECT_NE(e.find("no exact k-NN function"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(none));
}

namespace {
// Removes this process's scratch folder when the test binary exits.
struct ScratchCleanup {
  ~ScratchCleanup() {
    std::error_code ec;
    fs::remove_all(fs::temp_directory_path() / ("posebench_test_db_" + std::to_string(::getpid())), ec);
  }
} scratch_cleanup;
}  // namespace

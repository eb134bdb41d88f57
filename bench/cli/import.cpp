// `posebench data import FILE.hdf5 --format ann-benchmarks --out DB [--name NAME] [--query-set SET]`
//
// Turns an ann-benchmarks HDF5 file into a database folder (datasets_tools/database.h), so any such
// dataset runs through `posebench run` (a config dataset with "path": DB), `posebench search` and the
// report like a pose database:
//   train      n × d  -> features.npy (float32; integer or float64 files are converted)
//   test       m × d  -> queries/<SET>/queries.npy
//   neighbors  m × K  -> queries/<SET>/gt_ids.npy (int64); the file's neighbours ARE the ground truth
//   distances  m × K  -> queries/<SET>/gt_dists.npy (float32)
//   frames.npy and the query set's frames.npy hold -1 for the clip (these rows come from no clip) and
//   the row index for the frame. The manifest records the source file, its sha256 and its attributes.
// SET: --query-set, else the file's posebench_query_set attribute (files written by `data export`),
// else "test". Only distance = "euclidean" files are accepted: posebench measures Euclidean distance.
// The file is read and checked (ann_file.h) before anything is written.
// The folder is written through write_database (atomic: complete or absent).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "bench/cli/command.h"
#include "bench/cli/ann_file.h"
#include "bench/cli/hdf5.h"
#include "datasets_tools/database.h"
#include "datasets_tools/limits.h"
#include "datasets_tools/sha256.h"

namespace {

namespace fs = std::filesystem;
namespace pd = posebench::data;
using posebench::cli::H5Error;
using posebench::cli::H5Id;
using posebench::cli::h5_check;
using nlohmann::json;
using posebench::cli::AnnFile;

struct ImportArgs {
  std::string file;
  std::string format = "ann-benchmarks";
  std::string out;
  std::string name;
  std::string query_set;
};

// The manifest of a database made from `file`: a vector database, no clips, the source file's sha256.
json vector_manifest(const std::string& name, const std::string& file, const json& attrs, std::int64_t dim) {
  const std::string sha = pd::sha256_file(file);
  const std::string path = fs::absolute(file).lexically_normal().string();
  return {{"kind", "vector-database"},
          {"dataset", name},
          {"source_format", "ann-benchmarks"},
          {"source_file", path},
          {"source_sha256", sha},
          {"source_attributes", attrs},
          {"rate_hz", attrs.value("posebench_rate_hz", 0.0)},
          {"options", json::object()},
          {"options_hash", sha.substr(0, 16)},
          {"feature", "the file's 'train' vectors as they are"},
          {"feature_layout", json::array({{{"name", "vector"}, {"offset", 0}, {"size", dim},
                                           {"weight", 1.0}, {"units", "file units"}}})},
          {"frames_columns", {"-1 (no clip)", "row in the file's train"}},
          {"sources", json::array()},
          {"inputs", json::array({{{"path", path}, {"bytes", fs::file_size(file)}, {"sha256", sha}}})},
          {"skipped", json::array()}};
}

// The train rows as the base (frames: no clip, row index), the test rows as query set `set` with the
// file's neighbours as its ground truth.
pd::PoseDatabase vector_database(AnnFile f, const std::string& set, const std::string& name, const std::string& file) {
  pd::PoseDatabase db;
  const std::int64_t n = f.train.rows, m = f.test.rows, k = f.ids.cols;
  db.frames = pd::Array2D<std::int32_t>(n, 2);
  for (std::int64_t i = 0; i < n; ++i) {
    db.frames(i, 0) = -1;
    db.frames(i, 1) = static_cast<std::int32_t>(std::min<std::int64_t>(i, INT32_MAX));
  }
  db.features = std::move(f.train);
  pd::QuerySet q;
  q.name = set;
  q.queries = std::move(f.test);
  q.frames = pd::Array2D<std::int32_t>(m, 2);
  std::fill(q.frames.data.begin(), q.frames.data.end(), -1);
  q.gt_ids = std::move(f.ids);
  q.gt_dists = std::move(f.dists);
  q.meta = {{"set", set}, {"m", m}, {"k", k}, {"ground_truth", "imported: the file's neighbors and distances"},
            {"description", "the 'test' rows of " + fs::path(file).filename().string() + " (ann-benchmarks)"}};
  db.query_sets.emplace(set, std::move(q));
  db.manifest = vector_manifest(name, file, f.attrs, db.features.cols);
  return db;
}

void import_ann_benchmarks(const ImportArgs& a) {
  if (a.format != "ann-benchmarks")
    throw posebench::cli::UsageError("data import: unknown --format '" + a.format + "'; valid formats: ann-benchmarks");
  AnnFile f = posebench::cli::read_ann_file(a.file);
  const std::string set = !a.query_set.empty() ? a.query_set : f.attrs.value("posebench_query_set", std::string("test"));
  const std::string name = !a.name.empty() ? a.name : fs::path(a.file).stem().string();
  const pd::PoseDatabase db = vector_database(std::move(f), set, name, a.file);
  pd::write_database(a.out, db);
  const pd::QuerySet& q = db.query_sets.at(set);
  if (!posebench::cli::global_options().quiet)
    std::cerr << "posebench data import: wrote " << a.out << " (train " << db.features.rows << " x " << db.features.cols
              << ", query set '" << set << "' " << q.queries.rows << " x " << q.gt_ids.cols << " neighbours, from "
              << a.file << ")\n";
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(12, [](CLI::App& app) {
  CLI::App* data = &posebench::cli::data_command(app);
  auto args = std::make_shared<ImportArgs>();
  auto* c = data->add_subcommand(
      "import",
      "Turn an ann-benchmarks HDF5 file (train, test, neighbors, distances; distance=euclidean) into a database\n"
      "folder whose query set has the file's neighbours as ground truth; run it with a config dataset\n"
      "{\"name\": NAME, \"path\": DB, \"query_sets\": [SET]}. Example:\n"
      "  posebench data import fashion-mnist-784-euclidean.hdf5 --format ann-benchmarks --out fmnist");
  c->add_option("file", args->file, "ann-benchmarks .hdf5 file")->required();
  c->add_option("--format", args->format, "input format (only ann-benchmarks)")->capture_default_str();
  c->add_option("--out", args->out, "database folder to write")->required();
  c->add_option("--name", args->name, "dataset name recorded in the manifest (default: the file name without .hdf5)");
  c->add_option("--query-set", args->query_set,
                "name of the query set made from 'test' (default: the file's posebench_query_set attribute, else test)");
  c->callback([args] { import_ann_benchmarks(*args); });
});

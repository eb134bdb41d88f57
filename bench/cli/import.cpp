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
// Checked before anything is written (errors name the file, the dataset and the row): shapes agree,
// values are finite, ids lie in [-1, n) with -1 only as +inf padding at a row's end, distances ascend,
// and for the first queries every listed distance equals the recomputed Euclidean distance to the
// listed train row (so squared distances or shifted ids are refused rather than scored wrongly).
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
#include "bench/cli/hdf5.h"
#include "datasets_tools/database.h"
#include "datasets_tools/sha256.h"

namespace {

namespace fs = std::filesystem;
namespace pd = posebench::data;
using posebench::cli::H5Error;
using posebench::cli::H5Id;
using posebench::cli::h5_check;
using nlohmann::json;

struct ImportArgs {
  std::string file;
  std::string format = "ann-benchmarks";
  std::string out;
  std::string name;
  std::string query_set;
};

// Rows of dataset `name` (2-D) read into T through HDF5's type conversion; `classes` are the storage
// type classes accepted (a conversion HDF5 cannot do well, e.g. string to float, is refused by name).
template <class T>
pd::Array2D<T> read_2d(hid_t file, const std::string& name, hid_t mem_type, std::vector<H5T_class_t> classes,
                       const std::string& path) {
  if (H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0)
    throw H5Error(path + ": no dataset '" + name + "' (an ann-benchmarks file has train, test, neighbors, distances)");
  H5Id set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset '" + name + "' in " + path);
  H5Id type(H5Dget_type(set.id), H5Tclose, "read the type of '" + name + "' in " + path);
  const H5T_class_t cls = H5Tget_class(type.id);
  if (std::find(classes.begin(), classes.end(), cls) == classes.end())
    throw H5Error(path + ": dataset '" + name + "' has an unsupported element type (HDF5 class " + std::to_string(cls) +
                  "; expected " + (classes.front() == H5T_INTEGER ? "integers" : "numbers") + ")");
  H5Id space(H5Dget_space(set.id), H5Sclose, "read the shape of '" + name + "' in " + path);
  const int rank = H5Sget_simple_extent_ndims(space.id);
  if (rank != 2) throw H5Error(path + ": dataset '" + name + "' has " + std::to_string(rank) + " dimensions, expected 2");
  hsize_t dims[2] = {0, 0};
  H5Sget_simple_extent_dims(space.id, dims, nullptr);
  pd::Array2D<T> out(static_cast<std::int64_t>(dims[0]), static_cast<std::int64_t>(dims[1]));
  if (dims[0] * dims[1] > 0)
    h5_check(H5Dread(set.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data.data()), "read '" + name + "' of " + path);
  return out;
}

// A string attribute of the file (variable or fixed length), if present.
std::optional<std::string> string_attr(hid_t file, const std::string& name) {
  if (H5Aexists(file, name.c_str()) <= 0) return std::nullopt;
  H5Id attr(H5Aopen(file, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute '" + name + "'");
  H5Id type(H5Aget_type(attr.id), H5Tclose, "read the type of attribute '" + name + "'");
  if (H5Tget_class(type.id) != H5T_STRING) return std::nullopt;
  if (H5Tis_variable_str(type.id) > 0) {
    H5Id mem(H5Tcopy(H5T_C_S1), H5Tclose, "copy the string type");
    h5_check(H5Tset_size(mem.id, H5T_VARIABLE), "make a variable-length string type");
    h5_check(H5Tset_cset(mem.id, H5Tget_cset(type.id)), "set the string encoding");
    char* p = nullptr;
    h5_check(H5Aread(attr.id, mem.id, &p), "read attribute '" + name + "'");
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  const std::size_t size = H5Tget_size(type.id);
  std::string s(size, '\0');
  h5_check(H5Aread(attr.id, type.id, s.data()), "read attribute '" + name + "'");
  s.resize(std::strlen(s.c_str()));
  return s;
}

std::optional<double> number_attr(hid_t file, const std::string& name) {
  if (H5Aexists(file, name.c_str()) <= 0) return std::nullopt;
  H5Id attr(H5Aopen(file, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute '" + name + "'");
  H5Id type(H5Aget_type(attr.id), H5Tclose, "read the type of attribute '" + name + "'");
  const H5T_class_t c = H5Tget_class(type.id);
  if (c != H5T_INTEGER && c != H5T_FLOAT) return std::nullopt;
  double v = 0;
  h5_check(H5Aread(attr.id, H5T_NATIVE_DOUBLE, &v), "read attribute '" + name + "'");
  return v;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The checks listed at the top; throws naming the file, dataset and row.
void check_contents(const pd::Array2D<float>& train, const pd::Array2D<float>& test,
                    const pd::Array2D<std::int64_t>& ids, const pd::Array2D<float>& dists, const std::string& path) {
  auto fail = [&](const std::string& what) { throw std::runtime_error("data import: " + path + ": " + what); };
  if (train.rows == 0 || train.cols == 0) fail("'train' is empty");
  if (test.cols != train.cols)
    fail("'test' has " + std::to_string(test.cols) + " columns, 'train' " + std::to_string(train.cols));
  if (ids.rows != test.rows || dists.rows != test.rows)
    fail("'neighbors' has " + std::to_string(ids.rows) + " rows and 'distances' " + std::to_string(dists.rows) +
         "; both must match 'test' (" + std::to_string(test.rows) + ")");
  if (ids.cols != dists.cols || ids.cols == 0)
    fail("'neighbors' (" + std::to_string(ids.cols) + " columns) and 'distances' (" + std::to_string(dists.cols) +
         ") must have the same, non-zero, number of neighbours per query");
  for (const auto* a : {&train, &test}) {
    const char* nm = a == &train ? "train" : "test";
    for (std::size_t i = 0; i < a->data.size(); ++i)
      if (!std::isfinite(a->data[i]))
        fail(std::string("'") + nm + "' row " + std::to_string(i / a->cols) + " column " + std::to_string(i % a->cols) +
             " is not finite");
  }
  const std::int64_t n = train.rows, d = train.cols, k = ids.cols;
  for (std::int64_t q = 0; q < ids.rows; ++q) {
    bool padding = false;
    for (std::int64_t j = 0; j < k; ++j) {
      const std::int64_t id = ids(q, j);
      const float dist = dists(q, j);
      const std::string at = "query " + std::to_string(q) + " neighbour " + std::to_string(j);
      if (id < -1 || id >= n) fail("'neighbors' " + at + " is " + std::to_string(id) + ", outside train [0, " + std::to_string(n) + ")");
      if (id == -1) {
        padding = true;
        if (!(std::isinf(dist) && dist > 0)) fail("'neighbors' " + at + " is -1 (padding) but its distance is not +inf");
        continue;
      }
      if (padding) fail("'neighbors' " + at + " is a real id after -1 padding");
      if (!std::isfinite(dist) || dist < 0) fail("'distances' " + at + " is " + std::to_string(dist));
      if (j > 0 && ids(q, j - 1) >= 0 && dist < dists(q, j - 1) * (1 - 1e-5f) - 1e-6f)
        fail("'distances' of query " + std::to_string(q) + " are not ascending at neighbour " + std::to_string(j));
    }
  }
  // Spot check: listed distances are the true Euclidean distances to the listed rows.
  for (std::int64_t q = 0; q < std::min<std::int64_t>(ids.rows, 20); ++q)
    for (std::int64_t j = 0; j < k; ++j) {
      const std::int64_t id = ids(q, j);
      if (id < 0) break;
      double s = 0;
      for (std::int64_t c = 0; c < d; ++c) {
        const double diff = double(test(q, c)) - double(train(id, c));
        s += diff * diff;
      }
      const double want = std::sqrt(s), got = dists(q, j);
      if (std::abs(want - got) > 1e-4 * std::max(1.0, want))
        fail("'distances' query " + std::to_string(q) + " neighbour " + std::to_string(j) + " (train row " +
             std::to_string(id) + ") is " + std::to_string(got) + " but the Euclidean distance is " + std::to_string(want) +
             (std::abs(want * want - got) <= 1e-4 * std::max(1.0, want * want) ? " (the file holds squared distances)" : ""));
    }
}

// The four datasets of an ann-benchmarks file, checked (check_contents), and its attributes.
struct AnnFile {
  pd::Array2D<float> train, test, dists;
  pd::Array2D<std::int64_t> ids;
  json attrs = json::object();
};

AnnFile read_ann_file(const ImportArgs& a) {
  if (a.format != "ann-benchmarks")
    throw posebench::cli::UsageError("data import: unknown --format '" + a.format + "'; valid formats: ann-benchmarks");
  if (!fs::is_regular_file(a.file)) throw std::runtime_error("data import: " + a.file + ": no such file");
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (H5Fis_hdf5(a.file.c_str()) <= 0) throw std::runtime_error("data import: " + a.file + " is not an HDF5 file");
  H5Id file(H5Fopen(a.file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "open " + a.file);
  const std::string distance = string_attr(file.id, "distance").value_or("");
  if (lower(distance) != "euclidean")
    throw std::runtime_error("data import: " + a.file + ": distance is '" + (distance.empty() ? "(no attribute)" : distance) +
                             "'; posebench measures Euclidean distance, so only distance=euclidean files can be imported "
                             "(the ground truth would not match otherwise)");
  const std::vector<H5T_class_t> numbers = {H5T_FLOAT, H5T_INTEGER}, integers = {H5T_INTEGER}, floats = {H5T_FLOAT};
  AnnFile f;
  f.train = read_2d<float>(file.id, "train", H5T_NATIVE_FLOAT, numbers, a.file);
  f.test = read_2d<float>(file.id, "test", H5T_NATIVE_FLOAT, numbers, a.file);
  f.ids = read_2d<std::int64_t>(file.id, "neighbors", H5T_NATIVE_INT64, integers, a.file);
  f.dists = read_2d<float>(file.id, "distances", H5T_NATIVE_FLOAT, floats, a.file);
  check_contents(f.train, f.test, f.ids, f.dists, a.file);
  for (const char* k : {"distance", "point_type", "posebench_dataset", "posebench_query_set", "posebench_features_sha256"})
    if (auto v = string_attr(file.id, k)) f.attrs[k] = *v;
  for (const char* k : {"dimension", "posebench_rate_hz"})
    if (auto v = number_attr(file.id, k)) f.attrs[k] = *v;
  return f;
}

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
  AnnFile f = read_ann_file(a);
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

// `posebench data export NAME --format ann-benchmarks [--query-set SET] --out FILE.hdf5`
//
// Writes a pose database and one of its query sets in the HDF5 layout of ann-benchmarks, so other tools
// can run on pose data:
//   train      float32 n × d   the base poses (features.npy)
//   test       float32 m × d   the query set's poses
//   neighbors  int32   m × K   exact neighbour row indices into train, ascending distance (K = 100, the
//                              database's ground-truth depth; -1 where the base has fewer points)
//   distances  float32 m × K   their TRUE Euclidean distances (+inf padding)
//   attributes distance = "euclidean", point_type = "float", dimension = d (as ann-benchmarks writes),
//              plus posebench_dataset, posebench_query_set, posebench_features_sha256, posebench_rate_hz.
// ann-benchmarks stores neighbors as 32-bit ints; ids here fit (a database has < 2^31 rows; checked).
// Strings are variable-length UTF-8, which h5py reads back as str (ann-benchmarks compares
// f.attrs["distance"] with "euclidean").
//
// NAME is a dataset name (the database is built or reused through ensure_database with --rate and the
// other defaults of DatabaseSpec), or the path of a database folder (one holding manifest.json).
// The file is written to FILE.tmp-<pid> and renamed, so FILE is complete or absent.
//
// Registration: the data helper's bench/cli/data.cpp creates the `data` subcommand (order 10); this file
// adds `export` under it (order 11). If `data` does not exist yet, it is created here.
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench/cli/command.h"
#include "bench/cli/hdf5.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/brute.h"

namespace {

struct ExportArgs {
  std::string name;
  std::string format = "ann-benchmarks";
  std::string query_set = "heldout";
  std::string out;
  double rate_hz = 0.0;  // 0: DatabaseSpec's default
};

using posebench::cli::H5Error;
using posebench::cli::H5Id;
void check(herr_t status, const std::string& what) { posebench::cli::h5_check(status, what); }

void write_dataset(hid_t file, const std::string& name, hid_t mem_type, hid_t file_type, const void* data,
                   std::int64_t rows, std::int64_t cols, const std::string& path) {
  const hsize_t dims[2] = {static_cast<hsize_t>(rows), static_cast<hsize_t>(cols)};
  H5Id space(H5Screate_simple(2, dims, nullptr), H5Sclose, "create the dataspace of '" + name + "' in " + path);
  H5Id set(H5Dcreate2(file, name.c_str(), file_type, space.id, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
           "create dataset '" + name + "' in " + path);
  if (rows * cols > 0) check(H5Dwrite(set.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "write '" + name + "' to " + path);
}

void write_string_attr(hid_t file, const std::string& name, const std::string& value, const std::string& path) {
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose, "copy the string type");
  check(H5Tset_size(type.id, H5T_VARIABLE), "make a variable-length string type");
  check(H5Tset_cset(type.id, H5T_CSET_UTF8), "set UTF-8");
  H5Id space(H5Screate(H5S_SCALAR), H5Sclose, "create a scalar dataspace");
  H5Id attr(H5Acreate2(file, name.c_str(), type.id, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
            "create attribute '" + name + "' in " + path);
  const char* p = value.c_str();
  check(H5Awrite(attr.id, type.id, &p), "write attribute '" + name + "' to " + path);
}

template <class T>
void write_scalar_attr(hid_t file, const std::string& name, hid_t type, T value, const std::string& path) {
  H5Id space(H5Screate(H5S_SCALAR), H5Sclose, "create a scalar dataspace");
  H5Id attr(H5Acreate2(file, name.c_str(), type, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
            "create attribute '" + name + "' in " + path);
  check(H5Awrite(attr.id, type, &value), "write attribute '" + name + "' to " + path);
}

std::string database_path_for(const ExportArgs& a) {
  namespace fs = std::filesystem;
  if (fs::is_directory(a.name) && fs::exists(fs::path(a.name) / "manifest.json")) return a.name;
  posebench::data::DatabaseSpec spec;
  spec.name = a.name;
  if (a.rate_hz > 0) spec.rate_hz = a.rate_hz;
  const auto& g = posebench::cli::global_options();
  const std::string data_dir = posebench::data::resolve_data_dir(g.data_dir);
  posebench::data::Progress progress = nullptr;
  if (!g.quiet) progress = [](const std::string& line) { std::cerr << line << "\n"; };
  return posebench::data::ensure_database(spec, data_dir, posebench::search::exact_knn, progress);
}

void export_ann_benchmarks(const ExportArgs& a) {
  if (a.format != "ann-benchmarks")
    throw posebench::cli::UsageError("data export: unknown --format '" + a.format + "'; valid formats: ann-benchmarks");
  const std::string db_path = database_path_for(a);
  const posebench::data::PoseDatabase db = posebench::data::load_database(db_path, /*with_queries=*/true);
  const posebench::data::QuerySet& qs = db.query_set(a.query_set);  // error lists the sets present
  if (db.size() > INT32_MAX)
    throw std::runtime_error("data export: " + db_path + " has " + std::to_string(db.size()) +
                             " rows; ann-benchmarks' int32 neighbors cannot index them");
  if (qs.queries.cols != db.dim())
    throw std::runtime_error("data export: query set '" + a.query_set + "' of " + db_path + " has dimension " +
                             std::to_string(qs.queries.cols) + ", the base " + std::to_string(db.dim()));
  std::vector<std::int32_t> neighbors(qs.gt_ids.data.size());
  for (std::size_t i = 0; i < neighbors.size(); ++i) {
    const std::int64_t id = qs.gt_ids.data[i];
    if (id < -1 || id >= db.size())
      throw std::runtime_error("data export: " + db_path + "/queries/" + a.query_set + "/gt_ids.npy holds id " +
                               std::to_string(id) + " outside the base of " + std::to_string(db.size()) + " rows");
    neighbors[i] = static_cast<std::int32_t>(id);
  }

  namespace fs = std::filesystem;
  const fs::path out(a.out);
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  const std::string tmp = a.out + ".tmp-" + std::to_string(::getpid());
  try {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // our messages instead of HDF5's stack dumps
    H5Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose, "create " + tmp);
    write_dataset(file.id, "train", H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, db.features.data.data(), db.features.rows,
                  db.features.cols, a.out);
    write_dataset(file.id, "test", H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, qs.queries.data.data(), qs.queries.rows,
                  qs.queries.cols, a.out);
    write_dataset(file.id, "neighbors", H5T_NATIVE_INT32, H5T_STD_I32LE, neighbors.data(), qs.gt_ids.rows,
                  qs.gt_ids.cols, a.out);
    write_dataset(file.id, "distances", H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, qs.gt_dists.data.data(), qs.gt_dists.rows,
                  qs.gt_dists.cols, a.out);
    write_string_attr(file.id, "distance", "euclidean", a.out);
    write_string_attr(file.id, "point_type", "float", a.out);
    write_scalar_attr<std::int64_t>(file.id, "dimension", H5T_NATIVE_INT64, db.dim(), a.out);
    write_string_attr(file.id, "posebench_dataset", db.manifest.value("dataset", a.name), a.out);
    write_string_attr(file.id, "posebench_query_set", a.query_set, a.out);
    write_string_attr(file.id, "posebench_features_sha256", db.manifest.value("features_sha256", ""), a.out);
    write_scalar_attr<double>(file.id, "posebench_rate_hz", H5T_NATIVE_DOUBLE, db.manifest.value("rate_hz", 0.0),
                              a.out);
    check(H5Fflush(file.id, H5F_SCOPE_GLOBAL), "flush " + tmp);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, out);
  if (!posebench::cli::global_options().quiet)
    std::cerr << "posebench data export: wrote " << a.out << " (train " << db.size() << " x " << db.dim() << ", test "
              << qs.queries.rows << ", neighbors " << qs.gt_ids.cols << ", from " << db_path << ")\n";
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(11, [](CLI::App& app) {
  CLI::App* data = &posebench::cli::data_command(app);
  auto args = std::make_shared<ExportArgs>();
  auto* c = data->add_subcommand(
      "export",
      "Write a pose database and one query set in the ann-benchmarks HDF5 layout: datasets train (n x d\n"
      "float32), test (m x d float32), neighbors (m x 100 int32, exact, ascending), distances (m x 100 float32,\n"
      "true Euclidean), attribute distance=euclidean. NAME is a dataset (built or reused from the cache)\n"
      "or a database folder. Example: posebench data export cmu --rate 120 --out cmu-120.hdf5");
  c->add_option("name", args->name, "dataset name (cmu, bandai, tiny, ...) or database folder")->required();
  c->add_option("--format", args->format, "output format (only ann-benchmarks)")->capture_default_str();
  c->add_option("--query-set", args->query_set, "query set to write as test (heldout, perturbed)")
      ->capture_default_str();
  c->add_option("--rate", args->rate_hz, "database frame rate in Hz when NAME is a dataset (default: the database default)");
  c->add_option("--out", args->out, "output .hdf5 file")->required();
  c->callback([args] { export_ann_benchmarks(*args); });
});

#include "bench/harness/results.h"

#include "datasets_tools/durable.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <stdexcept>

namespace fs = std::filesystem;

namespace posebench::bench {

std::string sanitize(const std::string& text) {
  std::string out;
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    char o;
    if (std::isalnum(c) || ch == '.' || ch == '-' || ch == '@')
      o = ch;
    else if (ch == '=')
      o = '-';
    else
      o = '_';
    if (o == '_' && !out.empty() && out.back() == '_') continue;
    out += o;
  }
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out.empty() ? "_" : out;
}

std::string run_stem(const std::string& dataset, const std::string& build_spec) {
  return sanitize(dataset) + "__" + sanitize(build_spec);
}

std::string query_label(const search::ParamMap& params) {
  if (params.empty()) return "default";
  std::string out;
  for (const auto& [k, v] : params) out += (out.empty() ? "" : ",") + k + "=" + v;
  return out;
}

nlohmann::json params_json(const search::ParamMap& params) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, v] : params) j[k] = v;
  return j;
}

void write_json_atomic(const std::string& path, const nlohmann::json& j) {
  const fs::path p(path);
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
  data::write_file_atomic(path, j.dump(1) + "\n");
}

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open '" + path + "'");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error("'" + path + "' is not valid JSON: " + e.what());
  }
}

namespace {

void check_version(const nlohmann::json& j, const std::string& file) {
  if (!j.is_object() || !j.contains("schema_version"))
    throw std::runtime_error("'" + file + "' has no schema_version: not a posebench result file");
  if (!j["schema_version"].is_number_integer() || j["schema_version"].get<int>() != kResultSchemaVersion)
    throw std::runtime_error("'" + file + "' has schema_version " + j["schema_version"].dump() +
                             "; this posebench reads and writes schema_version " +
                             std::to_string(kResultSchemaVersion) +
                             ". Use a fresh --out folder (or convert the old results).");
}

std::vector<fs::path> json_files(const fs::path& dir) {
  std::vector<fs::path> files;
  if (!fs::is_directory(dir)) return files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

void prepare_results_folder(const std::string& out_dir) {
  const fs::path root(out_dir);
  const fs::path marker = root / "posebench-results.json";
  if (fs::exists(marker)) check_version(read_json(marker.string()), marker.string());
  for (const auto& f : json_files(root / "runs")) {
    nlohmann::json j;
    try {
      j = read_json(f.string());
    } catch (const std::exception& e) {
      // A run file cut short (a kill or a full disk from before atomic writes): it records nothing
      // usable, so its run counts as not done and is redone; a readable file of another schema still
      // stops everything below.
      std::cerr << "posebench run: warning: " << e.what() << "; that run will be redone\n";
      continue;
    }
    check_version(j, f.string());
  }
  fs::create_directories(root / "runs");
  for (const fs::path& d : {root, root / "runs"})
    for (const auto& p : data::remove_stale_temporaries(d))
      std::cerr << "posebench run: removed " << p << " (left by a process that was killed)\n";
  if (!fs::exists(marker))
    write_json_atomic(marker.string(), {{"schema_version", kResultSchemaVersion}, {"kind", "results-folder"}});
}

std::vector<nlohmann::json> load_run_files(const std::string& dir) {
  fs::path runs = fs::path(dir) / "runs";
  if (!fs::is_directory(runs)) runs = fs::path(dir);
  if (!fs::is_directory(runs)) throw std::runtime_error("results folder '" + dir + "' does not exist");
  std::vector<nlohmann::json> out;
  for (const auto& f : json_files(runs)) {
    if (f.filename() == "posebench-results.json") continue;
    nlohmann::json j = read_json(f.string());
    check_version(j, f.string());
    if (j.value("kind", "") != "search-run") continue;  // other kinds (e.g. transitions) are not runs
    j["_file"] = f.filename().string();
    out.push_back(std::move(j));
  }
  return out;
}

std::vector<nlohmann::json> load_records(const std::string& dir) {
  std::vector<nlohmann::json> out;
  for (const auto& run : load_run_files(dir)) {
    if (!run.contains("records") || !run["records"].is_array())
      throw std::runtime_error("'" + run["_file"].get<std::string>() + "' has no records list");
    for (auto rec : run["records"]) {
      rec["_file"] = run["_file"];
      out.push_back(std::move(rec));
    }
  }
  return out;
}

}  // namespace posebench::bench

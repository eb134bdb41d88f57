// `posebench results export DIR --format csv [--out FILE]` and `posebench results merge A B ... --out C`:
// results you can carry (bench/harness/results.h describes a results folder).
//
// export: one CSV row per record of every run file in DIR (RFC 4180 quoting), with every field.
//   Nested objects are flattened into dotted columns (build_params.leaf, qps_by_threads.1,
//   raw_sha256.ids.npy); lists are written as JSON text; null is empty. Columns are the union over all
//   records: a few identifying ones first (file, dataset, method, spec, query_set, query_label, status),
//   then the rest sorted. Written to stdout, or atomically to FILE with --out.
// merge: the union of shard folders (from `posebench run --shard I/N`, GNU parallel or Slurm arrays),
//   written to C.tmp-<pid> and renamed to C (C must not exist yet). Refused, naming the files, the
//   field and both values, when shards conflict:
//   - environment: every field but hostname and started_utc must agree between run files (same
//     commit, build type, compiler, libraries, SIMD level, ...); cpu_model and cores may differ only
//     with --allow-mixed-hardware (timings of different machines are not comparable side by side);
//   - dataset: runs on the same dataset must have the same database (features_sha256, n_base, dim,
//     rate_hz) and the same config-level signature (k, build, max_queries, threads, scale_seed,
//     query_files);
//   - the same run file in two shards: allowed only when both are byte-identical;
//   - any other file (raw results, ground truth, markers) present in two shards with different bytes.
//   An incomplete run file (a killed shard) is merged and named on stderr.
//   Transitions folders (posebench transitions --shard I/N) are merged by merge_transitions.h instead.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bench/cli/command.h"
#include "bench/cli/merge_transitions.h"
#include "bench/harness/environment.h"
#include "bench/harness/results.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/sha256.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---- export ----

void flatten(const json& v, const std::string& key, std::map<std::string, std::string>& out) {
  if (v.is_object() && !v.empty()) {
    for (const auto& [k, x] : v.items()) flatten(x, key.empty() ? k : key + "." + k, out);
    return;
  }
  if (v.is_null()) out[key] = "";
  else if (v.is_string()) out[key] = v.get<std::string>();
  else if (v.is_object()) out[key] = "";  // an empty object: no fields
  else out[key] = v.dump();
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string records_csv(const std::string& dir) {
  std::vector<std::map<std::string, std::string>> rows;
  std::set<std::string> keys;
  for (const auto& run : posebench::bench::load_run_files(dir)) {
    if (!run.contains("records") || !run["records"].is_array())
      throw std::runtime_error("results export: " + run.value("_file", std::string("?")) + " has no records list");
    for (const auto& rec : run["records"]) {
      std::map<std::string, std::string> row;
      flatten(rec, "", row);
      row["file"] = run.value("_file", std::string());
      for (const auto& [k, v] : row) keys.insert(k);
      rows.push_back(std::move(row));
    }
  }
  std::vector<std::string> columns;
  for (const char* k : {"file", "dataset", "method", "spec", "query_set", "query_label", "status"})
    if (keys.erase(k)) columns.push_back(k);
  columns.insert(columns.end(), keys.begin(), keys.end());
  std::string out;
  for (std::size_t c = 0; c < columns.size(); ++c) out += (c ? "," : "") + csv_field(columns[c]);
  out += "\r\n";
  for (const auto& row : rows) {
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const auto it = row.find(columns[c]);
      out += (c ? "," : "") + (it == row.end() ? std::string() : csv_field(it->second));
    }
    out += "\r\n";
  }
  return out;
}

struct ExportArgs {
  std::string dir;
  std::string format = "csv";
  std::string out;
};

void export_results(const ExportArgs& a) {
  if (a.format != "csv") throw posebench::cli::UsageError("results export: unknown --format '" + a.format + "'; valid formats: csv");
  const std::string csv = records_csv(a.dir);
  if (a.out.empty()) {
    std::cout << csv << std::flush;
    return;
  }
  const fs::path out(a.out);
  // Never over an input: a file under DIR that is not a CSV is a run file or raw result the export read.
  std::error_code ec;
  const fs::path dir = fs::weakly_canonical(a.dir, ec), target = fs::weakly_canonical(out, ec);
  const auto rel = target.lexically_relative(dir);
  if (fs::exists(target) && !rel.empty() && *rel.begin() != ".." && target.extension() != ".csv")
    throw std::runtime_error("results export: --out " + a.out + " is a file of the results folder " + a.dir +
                             " (an input of this export); refusing to overwrite it: write the CSV elsewhere or to a .csv file");
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  posebench::data::write_file_atomic(a.out, csv);
  if (!posebench::cli::global_options().quiet)
    std::cerr << "posebench results export: wrote " << a.out << " ("
              << std::count(csv.begin(), csv.end(), '\n') - 1 << " records)\n";
}

// ---- merge ----

struct MergeArgs {
  std::vector<std::string> shards;
  std::string out;
  bool allow_mixed_hardware = false;
};

// A run file already taken, to check the next ones against.
struct Seen {
  std::string where;  // "<shard>/runs/<file>"
  json run;
};

std::string field_diff(const json& a, const json& b, const std::vector<std::string>& keys) {
  for (const auto& k : keys) {
    const json va = a.contains(k) ? a[k] : json(), vb = b.contains(k) ? b[k] : json();
    if (va != vb) return k + ": " + va.dump() + " vs " + vb.dump();
  }
  return "";
}

// The run's signature (stored as JSON text: it is compared byte for byte by --resume).
json signature_of(const json& run) {
  if (!run.contains("signature")) return json::object();
  const json& s = run["signature"];
  if (s.is_string()) {
    try {
      return json::parse(s.get<std::string>());
    } catch (const json::exception&) {
      return json::object();
    }
  }
  return s.is_object() ? s : json::object();
}

void check_against(const Seen& first, const std::string& where, const json& run, bool allow_mixed_hardware) {
  auto refuse = [&](const std::string& what, const std::string& diff) {
    throw std::runtime_error("results merge: " + what + " of " + first.where + " and " + where + " conflict (" + diff +
                             "); these shards do not belong to one sweep");
  };
  const std::string env = posebench::bench::environment_conflict(first.run.value("environment", json::object()),
                                                                 run.value("environment", json::object()),
                                                                 allow_mixed_hardware);
  if (!env.empty())
    refuse("the environments", "environment." + env +
                                   (env.rfind("cpu_model", 0) == 0 || env.rfind("cores", 0) == 0
                                        ? "; --allow-mixed-hardware merges runs of different machines anyway"
                                        : ""));
  const json sa = signature_of(first.run), sb = signature_of(run);
  if (sa.value("dataset", "") != sb.value("dataset", "")) return;
  std::string d = field_diff(first.run.value("dataset", json::object()), run.value("dataset", json::object()),
                 {"features_sha256", "n_base", "dim", "rate_hz"});
  if (!d.empty()) refuse("the databases of dataset '" + sa.value("dataset", "") + "'", "dataset." + d);
  d = field_diff(sa, sb, {"k", "build", "max_queries", "threads", "scale_seed", "query_files"});
  if (!d.empty()) refuse("the run signatures on dataset '" + sa.value("dataset", "") + "'", "signature." + d);
}

std::string file_sha(const fs::path& p) { return posebench::data::sha256_file(p.string()); }

// What the merged folder will hold, gathered from every shard before anything is written.
struct ShardMark {  // a shard folder's shards/<config>.json (runner.cpp)
  std::string where;
  int index = 0, count = 0, planned = 0;
};

struct MergePlan {
  std::map<std::string, std::vector<ShardMark>> shard_marks;       // by config name
  std::vector<Seen> seen;                                          // every run file taken (first of each name)
  std::map<std::string, std::pair<std::string, fs::path>> files;  // relative path -> (sha, source)
  std::vector<std::string> incomplete;
};

// Shards are distinct results folders (one given twice would count its runs twice), and the merged
// folder lies outside every one of them (inside, it would add files to a shard's folder).
// `transitions`: the folders are transitions shards (merge_transitions.h), else run shards.
void check_merge_args(const MergeArgs& a, const fs::path& out, bool transitions) {
  if (a.shards.size() < 2) throw std::runtime_error("results merge: give at least two results folders to merge");
  if (fs::exists(out)) throw std::runtime_error("results merge: " + a.out + " already exists; merge into a new folder");
  std::map<fs::path, std::string> canonical;  // the folder itself -> as given
  const fs::path out_full = fs::weakly_canonical(out);
  for (const auto& s : a.shards) {
    if (!fs::is_directory(s)) throw std::runtime_error("results merge: " + s + " is not a folder");
    if (transitions && !posebench::cli::is_transitions_folder(s))
      throw std::runtime_error("results merge: " + s + " is not a transitions folder, but " + a.shards.front() +
                               " is; merge folders of one kind (posebench run or posebench transitions)");
    if (!transitions && !fs::is_regular_file(fs::path(s) / "posebench-results.json"))
      throw std::runtime_error("results merge: " + s + " is not a results folder (no posebench-results.json)" +
                               (posebench::cli::is_transitions_folder(s) ? std::string(" but a transitions folder, and ") +
                                                                               a.shards.front() + " is not"
                                                                         : std::string()));
    const fs::path c = fs::canonical(s);
    if (const auto it = canonical.find(c); it != canonical.end())
      throw std::runtime_error("results merge: " + s + " and " + it->second + " are the same folder; give each shard once");
    canonical.emplace(c, s);
    const fs::path rel = out_full.lexically_relative(c);
    if (!rel.empty() && *rel.begin() != "..")
      throw std::runtime_error("results merge: --out " + a.out + " is inside the shard " + s +
                               "; write the merged folder outside every shard");
  }
}

// A record's raw files (ids, distances, times) hold its answers; their sha256 is in the record, so a
// truncated or replaced raw file is refused instead of merged as if it held the recorded results.
void check_raw_files(const json& run, const std::string& where, const fs::path& shard,
                     const std::map<std::string, std::pair<std::string, fs::path>>& files) {
  for (const auto& rec : run.value("records", json::array())) {
    if (!rec.is_object() || rec.value("status", "") != "ok" || !rec.contains("raw") || !rec.contains("raw_sha256")) continue;
    for (const auto& [name, sha] : rec["raw_sha256"].items()) {
      const std::string rel = (fs::path(rec["raw"].get<std::string>()) / name).generic_string();
      const auto f = files.find(rel);
      if (f == files.end())
        throw std::runtime_error("results merge: " + where + " records raw file " + (shard / rel).string() +
                                 ", which is missing; rerun that shard (--resume redoes the run)");
      if (!sha.is_string() || f->second.first != sha.get<std::string>())
        throw std::runtime_error("results merge: raw file " + (shard / rel).string() + " does not match the sha256 " +
                                 "recorded in " + where + " (truncated or changed); rerun that shard (--resume redoes the run)");
    }
  }
}

// A search-run file: its schema must be this build's, and it must agree with every run taken before.
// Returns the run file ("null" if it is not a search run).
json take_run_file(MergePlan& plan, const std::string& where, const MergeArgs& a) {
  json run = posebench::bench::read_json(where);
  if (run.value("kind", "") != "search-run") return nullptr;
  if (run.value("schema_version", 0) != posebench::bench::kResultSchemaVersion)
    throw std::runtime_error("results merge: " + where + ": schema_version " + run.value("schema_version", json()).dump() +
                             ", this build reads " + std::to_string(posebench::bench::kResultSchemaVersion));
  for (const auto& s : plan.seen) check_against(s, where, run, a.allow_mixed_hardware);
  if (!run.value("complete", false)) plan.incomplete.push_back(where);
  plan.seen.push_back({where, run});
  return run;
}

// The shards of each sharded config: one count, every index 0..N-1 once (a shard never given, or given
// twice, would merge as a smaller or a doubled sweep without a word).
void check_shard_marks(const MergePlan& plan) {
  for (const auto& [config, marks] : plan.shard_marks) {
    std::map<int, std::string> by_index;
    for (const auto& m : marks) {
      if (m.count != marks.front().count || m.planned != marks.front().planned)
        throw std::runtime_error("results merge: " + m.where + " is shard " + std::to_string(m.index) + " of " +
                                 std::to_string(m.count) + " (" + std::to_string(m.planned) + " runs planned), " +
                                 marks.front().where + " one of " + std::to_string(marks.front().count) + " (" +
                                 std::to_string(marks.front().planned) + "): not shards of one sweep of '" + config + "'");
      if (const auto it = by_index.find(m.index); it != by_index.end())
        throw std::runtime_error("results merge: " + m.where + " and " + it->second + " are both shard " +
                                 std::to_string(m.index) + " of config '" + config + "'; give each shard once");
      by_index[m.index] = m.where;
    }
    std::string missing;
    for (int i = 0; i < marks.front().count; ++i)
      if (!by_index.count(i)) missing += (missing.empty() ? "" : ", ") + std::to_string(i);
    if (!missing.empty())
      throw std::runtime_error("results merge: shard(s) " + missing + " of " + std::to_string(marks.front().count) +
                               " of config '" + config + "' are missing; give every shard's folder");
  }
}

// Every file of every shard; the same relative path twice must hold the same bytes.
MergePlan plan_merge(const MergeArgs& a) {
  MergePlan plan;
  std::vector<std::string> killed;  // runs/*.json.partial without their run file: a shard killed mid-run
  for (const auto& shard : a.shards) {
    const fs::path root(shard);
    std::vector<std::pair<std::string, json>> runs;
    for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it) {
      if (!it->is_regular_file()) continue;
      const fs::path rel = fs::relative(it->path(), root);
      const std::string rs = rel.generic_string();
      if (rs.find(".tmp-") != std::string::npos) continue;  // a dead writer's temporary
      const std::string where = (root / rel).string();
      if (rel.parent_path() == "runs" && rel.extension() == ".partial") {
        if (!fs::exists(root / "runs" / rel.stem())) killed.push_back(where);
        continue;  // a progress file: never part of the merged folder
      }
      if (rel.parent_path() == "shards" && rel.extension() == ".json") {  // which shard: checked below, not copied
        const json m = posebench::bench::read_json(where);
        plan.shard_marks[m.value("config", std::string())].push_back(
            {where, m.value("index", -1), m.value("count", 0), m.value("planned", 0)});
        continue;
      }
      const bool run_file = rel.parent_path() == "runs" && rel.extension() == ".json";
      if (run_file)
        if (json run = take_run_file(plan, where, a); !run.is_null()) runs.emplace_back(where, std::move(run));
      const std::string sha = file_sha(it->path());
      const auto f = plan.files.find(rs);
      if (f == plan.files.end()) {
        plan.files[rs] = {sha, it->path()};
      } else if (f->second.first != sha) {
        throw std::runtime_error("results merge: " + f->second.second.string() + " and " + where + " differ (" +
                                 (run_file ? "the same run recorded twice with different results" : "same path, different bytes") +
                                 "); remove one of them, or merge shards of one sweep only");
      }
    }
    for (const auto& [where, run] : runs) check_raw_files(run, where, root, plan.files);
  }
  check_shard_marks(plan);
  if (!killed.empty()) {
    std::string list;
    for (const auto& k : killed) list += (list.empty() ? "" : ", ") + k;
    throw std::runtime_error("results merge: incomplete shard(s): " + list + " (a run was killed before it wrote its " +
                             "run file); finish it with `posebench run ... --resume` into that folder, then merge");
  }
  return plan;
}

// The merged folder, written beside `out` and renamed into place: complete or absent.
void write_merged(const MergePlan& plan, const fs::path& out) {
  const fs::path tmp = out.string() + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp);
  try {
    for (const auto& [rel, f] : plan.files) {
      const fs::path dst = tmp / rel;
      fs::create_directories(dst.parent_path());
      std::error_code ec;
      fs::create_hard_link(f.second, dst, ec);  // results are never modified in place: sharing is safe
      if (ec) fs::copy_file(f.second, dst);
    }
    fs::create_directories(out.parent_path());
    fs::rename(tmp, out);
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
}

void merge_results(const MergeArgs& a) {
  const fs::path out = fs::absolute(a.out);
  const bool transitions = !a.shards.empty() && posebench::cli::is_transitions_folder(a.shards.front());
  check_merge_args(a, out, transitions);
  if (transitions) {
    posebench::cli::merge_transitions(a.shards, a.out, a.allow_mixed_hardware, posebench::cli::global_options().quiet);
    return;
  }
  // Check everything first; copy only when no shard conflicts.
  const MergePlan plan = plan_merge(a);
  for (const auto& w : plan.incomplete)
    std::cerr << "posebench results merge: warning: " << w << " is incomplete (its shard was interrupted); "
              << "rerun that shard with --resume to finish it\n";
  write_merged(plan, out);
  if (!posebench::cli::global_options().quiet)
    std::cerr << "posebench results merge: wrote " << a.out << " (" << plan.seen.size() << " run files, "
              << plan.files.size() << " files, from " << a.shards.size() << " folders)\n";
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(35, [](CLI::App& app) {
  auto* results = app.add_subcommand("results", "carry results: export them as CSV, merge shard folders");
  results->require_subcommand(1);

  auto ex = std::make_shared<ExportArgs>();
  auto* e = results->add_subcommand("export",
                                    "one CSV row per record of every run in DIR, with every field (nested fields as "
                                    "dotted columns, lists as JSON)");
  e->add_option("dir", ex->dir, "results folder of posebench run")->required();
  e->add_option("--format", ex->format, "output format (only csv)")->capture_default_str();
  e->add_option("--out", ex->out, "write here (atomically) instead of stdout");
  e->callback([ex] { export_results(*ex); });

  auto mg = std::make_shared<MergeArgs>();
  auto* m = results->add_subcommand(
      "merge",
      "merge results folders of one sweep's shards into a new folder C. Refuses shards whose environments\n"
      "(commit, build, compiler, libraries, SIMD, CPU), databases or run signatures conflict, and says which.\n"
      "  parallel posebench run --config C --out R{} --shard {}/4 ::: 0 1 2 3\n"
      "  posebench results merge R0 R1 R2 R3 --out R\n"
      "Transitions shards (posebench transitions --shard I/N) merge the same way: every shard must be there\n"
      "and finished; summaries and intervals are computed again from the merged records (docs/cluster.md).");
  m->add_option("shards", mg->shards, "results folders to merge")->required();
  m->add_option("--out", mg->out, "merged results folder (must not exist)")->required();
  m->add_flag("--allow-mixed-hardware", mg->allow_mixed_hardware,
              "merge runs whose cpu_model or cores differ (their timings are then not comparable side by side)");
  m->callback([mg] { merge_results(*mg); });
});

#include "bench/pipeline/transition_store.h"

#include <cctype>
#include <cstdio>
#include <fstream>

#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"

namespace posebench::pipeline {

namespace fs = std::filesystem;

namespace {

std::string file_safe(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_') ? c : '_';
  return o;
}

void write_json(const fs::path& p, const nlohmann::json& j) { data::write_file_atomic(p.string(), j.dump(1) + "\n"); }

}  // namespace

TransitionStore::TransitionStore(fs::path out, bool resume, bool quiet) : out_(std::move(out)), quiet_(quiet) {
  const fs::path rec_dir = out_ / "records";
  if (!resume && fs::exists(rec_dir)) fs::remove_all(rec_dir);  // a fresh run never mixes in old records
  for (const fs::path& d : {out_ / "traces", rec_dir, out_ / "streams"}) fs::create_directories(d);
  for (const fs::path& d : {out_, out_ / "traces", rec_dir, out_ / "streams"})
    for (const auto& p : data::remove_stale_temporaries(d))
      if (!quiet_) std::fprintf(stderr, "[transitions] removed %s (left by a run that was killed)\n", p.c_str());
}

nlohmann::json TransitionStore::recorded(const std::string& scenario_id, const std::string& fingerprint,
                                         std::size_t n_methods) const {
  const fs::path rec_path = out_ / "records" / (scenario_id + ".json");
  if (!fs::exists(rec_path)) return nullptr;
  try {
    std::ifstream f(rec_path);
    nlohmann::json rec = nlohmann::json::parse(f);
    if (rec.value("fingerprint", "") != fingerprint || !rec.contains("records") || rec["records"].size() != n_methods)
      return nullptr;
    return rec;
  } catch (const std::exception& e) {
    if (!quiet_) std::fprintf(stderr, "[transitions] %s unreadable (%s); redoing it\n", rec_path.c_str(), e.what());
    return nullptr;
  }
}

std::vector<float> TransitionStore::recorded_stream(const std::string& scenario_id) const {
  const fs::path part = out_ / "records" / (scenario_id + ".stream.npy");
  if (!fs::exists(part)) return {};
  return data::read_npy<float>(part.string()).data;
}

void TransitionStore::write_trace(const std::string& method, const std::string& scenario_id,
                                  const nlohmann::json& trace) const {
  write_json(out_ / "traces" / (file_safe(method) + "__" + scenario_id + ".json"), trace);
}

void TransitionStore::write_scenario(const std::string& scenario_id, const nlohmann::json& record,
                                     const std::vector<float>& stream, std::int64_t dim) const {
  const fs::path rec_dir = out_ / "records";
  if (!stream.empty() && static_cast<std::int64_t>(stream.size()) % dim == 0)
    data::write_npy((rec_dir / (scenario_id + ".stream.npy")).string(), stream.data(),
                    static_cast<std::int64_t>(stream.size()) / dim, dim);
  write_json(rec_dir / (scenario_id + ".json"), record);
}

void TransitionStore::write_query_files(const std::vector<float>& stream_rows, const std::vector<std::int64_t>& starts,
                                        std::int64_t dim, const std::vector<float>& simulated_queries,
                                        std::int64_t query_dim, double rate_hz, nlohmann::json& doc) const {
  if (!stream_rows.empty()) {
    const fs::path stream_dir = out_ / "streams";
    const std::int64_t rows = static_cast<std::int64_t>(stream_rows.size()) / dim;
    data::write_npy((stream_dir / "queries.npy").string(), stream_rows.data(), rows, dim);
    data::write_npy_1d((stream_dir / "starts.npy").string(), starts);
    doc["streams"] = {{"queries", "streams/queries.npy"}, {"starts", "streams/starts.npy"}, {"rows", rows},
                      {"trajectories", starts.size()}, {"rate_hz", rate_hz},
                      {"sha256", data::sha256_file((stream_dir / "queries.npy").string())}};
  }
  if (!simulated_queries.empty()) {
    const std::string sq = (out_ / "simulated_queries.npy").string();
    const std::int64_t rows = static_cast<std::int64_t>(simulated_queries.size()) / query_dim;
    data::write_npy(sq, simulated_queries.data(), rows, query_dim);
    doc["simulated_queries"] = {{"file", "simulated_queries.npy"}, {"rows", rows}, {"sha256", data::sha256_file(sq)}};
  }
}

void TransitionStore::write_summary(const nlohmann::json& doc) const { write_json(out_ / "summary.json", doc); }

void TransitionStore::write_latencies(const nlohmann::json& latencies) const { write_json(out_ / "latency.json", latencies); }

nlohmann::json TransitionStore::recorded_latencies(const fs::path& out) {
  std::ifstream f(out / "latency.json");
  if (!f) return nullptr;
  try {
    nlohmann::json j = nlohmann::json::parse(f);
    return j.is_object() ? j : nlohmann::json(nullptr);
  } catch (const std::exception&) {
    return nullptr;
  }
}

}  // namespace posebench::pipeline

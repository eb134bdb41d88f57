// A transitions run's output folder (docs/transitions.md): one durable record file per scenario
// (records/<scenario>.json, every method's record, written after records/<scenario>.stream.npy, the
// simulated trajectory's features, so a record vouches for its trajectory), traces
// (traces/<method>__<scenario>.json), the streams (streams/{queries,starts}.npy), the hand-off queries
// (simulated_queries.npy) and, last, summary.json. Every file goes through the durable writer
// (temporary, fsync, rename): a kill or a full disk never leaves half a file under its real name.
// Threads: not thread-safe; one store per run.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace posebench::pipeline {

class TransitionStore {
 public:
  /// Makes the folders; a fresh run (resume false) drops old records so it never mixes them in; either
  /// way temporaries a killed run left are removed (and named on stderr unless quiet).
  TransitionStore(std::filesystem::path out, bool resume, bool quiet);

  const std::filesystem::path& dir() const { return out_; }
  /// A scenario's record from an earlier run, or null when there is none, it is unreadable, or it was
  /// made with other settings (another fingerprint or method count).
  nlohmann::json recorded(const std::string& scenario_id, const std::string& fingerprint, std::size_t n_methods) const;
  /// A recorded scenario's trajectory (empty when it has none).
  std::vector<float> recorded_stream(const std::string& scenario_id) const;
  void write_trace(const std::string& method, const std::string& scenario_id, const nlohmann::json& trace) const;
  /// The trajectory (`stream`, rows of `dim`; skipped when empty or ragged), then the record.
  void write_scenario(const std::string& scenario_id, const nlohmann::json& record, const std::vector<float>& stream,
                      std::int64_t dim) const;
  /// streams/queries.npy + starts.npy (trajectories concatenated; `starts` their first rows) and
  /// simulated_queries.npy, each named in `doc` with its rows and sha256. Empty inputs write nothing.
  void write_query_files(const std::vector<float>& stream_rows, const std::vector<std::int64_t>& starts,
                         std::int64_t dim, const std::vector<float>& simulated_queries, std::int64_t query_dim,
                         double rate_hz, nlohmann::json& doc) const;
  void write_summary(const nlohmann::json& doc) const;
  /// latency.json: the latencies a run charged (loop_latency.h), written before its first scenario so
  /// that --resume charges the same ones.
  void write_latencies(const nlohmann::json& latencies) const;
  /// The latencies an earlier run in `out` recorded; null when there are none or they are unreadable.
  static nlohmann::json recorded_latencies(const std::filesystem::path& out);

 private:
  std::filesystem::path out_;
  bool quiet_ = false;
};

}  // namespace posebench::pipeline

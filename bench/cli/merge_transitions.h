// `posebench results merge` for transitions folders: the shards of one `posebench transitions --shard I/N`
// run (by hand, a Slurm array, a Kubernetes Indexed Job or python -m posebench_cluster) put back together
// into the folder one unsharded run would have written (docs/cluster.md).
//
// Checked before anything is written, each refusal naming the folder, the field and both values:
//   - every shard finished (its summary.json exists: a killed shard has only records/), all of 0..N-1
//     are there, each once, with the same N;
//   - the same config (seed, scenario count, methods, tunables, charged latencies: shards that measured
//     their own latencies conflict, and the message says to charge one --latency-only measurement),
//     database (features_sha256), score table, trace count and environment (as for run shards: hostname
//     and start time aside; cpu_model and cores only with --allow-mixed-hardware);
//   - every scenario of the seed's draw has its record in the shard that owns it (index % N), with the
//     fingerprint every other record has, and every traced scenario its traces.
// Then: the records, trajectories and traces are linked (or copied) across; the streams and hand-off
// queries are concatenated in scenario order; the per-method summaries and their bootstrap intervals are
// computed again from the merged records, and timing adds the shards' up (wall time: the longest shard).
// Which scenarios keep traces is decided again over the merged records, by the run's own rule
// (traced_scenarios, then one per failure kind not yet shown): a shard traces a superset of its part of
// that set, because a failure kind new to the whole run up to a scenario is new to its shard too.
// The merged folder is written beside OUT and renamed into place: complete or absent.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace posebench::cli {

/// True when `dir` holds a transitions run, finished or not (summary.json of kind "transitions", or the
/// records/ and latency.json a started run writes first).
bool is_transitions_folder(const std::filesystem::path& dir);

/// Merges the transitions shards into `out` (which must not exist and must lie outside every shard).
/// Throws std::runtime_error naming what does not fit.
void merge_transitions(const std::vector<std::string>& shards, const std::string& out, bool allow_mixed_hardware,
                       bool quiet);

}  // namespace posebench::cli

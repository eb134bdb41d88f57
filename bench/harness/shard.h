// Which shard of a sharded job this process is: `--shard I/N` given by hand, or `--shard auto` read from
// the scheduler's own environment (docs/cluster.md), for `posebench run` and `posebench transitions`.
//   Slurm job arrays:        SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT, SLURM_ARRAY_TASK_MIN (index =
//                            ID - MIN; SLURM_ARRAY_TASK_STEP, when set, must be 1 and MAX - MIN + 1 = COUNT,
//                            so the array's ids are exactly MIN..MIN+COUNT-1);
//   Kubernetes Indexed Jobs: JOB_COMPLETION_INDEX, the count from --shard-count N or POSEBENCH_SHARD_COUNT.
// A shard that cannot tell its index and count refuses to start, naming the variables it looked for: a
// guessed count would silently skip or repeat part of the work.
// Threads: plain functions; `env` is called, never stored.
#pragma once

#include <functional>
#include <string>
#include <utility>

namespace posebench::bench {

struct ShardChoice {
  int index = 0, count = 1;
  std::string source = "explicit";  ///< "explicit" (I/N), "slurm" or "kubernetes"
  std::string describe() const;     ///< "shard 2/4 (Slurm array task 3 of 4)" and the like
};

/// Parses "I/N" (0 <= I < N). Throws std::invalid_argument with the accepted form.
std::pair<int, int> parse_shard(const std::string& text);

/// The environment lookup resolve_shard uses: a variable's value, or nullptr when unset (std::getenv).
using EnvLookup = std::function<const char*(const char*)>;

/// `text` is "I/N" or "auto"; `count_option` is --shard-count (0: not given). Throws std::invalid_argument
/// naming the option or variable at fault: a malformed value, an index outside [0, count), a Slurm array
/// with a step other than 1 or with gaps, a Kubernetes index without a count, --shard-count disagreeing
/// with I/N or with Slurm's count, or "auto" with no scheduler variable set.
ShardChoice resolve_shard(const std::string& text, int count_option = 0, const EnvLookup& env = {});

}  // namespace posebench::bench

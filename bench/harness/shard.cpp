#include "bench/harness/shard.h"

#include <cstdlib>
#include <stdexcept>
#include <tuple>

namespace posebench::bench {

namespace {

[[noreturn]] void refuse(const std::string& why) { throw std::invalid_argument("--shard auto: " + why); }

// A whole non-negative decimal number from `name`'s value (no sign, spaces or trailing text).
long long whole_number(const char* name, const char* value) {
  const std::string v = value;
  if (v.empty() || v.size() > 9 || v.find_first_not_of("0123456789") != std::string::npos)
    refuse(std::string(name) + "='" + v + "' is not a whole number >= 0");
  return std::stoll(v);
}

ShardChoice from_slurm(const EnvLookup& env, const char* id_text, int count_option) {
  const char* count_text = env("SLURM_ARRAY_TASK_COUNT");
  const char* min_text = env("SLURM_ARRAY_TASK_MIN");
  if (!count_text || !min_text)
    refuse(std::string("SLURM_ARRAY_TASK_ID is set but ") + (!count_text ? "SLURM_ARRAY_TASK_COUNT" : "SLURM_ARRAY_TASK_MIN") +
           " is not (Slurm sets both for a job array, e.g. sbatch --array=0-3); without it the shard count is unknown");
  if (const char* step = env("SLURM_ARRAY_TASK_STEP"); step && std::string(step) != "1")
    refuse(std::string("SLURM_ARRAY_TASK_STEP=") + step +
           ": an array with a step skips task ids, so ID - MIN would not number the shards 0..N-1; submit --array=0-(N-1)");
  const long long id = whole_number("SLURM_ARRAY_TASK_ID", id_text);
  const long long count = whole_number("SLURM_ARRAY_TASK_COUNT", count_text);
  const long long min = whole_number("SLURM_ARRAY_TASK_MIN", min_text);
  if (count < 1) refuse("SLURM_ARRAY_TASK_COUNT=" + std::to_string(count) + ": an array has at least one task");
  if (const char* max_text = env("SLURM_ARRAY_TASK_MAX")) {
    const long long max = whole_number("SLURM_ARRAY_TASK_MAX", max_text);
    if (max - min + 1 != count)
      refuse("the Slurm array's ids " + std::to_string(min) + ".." + std::to_string(max) + " are not " +
             std::to_string(count) + " consecutive tasks (SLURM_ARRAY_TASK_COUNT): an array with gaps, such as "
             "--array=0,2,5, cannot number the shards 0..N-1");
  }
  if (id < min || id - min >= count)
    refuse("SLURM_ARRAY_TASK_ID=" + std::to_string(id) + " lies outside the array's " + std::to_string(min) + ".." +
           std::to_string(min + count - 1));
  if (count_option > 0 && count_option != count)
    refuse("--shard-count " + std::to_string(count_option) + " disagrees with SLURM_ARRAY_TASK_COUNT=" + std::to_string(count));
  ShardChoice c;
  c.index = static_cast<int>(id - min);
  c.count = static_cast<int>(count);
  c.source = "slurm";
  return c;
}

ShardChoice from_kubernetes(const EnvLookup& env, const char* index_text, int count_option) {
  long long count = count_option;
  if (count <= 0) {
    const char* from_env = env("POSEBENCH_SHARD_COUNT");
    if (!from_env)
      refuse("JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but the shard count is not: give --shard-count N "
             "or set POSEBENCH_SHARD_COUNT to the Job's completions");
    count = whole_number("POSEBENCH_SHARD_COUNT", from_env);
    if (count < 1) refuse("POSEBENCH_SHARD_COUNT=" + std::to_string(count) + ": the count must be at least 1");
  }
  const long long index = whole_number("JOB_COMPLETION_INDEX", index_text);
  if (index >= count)
    refuse("JOB_COMPLETION_INDEX=" + std::to_string(index) + " is not below the shard count " + std::to_string(count));
  ShardChoice c;
  c.index = static_cast<int>(index);
  c.count = static_cast<int>(count);
  c.source = "kubernetes";
  return c;
}

}  // namespace

std::string ShardChoice::describe() const {
  std::string s = "shard " + std::to_string(index) + "/" + std::to_string(count);
  if (source == "slurm") s += " (from the Slurm array)";
  if (source == "kubernetes") s += " (from the Kubernetes Indexed Job)";
  return s;
}

std::pair<int, int> parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  int i = -1, n = 0;
  try {
    if (slash == std::string::npos) throw std::invalid_argument("");
    std::size_t u1 = 0, u2 = 0;
    i = std::stoi(text.substr(0, slash), &u1);
    n = std::stoi(text.substr(slash + 1), &u2);
    if (u1 != slash || u2 != text.size() - slash - 1) throw std::invalid_argument("");
  } catch (const std::exception&) {
    throw std::invalid_argument("--shard '" + text + "': expected I/N with 0 <= I < N (e.g. 0/4), or auto");
  }
  if (n < 1 || i < 0 || i >= n)
    throw std::invalid_argument("--shard '" + text + "': expected I/N with 0 <= I < N (e.g. 0/4), or auto");
  return {i, n};
}

ShardChoice resolve_shard(const std::string& text, int count_option, const EnvLookup& env_in) {
  if (count_option < 0) throw std::invalid_argument("--shard-count " + std::to_string(count_option) + ": must be >= 1");
  const EnvLookup env = env_in ? env_in : EnvLookup([](const char* name) { return std::getenv(name); });
  if (text != "auto") {
    ShardChoice c;
    std::tie(c.index, c.count) = parse_shard(text);
    if (count_option > 0 && count_option != c.count)
      throw std::invalid_argument("--shard-count " + std::to_string(count_option) + " disagrees with --shard " + text);
    return c;
  }
  if (const char* id = env("SLURM_ARRAY_TASK_ID")) return from_slurm(env, id, count_option);
  if (const char* index = env("JOB_COMPLETION_INDEX")) return from_kubernetes(env, index, count_option);
  refuse("no scheduler's shard variables are set: looked for SLURM_ARRAY_TASK_ID (Slurm job arrays) and "
         "JOB_COMPLETION_INDEX (Kubernetes Indexed Jobs); outside a scheduler give --shard I/N");
}

}  // namespace posebench::bench

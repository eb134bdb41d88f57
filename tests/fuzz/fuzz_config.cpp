// libFuzzer target: benchmark configs (bench/harness/config.h). The input is a config file's text, read
// as load_config reads one (JSON with comments), then validated by parse_config against the dataset
// catalogue. Method specs inside go through the registry, which holds our methods and the peers.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "bench/harness/config.h"
#include "bench/harness/data_access.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  static const std::vector<std::string> datasets = posebench::bench::known_datasets();
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const nlohmann::json::exception&) {  // parse_error, or out_of_range for a huge number
    return 0;  // load_config reports either as "not valid JSON"; nothing of ours ran
  }
  posebench::fuzz::expect_only<posebench::bench::ConfigError>(
      [&] { posebench::bench::parse_config(j, "fuzz.json", datasets); });
  return 0;
}

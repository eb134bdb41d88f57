// libFuzzer target: spec strings (search/registry.h). parse_spec splits "name(k=v,...)" against the
// registered methods; a spec that parses is then constructed (make_index, which validates build
// parameters, composites' sub-specs included) and its query parameters validated (make_query_params).
// Nothing is built over data: this target is about the text, not the indexes.
#include <cstddef>
#include <cstdint>
#include <string>

#include "search/registry.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string spec(reinterpret_cast<const char*>(data), size);
  using posebench::search::SearchError;
  posebench::fuzz::expect_only<SearchError>([&] {
    const posebench::search::ParsedSpec parsed = posebench::search::parse_spec(spec);
    auto index = posebench::search::make_index(spec);
    index->make_query_params(parsed.query);
  });
  return 0;
}

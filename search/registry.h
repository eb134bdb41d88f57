// Spec strings -> indexes. "kdtree(leaf=8)", "bbd(eps=0.2)", "lsh(tables=16,bits=12,w=0.5,probes=4)".
// Each method declares its parameters once (name, default, build- or query-time, help); the registry
// splits a spec's parameters into the two kinds so a benchmark builds once and sweeps query knobs.
//
// Adding a method: write search/<method>.cpp with a class implementing Index and one
// POSEBENCH_REGISTER_INDEX(...) line at the bottom of that file. Nothing else needs editing.
// Threads: registration happens during static initialisation; lookups are read-only afterwards.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "search/index.h"

namespace posebench::search {

struct ParamInfo {
  enum class Kind { Build, Query };
  std::string name;
  std::string default_value;
  Kind kind = Kind::Build;
  std::string help;
};

struct MethodInfo {
  std::string name;         ///< the spec's head, e.g. "kdtree"
  std::string library;      ///< "posebench" for our methods, the peer's name for adapters
  std::string description;  ///< one line for `posebench search --list`
  std::vector<ParamInfo> params;
  /// Constructs an unbuilt index from build parameters (defaults already filled in).
  std::function<std::unique_ptr<Index>(const ParamMap& build_params)> factory;
};

/// A spec split into its parts: method name, build params, query params (defaults filled in).
struct ParsedSpec {
  std::string method;
  ParamMap build;
  ParamMap query;
};

/// Parses "name(k=v,...)" against the registered method. Unknown method: the error lists every method;
/// unknown parameter: the error lists that method's parameters. Malformed text names the position.
ParsedSpec parse_spec(const std::string& spec);

/// Constructs the (unbuilt) index named by `spec`; query params in the spec are ignored here (use
/// make_query_params on the index with parse_spec(spec).query).
std::unique_ptr<Index> make_index(const std::string& spec);

void register_method(MethodInfo info);
const std::vector<MethodInfo>& registered_methods();
const MethodInfo& method_info(const std::string& name);  ///< throws SearchError listing the valid names

/// Typed accessors for parameter maps, with errors that name the parameter and the bad value.
int param_int(const ParamMap& p, const std::string& name);
double param_double(const ParamMap& p, const std::string& name);
std::string param_string(const ParamMap& p, const std::string& name);

}  // namespace posebench::search

#define POSEBENCH_CONCAT_INNER(a, b) a##b
#define POSEBENCH_CONCAT(a, b) POSEBENCH_CONCAT_INNER(a, b)
/// Registers a MethodInfo at static-initialisation time. Use once per method file.
#define POSEBENCH_REGISTER_INDEX(...)                                                       \
  static const bool POSEBENCH_CONCAT(posebench_registered_, __LINE__) = [] {               \
    ::posebench::search::register_method(__VA_ARGS__);                                     \
    return true;                                                                           \
  }()

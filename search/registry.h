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

/// What a method promises, declared once beside its parameters; tests, the micro-benchmarks, the
/// harness and the report derive their lists of methods from these instead of naming methods.
struct MethodTraits {
  enum class Exact { Never, Always, WhenParam };
  /// Bound on each returned i-th distance relative to the true i-th distance, in terms of the query
  /// parameter `bound_param` (eps): TrueRatio (1+eps) on true distances, SquaredRatio (1+eps) on
  /// squared distances, i.e. sqrt(1+eps) on true ones.
  enum class Bound { None, TrueRatio, SquaredRatio };
  Exact exact = Exact::Never;
  std::string exact_param;         ///< Exact::WhenParam: exact when this parameter ...
  std::string exact_value;         ///< ... has this numeric value (e.g. "eps", "0")
  Bound bound = Bound::None;
  std::string bound_param = "eps";
  std::string guarantee;           ///< one line for people, e.g. "(1+eps) on true distances"; "" = none
  /// Specs the test suites exercise (the exact ones go through the exact-method sweeps).
  std::vector<std::string> examples;
  /// Specs posebench_micro times per query; empty = the method at its defaults. `untimed`: none.
  std::vector<std::string> timed;
  bool untimed = false;
  /// Composites: specs whose combine step posebench_micro times on its own.
  std::vector<std::string> combine_timed;
  /// Its built indexes can be saved and loaded (Index::save / Index::load, search/saved.h; composites:
  /// when their sub-index can). The saved-index suites sweep every example spec of these methods, and
  /// a suite checks that every example's index saves exactly when this says so.
  bool saveable = false;

  // Named constructors and modifiers, so a registration line says only what differs from "approximate".
  static MethodTraits approximate(std::vector<std::string> examples) {
    MethodTraits t;
    t.examples = std::move(examples);
    return t;
  }
  static MethodTraits always_exact(std::vector<std::string> examples) {
    MethodTraits t = approximate(std::move(examples));
    t.exact = Exact::Always;
    t.guarantee = "exact";
    return t;
  }
  /// Exact when `param` == `value`, and otherwise bounded by `b` in terms of `param`.
  static MethodTraits exact_when(std::string param, std::string value, Bound b, std::vector<std::string> examples) {
    MethodTraits t = approximate(std::move(examples));
    t.exact = Exact::WhenParam;
    t.exact_param = t.bound_param = std::move(param);
    t.exact_value = std::move(value);
    t.bound = b;
    t.guarantee = b == Bound::TrueRatio ? "(1+" + t.bound_param + ") on true distances"
                  : b == Bound::SquaredRatio ? "(1+" + t.bound_param + ") on squared distances"
                                             : "exact at " + t.exact_param + "=" + t.exact_value;
    return t;
  }
  MethodTraits timed_as(std::vector<std::string> specs) const {
    MethodTraits t = *this;
    t.timed = std::move(specs);
    return t;
  }
  MethodTraits not_timed() const {
    MethodTraits t = *this;
    t.untimed = true;
    return t;
  }
  MethodTraits combine_timed_as(std::vector<std::string> specs) const {
    MethodTraits t = *this;
    t.combine_timed = std::move(specs);
    return t;
  }
  MethodTraits can_be_saved() const {
    MethodTraits t = *this;
    t.saveable = true;
    return t;
  }
};

struct MethodInfo {
  std::string name;         ///< the spec's head, e.g. "kdtree"
  std::string library;      ///< "posebench" for our methods, the peer's name for adapters
  std::string description;  ///< one line for `posebench search --list`
  std::vector<ParamInfo> params;
  /// Constructs an unbuilt index from build parameters (defaults already filled in).
  std::function<std::unique_ptr<Index>(const ParamMap& build_params)> factory;
  MethodTraits traits = {};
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

/// The one canonical spelling of a spec: "name(k=v,...)" with the given parameters sorted by name;
/// the bare name when there are none. Result stems, signatures and records all use it.
std::string canonical_spec(const std::string& method, const ParamMap& params);

/// Splits `text` at commas outside parentheses ("bbd(eps=0.2),lsh(tables=8,bits=10)" -> two items),
/// untrimmed, empty items kept. Throws SearchError on unbalanced parentheses.
std::vector<std::string> split_top_level(const std::string& text);

/// Constructs the (unbuilt) index named by `spec`; query params in the spec are ignored here (use
/// make_query_params on the index with parse_spec(spec).query).
std::unique_ptr<Index> make_index(const std::string& spec);

void register_method(MethodInfo info);
const std::vector<MethodInfo>& registered_methods();
const MethodInfo& method_info(const std::string& name);  ///< throws SearchError listing the valid names

/// True when the parsed spec's method, at these parameter values, returns the exact k nearest.
bool is_exact(const ParsedSpec& spec);
bool is_exact(const std::string& spec);

/// The factor f with returned i-th distance <= f x true i-th distance (true distances) that the
/// spec's method promises at its parameter values; 0 when it promises none.
double distance_bound(const ParsedSpec& spec);

/// Every registered example spec (MethodTraits::examples) of methods from `library` ("" = any) that
/// is_exact, in registry order: the exact-method test suites sweep these.
std::vector<std::string> exact_example_specs(const std::string& library = "");

/// Every registered example spec of methods whose traits say saveable, from `library` ("" = any), in
/// registry order: the saved-index test suites sweep these.
std::vector<std::string> saveable_example_specs(const std::string& library = "");

/// The specs posebench_micro times (MethodTraits::timed, defaulting to the bare name).
std::vector<std::string> timed_specs();
std::vector<std::string> combine_timed_specs();

/// A parameter default as registry text, from the value a QueryParams struct initialises it to (the
/// struct is the one home of a query default): 16 -> "16", 0.0 -> "0", 0.25 -> "0.25".
inline std::string param_text(int v) { return std::to_string(v); }
std::string param_text(double v);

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

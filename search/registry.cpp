#include "search/registry.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace posebench::search {
namespace {

std::vector<MethodInfo>& methods() {
  static std::vector<MethodInfo> all;
  return all;
}

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

std::string valid_names_of(const MethodInfo& m) {
  if (m.params.empty()) return "(none)";
  std::string out;
  for (const auto& p : m.params) out += (out.empty() ? "" : ", ") + p.name + "=" + p.default_value;
  return out;
}

}  // namespace

std::unique_ptr<QueryParams> Index::make_query_params(const ParamMap& params) const {
  if (!params.empty())
    throw SearchError("index '" + spec() + "' takes no query parameters, got '" + params.begin()->first + "'");
  return nullptr;
}

void register_method(MethodInfo info) {
  auto& all = methods();
  auto it = std::find_if(all.begin(), all.end(), [&](const MethodInfo& m) { return m.name == info.name; });
  if (it != all.end()) throw SearchError("search method '" + info.name + "' registered twice");
  all.push_back(std::move(info));
  std::sort(all.begin(), all.end(), [](const MethodInfo& a, const MethodInfo& b) { return a.name < b.name; });
}

const std::vector<MethodInfo>& registered_methods() { return methods(); }

const MethodInfo& method_info(const std::string& name) {
  for (const auto& m : methods())
    if (m.name == name) return m;
  std::string names;
  for (const auto& m : methods()) names += (names.empty() ? "" : ", ") + m.name;
  throw SearchError("unknown search method '" + name + "'; valid methods: " + names);
}

std::string canonical_spec(const std::string& method, const ParamMap& params) {
  if (params.empty()) return method;
  std::string out = method + "(";
  bool first = true;
  for (const auto& [k, v] : params) {  // ParamMap is ordered: sorted by name
    out += (first ? "" : ",") + k + "=" + v;
    first = false;
  }
  return out + ")";
}

std::vector<std::string> split_top_level(const std::string& text) {
  std::vector<std::string> items;
  int depth = 0;
  std::string cur;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '(') ++depth;
    if (c == ')' && --depth < 0) throw SearchError("unbalanced ')' at position " + std::to_string(i));
    if (c == ',' && depth == 0) {
      items.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (depth != 0) throw SearchError("unbalanced '('");
  items.push_back(cur);
  return items;
}

ParsedSpec parse_spec(const std::string& spec_text) {
  const std::string spec = trim(spec_text);
  ParsedSpec out;
  const auto open = spec.find('(');
  std::string body;
  if (open == std::string::npos) {
    out.method = spec;
  } else {
    if (spec.back() != ')')
      throw SearchError("malformed spec '" + spec + "': expected ')' at the end (position " +
                        std::to_string(spec.size()) + ")");
    out.method = trim(spec.substr(0, open));
    body = spec.substr(open + 1, spec.size() - open - 2);
  }
  if (out.method.empty()) throw SearchError("malformed spec '" + spec + "': no method name");
  const MethodInfo& info = method_info(out.method);

  // A parameter's value may itself be a spec with several parameters: "decoupled(kj=8,sub=kdtree(leaf=8,pcs=3))".
  std::vector<std::string> items;
  try {
    items = split_top_level(body);
  } catch (const SearchError& e) {
    throw SearchError("malformed spec '" + spec + "': " + e.what() + " (inside the parentheses at position " +
                      std::to_string(open + 1) + ")");
  }
  ParamMap given;
  for (std::string item : items) {
    item = trim(item);
    if (item.empty()) continue;
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw SearchError("malformed parameter '" + item + "' in spec '" + spec + "': expected name=value");
    const std::string key = trim(item.substr(0, eq));
    const std::string value = trim(item.substr(eq + 1));
    const bool known = std::any_of(info.params.begin(), info.params.end(),
                                   [&](const ParamInfo& p) { return p.name == key; });
    if (!known)
      throw SearchError("unknown parameter '" + key + "' for method '" + info.name +
                        "'; valid parameters: " + valid_names_of(info));
    if (given.count(key)) throw SearchError("parameter '" + key + "' given twice in spec '" + spec + "'");
    given[key] = value;
  }
  for (const auto& p : info.params) {
    auto it = given.find(p.name);
    const std::string value = it == given.end() ? p.default_value : it->second;
    (p.kind == ParamInfo::Kind::Build ? out.build : out.query)[p.name] = value;
  }
  return out;
}

std::unique_ptr<Index> make_index(const std::string& spec) {
  const ParsedSpec parsed = parse_spec(spec);
  return method_info(parsed.method).factory(parsed.build);
}

namespace {

// Build and query parameters together, with the declared default for any the spec leaves out.
ParamMap all_params(const ParsedSpec& spec) {
  ParamMap all = spec.build;
  all.insert(spec.query.begin(), spec.query.end());
  for (const auto& p : method_info(spec.method).params) all.emplace(p.name, p.default_value);
  return all;
}

}  // namespace

bool is_exact(const ParsedSpec& spec) {
  const MethodTraits& t = method_info(spec.method).traits;
  switch (t.exact) {
    case MethodTraits::Exact::Always: return true;
    case MethodTraits::Exact::Never: return false;
    case MethodTraits::Exact::WhenParam: {
      const ParamMap all = all_params(spec);
      ParamMap want{{t.exact_param, t.exact_value}};
      return all.count(t.exact_param) && param_double(all, t.exact_param) == param_double(want, t.exact_param);
    }
  }
  return false;
}

bool is_exact(const std::string& spec) { return is_exact(parse_spec(spec)); }

double distance_bound(const ParsedSpec& spec) {
  const MethodTraits& t = method_info(spec.method).traits;
  if (t.bound == MethodTraits::Bound::None) return 0.0;
  const ParamMap all = all_params(spec);
  const double eps = all.count(t.bound_param) ? param_double(all, t.bound_param) : 0.0;
  return t.bound == MethodTraits::Bound::TrueRatio ? 1.0 + eps : std::sqrt(1.0 + eps);
}

std::vector<std::string> exact_example_specs(const std::string& library) {
  std::vector<std::string> out;
  for (const auto& m : methods())
    if (library.empty() || m.library == library)
      for (const auto& spec : m.traits.examples)
        if (is_exact(spec)) out.push_back(spec);
  return out;
}

std::vector<std::string> saveable_example_specs(const std::string& library) {
  std::vector<std::string> out;
  for (const auto& m : methods())
    if (m.traits.saveable && (library.empty() || m.library == library))
      out.insert(out.end(), m.traits.examples.begin(), m.traits.examples.end());
  return out;
}

std::vector<std::string> timed_specs() {
  std::vector<std::string> out;
  for (const auto& m : methods()) {
    if (m.traits.untimed) continue;
    if (m.traits.timed.empty()) out.push_back(m.name);
    out.insert(out.end(), m.traits.timed.begin(), m.traits.timed.end());
  }
  return out;
}

std::vector<std::string> combine_timed_specs() {
  std::vector<std::string> out;
  for (const auto& m : methods()) out.insert(out.end(), m.traits.combine_timed.begin(), m.traits.combine_timed.end());
  return out;
}

std::string param_text(double v) {
  char buf[32] = "";
  // Shortest text that reads back as the same double.
  for (int prec = 1; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

std::string param_string(const ParamMap& p, const std::string& name) {
  auto it = p.find(name);
  if (it == p.end()) throw SearchError("missing parameter '" + name + "'");
  return it->second;
}

int param_int(const ParamMap& p, const std::string& name) {
  const std::string s = param_string(p, name);
  int v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size())
    throw SearchError("parameter '" + name + "' must be an integer, got '" + s + "'");
  return v;
}

double param_double(const ParamMap& p, const std::string& name) {
  const std::string s = param_string(p, name);
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size() || s.empty())
    throw SearchError("parameter '" + name + "' must be a number, got '" + s + "'");
  return v;
}

}  // namespace posebench::search

// read_file_capped and parse_json_unique_keys (json_input.h).
#include "datasets_tools/json_input.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <vector>

#include "datasets_tools/errors.h"

namespace posebench::data {

std::string read_file_capped(const std::string& path, std::uint64_t max_bytes, const std::string& what) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw DataError(path + ": is a folder, not a " + what + " file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path + ": cannot open " + what + " file (missing or unreadable)");
  std::string text;
  char buf[1 << 16];
  while (in && text.size() <= max_bytes) {
    in.read(buf, sizeof buf);
    text.append(buf, static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) throw DataError(path + ": read error");
  if (text.size() > max_bytes)
    throw DataError(path + ": more than the limit of " + std::to_string(max_bytes) + " bytes for a " + what +
                    " file (docs/limits.md)");
  return text;
}

nlohmann::json parse_json_unique_keys(const std::string& text, const std::string& source, bool ignore_comments) {
  using json = nlohmann::json;
  struct Level {
    std::string name;  // the key (or [index]) this object or array sits at
    bool array = false;
    long long index = -1;
    std::string key;   // objects: the last key read
    std::set<std::string> keys;
  };
  std::vector<Level> stack;
  auto where = [&] {
    std::string out;
    for (std::size_t i = 1; i < stack.size(); ++i) out += stack[i].name;
    return out.empty() ? std::string("the top level") : "'" + out.substr(out[0] == '.' ? 1 : 0) + "'";
  };
  auto child_name = [&] {
    if (stack.empty()) return std::string();
    Level& l = stack.back();
    return l.array ? "[" + std::to_string(++l.index) + "]" : "." + l.key;
  };
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start: {
        Level l;
        l.name = child_name();
        l.array = event == json::parse_event_t::array_start;
        stack.push_back(std::move(l));
        break;
      }
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!stack.empty()) stack.pop_back();
        break;
      case json::parse_event_t::key: {
        Level& l = stack.back();
        l.key = parsed.get<std::string>();
        if (!l.keys.insert(l.key).second)
          throw DataError(source + ": duplicate key '" + l.key + "' in the object at " + where() +
                          " (JSON keeps only one of them; write it once)");
        break;
      }
      case json::parse_event_t::value:
        if (!stack.empty() && stack.back().array) ++stack.back().index;
        break;
    }
    return true;
  };
  try {
    return json::parse(text, check, /*allow_exceptions=*/true, ignore_comments);
  } catch (const json::exception& e) {
    throw DataError(source + ": not valid JSON: " + e.what());
  }
}

}  // namespace posebench::data

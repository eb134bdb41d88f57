// One number read from the whole of a text, for the option values the pipeline parses itself
// (NAME=VALUE tunables, SPEC=MICROSECONDS latencies, push directions in degrees).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

namespace posebench::pipeline {

/// The number `text` spells, all of it (std::stod, so "1e-3" and " 2" read, "2x" and "" do not); NaN when
/// it spells none. Infinity and NaN spelled out come back as such: callers check finiteness themselves.
inline double number_of(const std::string& text) {
  std::size_t used = 0;
  double v = NAN;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return NAN;
  }
  return used == text.size() ? v : NAN;
}

}  // namespace posebench::pipeline

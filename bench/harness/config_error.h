// The error of a bad benchmark config, in a header of its own so the config's helpers
// (data_access.cpp: database build options) can throw it without including config.h, which
// includes them.
#pragma once

#include <stdexcept>

namespace posebench::bench {

/// Thrown for a bad config; the message starts with "<file>: <json path>: ".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace posebench::bench

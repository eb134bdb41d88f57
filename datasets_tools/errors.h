// The one exception type datasets_tools throws for bad or missing input.
// Every message names the problem and where it was found (file, and line for text formats), so the
// CLI can print it as is ("posebench: error: <what>").
#pragma once

#include <stdexcept>
#include <string>

namespace posebench::data {

class DataError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A dataset (or one of its files) is not where it was looked for. The message names the dataset,
/// the path tried, and where the data comes from (public source and licence).
class MissingDataError : public DataError {
 public:
  using DataError::DataError;
};

}  // namespace posebench::data

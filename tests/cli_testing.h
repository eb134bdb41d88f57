// Running the real `posebench` binary from a CLI test (tests/CMakeLists.txt gives every test_cli_* the
// binary's path as POSEBENCH_BINARY).
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

namespace posebench::testing {

/// For the child of a fork(): `env` added to the environment, stdout to `out_fd` and stderr to
/// `err_fd`, then the posebench binary run with `args`. Never returns (exit status 127 when the
/// binary cannot be run).
[[noreturn]] inline void exec_posebench_fds(const std::vector<std::string>& args,
                                            const std::map<std::string, std::string>& env, int out_fd, int err_fd) {
  for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
  dup2(out_fd, 1);
  dup2(err_fd, 2);
  std::vector<char*> argv;
  static std::string bin = POSEBENCH_BINARY;
  argv.push_back(bin.data());
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  execv(bin.c_str(), argv.data());
  _exit(127);
}

/// The same with stdout and stderr to `log`.
[[noreturn]] inline void exec_posebench(const std::vector<std::string>& args,
                                        const std::map<std::string, std::string>& env, const std::filesystem::path& log) {
  const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  exec_posebench_fds(args, env, fd, fd);
}

/// The same with stdout to `out_log` and stderr to `err_log` (a test of a machine-readable form reads
/// stdout alone).
[[noreturn]] inline void exec_posebench(const std::vector<std::string>& args,
                                        const std::map<std::string, std::string>& env, const std::filesystem::path& out_log,
                                        const std::filesystem::path& err_log) {
  const int err = open(err_log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int out = open(out_log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  exec_posebench_fds(args, env, out, err);
}

/// A whole file as bytes, and a file written (its folders made).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
inline void spit(const std::filesystem::path& p, const std::string& text) {
  std::filesystem::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

}  // namespace posebench::testing

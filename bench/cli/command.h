// Subcommand registration for the `posebench` executable. Each bench/cli/<name>.cpp adds its own
// subcommands with one POSEBENCH_REGISTER_COMMAND line, so main.cpp never changes when one is added.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace posebench::cli {

/// Exit codes of every subcommand (docs/cli.md): scripts and CI tell a bad command line from a failed
/// run, and the gate's verdict from both.
inline constexpr int kExitOk = 0;
inline constexpr int kExitRuntimeError = 1;  ///< the work failed: missing or bad input files, a failed run
inline constexpr int kExitUsage = 2;         ///< the command line is wrong: unknown option or subcommand, bad value
inline constexpr int kExitRegression = 3;    ///< `posebench gate`: a figure regressed against the baseline

/// A bad command line found by a callback (an option value CLI11's checks cannot see, a missing required
/// option): main prints "posebench: error: <what>" and exits kExitUsage. Anything else a callback throws
/// exits kExitRuntimeError.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Options every subcommand can read; filled by main before any callback runs.
struct GlobalOptions {
  std::string data_dir;  ///< --data DIR; empty: POSEBENCH_DATA, then ../shared/mocap (see datasets_tools/data_dir.h)
  bool quiet = false;    ///< --quiet: no progress lines
};

GlobalOptions& global_options();

/// `setup` adds one subcommand (app.add_subcommand) with its options and callback. Callbacks report
/// errors by throwing; main prints "posebench: error: <what>" and exits 1 (2 for a UsageError or a
/// CLI::ParseError such as CLI::ValidationError).
using CommandSetup = std::function<void(CLI::App& app)>;
struct CommandRegistrar {
  CommandRegistrar(int order, CommandSetup setup);
};
std::vector<std::pair<int, CommandSetup>>& command_setups();

/// The `data` subcommand (one subcommand required), created with its one description by whichever
/// file adds to it first: data.cpp (list, build), export.cpp and import.cpp.
CLI::App& data_command(CLI::App& app);

}  // namespace posebench::cli

#define POSEBENCH_CLI_CONCAT_INNER(a, b) a##b
#define POSEBENCH_CLI_CONCAT(a, b) POSEBENCH_CLI_CONCAT_INNER(a, b)
/// `order` sorts subcommands in --help (data 10, search 20, run 30, gate 40, transitions 50, report 60).
#define POSEBENCH_REGISTER_COMMAND(order, setup_fn) \
  static ::posebench::cli::CommandRegistrar POSEBENCH_CLI_CONCAT(posebench_cmd_, __COUNTER__)(order, setup_fn)

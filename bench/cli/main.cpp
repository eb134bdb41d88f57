// The posebench executable: global options, then the subcommands each bench/cli/*.cpp registers.
#include <algorithm>
#include <cstdio>
#include <exception>

#include "bench/cli/command.h"

namespace posebench::cli {

GlobalOptions& global_options() {
  static GlobalOptions options;
  return options;
}

std::vector<std::pair<int, CommandSetup>>& command_setups() {
  static std::vector<std::pair<int, CommandSetup>> setups;
  return setups;
}

CommandRegistrar::CommandRegistrar(int order, CommandSetup setup) {
  command_setups().emplace_back(order, std::move(setup));
}

CLI::App& data_command(CLI::App& app) {
  try {
    return *app.get_subcommand("data");
  } catch (const CLI::OptionNotFound&) {  // not made yet: this caller is the first to add to it
  }
  CLI::App* data = app.add_subcommand("data", "pose databases: list the mocap datasets, build pose databases from "
                                              "them, export and import them (ann-benchmarks HDF5)");
  data->require_subcommand(1);
  return *data;
}

}  // namespace posebench::cli

int main(int argc, char** argv) {
  using namespace posebench::cli;
  CLI::App app{
      "posebench: pose-search benchmarks on real motion capture.\n"
      "Builds pose databases from mocap, runs our search methods and peer libraries side by side,\n"
      "scores the ragdoll-to-mocap transitions each method produces, and writes a report."};
  app.set_version_flag("--version", "posebench 0.1.0");
  app.require_subcommand(1);
  auto& g = global_options();
  app.add_option("--data", g.data_dir,
                 "mocap data directory (default: $POSEBENCH_DATA, else ../shared/mocap beside the checkout)")
      ->envname("POSEBENCH_DATA");
  app.add_flag("-q,--quiet", g.quiet, "no progress output");
  // Global options are accepted after the subcommand too (`posebench data build cmu --data DIR`): an
  // option a subcommand does not know falls through to its parent. Subcommands inherit the setting
  // when they are created, so it is set before any is added.
  app.fallthrough();

  auto& setups = command_setups();
  std::stable_sort(setups.begin(), setups.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& [order, setup] : setups) setup(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "posebench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

// The posebench executable: global options, then the subcommands each bench/cli/*.cpp registers.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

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
                                              "them, export and import them (ann-benchmarks HDF5), retarget their "
                                              "clips onto the ragdoll");
  data->require_subcommand(1);
  return *data;
}

}  // namespace posebench::cli

namespace {

// An option of `app` or of a parent it falls through to.
const CLI::Option* find_option(CLI::App* app, const std::string& name) {
  for (; app != nullptr; app = app->get_parent())
    if (const CLI::Option* o = app->get_option_no_throw(name)) return o;
  return nullptr;
}

// CLI11 reports a word that names no subcommand as "A subcommand is required" or as an unexpected
// argument, which hides the typo; this walks the command line as CLI11 will and names the word.
// Empty when every word in a subcommand position names one (CLI11 then reports any other error).
std::string unknown_subcommand(CLI::App& root, int argc, char** argv) {
  CLI::App* app = &root;
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (word == "--") return "";
    if (word.size() > 1 && word[0] == '-') {
      if (word.find('=') != std::string::npos) continue;
      const CLI::Option* o = find_option(app, word);
      if (o != nullptr && o->get_items_expected_max() > 0) ++i;  // its value is not a subcommand
      continue;
    }
    const auto subs = app->get_subcommands([](CLI::App*) { return true; });
    const bool takes_positionals =
        !app->get_options([](const CLI::Option* o) { return o->get_positional(); }).empty();
    if (subs.empty() || takes_positionals) return "";
    CLI::App* next = nullptr;
    for (CLI::App* s : subs)
      if (s->check_name(word)) next = s;
    if (next == nullptr) {
      std::string known;
      for (CLI::App* s : subs) known += (known.empty() ? "" : ", ") + s->get_name();
      const std::string where = app == &root ? "" : " of '" + app->get_name() + "'";
      return "unknown subcommand '" + word + "'" + where + " (known: " + known + ")";
    }
    app = next;
  }
  return "";
}

}  // namespace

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

  const std::string unknown = unknown_subcommand(app, argc, argv);
  if (!unknown.empty()) {
    std::fprintf(stderr, "posebench: error: %s\nRun with --help for more information.\n", unknown.c_str());
    return kExitUsage;
  }
  // CLI11's own codes (104 for a bad value, 109 for an unknown option, ...) are mapped onto the few
  // documented ones (docs/cli.md); a CLI::RuntimeError carries a callback's chosen code (the gate's 3).
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints the message (or the help or version text, code 0)
    return code == 0 ? kExitOk : kExitUsage;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "posebench: error: %s\nRun with --help for more information.\n", e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "posebench: error: %s\n", e.what());
    return kExitRuntimeError;
  }
  return kExitOk;
}

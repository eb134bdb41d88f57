// `posebench report RESULTS... [--out DIR] [--baseline DIR]`: the report is Python (reports/, numpy +
// matplotlib); this runs it with the project's virtualenv so users need not know where that lives.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench/cli/command.h"

namespace {

namespace fs = std::filesystem;

struct ReportArgs {
  std::vector<std::string> results;
  std::string out = "reports/out";
  std::string baseline;
};

[[noreturn]] void run_report(const ReportArgs& a) {
  const fs::path source = POSEBENCH_SOURCE_DIR;
  const fs::path python = source / ".venv" / "bin" / "python";
  if (!fs::exists(python))
    throw std::runtime_error("report: no Python environment at " + python.string() +
                             "; run `bash .ci/install-deps.sh` (or `make deps`) in " + source.string());
  std::vector<std::string> argv = {python.string(), "-m", "reports"};
  argv.insert(argv.end(), a.results.begin(), a.results.end());
  argv.insert(argv.end(), {"--out", a.out});
  if (!a.baseline.empty()) argv.insert(argv.end(), {"--baseline", a.baseline});
  if (posebench::cli::global_options().quiet) argv.push_back("--quiet");
  // The reports package is found from the checkout; paths the user gave stay relative to their cwd.
  const char* old = std::getenv("PYTHONPATH");
  const std::string path = source.string() + (old && *old ? ":" + std::string(old) : "");
  setenv("PYTHONPATH", path.c_str(), 1);
  std::vector<char*> cargv;
  for (auto& s : argv) cargv.push_back(s.data());
  cargv.push_back(nullptr);
  execv(python.c_str(), cargv.data());
  throw std::runtime_error("report: could not start " + python.string());
}

void setup(CLI::App& app) {
  auto args = std::make_shared<ReportArgs>();
  auto* c = app.add_subcommand("report",
                               "build the HTML/Markdown report from results folders (runs python -m reports)");
  c->add_option("results", args->results, "results folder(s) of posebench run / transitions")->required();
  c->add_option("--out", args->out, "output folder")->capture_default_str();
  c->add_option("--baseline", args->baseline, "an earlier results folder: adds what got faster or slower");
  c->callback([args] { run_report(*args); });
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(60, setup);

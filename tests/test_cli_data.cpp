// The `posebench` executable's data commands and option wiring, run as a user runs them (issue 15):
// global options after the subcommand, databases from your own BVH folder through a joint-map file,
// ann-benchmarks import, results export and merge. Every test works in its own temporary folder with
// its own cache; data comes from the real tiny copies in the data directory and is never written into
// the repository.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/npy.h"

namespace fs = std::filesystem;
namespace pd = posebench::data;
using nlohmann::json;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void spit(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

struct Result {
  int status = 0;
  std::string out;  // stdout and stderr together
  bool ok() const { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }
  int code() const { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }
};

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("posebench_cli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
             std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "cache");
    data_ = pd::resolve_data_dir();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  // Runs the binary with its own cache and NO $POSEBENCH_DATA (so --data is what sets the data dir).
  Result posebench(const std::vector<std::string>& args, const std::map<std::string, std::string>& env = {}) {
    const fs::path log = root_ / ("log-" + std::to_string(++logs_) + ".txt");
    const pid_t pid = fork();
    if (pid == 0) {
      setenv("POSEBENCH_CACHE", (root_ / "cache").c_str(), 1);
      unsetenv("POSEBENCH_DATA");
      setenv("OMP_NUM_THREADS", "1", 1);
      for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      std::vector<char*> argv;
      static std::string bin = POSEBENCH_BINARY;
      argv.push_back(bin.data());
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(bin.c_str(), argv.data());
      _exit(127);
    }
    Result r;
    waitpid(pid, &r.status, 0);
    r.out = slurp(log);
    return r;
  }
  fs::path root_;
  std::string data_;
  int logs_ = 0;
};

// ---------------------------------------------------------------- global options anywhere

TEST_F(Cli, GlobalOptionsAreAcceptedAfterTheSubcommand) {
  // Before the subcommand (always worked) and after it, at either depth: the same database.
  const fs::path a = root_ / "a", b = root_ / "b", c = root_ / "c";
  const Result before = posebench({"--data", data_, "-q", "data", "build", "tiny", "--out", a.string()});
  ASSERT_TRUE(before.ok()) << before.out;
  const Result after = posebench({"data", "build", "tiny", "--out", b.string(), "--data", data_, "-q"});
  ASSERT_TRUE(after.ok()) << after.out;
  const Result middle = posebench({"data", "--data", data_, "build", "-q", "tiny", "--out", c.string()});
  ASSERT_TRUE(middle.ok()) << middle.out;
  EXPECT_EQ(slurp(a / "features.npy"), slurp(b / "features.npy"));
  EXPECT_EQ(slurp(a / "features.npy"), slurp(c / "features.npy"));
  // -q after the subcommand really is quiet: no "[data]" progress lines.
  EXPECT_EQ(after.out.find("[data]"), std::string::npos) << after.out;

  // --data after the subcommand really is used: a missing folder there is the error, named.
  const Result missing = posebench({"data", "build", "tiny", "--out", (root_ / "d").string(), "--data",
                                    (root_ / "no-such-folder").string()});
  EXPECT_EQ(missing.code(), 1) << missing.out;
  EXPECT_NE(missing.out.find("no-such-folder"), std::string::npos) << missing.out;
  EXPECT_FALSE(fs::exists(root_ / "d"));

  // $POSEBENCH_DATA still works, and an option nobody knows is still an error naming it.
  const Result env = posebench({"data", "list"}, {{"POSEBENCH_DATA", data_}});
  EXPECT_TRUE(env.ok()) << env.out;
  EXPECT_NE(env.out.find("data directory: " + data_), std::string::npos) << env.out;
  const Result bogus = posebench({"data", "list", "--bogus", "--data", data_});
  EXPECT_NE(bogus.code(), 0);
  EXPECT_NE(bogus.out.find("--bogus"), std::string::npos) << bogus.out;
}

}  // namespace

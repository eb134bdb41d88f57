// Supervisor: the parent side of `posebench run`'s isolation (runner.h). Databases are located in a
// forked child (GNU OpenMP's pool does not survive fork()); each run executes in its own forked child
// under the config's time budget; a child that crashes, fails or overruns gets a failed result file
// written here, keeping the records its .partial file holds.
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <iostream>
#include <sstream>
#include <thread>

#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "bench/harness/data_access.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench::detail {
namespace {


// A child of `posebench run` dies with it: when the command is killed, an orphaned run must not go
// on writing into the results folder beside the run a --resume starts.
void die_with_parent(pid_t parent) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != parent) _exit(1);  // the parent died before prctl took effect
}

std::string describe_status(int status) {
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    return "crashed with signal " + std::to_string(sig) + " (" + strsignal(sig) + ")";
  }
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  return "ended with status " + std::to_string(status);
}

}  // namespace

// Locates (building if needed) a database in a forked child; the path comes back through a pipe.
std::string locate_in_child(const PlannedRun& r, const RunOptions& o) {
  const pid_t parent = getpid();
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe() failed");
  std::cout.flush();
  std::cerr.flush();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork() failed: " + std::string(std::strerror(errno)));
  if (pid == 0) {
    die_with_parent(parent);
    close(fds[0]);
    std::string msg;
    int code = 0;
    try {
      msg = "ok " + locate_database(r.source_dataset, r.build, r.path, o.data_dir, o.quiet);
    } catch (const std::exception& e) {
      msg = std::string("error ") + e.what();
      code = 1;
    }
    const char* p = msg.data();
    std::size_t left = msg.size();
    while (left > 0) {
      const ssize_t w = write(fds[1], p, left);
      if (w <= 0) break;
      p += w;
      left -= static_cast<std::size_t>(w);
    }
    close(fds[1]);
    std::cerr.flush();
    _exit(code);
  }
  close(fds[1]);
  std::string msg;
  char buf[4096];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) msg.append(buf, static_cast<std::size_t>(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (msg.rfind("ok ", 0) == 0) return msg.substr(3);
  if (msg.rfind("error ", 0) == 0) throw std::runtime_error(msg.substr(6));
  throw std::runtime_error("preparing dataset '" + r.source_dataset + "' crashed (status " + std::to_string(status) + ")");
}


bool supervise_run(const PlannedRun& r, const Config& c, const std::string& folder, const RunOptions& o,
                   const std::string& prefix, double* run_s) {
  const std::string result_path = (fs::path(o.out_dir) / "runs" / (r.stem + ".json")).string();
  const std::string partial_path = result_path + ".partial";
  fs::remove(partial_path);
  const auto t_run = Clock::now();
  std::cout.flush();
  std::cerr.flush();
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork() failed: " + std::string(std::strerror(errno)));
  if (pid == 0) {
    die_with_parent(parent);
    int code = 0;
    try {
      execute_run(r, c, folder, o.out_dir, prefix, o.quiet);
    } catch (const std::exception& e) {
      std::cerr << prefix << " " << r.stem << ": " << e.what() << "\n";
      code = 3;
    }
    std::cerr.flush();
    _exit(code);  // no atexit handlers or static destructors of the parent in the child
  }
  int status = 0;
  bool timed_out = false;
  while (true) {
    const pid_t w = waitpid(pid, &status, WNOHANG);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) break;
    if (seconds_since(t_run) > c.time_budget_s) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  *run_s = seconds_since(t_run);
  const bool child_ok = !timed_out && WIFEXITED(status) && WEXITSTATUS(status) == 0 && fs::exists(result_path);
  if (!child_ok) {
    json done = json::array();
    json dataset = {{"name", r.dataset}, {"path", folder}};
    std::string phase = "start";
    try {
      if (fs::exists(partial_path)) {
        const json p = read_json(partial_path);
        done = p.value("records", json::array());
        phase = p.value("phase", phase);
        if (p.contains("dataset") && p["dataset"].is_object()) dataset = p["dataset"];
      }
    } catch (const std::exception&) {
    }
    std::ostringstream err;
    char budget[32];
    std::snprintf(budget, sizeof budget, "%g", c.time_budget_s);
    if (timed_out)
      err << "exceeded the time budget of " << budget << " s (killed during: " << phase << ")";
    else
      err << "the run's process " << describe_status(status) << " during: " << phase;
    fs::remove(result_path);
    write_json_atomic(result_path, run_file(r, c, dataset, failed_records(r, c, err.str(), done), *run_s));
    fs::remove(partial_path);
    if (!o.quiet) std::cerr << prefix << " " << r.stem << ": FAILED: " << err.str() << "\n";
  }
  bool ok = false;
  try {
    ok = read_json(result_path).value("status", "") == "ok";
  } catch (const std::exception&) {
  }
  return ok;
}

}  // namespace posebench::bench::detail

#include "datasets_tools/durable.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

namespace posebench::data {
namespace fs = std::filesystem;

namespace {

long env_long(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return 0;
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  return (end && *end == '\0' && n > 0) ? n : 0;
}

// The hooks are set up before main() (static initialisation of this file, which every writer links),
// so the counter lives in a shared anonymous mapping created before any fork(): parent and children
// count the same writes. Without either variable there is no mapping and no cost beyond one branch.
struct Hooks {
  long crash_at = env_long("POSEBENCH_CRASH_AT");
  long fail_at = env_long("POSEBENCH_FAIL_WRITE_AT");
  pid_t root = ::getpid();
  std::atomic<long>* count = nullptr;
  std::atomic<long> local{0};

  Hooks() {
    if (!crash_at && !fail_at) return;
    void* p = ::mmap(nullptr, sizeof(std::atomic<long>), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    count = p == MAP_FAILED ? &local : new (p) std::atomic<long>(0);
  }
  bool active() const { return crash_at || fail_at; }
};

Hooks& hooks() {
  static Hooks h;
  return h;
}
// Force construction at start-up (before main forks anything), not at the first write.
[[maybe_unused]] const bool hooks_ready = (hooks(), true);

enum class Fault { none, crash, fail };

Fault next_write() {
  Hooks& h = hooks();
  if (!h.active()) return Fault::none;
  const long n = h.count->fetch_add(1) + 1;
  if (n == h.crash_at) return Fault::crash;
  if (n == h.fail_at) return Fault::fail;
  return Fault::none;
}

[[noreturn]] void crash_now() {
  // The whole command dies, not only this process: a forked child's death would otherwise be
  // recorded by its parent as a failed run, which is not what a power loss looks like.
  const pid_t root = hooks().root;
  if (root != ::getpid()) ::kill(root, SIGKILL);
  ::kill(::getpid(), SIGKILL);
  ::_exit(137);
}

[[noreturn]] void fail(const std::string& path, const std::string& what, int err) {
  throw DataError(path + ": " + what + ": " + std::strerror(err));
}

// write(2) until done; false with errno set on failure.
bool write_all(int fd, const char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (w == 0) {
      errno = EIO;
      return false;
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

bool parse_pid(const std::string& text, pid_t& pid) {
  if (text.empty() || text.size() > 10) return false;
  for (char c : text)
    if (c < '0' || c > '9') return false;
  pid = static_cast<pid_t>(std::stol(text));
  return pid > 0;
}

}  // namespace

void write_file_atomic(const std::string& path, const std::vector<std::string_view>& chunks) {
  const Fault fault = next_write();
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(path, "cannot create " + tmp, errno);
  auto give_up = [&](const std::string& what, int err) {
    ::close(fd);
    ::unlink(tmp.c_str());
    fail(path, what, err);
  };
  std::size_t total = 0;
  for (auto c : chunks) total += c.size();
  std::size_t budget = fault == Fault::none ? total : total / 2;  // a fault stops half-way
  for (auto c : chunks) {
    const std::size_t n = std::min(budget, c.size());
    if (!write_all(fd, c.data(), n)) give_up("write failed", errno);
    budget -= n;
  }
  if (fault == Fault::crash) {
    ::fsync(fd);
    crash_now();
  }
  if (fault == Fault::fail) give_up("write failed (injected by POSEBENCH_FAIL_WRITE_AT)", ENOSPC);
  if (::fsync(fd) != 0) give_up("fsync failed", errno);
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail(path, "close failed", err);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail(path, "cannot rename " + tmp + " into place", err);
  }
  const fs::path parent = fs::path(path).parent_path();
  sync_folder(parent.empty() ? fs::path(".") : parent);
}

void durable_point(const std::string& what) {
  switch (next_write()) {
    case Fault::crash:
      crash_now();
    case Fault::fail:
      fail(what, "failed (injected by POSEBENCH_FAIL_WRITE_AT)", ENOSPC);
    case Fault::none:
      return;
  }
}

void sync_folder(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

bool process_alive(pid_t pid) {
  if (pid <= 0 || (::kill(pid, 0) != 0 && errno != EPERM)) return false;
  // A killed writer whose parent died too may linger as a zombie until something reaps it (a
  // container's init may never do so): dead for our purposes.
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  const auto paren = text.rfind(')');
  if (paren != std::string::npos && paren + 2 < text.size()) {
    const char state = text[paren + 2];
    if (state == 'Z' || state == 'X') return false;
  }
  return true;
}

namespace {

std::vector<std::string> remove_stale(const fs::path& dir, const std::string* stem) {
  std::vector<std::string> removed;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return removed;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    for (const char* tag : {".tmp-", ".old-"}) {
      const auto at = name.rfind(tag);
      if (at == std::string::npos || at == 0) continue;
      if (stem && name.compare(0, at, *stem) != 0) continue;
      if (stem && at != stem->size()) continue;
      pid_t pid = 0;
      if (!parse_pid(name.substr(at + 5), pid) || process_alive(pid)) continue;
      std::error_code rec;
      fs::remove_all(it->path(), rec);
      if (!rec) removed.push_back(it->path().string());
    }
  }
  return removed;
}

}  // namespace

std::vector<std::string> remove_stale_temporaries(const fs::path& dir, const std::string& stem) {
  return remove_stale(dir, &stem);
}

std::vector<std::string> remove_stale_temporaries(const fs::path& dir) { return remove_stale(dir, nullptr); }

}  // namespace posebench::data

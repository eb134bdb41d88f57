#include "bench/harness/environment.h"

#include <unistd.h>

#include <Eigen/Core>
#include <array>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <string>
#include <thread>

#include "search/simd.h"

namespace posebench::bench {
namespace {

std::string run_command(const std::string& cmd) {
  std::array<char, 256> buf{};
  std::string out;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return "";
  while (fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  pclose(pipe);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

// From the first processor of /proc/cpuinfo, in one read: the model name, and the signature
// "<vendor> family <f> model <m>", the micro-architecture, which a virtual machine's model name
// ("Intel(R) Xeon(R) Processor") often does not tell apart.
struct CpuInfo {
  std::string model = "unknown", signature;
};
CpuInfo cpu_info() {
  std::ifstream in("/proc/cpuinfo");
  std::string line, vendor = "unknown", family = "?", model = "?";
  CpuInfo out;
  auto value = [&] { return line.substr(line.find(':') + 2); };
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) out.model = value();
    else if (line.rfind("vendor_id", 0) == 0) vendor = value();
    else if (line.rfind("cpu family", 0) == 0) family = value();
    else if (line.rfind("model\t", 0) == 0) model = value();
    else if (line.empty() && vendor != "unknown") break;  // the first processor is enough
  }
  out.signature = vendor + " family " + family + " model " + model;
  return out;
}

// Debian package versions are the honest version numbers of the peers we link against.
std::string deb_version(const std::string& package) {
  std::string v = run_command("dpkg-query -W -f='${Version}' " + package + " 2>/dev/null");
  return v.empty() ? "unknown" : v;
}

}  // namespace

nlohmann::json environment_json() {
  static const nlohmann::json env = [] {
    nlohmann::json e;
    const CpuInfo cpu = cpu_info();
    e["cpu_model"] = cpu.model;
    e["cpu_signature"] = cpu.signature;
    e["cores"] = std::thread::hardware_concurrency();
    e["compiler"] = POSEBENCH_CXX_COMPILER;
    e["build_type"] = POSEBENCH_BUILD_TYPE;
    e["native_tuned"] = static_cast<bool>(POSEBENCH_NATIVE_TUNED);
    e["sanitized"] = static_cast<bool>(POSEBENCH_SANITIZED);
    const std::string src = POSEBENCH_SOURCE_DIR;
    e["git_commit"] = run_command("git -C '" + src + "' rev-parse HEAD 2>/dev/null");
    e["git_dirty"] = !run_command("git -C '" + src + "' status --porcelain --untracked-files=no 2>/dev/null").empty();
    e["libraries"] = {
        {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                      std::to_string(EIGEN_MINOR_VERSION)},
        {"flann", deb_version("libflann-dev")},   {"nanoflann", deb_version("libnanoflann-dev")},
        {"ann", deb_version("libann-dev")},       {"faiss", deb_version("libfaiss-dev")},
        {"hnswlib", deb_version("libhnswlib-dev")}, {"ode", deb_version("libode-dev")},
        {"openblas", deb_version("libopenblas-dev")}};
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    e["hostname"] = host;
    const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
    char stamp[32];
    std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
    e["started_utc"] = stamp;
    return e;
  }();
  // Read on every call, not cached with the rest: tests and benchmarks may switch the path.
  nlohmann::json e = env;
  e["simd"] = search::simd::name(search::simd::level());
  e["simd_supported"] = nlohmann::json::array();
  for (const auto level : search::simd::supported_levels()) e["simd_supported"].push_back(search::simd::name(level));
  return e;
}

std::string first_difference(const nlohmann::json& a, const nlohmann::json& b,
                             const std::function<bool(const std::string&)>& ignored) {
  const nlohmann::json none;
  for (const nlohmann::json* side : {&a, &b}) {
    if (!side->is_object()) continue;
    for (const auto& [k, v] : side->items()) {
      if (ignored && ignored(k)) continue;
      const nlohmann::json& va = a.is_object() && a.contains(k) ? a[k] : none;
      const nlohmann::json& vb = b.is_object() && b.contains(k) ? b[k] : none;
      if (va != vb) return k + ": " + va.dump() + " vs " + vb.dump();
    }
  }
  return "";
}

std::string environment_conflict(const nlohmann::json& a, const nlohmann::json& b, bool allow_mixed_hardware) {
  return first_difference(a, b, [&](const std::string& k) {
    return k == "hostname" || k == "started_utc" || (allow_mixed_hardware && (k == "cpu_model" || k == "cores"));
  });
}

}  // namespace posebench::bench

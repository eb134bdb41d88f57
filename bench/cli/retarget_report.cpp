// `posebench data retarget-report NAME`: how faithfully every clip of a dataset retargets onto the DeepMimic
// character (datasets_tools/retarget.h), against the targets of the retargeting issue: root-aligned joint
// positions (both normalised to the character's bone lengths) within a median of 3 cm and a 95th percentile
// of 8 cm; at most 1% of frames clamped by more than 0.1 rad; per clip, the ankles' horizontal slip while
// planted at most the source's + 1 cm per frame. A clip that cannot be read or retargeted is reported and
// skipped; the figures cover the rest.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>

#include "bench/cli/command.h"
#include "bench/harness/metrics.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/features.h"
#include "datasets_tools/retarget.h"
#include "search/brute.h"

namespace fs = std::filesystem;
namespace pd = posebench::data;

// Named, not anonymous: the CLI is a unity build, and another file of its batch may hold a quantile().
namespace retarget_report_detail {

struct RetargetReportArgs {
  std::string name;
  double rate_hz = 30;
  int max_clips = 0;
  std::string json_out;
};

struct ClipFigures {
  std::string path, error;
  std::vector<double> errors;
  int frames = 0, clamped = 0;
  double max_clamp = 0, source_slip = 0, retarget_slip = 0, max_turn = 0;
  int popping = 0;
  std::string worst_joint, family;
  std::map<std::string, int> clamped_by_joint;
};

// q in [0, 1], numpy's interpolation (metrics.h); these lists are never empty where it is asked.
double quantile(std::vector<double> v, double q) { return posebench::bench::percentile(std::move(v), 100 * q); }

void retarget_report(const RetargetReportArgs& a) {
  const std::string data_dir = pd::resolve_data_dir(posebench::cli::global_options().data_dir);
  const bool quiet = posebench::cli::global_options().quiet;
  pd::DatabaseSpec spec;
  spec.name = a.name;
  spec.rate_hz = a.rate_hz;
  pd::Progress progress;
  if (!quiet) progress = [](const std::string& line) { std::cerr << "  " << line << "\n"; };
  // The database's manifest lists the clips and how each is read (family, joint map, lead-in).
  const std::string db = pd::ensure_database(spec, data_dir, posebench::search::exact_knn, progress);
  const pd::PoseDatabase base = pd::load_database(db, false);
  const pd::deepmimic::Character character =
      pd::deepmimic::read_character(pd::deepmimic::character_path((fs::path(data_dir) / "deepmimic").string()));
  std::vector<std::string> clips;
  std::map<std::string, std::string> family_of;
  int deepmimic = 0;
  for (const auto& s : base.manifest.at("sources")) {
    if (s.value("family", "") == "deepmimic") {
      ++deepmimic;  // already the character's own motion
      continue;
    }
    clips.push_back(s.at("path").get<std::string>());
    family_of[clips.back()] = s.value("family", "?");
  }
  if (a.max_clips > 0 && static_cast<int>(clips.size()) > a.max_clips) {
    std::vector<std::string> spread;
    for (int i = 0; i < a.max_clips; ++i) spread.push_back(clips[i * clips.size() / static_cast<std::size_t>(a.max_clips)]);
    clips = std::move(spread);
  }
  if (clips.empty())
    throw std::runtime_error("retarget-report " + a.name + ": no BVH clip to retarget (" + std::to_string(deepmimic) +
                             " DeepMimic motions are the character's own)");
  std::vector<ClipFigures> out(clips.size());
  int done = 0;
#pragma omp parallel for schedule(dynamic, 4)
  for (std::size_t i = 0; i < clips.size(); ++i) {
    ClipFigures& c = out[i];
    c.path = clips[i];
    c.family = family_of.at(clips[i]);
    try {
      const pd::PoseTrack track = pd::source_clip_track(base.manifest, clips[i], a.rate_hz);
      const pd::Retargeted r = pd::retarget_to_character(track, character, clips[i]);
      const pd::RetargetAccuracy acc = pd::retarget_accuracy(track, r);
      c.errors = acc.errors_m;
      c.frames = r.stats.frames;
      c.clamped = r.stats.frames_clamped;
      c.max_clamp = r.stats.max_clamp_rad;
      c.worst_joint = r.stats.worst_joint;
      c.clamped_by_joint = r.stats.clamped_by_joint;
      c.popping = r.stats.frames_popping;
      c.max_turn = r.stats.max_turn_rad_per_s;
      c.source_slip = acc.source_slip_m;
      c.retarget_slip = acc.retarget_slip_m;
    } catch (const std::exception& e) {
      c.error = e.what();
    }
#pragma omp critical
    {
      ++done;
      if (!quiet && (done % 250 == 0 || done == static_cast<int>(clips.size())))
        std::cerr << "  retargeted " << done << "/" << clips.size() << " clips\n";
    }
  }
  std::vector<double> errors;
  long long frames = 0, clamped = 0, popping = 0;
  double max_turn = 0;
  int failed = 0, slip_over = 0;
  double max_clamp = 0;
  std::string worst;
  std::vector<double> slip_src, slip_ret;
  std::map<std::string, std::vector<double>> by_family, by_joint;
  std::map<std::string, int> clamps;
  for (const auto& c : out) {
    if (!c.error.empty()) {
      ++failed;
      std::fprintf(stderr, "  skipped %s: %s\n", c.path.c_str(), c.error.c_str());
      continue;
    }
    errors.insert(errors.end(), c.errors.begin(), c.errors.end());
    auto& fam = by_family[c.family];
    fam.insert(fam.end(), c.errors.begin(), c.errors.end());
    for (std::size_t e = 0; e < c.errors.size(); ++e)  // 15 per frame, canonical joints 1..15 in order
      by_joint[std::string(pd::canonical_joint_names()[1 + e % 15])].push_back(c.errors[e]);
    for (const auto& [joint, n] : c.clamped_by_joint) clamps[joint] += n;
    frames += c.frames;
    clamped += c.clamped;
    popping += c.popping;
    max_turn = std::max(max_turn, c.max_turn);
    if (c.max_clamp > max_clamp) {
      max_clamp = c.max_clamp;
      worst = c.worst_joint + " in " + c.path;
    }
    slip_src.push_back(c.source_slip);
    slip_ret.push_back(c.retarget_slip);
    slip_over += c.retarget_slip > c.source_slip + 0.01;
  }
  const int ok = static_cast<int>(clips.size()) - failed;
  if (ok == 0) throw std::runtime_error("retarget-report " + a.name + ": no clip could be retargeted");
  const double med = quantile(errors, 0.5), p95 = quantile(errors, 0.95);
  const double clamp_pct = 100.0 * static_cast<double>(clamped) / static_cast<double>(std::max<long long>(1, frames));
  const auto verdict = [](bool met) { return met ? "met" : "MISSED"; };
  std::printf("retarget report: %s at %g Hz onto the DeepMimic humanoid, %d clips (%d skipped), %lld frames\n",
              a.name.c_str(), a.rate_hz, ok, failed, frames);
  std::printf("  joint position error (root-aligned, both at the character's bone lengths): median %.2f cm, "
              "p95 %.2f cm (targets 3 and 8: %s, %s)\n",
              100 * med, 100 * p95, verdict(med <= 0.03), verdict(p95 <= 0.08));
  std::printf("  frames with a limit clamp over 0.1 rad: %.2f%% (target <= 1%%: %s); largest clamp %.3f rad (%s)\n",
              clamp_pct, verdict(clamp_pct <= 1.0), max_clamp, worst.c_str());
  std::printf("  frames where a joint turns faster than %.0f rad/s: %.2f%% (fastest %.1f rad/s; the source's own fast "
              "motions count too)\n",
              pd::kPopRadPerS, 100.0 * static_cast<double>(popping) / static_cast<double>(std::max<long long>(1, frames)),
              max_turn);
  std::printf("  planted-ankle slip per frame, median over clips: source %.2f cm, retargeted %.2f cm; clips over the "
              "source's + 1 cm: %d of %d (target 0: %s)\n",
              100 * quantile(slip_src, 0.5), 100 * quantile(slip_ret, 0.5), slip_over, ok, verdict(slip_over == 0));
  for (const auto& [fam, e] : by_family)
    std::printf("  %-10s median %.2f cm, p95 %.2f cm\n", fam.c_str(), 100 * quantile(e, 0.5), 100 * quantile(e, 0.95));
  std::printf("  per joint (median / p95 cm):");
  for (const auto& [joint, e] : by_joint) std::printf(" %s %.1f/%.1f", joint.c_str(), 100 * quantile(e, 0.5), 100 * quantile(e, 0.95));
  std::printf("\n  frames clamped over 0.1 rad, per joint:");
  for (const auto& [joint, n] : clamps) std::printf(" %s %d", joint.c_str(), n);
  std::printf("\n");
  if (!a.json_out.empty()) {
    nlohmann::json j = {{"dataset", a.name}, {"rate_hz", a.rate_hz}, {"clips", ok}, {"skipped", failed},
                        {"frames", frames}, {"error_median_m", med}, {"error_p95_m", p95},
                        {"frames_clamped_fraction", clamp_pct / 100}, {"max_clamp_rad", max_clamp},
                        {"frames_popping_fraction", static_cast<double>(popping) / static_cast<double>(std::max<long long>(1, frames))},
                        {"max_turn_rad_per_s", max_turn},
                        {"max_clamp_where", worst}, {"clips_slip_over_source_plus_1cm", slip_over},
                        {"slip_source_median_m", quantile(slip_src, 0.5)},
                        {"slip_retarget_median_m", quantile(slip_ret, 0.5)}, {"database", db}};
    std::ofstream f(a.json_out);
    if (!(f << j.dump(2) << "\n")) throw std::runtime_error("retarget-report: cannot write " + a.json_out);
  }
}

}  // namespace retarget_report_detail

POSEBENCH_REGISTER_COMMAND(13, [](CLI::App& app) {
  CLI::App* data = &posebench::cli::data_command(app);
  auto args = std::make_shared<retarget_report_detail::RetargetReportArgs>();
  auto* c = data->add_subcommand(
      "retarget-report",
      "Retarget every BVH clip of a dataset onto the DeepMimic humanoid (rotations: rest-pose alignment, spine and\n"
      "collars into the chest, hinges projected, joint limits) and print how close it stays to the source: joint\n"
      "position error (median, p95), frames clamped by the limits, planted-ankle slip against the source's.\n"
      "Example: posebench data retarget-report cmu");
  c->add_option("name", args->name, "dataset: cmu, bandai, tiny (its BVH clips; DeepMimic motions need none)")->required();
  c->add_option("--rate", args->rate_hz, "frame rate the clips are resampled to, Hz")->capture_default_str()->check(CLI::PositiveNumber);
  c->add_option("--max-clips", args->max_clips, "at most this many clips, spread evenly (0: all)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  c->add_option("--json", args->json_out, "also write the figures to this JSON file");
  c->callback([args] { retarget_report_detail::retarget_report(*args); });
});

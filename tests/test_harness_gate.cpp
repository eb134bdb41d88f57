// The CI gate passes on an undoctored result folder and fails, naming the metric, on doctored copies:
// a slower method (speed-up over brute down > 35%), lower recall, higher distance ratio, a broken bbd
// guarantee, a failed or missing run. Goes through files, as `posebench gate` does.
#include <gtest/gtest.h>

#include <filesystem>

#include "bench/harness/gate.h"
#include "bench/harness/results.h"

namespace fs = std::filesystem;
namespace pb = posebench::bench;
using nlohmann::json;

namespace {

json record(const std::string& method, const std::string& spec, double qps, double recall, double ratio) {
  return {{"dataset", "cmu"}, {"query_set", "heldout"}, {"method", method}, {"spec", spec}, {"status", "ok"},
          {"qps", qps}, {"recall_at_k", recall}, {"mean_dist_ratio", ratio}, {"k", 10}};
}

json run_file(json records) {
  return {{"schema_version", 1}, {"kind", "search-run"}, {"complete", true}, {"records", std::move(records)}};
}

class HarnessGate : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("posebench_harness_gate_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    write("good", original());
    baseline_ = pb::make_baseline(pb::load_records((dir_ / "good").string()), pb::GateTolerances{});
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::vector<json> original() {
    json bbd = record("bbd", "bbd(eps=0.2,leaf=8)", 4000, 0.97, 1.01);
    bbd["bbd_guarantee_held"] = true;
    return {run_file({record("brute", "brute", 1000, 1.0, 1.0)}),
            run_file({record("kdtree", "kdtree(leaf=8)", 8000, 1.0, 1.0)}), run_file({bbd})};
  }
  void write(const std::string& name, const std::vector<json>& files) {
    for (std::size_t i = 0; i < files.size(); ++i)
      pb::write_json_atomic((dir_ / name / "runs" / ("run" + std::to_string(i) + ".json")).string(), files[i]);
  }
  pb::GateResult gate(const std::string& name) {
    return pb::compare_with_baseline(baseline_, pb::load_records((dir_ / name).string()));
  }
  static bool regressed(const pb::GateResult& r, const std::string& metric) {
    for (const auto& row : r.rows)
      if (row.metric == metric && !row.ok) return true;
    return false;
  }
  fs::path dir_;
  json baseline_;
};

}  // namespace

TEST_F(HarnessGate, BaselineHoldsSpeedupsAndTolerances) {
  ASSERT_EQ(baseline_["entries"].size(), 3u);
  EXPECT_DOUBLE_EQ(baseline_["entries"][1]["speedup_vs_brute"].get<double>(), 8.0);
  EXPECT_DOUBLE_EQ(baseline_["tolerances"]["speedup_rel_drop"].get<double>(), 0.35);
}

TEST_F(HarnessGate, PassesOnTheUndoctoredResults) {
  const pb::GateResult r = gate("good");
  EXPECT_TRUE(r.passed()) << pb::format_gate_table(r);
  const std::string table = pb::format_gate_table(r);
  EXPECT_NE(table.find("gate PASSED"), std::string::npos);
  // Aligned columns: the entry column is as wide as the longest entry.
  EXPECT_NE(table.find("cmu/heldout kdtree(leaf=8)       speedup_vs_brute  8.00x"), std::string::npos) << table;
}

TEST_F(HarnessGate, MachineSpeedCancelsOut) {
  // Everything twice as slow (a loaded machine): speed-ups unchanged, the gate passes.
  auto files = original();
  for (auto& f : files) f["records"][0]["qps"] = f["records"][0]["qps"].get<double>() / 2;
  write("slow", files);
  EXPECT_TRUE(gate("slow").passed());
}

TEST_F(HarnessGate, FailsOnDoctoredResults) {
  auto files = original();
  files[1]["records"][0]["qps"] = 8000 * 0.6;  // speed-up 8x -> 4.8x: a 40% drop, over the 35% allowed
  write("slower", files);
  pb::GateResult r = gate("slower");
  EXPECT_FALSE(r.passed());
  EXPECT_TRUE(regressed(r, "speedup_vs_brute"));
  EXPECT_NE(pb::format_gate_table(r).find("REGRESSED"), std::string::npos);

  files = original();
  files[1]["records"][0]["qps"] = 8000 * 0.7;  // a 30% drop is within tolerance
  write("bit-slower", files);
  EXPECT_TRUE(gate("bit-slower").passed());

  files = original();
  files[2]["records"][0]["recall_at_k"] = 0.95;  // -0.02 > 0.01
  write("recall", files);
  r = gate("recall");
  EXPECT_TRUE(regressed(r, "recall_at_k"));
  EXPECT_EQ(r.regressions, 1);

  files = original();
  files[2]["records"][0]["mean_dist_ratio"] = 1.03;
  write("ratio", files);
  EXPECT_TRUE(regressed(gate("ratio"), "mean_dist_ratio"));

  files = original();
  files[2]["records"][0]["bbd_guarantee_held"] = false;
  write("guarantee", files);
  EXPECT_TRUE(regressed(gate("guarantee"), "guarantee"));

  files = original();  // today's field name, against a baseline made from the older one
  files[2]["records"][0].erase("bbd_guarantee_held");
  files[2]["records"][0]["guarantee_held"] = false;
  write("guarantee-new", files);
  EXPECT_TRUE(regressed(gate("guarantee-new"), "guarantee"));

  files = original();
  files[1]["records"][0]["status"] = "failed";
  write("failed", files);
  EXPECT_TRUE(regressed(gate("failed"), "status"));

  files = original();
  files.pop_back();  // the bbd run is missing
  write("missing", files);
  EXPECT_TRUE(regressed(gate("missing"), "status"));

  files = original();
  files[0]["records"][0]["qps"] = 2000;  // brute got 2x faster: every speed-up halves
  write("brute-faster", files);
  EXPECT_TRUE(regressed(gate("brute-faster"), "speedup_vs_brute"));
}

TEST_F(HarnessGate, NewResultsAreListedNotFailed) {
  auto files = original();
  files.push_back(run_file({record("lsh", "lsh(bits=12)", 20000, 0.9, 1.05)}));
  write("more", files);
  const pb::GateResult r = gate("more");
  EXPECT_TRUE(r.passed());
  EXPECT_NE(pb::format_gate_table(r).find("not in baseline"), std::string::npos);
}

TEST_F(HarnessGate, RejectsOtherSchemaVersions) {
  auto files = original();
  files[0]["schema_version"] = 2;
  write("v2", files);
  EXPECT_THROW(pb::load_records((dir_ / "v2").string()), std::runtime_error);
}

TEST_F(HarnessGate, InterleavedSpeedupIsPreferredAndNeverMixedWithSeparateTiming) {
  // A record's interleaved speed-up (brute timed beside it) is the gated figure when present ...
  auto files = original();
  files[1]["records"][0]["speedup_vs_brute_interleaved"] = 6.0;
  write("iv", files);
  const json fig = pb::gate_figures(pb::load_records((dir_ / "iv").string()));
  EXPECT_DOUBLE_EQ(fig[1]["speedup_vs_brute"].get<double>(), 6.0);
  EXPECT_EQ(fig[1]["speedup_timing"], "interleaved");
  EXPECT_EQ(fig[0]["speedup_timing"], "separate");
  // ... and a baseline timed separately is not compared with it: that would hide or invent a change.
  const pb::GateResult r = gate("iv");
  EXPECT_TRUE(regressed(r, "speedup_vs_brute"));
  EXPECT_EQ(r.regressions, 1) << pb::format_gate_table(r);
  EXPECT_NE(pb::format_gate_table(r).find("regressed:\n  cmu/heldout kdtree(leaf=8)  speedup_vs_brute"), std::string::npos)
      << pb::format_gate_table(r);
}

TEST_F(HarnessGate, ACpuNotInTheBaselineWidensOurToleranceAndShowsPeers) {
  json b = baseline_;
  b["environments"] = json::array({{{"cpu_signature", "GenuineIntel family 6 model 143"}, {"simd", "avx512"}}});
  auto files = original();
  files.push_back(run_file({record("nanoflann", "nanoflann", 4000, 1.0, 1.0)}));
  files.back()["records"][0]["library"] = "nanoflann";
  write("peer", files);
  b = pb::merge_baselines(b, pb::make_baseline(pb::load_records((dir_ / "peer").string()), pb::GateTolerances{},
                                               {{"cpu_signature", "GenuineIntel family 6 model 143"}, {"simd", "avx512"}}));
  ASSERT_EQ(b["environments"].size(), 1u);  // the same machine kind once, its newest recording
  EXPECT_TRUE(pb::machine_in_baseline(b, {{"cpu_signature", "GenuineIntel family 6 model 143"}, {"simd", "avx512"}}));
  EXPECT_FALSE(pb::machine_in_baseline(b, {{"cpu_signature", "GenuineIntel family 6 model 143"}, {"simd", "avx2"}}));

  files[1]["records"][0]["qps"] = 8000 * 0.55;  // our kdtree 45% slower
  files[3]["records"][0]["qps"] = 4000 * 0.3;   // the peer 70% slower
  write("peer-slow", files);
  const auto recs = pb::load_records((dir_ / "peer-slow").string());
  const json amd = {{"cpu_signature", "AuthenticAMD family 25 model 17"}, {"simd", "avx512"}};
  // On the recorded CPU both are regressions.
  EXPECT_EQ(pb::compare_with_baseline(b, recs, {{"cpu_signature", "GenuineIntel family 6 model 143"}, {"simd", "avx512"}})
                .regressions, 2);
  // On another CPU: kdtree within the wider 50%, the peer shown but not gated, and the table says why.
  pb::GateResult other = pb::compare_with_baseline(b, recs, amd);
  EXPECT_TRUE(other.passed()) << pb::format_gate_table(other);
  EXPECT_NE(other.note.find("AuthenticAMD family 25 model 17"), std::string::npos);
  EXPECT_NE(pb::format_gate_table(other).find("shown"), std::string::npos);
  files[1]["records"][0]["qps"] = 8000 * 0.45;  // 55% slower: over even the wider tolerance
  write("slower-other", files);
  EXPECT_EQ(pb::compare_with_baseline(b, pb::load_records((dir_ / "slower-other").string()), amd).regressions, 1);
}

TEST_F(HarnessGate, MergingKeepsTheWeakerFigures) {
  auto files = original();
  files[1]["records"][0]["qps"] = 6000;         // speed-up 6 (was 8)
  files[2]["records"][0]["recall_at_k"] = 0.99;  // higher than 0.97
  files[2]["records"][0]["mean_dist_ratio"] = 1.02;
  write("other-machine", files);
  const json m = pb::merge_baselines(baseline_, pb::make_baseline(pb::load_records((dir_ / "other-machine").string()),
                                                                  pb::GateTolerances{}, {{"cpu_signature", "B"}, {"simd", "avx2"}}));
  EXPECT_DOUBLE_EQ(m["entries"][1]["speedup_vs_brute"].get<double>(), 6.0);
  EXPECT_DOUBLE_EQ(m["entries"][2]["recall_at_k"].get<double>(), 0.97);
  EXPECT_DOUBLE_EQ(m["entries"][2]["mean_dist_ratio"].get<double>(), 1.02);
  EXPECT_EQ(m["environments"].size(), 2u);
}

// A baseline entry whose speed-up no recorded machine has measured (null) gates accuracy, shows speed,
// and the next merge from a machine that measured it fills the figure in.
TEST_F(HarnessGate, AnUnrecordedSpeedupIsShownThenFilledByAMerge) {
  json b = baseline_;
  b["entries"][1]["speedup_vs_brute"] = nullptr;  // kdtree
  auto files = original();
  files[1]["records"][0]["qps"] = 100;  // speed-up 0.1 instead of 8: not gated
  write("slow", files);
  pb::GateResult r = pb::compare_with_baseline(b, pb::load_records((dir_ / "slow").string()));
  EXPECT_TRUE(r.passed()) << pb::format_gate_table(r);
  EXPECT_NE(pb::format_gate_table(r).find("not recorded"), std::string::npos);
  files[1]["records"][0]["recall_at_k"] = 0.5;  // accuracy still gated
  write("inexact", files);
  r = pb::compare_with_baseline(b, pb::load_records((dir_ / "inexact").string()));
  EXPECT_TRUE(regressed(r, "recall_at_k"));
  const json m = pb::merge_baselines(b, baseline_);
  EXPECT_DOUBLE_EQ(m["entries"][1]["speedup_vs_brute"].get<double>(), 8.0);
}

TEST(HarnessGateBaseline, CommittedBaselinePassesItsOwnFiguresAndFailsDoctoredOnes) {
  // Result files rebuilt from the committed baseline's figures (brute at 1000 CPU-qps, every other entry
  // at speed-up x 1000) pass; halving one method's speed fails the gate on that entry's speed-up.
  const json b = pb::read_json(std::string(POSEBENCH_SOURCE_DIR) + "/bench/baselines/gate.json");
  const fs::path dir = fs::temp_directory_path() / ("posebench_harness_gate_real_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto write = [&](const std::string& name, const std::string& doctor_entry) {
    json records = json::array();
    for (const auto& e : b["entries"]) {
      // An entry without a recorded speed-up (null) is gated on accuracy only: any speed passes.
      const double speedup = e["method"] == "brute" || e["speedup_vs_brute"].is_null() ? 1.0 : e["speedup_vs_brute"].get<double>();
      json r = {{"dataset", e["dataset"]}, {"query_set", e["query_set"]}, {"method", e["method"]},
                {"spec", e["spec"]}, {"status", "ok"}, {"recall_at_k", e["recall_at_k"]},
                {"mean_dist_ratio", e["mean_dist_ratio"]}, {"qps_cpu", 1000.0 * speedup}, {"qps", 1.0}};
      // The entry name is the config spec plus the query point: give the record exactly that.
      r["config_spec"] = e["entry"];
      r["query_label"] = "default";
      for (const char* held : {"guarantee_held", "bbd_guarantee_held"})
        if (e.contains(held)) r[held] = e[held];
      if (e["entry"] == doctor_entry && e["query_set"] == "heldout") r["qps_cpu"] = 1000.0 * speedup * 0.5;
      if (e.value("speedup_timing", "separate") == "interleaved") r["speedup_vs_brute_interleaved"] = r["qps_cpu"].get<double>() / 1000.0;
      if (e.contains("library")) r["library"] = e["library"];
      records.push_back(r);
    }
    pb::write_json_atomic((dir / name / "runs" / "all.json").string(),
                          {{"schema_version", 1}, {"kind", "search-run"}, {"records", records}});
  };
  write("same", "");
  const pb::GateResult same = pb::compare_with_baseline(b, pb::load_records((dir / "same").string()));
  EXPECT_TRUE(same.passed()) << pb::format_gate_table(same);
  write("doctored", "kdtree");
  const pb::GateResult doctored = pb::compare_with_baseline(b, pb::load_records((dir / "doctored").string()));
  EXPECT_EQ(doctored.regressions, 1) << pb::format_gate_table(doctored);
  for (const auto& row : doctored.rows)
    if (!row.ok) {
      EXPECT_EQ(row.metric, "speedup_vs_brute");
      EXPECT_NE(row.entry.find("heldout kdtree"), std::string::npos);
    }
  fs::remove_all(dir);
}

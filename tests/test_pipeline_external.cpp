// The external-force budget (bench/pipeline/external.h): whatever the springs ask for, the force that
// reaches the body is within budget × body weight per step, shared by every source in that step; a zero
// budget applies nothing; the tally adds up what was applied.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "bench/pipeline/external.h"
#include "bench/pipeline/playback.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/deepmimic.h"

using namespace posebench;
using namespace posebench::pipeline;
namespace dm = posebench::data::deepmimic;
using Eigen::Vector3d;

namespace {

const dm::Character& character() {
  static const dm::Character c =
      dm::read_character(data::resolve_data_dir() + "/tiny/deepmimic/character_humanoid3d.txt");
  return c;
}

// The rest pose 5 m up in the air (no contact), at rest.
std::vector<LinkState> airborne(const Ragdoll& r) {
  data::Skeleton sk = character().skeleton();
  LocalPose lp;
  lp.rotation.assign(sk.size(), Eigen::Quaterniond::Identity());
  lp.root_position = Vector3d(0, 5, 0);
  return r.states_from_poses(forward_kinematics(sk, lp), nullptr, nullptr, 0.0);
}

Vector3d momentum(const Ragdoll& r) {
  Vector3d p = Vector3d::Zero();
  const auto s = r.link_states();
  for (int l = 0; l < r.link_count(); ++l) p += r.link_mass(l) * s[static_cast<std::size_t>(l)].linear_velocity;
  return p;
}

// Every link's target `offset` away, with gains that ask for far more than any budget.
std::vector<LinkState> far_target(const std::vector<LinkState>& now, const Vector3d& offset) {
  std::vector<LinkState> t = now;
  for (auto& s : t) s.position += offset;
  return t;
}

// The external force the body actually received over one step: Δp / dt − m g (no contact, joints internal).
Vector3d applied_force(Ragdoll& r, double budget_bw, int sources, ExternalTally& tally) {
  const double dt = r.options().time_step, weight = r.total_mass() * std::abs(r.options().gravity);
  ExternalForces ext(budget_bw, weight, dt);
  const DockingGains huge{1e5, 1e3};
  const Vector3d p0 = momentum(r);
  ext.next_step();
  for (int k = 0; k < sources; ++k) ext.dock(r, far_target(r.link_states(), Vector3d(10, 3, -4)), huge, tally);
  r.step();
  return (momentum(r) - p0) / dt - r.total_mass() * Vector3d(0, r.options().gravity, 0);
}

}  // namespace

TEST(PipelineExternal, TheBudgetCapsWhatReachesTheBodyWhateverTheSpringsAskFor) {
  for (double budget : {0.05, 0.1, 0.5, 1.0})
    for (int sources : {1, 3}) {  // several sources in one step share one budget
      Ragdoll r(character(), {});
      r.set_link_states(airborne(r));
      const double weight = r.total_mass() * std::abs(r.options().gravity);
      ExternalTally tally;
      const Vector3d f = applied_force(r, budget, sources, tally);
      EXPECT_LE(f.norm(), budget * weight * 1.02) << "budget " << budget << ", sources " << sources;
      EXPECT_GT(f.norm(), 0.5 * budget * weight);  // the springs pull hard enough to use most of it
      EXPECT_LE(tally.peak_n, budget * weight * (1 + 1e-9));
      EXPECT_NEAR(tally.peak_n, budget * weight, 1e-6 * weight);  // spent in full by the first source
      // The tally's impulse is what was applied: ΣF dt.
      EXPECT_NEAR((tally.impulse / r.options().time_step - f).norm(), 0.0, 0.02 * budget * weight);
    }
}

TEST(PipelineExternal, AZeroBudgetAppliesNothing) {
  Ragdoll a(character(), {}), b(character(), {});
  a.set_link_states(airborne(a));
  b.set_link_states(airborne(b));
  ExternalTally tally;
  const Vector3d f = applied_force(a, 0.0, 1, tally);
  b.step();
  EXPECT_LT(f.norm(), 1e-6 * a.total_mass() * 9.81);
  EXPECT_EQ(tally.peak_n, 0.0);
  EXPECT_EQ(tally.work_j, 0.0);
  const auto sa = a.link_states(), sb = b.link_states();
  for (std::size_t l = 0; l < sa.size(); ++l) EXPECT_EQ(sa[l].position, sb[l].position);
}

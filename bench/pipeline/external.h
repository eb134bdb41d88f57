// The one budget for external forces: every force on the ragdoll that is not a joint torque, a contact
// or gravity (today the root assistance while tracking and the settle's docking springs; anything added
// later) goes through ExternalForces, which caps Σ|F| over links at budget × body weight in every
// simulation step and keeps the tally the records report. The seed's talk allows such "hand of god"
// help (external balancing forces, Zordan's docking) as long as the benchmark says how much it used.
// Units: N, N·s, J, s; body weight = total mass × |gravity|.
// Threads: one per simulated ragdoll.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "bench/pipeline/controllers.h"
#include "bench/pipeline/ragdoll.h"

namespace posebench::pipeline {

/// What the external forces added up to over a phase (sums over steps of dt).
struct ExternalTally {
  double peak_n = 0;                             ///< largest Σ|F| in one step
  Eigen::Vector3d impulse = Eigen::Vector3d::Zero();  ///< ∫ΣF dt (world, N·s)
  double work_j = 0;                             ///< ∫|ΣF·v| dt
  double assist_peak_n = 0;                      ///< largest Σ|F| of the root assistance alone
};

class ExternalForces {
 public:
  /// `budget_bw`: the cap as a multiple of body weight (>= 0; 0: no external force at all).
  ExternalForces(double budget_bw, double weight_n, double dt) : limit_n_(budget_bw * weight_n), dt_(dt) {}
  /// Call once per simulation step, before the step's forces: the budget is per step.
  void next_step() { spent_n_ = 0; }
  /// Docking springs (apply_docking) toward `target`, scaled to what is left of this step's budget;
  /// tallied into `tally`. Returns Σ|F| applied (N).
  double dock(Ragdoll& r, const std::vector<LinkState>& target, const DockingGains& gains, ExternalTally& tally,
              bool is_assist = false);
  double limit_n() const { return limit_n_; }

 private:
  double limit_n_ = 0, dt_ = 0, spent_n_ = 0;
};

}  // namespace posebench::pipeline

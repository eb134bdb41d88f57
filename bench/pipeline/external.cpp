#include "bench/pipeline/external.h"

#include <algorithm>
#include <cmath>

namespace posebench::pipeline {

double ExternalForces::dock(Ragdoll& r, const std::vector<LinkState>& target, const DockingGains& gains,
                            ExternalTally& tally, bool is_assist) {
  const double left = limit_n_ - spent_n_;
  // apply_docking reads a cap <= 0 as "no cap", so an exhausted (or zero) budget applies nothing here.
  if (!(left > 0)) return 0.0;
  double power = 0;
  Eigen::Vector3d net = Eigen::Vector3d::Zero();
  const double f = apply_docking(r, target, gains, left, &power, &net);
  spent_n_ += f;
  tally.peak_n = std::max(tally.peak_n, spent_n_);
  if (is_assist) tally.assist_peak_n = std::max(tally.assist_peak_n, f);
  tally.impulse += net * dt_;
  tally.work_j += std::abs(power) * dt_;
  return f;
}

}  // namespace posebench::pipeline

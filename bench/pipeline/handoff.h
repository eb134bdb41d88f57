// From the impact to the hand-off: the part of a transition every method shares.
//
// One scenario: play DeepMimic clip C to the impact time, place the ragdoll on that frame with its
// velocities (central differences), apply an impulse (body, horizontal direction relative to the
// character's facing, magnitude N·s) over one step, then simulate: tracking the clip (PD, lowered
// gains) with standing balance while the feet support the body; the fall controller once balance is
// lost. While simulating, the pose is searched exactly (brute force over the searched rows) at
// handoff_search_hz; the hand-off happens at the first such search, at least handoff_min_time after the
// impact, whose exact match distance is <= handoff_dist ("return as soon as possible"), else at the old
// requests: reaction_time after impact if still balanced, once a fall has come to rest, or at
// max_fall_time. The searches are brute's (HandoffSearch's default), and that moment and state are
// then shared by every method, or the method under test's, with its latency charged in frames.
// Determinism: the simulation reads no clock (only Handoff::cpu_s does).
// Threads: not thread-safe (the context's clip cache).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "bench/pipeline/transition_context.h"

namespace posebench::pipeline {

/// Who answers the hand-off searches, and how late. `distance` gives the distance (feature units) from
/// a query to the frame the searcher returns (NaN: no answer); an answer arrives `delay_frames` trace
/// frames after it is asked, the simulation running on meanwhile, and a searcher has one search in
/// flight at a time (the 30 Hz searches that fall while one is out are skipped). The hand-off
/// request (reaction time, rest, time cap) is a search too: the hand-off takes the state its answer
/// arrives at. Empty `distance`: brute force (exact_best), on time.
struct HandoffSearch {
  std::function<double(const std::vector<float>&)> distance;
  int delay_frames = 0;
};

/// Simulates `s` from its impact to the hand-off, its searches answered by `search`. A simulation
/// that blows up comes back with Handoff::failure set (every method then records that failure); a
/// bad scenario (unknown body) throws.
Handoff simulate_to_handoff(const TransitionContext& ctx, const Scenario& s, const HandoffSearch& search = {});
/// Handoff from an exact mocap state (no impulse, no simulation): the "no impact" check.
Handoff handoff_from_mocap(const TransitionContext& ctx, const std::string& clip, double time);

}  // namespace posebench::pipeline

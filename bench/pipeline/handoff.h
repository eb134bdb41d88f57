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
// max_fall_time. That moment and state are decided once per scenario and shared by every method.
// Determinism: the simulation reads no clock (only Handoff::cpu_s does).
// Threads: not thread-safe (the context's clip cache).
#pragma once

#include <string>

#include "bench/pipeline/transition_context.h"

namespace posebench::pipeline {

/// Simulates `s` from its impact to the hand-off. A simulation that blows up comes back with
/// Handoff::failure set (every method then records that failure); a bad scenario (unknown body) throws.
Handoff simulate_to_handoff(const TransitionContext& ctx, const Scenario& s);
/// Handoff from an exact mocap state (no impulse, no simulation): the "no impact" check.
Handoff handoff_from_mocap(const TransitionContext& ctx, const std::string& clip, double time);

}  // namespace posebench::pipeline

// RAII around ODE's world, collision space and joint group, so a Ragdoll owns its whole simulation and
// nothing is global. ODE itself needs one dInitODE2 per process: ensure_ode() does it once through a
// function-local static (thread-safe initialisation in C++11), and dCloseODE runs at exit.
// Threads: one Ragdoll (its world) must be stepped from one thread at a time; different ragdolls on
// different threads are independent apart from ODE's global dRand seed (quickstep's constraint
// reordering), which Ragdoll::step resets per step from its own counter so runs stay deterministic.
#pragma once

#include <ode/ode.h>

#include <memory>

namespace posebench::pipeline {

/// Initialises ODE once per process (idempotent, thread-safe).
void ensure_ode();

struct WorldDeleter {
  void operator()(dxWorld* w) const { if (w) dWorldDestroy(w); }
};
struct SpaceDeleter {
  void operator()(dxSpace* s) const { if (s) dSpaceDestroy(s); }  // destroys the geoms it holds
};
struct JointGroupDeleter {
  void operator()(dxJointGroup* g) const { if (g) dJointGroupDestroy(g); }
};

using WorldHandle = std::unique_ptr<dxWorld, WorldDeleter>;
using SpaceHandle = std::unique_ptr<dxSpace, SpaceDeleter>;
using JointGroupHandle = std::unique_ptr<dxJointGroup, JointGroupDeleter>;

}  // namespace posebench::pipeline

#pragma once
// A scene: the contact law, the container, the body forces and the numerical settings a
// Simulation runs with (the kernels are chosen from it: core/scene_kernels.hpp).
#include <cstddef>
#include <optional>

#include "core/contact_law.hpp"
#include "core/container.hpp"

namespace granpack {

struct SceneConfig {
  ContactParams contact;
  std::optional<Container> container;
  double gravity = 1.0;
  double drag = 0.0;  // Stokes coefficient b of -b v
  double dt = 1.0e-4;
  double skin = 0.2;         // Verlet skin, in d
  double max_overlap = 0.2;  // an overlap beyond this (over d) stops the run
  // A rank with fewer particles steps on one thread (its stages are too short to pay for
  // waking another); 0: always on all of the arena's threads. No result depends on it.
  size_t threads_from_particles = 2500;
  // Steps on several threads use a ThreadTeam (core/thread_team.hpp) where the arena fits
  // the machine's cores; off: TBB's loops and flow graph. No result depends on it.
  bool thread_team = true;
};

}  // namespace granpack

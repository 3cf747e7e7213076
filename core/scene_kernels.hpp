#pragma once
// The kernels a scene runs, chosen once from its features (the law, friction, the kind of
// container, frozen particles, gravity and drag, rolling resistance) and bound to the
// data they work on. The step graph's stages call them without knowing which of the
// compile-time variants runs; a scene whose features change gets a new selection.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/kernels.hpp"
#include "core/scene_config.hpp"

namespace granpack {

// What the kernels read and write: one rank's particles (the owned ones [0, n_owned)),
// its pair list and wall contacts (referenced, not copied: they must outlive the kernels),
// and whether the kernels advance the springs (a setup's force evaluation leaves them).
struct KernelData {
  ParticleStore& particles;
  PairList& pairs;
  WallContacts& walls;
  const size_t& n_owned;
  bool update_history;
};

struct SceneKernels {
  // Pairs of all rows or of the pass's rows; returns the deepest overlap over d.
  std::function<double(const PairPass&)> pairs;
  std::function<double()> walls;  // empty without a container
  std::function<void()> gather;   // contact forces and torques per particle
  std::function<void()> rolling;  // empty without rolling resistance
  std::function<void()> body_forces;
  std::string body_forces_name;  // body_forces(gravity[,drag]); empty without either
  std::function<void()> first_half;
  // The second half-kick with the step's totals (predicted: the positions of the last
  // rebuild and its wide spheres, for the bounds of the next step's moves from them; null
  // positions: not predicted).
  std::function<StepTotals(const MoveReference& predicted, bool with_kinetic)> second_half;
};

SceneKernels select_kernels(const SceneConfig& scene, KernelData data);

}  // namespace granpack

#pragma once
// One contact as a snapshot stores it, and the ids that stand for the walls: what the
// analysis needs of contacts without the integrator, the step graph or MPI.
#include <cstdint>
#include <vector>

#include "core/contact_history.hpp"
#include "core/vec3.hpp"

namespace granpack {

// j = kSideWallId for the side wall, kBaseId for the base, kConeId for a hopper's cone,
// else a particle id.
struct ContactRecord {
  int64_t i, j;
  Vec3 force_normal, force_tangential, point;
  ContactHistory history;  // every channel; zero where the scene keeps none
};

constexpr int64_t kSideWallId = -1;
constexpr int64_t kBaseId = -2;
constexpr int64_t kConeId = -3;

// Snapshot order: by i, then particle partners by id, then side wall, base, cone.
void sort_contacts(std::vector<ContactRecord>& c);

}  // namespace granpack

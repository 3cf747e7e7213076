#pragma once
// Random sequential placement of non-overlapping spheres in a cylindrical region, the
// building block of pouring, sedimentation and the rough base.
#include <cstdint>
#include <vector>

#include "core/particles.hpp"
#include "core/random.hpp"

namespace granpack {

struct CylinderRegion {
  double radius;    // of the centres
  double zlo, zhi;  // of the centres
  double volume() const { return 3.14159265358979323846 * radius * radius * (zhi - zlo); }
};

// Up to count centres for spheres of diameter d, none overlapping another placed one nor
// a particle of existing. Draw t of group g uses the counter (g, t): the result depends
// only on the seed, the group and the existing particles. Stops after max_tries draws.
std::vector<Vec3> place_random(const ParticleStore& existing, const CylinderRegion& region, size_t count, double d,
                               const CounterRandom& rng, uint64_t group, size_t max_tries);

}  // namespace granpack

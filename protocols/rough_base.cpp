#include "protocols/rough_base.hpp"

#include <algorithm>
#include <cmath>

#include "core/random.hpp"
#include "core/simulation.hpp"
#include "core/snapshot.hpp"
#include "protocols/insertion.hpp"

namespace granpack {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kSettleDrag = 0.5;       // b: terminal speed g/b = 2 d/tau, little bouncing
constexpr double kSettledKe = 1.0e-3;     // per particle (speeds ~0.04 d/tau): the layout is set
constexpr double kMaxSettleTime = 10.0;   // tau; the column falls in ~5 at the terminal speed
constexpr double kPlacedFraction = 0.35;  // of the loose column the spheres start in
constexpr double kPackedFraction = 0.60;  // what the settled layer is expected to reach
}  // namespace

std::vector<ParticleStore::NewParticle> settle_rough_layer(const CampaignConfig& c) {
  const double d = c.diameter, R = c.container->radius, height = c.container->rough_height;
  const double v_particle = kPi / 6.0 * d * d * d;
  // Enough spheres for a packed layer 1.5 d deeper than wanted: the cut at `height` then
  // falls inside packed material, not in the loose top.
  const double area = kPi * R * R;
  const auto count = static_cast<size_t>(std::ceil(kPackedFraction * area * (height + 1.5 * d) / v_particle));
  const double centre_radius = R - 0.5 * d - 1e-9;
  const double column = count * v_particle / (kPlacedFraction * kPi * centre_radius * centre_radius);
  const CylinderRegion region{centre_radius, 0.5 * d, 0.5 * d + column};
  const CounterRandom rng(c.seed, RandomPurpose::rough_base);
  const auto spots = place_random(ParticleStore{}, region, count, d, rng, 0, 100 * count + 1000);

  ParticleStore loose;
  int64_t id = 1;
  for (const Vec3& x : spots) loose.append({id++, x, Vec3{}, Vec3{}, d, c.particle_mass(), false});
  SceneConfig scene = c.scene();
  scene.drag = kSettleDrag;
  // Frictionless settling packs the layer densely (towards random close packing) and
  // quickly; the frozen layer's roughness is its geometry, friction acts on top of it.
  scene.contact.mu = scene.contact.mu_wall = 0.0;
  Simulation sim(scene, std::move(loose));
  const auto chunk = std::max<int64_t>(1, static_cast<int64_t>(std::lround(0.5 / scene.dt)));
  while (sim.time() < kMaxSettleTime) {
    sim.step(chunk);
    if (sim.kinetic_energy_per_particle() < kSettledKe) break;
  }

  const auto settled = sorted_by_id(sim.particles());
  std::vector<ParticleStore::NewParticle> out;
  id = 1;
  for (size_t k = 0; k < settled.size(); ++k) {
    const Vec3 x = settled.position[k];
    if (x.z + 0.5 * settled.diameter[k] <= height) out.push_back({id++, x, Vec3{}, Vec3{}, d, c.particle_mass(), true});
  }
  return out;
}

}  // namespace granpack

// Two spheres meeting head on, through the installed library: the sum of their momenta
// is conserved by the contact (printed; the test checks it).
#include <cmath>
#include <cstdio>

#include "core/simulation.hpp"
#include "granpack/version.hpp"

int main() {
  using namespace granpack;
  SceneConfig scene;
  scene.gravity = 0.0;
  ParticleStore p;
  p.append({1, Vec3{0.0, 0.0, 0.0}, Vec3{1.0, 0.0, 0.0}, Vec3{}, 1.0, 1.0, false});
  p.append({2, Vec3{1.2, 0.0, 0.0}, Vec3{-1.0, 0.0, 0.0}, Vec3{}, 1.0, 1.0, false});
  Simulation sim(scene, std::move(p));
  sim.step(4000);
  const auto& q = sim.particles();
  const double momentum = q.velocity[0].x + q.velocity[1].x;
  std::printf("granpack %s: momentum %.3e, separating %s\n", kVersionString, momentum,
              (q.velocity[0].x - q.velocity[1].x) * (q.position[0].x - q.position[1].x) > 0 ? "yes" : "no");
  return std::fabs(momentum) < 1e-12 ? 0 : 1;
}

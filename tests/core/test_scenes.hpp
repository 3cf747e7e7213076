#pragma once
// Small hand-built scenes shared by the core tests.
#include <cmath>
#include <random>

#include "core/simulation.hpp"

namespace granpack::test {

inline double unit_mass() { return sphere_mass(1.0, 1.909859317); }

inline ParticleStore::NewParticle sphere(int64_t id, Vec3 x, Vec3 v = {}, Vec3 w = {}, double d = 1.0) {
  return {id, x, v, w, d, sphere_mass(d, 1.909859317), false};
}

inline ParticleStore store_of(std::initializer_list<ParticleStore::NewParticle> ps) {
  ParticleStore s;
  for (const auto& p : ps) s.append(p);
  return s;
}

// n^3 spheres on a cubic lattice of spacing 1.02 with random velocities (and spins) in
// [-0.5, 0.5]: they collide at once.
inline ParticleStore colliding_lattice(int n, uint32_t seed, bool spin) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  ParticleStore s;
  int64_t id = 1;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) {
        const Vec3 v{u(gen), u(gen), u(gen)};
        const Vec3 w = spin ? Vec3{u(gen), u(gen), u(gen)} : Vec3{};
        s.append(sphere(id++, {1.02 * i, 1.02 * j, 1.02 * k}, v, w));
      }
  return s;
}

// A scene with no gravity and no walls unless asked.
inline SceneConfig free_scene(double dt = 1e-4) {
  SceneConfig c;
  c.gravity = 0.0;
  c.dt = dt;
  return c;
}

}  // namespace granpack::test

#pragma once
// Small hand-built scenes shared by the core tests.
#include <cmath>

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

// A scene with no gravity and no walls unless asked.
inline SceneConfig free_scene(double dt = 1e-4) {
  SceneConfig c;
  c.gravity = 0.0;
  c.dt = dt;
  return c;
}

}  // namespace granpack::test

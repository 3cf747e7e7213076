#pragma once
// Particle storage: a structure of arrays with named fields. Optional fields (the
// frozen flags, the wall tangential history) exist only in scenes that use them.
// Each field carries how it travels between ranks and checkpoints (FieldTraits), and
// generic code (reordering, copying) iterates the field table instead of naming fields.
#include <cstdint>
#include <string>
#include <vector>

#include "core/vec3.hpp"

namespace granpack {

// How a field moves when particles migrate or are written to a checkpoint.
enum class FieldSync {
  owner_state,  // belongs to the particle: migrates with it, checkpointed (x, v, w, id ...)
  reduced,      // recomputed every step from contacts (force, torque): never sent
};

struct ParticleStore {
  // Always present.
  std::vector<int64_t> id;
  std::vector<Vec3> position;
  std::vector<Vec3> velocity;
  std::vector<Vec3> angular_velocity;
  std::vector<double> diameter;
  std::vector<double> mass;
  std::vector<Vec3> force;
  std::vector<Vec3> torque;
  // Present only with frozen particles (rough base).
  std::vector<uint8_t> frozen;
  // Present only with wall friction: tangential history against the side wall and base.
  std::vector<Vec3> wall_shear_side;
  std::vector<Vec3> wall_shear_base;

  size_t size() const { return id.size(); }
  bool has_frozen() const { return frozen_enabled_; }
  bool has_wall_history() const { return wall_history_enabled_; }
  bool is_frozen(size_t i) const { return has_frozen() && frozen[i] != 0; }

  // Allocate the optional fields a scene needs (zero-initialized).
  void enable_frozen();
  void enable_wall_history();

  struct NewParticle {
    int64_t id;
    Vec3 position, velocity, angular_velocity;
    double diameter, mass;
    bool frozen = false;
  };
  void append(const NewParticle& p);

  // Reorder every field so that new index k holds old index order[k].
  void permute(const std::vector<uint32_t>& order);
  // Keep only the particles for which keep[i] is true (order preserved).
  void filter(const std::vector<uint8_t>& keep);

  int64_t max_id() const;
  size_t mobile_count() const;

  // Apply fn(name, sync, vector&) to every present field; used by generic movers.
  template <class Fn>
  void for_each_field(Fn&& fn) {
    fn("id", FieldSync::owner_state, id);
    fn("position", FieldSync::owner_state, position);
    fn("velocity", FieldSync::owner_state, velocity);
    fn("angular_velocity", FieldSync::owner_state, angular_velocity);
    fn("diameter", FieldSync::owner_state, diameter);
    fn("mass", FieldSync::owner_state, mass);
    fn("force", FieldSync::reduced, force);
    fn("torque", FieldSync::reduced, torque);
    if (has_frozen()) fn("frozen", FieldSync::owner_state, frozen);
    if (has_wall_history()) {
      fn("wall_shear_side", FieldSync::owner_state, wall_shear_side);
      fn("wall_shear_base", FieldSync::owner_state, wall_shear_base);
    }
  }

  // Bytes held by the particle arrays (for the memory comparison of scenes).
  size_t bytes() const;

 private:
  // Presence of the optional fields (an empty store may still have them).
  bool frozen_enabled_ = false;
  bool wall_history_enabled_ = false;
};

// Mass of a sphere of diameter d and density rho.
inline double sphere_mass(double d, double rho) { return rho * 3.14159265358979323846 / 6.0 * d * d * d; }

}  // namespace granpack

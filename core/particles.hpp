#pragma once
// Particle storage: a structure of arrays with named fields. Optional fields (the
// frozen flags, the wall tangential history) exist only in scenes that use them.
// Each field carries how it travels between ranks and checkpoints (FieldTraits), and
// generic code (reordering, copying) iterates the field table instead of naming fields.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/container.hpp"
#include "core/vec3.hpp"

namespace granpack {

// What a field is to the other ranks, hence which messages carry it. Every field is
// checkpointed; the roles pick the fields of the records that ranks exchange.
enum FieldRole : unsigned {
  kMotion = 1u,    // position, velocity, spin: refreshed on the ghosts every step
  kIdentity = 2u,  // id, diameter, mass, frozen: sent when a ghost is made
  kHistory = 4u,   // wall tangential history: travels with a migrating particle only
  kReduced = 8u,   // force, torque: a step's result, recomputed before it is used again
};
using FieldMask = unsigned;
constexpr FieldMask kGhostFields = kMotion | kIdentity;
constexpr FieldMask kMigrantFields = kMotion | kIdentity | kHistory;
constexpr FieldMask kAllFields = kMotion | kIdentity | kHistory | kReduced;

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
  // Present only with wall friction: tangential history against each wall of the
  // container, by wall slot (side wall, base, and a hopper's cone).
  std::array<std::vector<Vec3>, kMaxWalls> wall_shear;
  // Present only with rolling resistance: the rolling history against each wall.
  std::array<std::vector<Vec3>, kMaxWalls> wall_roll;

  size_t size() const { return id.size(); }
  bool has_frozen() const { return frozen_enabled_; }
  bool has_wall_history() const { return wall_history_walls_ > 0; }
  size_t wall_history_walls() const { return wall_history_walls_; }
  size_t wall_roll_walls() const { return wall_roll_walls_; }
  bool is_frozen(size_t i) const { return has_frozen() && frozen[i] != 0; }

  // Allocate the optional fields a scene needs (zero-initialized).
  void enable_frozen();
  // History against `walls` walls (slots 0..walls-1); a store keeps the most it was given.
  void enable_wall_history(size_t walls = 2);
  void enable_wall_rolling(size_t walls);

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

  // Apply fn(name, role, vector&) to every present field, always in this order; the
  // generic movers (reordering, filtering, records between ranks) use it.
  template <class Fn>
  void for_each_field(Fn&& fn) {
    visit_fields(*this, fn);
  }
  template <class Fn>
  void for_each_field(Fn&& fn) const {
    visit_fields(*this, fn);
  }

  // Records: particle k's fields of the roles in `roles`, as raw bytes in field order.
  // Both ends must have the same optional fields (every rank enables them together).
  size_t record_bytes(FieldMask roles) const;
  void pack_record(size_t k, FieldMask roles, std::vector<std::byte>& out) const;
  // Appends a particle from a record (its other fields zero); advances `in`.
  void append_record(const std::byte*& in, FieldMask roles);
  // Overwrites particle k's fields of `roles` from a record; advances `in`.
  void read_record(size_t k, const std::byte*& in, FieldMask roles);

  // Bytes held by the particle arrays (for the memory comparison of scenes).
  size_t bytes() const;

 private:
  template <class Self, class Fn>
  static void visit_fields(Self& s, Fn& fn) {
    fn("id", kIdentity, s.id);
    fn("position", kMotion, s.position);
    fn("velocity", kMotion, s.velocity);
    fn("angular_velocity", kMotion, s.angular_velocity);
    fn("diameter", kIdentity, s.diameter);
    fn("mass", kIdentity, s.mass);
    fn("force", kReduced, s.force);
    fn("torque", kReduced, s.torque);
    if (s.has_frozen()) fn("frozen", kIdentity, s.frozen);
    // Named after the walls: checkpoints keep the names of format 2.
    static constexpr const char* kNames[kMaxWalls] = {"wall_shear_side", "wall_shear_base", "wall_shear_cone"};
    for (size_t w = 0; w < s.wall_history_walls_; ++w) fn(kNames[w], kHistory, s.wall_shear[w]);
    static constexpr const char* kRollNames[kMaxWalls] = {"wall_roll_side", "wall_roll_base", "wall_roll_cone"};
    for (size_t w = 0; w < s.wall_roll_walls_; ++w) fn(kRollNames[w], kHistory, s.wall_roll[w]);
  }

  // Presence of the optional fields (an empty store may still have them).
  bool frozen_enabled_ = false;
  size_t wall_history_walls_ = 0;
  size_t wall_roll_walls_ = 0;
};

// Mass of a sphere of diameter d and density rho.
inline double sphere_mass(double d, double rho) { return rho * 3.14159265358979323846 / 6.0 * d * d * d; }

}  // namespace granpack

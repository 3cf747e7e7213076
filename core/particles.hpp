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

#include "core/contact_history.hpp"
#include "core/container.hpp"
#include "core/vec3.hpp"

namespace granpack {

// What a field is to the other ranks, hence which messages carry it. Every field is
// checkpointed; the roles pick the fields of the records that ranks exchange.
enum FieldRole : unsigned {
  kMotion = 1u,    // position, velocity, spin: refreshed on the ghosts every step
  kIdentity = 2u,  // id, diameter, mass, frozen: sent when a ghost is made
  kHistory = 4u,   // wall contact histories: travel with a migrating particle only
  kReduced = 8u,   // force, torque: a step's result, recomputed before it is used again
};
using FieldMask = unsigned;
constexpr FieldMask kGhostFields = kMotion | kIdentity;
constexpr FieldMask kMigrantFields = kMotion | kIdentity | kHistory;
constexpr FieldMask kAllFields = kMotion | kIdentity | kHistory | kReduced;

// The field (and checkpoint dataset) name of channel c against wall slot w:
// "wall_shear_side", "wall_roll_base", ... (the names of format 2 and 3).
const char* wall_history_field(size_t c, size_t w);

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
  // Present only where the laws keep a history against the walls: by history channel
  // (contact_history.hpp) and wall slot (side wall, base, and a hopper's cone).
  std::array<std::array<std::vector<Vec3>, kMaxWalls>, kHistoryChannels> wall_history;

  size_t size() const { return id.size(); }
  bool has_frozen() const { return frozen_enabled_; }
  bool has_wall_history() const { return wall_history_channels() != 0; }
  // The walls (slots 0..n-1) that keep channel c, and the channels kept at all.
  size_t wall_history_walls(size_t c) const { return wall_history_walls_[c]; }
  HistoryMask wall_history_channels() const;
  // Particle k's history against wall slot w: every channel, zero where not kept.
  ContactHistory wall_history_of(size_t w, size_t k) const;
  void set_wall_history(size_t w, size_t k, const ContactHistory& h);
  bool is_frozen(size_t i) const { return has_frozen() && frozen[i] != 0; }

  // Allocate the optional fields a scene needs (zero-initialized).
  void enable_frozen();
  // The channels' history against `walls` walls (slots 0..walls-1); a store keeps the
  // most it was given.
  void enable_wall_history(HistoryMask channels = history_bit(kSliding), size_t walls = 2);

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
  // The fields of `roles` of particles `ks`, field by field (one field of all of them, then
  // the next): the layout of the ghost updates, one visit per field instead of per particle.
  void pack_fields(const std::vector<uint32_t>& ks, FieldMask roles, std::vector<std::byte>& out) const;
  // pack_fields of the particles [first, first + count), straight into `out` (one copy a
  // field); returns the bytes written.
  size_t copy_fields(size_t first, size_t count, FieldMask roles, std::byte* out) const;
  // Overwrites the fields of `roles` of particles [first, first + count) from pack_fields'
  // layout; advances `in`.
  void read_fields(size_t first, size_t count, const std::byte*& in, FieldMask roles);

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
    for (size_t c = 0; c < kHistoryChannels; ++c)
      for (size_t w = 0; w < s.wall_history_walls_[c]; ++w)
        fn(wall_history_field(c, w), kHistory, s.wall_history[c][w]);
  }

  // Presence of the optional fields (an empty store may still have them).
  bool frozen_enabled_ = false;
  std::array<size_t, kHistoryChannels> wall_history_walls_{};
};

// Mass of a sphere of diameter d and density rho.
inline double sphere_mass(double d, double rho) { return rho * 3.14159265358979323846 / 6.0 * d * d * d; }

}  // namespace granpack

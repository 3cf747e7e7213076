#pragma once
// The history a contact keeps from one step to the next, as the contact laws declare it:
// a set of channels, each one vector per contact (the tangential spring of sliding
// friction, the rolling spring of rolling resistance). The pair list, the wall contacts,
// the messages between ranks, checkpoints and snapshots move the channels a scene has
// without naming them; a law that needs a new spring adds a channel here and reads and
// writes it in its own kernel.
#include <array>
#include <cstddef>

#include "core/vec3.hpp"

namespace granpack {

enum HistoryChannel : size_t {
  kSliding = 0,  // the elastic tangential displacement s (sliding friction)
  kRolling = 1,  // the rolling displacement xi (rolling resistance)
};
constexpr size_t kHistoryChannels = 2;

// The channels a scene keeps, one bit per channel.
using HistoryMask = unsigned;
constexpr HistoryMask history_bit(size_t c) { return 1u << c; }  // c: a HistoryChannel
constexpr bool has_channel(HistoryMask m, size_t c) { return (m >> c) & 1u; }

// The names a channel goes by in stored files: checkpoints keep "/pairs/<name>" and
// "/particles/wall_<name>_<wall>", snapshots the contact dataset.
struct HistoryChannelNames {
  const char* name;
  const char* contact_dataset;
  const char* what;  // for the datasets' descriptions
};
constexpr std::array<HistoryChannelNames, kHistoryChannels> kHistoryNames{{
    {"shear", "/contacts/shear", "tangential elastic displacement s"},
    {"roll", "/contacts/rolling_history", "rolling displacement xi (rolling resistance)"},
}};

// One contact's history record: every channel, zero where the scene does not keep it.
struct ContactHistory {
  std::array<Vec3, kHistoryChannels> channel{};

  Vec3& operator[](size_t c) { return channel[c]; }
  const Vec3& operator[](size_t c) const { return channel[c]; }
  // No spring stretched (exact zeros: a tiny history whose square underflows counts).
  bool at_rest() const {
    for (const Vec3& v : channel)
      if (v != Vec3{}) return false;
    return true;
  }
};

}  // namespace granpack

#include "core/particles.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>
#include <type_traits>
#include <string>

namespace granpack {

void ParticleStore::enable_frozen() {
  if (!frozen_enabled_) frozen.assign(size(), 0);
  frozen_enabled_ = true;
}

void ParticleStore::enable_wall_history(HistoryMask channels, size_t walls) {
  walls = std::min(walls, kMaxWalls);
  for (size_t c = 0; c < kHistoryChannels; ++c) {
    if (!has_channel(channels, c)) continue;
    for (size_t w = wall_history_walls_[c]; w < walls; ++w) wall_history[c][w].assign(size(), Vec3{});
    wall_history_walls_[c] = std::max(wall_history_walls_[c], walls);
  }
}

HistoryMask ParticleStore::wall_history_channels() const {
  HistoryMask m = 0;
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (wall_history_walls_[c] > 0) m |= 1u << c;
  return m;
}

ContactHistory ParticleStore::wall_history_of(size_t w, size_t k) const {
  ContactHistory h;
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (w < wall_history_walls_[c]) h[c] = wall_history[c][w][k];
  return h;
}

void ParticleStore::set_wall_history(size_t w, size_t k, const ContactHistory& h) {
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (w < wall_history_walls_[c]) wall_history[c][w][k] = h[c];
}

const char* wall_history_field(size_t c, size_t w) {
  static const auto names = [] {
    std::array<std::array<std::string, kMaxWalls>, kHistoryChannels> n;
    for (size_t ch = 0; ch < kHistoryChannels; ++ch)
      for (size_t wall = 0; wall < kMaxWalls; ++wall)
        n[ch][wall] = std::string("wall_") + kHistoryNames[ch].name + "_" + Container::wall_name(wall);
    return n;
  }();
  return names[c][w].c_str();
}

void ParticleStore::append(const NewParticle& p) {
  if (p.frozen) enable_frozen();  // before the push, so the new field starts aligned
  id.push_back(p.id);
  position.push_back(p.position);
  velocity.push_back(p.velocity);
  angular_velocity.push_back(p.angular_velocity);
  diameter.push_back(p.diameter);
  mass.push_back(p.mass);
  force.push_back(Vec3{});
  torque.push_back(Vec3{});
  if (has_frozen()) frozen.push_back(p.frozen ? 1 : 0);
  for (size_t c = 0; c < kHistoryChannels; ++c)
    for (size_t w = 0; w < wall_history_walls_[c]; ++w) wall_history[c][w].push_back(Vec3{});
}

namespace {
template <class T>
void permute_vector(std::vector<T>& v, const std::vector<uint32_t>& order) {
  std::vector<T> out(order.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, order.size(), 8192), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) out[k] = v[order[k]];
  });
  v.swap(out);
}
template <class T>
void filter_vector(std::vector<T>& v, const std::vector<uint8_t>& keep) {
  size_t w = 0;
  for (size_t r = 0; r < v.size(); ++r)
    if (keep[r]) v[w++] = v[r];
  v.resize(w);
}
}  // namespace

void ParticleStore::permute(const std::vector<uint32_t>& order) {
  for_each_field([&](const char*, unsigned, auto& field) { permute_vector(field, order); });
}

void ParticleStore::filter(const std::vector<uint8_t>& keep) {
  for_each_field([&](const char*, unsigned, auto& field) { filter_vector(field, keep); });
}

int64_t ParticleStore::max_id() const { return id.empty() ? 0 : *std::max_element(id.begin(), id.end()); }

size_t ParticleStore::mobile_count() const {
  if (!has_frozen()) return size();
  return static_cast<size_t>(std::count(frozen.begin(), frozen.end(), uint8_t{0}));
}

size_t ParticleStore::bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  size_t total = 0;
  for_each_field([&](const char*, unsigned, auto& field) { total += b(field); });
  return total;
}

size_t ParticleStore::record_bytes(FieldMask roles) const {
  size_t n = 0;
  for_each_field([&](const char*, unsigned role, const auto& field) {
    if (role & roles) n += sizeof(field[0]);
  });
  return n;
}

void ParticleStore::pack_record(size_t k, FieldMask roles, std::vector<std::byte>& out) const {
  for_each_field([&](const char*, unsigned role, const auto& field) {
    if (!(role & roles)) return;
    const auto* b = reinterpret_cast<const std::byte*>(&field[k]);
    out.insert(out.end(), b, b + sizeof(field[k]));
  });
}

void ParticleStore::append_record(const std::byte*& in, FieldMask roles) {
  for_each_field([&](const char*, unsigned role, auto& field) {
    field.emplace_back();
    if (!(role & roles)) return;
    std::memcpy(&field.back(), in, sizeof(field.back()));
    in += sizeof(field.back());
  });
}

void ParticleStore::pack_fields(const std::vector<uint32_t>& ks, FieldMask roles, std::vector<std::byte>& out) const {
  for_each_field([&](const char*, unsigned role, const auto& field) {
    if (!(role & roles)) return;
    using T = std::decay_t<decltype(field[0])>;
    const size_t at = out.size();
    out.resize(at + ks.size() * sizeof(T));
    std::byte* to = out.data() + at;
    for (uint32_t k : ks) {
      std::memcpy(to, &field[k], sizeof(T));
      to += sizeof(T);
    }
  });
}

size_t ParticleStore::copy_fields(size_t first, size_t count, FieldMask roles, std::byte* out) const {
  size_t written = 0;
  for_each_field([&](const char*, unsigned role, const auto& field) {
    if (!(role & roles) || count == 0) return;
    const size_t bytes = count * sizeof(field[0]);
    std::memcpy(out + written, &field[first], bytes);
    written += bytes;
  });
  return written;
}

void ParticleStore::read_fields(size_t first, size_t count, const std::byte*& in, FieldMask roles) {
  for_each_field([&](const char*, unsigned role, auto& field) {
    if (!(role & roles)) return;
    using T = std::decay_t<decltype(field[0])>;
    std::memcpy(&field[first], in, count * sizeof(T));
    in += count * sizeof(T);
  });
}

void ParticleStore::read_record(size_t k, const std::byte*& in, FieldMask roles) {
  for_each_field([&](const char*, unsigned role, auto& field) {
    if (!(role & roles)) return;
    std::memcpy(&field[k], in, sizeof(field[k]));
    in += sizeof(field[k]);
  });
}

}  // namespace granpack

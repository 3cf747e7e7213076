#include "core/state_gather.hpp"

#include <algorithm>
#include <array>
#include <numeric>
#include <unordered_map>

namespace granpack {

namespace {

// One particle's wall contacts and one touching pair, as gathered from the ranks.
struct WallRow {
  std::array<ContactForce, kMaxWalls> result;
  std::array<uint8_t, kMaxWalls> touching{};
};
struct PairRow {
  int64_t i, j;
  ContactForce result;
  ContactHistory history;
};

}  // namespace

GatheredContacts gather_in_id_order(const Domain& domain, const ContactView& v) {
  const auto& p = v.particles;
  const auto& pairs = v.pairs;
  const auto& walls = v.walls;
  std::vector<std::byte> records;
  std::vector<WallRow> wall_rows;
  const bool w = walls.size() == p.size();
  for (size_t k = 0; k < v.n_owned; ++k) {
    p.pack_record(k, kAllFields, records);
    WallRow row;
    for (size_t i = 0; w && i < walls.count; ++i)
      row.result[i] = walls.result[i][k], row.touching[i] = walls.touching[i][k];
    wall_rows.push_back(row);
  }
  const auto all_records = domain.gather_to_root(records);
  const auto all_walls = domain.gather_to_root(wall_rows);
  std::vector<PairRow> pair_rows;
  for (size_t k = 0; k < pairs.size(); ++k)
    if (pairs.touching[k] && pairs.i[k] < v.n_owned)  // each pair once: by the owner of i
      pair_rows.push_back({p.id[pairs.i[k]], p.id[pairs.j[k]], pairs.result[k], pairs.history_of(k)});
  auto all_pairs = domain.gather_to_root(pair_rows);
  GatheredContacts g;
  if (domain.rank() != 0) return g;

  // Particles in id order with their wall contacts.
  auto& q = g.particles;
  if (p.has_frozen()) q.enable_frozen();
  for (size_t c = 0; c < kHistoryChannels; ++c) q.enable_wall_history(history_bit(c), p.wall_history_walls(c));
  for (const std::byte* c = all_records.data(); c < all_records.data() + all_records.size();)
    q.append_record(c, kAllFields);
  std::vector<uint32_t> order(q.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return q.id[a] < q.id[b]; });
  q.permute(order);
  g.walls.resize(q.size(), walls.count);
  std::unordered_map<int64_t, uint32_t> index;
  for (size_t k = 0; k < q.size(); ++k) {
    const WallRow& r = all_walls[order[k]];
    for (size_t i = 0; i < walls.count; ++i) g.walls.result[i][k] = r.result[i], g.walls.touching[i][k] = r.touching[i];
    index.emplace(q.id[k], static_cast<uint32_t>(k));
  }
  // Touching pairs by (i, partner id): a valid pair list whose history the next rebuild carries.
  std::sort(all_pairs.begin(), all_pairs.end(),
            [](const PairRow& x, const PairRow& y) { return x.i != y.i ? x.i < y.i : x.j < y.j; });
  for (const PairRow& r : all_pairs) {
    g.pairs.i.push_back(index.at(r.i));
    g.pairs.j.push_back(index.at(r.j));
    for (size_t c = 0; c < kHistoryChannels; ++c)
      if (pairs.keeps(c)) g.pairs.history[c].push_back(r.history[c]);
    g.pairs.result.push_back(r.result);
    g.pairs.touching.push_back(1);
  }
  g.pairs.channels = pairs.channels;
  build_pair_entries(q, g.pairs);
  return g;
}

}  // namespace granpack

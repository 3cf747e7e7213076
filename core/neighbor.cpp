#include "core/neighbor.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <unordered_map>

namespace granpack {

size_t PairList::bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  return b(i) + b(j) + b(shear) + b(result) + b(touching) + b(i_offsets) + b(j_offsets) + b(j_entries) +
         b(partial_force) + b(partial_torque) + b(roll) + b(roll_torque) + b(partial_roll);
}

bool NeighborFinder::needs_rebuild(const ParticleStore& p) const {
  if (x_at_build_.size() != p.size()) return true;
  const double limit2 = 0.25 * skin_ * skin_;
  return tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, p.size(), 4096), false,
      [&](const tbb::blocked_range<size_t>& r, bool moved) {
        for (size_t k = r.begin(); k < r.end() && !moved; ++k) moved = norm2(p.position[k] - x_at_build_[k]) > limit2;
        return moved;
      },
      [](bool a, bool b) { return a || b; });
}

namespace {

struct CellGrid {
  Vec3 lo;
  double cell = 1.0;
  int nx = 1, ny = 1, nz = 1;
  std::vector<uint32_t> start;  // first sorted index of each cell, size cells+1

  int coord(double v, double l, int n) const {
    int c = static_cast<int>((v - l) / cell);
    return std::clamp(c, 0, n - 1);
  }
  size_t index(const Vec3& x) const {
    return (static_cast<size_t>(coord(x.z, lo.z, nz)) * ny + coord(x.y, lo.y, ny)) * nx + coord(x.x, lo.x, nx);
  }
};

CellGrid make_grid(const ParticleStore& p, double cell) {
  CellGrid g;
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (const Vec3& x : p.position) {
    lo = {std::min(lo.x, x.x), std::min(lo.y, x.y), std::min(lo.z, x.z)};
    hi = {std::max(hi.x, x.x), std::max(hi.y, x.y), std::max(hi.z, x.z)};
  }
  g.lo = lo;
  g.cell = cell;
  // Cells of the bounding box, but never more than a few per particle: a sphere thrown
  // far away (or a hostile input) must not ask for memory. A dimension cut short lumps
  // what lies beyond into its last layer of cells (coord() clamps), which keeps every
  // pair within the cut in the same or adjacent cells: the search stays exact.
  const double max_cells = std::max(8.0 * static_cast<double>(p.size()), 65536.0);
  auto count = [&](double span) { return static_cast<int>(std::clamp(span / cell, 1.0, std::min(max_cells, 1.0e9))); };
  g.nx = count(hi.x - lo.x);
  g.ny = count(hi.y - lo.y);
  g.nz = count(hi.z - lo.z);
  while (static_cast<double>(g.nx) * g.ny * g.nz > max_cells) {
    int& longest = g.nz >= g.nx && g.nz >= g.ny ? g.nz : (g.ny >= g.nx ? g.ny : g.nx);
    longest = std::max(1, longest / 2);
  }
  return g;
}

}  // namespace

void sort_by_cell(ParticleStore& p, double cell) {
  if (p.size() == 0) return;
  CellGrid grid = make_grid(p, cell);
  const size_t ncells = static_cast<size_t>(grid.nx) * grid.ny * grid.nz;
  std::vector<uint32_t> start(ncells + 1, 0), cell_of(p.size());
  for (size_t k = 0; k < p.size(); ++k) cell_of[k] = static_cast<uint32_t>(grid.index(p.position[k]));
  for (uint32_t c : cell_of) ++start[c + 1];
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<uint32_t> order(p.size());
  for (size_t k = 0; k < p.size(); ++k) order[start[cell_of[k]]++] = static_cast<uint32_t>(k);
  p.permute(order);
}

void NeighborFinder::rebuild(ParticleStore& p, PairList& pairs, bool with_history, size_t n_owned,
                             const std::vector<PairHistory>* carried) {
  ++rebuilds_;
  const size_t n = p.size();
  n_owned = std::min(n_owned, n);
  const bool ghosts = n_owned < n;

  // Tangential history of the old list, keyed by (lower id, higher id).
  struct Carried {
    Vec3 shear, roll;
  };
  std::unordered_map<uint64_t, Carried> history;
  auto key = [](int64_t a, int64_t b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint64_t>(b); };
  const bool rolling = pairs.rolling;
  if (with_history && carried) {
    history.reserve(carried->size());
    for (const auto& h : *carried) history.emplace(key(h.i, h.j), Carried{h.shear, h.roll});
  } else if (with_history) {
    history.reserve(pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k)
      if (pairs.touching[k])
        history.emplace(key(p.id[pairs.i[k]], p.id[pairs.j[k]]),
                        Carried{pairs.shear[k], rolling ? pairs.roll[k] : Vec3{}});
  }

  double dmax = 0.0;
  for (double d : p.diameter) dmax = std::max(dmax, d);
  CellGrid grid = make_grid(p, std::max(dmax + skin_, 1e-12));
  const size_t ncells = static_cast<size_t>(grid.nx) * grid.ny * grid.nz;

  // Counting sort by cell; stable, so the order depends only on positions.
  std::vector<uint32_t> cell_of(n);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) cell_of[k] = static_cast<uint32_t>(grid.index(p.position[k]));
  });
  grid.start.assign(ncells + 1, 0);
  for (uint32_t c : cell_of) ++grid.start[c + 1];
  std::partial_sum(grid.start.begin(), grid.start.end(), grid.start.begin());
  std::vector<uint32_t> order(n);
  if (!ghosts) {
    std::vector<uint32_t> fill(grid.start.begin(), grid.start.end() - 1);
    for (size_t k = 0; k < n; ++k) order[fill[cell_of[k]]++] = static_cast<uint32_t>(k);
    p.permute(order);
  } else {
    // Keep the order (owned first, then ghosts); the cells index into `order`.
    std::vector<uint32_t> fill(grid.start.begin(), grid.start.end() - 1);
    for (size_t k = 0; k < n; ++k) order[fill[cell_of[k]]++] = static_cast<uint32_t>(k);
  }
  // by_cell[s] is the particle at sorted position s (identity order when reordered).
  auto at = [&](uint32_t s) { return ghosts ? order[s] : s; };

  // Pair search in fixed chunks, concatenated in chunk order: thread-count independent.
  constexpr size_t kChunk = 512;
  const size_t nchunks = (n + kChunk - 1) / kChunk;
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> found(nchunks);
  const bool frozen = p.has_frozen();
  tbb::parallel_for(size_t{0}, nchunks, [&](size_t c) {
    auto& out = found[c];
    for (size_t a = c * kChunk; a < std::min(n, (c + 1) * kChunk); ++a) {
      const Vec3 xa = p.position[a];
      const bool a_ghost = a >= n_owned;
      const int cx = grid.coord(xa.x, grid.lo.x, grid.nx);
      const int cy = grid.coord(xa.y, grid.lo.y, grid.ny);
      const int cz = grid.coord(xa.z, grid.lo.z, grid.nz);
      for (int z = std::max(0, cz - 1); z <= std::min(grid.nz - 1, cz + 1); ++z)
        for (int y = std::max(0, cy - 1); y <= std::min(grid.ny - 1, cy + 1); ++y)
          for (int x = std::max(0, cx - 1); x <= std::min(grid.nx - 1, cx + 1); ++x) {
            const size_t cell = (static_cast<size_t>(z) * grid.ny + y) * grid.nx + x;
            for (uint32_t sb = grid.start[cell]; sb < grid.start[cell + 1]; ++sb) {
              const uint32_t b = at(sb);
              if (p.id[b] <= p.id[a]) continue;
              if (a_ghost && b >= n_owned) continue;  // two ghosts: another rank's pair
              if (frozen && p.frozen[a] && p.frozen[b]) continue;
              const double cut = 0.5 * (p.diameter[a] + p.diameter[b]) + skin_;
              if (norm2(xa - p.position[b]) < cut * cut) out.emplace_back(static_cast<uint32_t>(a), b);
            }
          }
    }
  });

  // Within each particle's block (pairs found from it, contiguous), order by partner id.
  tbb::parallel_for(size_t{0}, nchunks, [&](size_t c) {
    auto& f = found[c];
    std::stable_sort(f.begin(), f.end(), [&](const auto& x, const auto& y) {
      return x.first != y.first ? x.first < y.first : p.id[x.second] < p.id[y.second];
    });
  });
  size_t total = 0;
  for (const auto& f : found) total += f.size();
  pairs.i.resize(total);
  pairs.j.resize(total);
  {
    size_t w = 0;
    for (const auto& f : found)
      for (const auto& [a, b] : f) {
        pairs.i[w] = a;
        pairs.j[w] = b;
        ++w;
      }
  }
  pairs.result.assign(total, ContactForce{});
  pairs.touching.assign(total, 0);
  if (with_history) {
    pairs.shear.assign(total, Vec3{});
    if (rolling) pairs.roll.assign(total, Vec3{});
    for (size_t k = 0; k < total; ++k) {
      auto it = history.find(key(p.id[pairs.i[k]], p.id[pairs.j[k]]));
      if (it != history.end()) {
        pairs.shear[k] = it->second.shear;
        if (rolling) pairs.roll[k] = it->second.roll;
        pairs.touching[k] = 1;
      }
    }
  } else {
    pairs.shear.clear();
  }

  build_pair_entries(p, pairs);
  x_at_build_ = p.position;
}

void build_pair_entries(const ParticleStore& p, PairList& pairs) {
  const size_t n = p.size();
  const size_t total = pairs.size();
  for (size_t k = 1; k < total; ++k)
    if (pairs.i[k] < pairs.i[k - 1]) throw std::invalid_argument("pair list not sorted by i");
  pairs.i_offsets.assign(n + 1, 0);
  pairs.j_offsets.assign(n + 1, 0);
  for (size_t k = 0; k < total; ++k) {
    ++pairs.i_offsets[pairs.i[k] + 1];
    ++pairs.j_offsets[pairs.j[k] + 1];
  }
  std::partial_sum(pairs.i_offsets.begin(), pairs.i_offsets.end(), pairs.i_offsets.begin());
  std::partial_sum(pairs.j_offsets.begin(), pairs.j_offsets.end(), pairs.j_offsets.begin());
  pairs.j_entries.resize(total);
  {
    std::vector<uint32_t> fill(pairs.j_offsets.begin(), pairs.j_offsets.end() - 1);
    for (size_t k = 0; k < total; ++k) pairs.j_entries[fill[pairs.j[k]]++] = static_cast<uint32_t>(k);
  }
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a)
      std::sort(pairs.j_entries.begin() + pairs.j_offsets[a], pairs.j_entries.begin() + pairs.j_offsets[a + 1],
                [&](uint32_t x, uint32_t y) { return p.id[pairs.i[x]] < p.id[pairs.i[y]]; });
  });
  pairs.partial_force.assign(n, Vec3{});
  pairs.partial_torque.assign(n, Vec3{});
  if (pairs.rolling) {
    pairs.roll.resize(pairs.size());  // a list restored without rolling history starts at rest
    pairs.roll_torque.assign(pairs.size(), Vec3{});
    pairs.partial_roll.assign(n, Vec3{});
  }
}

std::vector<std::pair<int64_t, int64_t>> brute_force_pairs(const ParticleStore& p, double skin) {
  std::vector<std::pair<int64_t, int64_t>> out;
  for (size_t a = 0; a < p.size(); ++a)
    for (size_t b = a + 1; b < p.size(); ++b) {
      if (p.is_frozen(a) && p.is_frozen(b)) continue;
      const double cut = 0.5 * (p.diameter[a] + p.diameter[b]) + skin;
      if (norm2(p.position[a] - p.position[b]) < cut * cut)
        out.emplace_back(std::min(p.id[a], p.id[b]), std::max(p.id[a], p.id[b]));
    }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace granpack

#include "core/neighbor.hpp"

#include "core/integrate_avx512.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "core/thread_team.hpp"

namespace granpack {

size_t PairList::bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  size_t h = 0;
  for (const auto& channel : history) h += b(channel);
  return b(i) + b(j) + h + b(result) + b(touching) + b(i_offsets) + b(j_offsets) + b(j_entries) + b(row_sums) +
         b(roll_torque) + b(partial_roll) + b(gap_at_build) + b(moved) + close.bytes();
}

size_t ClosePairs::bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  return b(i) + b(j) + b(k) + b(touching) + b(offsets) + b(j_offsets) + b(j_results) + b(j_slot) + b(fn) + b(x_ref) +
         b(move_limit2);
}

void ClosePairs::renew() {
  if (gave_up) {
    failures = std::min(failures + 1, 6);
    lists_to_skip = 1 << failures;
  } else if (builds > 0) {
    failures = 0;
  } else if (lists_to_skip > 0) {
    --lists_to_skip;
  }
  valid = gave_up = false;
  evaluations = builds = 0;
  off = lists_to_skip > 0;
}

void PairList::settle_results() const {
  if (!results_in_copies) return;
  const ClosePairs& c = close;
  for (size_t q = 0; q < c.k.size(); ++q) {
    if (!c.touching[q]) continue;  // apart: its result was zeroed when it opened
    const PairForce& f = c.j_results[c.j_slot[q]];
    result[c.k[q]] = {f.force, f.torque, c.fn[c.k[q]]};
  }
  results_in_copies = false;
}

ContactHistory PairList::history_of(size_t k) const {
  ContactHistory h;
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (keeps(c)) h[c] = history[c][k];
  return h;
}

void PairList::set_history(size_t k, const ContactHistory& h) {
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (keeps(c)) history[c][k] = h[c];
}

namespace {

#ifdef GRANPACK_SIMD_PAIRS
// The moves x - x_ref of the eight particles from k.
[[gnu::always_inline]] inline simd::Xyz moves_of(const ParticleStore& p, const std::vector<Vec3>& x_ref, size_t k) {
  using namespace simd;
  const Xyz x = load_xyz(&p.position[k]), x0 = load_xyz(&x_ref[k]);
  return {sub(x.x, x0.x), sub(x.y, x0.y), sub(x.z, x0.z)};
}
// Their squared lengths, each lane norm2's operations in its order.
[[gnu::always_inline]] inline simd::V squared(const simd::Xyz& d) { return simd::dot(d.x, d.y, d.z, d.x, d.y, d.z); }
[[gnu::always_inline]] inline simd::V squared_moves(const ParticleStore& p, const std::vector<Vec3>& x_ref, size_t k) {
  return squared(moves_of(p, x_ref, k));
}
#endif

// The bounds of the moves of particles [0, n) from x_ref (those flagged in `wide`, unless
// empty, to the wide box); on the step's thread team, as the kernels' loops, eight at a
// time (a dense pack asks at every step).
MoveBounds bounds_of_moves(const ParticleStore& p, size_t n, const std::vector<Vec3>& x_ref,
                           const std::vector<uint8_t>& wide) {
  return reduce_parts(
      tbb::blocked_range<size_t>(0, n, 4096), MoveBounds{},
      [&](const tbb::blocked_range<size_t>& r, MoveBounds b) {
        size_t k = r.begin();
#ifdef GRANPACK_SIMD_PAIRS
        simd::SplitMoveLanes lanes;
        for (; k + 8 <= r.end(); k += 8) {
          const simd::Xyz d = moves_of(p, x_ref, k);
          lanes.add(d, squared(d), wide.empty() ? 0 : simd::wide_lanes(&wide[k]));
        }
        lanes.add_into(b);
#endif
        for (; k < r.end(); ++k) b.box(!wide.empty() && wide[k]).add(p.position[k] - x_ref[k]);
        return b;
      },
      MoveBounds::joined);
}

// Whether one of the first n particles lies further than sqrt(limit2[k]) from x_ref[k]; a
// position that is not a number counts as moved.
bool some_moved_past_limits(const ParticleStore& p, size_t n, const std::vector<Vec3>& x_ref,
                            const std::vector<double>& limit2) {
  return reduce_parts(
      tbb::blocked_range<size_t>(0, n, 4096), false,
      [&](const tbb::blocked_range<size_t>& r, bool moved) {
        size_t k = r.begin();
#ifdef GRANPACK_SIMD_PAIRS
        // Eight at a time, each lane the scalar loop's operations (every step of a run in
        // close mode asks: a 1,000-sphere pour on one thread spent 6.5 % of its samples in
        // the scalar loop).
        for (; k + 8 <= r.end() && !moved; k += 8)  // !(d2 <= limit2)
          moved = _mm512_cmp_pd_mask(squared_moves(p, x_ref, k), _mm512_loadu_pd(&limit2[k]), _CMP_NLE_UQ) != 0;
#endif
        for (; k < r.end() && !moved; ++k) moved = !(norm2(p.position[k] - x_ref[k]) <= limit2[k]);
        return moved;
      },
      [](bool a, bool b) { return a || b; });
}

}  // namespace

MoveBounds measure_moves(const ParticleStore& p, size_t n, const std::vector<Vec3>& x_ref, std::vector<float>& moved,
                         const std::vector<uint8_t>& wide) {
  moved.resize(p.size());
  return reduce_parts(
      tbb::blocked_range<size_t>(0, p.size(), 4096), MoveBounds{},
      [&](const tbb::blocked_range<size_t>& r, MoveBounds b) {
        size_t k = r.begin();
#ifdef GRANPACK_SIMD_PAIRS
        // Eight at a time, each lane the scalar loop's operations (a pour: 0.55 -> 0.2 s).
        using namespace simd;
        SplitMoveLanes lanes;
        for (; k + 8 <= r.end(); k += 8) {
          const Xyz d = moves_of(p, x_ref, k);
          const V d2 = squared(d);
          const auto first_n = k + 8 <= n ? 0xFF : static_cast<__mmask8>(k < n ? (1u << (n - k)) - 1u : 0u);
          lanes.add(d, d2, wide.empty() ? 0 : wide_lanes(&wide[k]), first_n);
          store_move_bounds(&moved[k], d2);
        }
        lanes.add_into(b);
#endif
        for (; k < r.end(); ++k) {
          const Vec3 d = p.position[k] - x_ref[k];
          if (k < n) b.box(!wide.empty() && wide[k]).add(d);
          moved[k] = move_bound(norm2(d));
        }
        return b;
      },
      MoveBounds::joined);
}

MoveBounds NeighborFinder::moves_since_build(const ParticleStore& p, size_t n, std::vector<float>* moved) const {
  if (x_at_build_.size() != p.size()) {
    MoveBounds b;
    b.unknown = true;
    return b;
  }
  n = std::min(n, p.size());
  return moved ? measure_moves(p, n, x_at_build_, *moved, wide_at_) : bounds_of_moves(p, n, x_at_build_, wide_at_);
}

void NeighborFinder::choose_wide(const ParticleStore& p, size_t n_owned) {
  forget_wide();
  if (!std::isfinite(wide_speed_) || n_owned == 0) return;
  const Vec3 none{0.0, 0.0, 0.0};
  auto free_flight = [&](size_t k) { return p.torque[k] == none && !p.is_frozen(k); };
  size_t k_free = 0;
  while (k_free < n_owned && !free_flight(k_free)) ++k_free;
  if (k_free == n_owned) return;  // every sphere touches something: no medians to take
  // Fast against the median velocity (component by component): spheres that fall
  // together (a sedimentation) keep the moves' box small as they are, and a few fast ones
  // do not shift the median of a pile at rest.
  std::vector<double> c(n_owned);
  auto median = [&](double Vec3::*component) {
    for (size_t k = 0; k < n_owned; ++k) {
      const double v = p.velocity[k].*component;
      c[k] = std::isnan(v) ? 0.0 : v;  // (an unsound run stops at the step's end)
    }
    std::nth_element(c.begin(), c.begin() + static_cast<long>(n_owned / 2), c.end());
    return c[n_owned / 2];
  };
  const Vec3 typical{median(&Vec3::x), median(&Vec3::y), median(&Vec3::z)};
  const double speed2 = wide_speed_ * wide_speed_;
  for (size_t k = k_free; k < n_owned; ++k) {
    if (free_flight(k) && norm2(p.velocity[k] - typical) > speed2 && (!wide_allowed_ || wide_allowed_(p.position[k])))
      wide_.push_back(static_cast<uint32_t>(k));
  }
  if (static_cast<double>(wide_.size()) > kWideShareLimit * static_cast<double>(n_owned)) wide_.clear();
  if (wide_.empty()) return;
  wide_at_.assign(p.size(), 0);
  for (uint32_t k : wide_) wide_at_[k] = 1;
}

bool NeighborFinder::needs_rebuild(const ParticleStore& p, std::vector<float>* moved) const {
  return !keeps_list(moves_since_build(p, p.size(), moved));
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
  using Box = std::pair<Vec3, Vec3>;
  const Box none{Vec3{INFINITY, INFINITY, INFINITY}, Vec3{-INFINITY, -INFINITY, -INFINITY}};
  auto join = [](const Box& a, const Box& b) {
    return Box{
        Vec3{std::min(a.first.x, b.first.x), std::min(a.first.y, b.first.y), std::min(a.first.z, b.first.z)},
        Vec3{std::max(a.second.x, b.second.x), std::max(a.second.y, b.second.y), std::max(a.second.z, b.second.z)}};
  };
  // Minima and maxima are exact: the box does not depend on how the range is split.
  const auto [lo, hi] = reduce_parts(
      tbb::blocked_range<size_t>(0, p.size(), 4096), none,
      [&](const tbb::blocked_range<size_t>& r, Box b) {
        for (size_t k = r.begin(); k < r.end(); ++k) b = join(b, Box{p.position[k], p.position[k]});
        return b;
      },
      join);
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

// A carried history, every channel.
struct Carried {
  bool found = false;
  ContactHistory history;
};

// Histories by id pair (lower id first), sorted for binary search: the lookups run in
// parallel. Where an id pair comes twice the first in `h` counts.
class HistoryByIds {
 public:
  HistoryByIds() = default;
  explicit HistoryByIds(const std::vector<PairHistory>& h) : h_(&h), keys_(h.size()) {
    for (size_t e = 0; e < h.size(); ++e) keys_[e] = {key(h[e].i, h[e].j), static_cast<uint32_t>(e)};
    tbb::parallel_sort(keys_.begin(), keys_.end());  // keys with their index: all distinct
  }
  Carried find(int64_t a, int64_t b) const {
    const auto it = std::lower_bound(keys_.begin(), keys_.end(), std::pair<uint64_t, uint32_t>{key(a, b), 0});
    if (it == keys_.end() || it->first != key(a, b)) return {};
    const PairHistory& e = (*h_)[it->second];
    return {true, e.history};
  }

 private:
  static uint64_t key(int64_t a, int64_t b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint64_t>(b); }
  const std::vector<PairHistory>* h_ = nullptr;
  std::vector<std::pair<uint64_t, uint32_t>> keys_;
};

// The pair list before a rebuild, by the storage indices of then: the history of pair
// (a, b), lower id first, is in a's row (a handful of pairs) if it touched.
struct OldList {
  std::vector<uint32_t> offsets, j;
  std::vector<uint8_t> touching;
  std::array<std::vector<Vec3>, kHistoryChannels> history;  // empty where not kept
  Carried find(uint32_t a, uint32_t b) const {
    if (a + 1 >= offsets.size()) return {};  // inserted since: no pairs then
    for (uint32_t e = offsets[a]; e < offsets[a + 1]; ++e) {
      if (j[e] != b) continue;
      if (!touching[e]) return {};
      Carried c{true, {}};
      for (size_t ch = 0; ch < kHistoryChannels; ++ch)
        if (!history[ch].empty()) c.history[ch] = history[ch][e];
      return c;
    }
    return {};
  }
};

// The fields the pair search reads, copied in cell order (sorted position s), so that
// its inner loop runs over contiguous arrays: the candidates of a row of three adjacent
// cells are one run of sorted positions.
class CellOrderFields {
 public:
  // order[s]: the storage index of sorted position s where the store keeps its order
  // (`in_place`), else the identity.
  CellOrderFields(const ParticleStore& p, const std::vector<uint32_t>& order, bool in_place)
      : x_(p.size()), y_(p.size()), z_(p.size()), diameter_(p.size()), id_(p.size()), index_(p.size()) {
    const bool frozen = p.has_frozen();
    if (frozen) frozen_.resize(p.size());
    parallel_parts(tbb::blocked_range<size_t>(0, p.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t s = r.begin(); s < r.end(); ++s) {
        const uint32_t k = in_place ? order[s] : static_cast<uint32_t>(s);
        x_[s] = p.position[k].x, y_[s] = p.position[k].y, z_[s] = p.position[k].z;
        diameter_[s] = p.diameter[k];
        id_[s] = p.id[k];
        index_[s] = k;
        if (frozen) frozen_[s] = p.frozen[k];
      }
    });
  }

  // Marks the wide spheres (storage indices), whom find_partners then leaves out: their
  // pairs are found by find_wide_partners.
  void mark_wide(const std::vector<uint8_t>& wide_at) {
    wide_.resize(index_.size());
    for (size_t s = 0; s < index_.size(); ++s) wide_[s] = wide_at[index_[s]];
  }

  // Appends to `out` the pairs of wide sphere a (storage index) with every partner within
  // `reach` of touching, each as (the row of the lower id, the other), from the cells
  // within the reach plus the largest diameter (dmax) around a's; not those with a wide
  // partner of lower id (flagged in wide_at by storage index), whose own search finds
  // the pair.
  void find_wide_partners(const CellGrid& grid, const ParticleStore& p, uint32_t a, double reach, double dmax,
                          const std::vector<uint8_t>& wide_at, std::vector<std::pair<uint32_t, uint32_t>>& out) const {
    const Vec3 xa = p.position[a];
    const double da = p.diameter[a];
    const int64_t ida = p.id[a];
    const int span = static_cast<int>(std::ceil((dmax + reach) / grid.cell));
    const int cx = grid.coord(xa.x, grid.lo.x, grid.nx);
    const int cy = grid.coord(xa.y, grid.lo.y, grid.ny);
    const int cz = grid.coord(xa.z, grid.lo.z, grid.nz);
    const int x0 = std::max(0, cx - span), x1 = std::min(grid.nx - 1, cx + span);
    for (int z = std::max(0, cz - span); z <= std::min(grid.nz - 1, cz + span); ++z)
      for (int y = std::max(0, cy - span); y <= std::min(grid.ny - 1, cy + span); ++y) {
        const size_t row = (static_cast<size_t>(z) * grid.ny + y) * grid.nx;
        for (uint32_t s = grid.start[row + x0]; s < grid.start[row + x1 + 1]; ++s) {
          const uint32_t b = index_[s];
          if (b == a || (wide_at[b] && id_[s] < ida)) continue;
          const double dx = xa.x - x_[s], dy = xa.y - y_[s], dz = xa.z - z_[s];
          const double cut = 0.5 * (da + diameter_[s]) + reach;
          if (!(dx * dx + dy * dy + dz * dz < cut * cut)) continue;
          out.push_back(id_[s] > ida ? std::pair{a, b} : std::pair{b, a});
        }
      }
  }

  // Appends to `out` the pairs (a, b) of particle a (storage index) with the partners of
  // higher id within the cut, in the order met: the 27 cells around a's as 9 runs. Not
  // between two ghosts (another rank's pair) nor two frozen particles, nor with a wide
  // sphere (mark_wide). Branch-free: a candidate is written, and kept by advancing the
  // end (the tests are unpredictable).
  void find_partners(const CellGrid& grid, const ParticleStore& p, uint32_t a, bool a_ghost, size_t n_owned,
                     double skin, std::vector<std::pair<uint32_t, uint32_t>>& out) const {
    const Vec3 xa = p.position[a];
    const double da = p.diameter[a];
    const int64_t ida = p.id[a];
    const bool a_frozen = p.is_frozen(a);
    const int cx = grid.coord(xa.x, grid.lo.x, grid.nx);
    const int cy = grid.coord(xa.y, grid.lo.y, grid.ny);
    const int cz = grid.coord(xa.z, grid.lo.z, grid.nz);
    const int x0 = std::max(0, cx - 1), x1 = std::min(grid.nx - 1, cx + 1);
    std::array<std::pair<uint32_t, uint32_t>, 9> runs;
    size_t n_runs = 0, candidates = 0;
    for (int z = std::max(0, cz - 1); z <= std::min(grid.nz - 1, cz + 1); ++z)
      for (int y = std::max(0, cy - 1); y <= std::min(grid.ny - 1, cy + 1); ++y) {
        const size_t row = (static_cast<size_t>(z) * grid.ny + y) * grid.nx;
        runs[n_runs] = {grid.start[row + x0], grid.start[row + x1 + 1]};
        candidates += runs[n_runs].second - runs[n_runs].first;
        ++n_runs;
      }
    const size_t first = out.size();
    out.resize(first + candidates + 8);  // room for a whole vector past the last kept
    std::pair<uint32_t, uint32_t>* w = out.data() + first;
    const bool any_frozen = a_frozen && !frozen_.empty();
#ifdef GRANPACK_SIMD_PAIRS
    if (!any_frozen) {  // eight candidates a vector, the same tests in the same order
      const auto pair_a = _mm512_set1_epi64(static_cast<long long>(a));
      for (size_t r = 0; r < n_runs; ++r)
        for (uint32_t s = runs[r].first; s < runs[r].second; s += 8) {
          const auto live = static_cast<__mmask8>((1u << std::min(8u, runs[r].second - s)) - 1u);
          const __mmask8 keep = lanes_kept(xa, da, ida, a_ghost, n_owned, skin, s, live);
          // The masked forms: GCC 12's unmasked ones trip -Wmaybe-uninitialized.
          const __m512i b = _mm512_maskz_cvtepu32_epi64(live, _mm256_maskz_loadu_epi32(live, index_.data() + s));
          const __m512i pair = _mm512_or_si512(pair_a, _mm512_maskz_slli_epi64(live, b, 32));  // {a, b} in memory
          _mm512_storeu_si512(w, _mm512_maskz_compress_epi64(keep, pair));
          w += __builtin_popcount(keep);
        }
      out.resize(static_cast<size_t>(w - out.data()));
      return;
    }
#endif
    for (size_t r = 0; r < n_runs; ++r)
      for (uint32_t s = runs[r].first; s < runs[r].second; ++s) {
        const double dx = xa.x - x_[s], dy = xa.y - y_[s], dz = xa.z - z_[s];
        const double cut = 0.5 * (da + diameter_[s]) + skin;  // as norm2(xa - xb) < cut^2
        const uint32_t b = index_[s];
        const bool two_ghosts = a_ghost & (b >= n_owned);
        const bool two_frozen = any_frozen && frozen_[s] != 0;
        const bool wide = !wide_.empty() && wide_[s] != 0;
        const bool keep =
            (id_[s] > ida) & (dx * dx + dy * dy + dz * dz < cut * cut) & !two_ghosts & !two_frozen & !wide;
        *w = {a, b};
        w += keep;
      }
    out.resize(static_cast<size_t>(w - out.data()));
  }

 private:
#ifdef GRANPACK_SIMD_PAIRS
  // Which of the `live` candidates [s, s + 8) find_partners keeps (no frozen particles).
  __mmask8 lanes_kept(const Vec3& xa, double da, int64_t ida, bool a_ghost, size_t n_owned, double skin, uint32_t s,
                      __mmask8 live) const {
    using namespace simd;
    const V dx = sub(splat(xa.x), _mm512_maskz_loadu_pd(live, x_.data() + s));
    const V dy = sub(splat(xa.y), _mm512_maskz_loadu_pd(live, y_.data() + s));
    const V dz = sub(splat(xa.z), _mm512_maskz_loadu_pd(live, z_.data() + s));
    const V cut = add(mul(splat(0.5), add(splat(da), _mm512_maskz_loadu_pd(live, diameter_.data() + s))), splat(skin));
    __mmask8 keep = _mm512_mask_cmp_pd_mask(live, dot(dx, dy, dz, dx, dy, dz), mul(cut, cut), _CMP_LT_OQ);
    keep &= _mm512_mask_cmpgt_epi64_mask(live, _mm512_maskz_loadu_epi64(live, id_.data() + s), _mm512_set1_epi64(ida));
    if (a_ghost) {
      const __m256i b = _mm256_maskz_loadu_epi32(live, index_.data() + s);
      keep &= _mm256_mask_cmplt_epu32_mask(live, b, _mm256_set1_epi32(static_cast<int>(n_owned)));
    }
    if (!wide_.empty())
      keep &= static_cast<__mmask8>(
          ~_mm_mask_cmpneq_epi8_mask(live, _mm_maskz_loadu_epi8(live, wide_.data() + s), _mm_setzero_si128()));
    return keep;
  }
#endif
  std::vector<double> x_, y_, z_, diameter_;
  std::vector<int64_t> id_;
  std::vector<uint32_t> index_;
  std::vector<uint8_t> frozen_;  // empty without frozen particles
  std::vector<uint8_t> wide_;    // empty without wide spheres
};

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

void NeighborFinder::rebuild(ParticleStore& p, PairList& pairs, size_t n_owned, const std::vector<PairHistory>* carried,
                             bool keep_order) {
  ++rebuilds_;
  const size_t n = p.size();
  n_owned = std::min(n_owned, n);
  const bool ghosts = n_owned < n;
  const bool in_place = ghosts || keep_order;  // the store keeps its order

  // The histories to carry: from `carried` (by id pair, after a migration or a removal),
  // else from the old list itself, whose indices are those of the store before this
  // rebuild reorders it (particles inserted since are appended behind: they have none).
  const bool with_history = pairs.keeps_history();
  HistoryByIds by_ids;
  OldList old;
  auto history_fits = [&] {
    for (size_t c = 0; c < kHistoryChannels; ++c)
      if (pairs.keeps(c) && pairs.history[c].size() != pairs.size()) return false;
    return true;
  };
  if (with_history && carried) {
    by_ids = HistoryByIds(*carried);
  } else if (with_history && !pairs.i_offsets.empty() && pairs.i_offsets.size() - 1 <= n &&
             pairs.touching.size() == pairs.size() && history_fits()) {
    old.offsets = std::move(pairs.i_offsets);
    old.j = std::move(pairs.j);
    old.touching = std::move(pairs.touching);
    for (size_t c = 0; c < kHistoryChannels; ++c)
      if (pairs.keeps(c)) old.history[c] = std::move(pairs.history[c]);
  }

  double dmax = 0.0;
  for (double d : p.diameter) dmax = std::max(dmax, d);
  CellGrid grid = make_grid(p, std::max(dmax + skin_, 1e-12));
  const size_t ncells = static_cast<size_t>(grid.nx) * grid.ny * grid.nz;

  // Counting sort by cell; stable, so the order depends only on positions.
  std::vector<uint32_t> cell_of(n);
  parallel_parts(tbb::blocked_range<size_t>(0, n, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) cell_of[k] = static_cast<uint32_t>(grid.index(p.position[k]));
  });
  grid.start.assign(ncells + 1, 0);
  for (uint32_t c : cell_of) ++grid.start[c + 1];
  std::partial_sum(grid.start.begin(), grid.start.end(), grid.start.begin());
  std::vector<uint32_t> order(n);  // sorted position -> storage index before the rebuild
  if (!in_place) {
    std::vector<uint32_t> fill(grid.start.begin(), grid.start.end() - 1);
    for (size_t k = 0; k < n; ++k) order[fill[cell_of[k]]++] = static_cast<uint32_t>(k);
    p.permute(order);
  } else {
    // Keep the store's order (owned first, then ghosts); the cells index into `order`.
    std::vector<uint32_t> fill(grid.start.begin(), grid.start.end() - 1);
    for (size_t k = 0; k < n; ++k) order[fill[cell_of[k]]++] = static_cast<uint32_t>(k);
  }
  choose_wide(p, n_owned);
  // Pair search in fixed chunks, concatenated in chunk order: thread-count independent.
  constexpr size_t kChunk = 512;
  const size_t nchunks = (n + kChunk - 1) / kChunk;
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> found(nchunks);
  CellOrderFields fields(p, order, in_place);
  // The wide spheres' pairs first, by the row of their lower id (a handful of spheres in
  // a pour): the rows then take them with their own.
  const std::vector<uint8_t>& is_wide = wide_at_;
  std::vector<std::pair<uint32_t, uint32_t>> wide_pairs;
  std::vector<uint32_t> wide_offsets;
  if (!wide_.empty()) {
    for (uint32_t a : wide_) fields.find_wide_partners(grid, p, a, wide_reach(), dmax, is_wide, wide_pairs);
  }
  if (static_cast<double>(wide_pairs.size()) > kWidePairsPerSphere * static_cast<double>(n_owned)) {
    forget_wide();  // crowded: the list would grow more than the rebuilds shrink
    wide_pairs.clear();
  }
  if (!wide_.empty()) {
    fields.mark_wide(is_wide);
    std::sort(wide_pairs.begin(), wide_pairs.end());  // by row (then storage index: sorted by id below)
    wide_offsets.assign(n + 1, 0);
    for (const auto& [a, b] : wide_pairs) ++wide_offsets[a + 1];
    std::partial_sum(wide_offsets.begin(), wide_offsets.end(), wide_offsets.begin());
  }
  // Over the chunks with grain 1: the team, or TBB, takes them one by one.
  parallel_parts(tbb::blocked_range<size_t>(0, nchunks, 1), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t c = r.begin(); c < r.end(); ++c) {
      auto& out = found[c];
      for (size_t a = c * kChunk; a < std::min(n, (c + 1) * kChunk); ++a) {
        const size_t first = out.size();
        if (is_wide.empty() || !is_wide[a])
          fields.find_partners(grid, p, static_cast<uint32_t>(a), a >= n_owned, n_owned, skin_, out);
        if (!wide_offsets.empty())
          out.insert(out.end(), wide_pairs.begin() + wide_offsets[a], wide_pairs.begin() + wide_offsets[a + 1]);
        // The particle's pairs by partner id (a handful: insertion sort).
        for (size_t e = first + 1; e < out.size(); ++e)
          for (size_t f = e; f > first && p.id[out[f].second] < p.id[out[f - 1].second]; --f)
            std::swap(out[f], out[f - 1]);
      }
    }
  });
  std::vector<size_t> start(nchunks + 1, 0);
  for (size_t c = 0; c < nchunks; ++c) start[c + 1] = start[c] + found[c].size();
  const size_t total = start[nchunks];
  pairs.i.resize(total);
  pairs.j.resize(total);
  parallel_parts(tbb::blocked_range<size_t>(0, nchunks, 1), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t c = r.begin(); c < r.end(); ++c)
      for (size_t w = start[c]; const auto& [a, b] : found[c]) {
        pairs.i[w] = a;
        pairs.j[w] = b;
        ++w;
      }
  });
  pairs.result.assign(total, ContactForce{});
  pairs.results_in_copies = false;
  pairs.touching.assign(total, 0);
  for (size_t c = 0; c < kHistoryChannels; ++c) {
    if (pairs.keeps(c))
      pairs.history[c].assign(total, Vec3{});
    else
      pairs.history[c].clear();
  }
  if (with_history) {
    // The index before the rebuild of the particle now at storage index s.
    auto before = [&](uint32_t s) { return in_place ? s : order[s]; };
    parallel_parts(tbb::blocked_range<size_t>(0, total, 4096), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t k = r.begin(); k < r.end(); ++k) {
        const uint32_t a = pairs.i[k], b = pairs.j[k];
        const Carried h = carried ? by_ids.find(p.id[a], p.id[b]) : old.find(before(a), before(b));
        if (!h.found) continue;
        pairs.set_history(k, h.history);
        pairs.touching[k] = 1;
      }
    });
  }

  build_pair_entries(p, pairs);
  x_at_build_ = p.position;
  pairs.gap_at_build.resize(total);
  parallel_parts(tbb::blocked_range<size_t>(0, total, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      const uint32_t a = pairs.i[k], b = pairs.j[k];
      const double gap = std::sqrt(norm2(p.position[a] - p.position[b])) - 0.5 * (p.diameter[a] + p.diameter[b]);
      pairs.gap_at_build[k] = static_cast<float>(gap - kMoveMargin);
    }
  });
  pairs.moved.assign(n, 0.0f);  // at the build positions
  pairs.moves_valid = false;    // until the step's neighbour stage says so
}

void build_pair_entries(const ParticleStore& p, PairList& pairs) {
  const size_t n = p.size();
  const size_t total = pairs.size();
  pairs.partner_span = 0;
  for (size_t k = 0; k < total; ++k) {
    if (k > 0 && pairs.i[k] < pairs.i[k - 1]) throw std::invalid_argument("pair list not sorted by i");
    const uint32_t a = pairs.i[k], b = pairs.j[k];
    pairs.partner_span = std::max<size_t>(pairs.partner_span, a > b ? a - b : b - a);
  }
  // The pairs are sorted by i: a's row starts at the first pair whose i is at least a.
  pairs.i_offsets.resize(n + 1);
  parallel_parts(tbb::blocked_range<size_t>(0, total + 1, 8192), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      const size_t from = k == 0 ? 0 : pairs.i[k - 1] + 1, to = k == total ? n : pairs.i[k];
      for (size_t a = from; a <= to; ++a) pairs.i_offsets[a] = static_cast<uint32_t>(k);
    }
  });
  pairs.j_offsets.assign(n + 1, 0);
  // Counted and filled in parallel: each particle's j entries arrive in any order, and
  // the sort below by partner id (unique within a particle's entries) fixes it. On one
  // thread without the atomic operations (a locked add costs ten plain ones).
  const bool one_thread = tbb::this_task_arena::max_concurrency() == 1;
  auto bump = [one_thread](uint32_t& c) {
    return one_thread ? c++ : std::atomic_ref<uint32_t>(c).fetch_add(1, std::memory_order_relaxed);
  };
  parallel_parts(tbb::blocked_range<size_t>(0, total, 8192), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) bump(pairs.j_offsets[pairs.j[k] + 1]);
  });
  std::partial_sum(pairs.j_offsets.begin(), pairs.j_offsets.end(), pairs.j_offsets.begin());
  pairs.j_entries.resize(total);
  {
    std::vector<uint32_t> fill(pairs.j_offsets.begin(), pairs.j_offsets.end() - 1);
    parallel_parts(tbb::blocked_range<size_t>(0, total, 8192), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t k = r.begin(); k < r.end(); ++k) pairs.j_entries[bump(fill[pairs.j[k]])] = static_cast<uint32_t>(k);
    });
  }
  parallel_parts(tbb::blocked_range<size_t>(0, n, 1024), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a)
      std::sort(pairs.j_entries.begin() + pairs.j_offsets[a], pairs.j_entries.begin() + pairs.j_offsets[a + 1],
                [&](uint32_t x, uint32_t y) { return p.id[pairs.i[x]] < p.id[pairs.i[y]]; });
  });
  pairs.close.renew();
  pairs.row_sums.assign(n, ForceRecord{});
  // A list restored without some channel's history starts that channel at rest.
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (pairs.keeps(c)) pairs.history[c].resize(total);
  if (pairs.keeps(kRolling)) {
    pairs.roll_torque.assign(total, Vec3{});
    pairs.partial_roll.assign(n, Vec3{});
  }
}

namespace {

// Each particle's close gap (ClosePairs): the common `gap`, wider for a particle whose
// present speed would carry it 0.49 of that within kCloseLifeSteps steps of `dt`,
// unbounded for a ghost (from n_owned on).
std::vector<double> close_gaps(const ParticleStore& p, double gap, double dt, size_t n_owned) {
  std::vector<double> g(p.size());
  const double horizon = kCloseLifeSteps * dt / 0.49;
  parallel_parts(tbb::blocked_range<size_t>(0, p.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a)
      g[a] = a >= n_owned ? INFINITY : std::max(gap, std::sqrt(norm2(p.velocity[a])) * horizon);
  });
  return g;
}

// The close pairs of the list at the present positions (a distance that is not a number
// counts as close, as the kernel's test counts it as touching); those left out are apart,
// and lose what they held as a contact. On the step's thread team: it runs inside the
// pair stage.
void sort_out_close_pairs(const ParticleStore& p, PairList& pl, double gap, double dt, size_t n_owned) {
  const size_t n = p.size(), m = pl.size();
  pl.settle_results();  // from the copies about to be replaced
  ClosePairs& c = pl.close;
  const std::vector<double> g = close_gaps(p, gap, dt, n_owned);
  std::vector<uint8_t> is_close(m);
  std::vector<uint32_t> close_index(m);  // pair k's index among the close pairs, where close
  c.offsets.assign(n + 1, 0);
  parallel_parts(tbb::blocked_range<size_t>(0, n, 512), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a) {
      uint32_t count = 0;
      for (uint32_t k = pl.i_offsets[a]; k < pl.i_offsets[a + 1]; ++k) {
        const uint32_t b = pl.j[k];
        const double reach = 0.5 * (p.diameter[a] + p.diameter[b]) + 0.5 * (g[a] + g[b]);
        is_close[k] = !(norm2(p.position[a] - p.position[b]) >= reach * reach);
        count += is_close[k];
        if (!is_close[k] && pl.touching[k]) {
          pl.touching[k] = 0;
          pl.result[k] = ContactForce{};
          if (pl.keeps(kSliding)) pl.history[kSliding][k] = Vec3{};  // the other channels' stages clear theirs
        }
      }
      c.offsets[a + 1] = count;
    }
  });
  std::partial_sum(c.offsets.begin(), c.offsets.end(), c.offsets.begin());
  const size_t total = c.offsets[n];
  c.i.resize(total), c.j.resize(total), c.k.resize(total), c.touching.resize(total);
  c.j_offsets.assign(n + 1, 0);
  parallel_parts(tbb::blocked_range<size_t>(0, n, 512), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a) {
      uint32_t q = c.offsets[a];
      for (uint32_t k = pl.i_offsets[a]; k < pl.i_offsets[a + 1]; ++k) {
        if (!is_close[k]) continue;
        c.i[q] = pl.i[k], c.j[q] = pl.j[k], c.k[q] = k, c.touching[q] = pl.touching[k];
        close_index[k] = q++;
      }
      uint32_t as_j = 0;
      for (uint32_t e = pl.j_offsets[a]; e < pl.j_offsets[a + 1]; ++e) as_j += is_close[pl.j_entries[e]];
      c.j_offsets[a + 1] = as_j;
    }
  });
  std::partial_sum(c.j_offsets.begin(), c.j_offsets.end(), c.j_offsets.begin());
  c.j_results.resize(total), c.j_slot.resize(total), c.fn.resize(m);
  parallel_parts(tbb::blocked_range<size_t>(0, n, 512), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a) {
      uint32_t q = c.j_offsets[a];
      for (uint32_t e = pl.j_offsets[a]; e < pl.j_offsets[a + 1]; ++e) {
        const uint32_t k = pl.j_entries[e];
        if (!is_close[k]) continue;
        c.j_results[q] = {pl.result[k].force, pl.result[k].n_cross_ft};
        c.j_slot[close_index[k]] = q++;
      }
    }
  });
  c.x_ref = p.position;
  c.move_limit2.resize(n);
  for (size_t a = 0; a < n; ++a) c.move_limit2[a] = (0.49 * g[a]) * (0.49 * g[a]);
  c.gap = gap;
  c.evaluations = 0;
  ++c.builds;
  c.valid = true;
}

}  // namespace

bool use_close_pairs(const ParticleStore& p, PairList& pairs, double gap, double dt, size_t n_owned) {
  ClosePairs& c = pairs.close;
  if (c.off || !(gap > 0.0) || pairs.i_offsets.size() != p.size() + 1) return c.valid = false;
  n_owned = std::min(n_owned, p.size());
  if (c.valid && c.gap == gap && c.x_ref.size() == p.size() && c.move_limit2.size() == p.size() &&
      !some_moved_past_limits(p, n_owned, c.x_ref, c.move_limit2)) {
    ++c.evaluations;
    return true;
  }
  if (c.valid && c.evaluations < kCloseMinEvaluations) {
    c.off = c.gave_up = true;
    return c.valid = false;
  }
  sort_out_close_pairs(p, pairs, gap, dt, n_owned);
  ++c.evaluations;
  return true;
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

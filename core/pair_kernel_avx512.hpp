#pragma once
// The frictional pair kernel with AVX-512, in two passes over each stretch of 128 listed
// pairs: the contact test on eight consecutive pairs per vector, which packs the touching
// ones; then the law on those, eight per vector (pairs merely near cost only the test, and
// the law's vectors are full whatever the share that touch).
// Every lane does the scalar law's operations in the scalar law's order (SpringDashpot::
// evaluate; IEEE add, multiply, divide and square root round alike in vector and scalar
// form, and the build forbids FMA contraction), so the results are the scalar kernel's to
// the bit: tests/core/simd_pairs_test.cpp checks it. Built only when the compiler targets
// AVX-512 (GRANPACK_NATIVE on such a machine, GRANPACK_SIMD on); evaluate_pairs is the
// reference and the fallback (frozen particles, frictionless scenes, other processors).
#include <tbb/blocked_range.h>

#include <algorithm>
#include <atomic>
#include <optional>
#include <vector>

#include "core/contact_law.hpp"
#include "core/container.hpp"
#include "core/kernels.hpp"
#include "core/neighbor.hpp"
#include "core/particles.hpp"

#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__AVX512BW__) && !defined(GRANPACK_NO_SIMD)
#define GRANPACK_SIMD_PAIRS 1
#include <immintrin.h>
#endif

namespace granpack {

#ifdef GRANPACK_SIMD_PAIRS
constexpr bool kSimdPairs = true;

namespace simd {

using V = __m512d;
inline V add(V a, V b) { return _mm512_add_pd(a, b); }
inline V sub(V a, V b) { return _mm512_sub_pd(a, b); }
inline V mul(V a, V b) { return _mm512_mul_pd(a, b); }
inline V div(V a, V b) { return _mm512_div_pd(a, b); }
inline V splat(double x) { return _mm512_set1_pd(x); }
// Through the masked form: GCC 12's _mm512_sqrt_pd trips -Wmaybe-uninitialized.
inline V sqrt(V x) { return _mm512_mask_sqrt_pd(x, 0xFF, x); }
// Shuffles through their masked forms, for the same reason (GCC 12 warns on the plain
// forms' undefined start; a full mask emits the plain instruction).
inline V unpacklo(V a, V b) { return _mm512_mask_unpacklo_pd(a, 0xFF, a, b); }
inline V unpackhi(V a, V b) { return _mm512_mask_unpackhi_pd(a, 0xFF, a, b); }
template <int kLanes>
inline V shuffle_lanes(V a, V b) {  // 128-bit lanes of a and b, as _mm512_shuffle_f64x2
  return _mm512_mask_shuffle_f64x2(a, 0xFF, a, b, kLanes);
}
template <int kHalf>
inline __m256d half(V a) {  // GCC 12's casts to 256 bits are this extract's plain form
  return _mm512_maskz_extractf64x4_pd(0xF, a, kHalf);
}
// x*x + y*y + z*z in Vec3's dot order.
inline V dot(V ax, V ay, V az, V bx, V by, V bz) { return add(add(mul(ax, bx), mul(ay, by)), mul(az, bz)); }
inline V neg(V x) {
  return _mm512_castsi512_pd(
      _mm512_xor_si512(_mm512_castpd_si512(x), _mm512_set1_epi64(static_cast<long long>(1ull << 63))));
}
inline V fabs(V x) {
  return _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(x), _mm512_set1_epi64(0x7fffffffffffffffLL)));
}

// Eight indices, one a lane, valid in every lane: `from` itself where all eight are
// live, else a copy with 0 in the dead lanes.
class LaneIndices {
 public:
  [[gnu::always_inline]] LaneIndices(const uint32_t* from, __mmask8 live) : at_(from) {
    if (live != 0xFF) {
      _mm256_store_si256(reinterpret_cast<__m256i*>(copy_), _mm256_maskz_loadu_epi32(live, from));
      at_ = copy_;
    }
  }
  uint32_t operator[](unsigned l) const { return at_[l]; }

 private:
  const uint32_t* at_;
  alignas(32) uint32_t copy_[8];
};

// A Vec3 field of eight particles (or pairs), its x, y and z a vector each: eight loads
// and a transpose in registers. On Zen 5 a gather of eight doubles costs about 15 cycles
// where eight scalar loads cost 4: a Vec3 field's three gathers 15 ns, this 6.5 ns
// (granpack-load-benchmark; the settled pack's pair stage 1.63 -> 1.37 s per 5,000 steps,
// docs/BENCHMARKS.md). The loads are masked to three doubles, so the last element's read
// stays inside its array.
struct Xyz {
  V x, y, z;
};
// Inlined always: a call per field costs the pair stage 17 % (the compiler's own choice
// once the walls used it too).
[[gnu::always_inline]] inline Xyz load_vec3s(const Vec3* base, const LaneIndices& at) {
  auto pair = [&](unsigned lo, unsigned hi) {  // x y z 0 of lane lo | of lane hi
    const V low = _mm512_maskz_loadu_pd(0x7, &base[at[lo]].x);
    return _mm512_mask_insertf64x4(low, 0xFF, low, _mm256_maskz_loadu_pd(0x7, &base[at[hi]].x), 1);
  };
  const V p0 = pair(0, 4), p1 = pair(1, 5), p2 = pair(2, 6), p3 = pair(3, 7);
  const V t0 = unpacklo(p0, p1), t1 = unpackhi(p0, p1);  // x0 x1 z0 z1 | x4 x5 z4 z5; y0 y1 0 0 | y4 y5 0 0
  const V t2 = unpacklo(p2, p3), t3 = unpackhi(p2, p3);
  const __m512i low = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13), high = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  return {_mm512_permutex2var_pd(t0, low, t2), _mm512_permutex2var_pd(t1, low, t3),
          _mm512_permutex2var_pd(t0, high, t2)};
}
// One double (or float) of eight particles, by eight scalar loads (cheaper than a gather).
[[gnu::always_inline]] inline V load_doubles(const double* base, const LaneIndices& at) {
  return _mm512_setr_pd(base[at[0]], base[at[1]], base[at[2]], base[at[3]], base[at[4]], base[at[5]], base[at[6]],
                        base[at[7]]);
}
[[gnu::always_inline]] inline __m256 load_floats(const float* base, const LaneIndices& at) {
  return _mm256_setr_ps(base[at[0]], base[at[1]], base[at[2]], base[at[3]], base[at[4]], base[at[5]], base[at[6]],
                        base[at[7]]);
}
// Eight consecutive Vec3 (the first `n` of them; the others 0) as their x, y and z
// lanes: three loads and permutes.
inline Xyz load_xyz(const Vec3* a, unsigned n = 8) {
  const double* d = &a->x;
  const unsigned doubles = 3 * n;
  auto part = [&](unsigned from) {  // the mask of doubles [from, from + 8) among the first `doubles`
    const unsigned k = doubles > from ? std::min(8u, doubles - from) : 0u;
    return static_cast<__mmask8>((1u << k) - 1u);
  };
  const V a0 = _mm512_maskz_loadu_pd(part(0), d), a1 = _mm512_maskz_loadu_pd(part(8), d + 8),
          a2 = _mm512_maskz_loadu_pd(part(16), d + 16);
  // Component c of record r is element 3r + c of a0:a1:a2: the first five or six from
  // a0:a1 (indices below 16), the rest from a2.
  auto pick = [&](__m512i from01, __m512i from2) {
    return _mm512_permutex2var_pd(_mm512_permutex2var_pd(a0, from01, a1), from2, a2);
  };
  return {pick(_mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0), _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13)),
          pick(_mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0), _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14)),
          pick(_mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0), _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15))};
}

// The law's scale factor sqrt(overlap / d) per lane: none for Hooke, Hertz's for Hertz.
template <class Factor>
struct VectorFactor;
template <>
struct VectorFactor<HookeFactor> {
  static constexpr bool kScales = false;
  static V scale(V, V) { return splat(1.0); }
};
template <>
struct VectorFactor<HertzFactor> {
  static constexpr bool kScales = true;
  static V scale(V overlap, V d) { return simd::sqrt(div(overlap, d)); }
};

// The pairs in contact of a stretch of the list, packed: the law then runs on full
// vectors whatever the share of the listed pairs that touch. Each array has room for a
// whole vector stored past the last entry (the packing stores whole registers: the
// compress-to-memory form is slow on some processors). 128 listed pairs a stretch: fewer
// part-filled vectors than with 64 (the settled pack's pair stage 4-5 % faster; 256 no
// better).
struct Touching {
  static constexpr unsigned kStretch = 128;
  alignas(64) double dx[kStretch + 8], dy[kStretch + 8], dz[kStretch + 8], rsq[kStretch + 8], ra[kStretch + 8],
      rb[kStretch + 8];
  alignas(64) uint32_t k[kStretch + 16], i[kStretch + 16], j[kStretch + 16];
  alignas(64) uint32_t slot[kStretch + 16];  // over the close pairs: their j_slot
  unsigned n = 0;
};

// The pairs a pass runs over: the whole list (a pair's place q in it is its index k), or
// its close pairs (k read from the close set, whose flags copy the list's: a change is
// written through; and whose copies of the results in the gather's order are kept).
struct PairSpan {
  const uint32_t* i;
  const uint32_t* j;
  uint8_t* touching;
  const uint32_t* k;  // null: the whole list
  const uint32_t* slot = nullptr;
  PairForce* j_results = nullptr;
  Vec3* fn = nullptr;  // non-null: the results kept in the copies, the normal forces here by k
  static PairSpan whole(PairList& pl) { return {pl.i.data(), pl.j.data(), pl.touching.data(), nullptr}; }
  static PairSpan close(ClosePairs& c, bool results_in_copies) {
    return {c.i.data(),
            c.j.data(),
            c.touching.data(),
            c.k.data(),
            c.j_slot.data(),
            c.j_results.data(),
            results_in_copies ? c.fn.data() : nullptr};
  }
  uint32_t index(uint32_t q) const { return k ? k[q] : q; }
};

// The contact test of eight pairs (i, j) per lane: their separation, radii and whether
// they touch (unless rsq >= radsum^2, as the scalar test: a NaN distance touches).
struct LaneTest {
  V dx, dy, dz, rsq, ra, rb;
  __mmask8 touch;
};
inline LaneTest contact_test(const ParticleStore& p, const uint32_t* i, const uint32_t* j, __mmask8 live) {
  const LaneIndices ii(i, live), jj(j, live);
  const Xyz xi = load_vec3s(p.position.data(), ii), xj = load_vec3s(p.position.data(), jj);
  LaneTest c;
  c.dx = sub(xi.x, xj.x), c.dy = sub(xi.y, xj.y), c.dz = sub(xi.z, xj.z);
  c.rsq = dot(c.dx, c.dy, c.dz, c.dx, c.dy, c.dz);
  const V half = splat(0.5);
  c.ra = mul(half, load_doubles(p.diameter.data(), ii)), c.rb = mul(half, load_doubles(p.diameter.data(), jj));
  const V radsum = add(c.ra, c.rb);
  c.touch = _mm512_mask_cmp_pd_mask(live, c.rsq, mul(radsum, radsum), _CMP_NGE_UQ);
  return c;
}
// The touching lanes of a test appended to `t`, with their pair indices kk (and slots).
inline void pack_touching(const LaneTest& c, __m256i kk, __m256i ii, __m256i jj, Touching& t,
                          const __m256i* slots = nullptr) {
  const __mmask8 touch = c.touch;
  const unsigned n = t.n;
  _mm512_storeu_pd(t.dx + n, _mm512_maskz_compress_pd(touch, c.dx));
  _mm512_storeu_pd(t.dy + n, _mm512_maskz_compress_pd(touch, c.dy));
  _mm512_storeu_pd(t.dz + n, _mm512_maskz_compress_pd(touch, c.dz));
  _mm512_storeu_pd(t.rsq + n, _mm512_maskz_compress_pd(touch, c.rsq));
  _mm512_storeu_pd(t.ra + n, _mm512_maskz_compress_pd(touch, c.ra));
  _mm512_storeu_pd(t.rb + n, _mm512_maskz_compress_pd(touch, c.rb));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(t.k + n), _mm256_maskz_compress_epi32(touch, kk));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(t.i + n), _mm256_maskz_compress_epi32(touch, ii));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(t.j + n), _mm256_maskz_compress_epi32(touch, jj));
  if (slots) _mm256_storeu_si256(reinterpret_cast<__m256i*>(t.slot + n), _mm256_maskz_compress_epi32(touch, *slots));
  t.n = n + static_cast<unsigned>(__builtin_popcount(touch));
}

// Lanes [q, q + 8) of the span: the contact test, the touching flags (and the clearing of
// contacts that opened), and the touching lanes appended to `t`.
inline void test_block(const ParticleStore& p, PairList& pl, const PairSpan& s, uint32_t q, __mmask8 live,
                       Touching& t) {
  const __m256i ii = _mm256_maskz_loadu_epi32(live, s.i + q);
  const __m256i jj = _mm256_maskz_loadu_epi32(live, s.j + q);
  const LaneTest c = contact_test(p, s.i + q, s.j + q, live);
  const __mmask8 touch = c.touch;

  const __m128i was = _mm_maskz_loadu_epi8(live, s.touching + q);
  const unsigned had = _mm_mask_cmpneq_epi8_mask(live, was, _mm_setzero_si128());
  _mm_mask_storeu_epi8(s.touching + q, live, _mm_maskz_set1_epi8(touch, 1));
  for (unsigned opened = had & ~static_cast<unsigned>(touch) & live; opened; opened &= opened - 1) {
    const uint32_t k = s.index(q + static_cast<unsigned>(__builtin_ctz(opened)));
    pl.result[k] = ContactForce{};
    pl.history[kSliding][k] = Vec3{};
    if (s.k) {
      pl.touching[k] = 0;
      s.j_results[s.slot[q + static_cast<unsigned>(__builtin_ctz(opened))]] = PairForce{};
    }
  }
  if (s.k)
    for (unsigned closed = touch & ~had; closed; closed &= closed - 1)
      pl.touching[s.k[q + static_cast<unsigned>(__builtin_ctz(closed))]] = 1;
  if (!touch) return;
  if (s.k) {
    const __m256i slots = _mm256_maskz_loadu_epi32(live, s.slot + q);
    pack_touching(c, _mm256_maskz_loadu_epi32(live, s.k + q), ii, jj, t, &slots);
  } else {
    pack_touching(c,
                  _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(q)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)),
                  ii, jj, t);
  }
}

// The pairs of a stretch of the whole list whose contact test is due (those whose gap at
// the rebuild may have closed, and those touching at the last evaluation), packed.
struct Due {
  alignas(64) uint32_t q[Touching::kStretch + 16], i[Touching::kStretch + 16], j[Touching::kStretch + 16],
      was[Touching::kStretch + 16];
  unsigned n = 0;
};

// Lanes [q, q + 8) of the whole list: the lanes whose test is due appended to `d`. A pair
// is skipped where its gap at the rebuild exceeds the moves of its two particles since
// (PairList::gap_at_build, moved: both rounded by kMoveMargin): it is apart now, and it
// was at the last evaluation, so its flag and result are already those of a pair apart.
inline void sort_out_due(const PairList& pl, uint32_t q, __mmask8 live, Due& d) {
  const __m256i ii = _mm256_maskz_loadu_epi32(live, pl.i.data() + q);
  const __m256i jj = _mm256_maskz_loadu_epi32(live, pl.j.data() + q);
  const __m256 moves = _mm256_add_ps(load_floats(pl.moved.data(), LaneIndices(pl.i.data() + q, live)),
                                     load_floats(pl.moved.data(), LaneIndices(pl.j.data() + q, live)));
  const __m256 gap = _mm256_maskz_loadu_ps(live, pl.gap_at_build.data() + q);
  const __mmask8 apart = _mm256_mask_cmp_ps_mask(live, gap, moves, _CMP_GT_OQ);  // a NaN is due
  const __m128i was = _mm_maskz_loadu_epi8(live, pl.touching.data() + q);
  const auto had = static_cast<__mmask8>(_mm_mask_cmpneq_epi8_mask(live, was, _mm_setzero_si128()));
  const auto due = static_cast<__mmask8>(live & (had | static_cast<__mmask8>(~apart)));
  if (!due) return;
  const __m256i qq =
      _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(q)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  auto put = [&](uint32_t* to, __m256i v) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(to + d.n), _mm256_maskz_compress_epi32(due, v));
  };
  put(d.q, qq), put(d.i, ii), put(d.j, jj), put(d.was, _mm256_maskz_set1_epi32(had, 1));
  d.n += static_cast<unsigned>(__builtin_popcount(due));
}

// The contact test on due lanes [u, u + 8) of `d` (`live` of them), as test_block makes
// it on the whole list: flags, the clearing of contacts that opened, the touching lanes
// appended to `t`.
inline void test_due(const ParticleStore& p, PairList& pl, const Due& d, unsigned u, __mmask8 live, Touching& t) {
  const __m256i ii = _mm256_maskz_loadu_epi32(live, d.i + u);
  const __m256i jj = _mm256_maskz_loadu_epi32(live, d.j + u);
  const LaneTest c = contact_test(p, d.i + u, d.j + u, live);
  const __mmask8 touch = c.touch;
  const __mmask8 had =
      _mm256_mask_test_epi32_mask(live, _mm256_maskz_loadu_epi32(live, d.was + u), _mm256_set1_epi32(1));
  for (unsigned changed = (had ^ touch) & live; changed; changed &= changed - 1) {
    const unsigned l = static_cast<unsigned>(__builtin_ctz(changed));
    const uint32_t k = d.q[u + l];
    pl.touching[k] = static_cast<uint8_t>((touch >> l) & 1u);
    if (!pl.touching[k]) {
      pl.result[k] = ContactForce{};
      pl.history[kSliding][k] = Vec3{};
    }
  }
  if (touch) pack_touching(c, _mm256_maskz_loadu_epi32(live, d.q + u), ii, jj, t);
}

// One contact per lane, as the law sees it (ContactInput), with its tangential history.
struct LaneContact {
  V dx, dy, dz, rsq, radsum, scale_length;
  V vrx, vry, vrz, wsx, wsy, wsz, meff;
  V sx, sy, sz;
};
// What the law gives per lane: the force on i, n x F_t, the normal force, the history.
struct LaneResult {
  V fx, fy, fz, nx, ny, nz, fnx, fny, fnz, sx, sy, sz;
  V r;  // |del|
};

// The scalar law's slip test, |F_t| > fn_cap with |F_t| = sqrt(fs2), without waiting on
// the square root where it can: the square root ends the law's longest chain (a fifth of
// the law's samples sat on the comparison after it). Outside a band of 16 units in the
// last place around fn_cap^2, fs2 against fn_cap^2 gives the same answer (the square root
// and the product each round by half a unit); within it, or where fn_cap^2 is not well
// above the normal range, or not a number, the square root decides. |F_t| is computed
// where some lane slips (its ratio needs it) or is unsure: the same lanes slip as in the
// scalar law, with the same |F_t|.
struct SlipTest {
  __mmask8 slip;
  V fs_mag;  // sqrt(fs2), where slip is not empty
};
inline SlipTest slip_test(V fs2, V fn_cap, __mmask8 live) {
  constexpr double kBand = 8.0 * 2.220446049250313e-16;  // 8 DBL_EPSILON: 1 +- kBand are exact
  const V cap2 = mul(fn_cap, fn_cap);
  const __mmask8 sure = _mm512_mask_cmp_pd_mask(live, cap2, splat(1e-300), _CMP_GE_OQ);
  const __mmask8 above = _mm512_mask_cmp_pd_mask(sure, fs2, mul(cap2, splat(1.0 + kBand)), _CMP_GT_OQ);
  const __mmask8 below = _mm512_mask_cmp_pd_mask(sure, fs2, mul(cap2, splat(1.0 - kBand)), _CMP_LT_OQ);
  const auto unsure = static_cast<__mmask8>(live & ~(above | below));
  SlipTest t{above, _mm512_setzero_pd()};
  if (t.slip | unsure) {
    t.fs_mag = simd::sqrt(fs2);
    t.slip |= _mm512_mask_cmp_pd_mask(unsure, t.fs_mag, fn_cap, _CMP_GT_OQ);
  }
  return t;
}

// SpringDashpot::evaluate on the `live` lanes, operation for operation.
template <class Factor, bool kUpdate>
inline LaneResult law_lanes(const SpringDashpot<Factor, true>& law, double dt, const LaneContact& c, __mmask8 live) {
  using VF = VectorFactor<Factor>;
  const V zero = _mm512_setzero_pd();
  const V dx = c.dx, dy = c.dy, dz = c.dz, rsq = c.rsq;
  const V r = simd::sqrt(rsq);
  const V one = splat(1.0);
  const V rinv = div(one, r), rsqinv = div(one, rsq);
  const V vnnr = dot(c.vrx, c.vry, c.vrz, dx, dy, dz);
  const V damp = mul(mul(mul(c.meff, splat(law.gamma_n())), vnnr), rsqinv);
  const V overlap = sub(c.radsum, r);
  V ccel = sub(mul(mul(splat(law.kn()), overlap), rinv), damp);
  V poly;
  if constexpr (VF::kScales) {
    poly = VF::scale(overlap, c.scale_length);
    ccel = mul(ccel, poly);
  }
  const V fnx = mul(dx, ccel), fny = mul(dy, ccel), fnz = mul(dz, ccel);
  const V vs = mul(vnnr, rsqinv);
  const V vtx = sub(c.vrx, mul(dx, vs)), vty = sub(c.vry, mul(dy, vs)), vtz = sub(c.vrz, mul(dz, vs));
  const V wrx = mul(c.wsx, rinv), wry = mul(c.wsy, rinv), wrz = mul(c.wsz, rinv);
  const V vtrx = sub(vtx, sub(mul(dz, wry), mul(dy, wrz)));
  const V vtry = sub(vty, sub(mul(dx, wrz), mul(dz, wrx)));
  const V vtrz = sub(vtz, sub(mul(dy, wrx), mul(dx, wry)));

  V sx = c.sx, sy = c.sy, sz = c.sz;
  const V vdt = splat(dt);
  if constexpr (kUpdate) {
    sx = add(sx, mul(vtrx, vdt));
    sy = add(sy, mul(vtry, vdt));
    sz = add(sz, mul(vtrz, vdt));
  }
  // The scalar law tests |s| != 0; sqrt is zero exactly at zero, so |s|^2 != 0 says the same.
  const V shr2 = dot(sx, sy, sz, sx, sy, sz);
  if constexpr (kUpdate) {
    const V sd = mul(dot(sx, sy, sz, dx, dy, dz), rsqinv);
    sx = sub(sx, mul(dx, sd));
    sy = sub(sy, mul(dy, sd));
    sz = sub(sz, mul(dz, sd));
  }
  const V kt = splat(law.kt());
  const V mg = mul(c.meff, splat(law.gamma_t()));
  // -poly as the scalar law's negation: the sign flipped, a NaN's too (a multiplication by
  // -1 would pass a NaN through unchanged).
  const V npoly = VF::kScales ? neg(poly) : splat(-1.0);
  V fsx = mul(npoly, add(mul(kt, sx), mul(mg, vtrx)));
  V fsy = mul(npoly, add(mul(kt, sy), mul(mg, vtry)));
  V fsz = mul(npoly, add(mul(kt, sz), mul(mg, vtrz)));
  const V fs2 = dot(fsx, fsy, fsz, fsx, fsy, fsz);
  const V fn_cap = mul(splat(law.mu()), fabs(mul(ccel, r)));
  const SlipTest st = slip_test(fs2, fn_cap, live);
  if (st.slip) {
    const __mmask8 slip = st.slip;
    const V fs_mag = st.fs_mag;
    const __mmask8 rescale = _mm512_mask_cmp_pd_mask(slip, shr2, zero, _CMP_NEQ_UQ);
    const V ratio = div(fn_cap, fs_mag);
    const V cm = div(mg, kt);
    auto back = [&](V s, V v) { return sub(mul(ratio, add(s, mul(cm, v))), mul(cm, v)); };
    sx = _mm512_mask_blend_pd(rescale, sx, back(sx, vtrx));
    sy = _mm512_mask_blend_pd(rescale, sy, back(sy, vtry));
    sz = _mm512_mask_blend_pd(rescale, sz, back(sz, vtrz));
    const __mmask8 stuck = slip & static_cast<__mmask8>(~rescale);
    fsx = _mm512_mask_blend_pd(stuck, _mm512_mask_mul_pd(fsx, rescale, fsx, ratio), zero);
    fsy = _mm512_mask_blend_pd(stuck, _mm512_mask_mul_pd(fsy, rescale, fsy, ratio), zero);
    fsz = _mm512_mask_blend_pd(stuck, _mm512_mask_mul_pd(fsz, rescale, fsz, ratio), zero);
  }
  return {add(fnx, fsx),
          add(fny, fsy),
          add(fnz, fsz),
          mul(rinv, sub(mul(dy, fsz), mul(dz, fsy))),
          mul(rinv, sub(mul(dz, fsx), mul(dx, fsz))),
          mul(rinv, sub(mul(dx, fsy), mul(dy, fsx))),
          fnx,
          fny,
          fnz,
          sx,
          sy,
          sz,
          r};
}

// A result's lanes transposed in registers, one record per lane (through a buffer in
// memory the scalar reads of the lanes wait on the vector stores).
struct LaneRecords {
  V head[8];  // lane l: fx fy fz, n x F_t, fn.x fn.y (the first eight doubles of a ContactForce)
  V tail[4];  // lanes (0, 2), (1, 3), (4, 6), (5, 7): sx sy sz fn.z in the low and the high half
  __m256d tail_of(unsigned l) const {
    const V& two = tail[(l >> 2) * 2 + (l & 1)];
    return (l & 2) ? half<1>(two) : half<0>(two);
  }
};
inline LaneRecords transpose(const LaneResult& in) {
  // Opaque to the compiler, which would otherwise spill the lanes and read them back one
  // by one.
  auto reg = [](V x) {
    asm("" : "+v"(x));
    return x;
  };
  const V fx = reg(in.fx), fy = reg(in.fy), fz = reg(in.fz), nx = reg(in.nx), ny = reg(in.ny), nz = reg(in.nz),
          fnx = reg(in.fnx), fny = reg(in.fny), fnz = reg(in.fnz), sx = reg(in.sx), sy = reg(in.sy), sz = reg(in.sz);
  // The first eight fields, an 8 x 8 transpose.
  const V t0 = unpacklo(fx, fy), t1 = unpackhi(fx, fy);
  const V t2 = unpacklo(fz, nx), t3 = unpackhi(fz, nx);
  const V t4 = unpacklo(ny, nz), t5 = unpackhi(ny, nz);
  const V t6 = unpacklo(fnx, fny), t7 = unpackhi(fnx, fny);
  const V u0 = shuffle_lanes<0x88>(t0, t2), u1 = shuffle_lanes<0x88>(t1, t3);
  const V u2 = shuffle_lanes<0xdd>(t0, t2), u3 = shuffle_lanes<0xdd>(t1, t3);
  const V u4 = shuffle_lanes<0x88>(t4, t6), u5 = shuffle_lanes<0x88>(t5, t7);
  const V u6 = shuffle_lanes<0xdd>(t4, t6), u7 = shuffle_lanes<0xdd>(t5, t7);
  // The last four, two lanes to a register.
  const V h0 = unpacklo(sx, sy), h1 = unpackhi(sx, sy);
  const V h2 = unpacklo(sz, fnz), h3 = unpackhi(sz, fnz);
  const __m512i low = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11), high = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
  return {{shuffle_lanes<0x88>(u0, u4), shuffle_lanes<0x88>(u1, u5), shuffle_lanes<0x88>(u2, u6),
           shuffle_lanes<0x88>(u3, u7), shuffle_lanes<0xdd>(u0, u4), shuffle_lanes<0xdd>(u1, u5),
           shuffle_lanes<0xdd>(u2, u6), shuffle_lanes<0xdd>(u3, u7)},
          {_mm512_permutex2var_pd(h0, low, h2), _mm512_permutex2var_pd(h1, low, h3),
           _mm512_permutex2var_pd(h0, high, h2), _mm512_permutex2var_pd(h1, high, h3)}};
}
static_assert(sizeof(ContactForce) == 9 * sizeof(double) && offsetof(ContactForce, fn) == 6 * sizeof(double));

// Lane l's force, n x F_t and normal force into result(l), its history into history(l).
template <class ResultAt, class HistoryAt>
inline void store_lanes(const LaneRecords& o, unsigned lanes, ResultAt&& result, HistoryAt&& history) {
  for (unsigned l = 0; l < lanes; ++l) {
    const __m256d tail = o.tail_of(l);
    ContactForce& r = result(l);
    _mm512_storeu_pd(&r.force.x, o.head[l]);
    _mm_storeh_pd(&r.fn.z, _mm256_extractf128_pd(tail, 1));
    _mm256_mask_storeu_pd(&history(l).x, 0x7, tail);
  }
}

// Lane l's normal force into fn(l), its history into history(l).
template <class NormalAt, class HistoryAt>
inline void store_normal_forces_and_histories(const LaneRecords& o, unsigned lanes, NormalAt&& fn,
                                              HistoryAt&& history) {
  for (unsigned l = 0; l < lanes; ++l) {
    const __m256d tail = o.tail_of(l);
    Vec3& f = fn(l);
    _mm_storeu_pd(&f.x, _mm512_maskz_extractf64x2_pd(0x3, o.head[l], 3));
    _mm_storeh_pd(&f.z, _mm256_extractf128_pd(tail, 1));
    _mm256_mask_storeu_pd(&history(l).x, 0x7, tail);
  }
}

// Each row's sums over its touching pairs (force and n x F_t), as the lanes of a range
// pass by in the list's order: a running sum per row, stored into the row's record after
// every pair (one aligned store; the row's last store is its sum), without a branch on
// where rows change. The rows were zeroed before (those without a touching pair keep it).
// The same additions as the scalar kernel's, in its order: element-wise, from +0.
class RowAccumulator {
 public:
  explicit RowAccumulator(PairList& pl) : sums_(pl.row_sums.data()) {}
  void take(const LaneRecords& o, const uint32_t* i, unsigned lanes) {
    for (unsigned l = 0; l < lanes; ++l) {
      const uint32_t row = i[l];
      const auto same = static_cast<__mmask8>(-static_cast<int>(row == row_));
      sum_ = add(_mm512_maskz_mov_pd(same, sum_), o.head[l]);
      _mm512_store_pd(&sums_[row].force.x, sum_);
      row_ = row;
    }
  }

 private:
  ForceRecord* sums_;
  uint32_t row_ = UINT32_MAX;
  V sum_ = _mm512_setzero_pd();
};

// The law on touching entries [q, q + 8) of `t` (`live` of them): forces, torques and
// histories into the pair arrays (over the close pairs also their copies; with s.fn the
// copies and the normal forces instead of the results), the row sums into `rows`.
template <class Factor, bool kUpdate>
inline void law_block(const ParticleStore& p, PairList& pl, const SpringDashpot<Factor, true>& law, double dt,
                      const Touching& t, unsigned q, unsigned lanes, __mmask8 live, V& best, RowAccumulator& rows,
                      const PairSpan& s) {
  auto ld = [&](const double* a) { return _mm512_maskz_loadu_pd(live, a + q); };
  LaneContact c;
  c.dx = ld(t.dx), c.dy = ld(t.dy), c.dz = ld(t.dz), c.rsq = ld(t.rsq);
  const V ra = ld(t.ra), rb = ld(t.rb);
  c.radsum = add(ra, rb);
  c.scale_length = c.radsum;  // the mean diameter of the pair
  const LaneIndices i_at(t.i + q, live), j_at(t.j + q, live);
  const V ma = load_doubles(p.mass.data(), i_at), mb = load_doubles(p.mass.data(), j_at);
  c.meff = div(mul(ma, mb), add(ma, mb));
  const Xyz vi = load_vec3s(p.velocity.data(), i_at), vj = load_vec3s(p.velocity.data(), j_at);
  c.vrx = sub(vi.x, vj.x), c.vry = sub(vi.y, vj.y), c.vrz = sub(vi.z, vj.z);
  const Xyz wi = load_vec3s(p.angular_velocity.data(), i_at), wj = load_vec3s(p.angular_velocity.data(), j_at);
  c.wsx = add(mul(ra, wi.x), mul(rb, wj.x));
  c.wsy = add(mul(ra, wi.y), mul(rb, wj.y));
  c.wsz = add(mul(ra, wi.z), mul(rb, wj.z));
  const Xyz sh = load_vec3s(pl.history[kSliding].data(), LaneIndices(t.k + q, live));
  c.sx = sh.x, c.sy = sh.y, c.sz = sh.z;

  const LaneRecords o = transpose(law_lanes<Factor, kUpdate>(law, dt, c, live));
  best = _mm512_mask_min_pd(best, live, div(c.rsq, mul(c.radsum, c.radsum)), best);
  if (s.fn) {
    store_normal_forces_and_histories(
        o, lanes, [&](unsigned l) -> Vec3& { return s.fn[t.k[q + l]]; },
        [&](unsigned l) -> Vec3& { return pl.history[kSliding][t.k[q + l]]; });
  } else {
    store_lanes(
        o, lanes, [&](unsigned l) -> ContactForce& { return pl.result[t.k[q + l]]; },
        [&](unsigned l) -> Vec3& { return pl.history[kSliding][t.k[q + l]]; });
  }
  rows.take(o, t.i + q, lanes);
  if (s.j_results)
    for (unsigned l = 0; l < lanes; ++l) _mm512_mask_storeu_pd(&s.j_results[t.slot[q + l]].force.x, 0x3F, o.head[l]);
}

// The fields of the particles a pair range's rows will meet as partners, asked of memory
// ahead of them: a row's partners lie up to the list's partner span beyond it in storage
// order, and those ahead of the rows read so far are first read there, too far ahead
// for the processor's own stream prefetch. Each stretch asks for the fields up to a
// span past its last row (at 64,000 spheres the pair stage 4.23 -> 3.87 s per 1,000
// steps, at 8,000 1.73 -> 1.69 s per 5,000; docs/BENCHMARKS.md); nothing where the
// pair arrays stay in the caches (pairs_outgrow_caches).
class PartnerLead {
 public:
  PartnerLead(const ParticleStore& p, const PairList& pl, const PairSpan& s, uint32_t q0, uint32_t q1)
      : p_(p),
        i_(s.i),
        span_(pl.partner_span),
        active_(q0 < q1 && pairs_outgrow_caches(pl)),
        done_(active_ ? std::min(p.size(), s.i[q0] + span_) : p.size()) {}

  bool active() const { return active_; }
  // Before the stretch that ends with the span's pair `last`.
  void reach(uint32_t last) {
    const size_t to = std::min(p_.size(), i_[last] + span_ + 1);
    if (to <= done_) return;
    ask(p_.position, to), ask(p_.velocity, to), ask(p_.angular_velocity, to), ask(p_.diameter, to), ask(p_.mass, to);
    done_ = to;
  }

 private:
  template <class T>
  void ask(const std::vector<T>& field, size_t to) const {
    const char* end = reinterpret_cast<const char*>(field.data() + to);
    for (const char* a = reinterpret_cast<const char*>(field.data() + done_); a < end; a += 64) __builtin_prefetch(a);
  }
  const ParticleStore& p_;
  const uint32_t* i_;
  size_t span_;
  bool active_;
  size_t done_;  // the fields of particles [0, done_) have been asked for
};

// The tangential histories of the span's pairs [q0, q1), asked of memory a stretch ahead
// of the law's reads (their lines lie in the list's order; the settled pack's pair stage
// 1.47 -> 1.45 s per 5,000 steps). Not their results, which the law only writes: asking
// for those cost more than it saved (1.58 s).
inline void ask_history_ahead(const PairList& pl, const PairSpan& s, uint32_t q0, uint32_t q1) {
  const std::vector<Vec3>& h = pl.history[kSliding];
  const char* end = reinterpret_cast<const char*>(&h[s.index(q1 - 1)] + 1);
  for (const char* a = reinterpret_cast<const char*>(&h[s.index(q0)]); a < end; a += 64) __builtin_prefetch(a, 1);
}

// The pairs [q0, q1) of the span, in stretches: the contact test eight pairs at a time,
// then the law on the touching ones, packed eight at a time, their rows' sums into
// `rows`. Returns how many touch. With `skip_apart` (the whole list, its moves valid),
// the test only where due (Due).
template <class Factor>
unsigned pair_range(const ParticleStore& p, PairList& pl, const PairSpan& s, const SpringDashpot<Factor, true>& law,
                    double dt, bool update_shear, uint32_t q0, uint32_t q1, V& best, RowAccumulator& rows,
                    bool skip_apart) {
  unsigned n_touching = 0;
  Touching t;
  Due due;
  PartnerLead lead(p, pl, s, q0, q1);
  auto lanes_mask = [](unsigned lanes) { return static_cast<__mmask8>((1u << lanes) - 1u); };
  for (uint32_t c = q0; c < q1; c += Touching::kStretch) {
    const uint32_t c1 = std::min<uint32_t>(q1, c + Touching::kStretch);
    lead.reach(c1 - 1);
    if (lead.active() && c1 < q1) ask_history_ahead(pl, s, c1, std::min<uint32_t>(q1, c1 + Touching::kStretch));
    t.n = 0;
    if (skip_apart) {
      due.n = 0;
      for (uint32_t q = c; q < c1; q += 8) sort_out_due(pl, q, lanes_mask(std::min<uint32_t>(8, c1 - q)), due);
      for (unsigned u = 0; u < due.n; u += 8) test_due(p, pl, due, u, lanes_mask(std::min(8u, due.n - u)), t);
    } else {
      for (uint32_t q = c; q < c1; q += 8) test_block(p, pl, s, q, lanes_mask(std::min<uint32_t>(8, c1 - q)), t);
    }
    for (unsigned q = 0; q < t.n; q += 8) {
      const unsigned lanes = std::min(8u, t.n - q);
      const __mmask8 live = static_cast<__mmask8>((1u << lanes) - 1u);
      if (update_shear)
        law_block<Factor, true>(p, pl, law, dt, t, q, lanes, live, best, rows, s);
      else
        law_block<Factor, false>(p, pl, law, dt, t, q, lanes, live, best, rows, s);
    }
    n_touching += t.n;
  }
  return n_touching;
}

inline double lowest_lane(V v) {
  alignas(64) double lanes[8];
  _mm512_store_pd(lanes, v);
  double x = 1.0;
  for (double l : lanes) x = std::min(x, l);
  return x;
}

}  // namespace simd

// evaluate_pairs<Law, true, false> over every particle's pairs, or over those of the
// pass's rows (ascending storage indices, as the MPI split makes them): rows whose pairs
// follow one another in the list make one range of pairs for the vector loop. With a close
// gap (> 0), only the close pairs where use_close_pairs allows (the particles from n_owned
// on being ghosts), as the step's first pass chose.
template <class Factor>
double evaluate_pairs_simd(ParticleStore& p, PairList& pl, const SpringDashpot<Factor, true>& law, double dt,
                           bool update_shear, const PairPass& pass = {}, double close_gap = 0.0,
                           size_t n_owned = SIZE_MAX) {
  const std::optional<Rows>& rows = pass.rows;
  const bool close = pass.later_in_step ? pl.close.valid : use_close_pairs(p, pl, close_gap, dt, n_owned);
  // The rolling stage reads the step's normal forces from the list. An evaluation that
  // writes the results there starts from whole ones (over some rows it writes theirs only).
  const bool in_copies = close && !pl.keeps(kRolling);
  if (!in_copies) pl.settle_results();
  pl.results_in_copies = in_copies;
  const simd::PairSpan s = close ? simd::PairSpan::close(pl.close, pl.results_in_copies) : simd::PairSpan::whole(pl);
  const std::vector<uint32_t>& offsets = close ? pl.close.offsets : pl.i_offsets;
  const size_t n_rows = rows ? rows->size() : p.size();
  auto row = [&](size_t q) -> size_t { return rows ? (*rows)[q] : q; };
  const bool sparse = pl.touching_share < kSparseTouchingShare;
  // The moves measured at this step's neighbour stage (for every particle of the pairs of
  // `rows`: the caller says so), spent here; used where the contacts are sparse (in a
  // dense pack most gaps are within the moves, and sorting out what is due costs more
  // than it saves).
  const bool skip_apart =
      sparse && !close && pl.moves_valid && pl.moved.size() == p.size() && pl.gap_at_build.size() == pl.size();
  pl.moves_valid = false;
  std::atomic<size_t> listed{0}, touching{0};
  const double closest = reduce_parts(
      tbb::blocked_range<size_t>(0, n_rows, 256), 1.0,
      [&](const tbb::blocked_range<size_t>& r, double best) {
        simd::V vbest = simd::splat(1.0);
        size_t n_listed = 0, n_touching = 0;
        for (size_t q = r.begin(); q < r.end();) {
          size_t last = q;  // the run [q, last] of rows with adjacent pair ranges
          while (last + 1 < r.end() && offsets[row(last) + 1] == offsets[row(last + 1)]) ++last;
          for (size_t u = q; u <= last; ++u) pl.row_sums[row(u)] = ForceRecord{};
          simd::RowAccumulator sums(pl);
          n_touching += simd::pair_range(p, pl, s, law, dt, update_shear, offsets[row(q)], offsets[row(last) + 1],
                                         vbest, sums, skip_apart);
          n_listed += offsets[row(last) + 1] - offsets[row(q)];
          q = last + 1;
        }
        listed.fetch_add(n_listed, std::memory_order_relaxed);
        touching.fetch_add(n_touching, std::memory_order_relaxed);
        return std::min(best, simd::lowest_lane(vbest));
      },
      [](double x, double y) { return std::min(x, y); });
  pl.touching_share = listed ? static_cast<double>(touching) / static_cast<double>(listed) : 0.0;
  return 1.0 - std::sqrt(closest);
}
namespace simd {

// The wall contacts of a stretch of particles against one wall, packed: the geometry
// (scalar, per wall type) found them; the law runs on them eight at a time.
struct WallTouching {
  static constexpr unsigned kStretch = 64;
  alignas(64) double dx[kStretch + 8], dy[kStretch + 8], dz[kStretch + 8], rsq[kStretch + 8];
  alignas(64) uint32_t k[kStretch + 16];
  unsigned n = 0;
};

// A wall's contact test on eight particles at once, where the wall has one: the scalar
// touches() operation for operation (the cylinder and the flat base; the other walls
// test particle by particle).
template <class Wall>
struct VectorWallTest {
  static constexpr bool kHas = false;
};
template <>
struct VectorWallTest<CylinderSide> {
  static constexpr bool kHas = true;
  static __mmask8 touches(const CylinderSide& w, V x, V y, V, V rad) {
    const V inner = sub(splat(w.radius), rad);
    return _mm512_cmp_pd_mask(inner, _mm512_setzero_pd(), _CMP_LE_OQ) |
           _mm512_cmp_pd_mask(add(mul(x, x), mul(y, y)), mul(inner, inner), _CMP_GT_OQ);
  }
};
template <>
struct VectorWallTest<FlatBase> {
  static constexpr bool kHas = true;
  static __mmask8 touches(const FlatBase&, V, V, V z, V rad) { return _mm512_cmp_pd_mask(z, rad, _CMP_LT_OQ); }
};

// The particles a wall's scan meets, eight a block: consecutive ones from `first`, or
// those listed at `idx` (a wall's candidates). load() gives a block's positions, radii and
// flags (`live` of its lanes), index() a lane's particle.
struct WallLanes {
  Xyz x;
  V rad;
  unsigned had;  // the lanes whose flag says touching
};
struct ConsecutiveParticles {
  size_t first;
  [[gnu::always_inline]] WallLanes load(const ParticleStore& p, const uint8_t* flags, size_t s, unsigned n,
                                        __mmask8 live) const {
    const size_t k = first + s;
    return {load_xyz(&p.position[k], n), mul(splat(0.5), _mm512_maskz_loadu_pd(live, p.diameter.data() + k)),
            _mm_mask_cmpneq_epi8_mask(live, _mm_maskz_loadu_epi8(live, flags + k), _mm_setzero_si128())};
  }
  size_t index(size_t s, unsigned l) const { return first + s + l; }
};
struct ListedParticles {
  const uint32_t* idx;
  [[gnu::always_inline]] WallLanes load(const ParticleStore& p, const uint8_t* flags, size_t s, unsigned n,
                                        __mmask8 live) const {
    const LaneIndices at(idx + s, live);
    unsigned had = 0;
    for (unsigned l = 0; l < n; ++l) had |= (flags[at[l]] != 0 ? 1u : 0u) << l;
    return {load_vec3s(p.position.data(), at), mul(splat(0.5), load_doubles(p.diameter.data(), at)), had};
  }
  size_t index(size_t s, unsigned l) const { return idx[s + l]; }
};

// The `n` particles of `lanes` that touch `wall`, by its vector test eight at a time:
// calls touching(k) for each in order, open(k) for each whose contact opened (flag set, no
// longer touching). Returns false (nothing done) where the wall has no vector test.
template <class Wall, class Lanes, class TakeFn, class OpenFn>
bool scan_wall(const ParticleStore& p, const Wall& wall, const uint8_t* flags, const Lanes& lanes, size_t n,
               TakeFn&& touching, OpenFn&& opened) {
  if constexpr (!VectorWallTest<Wall>::kHas) {
    return false;
  } else {
    for (size_t s = 0; s < n; s += 8) {
      const auto count = static_cast<unsigned>(std::min<size_t>(8, n - s));
      const auto live = static_cast<__mmask8>((1u << count) - 1u);
      const WallLanes b = lanes.load(p, flags, s, count, live);
      const unsigned touch = VectorWallTest<Wall>::touches(wall, b.x.x, b.x.y, b.x.z, b.rad) & live;
      for (unsigned open = b.had & ~touch; open; open &= open - 1)
        opened(lanes.index(s, static_cast<unsigned>(__builtin_ctz(open))));
      for (unsigned t = touch; t; t &= t - 1) touching(lanes.index(s, static_cast<unsigned>(__builtin_ctz(t))));
    }
    return true;
  }
}

// The law on packed wall contacts [q, q + 8) against wall slot `slot`: the partner is the
// wall's contact point, so radsum = R_i, scale length d_i, v_r = v_i, wsum = R_i w_i and
// m_eff = m_i, as evaluate_walls gives the scalar law.
template <class Factor, bool kUpdate>
inline void wall_law_block(ParticleStore& p, WallContacts& w, size_t slot, const SpringDashpot<Factor, true>& law,
                           double dt, const WallTouching& t, unsigned q, unsigned lanes, __mmask8 live) {
  const LaneIndices at(t.k + q, live);
  auto ld = [&](const double* a) { return _mm512_maskz_loadu_pd(live, a + q); };
  std::vector<Vec3>& history = p.wall_history[kSliding][slot];
  LaneContact c;
  c.dx = ld(t.dx), c.dy = ld(t.dy), c.dz = ld(t.dz), c.rsq = ld(t.rsq);
  c.scale_length = load_doubles(p.diameter.data(), at);
  const V rad = mul(splat(0.5), c.scale_length);
  c.radsum = rad;
  c.meff = load_doubles(p.mass.data(), at);
  const Xyz v = load_vec3s(p.velocity.data(), at), w_ = load_vec3s(p.angular_velocity.data(), at),
            sh = load_vec3s(history.data(), at);
  c.vrx = v.x, c.vry = v.y, c.vrz = v.z;
  c.wsx = mul(rad, w_.x), c.wsy = mul(rad, w_.y), c.wsz = mul(rad, w_.z);
  c.sx = sh.x, c.sy = sh.y, c.sz = sh.z;
  store_lanes(
      transpose(law_lanes<Factor, kUpdate>(law, dt, c, live)), lanes,
      [&](unsigned l) -> ContactForce& { return w.result[slot][t.k[q + l]]; },
      [&](unsigned l) -> Vec3& { return history[t.k[q + l]]; });
}

}  // namespace simd

// evaluate_walls<Law, true, false> with the law in vector lanes: per range of particles,
// each wall in turn finds its contacts (its scalar geometry, the transitions as
// evaluate_walls makes them), then the law runs on them packed eight at a time. Each
// contact's result is the scalar kernel's to the bit, and the deepest overlap a maximum.
template <class Factor, class Walls>
double evaluate_walls_simd(ParticleStore& p, WallContacts& w, const SpringDashpot<Factor, true>& law,
                           const Walls& walls, double dt, bool update_shear, size_t n_owned) {
  if (w.choose_candidates) choose_wall_candidates(p, w, walls, n_owned);
  // The touching particles of [c, c1) of `at` (a particle's index) against wall `slot`, in
  // stretches: found by the vector test (or the wall's own), their law eight at a time.
  auto stretch = [&](const auto& wall, size_t slot, auto&& at, auto&& scan, size_t c, size_t c1, double& worst,
                     simd::WallTouching& t) {
    t.n = 0;
    auto open = [&](size_t k) {
      open_wall_contact<true>(w.result[slot][k], w.touching[slot][k], p.wall_history[kSliding][slot], k);
    };
    auto take = [&](size_t k) {
      const WallTouch touch = wall.touch(p.position[k]);
      t.dx[t.n] = touch.del.x, t.dy[t.n] = touch.del.y, t.dz[t.n] = touch.del.z, t.rsq[t.n] = touch.rsq;
      t.k[t.n++] = static_cast<uint32_t>(k);
      w.touching[slot][k] = 1;
      worst = max_of(worst, (0.5 * p.diameter[k] - touch.gap) / p.diameter[k]);
    };
    if (!scan(c, c1, take, open))
      for (size_t e = c; e < c1; ++e) {
        const size_t k = at(e);
        if (wall.touches(p.position[k], 0.5 * p.diameter[k]))
          take(k);
        else
          open(k);
      }
    for (unsigned q = 0; q < t.n; q += 8) {
      const unsigned lanes = std::min(8u, t.n - q);
      const __mmask8 live = static_cast<__mmask8>((1u << lanes) - 1u);
      if (update_shear)
        simd::wall_law_block<Factor, true>(p, w, slot, law, dt, t, q, lanes, live);
      else
        simd::wall_law_block<Factor, false>(p, w, slot, law, dt, t, q, lanes, live);
    }
  };
  constexpr size_t kStretch = simd::WallTouching::kStretch;
  if (w.candidates_valid) {
    // Each wall over its candidates (in a pack a tenth of the particles or fewer).
    double worst = 0.0;
    walls.for_each_wall([&](const auto& wall, size_t slot) {
      const std::vector<uint32_t>& cand = w.candidates[slot];
      const uint8_t* flags = w.touching[slot].data();
      worst = max_of(worst, reduce_parts(
                                tbb::blocked_range<size_t>(0, cand.size(), kGrain), 0.0,
                                [&](const tbb::blocked_range<size_t>& r, double part_worst) {
                                  simd::WallTouching t;
                                  auto at = [&](size_t e) { return static_cast<size_t>(cand[e]); };
                                  auto scan = [&](size_t c, size_t c1, auto&& take, auto&& open) {
                                    return simd::scan_wall(p, wall, flags, simd::ListedParticles{cand.data() + c},
                                                           c1 - c, take, open);
                                  };
                                  for (size_t c = r.begin(); c < r.end(); c += kStretch)
                                    stretch(wall, slot, at, scan, c, std::min(r.end(), c + kStretch), part_worst, t);
                                  return part_worst;
                                },
                                max_of));
    });
    return worst;
  }
  return reduce_parts(
      tbb::blocked_range<size_t>(0, n_owned, kGrain), 0.0,
      [&](const tbb::blocked_range<size_t>& r, double worst) {
        simd::WallTouching t;
        walls.for_each_wall([&](const auto& wall, size_t slot) {
          const uint8_t* flags = w.touching[slot].data();
          auto at = [](size_t e) { return e; };
          auto scan = [&](size_t c, size_t c1, auto&& take, auto&& open) {
            return simd::scan_wall(p, wall, flags, simd::ConsecutiveParticles{c}, c1 - c, take, open);
          };
          for (size_t c = r.begin(); c < r.end(); c += kStretch)
            stretch(wall, slot, at, scan, c, std::min(r.end(), c + kStretch), worst, t);
        });
        return worst;
      },
      max_of);
}
#else
constexpr bool kSimdPairs = false;
#endif

}  // namespace granpack

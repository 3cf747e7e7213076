#pragma once
// The second half kick with AVX-512, eight particles a vector: the kicks, the soundness
// test, the power terms and the rebuild prediction in lanes, each lane doing
// second_half_one's operations in its order (no FMA contraction: the same bits); the
// power sums in the lanes of PowerLanes, as the scalar kernel adds them, and the
// container test in lanes where its walls have one (the exact kinetic sum's terms are
// rounded in lanes and added as integers, in any order). Where
// a particle's kick is a few dozen scalar operations on three-component records, the
// vector form takes the records apart and back with permutes. Built where the pair kernel
// is (GRANPACK_SIMD_PAIRS); integrate_second_half is the reference and the fallback
// (frozen particles, other processors); tests/core/simd_integrate_test.cpp compares them.
#include "core/kernels.hpp"
#include "core/pair_kernel_avx512.hpp"

namespace granpack {

#ifdef GRANPACK_SIMD_PAIRS
namespace simd {

inline void store_xyz(Vec3* a, const Xyz& v) {
  double* d = &a->x;
  // Each output vector from x:y first (index 8 + i: y's lane i), then z's lanes put in.
  auto put = [&](__m512i from_xy, __m512i with_z) {
    return _mm512_permutex2var_pd(_mm512_permutex2var_pd(v.x, from_xy, v.y), with_z, v.z);
  };
  _mm512_storeu_pd(d, put(_mm512_setr_epi64(0, 8, 0, 1, 9, 0, 2, 10), _mm512_setr_epi64(0, 1, 8, 3, 4, 9, 6, 7)));
  _mm512_storeu_pd(d + 8,
                   put(_mm512_setr_epi64(0, 3, 11, 0, 4, 12, 0, 5), _mm512_setr_epi64(10, 1, 2, 11, 4, 5, 12, 7)));
  _mm512_storeu_pd(d + 16,
                   put(_mm512_setr_epi64(13, 0, 6, 14, 0, 7, 15, 0), _mm512_setr_epi64(0, 13, 2, 3, 14, 5, 6, 15)));
}

inline Xyz kick(const Xyz& v, V s, const Xyz& f) {  // v + s f, as Vec3's v += s * f
  return {add(v.x, mul(s, f.x)), add(v.y, mul(s, f.y)), add(v.z, mul(s, f.z))};
}
inline V dot(const Xyz& a, const Xyz& b) { return simd::dot(a.x, a.y, a.z, b.x, b.y, b.z); }

// nearbyint in the default rounding mode, per lane (through the masked form: GCC 12
// warns on the plain one's undefined start).
inline V round_to_nearest(V x) {
  return _mm512_mask_roundscale_pd(x, 0xFF, x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
}

// Eight moves of squared lengths d2 rounded up to floats, as move_bound rounds each.
inline void store_move_bounds(float* to, V d2) {
  const V up = add(mul(simd::sqrt(d2), splat(1.0 + kMoveMargin)), splat(kMoveMargin));
  _mm256_storeu_ps(to, _mm512_maskz_cvtpd_ps(0xFF, up));  // masked: GCC 12 warns on the plain form
}

// The lanes of particles [k, k + 8) whose flag (one byte each) is set.
inline __mmask8 wide_lanes(const uint8_t* flags) {
  return static_cast<__mmask8>(_mm_mask_cmpneq_epi8_mask(0xFF, _mm_maskz_loadu_epi8(0xFF, flags), _mm_setzero_si128()));
}

// MoveBounds in lanes: each lane bounds the moves put into it (those of the lanes of
// mask `m`), as MoveBounds::add would, the box only from the moves beyond kNearMove (a
// settled pack's blocks skip it); add_into joins the lanes' bounds to `b`. The masked
// maximum keeps its second operand, the bound, where a move is not a number (and the
// comparison leaves such a lane out of the box).
struct MoveLanes {
  V lo_x = splat(-MoveBounds::kNearMove), lo_y = lo_x, lo_z = lo_x;
  V hi_x = splat(MoveBounds::kNearMove), hi_y = hi_x, hi_z = hi_x;
  V max_d2 = _mm512_setzero_pd();
  void add(const Xyz& d, V d2, __mmask8 m = 0xFF) {
    max_d2 = _mm512_mask_max_pd(max_d2, m, d2, max_d2);
    const __mmask8 far = _mm512_mask_cmp_pd_mask(m, d2, splat(MoveBounds::kNearMove2), _CMP_GT_OQ);
    if (!far) return;
    lo_x = _mm512_mask_min_pd(lo_x, far, d.x, lo_x), hi_x = _mm512_mask_max_pd(hi_x, far, d.x, hi_x);
    lo_y = _mm512_mask_min_pd(lo_y, far, d.y, lo_y), hi_y = _mm512_mask_max_pd(hi_y, far, d.y, hi_y);
    lo_z = _mm512_mask_min_pd(lo_z, far, d.z, lo_z), hi_z = _mm512_mask_max_pd(hi_z, far, d.z, hi_z);
  }
  void add_into(MoveBox& b) const {  // through memory: GCC 12 warns on the reduce intrinsics
    alignas(64) double v[7][8];
    const V all[7] = {lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, max_d2};
    for (int c = 0; c < 7; ++c) _mm512_store_pd(v[c], all[c]);
    MoveBox lanes;
    for (int l = 0; l < 8; ++l) {
      lanes.lo = {std::min(lanes.lo.x, v[0][l]), std::min(lanes.lo.y, v[1][l]), std::min(lanes.lo.z, v[2][l])};
      lanes.hi = {std::max(lanes.hi.x, v[3][l]), std::max(lanes.hi.y, v[4][l]), std::max(lanes.hi.z, v[5][l])};
      lanes.max_d2 = std::max(lanes.max_d2, v[6][l]);
    }
    b.join(lanes);
  }
};

// MoveLanes of the spheres that are not wide and of the wide ones: the lanes of `m` go
// to the first, those of `wl` among them to the second (MoveBounds::wide).
struct SplitMoveLanes {
  MoveLanes base, wide;
  void add(const Xyz& d, V d2, __mmask8 wl, __mmask8 m = 0xFF) {
    base.add(d, d2, static_cast<__mmask8>(m & ~wl));
    if (wl & m) wide.add(d, d2, static_cast<__mmask8>(wl & m));
  }
  void add_into(MoveBounds& b) const { base.add_into(b), wide.add_into(b.wide); }
};

// Eight particles' kinetic energies (kinetic_energy_of, operation for operation) added to
// `sum` as ExactSum::add adds each: the same clamp, rounding and integer, in lanes (the
// scalar form cost the relax's half-kick some 2.6 ns a particle); a lane that does not
// fit 64 bits once scaled goes through add() itself. The order of the terms does not
// matter to an exact sum.
inline void add_kinetic_energies(ExactSum& sum, V m, V rad, const Xyz& v, const Xyz& w) {
  const V half = splat(0.5);
  const V inertia = mul(mul(mul(splat(0.4), m), rad), rad);
  const V ke = add(mul(mul(half, m), dot(v, v)), mul(mul(half, inertia), dot(w, w)));
  const V limit = splat(ExactSum::kLimit), low = splat(-ExactSum::kLimit);
  // x < limit ? x : limit, then below > -limit ? below : -limit (a NaN gives +limit).
  const V below = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(ke, limit, _CMP_LT_OQ), limit, ke);
  const V clamped = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(below, low, _CMP_GT_OQ), low, below);
  const V scaled = round_to_nearest(mul(clamped, splat(ExactSum::kScale)));
  const __mmask8 fits = _mm512_cmp_pd_mask(simd::fabs(scaled), splat(ExactSum::kInt64Range), _CMP_LT_OQ);
  alignas(64) int64_t whole[8];
  _mm512_store_si512(whole, _mm512_cvtpd_epi64(scaled));
  alignas(64) double terms[8];
  if (fits != 0xFF) _mm512_store_pd(terms, ke);
  for (unsigned l = 0; l < 8; ++l) {
    if ((fits >> l) & 1u)
      sum.add_scaled(whole[l]);
    else
      sum.add(terms[l]);
  }
}

}  // namespace simd

// integrate_first_half<false> with eight particles a vector, each lane doing a
// particle's operations in their order (the scalar form spends some 30 instructions a
// particle on its three-component records: the settled pack's first half-kick 0.122 ->
// 0.097 s per 5,000 steps, what is left being the memory traffic).
inline void integrate_first_half_simd(ParticleStore& p, double dt, size_t n_owned) {
  using namespace simd;
  const double dtf = 0.5 * dt, dtfrotate = dtf / 0.4;
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), [&](const tbb::blocked_range<size_t>& r) {
    size_t k = r.begin();
    for (; k + 8 <= r.end(); k += 8) {
      const V m = _mm512_loadu_pd(&p.mass[k]);
      const V rad = mul(splat(0.5), _mm512_loadu_pd(&p.diameter[k]));
      const Xyz v = kick(load_xyz(&p.velocity[k]), div(splat(dtf), m), load_xyz(&p.force[k]));
      store_xyz(&p.velocity[k], v);
      store_xyz(&p.position[k], kick(load_xyz(&p.position[k]), splat(dt), v));
      store_xyz(&p.angular_velocity[k], kick(load_xyz(&p.angular_velocity[k]),
                                             div(splat(dtfrotate), mul(mul(rad, rad), m)), load_xyz(&p.torque[k])));
    }
    first_half_of<false>(p, dt, k, r.end());
  });
}

namespace simd {

// Whether eight particles are held by a wall (its scalar holds(), operation for
// operation), where the wall has a vector form; the others are asked particle by particle.
template <class Wall>
struct VectorHolds {
  static constexpr bool kHas = false;
};
template <>
struct VectorHolds<CylinderSide> {
  static constexpr bool kHas = true;
  static __mmask8 holds(const CylinderSide& w, const Xyz& x, V rad) {
    const V reach = add(splat(w.radius), rad);
    return _mm512_cmp_pd_mask(add(mul(x.x, x.x), mul(x.y, x.y)), mul(reach, reach), _CMP_LT_OQ);
  }
};
template <>
struct VectorHolds<FlatBase> {
  static constexpr bool kHas = true;
  static __mmask8 holds(const FlatBase&, const Xyz& x, V rad) { return _mm512_cmp_pd_mask(x.z, neg(rad), _CMP_GT_OQ); }
};
template <>
struct VectorHolds<BaseWithOutlet> {
  static constexpr bool kHas = true;
  static __mmask8 holds(const BaseWithOutlet&, const Xyz&, V) { return 0xFF; }
};
// The lanes of eight consecutive particles [k, k + 8) that every wall of the set holds.
template <class... Walls>
__mmask8 held_lanes(const WallSet<Walls...>& set, const ParticleStore& p, size_t k, const Xyz& x, V rad) {
  if constexpr ((VectorHolds<Walls>::kHas && ...)) {
    return std::apply(
        [&](const auto&... w) {
          return static_cast<__mmask8>((0xFFu & ... & VectorHolds<std::decay_t<decltype(w)>>::holds(w, x, rad)));
        },
        set.walls);
  } else {
    unsigned held = 0;
    for (unsigned l = 0; l < 8; ++l) held |= (set.holds(p.position[k + l], 0.5 * p.diameter[k + l]) ? 1u : 0u) << l;
    return static_cast<__mmask8>(held);
  }
}

}  // namespace simd

// integrate_second_half<false> with eight particles a vector (see above), against the
// container's walls as a WallSet (null: no container), unrolled in the loop.
template <class Walls>
StepTotals second_half_simd(ParticleStore& p, double dt, const Container* box, const Walls* walls, double g, double b,
                            size_t n_owned, const std::vector<Vec3>* x_at_build, bool with_kinetic,
                            const std::vector<uint8_t>* wide_at, std::vector<float>* moved) {
  using namespace simd;
  const SecondHalf h(p, dt, x_at_build, wide_at, moved);
  return totals_over_parts(n_owned, h.start(), [&](const tbb::blocked_range<size_t>& r, StepTotals t) {
    V power = _mm512_setzero_pd(), gravity = power, drag = power;
    SplitMoveLanes moves;
    size_t k = r.begin();
    for (; k + 8 <= r.end(); k += 8) {
      const V m = _mm512_loadu_pd(&p.mass[k]);
      const V rad = mul(splat(0.5), _mm512_loadu_pd(&p.diameter[k]));
      const V dtfm = div(splat(h.dtf), m);
      const V dtfrot = div(splat(h.dtfrotate), mul(mul(rad, rad), m));
      const Xyz f = load_xyz(&p.force[k]);
      const Xyz v = kick(load_xyz(&p.velocity[k]), dtfm, f);
      const Xyz tq = load_xyz(&p.torque[k]);
      const Xyz w = kick(load_xyz(&p.angular_velocity[k]), dtfrot, tq);
      store_xyz(&p.velocity[k], v);
      store_xyz(&p.angular_velocity[k], w);
      const Xyz x = load_xyz(&p.position[k]);
      const V sum = add(add(add(add(add(add(add(add(x.x, x.y), x.z), v.x), v.y), v.z), w.x), w.y), w.z);
      // Finite exactly where sum - sum is zero (an infinity or a NaN gives a NaN).
      const __mmask8 finite = _mm512_cmp_pd_mask(sub(sum, sum), _mm512_setzero_pd(), _CMP_EQ_OQ);
      t.ok = t.ok && finite == 0xFF;
      power = add(power, add(dot(f, v), dot(tq, w)));
      gravity = add(gravity, mul(mul(m, splat(-g)), v.z));
      drag = add(drag, mul(splat(-b), dot(v, v)));
      if (walls) t.ok = t.ok && held_lanes(*walls, p, k, x, rad) == 0xFF;
      if (with_kinetic) add_kinetic_energies(t.kinetic, m, rad, v, w);
      t.mobile += 8;
      if (h.x_build) {
        const Xyz xn = kick(x, splat(dt), kick(v, dtfm, f));
        const Xyz xb = load_xyz(&h.x_build[k]);
        const Xyz d{sub(xn.x, xb.x), sub(xn.y, xb.y), sub(xn.z, xb.z)};
        const V d2 = dot(d, d);
        moves.add(d, d2, h.wide ? wide_lanes(h.wide + k) : 0);
        if (h.moved) store_move_bounds(h.moved + k, d2);
      }
    }
    if (h.x_build) moves.add_into(t.predicted_moves);
    PowerLanes lanes;
    _mm512_storeu_pd(lanes.power, power);
    _mm512_storeu_pd(lanes.gravity, gravity);
    _mm512_storeu_pd(lanes.drag, drag);
    lanes.add_into(t);
    KickFactors tail;
    tail.fill(p, k, r.end() - k, h.dtf, h.dtfrotate);
    for (size_t l = 0; k < r.end(); ++k, ++l) {
      second_half_one(p, k, tail.linear[l], tail.angular[l], dt, box, g, b, h.x_build, h.wide, with_kinetic, t,
                      h.moved);
      add_power(p, k, g, b, t);
    }
    return t;
  });
}

inline StepTotals integrate_second_half_simd(ParticleStore& p, double dt, const Container* box, double g, double b,
                                             size_t n_owned, const std::vector<Vec3>* x_at_build = nullptr,
                                             bool with_kinetic = true, const std::vector<uint8_t>* wide_at = nullptr,
                                             std::vector<float>* moved = nullptr) {
  if (!box)
    return second_half_simd<WallSet<>>(p, dt, nullptr, nullptr, g, b, n_owned, x_at_build, with_kinetic, wide_at,
                                       moved);
  return box->visit_walls([&](const auto& walls) {
    return second_half_simd(p, dt, box, &walls, g, b, n_owned, x_at_build, with_kinetic, wide_at, moved);
  });
}
#endif

}  // namespace granpack

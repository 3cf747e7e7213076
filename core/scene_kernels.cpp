#include "core/scene_kernels.hpp"

#include "core/integrate_avx512.hpp"
#include "core/pair_kernel_avx512.hpp"

namespace granpack {

namespace {

// A pair evaluation over every particle's pairs (no rows given) or over some rows.
using PairFn = std::function<double(const PairPass&)>;

template <class Law, bool kFriction>
PairFn pair_stage(ParticleStore& p, PairList& pl, Law law, double dt, bool update, bool frozen, double close_gap,
                  const size_t& n_owned) {
  if (frozen)
    return [&p, &pl, law, dt, update](const PairPass& pass) {
      return evaluate_pairs<Law, kFriction, true>(p, pl, law, dt, update, pass.rows);
    };
  return [&p, &pl, law, dt, update, close_gap, &n_owned](const PairPass& pass) {
    // A frictional scene's pairs take the vector kernel where the build has one; it
    // reproduces the scalar kernel's results to the bit, and tests only the close pairs where they hold.
    if constexpr (kSimdPairs && kFriction) {
      if (pl.shear().size() == pl.size()) return evaluate_pairs_simd(p, pl, law, dt, update, pass, close_gap, n_owned);
    }
    return evaluate_pairs<Law, kFriction, false>(p, pl, law, dt, update, pass.rows);
  };
}

template <class Law, bool kFriction>
std::function<double()> wall_stage(ParticleStore& p, WallContacts& w, Law law, Container box, double dt, bool update,
                                   bool frozen, const size_t& n) {
  // One instantiation per kind of container; which one runs is decided once per step.
  if (frozen)
    return [&p, &w, law, box, dt, update, &n] {
      return box.visit_walls(
          [&](const auto& walls) { return evaluate_walls<Law, kFriction, true>(p, w, law, walls, dt, update, n); });
    };
  return [&p, &w, law, box, dt, update, &n] {
    return box.visit_walls([&](const auto& walls) {
      // The law in vector lanes where the build has them; the same bits as the scalar kernel.
      if constexpr (kSimdPairs && kFriction) return evaluate_walls_simd(p, w, law, walls, dt, update, n);
      return evaluate_walls<Law, kFriction, false>(p, w, law, walls, dt, update, n);
    });
  };
}

template <class Factor>
void make_contact_stages(const ContactParams& c, bool friction, ParticleStore& p, PairList& pl, WallContacts& w,
                         const std::optional<Container>& box, double dt, bool update, bool frozen, double close_gap,
                         const size_t& n_owned, PairFn& pairs, std::function<double()>& walls) {
  if (friction) {
    using Law = SpringDashpot<Factor, true>;
    pairs = pair_stage<Law, true>(p, pl, Law(c.kn, c.kt, c.gamma_n, c.gamma_t, c.mu), dt, update, frozen, close_gap,
                                  n_owned);
    if (box)
      walls = wall_stage<Law, true>(p, w, Law(c.kn, c.kt, c.gamma_n, c.gamma_t, c.mu_wall), *box, dt, update, frozen,
                                    n_owned);
  } else {
    using Law = SpringDashpot<Factor, false>;
    pairs = pair_stage<Law, false>(p, pl, Law(c.kn, c.kt, c.gamma_n, c.gamma_t, 0.0), dt, update, frozen, close_gap,
                                   n_owned);
    if (box)
      walls =
          wall_stage<Law, false>(p, w, Law(c.kn, c.kt, c.gamma_n, c.gamma_t, 0.0), *box, dt, update, frozen, n_owned);
  }
}

}  // namespace

SceneKernels select_kernels(const SceneConfig& scene, KernelData d) {
  SceneKernels k;
  ParticleStore& p = d.particles;
  PairList& pl = d.pairs;
  WallContacts& w = d.walls;
  const size_t& n = d.n_owned;
  const bool update = d.update_history;
  const bool frozen = p.has_frozen();
  const bool friction = scene.contact.has_friction();
  const bool walls = scene.container.has_value();
  const double dt = scene.dt;
  const double close_gap = kCloseShareOfSkin * scene.skin;
  if (scene.contact.law == LawKind::hooke)
    make_contact_stages<HookeFactor>(scene.contact, friction, p, pl, w, scene.container, dt, update, frozen, close_gap,
                                     n, k.pairs, k.walls);
  else
    make_contact_stages<HertzFactor>(scene.contact, friction, p, pl, w, scene.container, dt, update, frozen, close_gap,
                                     n, k.pairs, k.walls);

  if (friction && walls)
    k.gather = [&p, &pl, &w, &n] { gather_forces<true, true>(p, pl, w, n); };
  else if (friction)
    k.gather = [&p, &pl, &w, &n] { gather_forces<true, false>(p, pl, w, n); };
  else if (walls)
    k.gather = [&p, &pl, &w, &n] { gather_forces<false, true>(p, pl, w, n); };
  else
    k.gather = [&p, &pl, &w, &n] { gather_forces<false, false>(p, pl, w, n); };

  if (scene.contact.has_rolling()) {
    const auto& c = scene.contact;
    const RollingResistance law(c.rolling_stiffness, c.rolling_damping, c.rolling_friction);
    const std::optional<Container> box = scene.container;
    k.rolling = [&p, &pl, &w, &n, update, law, box, dt] {
      evaluate_rolling_pairs(p, pl, law, dt, update);
      if (!box) {
        add_rolling_torques<WallSet<>>(p, pl, w, nullptr, law, dt, update, n);
        return;
      }
      box->visit_walls([&](const auto& set) { add_rolling_torques(p, pl, w, &set, law, dt, update, n); });
    };
  }

  const double g = scene.gravity, b = scene.drag;
  if (g != 0.0 && b != 0.0)
    k.body_forces = [&p, &n, g, b] { apply_body_forces<true, true>(p, g, b, n); },
    k.body_forces_name = "body_forces(gravity,drag)";
  else if (g != 0.0)
    k.body_forces = [&p, &n, g, b] { apply_body_forces<true, false>(p, g, b, n); },
    k.body_forces_name = "body_forces(gravity)";
  else if (b != 0.0)
    k.body_forces = [&p, &n, g, b] { apply_body_forces<false, true>(p, g, b, n); },
    k.body_forces_name = "body_forces(drag)";

  const std::optional<Container> box = scene.container;
  if (frozen) {
    k.first_half = [&p, &n, dt] { integrate_first_half<true>(p, dt, n); };
    k.second_half = [&p, &n, dt, box, g, b](const MoveReference& predicted, bool kinetic) {
      return integrate_second_half<true>(p, dt, box ? &*box : nullptr, g, b, n, predicted.x, kinetic, predicted.wide,
                                         predicted.moved);
    };
  } else {
#ifdef GRANPACK_SIMD_PAIRS
    k.first_half = [&p, &n, dt] { integrate_first_half_simd(p, dt, n); };
#else
    k.first_half = [&p, &n, dt] { integrate_first_half<false>(p, dt, n); };
#endif
    k.second_half = [&p, &n, dt, box, g, b](const MoveReference& predicted, bool kinetic) {
#ifdef GRANPACK_SIMD_PAIRS
      return integrate_second_half_simd(p, dt, box ? &*box : nullptr, g, b, n, predicted.x, kinetic, predicted.wide,
                                        predicted.moved);
#else
      return integrate_second_half<false>(p, dt, box ? &*box : nullptr, g, b, n, predicted.x, kinetic, predicted.wide,
                                          predicted.moved);
#endif
    };
  }
  return k;
}

}  // namespace granpack

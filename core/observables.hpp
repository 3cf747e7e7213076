#pragma once
// What a run reports about its contacts and motion, computed from plain data: the
// energy stored in the springs, the contact records, the log line's figures, and the
// soundness guard. Each function covers one rank's particles (the owned ones); the
// Simulation sums or takes maxima over the ranks. Nothing here steps or changes a state.
#include <cstdint>
#include <optional>
#include <vector>

#include "core/contact_law.hpp"
#include "core/contact_record.hpp"
#include "core/container.hpp"
#include "core/kernels.hpp"
#include "core/neighbor.hpp"
#include "core/particles.hpp"

namespace granpack {

// A rank's contacts as the step left them: particles [0, n_owned) are its own, the rest
// ghosts; each touching pair is counted by the owner of its i.
struct ContactView {
  const ParticleStore& particles;
  const PairList& pairs;
  const WallContacts& walls;
  const std::optional<Container>& container;
  size_t n_owned;
  bool has_wall_results() const { return container && walls.size() == particles.size(); }
};

// The potential energy of the springs of the scene's contact law (SPEC.md section 6):
// Hooke kn delta^2 / 2 + kt s^2 / 2; Hertz 2/5 kn delta^(5/2) / sqrt(d) + kt f s^2 / 2;
// the rolling spring k_r xi^2 / 2.
class SpringEnergy {
 public:
  explicit SpringEnergy(const ContactParams& contact) : c_(contact) {}
  // Touching pair k of the list (its overlap from the positions, its springs' history).
  double pair(const ContactView& v, size_t k) const;
  // Particle k against wall `slot` at distance `gap` from its centre.
  double wall(const ContactView& v, double gap, size_t k, size_t slot) const;
  // Every touching contact of the rank's own particles.
  double total(const ContactView& v) const;

 private:
  double springs(double overlap, double d, const Vec3* shear) const;
  double rolling(const Vec3& xi) const { return 0.5 * c_.rolling_stiffness * norm2(xi); }
  ContactParams c_;
};

// The touching contacts of the rank's own particles (pairs by the owner of i, walls by
// the particle's owner), sorted by (i, j).
std::vector<ContactRecord> contact_records(const ContactView& v);

// The log line's figures of one rank, before the reduction over ranks.
struct LocalObservables {
  double max_v2 = 0.0;  // largest |v|^2 of a mobile particle
  double pile_top = 0.0;
  int64_t mobile = 0;
  int64_t contact_ends = 0;  // each touching pair twice, each wall contact once
};
LocalObservables local_observables(const ContactView& v);

// The first reason the state is unsound, or none: a non-finite position or velocity, a
// particle outside the container, an overlap past the bound (over d), a non-finite
// angular velocity (what is left when the step's own check failed and nothing else did).
// `step_ok`: the step's check (finite and inside) passed.
std::optional<std::string> unsound_state(const ParticleStore& p, const std::optional<Container>& container,
                                         bool step_ok, double max_overlap, double overlap_bound);

}  // namespace granpack

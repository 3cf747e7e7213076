#pragma once
// A run of several ranks gathered on rank 0: what its checkpoints and snapshots hold.
#include "core/domain.hpp"
#include "core/observables.hpp"

namespace granpack {

// Every rank's own particles in id order with their wall contacts, and the touching pairs
// by (i, partner id) with their results and histories: a valid pair list whose history
// the next rebuild carries. Collective: rank 0 receives them, the other ranks get empty
// stores.
struct GatheredContacts {
  ParticleStore particles;
  PairList pairs;
  WallContacts walls;
};
GatheredContacts gather_in_id_order(const Domain& domain, const ContactView& v);

}  // namespace granpack

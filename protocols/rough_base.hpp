#pragma once
// The rough base as the study describes it: "a layer of randomly-arranged immobilized
// particles approximately 2 d high". It is made the way the bottom of a pack is made:
// spheres placed at random in a column over the flat base settle under gravity with drag
// (the campaign's stiffness and damping, frictionless so that they pack densely), then
// those whose tops lie below rough_height are kept and frozen. On R = 10 d and 2 d the
// layer has phi = 0.58 over 0-1.5 d (0.49 over 0-2 d, the top being ragged). The result
// depends only on the campaign (seed, law, radius, height), not on threads or ranks.
#include <vector>

#include "core/particles.hpp"
#include "protocols/campaign.hpp"

namespace granpack {

// Frozen particles, ids 1..n, for the campaign's rough base (its container must be rough).
std::vector<ParticleStore::NewParticle> settle_rough_layer(const CampaignConfig& c);

}  // namespace granpack

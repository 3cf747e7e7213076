#pragma once
// Factories of the phase types, one per file; phase_registry.cpp maps the campaign's
// "type" names to them explicitly.
#include <memory>
#include <optional>
#include <string>

#include "protocols/campaign.hpp"
#include "protocols/phase.hpp"

namespace granpack {

using PhaseFactory = std::shared_ptr<Phase> (*)(ObjectReader&, const CampaignConfig&);

std::shared_ptr<Phase> make_pour_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_sediment_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_relax_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_run_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_load_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_measure_phase(ObjectReader& in, const CampaignConfig& c);
std::shared_ptr<Phase> make_discharge_phase(ObjectReader& in, const CampaignConfig& c);

// The registry: type name -> factory, in the order documented.
const std::vector<std::pair<std::string, PhaseFactory>>& phase_registry();

// Shared readers for the keys every phase type bounds the same way (docs/CAMPAIGNS.md):
// a duration in tau, > 0 and at most kMaxSteps time steps;
double read_duration(ObjectReader& in, const std::string& key, std::optional<double> fallback, const CampaignConfig& c);
// a particle count in [1, kMaxParticles];
int64_t read_count(ObjectReader& in, const std::string& key);
// a Stokes drag b >= 0 that the explicit integrator resolves (b dt / m < 1).
double read_drag(ObjectReader& in, const std::string& key, double fallback, const CampaignConfig& c);

// Height of a pack of n spheres of diameter d in a cylinder of radius R at packing
// fraction phi (used to check pour heights).
double expected_pack_height(int64_t n, double d, double R, double phi);

}  // namespace granpack

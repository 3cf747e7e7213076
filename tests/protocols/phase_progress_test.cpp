// A phase's saved progress: checked without changing the phase, refused when a key is
// missing or of the wrong kind, and restored to what was saved.
#include <gtest/gtest.h>

#include <filesystem>

#include "campaign_helpers.hpp"

namespace granpack {
namespace {

TEST(PhaseProgress, IsCheckedWithoutChangingThePhaseAndRefusedWhenDamaged) {
  test::Driver d(test::campaign_from(R"({"name":"pp","seed":3,
    "container":{"radius":4.0,"shape":"hopper","hopper_half_angle":30,"cone_top":2.0,"outlet_diameter":3.0},
    "phases":[{"type":"sediment","count":20,"time":0.02},
              {"type":"pour","mode":"fixed","count":20,"height":12.0},
              {"type":"relax","ke_per_particle":1e-8,"max_time":0.02},
              {"type":"run","steps":30},
              {"type":"discharge","time":0.05,"sample_interval":0.01}]})"));
  std::filesystem::create_directories(d.ctx.out_dir);  // the discharge writes discharge.csv there
  size_t checked = 0;
  for (size_t k = 0; k < d.campaign.phases.size(); ++k) {
    Phase& ph = *d.campaign.phases[k];
    d.run_phase(k, 400);
    const json saved = ph.save();
    ASSERT_TRUE(saved.is_object() && !saved.empty()) << ph.type();
    EXPECT_NO_THROW(ph.check_progress(saved)) << ph.type();
    for (const auto& [key, value] : saved.items()) {
      json missing = saved, wrong = saved;
      missing.erase(key);
      wrong[key] = "x";
      EXPECT_THROW(ph.check_progress(missing), std::exception) << ph.type() << " without " << key;
      EXPECT_THROW(ph.check_progress(wrong), std::exception) << ph.type() << " with a string for " << key;
      ++checked;
    }
    if (saved.contains("start_step")) {
      json negative = saved;
      negative["start_step"] = -1;
      EXPECT_THROW(ph.check_progress(negative), std::exception) << ph.type();
    }
    EXPECT_EQ(ph.save(), saved) << ph.type() << ": checking changed the phase";
    ph.restore(saved);
    EXPECT_EQ(ph.save(), saved) << ph.type();
  }
  EXPECT_GE(checked, 12u);  // pour 7 keys, discharge 3, sediment 2, relax and run 1 each
}

TEST(PhaseProgress, ADischargeWithoutSamplesOrWithAMalformedOneIsRefused) {
  test::Driver d(test::campaign_from(R"({"name":"pd",
    "container":{"radius":4.0,"shape":"hopper","hopper_half_angle":30,"cone_top":2.0,"outlet_diameter":3.0},
    "phases":[{"type":"discharge","time":0.05}]})"));
  Phase& ph = *d.campaign.phases[0];
  const json good = {{"start_step", 0}, {"start_mass", 1.0}, {"samples", {{0.0, 10, 1.0, 0.0}}}};
  EXPECT_NO_THROW(ph.check_progress(good));
  for (const json& rows :
       {json::array(), json{{0.0, 10, 1.0}}, json{{0.0, 2.5, 1.0, 0.0}}, json{{0.0, 10, "m", 0.0}}}) {
    json bad = good;
    bad["samples"] = rows;
    EXPECT_THROW(ph.check_progress(bad), std::exception) << rows.dump();
  }
}

}  // namespace
}  // namespace granpack

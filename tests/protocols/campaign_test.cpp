// Campaign parsing: defaults of SPEC.md filled in, values kept, did-you-mean.
#include <gtest/gtest.h>

#include "campaign_helpers.hpp"
#include "core/errors.hpp"
#include "protocols/sweep.hpp"

namespace granpack {
namespace {

TEST(Campaign, DefaultsAreThoseOfTheStudy) {
  auto c = test::campaign_from(R"({"name":"d","container":{},"phases":[{"type":"run","steps":10}]})");
  EXPECT_EQ(c.contact.kn, 2e5);
  EXPECT_DOUBLE_EQ(c.contact.kt, 2.0 / 7.0 * 2e5);
  EXPECT_EQ(c.contact.gamma_n, 50.0);
  EXPECT_EQ(c.contact.gamma_t, 0.0);
  EXPECT_EQ(c.contact.mu, 0.5);
  EXPECT_EQ(c.contact.mu_wall, 0.5);
  EXPECT_EQ(c.timestep, 1e-4);
  EXPECT_EQ(c.container->radius, 10.0);
  EXPECT_FALSE(c.container->rough);
  EXPECT_NEAR(c.particle_mass(), 1.0, 1e-9);
  // The filled campaign names every default.
  EXPECT_EQ(c.filled["contact"]["law"], "hooke");
  EXPECT_EQ(c.filled["checkpoint"]["every_steps"], 100000);
  EXPECT_EQ(c.filled["output"]["dir"], "runs/d");
  EXPECT_EQ(c.filled["phases"][0]["type"], "run");
}

TEST(Campaign, HertzDefaultsTangentialDampingToNormal) {
  auto c = test::campaign_from(R"({"contact":{"law":"hertz","gamma_n":30},"phases":[{"type":"run","steps":1}]})");
  EXPECT_EQ(c.contact.law, LawKind::hertz);
  EXPECT_EQ(c.contact.gamma_t, 30.0);
}

TEST(Campaign, SceneWithoutWallsOrGravity) {
  auto c = test::campaign_from(R"({"gravity":0,"phases":[{"type":"run","time":0.5}]})");
  EXPECT_FALSE(c.container.has_value());
  EXPECT_FALSE(c.scene().container.has_value());
  EXPECT_EQ(c.scene().gravity, 0.0);
  EXPECT_EQ(c.filled["phases"][0]["steps"], 5000);
}

TEST(Campaign, PhasesKeepTheirOrder) {
  auto c = test::campaign_from(R"({"container":{"radius":5},"phases":[
    {"type":"pour","mode":"rising","count":100,"height":10},{"type":"relax"},{"type":"measure","name":"m"}]})");
  ASSERT_EQ(c.phases.size(), 3u);
  EXPECT_EQ(c.phases[0]->label(), "pour(rising)");
  EXPECT_EQ(c.phases[1]->type(), "relax");
  EXPECT_EQ(c.phases[2]->label(), "measure(m)");
  EXPECT_EQ(c.filled["phases"][0]["rise_velocity"], 0.15);
  EXPECT_EQ(c.filled["phases"][1]["max_time"], 500.0);
}

// Every campaign the project ships: the small ones, the bases of the reduced study, and
// each case of the study's sweeps (full-size and reduced).
// (document, the file it stands for: relative paths inside resolve against its folder)
std::vector<std::pair<json, std::string>> shipped_campaigns() {
  std::vector<std::pair<json, std::string>> out;
  const std::string root = GRANPACK_SOURCE_DIR;
  for (const char* dir : {"/campaigns", "/campaigns/study-reduced/bases"})
    for (const auto& e : std::filesystem::directory_iterator(root + dir))
      if (e.path().extension() == ".json") out.emplace_back(read_json_file(e.path().string()), e.path().string());
  for (const char* dir : {"/campaigns/study", "/campaigns/study-reduced"})
    for (const auto& c : load_sweep(root + dir).cases) out.emplace_back(c.campaign, c.name + ".json");
  return out;
}

TEST(Campaign, ShippedCampaignsAreValid) {
  const auto all = shipped_campaigns();
  for (const auto& [doc, file] : all) EXPECT_NO_THROW(parse_campaign(doc, file)) << file;
  EXPECT_GE(all.size(), 100u);  // 7 small, 4 bases, 63 full-size and 30 reduced cases
}

TEST(Campaign, TheWrittenCampaignIsItselfAValidCampaignThatWritesTheSame) {
  // Every shipped campaign and study base, flat and rough, fixed and rising: the campaign
  // as run (campaign.json, every default filled in) parses again and fills to itself.
  for (const auto& [doc, file] : shipped_campaigns()) {
    const CampaignConfig first = parse_campaign(doc, file);
    CampaignConfig again;
    ASSERT_NO_THROW(again = parse_campaign(first.filled, "campaign.json")) << first.filled.dump(1);
    EXPECT_EQ(again.filled, first.filled) << first.name;
  }
}

TEST(Campaign, CommentsAreAllowed) {
  const json doc = parse_json_text(R"({
    // a pour into a narrow silo
    "name": "commented", /* the seed of every draw */ "seed": 2,
    "container": {"radius": 3.0},
    "phases": [{"type": "measure", "name": "final"}]  // nothing else
  })",
                                   "commented.json");
  const CampaignConfig c = parse_campaign(doc, "commented.json");
  EXPECT_EQ(c.name, "commented");
  EXPECT_EQ(c.seed, 2u);
}

TEST(DidYouMean, SuggestsCloseKeysOnly) {
  EXPECT_EQ(did_you_mean("mu_wal", {"mu", "mu_wall", "kn"}), "mu_wall");
  EXPECT_EQ(did_you_mean("banana", {"mu", "mu_wall", "kn"}), "");
}

}  // namespace
}  // namespace granpack

// The contact histories as the laws declare them: a scene keeps exactly the channels of
// its laws, per pair and against every wall, and checkpoints move every channel under its
// own name, to the bit.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "core/checkpoint.hpp"
#include "core/h5io.hpp"
#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

using test::sphere;
using test::store_of;

ContactParams frictionless() {
  ContactParams c;
  c.mu = c.mu_wall = 0.0;
  return c;
}
ContactParams sliding() { return ContactParams{}; }
ContactParams rolling() {
  ContactParams c;
  c.rolling_friction = 0.1;
  c.rolling_stiffness = 2.25 * c.kn * 0.01;
  c.rolling_damping = c.gamma_n;
  return c;
}

// Two spheres pressed together on the base of a cylinder, one against the side wall,
// sliding and spinning so that every contact slides and rolls; the spins about x and z
// and the velocities along y keep every friction force horizontal, so nothing lifts off.
Simulation pressed_pair(const ContactParams& contact) {
  SceneConfig s = test::free_scene(1e-4);
  s.gravity = 1.0;
  s.container = Container{2.0};
  s.contact = contact;
  const double z = 0.5 - 5e-6;  // resting on the base; the pair and the side wall 1e-3 deep
  return Simulation(s, store_of({sphere(1, {0.502, 0, z}, {0, 0.2, 0}, {1.0, 0, 0.5}),
                                 sphere(2, {1.501, 0, z}, {0, -0.1, 0}, {2.0, 0, -1.0})}));
}

TEST(ContactHistory, EachLawDeclaresTheChannelsItKeeps) {
  EXPECT_EQ(declared_history(frictionless()), 0u);
  EXPECT_EQ(declared_history(sliding()), history_bit(kSliding));
  EXPECT_EQ(declared_history(rolling()), history_bit(kSliding) | history_bit(kRolling));
}

TEST(ContactHistory, ASceneKeepsTheChannelsOfItsLawsForPairsAndWalls) {
  for (const ContactParams& c : {frictionless(), sliding(), rolling()}) {
    Simulation sim = pressed_pair(c);
    sim.step(20);
    const HistoryMask want = declared_history(c);
    const PairList& pl = sim.pairs();
    const ParticleStore& p = sim.particles();
    ASSERT_EQ(pl.channels, want);
    EXPECT_EQ(p.wall_history_channels(), want);
    for (size_t ch = 0; ch < kHistoryChannels; ++ch) {
      const bool kept = has_channel(want, ch);
      EXPECT_EQ(pl.history[ch].size(), kept ? pl.size() : 0u) << "channel " << ch;
      for (size_t w = 0; w < kMaxWalls; ++w)
        EXPECT_EQ(p.wall_history[ch][w].size(), kept && w < 2 ? p.size() : 0u) << "channel " << ch << " wall " << w;
    }
    // The records carry what is kept, stretched where the contact slides or rolls.
    const auto contacts = sim.contacts();
    ASSERT_EQ(contacts.size(), 4u);  // the pair, both on the base, one on the side wall
    for (const auto& r : contacts)
      for (size_t ch = 0; ch < kHistoryChannels; ++ch)
        EXPECT_EQ(r.history[ch] != Vec3{}, has_channel(want, ch)) << r.i << "-" << r.j << " channel " << ch;
  }
}

TEST(ContactHistory, RecordsSetAndReadOnlyTheKeptChannels) {
  PairList pl;
  pl.i = {0};
  pl.j = {1};
  pl.channels = history_bit(kSliding);
  pl.history[kSliding].resize(1);
  ContactHistory h;
  h[kSliding] = {1, 2, 3};
  h[kRolling] = {4, 5, 6};
  pl.set_history(0, h);
  const ContactHistory back = pl.history_of(0);
  EXPECT_EQ(back[kSliding], (Vec3{1, 2, 3}));
  EXPECT_EQ(back[kRolling], Vec3{});  // not kept: nothing stored, zero read

  ParticleStore p = store_of({sphere(1, {0, 0, 0.5})});
  p.enable_wall_history(history_bit(kRolling), 3);
  p.set_wall_history(2, 0, h);
  EXPECT_EQ(p.wall_history_of(2, 0)[kRolling], (Vec3{4, 5, 6}));
  EXPECT_EQ(p.wall_history_of(2, 0)[kSliding], Vec3{});
  EXPECT_FALSE(p.wall_history_of(2, 0).at_rest());
  EXPECT_TRUE(p.wall_history_of(0, 0).at_rest());
  EXPECT_STREQ(wall_history_field(kSliding, 0), "wall_shear_side");
  EXPECT_STREQ(wall_history_field(kRolling, 2), "wall_roll_cone");
}

TEST(ContactHistory, ACheckpointStoresEachChannelUnderItsNameAndReadsItBackToTheBit) {
  Simulation sim = pressed_pair(rolling());
  sim.step(20);
  Checkpoint c;
  c.state = sim.capture();
  c.meta.step = sim.step_count();
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-history-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "c.h5").string();
  write_checkpoint_file(path, c);
  {
    auto f = h5::File::open_read(path);
    for (const char* name : {"/pairs/shear", "/pairs/roll", "/particles/wall_shear_side", "/particles/wall_roll_side",
                             "/particles/wall_shear_base", "/particles/wall_roll_base"})
      EXPECT_TRUE(f.exists(name)) << name;
  }
  const Checkpoint back = read_checkpoint_file(path);
  const auto& a = c.state;
  const auto& b = back.state;
  ASSERT_EQ(b.pairs.channels, a.pairs.channels);
  for (size_t ch = 0; ch < kHistoryChannels; ++ch) {
    ASSERT_EQ(b.pairs.history[ch].size(), a.pairs.history[ch].size());
    EXPECT_EQ(
        std::memcmp(b.pairs.history[ch].data(), a.pairs.history[ch].data(), a.pairs.history[ch].size() * sizeof(Vec3)),
        0);
    for (size_t w = 0; w < 2; ++w) {
      ASSERT_EQ(b.particles.wall_history[ch][w].size(), a.particles.size());
      EXPECT_EQ(std::memcmp(b.particles.wall_history[ch][w].data(), a.particles.wall_history[ch][w].data(),
                            a.particles.size() * sizeof(Vec3)),
                0);
    }
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace granpack

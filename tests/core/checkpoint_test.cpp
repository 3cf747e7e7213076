// A restored state continues to the bit; damaged checkpoints are detected and skipped.
#include <gtest/gtest.h>

#include <cstring>
#include <functional>
#include <filesystem>
#include <fstream>

#include <hdf5.h>

#include "core/checkpoint.hpp"
#include "core/errors.hpp"
#include "core/lammps_data.hpp"
#include "core/snapshot.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

SceneConfig scene() {
  SceneConfig s;
  s.container = Container{10.0};
  return s;
}

ParticleStore settled() {
  auto d = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
  for (auto& v : d.particles.velocity) v.x += 0.02;
  return d.particles;
}

std::string temp_dir(const std::string& name) {
  const auto dir = fs::temp_directory_path() / ("granpack-ckpt-" + std::to_string(::getpid())) / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

// The simulation's state, written to DIR/c.h5 of a fresh scratch folder; returns the path.
std::string write_state(const Simulation& sim, const std::string& dir_name, Checkpoint* written = nullptr) {
  Checkpoint c;
  c.state = sim.capture();
  c.meta.step = sim.step_count();
  const std::string path = temp_dir(dir_name) + "/c.h5";
  write_checkpoint_file(path, c);
  if (written) *written = std::move(c);
  return path;
}

TEST(Checkpoint, ResumedStateContinuesBitIdentically) {
  Simulation straight(scene(), settled());
  straight.step(200);
  const auto expect = sorted_by_id(straight.particles());

  Simulation first(scene(), settled());
  first.step(120);
  Checkpoint back = read_checkpoint_file(write_state(first, "bit"));
  Simulation second(scene(), ParticleStore{});
  second.restore(std::move(back.state));
  second.step(80);
  const auto got = sorted_by_id(second.particles());
  ASSERT_EQ(got.size(), expect.size());
  EXPECT_EQ(std::memcmp(got.position.data(), expect.position.data(), got.size() * sizeof(Vec3)), 0);
  EXPECT_EQ(std::memcmp(got.angular_velocity.data(), expect.angular_velocity.data(), got.size() * sizeof(Vec3)), 0);
}

// Steps the simulation `every` steps at a time and submits a checkpoint after each, `count`
// times, into a store of `keep`; the store is drained and must report no error.
void write_checkpoints(Simulation& sim, const std::string& dir, int keep, int count, int every) {
  CheckpointStore store(dir, keep);
  for (int k = 0; k < count; ++k) {
    sim.step(every);
    auto c = std::make_shared<Checkpoint>();
    c->state = sim.capture();
    c->meta.step = sim.step_count();
    store.submit(c);
  }
  store.drain();
  EXPECT_TRUE(store.take_errors().empty());
}

TEST(CheckpointStore, KeepsTheNewestAndFallsBackPastDamage) {
  const std::string dir = temp_dir("store");
  Simulation sim(scene(), settled());
  write_checkpoints(sim, dir, 2, 3, 10);
  EXPECT_FALSE(fs::exists(dir + "/ckpt-000000000010.h5"));  // only `keep` retained
  EXPECT_TRUE(fs::exists(dir + "/ckpt-000000000020.h5"));
  EXPECT_TRUE(fs::exists(dir + "/ckpt-000000000030.h5"));

  CheckpointStore store(dir, 2);
  std::vector<std::string> notes;
  auto note = [&](const std::string& m) { notes.push_back(m); };
  EXPECT_EQ(store.load_newest_valid(note)->meta.step, 30);

  // Corrupt one byte in the middle of the newest: the CRC catches it.
  {
    std::fstream f(dir + "/ckpt-000000000030.h5", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(dir + "/ckpt-000000000030.h5") / 2));
    f.put('\x5a');
  }
  auto c = store.load_newest_valid(note);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->meta.step, 20);
  ASSERT_FALSE(notes.empty());
  EXPECT_NE(notes.back().find("ckpt-000000000030.h5"), std::string::npos) << notes.back();

  // Truncate the other: nothing usable is left.
  fs::resize_file(dir + "/ckpt-000000000020.h5", 1000);
  EXPECT_FALSE(store.load_newest_valid(note));
}

TEST(CheckpointStore, AnEditedManifestReachesNoFileOutsideTheFolder) {
  const std::string dir = temp_dir("hostile-manifest");
  const std::string victim = fs::path(dir).parent_path().string() + "/victim.txt";
  std::ofstream(victim) << "not the store's";
  Simulation sim(scene(), settled());
  fs::create_directories(dir);
  // A manifest whose oldest entries name files outside the folder, by relative and absolute path.
  std::ofstream(dir + "/manifest.json") << R"({"format": "granpack-checkpoint-manifest", "checkpoints": [)"
                                        << R"({"file": "../victim.txt", "step": 1},)"
                                        << R"({"file": ")" << victim << R"(", "step": 2}]})";
  write_checkpoints(sim, dir, 1, 2, 5);
  EXPECT_TRUE(fs::exists(victim)) << "pruning removed a file outside the checkpoint folder";
  // The same hostile entries on the reading side are ignored with a note, never opened.
  std::ofstream(dir + "/manifest.json") << R"({"checkpoints": [{"file": "../victim.txt", "step": 99}]})";
  std::vector<std::string> notes;
  CheckpointStore store(dir, 1);
  EXPECT_FALSE(store.load_newest_valid([&](const std::string& m) { notes.push_back(m); }));
  ASSERT_FALSE(notes.empty());
  EXPECT_NE(notes.front().find("not a checkpoint file of this folder"), std::string::npos) << notes.front();
  EXPECT_TRUE(fs::exists(victim));
  fs::remove(victim);
}

TEST(Checkpoint, DataChangedInsideTheFileIsCaughtWithoutAManifest) {
  Simulation sim(scene(), settled());
  sim.step(10);
  Checkpoint c;
  const std::string path = write_state(sim, "digest", &c);
  EXPECT_NO_THROW(read_checkpoint_file(path));
  // Rewrite one velocity through HDF5 itself: the file stays well-formed, only its data changed.
  {
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    hid_t ds = H5Dopen2(f, "/particles/velocity", H5P_DEFAULT);
    std::vector<double> v(3 * c.state.particles.size());
    ASSERT_GE(H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    v[7] += 1e-9;
    ASSERT_GE(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
    H5Dclose(ds);
    H5Fclose(f);
  }
  try {
    read_checkpoint_file(path);
    ADD_FAILURE() << "a changed checkpoint was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("CRC-32 stored in the file"), std::string::npos) << e.what();
  }
}

TEST(CheckpointStore, AFailedWriteIsReportedAndNotRecorded) {
  const std::string dir = temp_dir("fail");
  Simulation sim(scene(), settled());
  CheckpointStore store(dir, 2);
  // The folder disappears under the writer (as on a lost or full disk).
  fs::remove_all(dir);
  std::ofstream(dir) << "a file where the folder was";
  auto c = std::make_shared<Checkpoint>();
  c->state = sim.capture();
  c->meta.step = 5;
  store.submit(c);
  store.drain();
  const auto errors = store.take_errors();
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("step 5"), std::string::npos) << errors[0];
  EXPECT_EQ(store.written(), 0);
  fs::remove(dir);
}

}  // namespace
}  // namespace granpack

namespace granpack {
namespace {

TEST(Checkpoint, RestoredStateRebuiltAtOnceContinuesBitIdentically) {
  // A state without the positions of the last rebuild (as runs on several ranks write
  // it) is rebuilt at the first step; the trajectory does not change.
  Simulation straight(scene(), settled());
  straight.step(200);
  const auto expect = sorted_by_id(straight.particles());
  Simulation first(scene(), settled());
  first.step(120);
  SimulationState s = first.capture();
  s.positions_at_build.clear();
  Simulation second(scene(), ParticleStore{});
  second.restore(std::move(s));
  second.step(80);
  const auto got = sorted_by_id(second.particles());
  EXPECT_EQ(std::memcmp(got.position.data(), expect.position.data(), got.size() * sizeof(Vec3)), 0);
}

}  // namespace
}  // namespace granpack

namespace granpack {
namespace {

SceneConfig scene_with_drag() {
  SceneConfig s;
  s.container = Container{10.0};
  s.drag = 0.2;
  return s;
}

// The settled pack with its bottom layer frozen (a rough base) and the rest stirred.
ParticleStore pack_with_frozen_base() {
  ParticleStore p = settled();
  p.enable_frozen();
  for (size_t k = 0; k < p.size(); ++k) {
    p.frozen[k] = p.position[k].z < 1.5;
    if (p.frozen[k]) p.velocity[k] = p.angular_velocity[k] = Vec3{};
  }
  return p;
}

// 300 steps straight, against 120 steps, the state taken by capture, 180 more steps.
void expect_continuation_identical(const std::function<SimulationState(const Simulation&)>& capture, Domain* domain) {
  Simulation straight(scene_with_drag(), pack_with_frozen_base());
  straight.step(300);
  const auto expect = sorted_by_id(straight.particles());
  Simulation first(scene_with_drag(), pack_with_frozen_base(), domain);
  first.step(120);
  SimulationState s = capture(first);
  Simulation second(scene_with_drag(), ParticleStore{});
  second.restore(std::move(s));
  second.step(180);
  const auto got = sorted_by_id(second.particles());
  EXPECT_EQ(std::memcmp(got.position.data(), expect.position.data(), got.size() * sizeof(Vec3)), 0);
}

TEST(Checkpoint, RebuiltAtOnceWithFrozenParticlesAndDrag) {
  expect_continuation_identical(
      [](const Simulation& sim) {
        SimulationState s = sim.capture();
        s.positions_at_build.clear();
        return s;
      },
      nullptr);
}

TEST(Checkpoint, CanonicalStateContinuesBitIdentically) {
  Domain one;
  expect_continuation_identical([](const Simulation& sim) { return sim.capture_canonical(); }, &one);
}

}  // namespace
}  // namespace granpack

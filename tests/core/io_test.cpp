// LAMMPS data files and snapshots.
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <filesystem>
#include <fstream>

#include <hdf5.h>

#include "core/errors.hpp"
#include "core/h5io.hpp"
#include "core/lammps_data.hpp"
#include "core/snapshot.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string temp_path(const std::string& name) { return test::scratch("io", name); }

TEST(LammpsData, ReadsTheSharedSettledPacking) {
  const auto d = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
  EXPECT_EQ(d.particles.size(), 8000u);
  EXPECT_TRUE(d.had_velocities);
  EXPECT_EQ(d.timestep, 600000);
  EXPECT_EQ(d.particles.id.front(), 1);
  EXPECT_EQ(d.particles.id.back(), 8000);
  EXPECT_NEAR(d.particles.mass[0], 1.0, 1e-9);  // density 6/pi
}

TEST(LammpsData, BadFilesGiveOneClearMessage) {
  auto expect_error = [](const std::string& text, const std::string& what) {
    const std::string path = temp_path("bad.data");
    std::ofstream(path) << text;
    try {
      read_lammps_data(path);
      FAIL() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  };
  expect_error("title\n\n2 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n", "header says 2 atoms");
  expect_error("title\n\n1 atoms\n\nAtoms # atomic\n\n1 1 0 0 0\n", "atom_style sphere");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 -1 1.9 0 0 0\n", "non-positive diameter");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 zero 0\n", "expected 'id type diameter");
  expect_error("title\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n", "no 'N atoms' line");
  // Ids the wall markers would collide with, counts that are not whole, repeated data.
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n-1 1 1 1.9 0 0 0\n", "atom ids are positive");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n0 1 1 1.9 0 0 0\n", "atom ids are positive");
  expect_error("title\n\n1.5 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n", "a whole number");
  expect_error("title\n\n1e3 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n", "a whole number");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n\nAtoms # sphere\n\n2 1 1 1.9 0 0 0\n",
               "appears twice");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 0 0 0\n\nVelocities\n\n1 0 0 0 0 0 0\n1 1 0 0 0 0 0\n",
               "a second velocity line");
  // Not numbers to the stream (nan, inf, beyond the double range): refused as such.
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 1 1.9 nan 0 0\n", "expected 'id type diameter");
  expect_error("title\n\n1 atoms\n\nAtoms # sphere\n\n1 1 1e999 1.9 0 0 0\n", "expected 'id type diameter");
  EXPECT_THROW(read_lammps_data(temp_path("missing.data")), InputError);
}

TEST(Snapshot, RoundTripKeepsEveryField) {
  SceneConfig s = test::free_scene();
  s.gravity = 1.0;
  s.container = Container{4.0};
  Simulation sim(s, test::store_of({test::sphere(2, {0, 0, 0.499}), test::sphere(1, {0, 0, 1.498}, {0.1, 0, 0})}));
  sim.step(10);
  const Snapshot a = take_snapshot(sim, "{\"name\":\"t\"}", "final");
  const std::string path = temp_path("snap.h5");
  write_snapshot(path, a);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  const Snapshot b = read_snapshot(path);
  ASSERT_EQ(b.particles.size(), 2u);
  EXPECT_EQ(b.particles.id[0], 1);  // ascending id
  EXPECT_EQ(b.particles.position[1].z, a.particles.position[1].z);
  EXPECT_EQ(b.contacts.size(), a.contacts.size());
  ASSERT_GE(b.contacts.size(), 2u);  // the pair and the base
  EXPECT_EQ(b.contacts[0].force_normal.z, a.contacts[0].force_normal.z);
  EXPECT_EQ(b.step, 10);
  EXPECT_EQ(b.container_radius, 4.0);
  EXPECT_EQ(b.campaign, "{\"name\":\"t\"}");
}

TEST(Snapshot, DeclaredSizesBeyondTheFileAreRefusedBeforeAllocating) {
  // A small file whose /particles/id declares 1e9 rows (storage never written): reading
  // it must not try to allocate 8 GB.
  const std::string path = temp_path("huge-declared.h5");
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hsize_t dims[1] = {1000000000};
  hid_t space = H5Screate_simple(1, dims, nullptr);
  hid_t ds = H5Dcreate2(f, "/particles/id", H5T_NATIVE_INT64, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  H5Dclose(ds);
  H5Sclose(space);
  H5Pclose(lcpl);
  H5Fclose(f);
  ASSERT_LT(fs::file_size(path), 100000u);
  try {
    h5::File::open_read(path).read<int64_t>("/particles/id");
    ADD_FAILURE() << "read a dataset that cannot exist";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("declares 1000000000 rows"), std::string::npos) << e.what();
  }
}

TEST(Snapshot, DamagedFileIsAnInputError) {
  const std::string path = temp_path("damaged.h5");
  std::ofstream(path) << "not hdf5 at all";
  EXPECT_THROW(read_snapshot(path), InputError);
}

}  // namespace
}  // namespace granpack

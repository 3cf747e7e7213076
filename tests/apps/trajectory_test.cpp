// Trajectories (frames and their XDMF index) and `granpack convert`, as a user runs them.
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/h5io.hpp"
#include "core/lammps_data.hpp"
#include "core/snapshot.hpp"
#include "process.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string temp(const std::string& name) { return test::scratch("trajectory", name); }

using test::read_text;

// A small pour watched every 1000 steps, checkpointed every 2000.
std::string poured_campaign() {
  const std::string path = temp("pour.json");
  std::ofstream(path) << R"({ "name": "watched", "container": { "radius": 3.0 },
    "phases": [ { "type": "pour", "mode": "fixed", "count": 60, "height": 8.0, "fill_fraction": 0.3 },
                { "type": "run", "steps": 3000 } ],
    "checkpoint": { "every_steps": 2000, "keep": 50 },
    "output": { "log_every_steps": 1000, "trajectory_every_steps": 1000 } })";
  return path;
}

struct DataItem {
  std::string file, dataset;
  std::vector<size_t> dims;
};

std::vector<DataItem> data_items(const std::string& xdmf) {
  std::vector<DataItem> out;
  static const std::regex item("<DataItem Dimensions=\"([0-9 ]+)\"[^>]*Format=\"HDF\">([^:<]+):([^<]+)</DataItem>");
  for (auto it = std::sregex_iterator(xdmf.begin(), xdmf.end(), item); it != std::sregex_iterator(); ++it) {
    DataItem d{(*it)[2], (*it)[3], {}};
    std::istringstream dims((*it)[1].str());
    for (size_t v; dims >> v;) d.dims.push_back(v);
    out.push_back(d);
  }
  return out;
}

TEST(Trajectory, EveryPathAndShapeTheXdmfNamesIsInTheFrames) {
  const std::string out = temp("run");
  fs::remove_all(out);
  const auto r = test::run_granpack({"run", poured_campaign(), "--out", out});
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string xdmf = read_text(fs::path(out) / "trajectory.xdmf");
  const auto items = data_items(xdmf);
  ASSERT_GT(items.size(), 10u);
  size_t frames = 0;
  for (const auto& e : fs::directory_iterator(fs::path(out) / "trajectory")) frames += e.path().extension() == ".h5";
  // One frame per 1000 steps of the run: the pour's steps plus the 3000 of the run phase.
  const auto summary = nlohmann::json::parse(read_text(fs::path(out) / "summary.json"));
  int64_t steps = 0;
  for (const auto& ph : summary["phases"]) steps += ph["steps"].get<int64_t>();
  EXPECT_EQ(static_cast<int64_t>(frames), steps / 1000);
  for (const auto& d : items) {
    const fs::path file = fs::path(out) / d.file;
    ASSERT_TRUE(fs::exists(file)) << d.file;
    auto f = h5::File::open_read(file.string());
    ASSERT_TRUE(f.exists(d.dataset)) << d.file << ":" << d.dataset;
    const size_t cols = d.dims.size() == 2 ? d.dims[1] : 1;
    const size_t n = d.dataset == "/particles/id" || d.dataset == "/contact_lines/nodes"
                         ? f.read<int64_t>(d.dataset, cols).size()
                         : f.read<double>(d.dataset, cols).size();
    EXPECT_EQ(n, d.dims[0] * cols) << d.file << ":" << d.dataset;
  }
  // Times increase frame by frame; the frames' contact lines join spheres that touch.
  std::vector<double> times;
  static const std::regex time("<Time Value=\"([^\"]+)\"/>");
  for (auto it = std::sregex_iterator(xdmf.begin(), xdmf.end(), time); it != std::sregex_iterator(); ++it)
    times.push_back(std::stod((*it)[1]));
  ASSERT_EQ(times.size(), frames);
  for (size_t k = 1; k < times.size(); ++k) EXPECT_GT(times[k], times[k - 1]);
  ASSERT_NE(xdmf.find("Polyline"), std::string::npos);
  size_t lines = 0;
  for (const auto& e : fs::directory_iterator(fs::path(out) / "trajectory")) {
    auto f = h5::File::open_read(e.path().string());
    const auto nodes = f.read<int64_t>("/contact_lines/nodes", 2);
    const auto x = f.read<double>("/particles/position", 3);
    const auto d = f.read<double>("/particles/diameter");
    lines += nodes.size() / 2;
    for (size_t k = 0; k < nodes.size(); k += 2) {
      const auto a = static_cast<size_t>(nodes[k]), b = static_cast<size_t>(nodes[k + 1]);
      ASSERT_LT(std::max(a, b), d.size());
      double r2 = 0;
      for (int c = 0; c < 3; ++c) r2 += (x[3 * a + c] - x[3 * b + c]) * (x[3 * a + c] - x[3 * b + c]);
      EXPECT_LT(std::sqrt(r2), 0.5 * (d[a] + d[b])) << e.path() << ": a contact line between spheres apart";
    }
  }
  EXPECT_GT(lines, 0u);
}

TEST(Trajectory, AResumedRunWritesTheSameFramesAndIndex) {
  const std::string whole = temp("whole"), resumed = temp("resumed");
  fs::remove_all(whole);
  fs::remove_all(resumed);
  ASSERT_EQ(test::run_granpack({"run", poured_campaign(), "--out", whole}).status, 0);
  // The resumed copy keeps only its oldest checkpoint and the frames up to it.
  fs::copy(whole, resumed, fs::copy_options::recursive);
  std::vector<fs::path> checkpoints;
  for (const auto& e : fs::directory_iterator(fs::path(resumed) / "checkpoints"))
    if (e.path().extension() == ".h5") checkpoints.push_back(e.path());
  std::sort(checkpoints.begin(), checkpoints.end());
  ASSERT_GE(checkpoints.size(), 3u);
  const int64_t kept = std::stoll(checkpoints.front().stem().string().substr(5));
  for (size_t k = 1; k < checkpoints.size(); ++k) fs::remove(checkpoints[k]);
  for (const auto& e : fs::directory_iterator(fs::path(resumed) / "trajectory"))
    if (std::stoll(e.path().stem().string().substr(6)) > kept) fs::remove(e.path());
  fs::remove(fs::path(resumed) / "trajectory.xdmf");
  const auto r = test::run_granpack({"run", poured_campaign(), "--out", resumed, "--resume"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(read_text(fs::path(resumed) / "trajectory.xdmf"), read_text(fs::path(whole) / "trajectory.xdmf"));
  for (const auto& e : fs::directory_iterator(fs::path(whole) / "trajectory")) {
    const auto a = read_snapshot(e.path().string());
    const auto b = read_snapshot((fs::path(resumed) / "trajectory" / e.path().filename()).string());
    EXPECT_TRUE(snapshots_identical(a, b)) << e.path().filename();
  }
}

TEST(Convert, SnapshotToLammpsDataAndDumpAndBack) {
  const std::string out = temp("convert-run");
  fs::remove_all(out);
  ASSERT_EQ(test::run_granpack({"run", poured_campaign(), "--out", out}).status, 0);
  std::string frame;
  for (const auto& e : fs::directory_iterator(fs::path(out) / "trajectory")) frame = std::max(frame, e.path().string());
  const Snapshot original = read_snapshot(frame);
  for (const char* ext : {".data", ".dump", ".lammpstrj"}) {
    const std::string lammps = temp(std::string("pack") + ext), back = temp(std::string("back-") + (ext + 1) + ".h5");
    const auto to = test::run_granpack({"convert", frame, lammps});
    ASSERT_EQ(to.status, 0) << to.output;
    const auto from = test::run_granpack({"convert", lammps, back});
    ASSERT_EQ(from.status, 0) << from.output;
    const Snapshot s = read_snapshot(back);
    const auto& p = s.particles;
    const auto& q = original.particles;
    ASSERT_EQ(p.size(), q.size()) << ext;
    EXPECT_EQ(p.id, q.id) << ext;
    EXPECT_EQ(0, std::memcmp(p.position.data(), q.position.data(), q.size() * sizeof(Vec3))) << ext;
    EXPECT_EQ(0, std::memcmp(p.velocity.data(), q.velocity.data(), q.size() * sizeof(Vec3))) << ext;
    EXPECT_EQ(0, std::memcmp(p.angular_velocity.data(), q.angular_velocity.data(), q.size() * sizeof(Vec3))) << ext;
    EXPECT_EQ(p.diameter, q.diameter) << ext;
    // The data file stores a density: the mass comes back to within rounding.
    for (size_t k = 0; k < q.size(); ++k) EXPECT_NEAR(p.mass[k], q.mass[k], 4e-16 * q.mass[k]) << ext;
    EXPECT_EQ(s.step, original.step) << ext;
  }
  // The data file is one LAMMPS reads: the header counts and the sphere style.
  const std::string data = read_text(temp("pack.data"));
  EXPECT_NE(data.find(std::to_string(original.particles.size()) + " atoms\n"), std::string::npos);
  EXPECT_NE(data.find("Atoms # sphere"), std::string::npos);
}

TEST(Convert, ARadiusMakesALammpsPackOneTheAnalysisMeasures) {
  const std::string out = temp("convert-radius-run");
  fs::remove_all(out);
  ASSERT_EQ(test::run_granpack({"run", poured_campaign(), "--out", out}).status, 0);
  std::string frame;
  for (const auto& e : fs::directory_iterator(fs::path(out) / "trajectory")) frame = std::max(frame, e.path().string());
  const std::string dump = temp("radius.dump"), bare = temp("bare.h5"), with = temp("with-radius.h5");
  ASSERT_EQ(test::run_granpack({"convert", frame, dump}).status, 0);
  ASSERT_EQ(test::run_granpack({"convert", dump, bare}).status, 0);
  auto r = test::run_granpack({"analyze", bare, "--out", temp("bare-report")});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("no container"), std::string::npos) << r.output;
  const double R = read_snapshot(frame).container_radius;
  ASSERT_EQ(test::run_granpack({"convert", dump, with, "--radius", std::to_string(R)}).status, 0);
  EXPECT_DOUBLE_EQ(read_snapshot(with).container_radius, R);
  r = test::run_granpack({"analyze", with, "--out", temp("radius-report")});
  EXPECT_EQ(r.status, 0) << r.output;
  r = test::run_granpack({"convert", dump, with, "--radius", "-1"});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("--radius"), std::string::npos) << r.output;
}

TEST(Convert, UnknownKindsAndBadDumpsExitTwo) {
  const std::string txt = temp("pack.txt");
  std::ofstream(txt) << "x";
  auto r = test::run_granpack({"convert", txt, temp("out.h5")});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("unknown file kind"), std::string::npos) << r.output;
  const std::string dump = temp("bad.dump");
  std::ofstream(dump) << "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                         "ITEM: ATOMS id x y z\n1 0.5 0.5 0.5\n";
  r = test::run_granpack({"convert", dump, temp("out.h5")});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("diameter or radius"), std::string::npos) << r.output;
  std::ofstream(dump) << "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                         "ITEM: ATOMS id x y z diameter mass\n1 0.5 0.5 0.5 1 1\n";
  r = test::run_granpack({"convert", dump, temp("out.h5")});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("the frame ends after 1 of 2 atoms"), std::string::npos) << r.output;
  // A column named twice would index past the numbers of a line (found by fuzzing).
  std::ofstream(dump) << "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                         "ITEM: ATOMS id x y z z diameter mass\n1 0.5 0.5 0.5 0.5 1 1\n";
  r = test::run_granpack({"convert", dump, temp("out.h5")});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("named twice"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace granpack

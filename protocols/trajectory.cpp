#include "protocols/trajectory.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <regex>
#include <unordered_map>

#include "core/fsync.hpp"
#include "core/h5io.hpp"

namespace granpack {

namespace fs = std::filesystem;

namespace {

// The particle-particle contacts as line cells between particle rows, with the force
// magnitudes as cell data.
struct ContactLines {
  std::vector<int64_t> nodes;  // 2 per line
  std::vector<double> fn, ft;
};

ContactLines contact_lines(const Snapshot& s) {
  std::unordered_map<int64_t, int64_t> row;
  row.reserve(s.particles.size());
  for (size_t k = 0; k < s.particles.size(); ++k) row.emplace(s.particles.id[k], static_cast<int64_t>(k));
  ContactLines l;
  for (const auto& c : s.contacts) {
    if (c.j < 0) continue;  // a wall: no second node
    const auto a = row.find(c.i), b = row.find(c.j);
    if (a == row.end() || b == row.end()) continue;
    l.nodes.push_back(a->second);
    l.nodes.push_back(b->second);
    l.fn.push_back(norm(c.force_normal));
    l.ft.push_back(norm(c.force_tangential));
  }
  return l;
}

std::string data_item(const std::string& file, const std::string& dataset, const std::string& dims, const char* number,
                      int precision) {
  return "<DataItem Dimensions=\"" + dims + "\" NumberType=\"" + number + "\" Precision=\"" +
         std::to_string(precision) + "\" Format=\"HDF\">" + file + ":" + dataset + "</DataItem>";
}

std::string format_time(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", t);
  return buf;
}

}  // namespace

TrajectoryFrame write_trajectory_frame(const std::string& path, const Snapshot& s) {
  const ContactLines lines = contact_lines(s);
  const auto count = static_cast<int64_t>(lines.fn.size());
  write_snapshot(path, s, [&](h5::File& f) {
    f.write("/contact_lines/nodes", lines.nodes, 2);
    f.write("/contact_lines/force_normal", lines.fn);
    f.write("/contact_lines/force_tangential", lines.ft);
    f.set_attr("contact_lines", count);
    f.describe("/contact_lines/nodes", "1", "rows in /particles of the two spheres of each particle contact");
    f.describe("/contact_lines/force_normal", "m g", "magnitude of the normal force of the contact");
    f.describe("/contact_lines/force_tangential", "m g", "magnitude of the tangential force of the contact");
  });
  return {s.step, s.time, static_cast<int64_t>(s.particles.size()), count};
}

std::string TrajectoryWriter::frame_file(int64_t step) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "trajectory/frame-%012lld.h5", static_cast<long long>(step));
  return buf;
}

std::string trajectory_xdmf(const std::vector<TrajectoryFrame>& frames) {
  std::string x = "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n";
  x += "  <Grid Name=\"trajectory\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const auto& fr : frames) {
    const std::string file = TrajectoryWriter::frame_file(fr.step);
    const std::string n = std::to_string(fr.particles), l = std::to_string(fr.contact_lines);
    const std::string geometry = "     <Geometry GeometryType=\"XYZ\">" +
                                 data_item(file, "/particles/position", n + " 3", "Float", 8) + "</Geometry>\n";
    auto attribute = [&](const char* name, const char* type, const char* center, const std::string& item) {
      return std::string("     <Attribute Name=\"") + name + "\" AttributeType=\"" + type + "\" Center=\"" + center +
             "\">" + item + "</Attribute>\n";
    };
    x += "   <Grid Name=\"step " + std::to_string(fr.step) + "\" GridType=\"Collection\" CollectionType=\"Spatial\">\n";
    x += "    <Time Value=\"" + format_time(fr.time) + "\"/>\n";
    x += "    <Grid Name=\"particles\" GridType=\"Uniform\">\n";
    x += "     <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" + n + "\"/>\n" + geometry;
    x += attribute("id", "Scalar", "Node", data_item(file, "/particles/id", n, "Int", 8));
    x += attribute("diameter", "Scalar", "Node", data_item(file, "/particles/diameter", n, "Float", 8));
    x += attribute("velocity", "Vector", "Node", data_item(file, "/particles/velocity", n + " 3", "Float", 8));
    x += attribute("angular_velocity", "Vector", "Node",
                   data_item(file, "/particles/angular_velocity", n + " 3", "Float", 8));
    x += "    </Grid>\n";
    if (fr.contact_lines > 0) {
      x += "    <Grid Name=\"contacts\" GridType=\"Uniform\">\n";
      x += "     <Topology TopologyType=\"Polyline\" NodesPerElement=\"2\" NumberOfElements=\"" + l + "\">" +
           data_item(file, "/contact_lines/nodes", l + " 2", "Int", 8) + "</Topology>\n" + geometry;
      x += attribute("force_normal", "Scalar", "Cell", data_item(file, "/contact_lines/force_normal", l, "Float", 8));
      x += attribute("force_tangential", "Scalar", "Cell",
                     data_item(file, "/contact_lines/force_tangential", l, "Float", 8));
      x += "    </Grid>\n";
    }
    x += "   </Grid>\n";
  }
  x += "  </Grid>\n </Domain>\n</Xdmf>\n";
  return x;
}

TrajectoryWriter::TrajectoryWriter(std::string out_dir, int64_t every_steps)
    : dir_(std::move(out_dir)), every_(every_steps) {}

namespace {
// The frames in a folder (only names of the writer's own spelling), with their steps.
std::vector<std::pair<int64_t, fs::path>> frame_files(const fs::path& folder) {
  std::vector<std::pair<int64_t, fs::path>> out;
  if (!fs::is_directory(folder)) return out;
  static const std::regex name("frame-([0-9]{12})\\.h5");
  for (const auto& e : fs::directory_iterator(folder)) {
    std::smatch m;
    const std::string file = e.path().filename().string();
    if (std::regex_match(file, m, name)) out.emplace_back(std::stoll(m[1].str()), e.path());
  }
  return out;
}
}  // namespace

void TrajectoryWriter::start_fresh() {
  frames_.clear();
  std::error_code ec;
  for (const auto& [step, path] : frame_files(fs::path(dir_) / "trajectory")) fs::remove(path, ec);
  fs::remove(fs::path(dir_) / "trajectory.xdmf", ec);
}

void TrajectoryWriter::resume_at(int64_t step) {
  frames_.clear();
  if (!enabled()) return;
  for (const auto& [s, path] : frame_files(fs::path(dir_) / "trajectory")) {
    if (s > step) continue;  // written again when the run gets there
    try {
      auto f = h5::File::open_read(path.string());
      frames_.push_back({s, f.attr_double("time"), f.attr_int("particles"), f.attr_int("contact_lines")});
    } catch (const std::exception&) {
      // Not a frame of ours (frames are renamed into place whole): left out of the index.
    }
  }
  std::sort(frames_.begin(), frames_.end(), [](const auto& a, const auto& b) { return a.step < b.step; });
}

void TrajectoryWriter::write(const Snapshot& s) {
  fs::create_directories(fs::path(dir_) / "trajectory");
  const TrajectoryFrame fr = write_trajectory_frame((fs::path(dir_) / frame_file(s.step)).string(), s);
  frames_.erase(std::remove_if(frames_.begin(), frames_.end(), [&](const auto& f) { return f.step >= fr.step; }),
                frames_.end());
  frames_.push_back(fr);
  write_file_atomically((fs::path(dir_) / "trajectory.xdmf").string(), trajectory_xdmf(frames_));
}

}  // namespace granpack

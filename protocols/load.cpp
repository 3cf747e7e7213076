// load: replace the particles by those of a LAMMPS data file or a granpack snapshot.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/errors.hpp"
#include "core/lammps_data.hpp"
#include "core/snapshot.hpp"
#include "protocols/phases.hpp"

namespace granpack {

namespace {

bool is_hdf5(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char sig[8] = {};
  in.read(sig, 8);
  return in && std::string(sig, 8) == std::string("\x89HDF\r\n\x1a\n", 8);
}

class LoadPhase : public Phase {
 public:
  LoadPhase(std::string file, std::string shown) : file_(std::move(file)), shown_(std::move(shown)) {}
  std::string type() const override { return "load"; }

  void begin(PhaseContext& ctx) override {
    std::vector<ContactRecord> history;
    ParticleStore p;
    if (is_hdf5(file_)) {
      Snapshot s = read_snapshot(file_);
      p = std::move(s.particles);
      history = std::move(s.contacts);
    } else {
      p = read_lammps_data(file_).particles;
    }
    check_inside(ctx, p);
    check_timestep(ctx, p);
    count_ = static_cast<int64_t>(p.size());
    ctx.replace_particles(std::move(p));
    if (!history.empty()) ctx.sim.restore_contact_history(history);
  }
  bool done(PhaseContext&) override { return true; }
  void end(PhaseContext&, PhaseResult& r) override {
    r.extra["file"] = shown_;
    r.extra["particles"] = count_;
  }

 private:
  void check_inside(PhaseContext& ctx, const ParticleStore& p) const {
    const auto& box = ctx.sim.config().container;
    if (!box) return;
    for (size_t k = 0; k < p.size(); ++k) {
      const Vec3& x = p.position[k];
      const double rad = 0.5 * p.diameter[k];
      const double rho = std::hypot(x.x, x.y);
      // A small tolerance: a settled pack presses slightly into the walls.
      if (rho + rad > box->radius + 0.1 * rad || x.z - rad < -0.1 * rad) {
        std::ostringstream e;
        e << shown_ << ": particle " << p.id[k] << " at (" << x.x << ", " << x.y << ", " << x.z
          << ") lies outside the container (radius " << box->radius << ", base z = 0)";
        throw InputError(e.str());
      }
    }
  }
  void check_timestep(PhaseContext& ctx, const ParticleStore& p) const {
    double lightest = INFINITY;
    for (double m : p.mass) lightest = std::min(lightest, m);
    if (p.size() == 0) return;
    const double safe = largest_safe_timestep(ctx.sim.config().contact, lightest);
    if (ctx.sim.config().dt > safe) {
      std::ostringstream e;
      e << shown_ << ": the time step " << ctx.sim.config().dt
        << " does not resolve the contact time of the loaded particles (lightest mass " << lightest
        << "); the largest safe time step is " << safe;
      throw InputError(e.str());
    }
  }
  std::string file_, shown_;
  int64_t count_ = 0;
};

}  // namespace

std::shared_ptr<Phase> make_load_phase(ObjectReader& in, const CampaignConfig& c) {
  const std::string file = in.string("file", std::nullopt);
  std::filesystem::path resolved(file);
  if (resolved.is_relative()) resolved = std::filesystem::path(c.file).parent_path() / resolved;
  if (!std::filesystem::exists(resolved))
    in.fail("file", "an existing LAMMPS data file or granpack snapshot",
            "\"" + file + "\" (no such file: " + resolved.string() + ")");
  // The written campaign (campaign.json in the output folder) must find the file too.
  in.record("file", std::filesystem::absolute(resolved).lexically_normal().string());
  in.finish({"type"});
  return std::make_shared<LoadPhase>(resolved.string(), file);
}

}  // namespace granpack

#include "core/checkpoint.hpp"

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string_view>

#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/h5io.hpp"
#include "core/snapshot.hpp"
#include "granpack/version.hpp"

namespace granpack {

namespace fs = std::filesystem;

namespace {
// Datasets named after the history channels and the container's walls
// (Container::wall_name): each channel's history of the pairs and of each particle
// against a wall, the wall contacts' results and touching flags.
std::string wall_history_name(size_t c, size_t w) { return std::string("/particles/") + wall_history_field(c, w); }
std::string pair_history_name(size_t c) { return std::string("/pairs/") + kHistoryNames[c].name; }
std::string wall_result_name(size_t w) { return std::string("/walls/") + Container::wall_name(w); }
std::string wall_touching_name(size_t w) { return wall_result_name(w) + "_touching"; }
}  // namespace

namespace {

// 2: the file carries the CRC-32 of its own contents (attribute content_crc32).
// 3: the walls by slot (side, base, and a hopper's cone: /walls/cone, wall_shear_cone)
// and the energy removed with particles; files of versions 1 and 2 read as before.
constexpr int64_t kCheckpointVersion = 3;
constexpr const char* kContentDigest = "content_crc32";

std::vector<double> flatten_forces(const std::vector<ContactForce>& v) {
  std::vector<double> out;
  out.reserve(9 * v.size());
  for (const auto& c : v)
    for (const Vec3* x : {&c.force, &c.n_cross_ft, &c.fn}) {
      out.push_back(x->x);
      out.push_back(x->y);
      out.push_back(x->z);
    }
  return out;
}

std::vector<ContactForce> unflatten_forces(const std::vector<double>& v) {
  std::vector<ContactForce> out(v.size() / 9);
  for (size_t k = 0; k < out.size(); ++k) {
    const double* d = &v[9 * k];
    out[k] = {{d[0], d[1], d[2]}, {d[3], d[4], d[5]}, {d[6], d[7], d[8]}};
  }
  return out;
}

std::string checkpoint_name(int64_t step) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "ckpt-%012lld.h5", static_cast<long long>(step));
  return buf;
}

// The step a checkpoint file name stands for, or nothing when the name is not one the
// store writes ("ckpt-" twelve or more digits ".h5", no folder part). Names read from the
// manifest or the folder pass through here before any file is opened or removed, so an
// edited manifest cannot reach outside the checkpoint folder.
std::optional<int64_t> step_of_checkpoint_name(const std::string& name) {
  static constexpr std::string_view prefix = "ckpt-", suffix = ".h5";
  if (name.size() < prefix.size() + 12 + suffix.size() || name.size() > prefix.size() + 18 + suffix.size())
    return std::nullopt;
  if (name.compare(0, prefix.size(), prefix) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return std::nullopt;
  int64_t step = 0;
  for (size_t k = prefix.size(); k < name.size() - suffix.size(); ++k) {
    if (name[k] < '0' || name[k] > '9') return std::nullopt;
    step = step * 10 + (name[k] - '0');
  }
  if (checkpoint_name(step) != name) return std::nullopt;  // one spelling per step
  return step;
}

}  // namespace

namespace {
void describe_checkpoint_datasets(h5::File& f, const SimulationState& s) {
  describe_particle_datasets(f);
  describe_datasets(
      f, {
             {"/particles/force", "m g", "total force of the last evaluation"},
             {"/particles/torque", "m g d", "total torque of the last evaluation"},
             {"/pairs/i", "1", "storage row of the pair's first particle"},
             {"/pairs/j", "1", "storage row of the pair's second particle"},
             {"/pairs/touching", "1", "1 when the pair touched at the last evaluation"},
             {"/pairs/result", "m g", "force (3), n x F_t (3) and normal force (3) on i at the last evaluation"},
             {"/neighbor/positions_at_build", "d", "positions at the last neighbour rebuild"},
             {"/energy/ledger", "m g d",
              "energy bookkeeping (kinetic and elastic at the start, works, last powers, removed)"},
         });
  if (s.particles.has_frozen()) describe_datasets(f, {{"/particles/frozen", "1", "1 for an immobilized particle"}});
  for (size_t c = 0; c < kHistoryChannels; ++c) {
    const std::string what = kHistoryNames[c].what;
    if (s.pairs.keeps(c)) f.describe(pair_history_name(c), "d", what + " of the pair");
    for (size_t w = 0; w < s.particles.wall_history_walls(c); ++w)
      f.describe(wall_history_name(c, w), "d", what + " against the wall");
  }
  for (size_t w = 0; w < s.walls.count; ++w) {
    f.describe(wall_result_name(w), "m g", "force (3), n x F_t (3) and normal force (3) of the wall contact");
    f.describe(wall_touching_name(w), "1", "1 when the particle touched the wall at the last evaluation");
  }
}
}  // namespace

void write_checkpoint_file(const std::string& path, const Checkpoint& c) {
  write_via_temporary(path, [&](const std::string& tmp) {
    auto f = h5::File::create(tmp);
    const auto& s = c.state;
    const auto& p = s.particles;
    write_particle_state(f, p);
    f.write("/particles/force", flatten(p.force), 3);
    f.write("/particles/torque", flatten(p.torque), 3);
    if (p.has_frozen()) f.write("/particles/frozen", p.frozen);
    for (size_t c = 0; c < kHistoryChannels; ++c)
      for (size_t w = 0; w < p.wall_history_walls(c); ++w)
        f.write(wall_history_name(c, w), flatten(p.wall_history[c][w]), 3);
    f.write("/pairs/i", s.pairs.i);
    f.write("/pairs/j", s.pairs.j);
    f.write("/pairs/touching", s.pairs.touching);
    f.write("/pairs/result", flatten_forces(s.pairs.result), 9);
    for (size_t c = 0; c < kHistoryChannels; ++c)
      if (s.pairs.keeps(c)) f.write(pair_history_name(c), flatten(s.pairs.history[c]), 3);
    for (size_t w = 0; w < s.walls.count; ++w) {
      f.write(wall_result_name(w), flatten_forces(s.walls.result[w]), 9);
      f.write(wall_touching_name(w), s.walls.touching[w]);
    }
    f.write("/neighbor/positions_at_build", flatten(s.positions_at_build), 3);
    f.set_attr("format", std::string("granpack-checkpoint"));
    f.set_attr("version", std::string(kVersionString));
    f.set_attr("format_version", kCheckpointVersion);
    f.set_attr("step", s.step);
    f.set_attr("drag", s.drag);
    f.set_attr("max_overlap", s.max_overlap);
    f.set_attr("set_up", static_cast<int64_t>(s.set_up));
    const auto& e = s.energy;
    f.write("/energy/ledger", std::vector<double>{e.kinetic_start, e.elastic_start, e.work, e.work_gravity, e.work_drag,
                                                  e.inserted_kinetic, e.last_power, e.last_gravity, e.last_drag,
                                                  e.started ? 1.0 : 0.0, e.removed_kinetic, e.removed_elastic});
    describe_checkpoint_datasets(f, c.state);
    f.set_attr("phase_index", c.meta.phase_index);
    f.set_attr("phase_progress", c.meta.phase_progress);
    f.set_attr("runner_state", c.meta.runner_state);
    f.set_attr("campaign", c.meta.campaign);
    f.set_attr(kContentDigest, static_cast<int64_t>(f.content_digest(kContentDigest)));
    f.flush();
    f.close();
  });
}

Checkpoint read_checkpoint_file(const std::string& path) {
  auto f = h5::File::open_read(path);
  if (!f.has_attr("format") || f.attr_string("format") != "granpack-checkpoint")
    throw InputError(path + ": not a granpack checkpoint");
  const int64_t version = f.attr_int("format_version");
  if (version < 1 || version > kCheckpointVersion)
    throw InputError(path + ": unsupported checkpoint format_version " + std::to_string(version));
  Checkpoint c;
  auto& s = c.state;
  auto& p = s.particles;
  p.id = f.read<int64_t>("/particles/id");
  p.position = unflatten(f.read<double>("/particles/position", 3));
  p.velocity = unflatten(f.read<double>("/particles/velocity", 3));
  p.angular_velocity = unflatten(f.read<double>("/particles/angular_velocity", 3));
  p.diameter = f.read<double>("/particles/diameter");
  p.mass = f.read<double>("/particles/mass");
  p.force = unflatten(f.read<double>("/particles/force", 3));
  p.torque = unflatten(f.read<double>("/particles/torque", 3));
  if (f.exists("/particles/frozen")) {
    p.enable_frozen();
    p.frozen = f.read<uint8_t>("/particles/frozen");
  }
  // Side and base always; the cone where the file has it.
  s.walls.count = f.exists(wall_result_name(kConeSlot)) ? 3 : 2;
  for (size_t c = 0; c < kHistoryChannels; ++c) {
    if (!f.exists(wall_history_name(c, 0))) continue;
    p.enable_wall_history(history_bit(c), s.walls.count);
    for (size_t w = 0; w < s.walls.count; ++w)
      p.wall_history[c][w] = unflatten(f.read<double>(wall_history_name(c, w), 3));
  }
  const size_t n = p.id.size();
  for (size_t len : {p.position.size(), p.velocity.size(), p.angular_velocity.size(), p.diameter.size(), p.mass.size(),
                     p.force.size(), p.torque.size()})
    if (len != n) throw InputError(path + ": particle datasets have different lengths");
  s.pairs.i = f.read<uint32_t>("/pairs/i");
  s.pairs.j = f.read<uint32_t>("/pairs/j");
  s.pairs.touching = f.read<uint8_t>("/pairs/touching");
  s.pairs.result = unflatten_forces(f.read<double>("/pairs/result", 9));
  for (size_t c = 0; c < kHistoryChannels; ++c) {
    if (!f.exists(pair_history_name(c))) continue;
    s.pairs.channels |= history_bit(c);
    s.pairs.history[c] = unflatten(f.read<double>(pair_history_name(c), 3));
  }
  const size_t m = s.pairs.i.size();
  bool lengths_agree = s.pairs.j.size() == m && s.pairs.touching.size() == m && s.pairs.result.size() == m;
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (s.pairs.keeps(c) && s.pairs.history[c].size() != m) lengths_agree = false;
  if (!lengths_agree) throw InputError(path + ": pair datasets have different lengths");
  for (size_t k = 0; k < m; ++k)
    if (s.pairs.i[k] >= n || s.pairs.j[k] >= n) throw InputError(path + ": pair index out of range");
  for (size_t k = 1; k < m; ++k)  // what build_pair_entries requires (found by fuzz_stored_state)
    if (s.pairs.i[k] < s.pairs.i[k - 1]) throw InputError(path + ": the pairs are not sorted by their first particle");
  build_pair_entries(p, s.pairs);
  for (size_t w = 0; w < s.walls.count; ++w) {
    s.walls.result[w] = unflatten_forces(f.read<double>(wall_result_name(w), 9));
    s.walls.touching[w] = f.read<uint8_t>(wall_touching_name(w));
  }
  s.positions_at_build = unflatten(f.read<double>("/neighbor/positions_at_build", 3));
  // Every per-particle array must cover every particle before anything indexes it.
  auto per_particle = [&](size_t len, const char* what) {
    if (len != n)
      throw InputError(path + ": " + what + " holds " + std::to_string(len) + " rows for " + std::to_string(n) +
                       " particles");
  };
  if (p.has_frozen()) per_particle(p.frozen.size(), "/particles/frozen");
  for (size_t w = 0; w < s.walls.count; ++w) {
    for (size_t c = 0; c < kHistoryChannels; ++c)
      if (w < p.wall_history_walls(c)) per_particle(p.wall_history[c][w].size(), wall_history_name(c, w).c_str());
    if (!s.walls.result[w].empty()) per_particle(s.walls.result[w].size(), wall_result_name(w).c_str());
    if (!s.walls.touching[w].empty()) per_particle(s.walls.touching[w].size(), wall_touching_name(w).c_str());
  }
  if (!s.positions_at_build.empty()) per_particle(s.positions_at_build.size(), "/neighbor/positions_at_build");
  const auto e = f.read<double>("/energy/ledger");
  if (e.size() != (version >= 3 ? 12u : 10u)) throw InputError(path + ": /energy/ledger has the wrong length");
  s.energy = {e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], e[9] != 0.0};
  if (version >= 3) s.energy.removed_kinetic = e[10], s.energy.removed_elastic = e[11];
  s.step = f.attr_int("step");
  s.drag = f.attr_double("drag");
  s.max_overlap = f.attr_double("max_overlap");
  s.set_up = f.attr_int("set_up") != 0;
  c.meta.step = s.step;
  c.meta.phase_index = f.attr_int("phase_index");
  c.meta.phase_progress = f.attr_string("phase_progress");
  c.meta.runner_state = f.attr_string("runner_state");
  c.meta.campaign = f.attr_string("campaign");
  // Every attribute the writer stores is read back here: the content digest covers them all.
  if (version >= 2) c.meta.written_by = f.attr_string("version");
  if (c.meta.phase_index < 0) throw InputError(path + ": negative phase_index " + std::to_string(c.meta.phase_index));
  if (version >= 2) {
    const auto stored = static_cast<uint32_t>(f.attr_int(kContentDigest));
    if (stored != f.content_digest(kContentDigest))
      throw InputError(path + ": its contents do not match the CRC-32 stored in the file (damaged)");
  }
  return c;
}

uint32_t file_crc32(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot read");
  uLong crc = crc32(0L, Z_NULL, 0);
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const auto got = in.gcount();
    if (got > 0) crc = crc32(crc, reinterpret_cast<const Bytef*>(buf.data()), static_cast<uInt>(got));
  }
  return static_cast<uint32_t>(crc);
}

CheckpointStore::CheckpointStore(std::string dir, int keep, int max_in_flight)
    : dir_(std::move(dir)), keep_(keep), max_in_flight_(max_in_flight), arena_(1, 0) {}

CheckpointStore::~CheckpointStore() { drain(); }

void CheckpointStore::submit(std::shared_ptr<const Checkpoint> c) {
  {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return in_flight_ < max_in_flight_; });  // back-pressure
    ++in_flight_;
  }
  arena_.enqueue([this, c] {
    try {
      write_one(*c);
      ++written_;
      std::lock_guard lock(mutex_);
      newest_written_step_ = std::max(newest_written_step_.value_or(c->meta.step), c->meta.step);
    } catch (const std::exception& e) {
      std::lock_guard lock(mutex_);
      errors_.push_back("checkpoint at step " + std::to_string(c->meta.step) + " was not written: " + e.what());
    }
    std::lock_guard lock(mutex_);
    --in_flight_;
    cv_.notify_all();
  });
}

void CheckpointStore::drain() {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return in_flight_ == 0; });
}

std::optional<int64_t> CheckpointStore::newest_written_step() {
  std::lock_guard lock(mutex_);
  return newest_written_step_;
}

std::vector<std::string> CheckpointStore::take_errors() {
  std::lock_guard lock(mutex_);
  std::vector<std::string> out;
  out.swap(errors_);
  return out;
}

namespace {
// An entry of the manifest that names a file of this store and agrees with its own step.
bool checkpoint_entry_is_sound(const nlohmann::json& e) {
  if (!e.is_object() || !e.contains("file") || !e["file"].is_string() || !e.contains("step") ||
      !e["step"].is_number_integer())
    return false;
  const auto step = step_of_checkpoint_name(e["file"].get<std::string>());
  return step && *step == e["step"].get<int64_t>();
}

nlohmann::json read_manifest(const std::string& dir) {
  const fs::path path = fs::path(dir) / "manifest.json";
  std::ifstream in(path);
  if (!in) return nlohmann::json{{"checkpoints", nlohmann::json::array()}};
  return nlohmann::json::parse(in);  // throws when damaged
}
}  // namespace

// Runs on the writer only: files, manifest and pruning are never touched concurrently.
void CheckpointStore::write_one(const Checkpoint& c) {
  // Made by the first checkpoint: a run without checkpoints leaves no folder, and only
  // the rank that writes touches the disk.
  fs::create_directories(dir_);
  const std::string name = checkpoint_name(c.meta.step);
  const std::string path = (fs::path(dir_) / name).string();
  write_checkpoint_file(path, c);
  nlohmann::json manifest;
  try {
    manifest = read_manifest(dir_);
  } catch (...) {
    manifest = {{"checkpoints", nlohmann::json::array()}};
  }
  auto& list = manifest["checkpoints"];
  nlohmann::json kept = nlohmann::json::array();
  if (list.is_array())
    for (const auto& e : list)
      if (checkpoint_entry_is_sound(e) && e["file"].get<std::string>() != name) kept.push_back(e);
  kept.push_back({{"file", name},
                  {"step", c.meta.step},
                  {"phase_index", c.meta.phase_index},
                  {"bytes", static_cast<int64_t>(fs::file_size(path))},
                  {"crc32", file_crc32(path)}});
  std::sort(kept.begin(), kept.end(), [](const auto& a, const auto& b) { return a["step"] < b["step"]; });
  std::vector<std::string> drop;
  while (static_cast<int>(kept.size()) > keep_) {
    const auto& file = kept.front()["file"];
    // Only names the store itself writes are ever removed (never a path from an edited manifest).
    if (file.is_string() && step_of_checkpoint_name(file.get<std::string>())) drop.push_back(file.get<std::string>());
    kept.erase(kept.begin());
  }
  manifest["checkpoints"] = kept;
  manifest["format"] = "granpack-checkpoint-manifest";
  try {
    write_file_atomically((fs::path(dir_) / "manifest.json").string(), manifest.dump(2) + "\n");
  } catch (...) {
    std::error_code ec;
    fs::remove(path, ec);  // a file the manifest does not name is never resumed from: give its space back
    throw;
  }
  for (const auto& f : drop) {
    std::error_code ec;
    fs::remove(fs::path(dir_) / f, ec);
  }
}

std::optional<Checkpoint> CheckpointStore::load_newest_valid(
    const std::function<void(const std::string&)>& note, const std::function<void(const Checkpoint&)>& check) const {
  std::vector<std::pair<int64_t, nlohmann::json>> candidates;  // newest first
  const bool have_manifest = fs::exists(fs::path(dir_) / "manifest.json");
  try {
    if (!have_manifest) throw std::runtime_error("missing");
    const auto manifest = read_manifest(dir_);
    for (const auto& e : manifest.at("checkpoints")) {
      if (!checkpoint_entry_is_sound(e)) {
        note("checkpoint manifest " + (fs::path(dir_) / "manifest.json").string() + ": ignoring the entry " +
             e.dump().substr(0, 200) + " (not a checkpoint file of this folder)");
        continue;
      }
      candidates.emplace_back(e.at("step").get<int64_t>(), e);
    }
  } catch (const std::exception& e) {
    if (have_manifest)
      note("checkpoint manifest " + (fs::path(dir_) / "manifest.json").string() +
           " is damaged; looking for checkpoint files instead");
    if (fs::exists(dir_))
      for (const auto& ent : fs::directory_iterator(dir_)) {
        const std::string fname = ent.path().filename().string();
        if (const auto step = step_of_checkpoint_name(fname); step && ent.is_regular_file())
          candidates.emplace_back(*step, nlohmann::json{{"file", fname}});
      }
  }
  std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (const auto& [step, e] : candidates) {
    const std::string path = (fs::path(dir_) / e.at("file").get<std::string>()).string();
    try {
      if (!fs::exists(path)) throw std::runtime_error("the file is missing");
      if (e.contains("bytes") && static_cast<int64_t>(fs::file_size(path)) != e["bytes"].get<int64_t>())
        throw std::runtime_error("its size " + std::to_string(fs::file_size(path)) + " differs from the manifest's " +
                                 std::to_string(e["bytes"].get<int64_t>()) + " (truncated?)");
      if (e.contains("crc32") && file_crc32(path) != e["crc32"].get<uint32_t>())
        throw std::runtime_error("its CRC-32 differs from the manifest's (corrupted)");
      Checkpoint c = read_checkpoint_file(path);
      if (c.meta.step != step) throw std::runtime_error("it holds step " + std::to_string(c.meta.step));
      if (check) check(c);
      return c;
    } catch (const std::exception& ex) {
      note("checkpoint " + path + " is not usable: " + ex.what() + "; trying an older one");
    }
  }
  return std::nullopt;
}

}  // namespace granpack

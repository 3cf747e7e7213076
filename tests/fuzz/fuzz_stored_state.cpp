// Fuzz target: checkpoints and snapshots as a hostile or damaged file would hold them.
//
// Structure-aware: the input chooses the contents (every array's length on its own,
// indices, values including NaN and huge ones, the attributes), granpack's own writers
// store them in a valid HDF5 file with a matching CRC, and the readers must refuse what
// does not fit together (InputError) or hand back something every later step can index:
// read_checkpoint_file, then read_snapshot and the analysis of the snapshot. HDF5's own
// parser is not the target (random bytes would test the library, not granpack; a byte
// flip in a stored file is caught by the CRC before parsing, tests/core/checkpoint_test).
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <limits>

#include "analysis/analyze.hpp"
#include "core/checkpoint.hpp"
#include "core/snapshot.hpp"
#include "fuzz_common.hpp"

namespace granpack {
namespace {

double any_double(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange<int>(0, 7)) {
    case 0:
      return std::numeric_limits<double>::quiet_NaN();
    case 1:
      return std::numeric_limits<double>::infinity();
    case 2:
      return -1e300;
    case 3:
      return 0.0;
    default:
      return in.ConsumeFloatingPointInRange<double>(-20.0, 40.0);
  }
}

Vec3 any_vec(FuzzedDataProvider& in) { return {any_double(in), any_double(in), any_double(in)}; }

// Mostly the expected length n, sometimes one more or less, or none.
size_t length_near(FuzzedDataProvider& in, size_t n) {
  switch (in.ConsumeIntegralInRange<int>(0, 9)) {
    case 0:
      return 0;
    case 1:
      return n + 1;
    case 2:
      return n > 0 ? n - 1 : 0;
    default:
      return n;
  }
}

template <class T, class Make>
std::vector<T> array_of(FuzzedDataProvider& in, size_t n, Make make) {
  std::vector<T> v(length_near(in, n));
  for (auto& x : v) x = make();
  return v;
}

ContactForce any_force(FuzzedDataProvider& in) { return {any_vec(in), any_vec(in), any_vec(in)}; }

ParticleStore any_particles(FuzzedDataProvider& in, size_t n) {
  ParticleStore p;
  p.id =
      array_of<int64_t>(in, n, [&] { return in.ConsumeIntegralInRange<int64_t>(-3, 2 * static_cast<int64_t>(n) + 2); });
  p.position = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  p.velocity = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  p.angular_velocity = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  p.diameter = array_of<double>(in, n, [&] { return any_double(in); });
  p.mass = array_of<double>(in, n, [&] { return any_double(in); });
  p.force = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  p.torque = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  if (in.ConsumeBool()) {
    p.enable_frozen();
    p.frozen = array_of<uint8_t>(in, n, [&] { return in.ConsumeIntegral<uint8_t>(); });
  }
  if (in.ConsumeBool()) {
    p.enable_wall_history();
    for (auto& w : p.wall_history[kSliding]) w = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  }
  return p;
}

void fuzz_checkpoint(FuzzedDataProvider& in, const std::string& path) {
  const size_t n = in.ConsumeIntegralInRange<size_t>(0, 12);
  Checkpoint c;
  auto& s = c.state;
  s.particles = any_particles(in, n);
  const size_t m = in.ConsumeIntegralInRange<size_t>(0, 20);
  auto index = [&] { return in.ConsumeIntegralInRange<uint32_t>(0, static_cast<uint32_t>(n) + 1); };
  s.pairs.i = array_of<uint32_t>(in, m, index);
  s.pairs.j = array_of<uint32_t>(in, m, index);
  s.pairs.touching = array_of<uint8_t>(in, m, [&] { return in.ConsumeIntegral<uint8_t>(); });
  s.pairs.result = array_of<ContactForce>(in, m, [&] { return any_force(in); });
  if (in.ConsumeBool()) {
    s.pairs.channels |= history_bit(kSliding);
    s.pairs.shear() = array_of<Vec3>(in, m, [&] { return any_vec(in); });
  }
  for (size_t w = 0; w < s.walls.count; ++w) {
    s.walls.result[w] = array_of<ContactForce>(in, n, [&] { return any_force(in); });
    s.walls.touching[w] = array_of<uint8_t>(in, n, [&] { return in.ConsumeIntegral<uint8_t>(); });
  }
  s.positions_at_build = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  s.step = in.ConsumeIntegral<int64_t>();
  s.drag = any_double(in);
  s.max_overlap = any_double(in);
  s.set_up = in.ConsumeBool();
  c.meta.step = in.ConsumeBool() ? s.step : in.ConsumeIntegral<int64_t>();
  c.meta.phase_index = in.ConsumeIntegralInRange<int64_t>(-2, 5);
  c.meta.phase_progress = in.ConsumeRandomLengthString(64);
  c.meta.runner_state = in.ConsumeRandomLengthString(64);
  c.meta.campaign = in.ConsumeRandomLengthString(64);
  // The rolling channel last, so that the inputs kept before it read as they did.
  if (in.ConsumeBool()) {
    s.pairs.channels |= history_bit(kRolling);
    s.pairs.history[kRolling] = array_of<Vec3>(in, m, [&] { return any_vec(in); });
    s.particles.enable_wall_history(history_bit(kRolling), s.walls.count);
    for (size_t w = 0; w < s.walls.count; ++w)
      s.particles.wall_history[kRolling][w] = array_of<Vec3>(in, n, [&] { return any_vec(in); });
  }
  try {
    write_checkpoint_file(path, c);
  } catch (const std::exception&) {
    return;  // the writer refused what it cannot store: nothing to read
  }
  fuzz::expect_success_or_refusal([&] {
    const Checkpoint back = read_checkpoint_file(path);
    // What the reader accepts, later steps index without checking again.
    const auto& q = back.state;
    const size_t count = q.particles.size();
    for (size_t k = 0; k < q.pairs.size(); ++k)
      if (q.pairs.i[k] >= count || q.pairs.j[k] >= count) std::abort();
  });
}

void fuzz_snapshot(FuzzedDataProvider& in, const std::string& path) {
  const size_t n = in.ConsumeIntegralInRange<size_t>(0, 12);
  Snapshot s;
  s.particles = any_particles(in, n);
  s.particles.frozen.resize(s.particles.id.size());  // the snapshot writer stores one per particle
  const size_t m = in.ConsumeIntegralInRange<size_t>(0, 20);
  for (size_t k = 0; k < m; ++k)
    s.contacts.push_back({in.ConsumeIntegralInRange<int64_t>(-3, static_cast<int64_t>(n) + 2),
                          in.ConsumeIntegralInRange<int64_t>(-3, static_cast<int64_t>(n) + 2), any_vec(in), any_vec(in),
                          any_vec(in), any_vec(in)});
  s.step = in.ConsumeIntegral<int64_t>();
  s.time = any_double(in);
  s.container_radius = any_double(in);
  s.gravity = any_double(in);
  s.mu = any_double(in);
  s.mu_wall = any_double(in);
  s.campaign = in.ConsumeRandomLengthString(64);
  s.phase = in.ConsumeRandomLengthString(16);
  try {
    write_snapshot(path, s);
  } catch (const std::exception&) {
    return;
  }
  fuzz::expect_success_or_refusal([&] {
    const Snapshot back = read_snapshot(path);
    analysis::Options o;
    o.plots = false;
    analysis::analyze({back}, o);
  });
}

}  // namespace
}  // namespace granpack

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string checkpoint = granpack::fuzz::scratch_path("-checkpoint.h5");
  static const std::string snapshot = granpack::fuzz::scratch_path("-snapshot.h5");
  FuzzedDataProvider in(data, size);
  if (in.ConsumeBool())
    granpack::fuzz_checkpoint(in, checkpoint);
  else
    granpack::fuzz_snapshot(in, snapshot);
  return 0;
}

// Exit 0 when two snapshots hold bit-identical particles and contacts, 1 otherwise.
//   granpack-compare-snapshots A.h5 B.h5
#include <cstdio>
#include <cstring>

#include "core/snapshot.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s A.h5 B.h5\n", argv[0]);
    return 2;
  }
  try {
    const auto a = granpack::read_snapshot(argv[1]), b = granpack::read_snapshot(argv[2]);
    auto same = [](const auto& x, const auto& y) {
      return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0;
    };
    bool ok = a.step == b.step && same(a.particles.id, b.particles.id) && same(a.particles.position, b.particles.position) &&
              same(a.particles.velocity, b.particles.velocity) &&
              same(a.particles.angular_velocity, b.particles.angular_velocity) && a.contacts.size() == b.contacts.size();
    for (size_t k = 0; ok && k < a.contacts.size(); ++k)
      ok = std::memcmp(&a.contacts[k], &b.contacts[k], sizeof(a.contacts[k])) == 0;
    std::printf("%s\n", ok ? "identical" : "different");
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
}

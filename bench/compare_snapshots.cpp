// Exit 0 when two snapshots hold bit-identical particles and contacts, 1 otherwise.
//   granpack-compare-snapshots A.h5 B.h5
#include <cstdio>

#include "core/snapshot.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s A.h5 B.h5\n", argv[0]);
    return 2;
  }
  try {
    const auto a = granpack::read_snapshot(argv[1]), b = granpack::read_snapshot(argv[2]);
    const bool ok = granpack::snapshots_identical(a, b);
    std::printf("%s\n", ok ? "identical" : "different");
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
}

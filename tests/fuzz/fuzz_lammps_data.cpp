// Fuzz target: a LAMMPS data file and a LAMMPS dump, through the readers `granpack run`
// (phase "load") and `granpack convert` use.
#include "core/lammps_data.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = granpack::fuzz::scratch_path(".data");
  granpack::fuzz::write_bytes(path, data, size);
  granpack::fuzz::expect_success_or_refusal([&] { granpack::read_lammps_data(path); });
  granpack::fuzz::expect_success_or_refusal([&] { granpack::read_lammps_dump(path); });
  return 0;
}

#pragma once
// Reader for LAMMPS data files as write_data writes them for atom_style sphere.
#include <string>

#include "core/particles.hpp"

namespace granpack {

struct LammpsData {
  ParticleStore particles;  // in ascending id
  long timestep = 0;        // from the header line when present
  bool had_velocities = false;
};

// Throws InputError naming the file and line for anything it cannot read.
LammpsData read_lammps_data(const std::string& path);

}  // namespace granpack

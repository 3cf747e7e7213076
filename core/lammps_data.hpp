#pragma once
// LAMMPS files for atom_style sphere: data files (read_data / write_data) and dump files
// of `dump custom` (OVITO and ParaView read both), so that packs move between granpack
// and LAMMPS, LIGGGHTS or OVITO.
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

// The box written around the particles: the container (radius > 0, base z = 0) or, with
// none, the particles' extent, grown by one diameter.
struct LammpsBox {
  double xlo, xhi, ylo, yhi, zlo, zhi;
};
LammpsBox box_around(const ParticleStore& p, double container_radius);

// Data file with Atoms (id type diameter density x y z) and Velocities sections, every
// number to 17 significant digits; written whole, then renamed into place.
void write_lammps_data(const std::string& path, const ParticleStore& p, const LammpsBox& box, long timestep);

// One frame of `dump custom`: id type x y z vx vy vz omegax omegay omegaz diameter mass.
void write_lammps_dump(const std::string& path, const ParticleStore& p, const LammpsBox& box, long timestep);
// The last frame of a dump custom file; it needs the columns id, x, y, z and diameter
// (or radius) and mass (or density); velocities and omegas are read when present.
LammpsData read_lammps_dump(const std::string& path);

}  // namespace granpack

#pragma once
// Snapshots (INTERFACE.md): the particles in ascending id and every contact with its
// forces, in an HDF5 file readable by h5py and h5dump.
#include <functional>
#include <initializer_list>
#include <string>
#include <vector>

#include "core/contact_record.hpp"
#include "core/particles.hpp"

namespace granpack {

class Simulation;

constexpr int64_t kSnapshotFormatVersion = 1;

struct Snapshot {
  ParticleStore particles;  // ascending id
  std::vector<ContactRecord> contacts;
  int64_t step = 0;
  double time = 0.0;
  double container_radius = 0.0;  // 0: no container
  // The container's shape beyond its radius (a hopper's cone, an outlet); a snapshot
  // without these attributes is of a plain cylinder.
  bool hopper = false;
  double hopper_half_angle = 0.0, cone_top = 0.0, outlet_diameter = 0.0;
  double gravity = 1.0;
  double mu = 0.5, mu_wall = 0.5;
  std::string campaign;  // the campaign JSON as run
  std::string phase;     // name of the phase that wrote it
};

Snapshot take_snapshot(const Simulation& sim, const std::string& campaign_json, const std::string& phase);

namespace h5 {
class File;
}
// Written to a temporary name, flushed, then renamed: a reader never sees a partial file.
// `extra` adds datasets of its own before the file is closed (trajectory frames).
void write_snapshot(const std::string& path, const Snapshot& s, const std::function<void(h5::File&)>& extra = {});
Snapshot read_snapshot(const std::string& path);
// An XDMF file beside the snapshot (same name, .xdmf) so ParaView opens it directly.
void write_xdmf(const std::string& h5_path, const Snapshot& s);

// True when two snapshots hold the same step, particles and contacts, bit for bit.
bool snapshots_identical(const Snapshot& a, const Snapshot& b);

// Sorts the particles of a store by id (a copy), as snapshots list them.
ParticleStore sorted_by_id(const ParticleStore& p);

namespace h5 {
class File;
}
// Writes /particles/{id, position, velocity, angular_velocity, diameter, mass}, the
// fields every particle file of granpack holds.
void write_particle_state(h5::File& f, const ParticleStore& p);

// The `units` and `description` attributes of written datasets (docs/FORMATS.md).
struct DatasetMeaning {
  const char *dataset, *units, *description;
};
void describe_datasets(h5::File& f, std::initializer_list<DatasetMeaning> meanings);
// Those of write_particle_state's datasets.
void describe_particle_datasets(h5::File& f);

std::vector<double> flatten(const std::vector<Vec3>& v);
std::vector<Vec3> unflatten(const std::vector<double>& v);

}  // namespace granpack

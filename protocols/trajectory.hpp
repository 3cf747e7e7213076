#pragma once
// Periodic frames of a run for watching it (INTERFACE.md: output.trajectory_every_steps):
// DIR/trajectory/frame-<step>.h5, each a snapshot plus the particle contacts as lines
// (force chains), and DIR/trajectory.xdmf, one XDMF temporal collection over the frames
// that ParaView opens as an animation.
#include <cstdint>
#include <string>
#include <vector>

#include "core/snapshot.hpp"

namespace granpack {

// A frame as the XDMF index needs it.
struct TrajectoryFrame {
  int64_t step = 0;
  double time = 0.0;
  int64_t particles = 0;
  int64_t contact_lines = 0;
};

// Writes a snapshot with, in addition, /contact_lines/nodes (L, 2; rows of the two
// particles in /particles), /contact_lines/force_normal and /contact_lines/force_tangential
// (L; magnitudes): the particle-particle contacts as line cells.
TrajectoryFrame write_trajectory_frame(const std::string& path, const Snapshot& s);

// The XDMF text of a temporal collection over frames stored as frame_file(step), paths
// relative to the XDMF file.
std::string trajectory_xdmf(const std::vector<TrajectoryFrame>& frames);

class TrajectoryWriter {
 public:
  // every_steps 0: no trajectory.
  TrajectoryWriter(std::string out_dir, int64_t every_steps);

  bool enabled() const { return every_ > 0; }
  bool due(int64_t step) const { return every_ > 0 && step % every_ == 0; }
  // Resuming at `step`: keeps the frames up to it (read from the folder), forgets later
  // ones (the run writes them again, to the bit).
  void resume_at(int64_t step);
  // A run from the beginning: removes the frames and index an earlier run left here.
  void start_fresh();
  // Writes the frame and rewrites the index (rank 0 only).
  void write(const Snapshot& s);

  static std::string frame_file(int64_t step);  // "trajectory/frame-000000001000.h5"

 private:
  std::string dir_;
  int64_t every_;
  std::vector<TrajectoryFrame> frames_;
};

}  // namespace granpack

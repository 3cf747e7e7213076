#pragma once
// Checkpoints: the full SimulationState plus the campaign's own progress, written by a
// serial writer task that runs beside the following steps. Files are written to a
// temporary name, fsynced and renamed, then recorded in a manifest with their size and
// CRC-32; the newest `keep` are retained. On resume the newest one that verifies is used.
#include <tbb/task_arena.h>

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/simulation.hpp"

namespace granpack {

struct CheckpointMeta {
  int64_t step = 0;
  int64_t phase_index = 0;
  std::string phase_progress = "{}";  // JSON text of the phase's own progress
  std::string runner_state = "{}";    // JSON text of the runner's progress (summary so far)
  std::string campaign;               // JSON text of the campaign as run
  std::string written_by;             // granpack version that wrote it (format 2)
};

struct Checkpoint {
  SimulationState state;
  CheckpointMeta meta;
};

void write_checkpoint_file(const std::string& path, const Checkpoint& c);
Checkpoint read_checkpoint_file(const std::string& path);
uint32_t file_crc32(const std::string& path);

class CheckpointStore {
 public:
  // dir: DIR/checkpoints. keep: how many to retain. max_in_flight: copies held at once;
  // submit() waits (back-pressure) when that many are queued or being written.
  CheckpointStore(std::string dir, int keep, int max_in_flight = 2);
  ~CheckpointStore();
  CheckpointStore(const CheckpointStore&) = delete;

  // Hands a copy of the state to the writer and returns without waiting for the disk.
  void submit(std::shared_ptr<const Checkpoint> c);
  // Waits until every submitted checkpoint is written (or failed).
  void drain();
  // Failures of the writer since the last call (messages), e.g. a full disk.
  std::vector<std::string> take_errors();
  int64_t written() const { return written_; }
  // The step of the newest checkpoint this store wrote, if any.
  std::optional<int64_t> newest_written_step();

  // The newest checkpoint that verifies and that check() accepts (it throws, with the
  // reason, for one whose contents the caller cannot continue from); note() receives a
  // message for each one skipped.
  std::optional<Checkpoint> load_newest_valid(const std::function<void(const std::string&)>& note,
                                              const std::function<void(const Checkpoint&)>& check = {}) const;

  const std::string& dir() const { return dir_; }

 private:
  void write_one(const Checkpoint& c);

  std::string dir_;
  int keep_;
  int max_in_flight_;
  tbb::task_arena arena_;  // one slot: a serial writer
  std::mutex mutex_;
  std::condition_variable cv_;
  int in_flight_ = 0;
  std::vector<std::string> errors_;
  std::atomic<int64_t> written_{0};
  std::optional<int64_t> newest_written_step_;
};

}  // namespace granpack

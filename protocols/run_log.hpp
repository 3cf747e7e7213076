#pragma once
// The run log, log.jsonl in the output folder: one JSON object per line, written at the
// log steps and flushed at once (a run that is killed keeps every line it wrote). A
// fresh run starts a new log; a resumed one first drops the lines written after the
// checkpoint it continues from, so that the log reads as one uninterrupted run.
#include <cstdint>
#include <fstream>
#include <string>

#include "protocols/json_reader.hpp"

namespace granpack {

class RunLog {
 public:
  explicit RunLog(std::string path) : path_(std::move(path)) {}
  const std::string& path() const { return path_; }

  // Removes an earlier run's log.
  void start_fresh() const;
  // Keeps the lines of steps up to `step` (and drops a torn last line), atomically.
  void trim_after(int64_t step) const;
  // Opens the log for appending; throws RunError when it cannot be written.
  void open();
  // Appends one line; throws RunError (with the system's reason) when the disk refuses.
  void write(const json& line);

 private:
  std::string path_;
  std::ofstream out_;
};

}  // namespace granpack

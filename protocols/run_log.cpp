#include "protocols/run_log.hpp"

#include <cerrno>
#include <filesystem>

#include "core/errors.hpp"
#include "core/fsync.hpp"

namespace granpack {

void RunLog::start_fresh() const {
  std::error_code ec;
  std::filesystem::remove(path_, ec);
}

void RunLog::trim_after(int64_t step) const {
  std::ifstream in(path_);
  if (!in) return;
  std::string kept, line;
  while (std::getline(in, line)) {
    try {
      if (json::parse(line).at("step").get<int64_t>() <= step) kept += line + "\n";
    } catch (...) {
      // a torn last line from the interruption
    }
  }
  in.close();
  write_file_atomically(path_, kept);
}

void RunLog::open() {
  out_.open(path_, std::ios::app);
  if (!out_) throw RunError(with_system_reason(path_ + ": cannot write"));
}

void RunLog::write(const json& line) {
  errno = 0;
  out_ << line.dump() << "\n";
  out_.flush();
  if (!out_) throw RunError(with_system_reason(path_ + ": cannot write"));
}

}  // namespace granpack

#include "core/fsync.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/errors.hpp"

namespace granpack {

std::string with_system_reason(const std::string& what) {
  return errno != 0 ? what + ": " + std::strerror(errno) : what;
}

void fsync_path(const std::string& path) {
  errno = 0;
  int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw RunError(with_system_reason(path + ": cannot open for fsync"));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  errno = err;
  if (rc != 0) throw RunError(with_system_reason(path + ": fsync failed"));
}

void fsync_parent_dir(const std::string& path) {
  auto dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

void write_via_temporary(const std::string& path, const std::function<void(const std::string& tmp)>& write) {
  const std::string tmp = path + ".tmp";
  try {
    write(tmp);
    fsync_path(tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) throw RunError(tmp + ": cannot rename to " + path + ": " + ec.message());
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);  // never leave a partial file behind
    throw;
  }
  fsync_parent_dir(path);
}

namespace {
void write_text(const std::string& path, const std::string& text, std::ios::openmode mode) {
  errno = 0;
  std::ofstream out(path, mode);
  if (!out) throw RunError(with_system_reason(path + ": cannot write"));
  out << text;
  out.flush();
  if (!out) throw RunError(with_system_reason(path + ": write failed"));
}
}  // namespace

void write_file_atomically(const std::string& path, const std::string& text) {
  write_via_temporary(path, [&](const std::string& tmp) { write_text(tmp, text, std::ios::binary | std::ios::trunc); });
}

bool write_small_file_even_when_full(const std::string& path, const std::string& text) {
  try {
    write_file_atomically(path, text);
    return true;
  } catch (const RunError&) {
  }
  try {
    write_text(path, text, std::ios::binary | std::ios::trunc);
    fsync_path(path);
    return true;
  } catch (const RunError&) {
    return false;
  }
}

}  // namespace granpack

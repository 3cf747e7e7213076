#pragma once
// A scratch folder per test process, so that tests running side by side never share files.
#include <unistd.h>

#include <filesystem>
#include <string>

namespace granpack::test {

inline std::string scratch(const std::string& prefix, const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-" + prefix + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

}  // namespace granpack::test

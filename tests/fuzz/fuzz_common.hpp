#pragma once
// Shared by the fuzz targets: what an input may end with, and a scratch file per process.
// A reader may refuse any input, but only with granpack's InputError (a clear message);
// anything else escaping, a crash, a sanitizer report or a hang is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include "core/errors.hpp"

namespace granpack::fuzz {

// A path of this process's own for a reader that takes files.
inline std::string scratch_path(const char* suffix) {
  return "/tmp/granpack-fuzz-" + std::to_string(::getpid()) + suffix;
}

inline void write_bytes(const std::string& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

// Runs f; an InputError is the refusal a reader may give; anything else aborts (a finding).
template <class F>
void expect_success_or_refusal(F&& f) {
  try {
    f();
  } catch (const InputError&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz: an exception other than InputError escaped: %s\n", e.what());
    std::abort();
  }
}

}  // namespace granpack::fuzz

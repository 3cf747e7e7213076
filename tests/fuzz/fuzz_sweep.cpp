// Fuzz target: a sweep file's text, through the JSON reader and the sweep expansion with
// every case checked as a campaign (a base given by file name is looked up in an empty
// folder: it is refused as missing).
#include <filesystem>

#include "fuzz_common.hpp"
#include "protocols/json_reader.hpp"
#include "protocols/sweep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string empty_dir = [] {
    const auto d = granpack::fuzz::scratch_path("-sweep-base");
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::string text(reinterpret_cast<const char*>(data), size);
  granpack::fuzz::expect_success_or_refusal([&] {
    const auto doc = granpack::parse_json_text(text, "fuzz-sweep.json");
    granpack::parse_sweep(doc, "fuzz-sweep.json", empty_dir, granpack::fuzz::scratch_path("-sweep-out"));
  });
  return 0;
}

// Fuzz target: a campaign file's text, through the JSON reader and the campaign checks
// that `granpack validate` and `granpack run` use.
#include "fuzz_common.hpp"
#include "protocols/campaign.hpp"
#include "protocols/json_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  granpack::fuzz::expect_success_or_refusal([&] {
    const auto doc = granpack::parse_json_text(text, "fuzz.json");
    granpack::parse_campaign(doc, "fuzz.json");
  });
  return 0;
}

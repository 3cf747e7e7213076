// The corpus of bad campaigns (tests/protocols/bad_campaigns): each is rejected with one
// InputError naming the file and containing the expected text (JSON path, expected, found).
#include <gtest/gtest.h>

#include <fstream>

#include "core/errors.hpp"
#include "protocols/campaign.hpp"

namespace granpack {
namespace {

struct BadCase {
  std::string file, expect;
};

std::vector<BadCase> corpus() {
  const std::string dir = std::string(GRANPACK_SOURCE_DIR) + "/tests/protocols/bad_campaigns/";
  std::ifstream in(dir + "expected.tsv");
  std::vector<BadCase> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const auto tab = line.find('\t');
    out.push_back({dir + line.substr(0, tab), line.substr(tab + 1)});
  }
  return out;
}

TEST(BadCampaigns, CorpusHasAtLeastFortyCases) { EXPECT_GE(corpus().size(), 40u); }

TEST(BadCampaigns, EachIsRejectedWithItsMessage) {
  for (const auto& c : corpus()) {
    try {
      load_campaign(c.file);
      ADD_FAILURE() << c.file << " was accepted";
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(c.expect), std::string::npos)
          << c.file << "\n  message: " << msg << "\n  expected: " << c.expect;
      EXPECT_EQ(msg.rfind(c.file, 0), 0u) << "the message starts with the file name: " << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line: " << msg;
    }
  }
}

}  // namespace
}  // namespace granpack

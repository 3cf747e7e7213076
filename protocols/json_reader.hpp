#pragma once
// Reads one JSON object of a campaign with full error reporting: every error names the
// file, the JSON path (a JSON pointer), what was expected and what was found; unknown
// keys are errors with a did-you-mean suggestion. The reader also records every value
// it returns, defaults included, so the campaign can be written back complete.
#include <nlohmann/json.hpp>

#include <functional>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace granpack {

using json = nlohmann::ordered_json;

// The closest of candidates to word when it is a plausible misspelling, else "".
std::string did_you_mean(const std::string& word, const std::vector<std::string>& candidates);

class ObjectReader {
 public:
  // Throws InputError unless value is an object.
  ObjectReader(const json& value, std::string file, std::string path);

  const std::string& file() const { return file_; }
  const std::string& path() const { return path_; }
  std::string child_path(const std::string& key) const { return path_ + "/" + key; }
  bool has(const std::string& key) const { return value_.contains(key); }
  const json& raw(const std::string& key) const { return value_.at(key); }

  double number(const std::string& key, std::optional<double> fallback, const std::string& expected = "a number",
                const std::function<bool(double)>& ok = nullptr);
  double positive(const std::string& key, std::optional<double> fallback);
  double non_negative(const std::string& key, std::optional<double> fallback);
  int64_t integer(const std::string& key, std::optional<int64_t> fallback, int64_t min_value,
                  int64_t max_value = std::numeric_limits<int64_t>::max());
  std::string string(const std::string& key, std::optional<std::string> fallback);
  std::string choice(const std::string& key, std::optional<std::string> fallback,
                     const std::vector<std::string>& allowed);
  ObjectReader object(const std::string& key);  // required object
  bool has_object(const std::string& key) const { return has(key) && value_.at(key).is_object(); }

  // Record a value that is derived rather than read (written back to campaign.json).
  void record(const std::string& key, json v) { filled_[key] = std::move(v); }
  void record_object(const std::string& key, const ObjectReader& child) { filled_[key] = child.filled(); }
  void mark_used(const std::string& key) { used_.insert(key); }
  // Leave a key that was read with its default out of the written campaign: it does not
  // apply (rough_height on a flat base), and writing it would make the campaign invalid.
  void forget(const std::string& key) { filled_.erase(key); }

  // Rejects keys that were not read, naming the closest known key.
  void finish(const std::vector<std::string>& extra_known = {}) const;
  const json& filled() const { return filled_; }

  [[noreturn]] void fail(const std::string& key, const std::string& expected, const std::string& found) const;
  [[noreturn]] void fail_here(const std::string& message) const;

 private:
  const json& value_;
  std::string file_, path_;
  std::set<std::string> used_;
  std::vector<std::string> known_;
  json filled_ = json::object();
};

std::string describe(const json& v);

// Limits on what a JSON input file may be (docs/FORMATS.md, "Limits").
inline constexpr size_t kMaxJsonBytes = 64u << 20;  // 64 MiB: a campaign or sweep is a few KiB
inline constexpr int kMaxJsonDepth = 64;            // nesting of objects and arrays

// Parses a campaign or sweep file's text, JSON with comments (// and /* */): refuses (InputError naming the file) what
// is larger than kMaxJsonBytes, nested deeper than kMaxJsonDepth, holds an object with the same key twice, or is not
// JSON (numbers beyond double's range included).
json parse_json_text(const std::string& text, const std::string& file);

// j[key] when j is an object holding a string there, otherwise fallback: for documents
// not yet checked (an old campaign.json, a status file), where any key may hold any type.
inline std::string string_or(const json& j, const char* key, const std::string& fallback) {
  return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : fallback;
}

// Reads and parses a file with parse_json_text.
json read_json_file(const std::string& path);  // e.g. 'the string "abc"', 'the number -3'

}  // namespace granpack

#include "protocols/json_reader.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <set>

#include "core/errors.hpp"

namespace granpack {

namespace {
size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}
}  // namespace

std::string did_you_mean(const std::string& word, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_d = std::max<size_t>(2, word.size() / 3) + 1;
  // A truncated key ("every" for "every_steps") is a plausible slip too.
  if (word.size() >= 3)
    for (const auto& c : candidates)
      if (c.size() > word.size() && c.compare(0, word.size(), word) == 0) return c;
  for (const auto& c : candidates) {
    const size_t d = edit_distance(word, c);
    if (d < best_d) best_d = d, best = c;
  }
  return best;
}

std::string describe(const json& v) {
  switch (v.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return std::string("the boolean ") + (v.get<bool>() ? "true" : "false");
    case json::value_t::string:
      return "the string " + v.dump();
    case json::value_t::object:
      return "an object";
    case json::value_t::array:
      return "an array";
    default:
      return "the number " + v.dump();
  }
}

ObjectReader::ObjectReader(const json& value, std::string file, std::string path)
    : value_(value), file_(std::move(file)), path_(std::move(path)) {
  if (!value_.is_object())
    throw InputError(file_ + ": " + (path_.empty() ? "/" : path_) + ": expected an object, found " + describe(value_));
}

void ObjectReader::fail(const std::string& key, const std::string& expected, const std::string& found) const {
  throw InputError(file_ + ": " + child_path(key) + ": expected " + expected + ", found " + found);
}

void ObjectReader::fail_here(const std::string& message) const {
  throw InputError(file_ + ": " + (path_.empty() ? "/" : path_) + ": " + message);
}

double ObjectReader::number(const std::string& key, std::optional<double> fallback, const std::string& expected,
                            const std::function<bool(double)>& ok) {
  known_.push_back(key);
  used_.insert(key);
  double v;
  if (!value_.contains(key)) {
    if (!fallback) fail(key, expected, "nothing (the key is required)");
    v = *fallback;
  } else {
    const json& j = value_.at(key);
    if (!j.is_number()) fail(key, expected, describe(j));
    v = j.get<double>();
    if (!std::isfinite(v) || (ok && !ok(v))) fail(key, expected, describe(j));
  }
  filled_[key] = v;
  return v;
}

double ObjectReader::positive(const std::string& key, std::optional<double> fallback) {
  return number(key, fallback, "a number > 0", [](double v) { return v > 0.0; });
}

double ObjectReader::non_negative(const std::string& key, std::optional<double> fallback) {
  return number(key, fallback, "a number >= 0", [](double v) { return v >= 0.0; });
}

int64_t ObjectReader::integer(const std::string& key, std::optional<int64_t> fallback, int64_t min_value,
                              int64_t max_value) {
  known_.push_back(key);
  used_.insert(key);
  const std::string expected =
      max_value == std::numeric_limits<int64_t>::max()
          ? "an integer >= " + std::to_string(min_value)
          : "an integer in [" + std::to_string(min_value) + ", " + std::to_string(max_value) + "]";
  int64_t v;
  if (!value_.contains(key)) {
    if (!fallback) fail(key, expected, "nothing (the key is required)");
    v = *fallback;
  } else {
    const json& j = value_.at(key);
    if (j.is_number_unsigned() && j.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
      fail(key, expected, describe(j));
    if (j.is_number_integer())
      v = j.get<int64_t>();
    else if (j.is_number_float() && std::floor(j.get<double>()) == j.get<double>() && std::fabs(j.get<double>()) < 9e15)
      v = static_cast<int64_t>(j.get<double>());
    else
      fail(key, expected, describe(j));
    if (v < min_value || v > max_value) fail(key, expected, describe(j));
  }
  filled_[key] = v;
  return v;
}

std::string ObjectReader::string(const std::string& key, std::optional<std::string> fallback) {
  known_.push_back(key);
  used_.insert(key);
  std::string v;
  if (!value_.contains(key)) {
    if (!fallback) fail(key, "a string", "nothing (the key is required)");
    v = *fallback;
  } else {
    const json& j = value_.at(key);
    if (!j.is_string()) fail(key, "a string", describe(j));
    v = j.get<std::string>();
  }
  filled_[key] = v;
  return v;
}

std::string ObjectReader::choice(const std::string& key, std::optional<std::string> fallback,
                                 const std::vector<std::string>& allowed) {
  std::string expected = "one of";
  for (size_t k = 0; k < allowed.size(); ++k) expected += (k ? ", \"" : " \"") + allowed[k] + "\"";
  known_.push_back(key);
  used_.insert(key);
  std::string v;
  if (!value_.contains(key)) {
    if (!fallback) fail(key, expected, "nothing (the key is required)");
    v = *fallback;
  } else {
    const json& j = value_.at(key);
    if (!j.is_string()) fail(key, expected, describe(j));
    v = j.get<std::string>();
    if (std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
      std::string hint = did_you_mean(v, allowed);
      fail(key, expected, describe(j) + (hint.empty() ? "" : " (did you mean \"" + hint + "\"?)"));
    }
  }
  filled_[key] = v;
  return v;
}

ObjectReader ObjectReader::object(const std::string& key) {
  known_.push_back(key);
  used_.insert(key);
  if (!value_.contains(key)) fail(key, "an object", "nothing (the key is required)");
  return ObjectReader(value_.at(key), file_, child_path(key));
}

void ObjectReader::finish(const std::vector<std::string>& extra_known) const {
  std::vector<std::string> known = known_;
  known.insert(known.end(), extra_known.begin(), extra_known.end());
  for (auto it = value_.begin(); it != value_.end(); ++it) {
    if (used_.count(it.key()) || std::find(known.begin(), known.end(), it.key()) != known.end()) continue;
    std::string hint = did_you_mean(it.key(), known);
    throw InputError(file_ + ": " + child_path(it.key()) + ": unknown key" +
                     (hint.empty() ? "" : " (did you mean \"" + hint + "\"?)") +
                     "; expected one of the keys documented in docs/CAMPAIGNS.md");
  }
}

}  // namespace granpack

namespace granpack {

json parse_json_text(const std::string& text, const std::string& file) {
  if (text.size() > kMaxJsonBytes)
    throw InputError(file + ": " + std::to_string(text.size()) + " bytes; a campaign or sweep file holds at most " +
                     std::to_string(kMaxJsonBytes) + " bytes");
  // The callback sees every key and every nesting step before the value is built, so a
  // hostile file is refused without the memory or stack it asks for.
  std::vector<std::set<std::string>> keys;  // the keys seen in each open object
  std::string problem;
  auto check = [&](int depth, json::parse_event_t event, json& parsed) {
    if (!problem.empty()) return false;
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        if (depth >= kMaxJsonDepth) problem = "nested deeper than " + std::to_string(kMaxJsonDepth) + " levels";
        if (event == json::parse_event_t::object_start)
          keys.emplace_back();
        else
          keys.emplace_back(std::set<std::string>{"\x01array"});
        break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!keys.empty()) keys.pop_back();
        break;
      case json::parse_event_t::key:
        if (!keys.empty() && !keys.back().insert(parsed.get<std::string>()).second)
          problem = "the key \"" + parsed.get<std::string>() + "\" appears twice in one object";
        break;
      default:
        break;
    }
    return problem.empty();
  };
  json doc;
  try {
    // Comments (// and /* */) are allowed: campaign files are edited by hand.
    doc = json::parse(text, check, true, true);
  } catch (const json::exception& e) {
    if (!problem.empty()) throw InputError(file + ": " + problem);
    throw InputError(file + ": not valid JSON: " + e.what());
  }
  if (!problem.empty()) throw InputError(file + ": " + problem);
  return doc;
}

json read_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open");
  in.seekg(0, std::ios::end);
  const auto size = in.tellg();
  if (size > static_cast<std::streamoff>(kMaxJsonBytes))
    throw InputError(path + ": " + std::to_string(static_cast<long long>(size)) +
                     " bytes; a campaign or sweep file holds at most " + std::to_string(kMaxJsonBytes) + " bytes");
  in.seekg(0);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_json_text(text, path);
}

}  // namespace granpack

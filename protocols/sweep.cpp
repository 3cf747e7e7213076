#include "protocols/sweep.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "core/errors.hpp"
#include "protocols/campaign.hpp"
#include "protocols/json_reader.hpp"

namespace granpack {

namespace fs = std::filesystem;

namespace {

constexpr size_t kMaxCases = 10000;  // a study of more is a mistake in the axes, not a study

std::vector<std::string> split_path(const std::string& path) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    parts.push_back(path.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return parts;
}

bool all_digits(const std::string& s) {
  return !s.empty() && s.size() < 10 && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// "0.5", "2", "1e-08", "hertz": a value as it reads in a case name.
std::string value_label(const json& v, size_t index) {
  if (v.is_number_integer() || v.is_number_unsigned()) return v.dump();
  if (v.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return buf;
  }
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  return "v" + std::to_string(index);
}

// Letters, digits, '.', '_' and '-' are kept; anything else becomes '_'.
std::string plain(std::string s) {
  for (char& c : s)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
          c == '-'))
      c = '_';
  return s;
}

// The short label of each axis: the last component of its path, unless two axes share it.
std::vector<std::string> axis_labels(const std::vector<std::string>& axes) {
  std::vector<std::string> last;
  for (const auto& a : axes) last.push_back(split_path(a).back());
  std::vector<std::string> out;
  for (size_t k = 0; k < axes.size(); ++k) {
    const bool shared = std::count(last.begin(), last.end(), last[k]) > 1;
    std::string label = shared ? axes[k] : last[k];
    std::replace(label.begin(), label.end(), '.', '_');
    out.push_back(plain(label));
  }
  return out;
}

std::string join_name(const std::string& base, const std::vector<std::string>& parts) {
  std::string name = base;
  for (const auto& p : parts) name += "-" + p;
  return name.substr(0, 100);
}

// Checks one case as a campaign; the message says which case of which sweep it was.
void check_case(const SweepCase& c, const std::string& file) {
  parse_campaign(c.campaign, file + " (case " + c.name + ")");
}

// "p1-r5-seed2" -> "p1-r5": the name of the group a seeded campaign of a folder belongs to.
std::string without_seed_suffix(const std::string& name) {
  const size_t at = name.rfind("-seed");
  if (at == std::string::npos || at == 0 || !all_digits(name.substr(at + 5))) return name;
  return name.substr(0, at);
}

// The cases are written to another folder (DIR/cases): files a campaign names relative
// to itself (a load phase's file) become absolute.
void absolute_load_files(json& campaign, const fs::path& folder) {
  if (!campaign.contains("phases") || !campaign["phases"].is_array()) return;
  for (auto& ph : campaign["phases"])
    // Not yet checked as a campaign: any key may hold any type (found by fuzzing).
    if (ph.is_object() && ph.contains("type") && ph["type"] == "load" && ph.contains("file") &&
        ph["file"].is_string() && fs::path(ph["file"].get<std::string>()).is_relative())
      ph["file"] = fs::absolute(folder / ph["file"].get<std::string>()).lexically_normal().string();
}

// A case's output folder inside the batch's; the campaign's `output` must be an object
// (the case is checked as a campaign only after this; found by fuzzing).
void set_output_dir(json& campaign, const std::string& dir, const std::string& file) {
  if (campaign.contains("output") && !campaign["output"].is_object())
    throw InputError(file + ": /output: expected an object (the output settings), found " +
                     describe(campaign["output"]));
  campaign["output"]["dir"] = dir;
}

}  // namespace

bool is_sweep_document(const json& doc) { return doc.is_object() && (doc.contains("axes") || doc.contains("sweep")); }

void set_by_path(json& doc, const std::string& path, const json& value) {
  const auto parts = split_path(path);
  json* node = &doc;
  for (size_t k = 0; k < parts.size(); ++k) {
    const std::string& key = parts[k];
    if (key.empty()) throw std::invalid_argument("an empty component in the key path \"" + path + "\"");
    const bool last = k + 1 == parts.size();
    if (node->is_array()) {
      if (!all_digits(key)) throw std::invalid_argument("\"" + key + "\" indexes an array: a number is expected");
      const size_t i = std::stoul(key);
      if (i >= node->size())
        throw std::invalid_argument("index " + key + " is past the end of an array of " + std::to_string(node->size()));
      node = &(*node)[i];
    } else {
      if (node->is_null()) *node = json::object();
      if (!node->is_object())
        throw std::invalid_argument("\"" + key + "\" follows a value that is neither an object nor an array");
      node = &(*node)[key];
    }
    if (last) *node = value;
  }
}

Sweep parse_sweep(const json& doc, const std::string& file, const std::string& base_dir,
                  const std::string& out_override) {
  ObjectReader top(doc, file, "");
  Sweep s;
  s.file = file;
  s.name = top.string("sweep", fs::path(file).stem().string());
  if (!is_plain_name(s.name))
    top.fail("sweep", "1 to 100 letters, digits, '.', '_' or '-', not starting with '.'", describe(doc.at("sweep")));

  top.mark_used("base");
  if (!top.has("base")) top.fail("base", "a campaign file name or a campaign object", "nothing (the key is required)");
  json base;
  const json& b = top.raw("base");
  if (b.is_string()) {
    const fs::path p = fs::path(b.get<std::string>()).is_absolute() ? fs::path(b.get<std::string>())
                                                                    : fs::path(base_dir) / b.get<std::string>();
    base = read_json_file(p.string());
  } else if (b.is_object()) {
    base = b;
  } else {
    top.fail("base", "a campaign file name or a campaign object", describe(b));
  }
  if (!base.is_object()) top.fail("base", "a campaign (a JSON object)", describe(base));
  absolute_load_files(base,
                      b.is_string() ? (fs::path(base_dir) / b.get<std::string>()).parent_path() : fs::path(base_dir));
  const std::string base_name =
      base.contains("name") && base["name"].is_string() ? base["name"].get<std::string>() : s.name;

  top.mark_used("axes");
  if (!top.has("axes")) top.fail("axes", "an object of key paths and value lists", "nothing (the key is required)");
  const json& axes = top.raw("axes");
  if (!axes.is_object() || axes.empty())
    top.fail("axes", "a non-empty object of key paths and value lists", describe(axes));
  std::vector<const json*> values;
  size_t total = 1;
  for (const auto& [key, list] : axes.items()) {
    if (!list.is_array() || list.empty()) top.fail("axes/" + key, "a non-empty array of values", describe(list));
    if (key == "name" || key == "output" || key.rfind("output.", 0) == 0)
      top.fail("axes/" + key, "a campaign key other than name and output (the batch sets those)", "\"" + key + "\"");
    s.axes.push_back(key);
    values.push_back(&list);
    total *= list.size();
    if (total > kMaxCases)
      top.fail("axes", "at most " + std::to_string(kMaxCases) + " cases in all", "more (the product of the axes)");
  }

  std::string out_dir = "runs/" + s.name;
  if (top.has("output")) {
    auto r = top.object("output");
    out_dir = r.string("dir", out_dir);
    r.finish();
  }
  s.out_dir = out_override.empty() ? out_dir : out_override;
  top.finish();

  const auto labels = axis_labels(s.axes);
  std::set<std::string> names;
  for (size_t index = 0; index < total; ++index) {
    SweepCase c;
    c.campaign = base;
    c.axis_values = json::object();
    std::vector<std::string> parts, group_parts;
    size_t rest = index;
    // The last axis varies fastest: seeds (usually last) of one case sit side by side.
    std::vector<size_t> pick(s.axes.size());
    for (size_t a = s.axes.size(); a-- > 0;) {
      pick[a] = rest % values[a]->size();
      rest /= values[a]->size();
    }
    for (size_t a = 0; a < s.axes.size(); ++a) {
      const json& v = (*values[a])[pick[a]];
      try {
        set_by_path(c.campaign, s.axes[a], v);
      } catch (const std::invalid_argument& e) {
        throw InputError(file + ": /axes/" + s.axes[a] +
                         ": the key path cannot be set in the base campaign: " + e.what());
      }
      c.axis_values[s.axes[a]] = v;
      const std::string part = plain(labels[a] + value_label(v, pick[a]));
      parts.push_back(part);
      if (s.axes[a] != "seed") group_parts.push_back(part);
    }
    c.name = join_name(base_name, parts);
    c.group = join_name(base_name, group_parts);
    if (!names.insert(c.name).second) c.name = join_name(base_name, {"case" + std::to_string(index)});
    c.campaign["name"] = c.name;
    set_output_dir(c.campaign, (fs::path(s.out_dir) / c.name).string(), file);
    check_case(c, file);
    s.cases.push_back(std::move(c));
  }
  return s;
}

namespace {

// A folder of campaigns and sweeps: each campaign file is one case (cases equal but for
// seed and name form a group), each sweep adds its cases.
Sweep folder_sweep(const std::string& dir, const std::string& out_override) {
  Sweep s;
  s.file = dir;
  s.name = plain(fs::weakly_canonical(fs::absolute(dir)).filename().string());
  if (s.name.empty() || s.name == "." || s.name == "_") s.name = "batch";
  s.out_dir = out_override.empty() ? "runs/" + s.name : out_override;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(dir + ": holds no campaign or sweep file (*.json)");
  if (files.size() > kMaxCases) throw InputError(dir + ": more than " + std::to_string(kMaxCases) + " campaign files");
  std::vector<std::pair<json, std::string>> group_keys;  // the campaign without seed, name, output -> group
  std::set<std::string> names;
  auto add = [&](SweepCase c, const std::string& from) {
    if (!names.insert(c.name).second)
      throw InputError(from + ": the case name \"" + c.name + "\" is taken by another file of " + dir);
    s.cases.push_back(std::move(c));
  };
  for (const auto& f : files) {
    json doc = read_json_file(f.string());
    if (is_sweep_document(doc)) {
      // A sweep of the folder: its cases join the batch, in the batch's folder.
      Sweep inner = parse_sweep(doc, f.string(), dir, s.out_dir);
      for (const auto& a : inner.axes)
        if (std::find(s.axes.begin(), s.axes.end(), a) == s.axes.end()) s.axes.push_back(a);
      for (auto& c : inner.cases) add(std::move(c), f.string());
      continue;
    }
    SweepCase c;
    c.campaign = std::move(doc);
    const CampaignConfig parsed = parse_campaign(c.campaign, f.string());
    absolute_load_files(c.campaign, f.parent_path());
    c.name = parsed.name;
    json key = c.campaign;
    for (const char* k : {"seed", "name", "output"}) key.erase(k);
    auto it = std::find_if(group_keys.begin(), group_keys.end(), [&](const auto& g) { return g.first == key; });
    if (it == group_keys.end()) {
      group_keys.emplace_back(key, without_seed_suffix(c.name));
      c.group = group_keys.back().second;
    } else {
      c.group = it->second;
    }
    c.axis_values = json::object();
    set_output_dir(c.campaign, (fs::path(s.out_dir) / c.name).string(), f.string());
    add(std::move(c), f.string());
  }
  return s;
}

}  // namespace

Sweep load_sweep(const std::string& path, const std::string& out_override) {
  if (fs::is_directory(path)) return folder_sweep(path, out_override);
  const json doc = read_json_file(path);
  if (!is_sweep_document(doc)) {
    // One campaign is a sweep of one case.
    Sweep s;
    s.file = path;
    const CampaignConfig c = parse_campaign(doc, path);
    s.name = c.name;
    s.out_dir = out_override.empty() ? "runs/" + s.name + "-batch" : out_override;
    SweepCase one{c.name, c.name, json::object(), doc};
    absolute_load_files(one.campaign, fs::path(path).parent_path());
    set_output_dir(one.campaign, (fs::path(s.out_dir) / c.name).string(), path);
    s.cases.push_back(std::move(one));
    return s;
  }
  return parse_sweep(doc, path, fs::path(path).parent_path().string(), out_override);
}

}  // namespace granpack

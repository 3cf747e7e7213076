#pragma once
// A study as data: a sweep file (a base campaign and axes, INTERFACE.md) or a folder of
// campaign and sweep files, expanded into named cases. Each case is a complete campaign document
// that `granpack run` accepts; cases that differ only in their seed form one group,
// whose results the batch summary averages.
#include <nlohmann/json.hpp>

#include "protocols/json_reader.hpp"

#include <string>
#include <vector>

namespace granpack {

using json = nlohmann::ordered_json;

struct SweepCase {
  std::string name;   // a plain name: the case's folder under the batch's output folder
  std::string group;  // the name with the seed left out: the cases averaged together
  json axis_values;   // key path -> value, in the order of the axes (empty for a folder)
  json campaign;      // the campaign document, output.dir set to the case's folder
};

struct Sweep {
  std::string name;
  std::string file;     // the sweep file or the folder it came from
  std::string out_dir;  // the batch's folder
  std::vector<std::string> axes;
  std::vector<SweepCase> cases;
};

// True when a JSON document is a sweep rather than a campaign (it has "axes" or "sweep").
bool is_sweep_document(const json& doc);

// Sets the value at a dotted key path ("contact.mu_wall", "phases.0.count"), creating
// objects on the way; a number indexes an existing array. Throws std::invalid_argument
// with the reason when the path cannot be followed.
void set_by_path(json& doc, const std::string& path, const json& value);

// The sweep in a file, or every *.json campaign and sweep of a folder (sorted by file
// name; the cases of a folder's sweeps go into the folder's batch).
// Every case is checked as a campaign: an error names the sweep file, the case and the
// campaign's JSON path. out_override replaces the sweep's output.dir when not empty.
Sweep load_sweep(const std::string& path, const std::string& out_override = "");

// The same, from a parsed sweep document; base_dir resolves a "base" given as a file name.
Sweep parse_sweep(const json& doc, const std::string& file, const std::string& base_dir,
                  const std::string& out_override = "");

}  // namespace granpack

// The granpack command line: a thin layer over the protocols and analysis libraries.
//   granpack run CAMPAIGN.json [--out DIR] [--threads N] [--resume] [--set KEY=VALUE ...]
//   granpack --version
//   granpack validate CAMPAIGN.json|SWEEP.json
//   granpack analyze SNAPSHOT.h5 [SNAPSHOT.h5 ...] [--out DIR]
//   granpack batch SWEEP.json|DIR [--out DIR] [--jobs K] [--threads T] [--case C]
//                  [--summary-only] [--reanalyze] [--emit-slurm FILE]
//   granpack info FILE.h5
//   granpack convert IN OUT
#include <tbb/global_control.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <thread>

#include "analysis/analyze.hpp"
#include "core/checkpoint.hpp"
#include "core/domain.hpp"
#include "core/errors.hpp"
#include "core/h5io.hpp"
#include "core/lammps_data.hpp"
#include "core/snapshot.hpp"
#include "core/fsync.hpp"
#include "granpack/version.hpp"
#include "protocols/batch.hpp"
#include "protocols/campaign.hpp"
#include "protocols/phase.hpp"
#include "protocols/runner.hpp"

namespace fs = std::filesystem;
using namespace granpack;

namespace {

int cmd_validate(const std::string& file) {
  if (fs::is_directory(file) || is_sweep_document(read_json_file(file))) {
    const Sweep s = load_sweep(file);
    std::printf("%s: valid sweep \"%s\" of %zu cases into %s:", file.c_str(), s.name.c_str(), s.cases.size(),
                s.out_dir.c_str());
    for (const auto& c : s.cases) std::printf(" %s", c.name.c_str());
    std::printf("\n");
    return 0;
  }
  const CampaignConfig c = load_campaign(file);
  std::printf("%s: valid campaign \"%s\" with %zu phases:", file.c_str(), c.name.c_str(), c.phases.size());
  for (const auto& p : c.phases) std::printf(" %s", p->label().c_str());
  std::printf("\n");
  return 0;
}

// The campaign with each --set KEY=VALUE applied (KEY a dotted path; VALUE JSON, or a
// plain string when it does not parse as JSON).
CampaignConfig campaign_with_overrides(const std::string& file, const std::vector<std::string>& sets) {
  if (sets.empty()) return load_campaign(file);
  json doc = read_json_file(file);
  if (!doc.is_object()) return parse_campaign(doc, file);  // the parser says what is wrong
  for (const auto& kv : sets) {
    const size_t eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError("--set " + kv + ": expected KEY=VALUE, a dotted key path such as contact.mu_wall=2.0");
    const std::string key = kv.substr(0, eq), text = kv.substr(eq + 1);
    json value = json::parse(text, nullptr, false);
    if (value.is_discarded()) value = text;
    try {
      set_by_path(doc, key, value);
    } catch (const std::invalid_argument& e) {
      throw InputError("--set " + kv + ": the key path cannot be set: " + e.what());
    }
  }
  return parse_campaign(doc, file + " (with --set)");
}

int cmd_run(const std::string& file, std::string out, int threads, int64_t threads_from, bool resume,
            const std::vector<std::string>& sets, double progress_seconds, StepExchange exchange,
            BalanceCheck balance) {
  const CampaignConfig c = campaign_with_overrides(file, sets);
  Domain domain(MPI_COMM_WORLD, exchange, balance);
  RunOptions o;
  o.out_dir = out.empty() ? c.output_dir : out;
  o.resume = resume;
  o.progress_line = isatty(STDERR_FILENO) != 0 && domain.rank() == 0;
  // Redirected (a log, a batch job): a plain line every minute instead of the live one.
  if (isatty(STDERR_FILENO) == 0) o.progress_every_seconds = progress_seconds;
  o.domain = &domain;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  o.threads = threads > 0 ? threads : std::max(1, cores / domain.size());
  o.threads_from_particles = static_cast<size_t>(threads_from);
  // Compute in an arena of o.threads; one more slot for the checkpoint writer beside it.
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(o.threads) + 1);
  tbb::task_arena compute(o.threads);
  int rc = 0;
  compute.execute([&] { rc = run_campaign(c, o); });
  if (domain.rank() == 0)
    std::fprintf(stderr, "granpack: campaign \"%s\" %s; outputs in %s\n", c.name.c_str(),
                 rc == 0 ? "completed" : "completed, but a relax phase hit its time limit", o.out_dir.c_str());
  return rc;
}

int cmd_batch(const std::string& file, const std::string& out, int jobs, int threads, const std::string& only,
              bool summary_only, bool reanalyze, const std::string& slurm) {
  const Sweep s = load_sweep(file, out);
  BatchOptions o;
  o.executable = fs::read_symlink("/proc/self/exe").string();
  o.jobs = jobs;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  o.threads = threads > 0 ? threads : std::max(1, cores / std::max(1, jobs));
  o.reanalyze = reanalyze;
  if (!only.empty()) o.only_case = only;
  if (!slurm.empty()) {
    write_file_atomically(slurm, slurm_array_script(s, file, o));
    std::printf("%s: Slurm job array of %zu cases; submit with: sbatch %s\n", slurm.c_str(), s.cases.size(),
                slurm.c_str());
    return 0;
  }
  if (summary_only) {
    summarize_batch(s, o);
    std::printf("%s: summary of the completed cases\n", (fs::path(s.out_dir) / "summary.csv").c_str());
    return 0;
  }
  return run_batch(s, o);
}

int cmd_analyze(const std::vector<std::string>& files, std::string out) {
  std::vector<Snapshot> snaps;
  for (const auto& f : files) snaps.push_back(read_snapshot(f));
  // By default into the current folder, as a user of analysis tools expects (not beside
  // the snapshot, which may be read-only or someone else's).
  if (out.empty()) out = "report-" + fs::path(files[0]).stem().string();
  const auto report = analysis::analyze(snaps);
  analysis::write_report(report, snaps, out);
  std::printf(
      "%s: %zu snapshot(s), %.0f particles, phi_core %.4f, phi_section %.4f, n_c(core) %.3f, force balance "
      "residual %.2e\n",
      (fs::path(out) / "report.json").c_str(), snaps.size(), report["particles"].get<double>(),
      report["phi_core"].get<double>(), report["phi_section"].get<double>(), report["coordination_core"].get<double>(),
      report["force_balance"]["residual"].get<double>());
  return 0;
}

// The kind of a file named on the command line, by its extension.
enum class FileKind { snapshot, lammps_data, lammps_dump, unknown };
FileKind kind_of(const std::string& path) {
  const std::string ext = fs::path(path).extension().string();
  if (ext == ".h5" || ext == ".hdf5") return FileKind::snapshot;
  if (ext == ".data" || ext == ".lmp") return FileKind::lammps_data;
  if (ext == ".dump" || ext == ".lammpstrj") return FileKind::lammps_dump;
  return FileKind::unknown;
}

// convert: between snapshots and LAMMPS data or dump files, by extension.
int cmd_convert(const std::string& in, const std::string& out, double radius) {
  const FileKind from = kind_of(in), to = kind_of(out);
  const char* known = "(.h5 snapshot, .data LAMMPS data file, .dump or .lammpstrj LAMMPS dump)";
  if (from == FileKind::unknown) throw InputError(in + ": unknown file kind " + known);
  if (to == FileKind::unknown) throw InputError(out + ": unknown file kind " + known);
  if (from == to) throw InputError(in + " and " + out + " are of the same kind: nothing to convert");
  Snapshot s;
  if (from == FileKind::snapshot) {
    s = read_snapshot(in);
  } else {
    LammpsData d = from == FileKind::lammps_data ? read_lammps_data(in) : read_lammps_dump(in);
    s.particles = std::move(d.particles);
    s.step = d.timestep;
    s.phase = "convert";
  }
  if (radius != 0.0) {
    if (!(radius > 0.0) || !std::isfinite(radius))
      throw InputError("convert --radius: expected a container radius > 0 (d), found " + std::to_string(radius));
    s.container_radius = radius;  // a LAMMPS file holds no container: the analysis needs it
  }
  if (to == FileKind::snapshot) {
    write_snapshot(out, s);
  } else {
    const LammpsBox box = box_around(s.particles, s.container_radius);
    if (to == FileKind::lammps_data)
      write_lammps_data(out, s.particles, box, static_cast<long>(s.step));
    else
      write_lammps_dump(out, s.particles, box, static_cast<long>(s.step));
  }
  std::printf("%s: %zu particles from %s%s\n", out.c_str(), s.particles.size(), in.c_str(),
              from == FileKind::snapshot && to != FileKind::snapshot ? " (contacts are not carried)" : "");
  return 0;
}

int cmd_info(const std::string& file) {
  auto f = h5::File::open_read(file);
  if (f.has_attr("format") && f.attr_string("format") == "granpack-checkpoint") {
    f.close();
    const Checkpoint c = read_checkpoint_file(file);
    size_t touching = 0;
    for (auto t : c.state.pairs.touching) touching += t;
    std::printf(
        "%s: granpack checkpoint\n  step %lld  time %.6g  phase index %lld\n  particles %zu  pair contacts %zu\n"
        "  phase progress %s\n",
        file.c_str(), static_cast<long long>(c.meta.step),
        static_cast<double>(c.meta.step) * nlohmann::json::parse(c.meta.campaign).value("timestep", 1e-4),
        static_cast<long long>(c.meta.phase_index), c.state.particles.size(), touching, c.meta.phase_progress.c_str());
    return 0;
  }
  f.close();
  const Snapshot s = read_snapshot(file);
  size_t walls = 0, base = 0, frozen = 0;
  for (const auto& c : s.contacts) walls += c.j == kSideWallId, base += c.j == kBaseId;
  for (size_t k = 0; k < s.particles.size(); ++k) frozen += s.particles.is_frozen(k);
  std::printf(
      "%s: granpack snapshot (format %lld)\n  phase %s  step %lld  time %.6g\n  particles %zu (%zu frozen)  "
      "container radius %g\n  contacts %zu (%zu side wall, %zu base)\n",
      file.c_str(), static_cast<long long>(kSnapshotFormatVersion), s.phase.c_str(), static_cast<long long>(s.step),
      s.time, s.particles.size(), frozen, s.container_radius, s.contacts.size(), walls, base);
  return 0;
}

}  // namespace

// MPI for the whole process: initialized first, finalized on every way out.
struct MpiSession {
  MpiSession(int& argc, char**& argv) {
    prefer_eager_shared_memory();
    int provided = 0;
    // Serialized: the stages that talk to the other ranks may run on any worker thread,
    // one at a time (the step graph orders them).
    MPI_Init_thread(&argc, &argv, MPI_THREAD_SERIALIZED, &provided);
  }
  ~MpiSession() { MPI_Finalize(); }
  static bool active() {
    int on = 0;
    MPI_Initialized(&on);
    return on != 0;
  }
  static int ranks() {
    int n = 1;
    if (active()) MPI_Comm_size(MPI_COMM_WORLD, &n);
    return n;
  }
  static bool root() {
    int r = 0;
    if (active()) MPI_Comm_rank(MPI_COMM_WORLD, &r);
    return r == 0;
  }
};

int run_main(int argc, char** argv);

int main(int argc, char** argv) {
  // A batch only launches `granpack run` processes: it is no MPI program itself (and
  // forks, which an MPI process should not).
  if (argc > 1 && std::string(argv[1]) == "batch") return run_main(argc, argv);
  MpiSession mpi(argc, argv);
  return run_main(argc, argv);
}

int run_main(int argc, char** argv) {
  CLI::App app{"granpack: discrete-element simulation of granular packings in silos"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("granpack ") + kVersionString);
  std::string campaign, out;
  int threads = 0;
  bool resume = false;
  auto* run = app.add_subcommand("run", "run a campaign's phases");
  run->add_option("campaign", campaign, "campaign JSON file")->required();
  run->add_option("--out", out, "output directory (default: the campaign's output.dir)");
  run->add_option("--threads", threads, "worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  int64_t threads_from = static_cast<int64_t>(SceneConfig{}.threads_from_particles);
  run->add_option("--threads-from", threads_from,
                  "a rank with fewer particles steps on one thread (default 2500; 0: always all threads)")
      ->check(CLI::Range(int64_t{0}, int64_t{1000000000000}));
  run->add_flag("--resume", resume, "continue from the newest valid checkpoint in the output directory");
  double progress_seconds = 60.0;
  run->add_option("--progress-every", progress_seconds,
                  "seconds between plain progress lines when stderr is not a terminal (0: none; default 60)")
      ->check(CLI::Range(0.0, 1e6));
  StepExchange exchange = StepExchange::kSharedWhereOneMachine;
  run->add_option("--mpi-exchange", exchange,
                  "how ranks exchange ghosts and step totals: shared (memory, where all ranks share one machine; "
                  "default) or messages")
      ->transform(CLI::CheckedTransformer(std::map<std::string, StepExchange>{
          {"shared", StepExchange::kSharedWhereOneMachine}, {"messages", StepExchange::kMessages}}));
  BalanceCheck balance;
  run->add_option("--balance-every", balance.every_steps,
                  "steps between the ranks' comparisons of their work, which rebalance where one exceeds the "
                  "threshold (default 1000; 0: rebalance at rebuilds only)")
      ->check(CLI::Range(0L, 1000000000L));
  run->add_option("--balance-threshold", balance.threshold,
                  "the slowest rank's work over the mean that rebalances (default 1.05)")
      ->check(CLI::Range(1.0, 1e6));
  std::vector<std::string> sets;
  run->add_option("--set", sets, "override one campaign key: KEY=VALUE, KEY a dotted path (contact.mu_wall=2.0)")
      ->take_all();
  auto* validate = app.add_subcommand("validate", "check a campaign or a sweep without running it");
  validate->add_option("campaign", campaign, "campaign or sweep JSON file (or a folder of campaigns)")->required();
  std::vector<std::string> snapshots;
  auto* analyze = app.add_subcommand("analyze", "measurements of a stored snapshot (several are averaged)");
  analyze->add_option("snapshot", snapshots, "snapshot HDF5 file(s)")->required();
  analyze->add_option("--out", out, "report directory (default: report-NAME in the current folder)");
  std::string sweep, only, slurm;
  int jobs = 1;
  bool summary_only = false, reanalyze = false;
  auto* batch =
      app.add_subcommand("batch", "run every case of a sweep (or folder of campaigns), skipping completed ones");
  batch->add_option("sweep", sweep, "sweep JSON file or folder of campaign files")->required();
  batch->add_option("--out", out, "the batch's folder (default: the sweep's output.dir)");
  batch->add_option("--jobs", jobs, "cases run at once (default 1)")->check(CLI::Range(1, 256));
  batch->add_option("--threads", threads, "threads of each case (default: the cores over the jobs)")
      ->check(CLI::Range(1, 1024));
  batch->add_option("--case", only, "run only this case (its name or index; for job arrays)");
  batch->add_flag("--summary-only", summary_only, "write the summary and figures of the completed cases; run nothing");
  batch->add_flag("--reanalyze", reanalyze, "analyze every completed case's snapshot again before the summary");
  batch->add_option("--emit-slurm", slurm, "write a Slurm job-array script for the sweep instead of running it");
  std::string convert_in, convert_out;
  auto* convert = app.add_subcommand("convert", "between snapshots and LAMMPS data or dump files (by extension)");
  convert->add_option("in", convert_in, "file to read (.h5, .data, .dump or .lammpstrj)")->required();
  convert->add_option("out", convert_out, "file to write (.h5, .data, .dump or .lammpstrj)")->required();
  double convert_radius = 0.0;
  convert->add_option("--radius", convert_radius,
                      "the container radius R (d) to record in a snapshot made from a LAMMPS file, so that "
                      "`granpack analyze` can measure it");
  std::string file;
  auto* info = app.add_subcommand("info", "what a checkpoint or snapshot holds");
  info->add_option("file", file, "HDF5 file")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }
  try {
    if (*run) return cmd_run(campaign, out, threads, threads_from, resume, sets, progress_seconds, exchange, balance);
    if (*validate) return cmd_validate(campaign);
    if (*batch) return cmd_batch(sweep, out, jobs, threads, only, summary_only, reanalyze, slurm);
    if (*analyze) return cmd_analyze(snapshots, out);
    if (*info) return cmd_info(file);
    if (*convert) return cmd_convert(convert_in, convert_out, convert_radius);
  } catch (const InputError& e) {
    if (MpiSession::root()) std::fprintf(stderr, "granpack: error: %s\n", e.what());
    return 2;
  } catch (const InstabilityError& e) {
    if (MpiSession::root()) std::fprintf(stderr, "granpack: unstable: %s\n", e.what());
    return 3;
  } catch (const RunError& e) {
    if (MpiSession::root()) std::fprintf(stderr, "granpack: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    // Raised on this rank alone: on a run of several ranks the others could wait for it
    // forever, so the whole job ends here.
    std::fprintf(stderr, "granpack: error: %s\n", e.what());
    if (MpiSession::ranks() > 1) MPI_Abort(MPI_COMM_WORLD, 1);
    return 1;
  }
  return 1;
}

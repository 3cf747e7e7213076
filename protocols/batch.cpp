#include "protocols/batch.hpp"
#include "protocols/json_reader.hpp"
#include "protocols/campaign.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <map>

#include "analysis/analyze.hpp"
#include "analysis/study.hpp"
#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/snapshot.hpp"

namespace granpack {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

json read_json_or_null(const fs::path& p) {
  try {
    return fs::exists(p) ? read_json_file(p.string()) : json();
  } catch (const InputError&) {
    return json();  // a damaged file counts as absent: the case runs (resumes) again
  }
}

// The last measure phase of a case's campaign: its name and its analysis keys.
struct MeasureSpec {
  std::string name;
  json keys;
};
std::optional<MeasureSpec> last_measure(const json& campaign) {
  std::optional<MeasureSpec> out;
  if (campaign.contains("phases") && campaign["phases"].is_array())
    for (const auto& p : campaign["phases"])
      if (p.is_object() && p.value("type", "") == "measure") out = MeasureSpec{p.value("name", "final"), p};
  return out;
}

std::string status_of_exit(int code) {
  switch (code) {
    case 0:
      return "completed";
    case 4:
      return "relax_time_limit";
    case 2:
      return "invalid";
    case 3:
      return "unstable";
    default:
      return "failed";
  }
}

class BatchRun {
 public:
  BatchRun(const Sweep& s, const BatchOptions& o) : s_(s), o_(o), dir_(s.out_dir) {}

  int run() {
    prepare();
    std::deque<size_t> pending;
    for (size_t k = 0; k < s_.cases.size(); ++k) {
      if (o_.only_case && !is_selected(k)) continue;
      if (case_completed((dir_ / s_.cases[k].name).string(), &s_.cases[k].campaign)) {
        mark(k, "completed", std::nullopt, 0.0);
        continue;
      }
      pending.push_back(k);
    }
    if (o_.only_case && pending.empty() && !any_selected())
      throw InputError(s_.file + ": no case named or numbered \"" + *o_.only_case + "\" (there are " +
                       std::to_string(s_.cases.size()) + ")");
    const size_t to_run = pending.size();
    const size_t skipped = (o_.only_case ? 1 : s_.cases.size()) - to_run;
    std::fprintf(stderr, "batch %s: %zu cases, %zu already completed, %zu to run, %d at a time, %d thread(s) each\n",
                 s_.name.c_str(), o_.only_case ? size_t{1} : s_.cases.size(), skipped, pending.size(), o_.jobs,
                 o_.threads);
    std::map<pid_t, std::pair<size_t, Clock::time_point>> running;
    while (!pending.empty() || !running.empty()) {
      while (!pending.empty() && static_cast<int>(running.size()) < o_.jobs) {
        const size_t k = pending.front();
        pending.pop_front();
        const pid_t pid = spawn(k);
        running[pid] = {k, Clock::now()};
        mark(k, "running", std::nullopt, 0.0);
      }
      int wstatus = 0;
      const pid_t done = waitpid(-1, &wstatus, 0);
      if (done < 0) {
        if (errno == EINTR) continue;
        throw RunError(std::string("batch: waiting for the cases failed: ") + std::strerror(errno));
      }
      auto it = running.find(done);
      if (it == running.end()) continue;
      const auto [k, started] = it->second;
      running.erase(it);
      const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
      const int code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + WTERMSIG(wstatus);
      mark(k, WIFEXITED(wstatus) ? status_of_exit(code) : "killed", code, seconds);
      ++finished_;
      std::fprintf(stderr, "batch %s: [%zu/%zu] %s %s in %.0f s (exit %d)\n", s_.name.c_str(), finished_, to_run,
                   s_.cases[k].name.c_str(), status_[k]["status"].get<std::string>().c_str(), seconds, code);
    }
    std::vector<std::string> not_done;
    for (size_t k = 0; k < s_.cases.size(); ++k) {
      if (o_.only_case && !is_selected(k)) continue;
      const std::string st = status_[k].value("status", "");
      if (st != "completed" && st != "relax_time_limit") not_done.push_back(s_.cases[k].name + " (" + st + ")");
    }
    if (!o_.only_case) summarize_batch(s_, o_);
    if (!not_done.empty()) {
      std::string list;
      for (const auto& n : not_done) list += (list.empty() ? "" : ", ") + n;
      std::fprintf(stderr, "batch %s: %zu case(s) did not complete: %s; see %s/logs/; run the batch again to retry\n",
                   s_.name.c_str(), not_done.size(), list.c_str(), dir_.c_str());
      return 1;
    }
    std::fprintf(stderr, "batch %s: every case completed; summary in %s\n", s_.name.c_str(),
                 (dir_ / "summary.csv").c_str());
    return 0;
  }

 private:
  bool is_selected(size_t k) const {
    const std::string& sel = *o_.only_case;
    return sel == s_.cases[k].name || sel == std::to_string(k);
  }
  bool any_selected() const {
    for (size_t k = 0; k < s_.cases.size(); ++k)
      if (is_selected(k)) return true;
    return false;
  }

  void prepare() {
    fs::create_directories(dir_ / "cases");
    fs::create_directories(dir_ / "logs");
    const json previous = read_json_or_null(dir_ / "batch.json");
    for (const auto& c : s_.cases) {
      write_file_atomically((dir_ / "cases" / (c.name + ".json")).string(), c.campaign.dump(2) + "\n");
      json entry = {{"name", c.name},       {"group", c.group}, {"axes", c.axis_values}, {"status", "pending"},
                    {"exit_code", nullptr}, {"attempts", 0},    {"wall_seconds", 0.0}};
      if (previous.is_object() && previous.contains("cases") && previous["cases"].is_array())
        for (const auto& p : previous["cases"])
          if (string_or(p, "name", "") == c.name) {
            if (p.contains("attempts") && p["attempts"].is_number_integer()) entry["attempts"] = p["attempts"];
            if (p.contains("wall_seconds") && p["wall_seconds"].is_number()) entry["wall_seconds"] = p["wall_seconds"];
          }
      status_.push_back(entry);
    }
  }

  void mark(size_t k, const std::string& status, std::optional<int> code, double seconds) {
    auto& e = status_[k];
    e["status"] = status;
    if (code) e["exit_code"] = *code;
    if (status == "running") e["attempts"] = e["attempts"].get<int>() + 1;
    e["wall_seconds"] = e["wall_seconds"].get<double>() + seconds;
    // A job-array task (--case) owns its case's entry only: many of them share the folder.
    if (o_.only_case) {
      write_file_atomically((dir_ / "logs" / (s_.cases[k].name + ".status.json")).string(), e.dump(2) + "\n");
      return;
    }
    const json doc = {
        {"sweep", s_.name}, {"file", s_.file}, {"jobs", o_.jobs}, {"threads", o_.threads}, {"cases", status_}};
    write_file_atomically((dir_ / "batch.json").string(), doc.dump(2) + "\n");
  }

  pid_t spawn(size_t k) {
    const auto& c = s_.cases[k];
    const std::string campaign = (dir_ / "cases" / (c.name + ".json")).string();
    const std::string out = (dir_ / c.name).string();
    const std::string log = (dir_ / "logs" / (c.name + ".log")).string();
    const std::string threads = std::to_string(o_.threads);
    std::vector<std::string> args = {o_.executable, "run", campaign, "--out", out, "--threads", threads, "--resume"};
    const pid_t parent = getpid();
    const pid_t pid = fork();
    if (pid < 0) throw RunError(std::string("batch: cannot start a case: ") + std::strerror(errno));
    if (pid == 0) {
      // The case dies with the batch: a killed batch leaves no orphan writing into the folder.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != parent) _exit(127);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) {
        dup2(fd, STDOUT_FILENO);
        dup2(fd, STDERR_FILENO);
        close(fd);
      }
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(o_.executable.c_str(), argv.data());
      std::fprintf(stderr, "batch: cannot execute %s: %s\n", o_.executable.c_str(), std::strerror(errno));
      _exit(127);
    }
    return pid;
  }

  const Sweep& s_;
  const BatchOptions& o_;
  fs::path dir_;
  json status_ = json::array();
  size_t finished_ = 0;
};

}  // namespace

bool case_completed(const std::string& case_dir, const json* campaign) {
  const json summary = read_json_or_null(fs::path(case_dir) / "summary.json");
  if (!summary.is_object()) return false;
  const std::string st = string_or(summary, "status", "");
  if (st != "completed" && st != "relax_time_limit") return false;
  if (!campaign) return true;
  const json ran = read_json_or_null(fs::path(case_dir) / "campaign.json");
  if (!ran.is_object()) return false;
  if (same_campaign(ran, *campaign)) return true;
  // A campaign.json this version no longer reads (an older version filled keys it now
  // refuses) but of this case's name: that case, as an older version ran it.
  try {
    (void)parse_campaign(ran, "campaign.json");
    return false;  // read, and another campaign
  } catch (const std::exception&) {
    return string_or(ran, "name", "") == string_or(*campaign, "name", "");
  }
}

int run_batch(const Sweep& sweep, const BatchOptions& options) {
  if (options.jobs < 1 || options.threads < 1) throw InputError("batch: --jobs and --threads must be at least 1");
  return BatchRun(sweep, options).run();
}

void summarize_batch(const Sweep& sweep, const BatchOptions& options) {
  const fs::path dir(sweep.out_dir);
  std::vector<analysis::CaseResult> results;
  for (const auto& c : sweep.cases) {
    const fs::path case_dir = dir / c.name;
    if (!case_completed(case_dir.string(), &c.campaign)) continue;
    const auto measure = last_measure(c.campaign);
    if (!measure) continue;
    const fs::path report_dir = case_dir / "report" / measure->name;
    if (options.reanalyze) {
      const fs::path snap = case_dir / "snapshots" / (measure->name + ".h5");
      if (fs::exists(snap)) {
        analysis::Options ao;
        if (measure->keys.contains("bottom_exclusion"))
          ao.bottom_exclusion = measure->keys["bottom_exclusion"].get<double>();
        std::vector<Snapshot> snaps{read_snapshot(snap.string())};
        analysis::write_report(analysis::analyze(snaps, ao), snaps, report_dir.string(), options.plots);
      }
    }
    const json report = read_json_or_null(report_dir / "report.json");
    if (!report.is_object()) continue;
    const json summary = read_json_or_null(case_dir / "summary.json");
    double wall = 0.0;
    if (summary.is_object() && summary.contains("totals") && summary["totals"].contains("wall_seconds"))
      wall = summary["totals"]["wall_seconds"].get<double>();
    results.push_back({c.name, c.group, c.axis_values, report, wall});
  }
  const json study = analysis::summarize_study(results, sweep.axes);
  analysis::write_study_summary(study, results, dir.string(), options.plots);
}

std::string slurm_array_script(const Sweep& sweep, const std::string& sweep_path, const BatchOptions& options) {
  const std::string exe = fs::absolute(options.executable).string();
  const std::string file = fs::absolute(sweep_path).string();
  const std::string out = fs::absolute(sweep.out_dir).string();
  std::string s;
  s += "#!/bin/bash\n";
  s += "# granpack batch " + sweep.name + ": one array task per case (" + std::to_string(sweep.cases.size()) + ").\n";
  s += "# Submit: sbatch this file. Resubmitting after any interruption skips completed cases and\n";
  s += "# resumes the others from their checkpoints. When every task is done:\n";
  s += "#   " + exe + " batch " + file + " --out " + out + " --summary-only\n";
  s += "#SBATCH --job-name=" + sweep.name + "\n";
  s += "#SBATCH --array=0-" + std::to_string(sweep.cases.empty() ? 0 : sweep.cases.size() - 1) + "\n";
  s += "#SBATCH --cpus-per-task=" + std::to_string(options.threads) + "\n";
  s += "#SBATCH --output=" + out + "/logs/slurm-%A_%a.out\n";
  s += "set -euo pipefail\n";
  s += "mkdir -p " + out + "/logs\n";
  s += "exec " + exe + " batch " + file + " --out " + out + " --threads ${SLURM_CPUS_PER_TASK:-" +
       std::to_string(options.threads) + "} --case ${SLURM_ARRAY_TASK_ID}\n";
  return s;
}

}  // namespace granpack

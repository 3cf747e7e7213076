#pragma once
// Runs the real granpack executable in a child process (optionally killed after a delay).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace granpack::test {

struct Result {
  int status = -1;     // exit status, or -signal when killed
  std::string output;  // stdout and stderr together
};

// The whole text of a file ("" when it cannot be read).
inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs exe with args (exe empty: the granpack executable).
inline Result run_program(std::string exe, const std::vector<std::string>& args, int kill_after_ms = -1,
                          const std::function<bool()>& kill_when = {});

inline Result run_granpack(const std::vector<std::string>& args, int kill_after_ms = -1) {
  return run_program("", args, kill_after_ms);
}

// Killed (SIGKILL) as soon as kill_when() holds, polled every 2 ms: a moment chosen by
// what the run has written, not by the clock of a machine that may be loaded.
inline Result run_granpack_killed_when(const std::vector<std::string>& args, const std::function<bool()>& kill_when) {
  return run_program("", args, -1, kill_when);
}

inline Result run_program(std::string exe, const std::vector<std::string>& args, int kill_after_ms,
                          const std::function<bool()>& kill_when) {
  if (exe.empty()) exe = GRANPACK_EXE;
  const std::string log = "/tmp/granpack-test-" + std::to_string(::getpid()) + ".out";
  pid_t pid = ::fork();
  if (pid == 0) {
    int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> argv;
    argv.push_back(exe.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execvp(exe.c_str(), argv.data());
    ::_exit(127);
  }
  Result r;
  int st = 0;
  if (kill_when) {
    while (!kill_when()) {
      if (::waitpid(pid, &st, WNOHANG) == pid) goto done;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ::kill(pid, SIGKILL);
  } else if (kill_after_ms >= 0) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(kill_after_ms);
    while (std::chrono::steady_clock::now() < until) {
      if (::waitpid(pid, &st, WNOHANG) == pid) goto done;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ::kill(pid, SIGKILL);
  }
  ::waitpid(pid, &st, 0);
done:
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  r.output = ss.str();
  return r;
}

}  // namespace granpack::test

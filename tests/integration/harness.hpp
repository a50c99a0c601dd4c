#pragma once
// Multi-process test harness: starts real daemons on the test's own DDS domain, each with its
// log in the test's directory, and kills everything it started, by pid, when the test ends
// (and, through PR_SET_PDEATHSIG, if the test process itself dies).
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace lmt::testing {

namespace fs = std::filesystem;

inline fs::path bin(const std::string& name) { return fs::path(LMT_BIN_DIR) / name; }

inline std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/// A process's resident set (VmRSS) in MiB; -1 when it cannot be read.
inline double rss_mib(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return -1;
}

struct CommandResult {
  int status = -1;
  std::string out, err;
};

/// Runs a shell command line in `dir` (its stdout and stderr through files there).
/// lmt-drive's command line from its parts' (PLANT_ARGS -- AXIS_CONTROLLER_ARGS [-- MIRROR_...]):
/// Stack::start gives the first part --domain, each later part gets its own here.
inline std::vector<std::string> drive_line(const std::vector<std::vector<std::string>>& parts, int domain) {
  std::vector<std::string> a;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) a.insert(a.end(), {"--", "--domain", std::to_string(domain)});
    a.insert(a.end(), parts[i].begin(), parts[i].end());
  }
  return a;
}

inline CommandResult sh(const std::string& cmd, const fs::path& dir) {
  const fs::path out = dir / "sh.out", err = dir / "sh.err";
  const int rc = std::system((cmd + " > " + out.string() + " 2> " + err.string()).c_str());
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out), read_file(err)};
}

/// Forks and execs argv[0] (a path, or a name looked up in PATH) with its stdout and stderr
/// appended to `log`; the child dies with the test (PR_SET_PDEATHSIG). `in_child` runs in the
/// child before exec (e.g. setpgid, setenv).
inline pid_t spawn(const std::vector<std::string>& argv, const fs::path& log,
                   const std::function<void()>& in_child = {}) {
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    if (in_child) in_child();
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);
    std::FILE* f = std::fopen(log.c_str(), "a");
    if (f != nullptr) {
      ::dup2(::fileno(f), 1);
      ::dup2(::fileno(f), 2);
    }
    std::vector<char*> v;
    for (const auto& a : argv) v.push_back(const_cast<char*>(a.c_str()));
    v.push_back(nullptr);
    ::execvp(v[0], v.data());
    ::_exit(127);
  }
  return pid;
}

class Stack {
 public:
  /// `domain` must be unique among the tests that may run at the same time.
  explicit Stack(int domain, const std::string& name) : domain_(domain) {
    dir_ = fs::temp_directory_path() / ("lmt-it-" + name + "-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  ~Stack() {
    stop_all();
    if (!::testing::Test::HasFailure()) fs::remove_all(dir_);
    else std::fprintf(stderr, "logs kept in %s\n", dir_.c_str());
  }
  Stack(const Stack&) = delete;
  Stack& operator=(const Stack&) = delete;

  int domain() const { return domain_; }
  const fs::path& dir() const { return dir_; }

  /// Starts `program` with --domain and `args`; returns its pid. Output goes to <dir>/<label>.log.
  /// `prefix`: a command that execs the program in place (the pid stays the daemon's), e.g.
  /// {"ip", "netns", "exec", NS, "env", "CYCLONEDDS_URI=...", } to run it in a network namespace.
  pid_t start(const std::string& program, std::vector<std::string> args, const std::string& label = "",
              const std::vector<std::string>& prefix = {}) {
    const std::string tag = label.empty() ? program : label;
    const fs::path log = dir_ / (tag + ".log");
    std::vector<std::string> pre = prefix;
    deployed_scheduling(program, args, pre);
    args.insert(args.begin(), {"--domain", std::to_string(domain_)});
    std::vector<std::string> argv(pre.begin(), pre.end());
    argv.push_back(bin(program).string());
    argv.insert(argv.end(), args.begin(), args.end());
    const pid_t pid = spawn(argv, log);
    procs_[pid] = tag;
    return pid;
  }

  /// The realtime loop scheduled as deploy/stack.sh deploys it (the plant's step thread at
  /// SCHED_FIFO 80 with its memory locked, the controllers' processes at SCHED_FIFO 60, each
  /// loop daemon's Cyclone receive thread at SCHED_FIFO 70 by --rt-recv), where
  /// permitted (root) and where the test chose nothing itself: the drive's escalation (three
  /// watchdog trips in 60 s latch for an operator) judges the deployed system, not a controller
  /// that the test host's other work holds for 50 ms.
  static void deployed_scheduling(const std::string& program, std::vector<std::string>& args,
                                  std::vector<std::string>& prefix) {
    bool realtime = false, chosen = false;
    for (std::size_t i = 0; i < args.size(); ++i) {
      if (args[i] == "--mode" && i + 1 < args.size() && args[i + 1] == "realtime") realtime = true;
      if (args[i] == "--rt-priority") chosen = true;
    }
    for (const auto& p : prefix) chosen = chosen || p == "chrt" || p == "netns";
    if (!realtime || chosen || ::geteuid() != 0) return;
    const bool loop = program == "lmt-plant" || program == "lmt-axis-controller" ||
                      program == "lmt-mirror-controller" || program == "lmt-drive";
    if (!loop) return;
    if (program == "lmt-plant") args.insert(args.end(), {"--rt-priority", "80", "--mlock"});
    else prefix.insert(prefix.begin(), {"chrt", "-f", "60"});
    // Cyclone's receive thread (where the loop's listeners answer) at SCHED_FIFO 70, above the
    // controllers' other threads (discovery, security handshakes) and below the plant's step.
    // (lmt-drive's arguments are split among its parts: it keeps the process-wide chrt only.)
    if (program != "lmt-drive" && std::find(args.begin(), args.end(), "--rt-recv") == args.end())
      args.push_back("--rt-recv");
  }

  /// Waits until the log of `label` contains `needle`.
  bool wait_log(const std::string& label, const std::string& needle, double timeout_s = 20) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (read_file(dir_ / (label + ".log")).find(needle) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }
  std::string log(const std::string& label) const { return read_file(dir_ / (label + ".log")); }

  /// Runs lmtctl on this domain to completion.
  CommandResult lmtctl(const std::vector<std::string>& args) {
    std::ostringstream cmd;
    cmd << bin("lmtctl").string() << " --domain " << domain_;
    for (const auto& a : args) cmd << " '" << a << "'";
    const fs::path out = dir_ / "lmtctl.out", err = dir_ / "lmtctl.err";
    cmd << " > " << out.string() << " 2> " << err.string();
    const int rc = std::system(cmd.str().c_str());
    return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out), read_file(err)};
  }

  /// SIGKILL one process now (and reap it).
  void kill9(pid_t pid) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    procs_.erase(pid);
  }
  /// SIGTERM, wait up to 5 s, then SIGKILL; returns the exit status (or -1 if it had to be killed).
  int stop(pid_t pid) {
    ::kill(pid, SIGTERM);
    return wait_exit(pid, 5);
  }
  /// Waits up to `timeout_s` for `pid` to exit by itself, and reaps it; its exit status, or -1 when
  /// it was killed (by a signal, or by this at the timeout).
  int wait_exit(pid_t pid, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    int status = 0;
    while (std::chrono::steady_clock::now() < end) {
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        procs_.erase(pid);
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill9(pid);
    return -1;
  }
  void stop_all() {
    while (!procs_.empty()) stop(procs_.begin()->first);
  }
  bool running(pid_t pid) { return ::waitpid(pid, nullptr, WNOHANG) == 0; }

 private:
  int domain_;
  fs::path dir_;
  std::map<pid_t, std::string> procs_;
};

}  // namespace lmt::testing

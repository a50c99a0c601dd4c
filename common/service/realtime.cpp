#include "service/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

namespace lmt::service {

std::string apply_realtime(const RealtimeOptions& o, const std::string& thread_name) {
  std::vector<std::string> in_force;
  // A thread of its own gets the name (ps -L shows it); the main thread keeps the process's.
  if (gettid() != getpid()) pthread_setname_np(pthread_self(), thread_name.substr(0, 15).c_str());
  if (o.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      in_force.emplace_back("memory locked");
    } else {
      spdlog::warn("--mlock: mlockall failed ({}); carrying on with pageable memory (grant LimitMEMLOCK=infinity "
                   "or CAP_IPC_LOCK)",
                   std::strerror(errno));
    }
  }
  if (o.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(o.cpu, &set);
    if (const int rc = pthread_setaffinity_np(pthread_self(), sizeof set, &set); rc == 0)
      in_force.push_back("CPU " + std::to_string(o.cpu));
    else
      spdlog::warn("--rt-cpu {}: thread '{}' not pinned ({}); carrying on on any CPU", o.cpu, thread_name,
                   std::strerror(rc));
  }
  if (o.priority > 0) {
    sched_param p{};
    p.sched_priority = o.priority;
    if (const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p); rc == 0)
      in_force.push_back("SCHED_FIFO " + std::to_string(o.priority));
    else
      spdlog::warn("--rt-priority {}: thread '{}' not made SCHED_FIFO ({}); carrying on at normal scheduling "
                   "(grant LimitRTPRIO={} or CAP_SYS_NICE)",
                   o.priority, thread_name, std::strerror(rc), o.priority);
  }
  if (in_force.empty()) return "normal scheduling";
  std::string s;
  for (const auto& x : in_force) s += (s.empty() ? "" : ", ") + x;
  return s;
}

}  // namespace lmt::service

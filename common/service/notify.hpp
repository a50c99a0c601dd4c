#pragma once
// What a daemon tells its service manager (systemd, Type=notify; sd_notify(3) through libsystemd):
// READY=1 once it is ready, WATCHDOG=1 while its loop makes progress, STOPPING=1 on SIGTERM, and a
// STATUS= line with each. No transport of its own beyond the notification socket. Without
// NOTIFY_SOCKET (no systemd, a test, stack.sh) every call is a no-op; without WATCHDOG_USEC a
// loop's call is one branch.
//
// The loops only say that they went round (Part::alive: one relaxed atomic store, never a system
// call, so the plant calls it from its 1 kHz step thread). sd_notify's send blocks when the
// manager does not read (a datagram socket's queue is full), so WATCHDOG=1 goes from the
// notifier's own thread, at most every WATCHDOG_USEC / 2 (sd_watchdog_enabled(3)) and only when
// every part's loop went round since the last one: a hung loop stops the feed, and systemd
// restarts the unit after WatchdogSec.
//
// A process may run several daemons (lmt-drive: the plant and its controllers), each a Part:
// READY=1 goes once every expected part is ready (expect()), and one hung part stops the
// watchdog of the whole process.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>

#include "util/clock.hpp"

namespace lmt::service {

class Notifier {
 public:
  static constexpr int kMaxParts = 32;  ///< lmt-run: a fleet's components in one process

  /// Reads NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID now. `parent_watchdog`: also take a
  /// watchdog that systemd gave this process's parent (WATCHDOG_PID = the parent's pid: the INDI
  /// driver, which indiserver, the unit's main process, runs; its unit has NotifyAccess=all).
  /// `feed_thread`: a thread calls tick() (the process's notifier); without it the caller does
  /// (the unit tests, at the instants they choose).
  explicit Notifier(bool parent_watchdog = false, bool feed_thread = false);
  ~Notifier();
  Notifier(const Notifier&) = delete;
  Notifier& operator=(const Notifier&) = delete;

  /// The process's own, made at first use (ShutdownSignal makes it first, before any other
  /// thread, so that its thread has SIGTERM blocked too), with its feeding thread.
  static Notifier& process(bool parent_watchdog = false);

  /// NOTIFY_SOCKET is set: there is someone to tell.
  bool enabled() const { return enabled_; }
  /// The least time between two WATCHDOG=1: WATCHDOG_USEC / 2, in ns; 0 without a watchdog.
  std::int64_t watchdog_period_ns() const { return period_ns_; }
  /// How many parts must be ready before READY=1 (default 1; lmt-drive: one per daemon it runs).
  void expect(int parts);
  /// STOPPING=1 with STATUS=`why` (the signal thread, on SIGTERM / SIGINT). Once.
  void stopping(std::string_view why);
  /// WATCHDOG=1 when a period passed since the last one (monotonic `now_ns`) and every part went
  /// round since then; true when it sent it.
  bool tick(std::int64_t now_ns);
  /// Messages the socket took.
  std::uint64_t sent() const { return sent_.load(); }

  /// One daemon of the process; its calls are safe from any thread.
  class Part {
   public:
    explicit Part(std::string name, Notifier& n = Notifier::process());
    Part(const Part&) = delete;
    Part& operator=(const Part&) = delete;
    /// STATUS=<name> ready[: detail]; READY=1 with it once every expected part is ready. Once.
    void ready(std::string_view detail = {});
    /// One round of this part's loop, at monotonic `now_ns`.
    void alive(std::int64_t now_ns = Clock::monotonic_ns()) {
      if (n_.period_ns_ != 0 && slot_ >= 0) n_.seen_ns_[slot_].store(now_ns, std::memory_order_relaxed);
    }

   private:
    Notifier& n_;
    const std::string name_;
    const int slot_;          ///< -1: more than kMaxParts (said once, then ignored)
    bool was_ready_ = false;  ///< guarded by the notifier's mutex
  };

 private:
  int add_part(const std::string& name);
  bool send(const std::string& message);

  bool enabled_ = false;
  std::int64_t period_ns_ = 0;
  std::mutex mutex_;  ///< guards everything below but the atomics
  int expected_ = 1;
  int parts_ = 0;
  int ready_ = 0;
  bool ready_sent_ = false;
  bool stopping_sent_ = false;
  std::string names_;  ///< the ready parts, for STATUS=
  std::atomic<std::int64_t> seen_ns_[kMaxParts] = {};  ///< each part's last round
  std::int64_t last_sent_ns_ = 0;
  std::atomic<std::uint64_t> sent_{0};
  bool quit_ = false;
  std::condition_variable wake_;
  std::thread thread_;  ///< last: started once everything above is set
};

}  // namespace lmt::service

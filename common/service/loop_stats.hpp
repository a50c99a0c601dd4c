#pragma once
// What a realtime loop measures about itself, recorded on its own thread without allocation,
// locks, logging or I/O, and read by a background thread that does the slow parts: percentiles
// over the last 10 s (published back to the loop through atomics), the cumulative histograms in
// a JSON file (--stats-file) once a second, and any other periodic job the daemon hands it (e.g.
// the plant's state file). tests/bench/bench_loop reads the file: two snapshots' difference is
// the histogram of the interval between them.
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "util/config.hpp"
#include "util/histogram.hpp"

namespace lmt::service {

class LoopStats {
 public:
  /// The loop's thread only.
  void record_latency_ns(std::int64_t ns) { latency_.record_ns(ns); }
  /// How late the loop's thread woke after the instant it slept until (as cyclictest measures).
  void record_wakeup_ns(std::int64_t ns) { wakeup_.record_ns(ns); }
  /// How late a period's work started against its schedule (the period jitter; when the loop
  /// runs behind, without a sleep).
  void record_start_lateness_ns(std::int64_t ns) { start_lateness_.record_ns(ns); }
  /// Per-hop latency: 0 = state published -> command written (the controller's side), 1 =
  /// command written -> taken by the loop (the way back and the loop's wake-up).
  void record_hop_ns(int hop, std::int64_t ns) { hops_[hop & 1].record_ns(ns); }
  void add_step() { bump(steps_); }
  void add_miss() { bump(misses_); }
  /// A period whose work started a whole period (or more) late; integrated all the same.
  void add_overrun() { bump(overruns_); }

  std::uint64_t steps() const { return steps_.load(std::memory_order_relaxed); }
  std::uint64_t misses() const { return misses_.load(std::memory_order_relaxed); }
  std::uint64_t overruns() const { return overruns_.load(std::memory_order_relaxed); }

  /// Latency percentiles over the last ~10 s, as computed by the background thread.
  struct Window {
    double p50 = 0, p99 = 0, p999 = 0, max = 0;  ///< us
  };
  Window latency_window() const {
    return {w_p50_.load(std::memory_order_relaxed), w_p99_.load(std::memory_order_relaxed),
            w_p999_.load(std::memory_order_relaxed), w_max_.load(std::memory_order_relaxed)};
  }

  const LatencyHistogram& latency() const { return latency_; }
  const LatencyHistogram& wakeup() const { return wakeup_; }

  /// Once a second (background thread): the windowed percentiles.
  void update_window();
  /// The cumulative figures (background thread).
  Json to_json(std::int64_t sim_t_ns) const;

 private:
  static void bump(std::atomic<std::uint64_t>& a) {
    a.store(a.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  LatencyHistogram latency_, wakeup_, start_lateness_;
  std::array<LatencyHistogram, 2> hops_;
  std::atomic<std::uint64_t> steps_{0}, misses_{0}, overruns_{0};
  std::atomic<double> w_p50_{0}, w_p99_{0}, w_p999_{0}, w_max_{0};
  std::deque<LatencyHistogram::Snapshot> ring_;  ///< background thread only
};

/// A background thread that runs jobs at their periods (never on the loop's thread): each job
/// is a function; a job's exception is logged and the thread carries on.
class Background {
 public:
  Background() = default;
  ~Background() { stop(); }
  Background(const Background&) = delete;
  Background& operator=(const Background&) = delete;
  void every(std::chrono::milliseconds period, std::function<void()> job);
  void start();
  /// Runs every job once more (e.g. the last state-file write), then ends the thread.
  void stop();

 private:
  struct Job {
    std::chrono::milliseconds period;
    std::function<void()> f;
    std::chrono::steady_clock::time_point next;
  };
  std::vector<Job> jobs_;
  std::mutex m_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread t_;
};

}  // namespace lmt::service

#include "service/loop_stats.hpp"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "util/clock.hpp"

namespace lmt::service {

namespace {
constexpr std::size_t kWindowSnapshots = 11;  // one a second: the last 10 s

nlohmann::json histogram_json(const LatencyHistogram::Snapshot& s) {
  nlohmann::json buckets = nlohmann::json::array();
  for (int b = 0; b < LatencyHistogram::kBuckets; ++b)
    if (s.counts[static_cast<std::size_t>(b)] > 0)
      buckets.push_back({LatencyHistogram::lower_us(b), s.counts[static_cast<std::size_t>(b)]});
  return {{"total", s.total}, {"max_ns", s.max_ns}, {"p50_us", s.percentile_us(0.5)},
          {"p99_us", s.percentile_us(0.99)}, {"p999_us", s.percentile_us(0.999)},
          {"buckets_lower_us_count", std::move(buckets)}};
}
}  // namespace

void LoopStats::update_window() {
  ring_.push_back(latency_.snapshot());
  while (ring_.size() > kWindowSnapshots) ring_.pop_front();
  const auto w = ring_.size() > 1 ? ring_.back().since(ring_.front()) : ring_.back();
  w_p50_.store(w.percentile_us(0.5), std::memory_order_relaxed);
  w_p99_.store(w.percentile_us(0.99), std::memory_order_relaxed);
  w_p999_.store(w.percentile_us(0.999), std::memory_order_relaxed);
  w_max_.store(w.max_bucket_us(), std::memory_order_relaxed);
}

Json LoopStats::to_json(std::int64_t sim_t_ns) const {
  return Json{
      {"_doc", "the loop's cumulative counters and histograms (LoopStats, common/service/loop_stats.hpp); "
               "buckets: [lower edge us, count], a bucket ends where the next one starts (1 us below 128 us, "
               "64 per octave above)"},
      {"mono_ns", Clock::monotonic_ns()},
      {"sim_t_ns", sim_t_ns},
      {"steps", steps()},
      {"deadline_misses", misses()},
      {"overruns", overruns()},
      {"latency", histogram_json(latency_.snapshot())},
      {"wakeup", histogram_json(wakeup_.snapshot())},
      {"start_lateness", histogram_json(start_lateness_.snapshot())},
      {"hop_state_to_command_write", histogram_json(hops_[0].snapshot())},
      {"hop_command_write_to_take", histogram_json(hops_[1].snapshot())}};
}

void Background::every(std::chrono::milliseconds period, std::function<void()> job) {
  jobs_.push_back({period, std::move(job), std::chrono::steady_clock::now() + period});
}

void Background::start() {
  if (jobs_.empty() || t_.joinable()) return;
  t_ = std::thread([this] {
    auto run = [](Job& j) {
      try {
        j.f();
      } catch (const std::exception& e) {
        spdlog::error("background job: {}", e.what());
      }
    };
    std::unique_lock<std::mutex> lock(m_);
    while (!stop_) {
      auto next = jobs_.front().next;
      for (const auto& j : jobs_) next = std::min(next, j.next);
      cv_.wait_until(lock, next, [this] { return stop_; });
      if (stop_) break;
      const auto now = std::chrono::steady_clock::now();
      lock.unlock();
      for (auto& j : jobs_)
        if (now >= j.next) {
          run(j);
          j.next += j.period;
          if (j.next < now) j.next = now + j.period;
        }
      lock.lock();
    }
    lock.unlock();
    for (auto& j : jobs_) run(j);
  });
}

void Background::stop() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (t_.joinable()) t_.join();
}

}  // namespace lmt::service

#include "web/monitor.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "dds/security.hpp"
#include "util/clock.hpp"
#include "util/time.hpp"

namespace lmt::web {

namespace {
constexpr std::size_t kEventsKept = 500;
constexpr std::int64_t kStatusPeriodNs = 100'000'000;  // 10 Hz

}  // namespace

OJson ack_json(const AckRecord& a) {
  return OJson{{"state", client::ack_name(a.ack.state)},
               {"owner", a.ack.owner},
               {"operator", a.ack.operator_name},
               {"reason", a.ack.reason},
               {"expected_duration_s", a.ack.expected_duration_s},
               {"utc", a.t_ns > 0 ? format_utc_iso8601(a.t_ns, 3) : ""}};
}

namespace {
client::MountRemote::Config remote_config(int domain) {
  client::MountRemote::Config c;
  c.domain = domain;  // every mount
  c.events = true;
  c.commands = true;
  c.id_prefix = "web-";
  return c;
}
}  // namespace

Monitor::Monitor(int domain, Hub& hub) : domain_(domain), hub_(hub), remote_(remote_config(domain)) {}

Monitor::~Monitor() = default;

void Monitor::stop() { remote_.stop(); }

void Monitor::take_all() {
  std::vector<std::string> frames;
  {
    std::lock_guard l(mutex_);
    client::MountRemote::Arrivals in = remote_.poll();
    for (const bus::MirrorStatus& m : in.mirrors) {
      OJson j = OJson{{"mount", m.mount_id}};
      j["mirror"] = {{"state", client::mirror_state_name(m.state)}, {"omega_rad_s", m.omega},
                     {"focal_error_um", m.focal_error_um},         {"depth_of_focus_um", m.dof_um},
                     {"ready", m.ready},
                     {"eta_s", m.eta_s >= 0 ? OJson(std::round(m.eta_s * 10) / 10) : OJson(nullptr)}};
      frames.push_back(sse_frame("mirror", j.dump()));
    }
    for (const std::string& why : in.refused)  // not shown (issue 22); logged at the first, then every 1000th
      if (forged_events_++ % 1000 == 0) spdlog::warn("an Event not shown ({} so far): {}", forged_events_, why);
    for (const bus::Event& e : in.events) {
      OJson j = client::event_json(e);
      events_.emplace_back(e.mount_id, j);
      if (events_.size() > kEventsKept) events_.pop_front();
      j["mount"] = e.mount_id;
      frames.push_back(sse_frame("event", j.dump()));
    }
    for (const auto& [a, final] : in.answers) {
      if (auto p = pending_.find(a.command_id); p != pending_.end()) {
        CommandResult& c = p->second;
        c.acks.push_back(AckRecord{a, a.t_ns});
        if (final && !c.final_state) c.final_state = a.state;
      }
    }
    for (const bus::CommandAck& a : in.acks) {
      OJson j = ack_json(AckRecord{a, a.t_ns});
      j["mount"] = a.mount_id;
      j["command_id"] = a.command_id;
      frames.push_back(sse_frame("ack", j.dump()));
    }
    if (!in.answers.empty()) ack_cv_.notify_all();
  }
  for (auto& f : frames) hub_.publish(std::move(f));
}

void Monitor::publish_status() {
  std::vector<std::string> frames;
  {
    std::lock_guard l(mutex_);
    for (const auto& [id, m] : remote_.mounts()) {
      OJson j = {{"mount", id}, {"status", client::status_json(remote_.snapshot(*m), id)}};
      if (m->axis) j["tau_nm"] = {m->axis->tau[0], m->axis->tau[1]};
      if (m->plan) j["plan"] = client::plan_json(*m->plan, static_cast<double>(Clock::monotonic_ns() - m->plan_rx_ns) / 1e9);
      frames.push_back(sse_frame("status", j.dump()));
    }
  }
  for (auto& f : frames) hub_.publish(std::move(f));
}

void Monitor::run(service::Notifier::Part* notify) {
  std::int64_t next = Clock::monotonic_ns();
  while (!remote_.stopped()) {
    if (notify != nullptr) notify->alive();
    remote_.wait(next, std::chrono::nanoseconds(std::max<std::int64_t>(0, next - Clock::monotonic_ns())));
    take_all();
    if (Clock::monotonic_ns() >= next) {
      publish_status();
      next += kStatusPeriodNs;
      if (next < Clock::monotonic_ns()) next = Clock::monotonic_ns() + kStatusPeriodNs;  // fell behind: no burst
    }
  }
}

std::optional<OJson> Monitor::status(const std::string& mount) const {
  std::lock_guard l(mutex_);
  const client::MountSeen* m = remote_.mount(mount);
  if (m == nullptr || !m->status) return std::nullopt;
  return client::status_json(remote_.snapshot(*m), mount);
}

std::optional<OJson> Monitor::plan(const std::string& mount) const {
  std::lock_guard l(mutex_);
  const client::MountSeen* m = remote_.mount(mount);
  if (m == nullptr || !m->plan) return std::nullopt;
  return client::plan_json(*m->plan, static_cast<double>(Clock::monotonic_ns() - m->plan_rx_ns) / 1e9);
}

std::vector<std::string> Monitor::mounts() const {
  std::lock_guard l(mutex_);
  std::vector<std::string> out;
  for (const auto& [id, m] : remote_.mounts()) out.push_back(id);
  return out;
}

OJson Monitor::events(const std::string& mount) const {
  std::lock_guard l(mutex_);
  OJson out = OJson::array();
  for (const auto& [id, e] : events_)
    if (id == mount) out.push_back(e);
  return out;
}

TimeNs Monitor::mount_time(const std::string& mount) const {
  std::lock_guard l(mutex_);
  const client::MountSeen* m = remote_.mount(mount);
  return m == nullptr || !m->status ? 0 : m->status->t_ns;
}

std::string Monitor::mount_target(const std::string& mount) const {
  std::lock_guard l(mutex_);
  const client::MountSeen* m = remote_.mount(mount);
  return m == nullptr || !m->status ? std::string() : m->status->target;
}

CommandResult Monitor::send(const CommandRequest& r, const std::string& operator_name, double timeout_s,
                            double max_wait_s) {
  std::string id;
  {
    std::lock_guard l(mutex_);
    if (remote_.command_readers() == 0)
      throw ApiError(503, "name",
                     "no owner for '" + r.name + "' on domain " + std::to_string(domain_) +
                         " (no OperatorCommand reader; is " + client::owner_hint(r.name) + " running?)");
    client::Plan plan;
    plan.command = r.name;
    plan.args = r.args;
    id = remote_.send(plan, r.mount, {}, operator_name).command_id;
    pending_[id] = CommandResult{id, {}, std::nullopt};
  }
  spdlog::info("sent {} {} {} to mount '{}'", r.name, id, r.args.dump(), r.mount);

  const std::int64_t start = Clock::monotonic_ns();
  const std::int64_t cap = start + seconds_to_ns(max_wait_s);
  std::int64_t deadline = std::min(cap, start + seconds_to_ns(timeout_s));
  std::unique_lock l(mutex_);
  auto& p = pending_[id];
  std::size_t seen = 0;
  while (!p.final_state) {
    for (; seen < p.acks.size(); ++seen) {
      const double d = p.acks[seen].ack.expected_duration_s;
      if (d > 0 && std::isfinite(d))
        deadline = std::min(cap, std::max(deadline, Clock::monotonic_ns() + seconds_to_ns(d + timeout_s)));
    }
    const std::int64_t now = Clock::monotonic_ns();
    if (now >= deadline) break;
    ack_cv_.wait_for(l, std::chrono::nanoseconds(std::min<std::int64_t>(deadline - now, 200'000'000)));
  }
  CommandResult out = std::move(p);
  pending_.erase(id);
  if (!out.final_state) remote_.forget(id);  // no final ack in time: no longer waited for
  return out;
}

}  // namespace lmt::web

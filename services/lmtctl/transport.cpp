#include "transport.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <optional>
#include <string>
#include <utility>

#include "client/format.hpp"
#include "client/mount_remote.hpp"
#include "client/night_plan.hpp"
#include "client/pointing_obs.hpp"
#include "client/samples.hpp"
#include "dds/security.hpp"
#include "service/events.hpp"
#include "util/bounded_table.hpp"
#include "util/clock.hpp"
#include "util/log.hpp"
#include "util/time.hpp"

namespace lmt::lmtctl {

using client::kExitInterrupted;
using client::kExitNothing;
using client::kExitOk;
using client::kExitUsage;
using client::Options;
using client::Plan;

namespace {

constexpr std::int64_t kMs = 1'000'000;

std::string num(double x) { return format_number(x); }
void out(const std::string& s) {
  std::fputs(s.c_str(), stdout);
  std::fflush(stdout);
}
void err(const std::string& s) { std::fputs(s.c_str(), stderr); }

// DDS context: the mount's remote (client::MountRemote) and the stop guard the signal thread
// triggers.

std::atomic<dds_entity_t> g_stop_guard{0};  // what the signal thread triggers (0: nothing yet / gone)

client::MountRemote::Config remote_config(const Options& o, const Plan& plan) {
  client::MountRemote::Config c;
  c.domain = o.domain;
  c.operator_name = o.operator_name;
  if (!(plan.command == "status" && plan.all)) c.mount_id = o.mount_id;
  c.status = plan.command == "status" || plan.command == "wait" || plan.command == "pointing-add" ||
             plan.command == "night-plan";
  c.plan_writer = plan.command == "night-plan";
  c.events = plan.command == "events";
  c.marks = plan.command == "events";
  c.commands = plan.command != "status" && plan.command != "wait" && plan.command != "events" &&
               plan.command != "pointing-add";
  return c;
}

struct Context {
  Context(const Options& o, const Plan& plan, service::ShutdownSignal& s)
      : opts(o), shutdown(s), remote(remote_config(o, plan)) {
    g_stop_guard = remote.stop_handle();
    if (shutdown.stop_requested()) remote.stop();  // a signal came before the guard existed
  }
  ~Context() { g_stop_guard = 0; }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  bool stopped() const { return shutdown.stop_requested(); }
  std::int64_t timeout_ns() const { return seconds_to_ns(opts.timeout_s); }
  std::string domain_text() const { return "domain " + std::to_string(opts.domain); }

  const Options& opts;
  service::ShutdownSignal& shutdown;
  client::MountRemote remote;
};

// ------------------------------------------------------------------------------------------------
// Status: the mount's ControllerStatus, latest AxisState and SimClock; with `all`, those of every
// mount seen on the domain.

class StatusMonitor {
 public:
  explicit StatusMonitor(Context& ctx, bool all = false) : all_(all), ctx_(ctx), r_(ctx.remote) {}

  /// Takes everything that arrived; returns how many new ControllerStatus samples of the mount
  /// (with `all`: of every mount).
  std::size_t poll() { return r_.poll().status; }

  /// Waits for the first ControllerStatus until `deadline`; then gives the plant's AxisState and
  /// SimClock up to 1 s more (never past the deadline). False: no status (or interrupted).
  bool wait_first(std::int64_t deadline) {
    poll();
    while (!any_status() && !ctx_.stopped() && Clock::monotonic_ns() < deadline) {
      r_.wait(deadline, std::chrono::milliseconds(100));
      poll();
    }
    if (!any_status()) return false;
    // With `all`, the whole second: the other mounts' participants are discovered meanwhile, and
    // their transient-local status arrives with them.
    // A recorder's health (transient-local) comes with its participant's discovery, as the
    // status does: up to 0.5 s more for it, so that a status without one means none is heard.
    const std::int64_t extra = std::min(deadline, Clock::monotonic_ns() + 1000 * kMs);
    const std::int64_t recorder_until = std::min(extra, Clock::monotonic_ns() + 500 * kMs);
    // The mirror's status (transient-local) also comes with its own participant's discovery, which
    // may follow the controller's: the same 0.5 s for it, and while a MirrorStatus writer is matched
    // the whole second (it missed 5 of 20 prints when only the controller's status was waited for).
    // The ephemeris's SkyReadout likewise.
    const auto waiting = [&] {
      const bool early = Clock::monotonic_ns() < recorder_until;
      const client::MountSeen& me = r_.me();
      return all_ || !me.axis || !me.clock || (r_.recorders().empty() && early) ||
             (!me.mirror && (early || r_.mirror_matched())) || (!me.sky && (early || r_.sky_matched()));
    };
    while (waiting() && !ctx_.stopped() && Clock::monotonic_ns() < extra) {
      r_.wait(extra, std::chrono::milliseconds(10));
      poll();
    }
    return true;
  }

  /// Sleeps until `deadline` (monotonic ns) or a signal, taking what arrives.
  void sleep_until(std::int64_t deadline) {
    while (!ctx_.stopped() && Clock::monotonic_ns() < deadline) {
      r_.wait(deadline, std::chrono::milliseconds(200));
      poll();
    }
  }
  /// Waits for new ControllerStatus samples (at most `max`, never past `deadline`).
  void wait_status(std::int64_t deadline, std::chrono::nanoseconds max) {
    r_.wait(deadline, max);
    poll();
  }

  /// What one status print shows, as of now.
  client::Snapshot snapshot() const { return r_.snapshot(r_.me()); }

  /// status --all: every mount with a ControllerStatus, in mount-id order.
  client::Fleet fleet() const {
    client::Fleet f;
    for (const auto& [id, seen] : r_.mounts()) f.emplace_back(id, r_.snapshot(*seen));
    return f;
  }

  /// The addressed mount (--mount-id), and, with `all`, whether any mount has a status yet.
  const client::MountSeen& me() const { return r_.me(); }
  bool any_status() const { return !r_.mounts().empty(); }

 private:
  bool all_;
  Context& ctx_;
  client::MountRemote& r_;
};

int run_status(Context& ctx, bool watch, bool all) {
  StatusMonitor m(ctx, all);
  if (!m.wait_first(Clock::monotonic_ns() + ctx.timeout_ns())) {
    if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
    err(client::no_status_message(ctx.opts, all));
    return kExitNothing;
  }
  if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
  const auto print = [&] {
    out(all ? client::fleet_print(m.fleet(), ctx.opts.json) : client::status_print(m.snapshot(), ctx.opts));
  };
  print();
  if (!watch) return kExitOk;
  std::int64_t next = Clock::monotonic_ns();
  for (;;) {
    next += 1000 * kMs;
    m.sleep_until(next);
    if (ctx.stopped()) return kExitOk;
    if (!ctx.opts.json) out("\n");
    print();
  }
}

/// pointing add: one observation from the mount's SkyReadout, appended to --out.
int run_pointing_add(Context& ctx, const Plan& plan) {
  StatusMonitor m(ctx);
  if (!m.wait_first(Clock::monotonic_ns() + ctx.timeout_ns())) {
    if (ctx.stopped()) return kExitInterrupted;
    err(client::no_status_message(ctx.opts));
    return kExitNothing;
  }
  const std::string path = plan.args.at("out").get<std::string>();
  try {
    const client::Snapshot s = m.snapshot();
    const astro::PointingObservation o = client::pointing_observation(s, plan.args.at("sigma_arcsec").get<double>());
    const std::size_t n = client::append_observation(path, o);
    const double d_az = std::remainder(o.sky.az_rad - o.axis.az_rad, 2 * std::numbers::pi) * std::cos(o.sky.el_rad);
    out(fmt::format("pointing add: observation {} of {} written to {}: sky az {:.5f} alt {:.5f} deg, axis az {:.5f} "
                    "alt {:.5f} deg (sky - axis: {:.2f}\" in az cos alt, {:.2f}\" in alt)\n",
                    n, s.sky->target, path, o.sky.az_rad * 180 / std::numbers::pi, o.sky.el_rad * 180 / std::numbers::pi,
                    o.axis.az_rad * 180 / std::numbers::pi, o.axis.el_rad * 180 / std::numbers::pi,
                    d_az * astro::kArcsecPerRad, (o.sky.el_rad - o.axis.el_rad) * astro::kArcsecPerRad));
    return kExitOk;
  } catch (const ConfigError& e) {
    err(std::string("lmtctl: ") + e.what() + "\n");
    return kExitUsage;  // refused: nothing written
  }
}

/// wait on-target. The first sample may be the controller's last one from before a command just
/// sent (transient-local history): its on_target counts once a newer sample confirms it or after
/// 0.5 s without one.
int run_wait_on_target(Context& ctx) {
  StatusMonitor m(ctx);
  const std::int64_t start = Clock::monotonic_ns();
  std::int64_t deadline = start + ctx.timeout_ns();
  if (!m.wait_first(deadline)) {
    if (ctx.stopped()) return kExitInterrupted;
    err(client::no_status_message(ctx.opts));
    return kExitNothing;
  }
  const std::int64_t confirm_ns = std::min<std::int64_t>(500 * kMs, ctx.timeout_ns() / 2);
  for (;;) {
    if (ctx.stopped()) return kExitInterrupted;
    const auto now = Clock::monotonic_ns();
    const client::MountSeen& me = m.me();
    // Without --timeout: until the announced ETA of the motion under way plus a margin.
    deadline = seconds_to_ns(client::wait_deadline_s(*me.status, ctx.opts, static_cast<double>(start) * 1e-9,
                                                     static_cast<double>(now) * 1e-9,
                                                     static_cast<double>(deadline) * 1e-9));
    if (me.status->on_target && (me.status_count >= 2 || now - me.first_status_rx_ns >= confirm_ns)) {
      out(ctx.opts.json ? client::status_json(m.snapshot(), ctx.opts.mount_id).dump() + "\n"
                        : client::on_target_text(*me.status, ctx.opts.mount_id));
      return kExitOk;
    }
    if (now >= deadline) {
      err(client::not_on_target_message(*me.status, ctx.opts, static_cast<double>(now - start) * 1e-9));
      return kExitNothing;
    }
    m.wait_status(deadline, std::chrono::milliseconds(50));
  }
}

// ------------------------------------------------------------------------------------------------
// Events

/// Prints the mount's events. First the history, received within 1 s (it arrives with discovery;
/// --timeout if shorter): every daemon's last 100 Events (transient-local) merged with its
/// EventMarks, the first and the latest of each code, in time order, each Event once. Then, with
/// --watch, each new Event as it comes, until stopped.
int run_events(Context& ctx, bool watch) {
  client::MountRemote& r = ctx.remote;
  const double window_s = std::min(1.0, ctx.opts.timeout_s);
  const std::int64_t until = Clock::monotonic_ns() + seconds_to_ns(window_s);
  std::vector<bus::Event> history;
  BoundedTable<std::size_t> marks_of(client::kMaxWriters);  ///< EventMark writer GUID -> marks kept
  std::size_t marks_kept = 0, marks_dropped = 0;
  bool in_window = true;
  std::size_t n = 0;
  // Under DDS Security, an Event whose source is not its writer's identity's daemon is not
  // shown (issue 22); each distinct refusal is said once on stderr (at most 16).
  std::map<std::string, std::size_t> refused;
  for (;;) {
    client::MountRemote::Arrivals in = r.poll();
    for (auto& why : in.refused) {
      if (auto it = refused.find(why); it != refused.end()) {
        ++it->second;
      } else if (refused.size() < 16) {
        err("lmtctl: an Event not shown: " + why + "\n");
        refused.emplace(std::move(why), 1);
      }
    }
    for (auto& e : in.events) {
      if (in_window) {
        history.push_back(std::move(e));
        continue;
      }
      ++n;
      out(client::event_line(e, ctx.opts.json));
    }
    if (in_window) {
      // Bounded: each writer's marks up to the two per code a daemon writes for its kMaxCodes
      // codes, and at most kMaxMarks in all; the rest is counted and said (a flood of codes).
      for (auto& m : in.marks) {
        std::size_t& of_writer = marks_of.touch(r.writer_guid(m.writer));
        if (of_writer >= 2 * service::EventMarks::kMaxCodes || marks_kept >= client::kMaxMarks) {
          ++marks_dropped;
          continue;
        }
        ++of_writer;
        ++marks_kept;
        history.push_back(std::move(m.event));
      }
      if (Clock::monotonic_ns() >= until) {
        in_window = false;
        for (const auto& e : client::event_history(std::move(history))) {
          ++n;
          out(client::event_line(e, ctx.opts.json));
        }
        if (marks_dropped > 0)
          err(fmt::format("lmtctl events: {} EventMarks not shown: more than {} from one writer or {} in all "
                          "(a daemon marks at most {} codes; a flood of codes?)\n",
                          marks_dropped, 2 * service::EventMarks::kMaxCodes, client::kMaxMarks,
                          service::EventMarks::kMaxCodes));
        if (!watch) break;
      }
    }
    if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
    r.wait(in_window ? until : Clock::monotonic_ns() + seconds_to_ns(1), std::chrono::milliseconds(200));
  }
  if (n == 0 && !ctx.opts.json) out(client::no_events_text(ctx.opts));
  return kExitOk;
}

// ------------------------------------------------------------------------------------------------
// Commands

/// Waits until the owner of `name` reads our commands (kExitOk), else says why and returns the
/// exit status.
int match_owner(Context& ctx, const std::string& name) {
  const Options& o = ctx.opts;
  client::MountRemote& r = ctx.remote;
  if (r.command_refusal()) {
    std::fprintf(stderr, "lmtctl: '%s' not permitted: %s\n", name.c_str(), r.command_refusal()->c_str());
    return kExitUsage;
  }
  // 1. Someone listens: our writer matched an OperatorCommand reader. (The remote's stop guard
  //    wakes the waits; nothing else is attached that polling would not take.)
  const std::int64_t match_deadline = Clock::monotonic_ns() + ctx.timeout_ns();
  const auto pause = [&](std::int64_t deadline) {
    r.wait(deadline, std::chrono::milliseconds(5));
    r.poll();
  };
  while (r.command_readers() == 0 && !ctx.stopped() && Clock::monotonic_ns() < match_deadline) pause(match_deadline);
  if (ctx.stopped()) return kExitInterrupted;
  if (r.command_readers() == 0) {
    std::fprintf(stderr, "lmtctl: no owner for '%s' on %s (no OperatorCommand reader within %s s; is %s running?)\n",
                 name.c_str(), ctx.domain_text().c_str(), num(o.timeout_s).c_str(), client::owner_hint(name).c_str());
    return kExitNothing;
  }
  // 2. Every daemon reads OperatorCommand, and the first one matched need not be the owner. The
  //    command and its acks are volatile: a command written before the owner's reader matched
  //    never reaches it. Discovery of the other daemons follows within milliseconds, so wait until
  //    the matches (writer and ack reader) have not changed for kSettleNs, at most kSettleMaxNs.
  //    Secured (DDS Security), each daemon matches only after its own handshake and key exchange,
  //    hundreds of ms apart on a loaded machine, so quiet time says little. But a secured peer's
  //    GUID names its identity (dds::identity_of_guid): wait for the owner's own reader and
  //    acknowledgement writer instead.
  if (dds::security_identity()) {
    const auto owners = client::owner_identities(name);
    const auto matched = [&] {
      for (const auto& owner : owners)
        if (r.owner_matched(owner)) return true;
      return false;
    };
    while (!matched() && !ctx.stopped() && Clock::monotonic_ns() < match_deadline) pause(match_deadline);
    if (ctx.stopped()) return kExitInterrupted;
    if (!matched()) {
      std::string names;
      for (const auto& owner : owners) names += (names.empty() ? "'" : " or '") + owner + "'";
      std::fprintf(stderr, "lmtctl: identity %s (the owner of '%s') not matched on %s within %s s (is %s running, "
                   "with its identity from the same keystore?)\n", names.c_str(), name.c_str(),
                   ctx.domain_text().c_str(), num(o.timeout_s).c_str(), client::owner_hint(name).c_str());
      return kExitNothing;
    }
  }
  constexpr std::int64_t kSettleNs = 250 * kMs, kSettleMaxNs = 2000 * kMs;
  const std::int64_t first_match = Clock::monotonic_ns();
  std::int64_t last_change = first_match;
  auto counts = std::make_pair(r.command_readers(), r.ack_writers());
  for (;;) {
    const std::int64_t now = Clock::monotonic_ns();
    if (ctx.stopped()) return kExitInterrupted;
    if (now - last_change >= kSettleNs && counts.second > 0) break;
    if (now - first_match >= kSettleMaxNs) break;
    pause(first_match + kSettleMaxNs);
    const auto c = std::make_pair(r.command_readers(), r.ack_writers());
    if (c != counts) {
      counts = c;
      last_change = Clock::monotonic_ns();
    }
  }
  spdlog::debug("{} OperatorCommand reader(s), {} CommandAck writer(s) matched after {:.1f} ms", counts.first,
                counts.second, static_cast<double>(Clock::monotonic_ns() - first_match) / 1e6);
  if (counts.second == 0) spdlog::warn("no CommandAck writer matched; sending anyway");
  return kExitOk;
}

int run_command(Context& ctx, const Plan& plan) {
  const Options& o = ctx.opts;
  const std::string& name = plan.command;
  client::MountRemote& r = ctx.remote;
  if (const int e = match_owner(ctx, name); e != kExitOk) return e;

  // 3. Send.
  const client::SentCommand sent = r.send(plan, o.mount_id, o.command_id);
  const std::string& id = sent.command_id;
  spdlog::info("sent {} {} {} to mount '{}' on domain {} (writer {})", name, id, plan.args.dump(), o.mount_id,
               o.domain, sent.sender);

  // 4. The acks of this command: its id, to this writer. An expected duration extends the wait
  // by that much.
  std::int64_t deadline = Clock::monotonic_ns() + ctx.timeout_ns();
  bool told_reuse = false;
  for (;;) {
    std::optional<bus::CommandAck> final_ack;
    const client::MountRemote::Arrivals in = r.poll();
    if (!told_reuse && !in.reused.empty()) {
      told_reuse = true;
      spdlog::warn("another sender ({}) sent a command under this command's id {}; its answers are not this one's",
                   bounded(in.reused.front().sender, 64), id);
    }
    for (const auto& [a, final] : in.answers) {
      if (final_ack) break;
      if (!final) {
        if (a.expected_duration_s > 0 && std::isfinite(a.expected_duration_s))
          deadline = std::max(deadline, Clock::monotonic_ns() + seconds_to_ns(a.expected_duration_s) +
                                            ctx.timeout_ns());
        if (!o.json) out(client::progress_line(name, id, a));
        if (o.no_wait && a.state == bus::kAckInProgress && a.expected_duration_s > 0) {
          final_ack = a;  // --no-wait: in progress with its ETA is the answer waited for
          final_ack->reason.clear();
        }
        continue;
      }
      final_ack = a;
    }
    if (final_ack && final_ack->state == bus::kAckInProgress) {
      if (o.json) out(client::final_outcome(name, id, *final_ack, true).out);
      return kExitOk;
    }
    if (final_ack) {
      const client::Outcome outcome = client::final_outcome(name, id, *final_ack, o.json);
      out(outcome.out);
      if (!outcome.err.empty()) err(outcome.err);
      return outcome.exit;
    }
    if (ctx.stopped()) {
      std::fprintf(stderr, "lmtctl: interrupted; '%s' (%s) was sent, its outcome is unknown\n", name.c_str(),
                   id.c_str());
      return kExitInterrupted;
    }
    if (Clock::monotonic_ns() >= deadline) {
      std::fprintf(stderr, "lmtctl: no answer from the owner of '%s' within %s s (command id %s)\n", name.c_str(),
                   num(o.timeout_s).c_str(), id.c_str());
      return kExitNothing;
    }
    r.wait(deadline, std::chrono::milliseconds(200));
  }
}

// ------------------------------------------------------------------------------------------------
// A night plan (client/night_plan.hpp): its steps sent in turn, each ack printed, its PlanState
// published on every change and at 1 Hz.

int run_night_plan(Context& ctx, const Plan& plan) {
  const Options& o = ctx.opts;
  client::MountRemote& r = ctx.remote;
  client::NightPlan night = client::NightPlan::load(plan.args.at("file").get<std::string>());
  // Every owner the plan needs reads our commands before the first step goes.
  std::vector<std::string> owners;
  for (const auto& s : night.steps)
    if (s.name != "wait" && std::find(owners.begin(), owners.end(), client::owner_hint(s.name)) == owners.end()) {
      owners.push_back(client::owner_hint(s.name));
      if (const int e = match_owner(ctx, s.name); e != kExitOk) return e;
    }
  client::NightPlanRun run(std::move(night), o.mount_id, client::new_command_id("plan-"), o.operator_name,
                           o.timeout_s);
  const auto print = [&](const client::NightPlanRun::Action& a, std::int64_t now) {
    for (const auto& line : a.lines) {
      if (!o.json) {
        out(line + "\n");
        continue;
      }
      const bus::PlanState& s = run.state();
      out(client::OJson{{"plan", s.plan}, {"run_id", s.run_id}, {"mount", s.mount_id}, {"operator", s.operator_name},
                {"state", bus::plan_run_state_name(s.state)}, {"step", s.step}, {"steps", s.steps},
                {"step_text", s.step_text}, {"step_ack", s.step_ack}, {"eta_s", run.eta_s(now)},
                {"reason", s.reason}, {"line", line}}
              .dump() + "\n");
    }
  };
  bool told_unpublished = false;
  std::int64_t published_ns = 0;
  const auto publish = [&](std::int64_t now) {
    bus::PlanState s = run.state();
    s.eta_s = run.eta_s(now);
    if (!r.publish_plan(s) && !told_unpublished) {
      told_unpublished = true;
      spdlog::warn("this identity may not write PlanState: the plan runs, but the consoles do not show it");
    }
    published_ns = now;
  };
  const auto handle = [&](const client::NightPlanRun::Action& a, std::int64_t now) {
    print(a, now);
    if (a.changed) publish(now);
    if (!a.send) return;
    const client::NightPlanStep& step = run.plan().steps[*a.send];
    client::Plan p;
    p.command = step.name;
    p.args = step.args;
    try {
      const client::SentCommand sent = r.send(p, o.mount_id);
      run.sent(*a.send, sent.command_id, now);
      print({std::nullopt, {fmt::format("[{}/{}] {}: sent ({})", *a.send + 1, run.plan().steps.size(), step.text(),
                                         sent.command_id)}, false},
            now);
    } catch (const std::exception& e) {
      const auto f = run.fail(*a.send, e.what(), now);
      print(f, now);
      publish(now);
    }
  };
  for (;;) {
    const std::int64_t now = Clock::monotonic_ns();
    const client::MountRemote::Arrivals in = r.poll();
    for (const auto& [a, final] : in.answers) handle(run.ack(a, now), now);
    if (in.status > 0 && r.me().status) handle(run.status(*r.me().status, now), now);
    if (ctx.stopped() && !run.done()) handle(run.abort(now), now);
    handle(run.tick(now), now);
    if (run.done()) break;
    if (now - published_ns >= kNsPerSecond) publish(now);
    r.wait(now + 100 * kMs, std::chrono::milliseconds(100));
  }
  publish(Clock::monotonic_ns());
  r.flush_plan(std::chrono::seconds(1));  // the plan's end reaches the consoles before lmtctl goes
  switch (run.state().state) {
    case bus::PlanRunState::complete: return kExitOk;
    case bus::PlanRunState::aborted: return kExitInterrupted;
    default: return run.timed_out() ? kExitNothing : kExitUsage;
  }
}

}  // namespace

int execute(const Plan& plan, const Options& o, service::ShutdownSignal& shutdown) {
  if (auto ks = dds::keystore_from(o.keystore, o.identity, "")) dds::use_security(ks->dir, ks->identity);
  Context ctx(o, plan, shutdown);
  if (plan.command == "status") return run_status(ctx, plan.watch, plan.all);
  if (plan.command == "wait") return run_wait_on_target(ctx);
  if (plan.command == "events") return run_events(ctx, plan.watch);
  if (plan.command == "pointing-add") return run_pointing_add(ctx, plan);
  if (plan.command == "night-plan") return run_night_plan(ctx, plan);
  return run_command(ctx, plan);
}


void on_signal() {
  if (const dds_entity_t h = g_stop_guard.load(); h > 0) dds_set_guardcondition(h, true);
}

}  // namespace lmt::lmtctl

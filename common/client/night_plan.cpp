#include "client/night_plan.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "astro/catalogue.hpp"
#include "client/command.hpp"
#include "client/format.hpp"
#include "service/operator_args.hpp"

namespace lmt::client {
namespace {

constexpr double kMaxSeconds = 86400.0;  ///< a night: every time and pause of a plan within a day

std::string deg_text(const OJson& v) { return v.is_number() ? format_number(v.get<double>()) : v.dump(); }

}  // namespace

std::string NightPlanStep::text() const {
  if (name == "wait") return "wait " + format_number(wait_s) + " s";
  if (name == "track") {
    for (const char* k : {"star", "body"})
      if (args.contains(k) && args[k].is_string()) return "track " + args[k].get<std::string>();
    std::string t = "track";
    for (const char* k : {"ra", "ra_deg", "dec", "dec_deg", "frame"})
      if (args.contains(k)) t += std::string(" ") + k + " " + (args[k].is_string() ? args[k].get<std::string>() : deg_text(args[k]));
    return t;
  }
  if (name == "slew" && args.contains("az_deg") && args.contains("alt_deg"))
    return "slew az " + deg_text(args["az_deg"]) + " alt " + deg_text(args["alt_deg"]);
  if (name == "controller" && args.contains("controller") && args["controller"].is_string())
    return "controller " + args["controller"].get<std::string>();
  return args.empty() ? name : name + " " + args.dump();
}

NightPlan NightPlan::from_json(const OJson& j, const std::string& name) {
  NightPlan p;
  p.name = name;
  const OJson* list = &j;
  std::string ctx = "plan";
  if (j.is_object()) {
    for (const auto& [k, v] : j.items())
      if (k != "name" && k != "commands" && k != "_doc")
        throw ConfigError("plan." + k + ": not a key of a plan (name, commands, _doc)");
    if (j.contains("name")) {
      if (!j["name"].is_string() || j["name"].get<std::string>().empty() || j["name"].get<std::string>().size() > 128)
        throw ConfigError("plan.name: a string of 1 to 128 characters");
      p.name = j["name"].get<std::string>();
    }
    if (!j.contains("commands")) throw ConfigError("plan.commands: missing; the plan's steps, an array");
    list = &j["commands"];
    ctx = "plan.commands";
  }
  if (!list->is_array())
    throw ConfigError(ctx + ": expected an array of steps {\"t_s\" or \"after\", \"name\", \"args\"}");
  if (list->empty()) throw ConfigError(ctx + ": no steps");
  if (list->size() > kMaxSteps) throw ConfigError(fmt::format("{}: {} steps; at most {}", ctx, list->size(), kMaxSteps));
  std::vector<std::string> names = operator_command_names();
  names.push_back("wait");
  for (std::size_t i = 0; i < list->size(); ++i) {
    const std::string at = fmt::format("{}[{}]", ctx, i);
    const OJson& s = (*list)[i];
    if (!s.is_object()) throw ConfigError(at + ": expected an object {\"name\", \"args\", \"t_s\" or \"after\"}");
    for (const auto& [k, v] : s.items())
      if (k != "name" && k != "args" && k != "t_s" && k != "after" && k != "delay_s" && k != "id" && k != "_doc")
        throw ConfigError(at + "." + k + ": not a key of a step (name, args, t_s, after, delay_s, id, _doc)");
    NightPlanStep step;
    if (!s.contains("name") || !s["name"].is_string())
      throw ConfigError(at + ".name: missing or not a string; one of: " + fmt::format("{}", fmt::join(names, ", ")));
    step.name = s["name"].get<std::string>();
    if (std::find(names.begin(), names.end(), step.name) == names.end())
      throw ConfigError(at + ".name: '" + step.name + "' is not one of: " + fmt::format("{}", fmt::join(names, ", ")));
    if (s.contains("args")) {
      if (!s["args"].is_object()) throw ConfigError(at + ".args: expected a JSON object");
      step.args = s["args"];
    }
    const auto seconds = [&](const OJson& v, const std::string& field, bool zero_ok) {
      if (!v.is_number()) throw ConfigError(field + ": not a number of seconds");
      const double x = v.get<double>();
      if (!std::isfinite(x) || x < 0 || (!zero_ok && x == 0) || x > kMaxSeconds)
        throw ConfigError(field + ": " + format_number(x) + " is outside " + (zero_ok ? "[0, " : "(0, ") +
                          format_number(kMaxSeconds) + "] s");
      return x;
    };
    if (s.contains("t_s") && s.contains("after"))
      throw ConfigError(at + ": give \"t_s\" (s from the plan's start) or \"after\": \"previous\", not both");
    if (s.contains("t_s")) {
      step.start = NightPlanStep::Start::at_time;
      step.t_s = seconds(s["t_s"], at + ".t_s", true);
      for (auto it = p.steps.rbegin(); it != p.steps.rend(); ++it)
        if (it->start == NightPlanStep::Start::at_time) {
          if (step.t_s < it->t_s)
            throw ConfigError(at + ".t_s: " + format_number(step.t_s) + " is before an earlier step's " +
                              format_number(it->t_s) + " s; list the plan in time order");
          break;
        }
      if (s.contains("delay_s")) throw ConfigError(at + ".delay_s: only a step \"after\" the previous one has a delay");
    } else if (s.contains("after")) {
      if (s["after"] != "previous") throw ConfigError(at + ".after: '" + s["after"].dump() + "'; allowed: \"previous\"");
      if (i == 0) throw ConfigError(at + ".after: the first step has no previous one; give \"t_s\" or neither");
      step.start = NightPlanStep::Start::after_previous;
      if (s.contains("delay_s")) step.delay_s = seconds(s["delay_s"], at + ".delay_s", true);
    } else if (i == 0) {
      step.start = NightPlanStep::Start::at_time;  // at once
    } else {
      throw ConfigError(at + ": when? give \"t_s\" (s from the plan's start) or \"after\": \"previous\"");
    }
    if (step.name == "wait") {
      for (const auto& [k, v] : step.args.items())
        if (k != "duration_s") throw ConfigError(at + ".args." + k + ": wait takes only duration_s");
      if (!step.args.contains("duration_s")) throw ConfigError(at + ".args.duration_s: missing; how long to wait");
      step.wait_s = seconds(step.args["duration_s"], at + ".args.duration_s", false);
    }
    p.steps.push_back(std::move(step));
  }
  return p;
}

void check_plan_arguments(const NightPlan& plan) {
  std::optional<astro::Catalogue> catalogue;
  for (std::size_t i = 0; i < plan.steps.size(); ++i) {
    const NightPlanStep& s = plan.steps[i];
    const Json args = Json::parse(s.args.dump());  // the owners read an unordered Json
    try {
      if (s.name == "stop" || s.name == "estop" || s.name == "reset" || s.name == "park" || s.name == "unpark" ||
          s.name == "mirror-stop")
        service::parse_no_args(args, s.name);
      else if (s.name == "controller")
        service::parse_controller(args);
      else if (s.name == "gains")
        service::parse_gains(args);
      else if (s.name == "guide" || s.name == "jog")
        service::parse_guide(args, s.name);
      else if (s.name == "pointing-load")
        service::parse_pointing_load(args);
      else if (s.name == "ack_alarm")
        build::ack_alarm(args.value("source", std::string()), args.value("code", std::string()));
      else if (s.name == "track") {
        if (!catalogue) catalogue = astro::Catalogue::load_default();
        service::check_track(args, *catalogue);
      }
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("plan step {} ({}): {}", i + 1, s.text(), e.what()));
    } catch (const Json::exception& e) {
      throw ConfigError(fmt::format("plan step {} ({}): {}", i + 1, s.text(), e.what()));
    }
  }
}

NightPlan NightPlan::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("plan: cannot read '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().size() > 4 * 1024 * 1024) throw ConfigError("plan: '" + path + "' is larger than 4 MiB");
  OJson j;
  try {
    j = OJson::parse(text.str());
  } catch (const OJson::parse_error& e) {
    throw ConfigError("plan: '" + path + "' is not JSON: " + e.what());
  }
  return from_json(j, std::filesystem::path(path).filename().string());
}

NightPlanRun::NightPlanRun(NightPlan plan, std::string mount_id, std::string run_id, std::string operator_name,
                           double ack_timeout_s)
    : plan_(std::move(plan)), ack_timeout_s_(ack_timeout_s) {
  state_.mount_id = std::move(mount_id);
  state_.run_id = std::move(run_id);
  state_.plan = plan_.name;
  state_.operator_name = std::move(operator_name);
  state_.steps = static_cast<std::uint32_t>(plan_.steps.size());
}

std::string NightPlanRun::where(std::size_t step) const {
  return fmt::format("step {}/{} ({})", step + 1, plan_.steps.size(), plan_.steps[step].text());
}

double NightPlanRun::eta_s(std::int64_t now_ns) const {
  if (start_ns_ < 0) return -1;
  if (done()) return 0;
  double t = 0;  // s from now
  if (pause_end_ns_) {
    t = std::max(0.0, static_cast<double>(*pause_end_ns_ - now_ns) / 1e9);
  } else if (next_ > 0) {
    // The running step's command: its announced duration from its latest ack.
    for (const Sent& s : sent_)
      if (s.step + 1 == next_ && !s.final)
        t = std::max(t, s.expected_s - static_cast<double>(now_ns - s.heard_ns) / 1e9);
  }
  const double elapsed = static_cast<double>(now_ns - start_ns_) / 1e9;
  for (std::size_t j = next_; j < plan_.steps.size(); ++j) {
    const auto& s = plan_.steps[j];
    if (s.start == NightPlanStep::Start::at_time) t = std::max(t, s.t_s - elapsed);
    else t += s.delay_s;
    t += s.wait_s;
  }
  return t;
}

NightPlanRun::Action NightPlanRun::stop(bus::PlanRunState how, const std::string& reason, std::int64_t now_ns) {
  Action a;
  if (done()) return a;
  state_.state = how;
  state_.reason = reason;
  state_.eta_s = 0;
  a.changed = true;
  a.lines.push_back(fmt::format("plan '{}' {}: {}", plan_.name, how == bus::PlanRunState::aborted ? "ABORTED" : "STOPPED",
                                reason));
  (void)now_ns;
  return a;
}

NightPlanRun::Action NightPlanRun::begin(std::size_t step, std::int64_t now_ns) {
  Action a;
  const NightPlanStep& s = plan_.steps[step];
  next_ = step + 1;
  state_.step = static_cast<std::uint32_t>(step + 1);
  state_.step_text = s.text();
  state_.step_ack.clear();
  a.changed = true;
  if (s.name == "wait") {
    pause_end_ns_ = now_ns + static_cast<std::int64_t>(std::llround(s.wait_s * 1e9));
    state_.step_ack = "IN_PROGRESS";
    a.lines.push_back(fmt::format("[{}/{}] {}: until {} s from now", step + 1, plan_.steps.size(), s.text(),
                                  format_number(s.wait_s)));
  } else {
    pause_end_ns_.reset();
    a.send = step;
  }
  return a;
}

void NightPlanRun::sent(std::size_t step, const std::string& command_id, std::int64_t now_ns) {
  sent_.push_back({command_id, step, false, now_ns, 0});
}

NightPlanRun::Action NightPlanRun::finish_step(std::size_t step, std::int64_t now_ns) {
  Action a;
  if (step + 1 == next_) previous_done_ns_ = now_ns;  // the latest step started ended COMPLETE
  const bool all_started = next_ == plan_.steps.size() && !pause_end_ns_;
  const bool all_final = std::all_of(sent_.begin(), sent_.end(), [](const Sent& s) { return s.final; });
  if (all_started && all_final) {
    state_.state = bus::PlanRunState::complete;
    state_.eta_s = 0;
    state_.reason.clear();
    a.changed = true;
    a.lines.push_back(fmt::format("plan '{}' COMPLETE: {} steps in {} s", plan_.name, plan_.steps.size(),
                                  format_number(std::round(static_cast<double>(now_ns - start_ns_) / 1e8) / 10)));
  }
  return a;
}

NightPlanRun::Action NightPlanRun::tick(std::int64_t now_ns) {
  Action a;
  if (done()) return a;
  // A command not answered finally within the ack timeout beyond its last ack and announced
  // duration (its owner gone, an ack lost): the plan stops there, as lmtctl's one command would.
  for (const Sent& s : sent_) {
    if (s.final) continue;
    const double silent_s = static_cast<double>(now_ns - s.heard_ns) / 1e9;
    if (silent_s > ack_timeout_s_ + s.expected_s) {
      timed_out_ = true;
      return stop(bus::PlanRunState::stopped,
                  fmt::format("{}: no final answer within {} s of its last ack (plus its announced {} s); is {} "
                              "running?",
                              where(s.step), format_number(ack_timeout_s_), format_number(s.expected_s),
                              owner_hint(plan_.steps[s.step].name)),
                  now_ns);
    }
  }
  if (start_ns_ < 0) {
    start_ns_ = now_ns;
    a.changed = true;
    a.lines.push_back(fmt::format("plan '{}' on {}: {} steps, by {} (run {})", plan_.name, state_.mount_id,
                                  plan_.steps.size(), state_.operator_name, state_.run_id));
  }
  if (pause_end_ns_ && now_ns >= *pause_end_ns_) {
    const std::size_t step = next_ - 1;
    pause_end_ns_.reset();
    state_.step_ack = "COMPLETE";
    a.changed = true;
    a.lines.push_back(fmt::format("[{}/{}] {}: COMPLETE", step + 1, plan_.steps.size(), plan_.steps[step].text()));
    Action f = finish_step(step, now_ns);
    a.lines.insert(a.lines.end(), f.lines.begin(), f.lines.end());
    if (done()) return a;
  }
  if (next_ >= plan_.steps.size() || pause_end_ns_) return a;
  const NightPlanStep& s = plan_.steps[next_];
  const double elapsed = static_cast<double>(now_ns - start_ns_) / 1e9;
  bool due = false;
  if (s.start == NightPlanStep::Start::at_time) {
    due = elapsed >= s.t_s;
  } else {
    // The previous step has ended COMPLETE (its command final, or its pause over), delay_s ago.
    const bool previous_done = next_ > 0 && (plan_.steps[next_ - 1].name == "wait" ||
                                std::any_of(sent_.begin(), sent_.end(), [&](const Sent& x) {
                                  return x.step == next_ - 1 && x.final;
                                }));
    due = previous_done && static_cast<double>(now_ns - previous_done_ns_) / 1e9 >= s.delay_s;
  }
  if (!due) return a;
  Action b = begin(next_, now_ns);
  a.send = b.send;
  a.changed = true;
  a.lines.insert(a.lines.end(), b.lines.begin(), b.lines.end());
  return a;
}

NightPlanRun::Action NightPlanRun::ack(const bus::CommandAck& ack, std::int64_t now_ns) {
  Action a;
  if (done()) return a;
  auto it = std::find_if(sent_.begin(), sent_.end(), [&](const Sent& s) { return s.id == ack.command_id; });
  if (it == sent_.end() || it->final) return a;
  it->heard_ns = now_ns;
  if (ack.expected_duration_s > 0 && std::isfinite(ack.expected_duration_s)) it->expected_s = ack.expected_duration_s;
  const std::size_t step = it->step;
  const bool current = step + 1 == next_;
  const std::string label = fmt::format("[{}/{}] {}", step + 1, plan_.steps.size(), plan_.steps[step].text());
  if (current) {
    state_.step_ack = ack_name(ack.state);
    a.changed = true;
  }
  if (ack.state == bus::kAckAccepted || ack.state == bus::kAckInProgress) {
    std::string line = label + ": " + ack_name(ack.state) + " by " + ack.owner;
    if (ack.expected_duration_s > 0 && std::isfinite(ack.expected_duration_s))
      line += ", " + eta_text(plan_.steps[step].name, ack.expected_duration_s);
    line += fmt::format("; the plan ends in >= {} s", format_number(std::round(eta_s(now_ns) * 10) / 10));
    a.lines.push_back(line);
    return a;
  }
  it->final = true;
  std::string line = label + ": " + ack_name(ack.state) + " by " + ack.owner;
  if (!ack.reason.empty()) line += ": " + ack.reason;
  a.lines.push_back(line);
  if (ack.state == bus::kAckComplete) {
    Action f = finish_step(step, now_ns);
    a.changed = a.changed || f.changed;
    a.lines.insert(a.lines.end(), f.lines.begin(), f.lines.end());
    return a;
  }
  // A later step of the plan took over (the reason names its command, or a newer track when a
  // later step is a track): the timeline meant it so. Any other supersession is not the plan's.
  const bool by_plan = ack.state == bus::kAckSuperseded && std::any_of(sent_.begin(), sent_.end(), [&](const Sent& x) {
    // A track names no command id when it supersedes (guiding, a jog: "superseded by track 17",
    // the track's number; a track: "superseded by a newer track").
    const bool by_a_track = ack.reason.find("newer track") != std::string::npos ||
                            ack.reason.rfind("superseded by track ", 0) == 0;
    return x.step > step &&
           (ack.reason.find(x.id) != std::string::npos || (by_a_track && plan_.steps[x.step].name == "track"));
  });
  if (by_plan) {
    Action f = finish_step(step, now_ns);
    a.lines.insert(a.lines.end(), f.lines.begin(), f.lines.end());
    a.changed = a.changed || f.changed;
    return a;
  }
  Action s = stop(bus::PlanRunState::stopped,
                  fmt::format("{}: {} by {}{}{}", where(step), ack_name(ack.state), ack.owner,
                              ack.state == bus::kAckSuperseded ? " (by a command that is not the plan's)" : "",
                              ack.reason.empty() ? "" : ": " + ack.reason),
                  now_ns);
  a.lines.insert(a.lines.end(), s.lines.begin(), s.lines.end());
  a.changed = true;
  return a;
}

NightPlanRun::Action NightPlanRun::status(const bus::ControllerStatus& st, std::int64_t now_ns) {
  // What stops the plan is the mount going into FAULT or its estop latching while the plan runs:
  // a mount in FAULT when the plan starts is the plan's to reset (or its commands are refused),
  // and a status still in FAULT just after the plan's reset is not a new fault.
  // The controller shows the plant's estop latch as ESTOP at once, whoever pressed it
  // (AxisSupervisor::latch_estop): its flag is the one source here.
  const bool estop = st.estop;
  const bool bad = estop || st.mode == bus::kModeFault;
  const bool was_bad = last_bad_.value_or(true);
  last_bad_ = bad;
  if (done() || next_ == 0 || !bad || was_bad) return {};
  // The plan's own estop (a step) latches it until the plan's own reset.
  bool own_estop = false;
  for (std::size_t j = 0; j < next_; ++j) {
    if (plan_.steps[j].name == "estop") own_estop = true;
    if (plan_.steps[j].name == "reset") own_estop = false;
  }
  if (own_estop) return {};
  const std::size_t step = next_ - 1;
  if (estop)
    return stop(bus::PlanRunState::stopped, where(step) + ": the mount's emergency stop latched; nothing more sent",
                now_ns);
  return stop(bus::PlanRunState::stopped,
              where(step) + ": the mount went into FAULT" + (st.fault_reason.empty() ? "" : " (" + st.fault_reason + ")") +
                  "; nothing more sent",
              now_ns);
}

NightPlanRun::Action NightPlanRun::abort(std::int64_t now_ns) {
  const std::string at = next_ == 0 ? "before its first step" : "at " + where(next_ - 1);
  return stop(bus::PlanRunState::aborted,
              "aborted " + at + "; nothing more sent, the mount is left as it is ('lmtctl stop' stops it)", now_ns);
}

NightPlanRun::Action NightPlanRun::fail(std::size_t step, const std::string& why, std::int64_t now_ns) {
  return stop(bus::PlanRunState::stopped, where(step) + ": not sent: " + why, now_ns);
}

}  // namespace lmt::client

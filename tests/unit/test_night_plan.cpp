// The night plan (client/night_plan.hpp): every bad plan refused naming its field, and the run's
// rules -- steps in order at their time or after the previous one's COMPLETE, a stop on a refusal,
// a fault or an estop saying where, an abort that sends nothing more -- over random plans too.
#include <gtest/gtest.h>

#include <random>

#include <fmt/format.h>

#include "client/night_plan.hpp"
#include "util/time.hpp"

using lmt::ConfigError;
using lmt::client::NightPlan;
using lmt::client::NightPlanRun;
using lmt::client::NightPlanStep;
using lmt::client::OJson;
namespace bus = lmt::bus;

namespace {
constexpr std::int64_t kS = 1'000'000'000;

std::string refusal(const OJson& j) {
  try {
    NightPlan::from_json(j, "test.json");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "accepted";
}

bus::CommandAck ack(const std::string& id, int state, double eta = 0, const std::string& reason = "") {
  bus::CommandAck a;
  a.mount_id = "lmt1";
  a.command_id = id;
  a.state = state;
  a.owner = "lmt-axis-controller";
  a.expected_duration_s = eta;
  a.reason = reason;
  return a;
}

/// The id a step is sent under here: "c<step>" (fmt: GCC 12 at -O3 warns of a false overflow in
/// "c" + std::to_string(i)).
std::string id_of(std::size_t step) { return fmt::format("c{}", step); }

/// Runs `run` to `now`, sending what it asks under ids "c<step>"; returns the steps sent.
std::vector<std::size_t> tick(NightPlanRun& run, std::int64_t now) {
  std::vector<std::size_t> sent;
  const auto a = run.tick(now);
  if (a.send) {
    run.sent(*a.send, id_of(*a.send), now);
    sent.push_back(*a.send);
  }
  return sent;
}

bool said(const NightPlanRun::Action& a, const std::string& what) {
  for (const auto& l : a.lines)
    if (l.find(what) != std::string::npos) return true;
  return false;
}
}  // namespace

TEST(NightPlan, AScenariosCommandsAreAPlanAndStepsMayWaitForThePreviousOne) {
  const OJson j = OJson::parse(R"({"name": "first half", "commands": [
      {"t_s": 0.5, "name": "slew", "args": {"az_deg": 120, "alt_deg": 45}},
      {"after": "previous", "delay_s": 2, "name": "track", "args": {"star": "Vega", "duration_s": 600}},
      {"after": "previous", "name": "wait", "args": {"duration_s": 30}},
      {"t_s": 900, "name": "park"}]})");
  const NightPlan p = NightPlan::from_json(j, "night.json");
  EXPECT_EQ(p.name, "first half");
  ASSERT_EQ(p.steps.size(), 4u);
  EXPECT_EQ(p.steps[0].text(), "slew az 120 alt 45");
  EXPECT_EQ(p.steps[1].text(), "track Vega");
  EXPECT_EQ(p.steps[1].start, NightPlanStep::Start::after_previous);
  EXPECT_EQ(p.steps[1].delay_s, 2);
  EXPECT_EQ(p.steps[2].text(), "wait 30 s");
  EXPECT_EQ(p.steps[3].t_s, 900);
  // The array alone, named by its file; a first step without a time starts at once.
  const NightPlan q = NightPlan::from_json(OJson::parse(R"([{"name": "stop"}, {"after": "previous", "name": "park"}])"),
                                           "two.json");
  EXPECT_EQ(q.name, "two.json");
  EXPECT_EQ(q.steps[0].start, NightPlanStep::Start::at_time);
  EXPECT_EQ(q.steps[0].t_s, 0);
}

TEST(NightPlan, TheShippedExamplePlanIsValid) {
  const NightPlan p = NightPlan::load(std::string(LMT_DEPLOY_DIR) + "/plans/example-night.json");
  EXPECT_EQ(p.name, "example night");
  ASSERT_EQ(p.steps.size(), 9u);
  EXPECT_EQ(p.steps[2].text(), "track Regulus");
  EXPECT_EQ(p.steps[6].text(), "track ra 10h08m22.3s dec +11d58m02s");
  EXPECT_EQ(p.steps[8].delay_s, 5);
}

TEST(NightPlan, EachStepsArgumentsAreCheckedAsItsOwnerChecksThemBeforeAnythingIsSent) {
  const auto why = [](const char* text) {
    try {
      lmt::client::check_plan_arguments(NightPlan::from_json(OJson::parse(text), "p.json"));
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(why(R"([{"name": "track", "args": {"star": "Regulus"}}, {"after": "previous", "name": "controller",
      "args": {"controller": "idc-i"}}, {"after": "previous", "name": "slew", "args": {"az_deg": 10, "alt_deg": 40}}])"),
            "accepted");
  for (const auto& [text, want] : std::vector<std::pair<const char*, const char*>>{
           {R"([{"name": "stop"}, {"after": "previous", "name": "track", "args": {"star": "Nosuchstar"}}])",
            "plan step 2 (track Nosuchstar): "},
           {R"([{"name": "controller", "args": {"controller": "pid"}}])", "plan step 1 (controller pid): "},
           {R"([{"name": "park", "args": {"now": true}}])", "plan step 1 (park {\"now\":true}): "},
           {R"([{"name": "guide", "args": {"direction": "up", "duration_ms": 100}}])", "plan step 1 (guide "},
           {R"([{"name": "ack_alarm", "args": {"source": "lmt-plant"}}])", "plan step 1 (ack_alarm "}}) {
    EXPECT_EQ(why(text).rfind(want, 0), 0u) << text << " -> " << why(text);
  }
}

TEST(NightPlan, EveryBadPlanIsRefusedNamingTheFieldAndWhatIsAllowed) {
  const std::vector<std::pair<const char*, const char*>> cases = {
      {R"(3)", "plan: expected an array of steps"},
      {R"([])", "plan: no steps"},
      {R"({"steps": []})", "plan.steps: not a key of a plan (name, commands, _doc)"},
      {R"({"name": "x"})", "plan.commands: missing"},
      {R"({"name": "", "commands": [{"name": "stop"}]})", "plan.name: a string of 1 to 128 characters"},
      {R"([7])", "plan[0]: expected an object"},
      {R"([{"name": "fly"}])", "plan[0].name: 'fly' is not one of: track, slew"},
      {R"([{"args": {}}])", "plan[0].name: missing or not a string"},
      {R"([{"name": "slew", "args": [1]}])", "plan[0].args: expected a JSON object"},
      {R"([{"name": "stop", "when": 3}])", "plan[0].when: not a key of a step"},
      {R"([{"name": "stop", "t_s": 5}, {"name": "park", "t_s": 4}])", "plan[1].t_s: 4 is before an earlier step's 5 s"},
      {R"([{"name": "stop", "t_s": -1}])", "plan[0].t_s: -1 is outside [0, 86400] s"},
      {R"([{"name": "stop", "t_s": 1e9}])", "plan[0].t_s: 1e+09 is outside [0, 86400] s"},
      {R"([{"name": "stop", "t_s": "soon"}])", "plan[0].t_s: not a number of seconds"},
      {R"([{"name": "stop", "t_s": 1, "after": "previous"}])", "plan[0]: give \"t_s\""},
      {R"([{"name": "stop", "after": "previous"}])", "plan[0].after: the first step has no previous one"},
      {R"([{"name": "stop"}, {"name": "park", "after": "first"}])", "plan[1].after: '\"first\"'; allowed: \"previous\""},
      {R"([{"name": "stop"}, {"name": "park"}])", "plan[1]: when? give \"t_s\""},
      {R"([{"name": "stop", "t_s": 1, "delay_s": 3}])", "plan[0].delay_s: only a step \"after\""},
      {R"([{"name": "stop"}, {"name": "park", "after": "previous", "delay_s": -2}])", "plan[1].delay_s: -2 is outside [0, 86400] s"},
      {R"([{"name": "wait"}])", "plan[0].args.duration_s: missing"},
      {R"([{"name": "wait", "args": {"duration_s": 0}}])", "plan[0].args.duration_s: 0 is outside (0, 86400] s"},
      {R"([{"name": "wait", "args": {"duration_s": 5, "until": 3}}])", "plan[0].args.until: wait takes only duration_s"},
  };
  for (const auto& [text, want] : cases) {
    const std::string why = refusal(OJson::parse(text));
    EXPECT_NE(why.find(want), std::string::npos) << text << " -> " << why;
  }
  OJson many = OJson::array();
  for (std::size_t i = 0; i <= NightPlan::kMaxSteps; ++i) many.push_back({{"name", "stop"}, {"t_s", 0}});
  EXPECT_NE(refusal(many).find("1001 steps; at most 1000"), std::string::npos);
}

TEST(NightPlan, StepsGoInTurnEachAfterThePreviousCompletesAndThePlanEndsComplete) {
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([
      {"name": "slew", "args": {"az_deg": 120, "alt_deg": 45}},
      {"after": "previous", "delay_s": 1, "name": "track", "args": {"star": "Vega"}},
      {"after": "previous", "name": "wait", "args": {"duration_s": 2}},
      {"after": "previous", "name": "park"}])"),
                                        "p.json"),
                   "lmt1", "run-1", "alice");
  EXPECT_EQ(tick(run, 0), std::vector<std::size_t>{0});
  EXPECT_EQ(run.state().step, 1u);
  EXPECT_TRUE(tick(run, kS).empty()) << "the slew is not complete yet";
  auto a = run.ack(ack("c0", bus::kAckInProgress, 10), kS);
  EXPECT_TRUE(said(a, "[1/4] slew az 120 alt 45: IN_PROGRESS by lmt-axis-controller"));
  EXPECT_NEAR(run.eta_s(kS), 10 + 1 + 2, 1e-9) << "the slew's ETA, the delay and the wait; the rest not known";
  EXPECT_EQ(run.state().step_ack, "IN_PROGRESS");
  a = run.ack(ack("c0", bus::kAckComplete), 11 * kS);
  EXPECT_TRUE(said(a, "[1/4] slew az 120 alt 45: COMPLETE"));
  EXPECT_TRUE(tick(run, 11 * kS + kS / 2).empty()) << "delay_s 1 after the COMPLETE";
  EXPECT_EQ(tick(run, 12 * kS), std::vector<std::size_t>{1});
  run.ack(ack("c1", bus::kAckComplete), 20 * kS);
  EXPECT_TRUE(tick(run, 20 * kS).empty()) << "a wait sends nothing";
  EXPECT_EQ(run.state().step_text, "wait 2 s");
  EXPECT_TRUE(tick(run, 21 * kS).empty());
  EXPECT_EQ(tick(run, 22 * kS), std::vector<std::size_t>{3}) << "the wait ended at 22 s, the park goes";
  EXPECT_FALSE(run.done());
  a = run.ack(ack("c3", bus::kAckComplete), 30 * kS);
  EXPECT_TRUE(run.done());
  EXPECT_EQ(run.state().state, bus::PlanRunState::complete);
  EXPECT_TRUE(said(a, "plan 'p.json' COMPLETE: 4 steps in 30 s"));
  EXPECT_EQ(run.state().operator_name, "alice");
}

TEST(NightPlan, TimedStepsGoAtTheirTimeAndAStepTheNextSupersedesEndedAsPlanned) {
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([
      {"t_s": 0, "name": "track", "args": {"star": "Vega", "duration_s": 600}},
      {"t_s": 5, "name": "slew", "args": {"az_deg": 10, "alt_deg": 40}}])"),
                                        "p.json"),
                   "lmt1", "run-1", "bob");
  EXPECT_EQ(tick(run, 0), std::vector<std::size_t>{0});
  EXPECT_TRUE(tick(run, 5 * kS - 1).empty());
  EXPECT_EQ(tick(run, 5 * kS), std::vector<std::size_t>{1}) << "at its time, the track in progress or not";
  run.ack(ack("c0", bus::kAckSuperseded, 0, "superseded by slew c1"), 5 * kS);
  EXPECT_FALSE(run.done()) << "the plan's own next step took over";
  run.ack(ack("c1", bus::kAckComplete), 9 * kS);
  EXPECT_EQ(run.state().state, bus::PlanRunState::complete);
}

TEST(NightPlan, ASupersessionThatIsNotThePlansOwnOrAMissingAnswerStopsIt) {
  // A later step that supersedes nothing (an offset) does not excuse another operator's slew.
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([{"t_s": 0, "name": "track", "args": {"star": "Vega"}},
      {"t_s": 5, "name": "offset", "args": {"daz_arcsec": 1, "dalt_arcsec": 0}}])"), "p.json"), "lmt1", "r", "alice");
  tick(run, 0);
  EXPECT_EQ(tick(run, 5 * kS), std::vector<std::size_t>{1});
  run.ack(ack("c1", bus::kAckComplete), 5 * kS);
  run.ack(ack("c0", bus::kAckSuperseded, 0, "superseded by slew web-3"), 6 * kS);
  EXPECT_EQ(run.state().state, bus::PlanRunState::stopped);
  EXPECT_EQ(run.state().reason,
            "step 1/2 (track Vega): SUPERSEDED by lmt-axis-controller (by a command that is not the plan's): "
            "superseded by slew web-3");
  // Guiding superseded by the plan's own later track (whose number, not command id, it names).
  NightPlanRun guided(NightPlan::from_json(OJson::parse(R"([{"t_s": 0, "name": "guide",
      "args": {"direction": "north", "duration_ms": 60000}}, {"t_s": 5, "name": "track", "args": {"star": "Vega"}}])"),
                                           "p.json"),
                      "lmt1", "r", "alice");
  tick(guided, 0);
  EXPECT_EQ(tick(guided, 5 * kS), std::vector<std::size_t>{1});
  guided.ack(ack("c0", bus::kAckSuperseded, 0, "superseded by track 1677729605000000000"), 5 * kS);
  EXPECT_FALSE(guided.done()) << guided.state().reason;
  guided.ack(ack("c1", bus::kAckComplete), 8 * kS);
  EXPECT_EQ(guided.state().state, bus::PlanRunState::complete);
  // No final answer within the timeout beyond the last ack and its announced duration.
  NightPlanRun silent(NightPlan::from_json(OJson::parse(R"([{"name": "slew", "args": {"az_deg": 10, "alt_deg": 40}}])"),
                                           "p.json"),
                      "lmt1", "r", "alice", 5);
  tick(silent, 0);
  silent.ack(ack("c0", bus::kAckInProgress, 20), kS);
  EXPECT_FALSE(silent.done());
  tick(silent, 25 * kS);
  EXPECT_FALSE(silent.done()) << "20 s announced, 5 s of timeout: 26 s";
  tick(silent, 26 * kS + 1);
  EXPECT_TRUE(silent.timed_out());
  EXPECT_EQ(silent.state().reason,
            "step 1/1 (slew az 10 alt 40): no final answer within 5 s of its last ack (plus its announced 20 s); is "
            "lmt-axis-controller running?");
}

TEST(NightPlan, ARefusalStopsThePlanSayingWhereAndNothingMoreIsSent) {
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([
      {"name": "stop"},
      {"after": "previous", "name": "slew", "args": {"az_deg": 400, "alt_deg": 45}},
      {"after": "previous", "name": "park"}])"),
                                        "p.json"),
                   "lmt1", "run-1", "alice");
  tick(run, 0);
  run.ack(ack("c0", bus::kAckComplete), kS);
  EXPECT_EQ(tick(run, kS), std::vector<std::size_t>{1});
  const auto a = run.ack(ack("c1", bus::kAckRejected, 0, "slew.az_deg: 400 is outside [-270, 270]"), 2 * kS);
  EXPECT_TRUE(run.done());
  EXPECT_EQ(run.state().state, bus::PlanRunState::stopped);
  EXPECT_EQ(run.state().reason,
            "step 2/3 (slew az 400 alt 45): REJECTED by lmt-axis-controller: slew.az_deg: 400 is outside [-270, 270]");
  EXPECT_TRUE(said(a, "plan 'p.json' STOPPED: step 2/3"));
  for (std::int64_t t = 2; t < 100; ++t) EXPECT_TRUE(tick(run, t * kS).empty());
  // Superseded by a command that is not the plan's (another operator's slew): stopped too.
  NightPlanRun other(NightPlan::from_json(OJson::parse(R"([{"name": "track", "args": {"star": "Vega"}},
      {"after": "previous", "name": "park"}])"), "p.json"), "lmt1", "run-2", "alice");
  tick(other, 0);
  other.ack(ack("c0", bus::kAckSuperseded, 0, "superseded by slew web-1"), kS);
  EXPECT_EQ(other.state().state, bus::PlanRunState::stopped);
  EXPECT_NE(other.state().reason.find("by a command that is not the plan's"), std::string::npos);
}

TEST(NightPlan, AFaultOrAnEstopWhileItRunsStopsItButNotThePlansOwnEstopUntilItsReset) {
  const auto status = [](bool estop, int mode) {
    bus::ControllerStatus s;
    s.estop = estop;
    s.mode = mode;
    s.fault_reason = mode == bus::kModeFault ? "soft limit" : "";
    return s;
  };
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([{"name": "track", "args": {"star": "Vega"}},
      {"after": "previous", "name": "park"}])"), "p.json"), "lmt1", "r", "alice");
  tick(run, 0);
  run.status(status(false, bus::kModeSlewing), kS);
  EXPECT_FALSE(run.done());
  const auto a = run.status(status(true, bus::kModeFault), 2 * kS);
  EXPECT_EQ(run.state().state, bus::PlanRunState::stopped);
  EXPECT_EQ(run.state().reason, "step 1/2 (track Vega): the mount's emergency stop latched; nothing more sent");
  EXPECT_TRUE(tick(run, 3 * kS).empty());
  // Started in FAULT: the plan's reset clears it (no edge, no stop); a fault later stops it.
  NightPlanRun mine(NightPlan::from_json(OJson::parse(R"([{"name": "reset"},
      {"after": "previous", "name": "estop"}, {"after": "previous", "name": "reset"},
      {"after": "previous", "name": "slew", "args": {"az_deg": 10, "alt_deg": 40}}])"), "p.json"), "lmt1", "r", "alice");
  mine.status(status(false, bus::kModeFault), 0);
  tick(mine, 0);
  mine.status(status(false, bus::kModeFault), kS / 10);
  mine.ack(ack("c0", bus::kAckComplete), kS);
  mine.status(status(false, bus::kModeHolding), kS);
  EXPECT_EQ(tick(mine, kS), std::vector<std::size_t>{1});
  mine.ack(ack("c1", bus::kAckComplete), 2 * kS);
  mine.status(status(true, bus::kModeFault), 2 * kS);
  EXPECT_FALSE(mine.done()) << "its own estop";
  EXPECT_EQ(tick(mine, 2 * kS), std::vector<std::size_t>{2});
  mine.ack(ack("c2", bus::kAckComplete), 3 * kS);
  mine.status(status(false, bus::kModeHolding), 3 * kS);
  EXPECT_EQ(tick(mine, 3 * kS), std::vector<std::size_t>{3});
  mine.status(status(false, bus::kModeFault), 4 * kS);
  EXPECT_EQ(mine.state().state, bus::PlanRunState::stopped);
  EXPECT_EQ(mine.state().reason, "step 4/4 (slew az 10 alt 40): the mount went into FAULT (soft limit); nothing more sent");
}

TEST(NightPlan, AnAbortSendsNothingMoreAndSaysWhereItWas) {
  NightPlanRun run(NightPlan::from_json(OJson::parse(R"([{"name": "track", "args": {"star": "Vega"}},
      {"t_s": 60, "name": "park"}])"), "p.json"), "lmt1", "r", "alice");
  tick(run, 0);
  run.abort(kS);
  EXPECT_EQ(run.state().state, bus::PlanRunState::aborted);
  EXPECT_EQ(run.state().reason,
            "aborted at step 1/2 (track Vega); nothing more sent, the mount is left as it is ('lmtctl stop' stops it)");
  EXPECT_TRUE(tick(run, 100 * kS).empty());
}

TEST(NightPlan, RandomPlansSendEachStepOnceInOrderNeverBeforeItsTimeAndComplete) {
  std::mt19937 rng(20261224);
  for (int trial = 0; trial < 300; ++trial) {
    OJson steps = OJson::array();
    const int n = 1 + static_cast<int>(rng() % 8);
    double t = 0;
    for (int i = 0; i < n; ++i) {
      const int kind = static_cast<int>(rng() % 3);
      if (i > 0 && kind == 0) {
        steps.push_back({{"after", "previous"}, {"delay_s", static_cast<double>(rng() % 3)}, {"name", "stop"}});
      } else if (i > 0 && kind == 1) {
        steps.push_back({{"after", "previous"}, {"name", "wait"}, {"args", {{"duration_s", 1 + static_cast<double>(rng() % 3)}}}});
      } else {
        t += static_cast<double>(rng() % 4);
        steps.push_back({{"t_s", t}, {"name", "park"}});
      }
    }
    NightPlanRun run(NightPlan::from_json(steps, "r.json"), "lmt1", "r", "op");
    std::vector<std::size_t> sent;
    std::vector<std::int64_t> sent_at;
    std::vector<std::pair<std::int64_t, std::size_t>> answers;  // (when, step): COMPLETE after 0-2 s
    for (std::int64_t now = 0; now < 200 * kS && !run.done(); now += kS / 10) {
      for (auto it = answers.begin(); it != answers.end();)
        if (it->first <= now) {
          run.ack(ack(id_of(it->second), bus::kAckComplete), now);
          it = answers.erase(it);
        } else {
          ++it;
        }
      for (const std::size_t s : tick(run, now)) {
        sent.push_back(s);
        sent_at.push_back(now);
        answers.emplace_back(now + static_cast<std::int64_t>(rng() % 21) * kS / 10, s);
      }
    }
    ASSERT_TRUE(run.done()) << steps.dump();
    EXPECT_EQ(run.state().state, bus::PlanRunState::complete) << steps.dump();
    std::vector<std::size_t> commands;
    for (int i = 0; i < n; ++i)
      if (steps[i]["name"] != "wait") commands.push_back(static_cast<std::size_t>(i));
    EXPECT_EQ(sent, commands) << "each command step once, in order: " << steps.dump();
    for (std::size_t k = 0; k < sent.size(); ++k) {
      if (steps[sent[k]].contains("t_s")) {
        EXPECT_GE(sent_at[k], static_cast<std::int64_t>(steps[sent[k]]["t_s"].get<double>() * 1e9) - 1) << steps.dump();
      }
    }
  }
}

// Operations that never trip the drive (issue 23): through lmt-sim's ClosedLoop -- the
// supervisor, the plant and its interlock with the drive's envelope trips on -- every brake
// release and every mode change is bumpless, for every law and every state.
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <numbers>
#include <random>

#include "astro/coordinates.hpp"
#include "sim/simulation.hpp"

using namespace lmt;
using namespace lmt::sim;
using namespace lmt::config;
using supervisor::AckState;

namespace {

const Environment& env() {
  static const Environment e = Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

/// A timeline scenario: the mount starts at rest (braked, idle) at q0 under `law`.
Scenario timeline(const std::string& law, const Json& commands, double duration_s, double az0 = 97.0,
                  double alt0 = 53.0) {
  Json j{{"name", "operations"},
         {"start_utc", "2023-03-02T04:00:00Z"},
         {"duration_s", duration_s},
         {"step_s", 0.001},
         {"controller", law},
         {"ephemeris", {{"model", "erfa"}, {"refraction", false}}},
         {"initial_state", {{"q_deg", {az0, alt0}}, {"qd_deg_s", {0.0, 0.0}}}},
         {"commands", commands}};
  return Scenario::from_json(j, "operations");
}

/// The plant's envelope and end-stop trips of a run (Events of lmt-plant).
std::vector<std::string> drive_trips(const std::vector<EventRecord>& events) {
  std::vector<std::string> v;
  for (const auto& e : events)
    if (e.source == "lmt-plant" && (e.code == "overaccel" || e.code == "overspeed" || e.code == "end_stop"))
      v.push_back(e.code + " at " + std::to_string(e.t_s) + " s: " + e.text);
  return v;
}

struct Outcome {
  std::vector<EventRecord> events;
  std::vector<AckRecord> acks;
  Eigen::Vector2d q_deg;  ///< at the end
};

Outcome run(const Scenario& s) {
  const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
  ClosedLoop loop(s, env(), none, *s.controller);
  for (long k = 0; k < s.steps(); ++k) loop.step();
  return {loop.events(), loop.acks(), loop.plant().true_state().q * 180.0 / std::numbers::pi};
}

}  // namespace

// The deterministic case: braked and idle under tida-pbc or idc, switched to nbc-stsm,
// then a stop or a slew releases the brakes. It tripped OVERACCEL within 2 ms (14.4 deg/s^2 on
// the stop, 274 on the slew): nbc-stsm was seeded with the torque last applied (none: the
// brakes held the mount) and cross-faded from a law that had never run.
TEST(BumplessRelease, ALawSwitchedWhileBrakedThenAStopOrASlewDoesNotTripTheDrive) {
  spdlog::set_level(spdlog::level::warn);
  for (const std::string from : {"tida-pbc", "idc"})
    for (const bool slew : {false, true}) {
      const Json second = slew ? Json{{"t_s", 1.0}, {"name", "slew"}, {"args", {{"az_deg", 99.0}, {"alt_deg", 54.5}}}}
                               : Json{{"t_s", 1.0}, {"name", "stop"}};
      const Outcome r = run(timeline(
          from, Json::array({{{"t_s", 0.5}, {"name", "controller"}, {"args", {{"controller", "nbc-stsm"}}}}, second}),
          slew ? 8.0 : 2.0));
      EXPECT_EQ(drive_trips(r.events), std::vector<std::string>{}) << from << (slew ? " slew" : " stop");
      if (slew) {
        ASSERT_FALSE(r.acks.empty());
        EXPECT_EQ(r.acks.back().state, AckState::complete) << from << ": " << r.acks.back().reason;
        EXPECT_NEAR(r.q_deg[0], 99.0, 1e-3);
        EXPECT_NEAR(r.q_deg[1], 54.5, 1e-3);
      }
    }
}

// ---- the property: random operator sequences never trip the drive -----------------------------

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr int kDefaultCases = 12;  // the ASan+UBSan unit run: the same property, fewer cases
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr int kDefaultCases = 12;
#else
constexpr int kDefaultCases = 160;
#endif
#else
constexpr int kDefaultCases = 160;
#endif

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? std::atoi(v) : fallback;
}

enum class Start { braked, moving, parked, faulted };
const char* start_name(Start s) {
  switch (s) {
    case Start::braked: return "braked";
    case Start::moving: return "moving";
    case Start::parked: return "parked";
    case Start::faulted: return "faulted";
  }
  return "?";
}

/// One random case: a start state, a law, then random operator commands and injected stalls at
/// random times, a final stop, and time for every long command to end.
struct Case {
  unsigned seed = 0;
  Start start = Start::braked;
  std::string law;
  Scenario scenario;
  std::vector<std::pair<double, double>> stalls;  ///< (t_s, seconds): injected by the test
  double end_s = 0;
};

Case make_case(unsigned seed) {
  std::mt19937 rng(seed);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng() % n); };
  const auto& laws = control::controller_names();
  const std::vector<std::string> stars{"Regulus", "Arcturus", "Spica",  "Procyon", "Sirius",
                                       "Capella", "Vega",     "Deneb", "Polaris", "Betelgeuse"};
  Case c;
  c.seed = seed;
  c.start = static_cast<Start>(pick(4));
  c.law = laws[pick(laws.size())];
  double az0 = uni(-150, 150), alt0 = uni(20, 80);
  Json cmds = Json::array();
  auto add = [&](double t, const std::string& name, const Json& args = Json::object()) {
    cmds.push_back({{"t_s", t}, {"name", name}, {"args", args}});
  };
  double t = 0.05;
  switch (c.start) {
    case Start::braked: break;
    case Start::moving:
      add(t, "slew", {{"az_deg", az0 + uni(-20, 20)}, {"alt_deg", uni(20, 80)}});
      t = uni(0.3, 3.0);
      break;
    case Start::parked:
      az0 = uni(-10, 10);
      alt0 = uni(80, 89);
      add(t, "park");
      t = 12.0;
      break;
    case Start::faulted:
      if (pick(2) == 0) {
        add(t, "estop");
        t = 0.5;
      } else {  // the watchdog a fourth time: latched as STALL
        add(t, "stop");
        for (int i = 0; i < 4; ++i) c.stalls.emplace_back(0.3 + 0.4 * i, 0.1);
        t = 2.0;
      }
      break;
  }
  const int n = 8 + static_cast<int>(pick(10));
  for (int i = 0; i < n; ++i) {
    switch (pick(14)) {
      case 0:
      case 1: add(t, "slew", {{"az_deg", uni(-300, 300)}, {"alt_deg", uni(-5, 95)}}); break;
      case 2: add(t, "slew", {{"az_deg", az0 + uni(-3, 3)}, {"alt_deg", std::clamp(alt0 + uni(-3, 3), 16.0, 88.0)}}); break;
      case 3: add(t, "stop"); break;
      case 4: add(t, "estop"); break;
      case 5: add(t, "reset"); break;
      case 6: add(t, "park"); break;
      case 7: add(t, "unpark"); break;
      case 8: add(t, "offset", {{"daz_arcsec", uni(-600, 600)}, {"dalt_arcsec", uni(-600, 600)}}); break;
      case 9:
      case 10: add(t, "controller", {{"controller", laws[pick(laws.size())]}}); break;
      case 11: add(t, "gains", {{"controller", "idc"}, {"gains", {{"omega_rad_s", {uni(2, 5), uni(2, 5)}}}}}); break;
      case 12: add(t, "track", {{"star", stars[pick(stars.size())]}, {"duration_s", uni(20, 120)}}); break;
      default: c.stalls.emplace_back(t, uni(0.06, 0.4)); break;  // beyond the watchdog: it brakes
    }
    // Random timing: at once, within a motion, or after it.
    const std::size_t gap = pick(3);
    t += gap == 0 ? uni(0.001, 0.06) : gap == 1 ? uni(0.06, 2.0) : uni(2.0, 12.0);
  }
  add(t, "stop");
  if (pick(2) == 0) add(t + 0.5, "reset");  // refused unless a fault or an estop is latched
  c.end_s = t + 6.0;
  c.scenario = timeline(c.law, cmds, c.end_s + 1.0, az0, alt0);
  return c;
}

struct CaseResult {
  std::vector<std::string> failures;
  long steps = 0;
  std::size_t commands = 0, stalls = 0, watchdog_trips = 0, law_switches = 0;
};

CaseResult run_case(const Case& c) {
  CaseResult res;
  const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
  ClosedLoop loop(c.scenario, env(), none, c.law);
  const motion::SoftLimits soft(env().telescope.limits);
  const Eigen::Vector2d slack = Eigen::Vector2d::Constant(motion::SoftLimits::kOvertravel_deg * std::numbers::pi / 180);
  std::size_t next_stall = 0;
  bool outside = false;
  const long n = std::lround(c.end_s / c.scenario.step_s);
  for (long k = 0; k < n; ++k) {
    if (next_stall < c.stalls.size() && c.stalls[next_stall].first <= loop.t()) {
      loop.stall(c.stalls[next_stall++].second);
      ++res.stalls;
    }
    loop.step();
    const Eigen::Vector2d q = loop.plant().true_state().q;
    if (!outside && ((q.array() < (soft.lo() - slack).array()).any() || (q.array() > (soft.hi() + slack).array()).any())) {
      outside = true;
      res.failures.push_back("left the soft limits at " + std::to_string(loop.t()) + " s");
    }
  }
  res.steps = n;
  res.law_switches = static_cast<std::size_t>(loop.bank().switches());
  for (const auto& e : loop.events()) {
    if (e.source == "lmt-plant" && (e.code == "overaccel" || e.code == "overspeed" || e.code == "end_stop"))
      res.failures.push_back(e.code + " at " + std::to_string(e.t_s) + " s: " + e.text);
    if (e.source == "lmt-plant" && e.code == "watchdog") ++res.watchdog_trips;
    // The supervisor's look-ahead brake (not the drive's) is a failure too: a plan that
    // supersedes another in flight continues its acceleration (motion::AxisProfile from a moving
    // start), so it stops where that one would have, never beyond a soft limit.
    if (e.source == "lmt-axis-controller" && e.code == "soft_limit" && e.severity == supervisor::Severity::error)
      res.failures.push_back("soft-limit violation at " + std::to_string(e.t_s) + " s: " + e.text);
  }
  // Exactly one final acknowledgement per command (COMPLETE, REJECTED, FAILED, TIMEOUT,
  // SUPERSEDED), and nothing after it.
  std::map<std::string, int> finals;
  for (const auto& a : loop.acks()) {
    if (finals.count(a.command_id) && !supervisor::is_final(a.state))
      res.failures.push_back(a.command_id + ": " + supervisor::ack_state_name(a.state) + " after its final ack");
    if (supervisor::is_final(a.state)) ++finals[a.command_id];
  }
  for (const auto& cmd : c.scenario.commands) {
    ++res.commands;
    const int f = finals.count(cmd.id) ? finals.at(cmd.id) : 0;
    if (f != 1) res.failures.push_back(cmd.id + ": " + std::to_string(f) + " final acknowledgements");
  }
  return res;
}

std::string describe(const Case& c) {
  std::string s = fmt::format("seed {} (rerun: LMT_OPERATIONS_SEED={} LMT_OPERATIONS_CASES=1), start {}, law {}:",
                              c.seed, c.seed, start_name(c.start), c.law);
  for (const auto& cmd : c.scenario.commands) s += fmt::format("\n  {:8.3f} s {} {}", cmd.t_s, cmd.name, cmd.args.dump());
  for (const auto& [t, d] : c.stalls) s += fmt::format("\n  {:8.3f} s stall {:.3f} s", t, d);
  return s;
}

}  // namespace

// Random operator sequences through the whole path (supervisor, laws, interlock with its envelope
// trips): every command, every law, law switches in every state, random start states and timing,
// stalls injected beyond the watchdog. Never OVERSPEED, OVERACCEL or an end-stop, never outside
// the soft limits, exactly one final acknowledgement per command.
TEST(OperationsProperty, RandomOperatorSequencesNeverTripTheDrive) {
  spdlog::set_level(spdlog::level::err);
  const unsigned base = static_cast<unsigned>(env_int("LMT_OPERATIONS_SEED", 20231));
  const int cases = env_int("LMT_OPERATIONS_CASES", kDefaultCases);
  CaseResult total;
  std::map<std::string, int> by_start;
  for (int i = 0; i < cases; ++i) {
    const Case c = make_case(base + static_cast<unsigned>(i));
    const CaseResult r = run_case(c);
    ++by_start[start_name(c.start)];
    total.steps += r.steps;
    total.commands += r.commands;
    total.stalls += r.stalls;
    total.watchdog_trips += r.watchdog_trips;
    total.law_switches += r.law_switches;
    if (!r.failures.empty()) {
      std::string f;
      for (const auto& s : r.failures) f += "\n  " + s;
      ADD_FAILURE() << describe(c) << "\nfailed:" << f;
    }
  }
  std::printf("operations property: %d cases (braked %d, moving %d, parked %d, faulted %d), %zu commands, %zu law "
              "switches, %zu stalls injected (%zu watchdog trips), %.0f s of mount time; envelope, end-stop and "
              "soft-limit trips counted as failures above\n",
              cases, by_start["braked"], by_start["moving"], by_start["parked"], by_start["faulted"], total.commands,
              total.law_switches, total.stalls, total.watchdog_trips, static_cast<double>(total.steps) * 1e-3);
}

// ---- every (state, command) pair of the supervisor's transition table --------------------------

namespace {

using supervisor::State;

/// How a run reaches a state: the commands before, the stalls injected, when the state holds
/// (the command under test is sent then), and where the mount starts.
struct Recipe {
  State state;
  Json before = Json::array();
  std::vector<std::pair<double, double>> stalls;
  double at_s = 1.0;
  double az0 = 97.0, alt0 = 53.0;
};

std::vector<Recipe> recipes() {
  auto cmd = [](double t, const std::string& name, const Json& args = Json::object()) {
    return Json{{"t_s", t}, {"name", name}, {"args", args}};
  };
  const Json slew = {{"az_deg", 107.0}, {"alt_deg", 53.0}};
  const Json regulus = {{"star", "Regulus"}, {"duration_s", 600}};
  std::vector<Recipe> v;
  v.push_back({State::idle, Json::array(), {}, 1.0});
  v.push_back({State::slewing, Json::array({cmd(0.5, "slew", slew)}), {}, 2.0});
  v.push_back({State::parking, Json::array({cmd(0.5, "park")}), {}, 3.0});
  v.push_back({State::parked, Json::array({cmd(0.5, "park")}), {}, 8.0, 2.0, 88.0});
  v.push_back({State::stopping, Json::array({cmd(0.5, "slew", slew), cmd(3.0, "stop")}), {}, 3.3});
  v.push_back({State::acquiring, Json::array({cmd(0.5, "track", regulus)}), {}, 1.5});
  v.push_back({State::tracking, Json::array({cmd(0.5, "track", regulus)}), {}, 20.0});
  v.push_back({State::holding, Json::array({cmd(0.5, "stop")}), {}, 1.0});
  v.push_back({State::fault, Json::array({cmd(0.1, "stop")}), {{0.3, 0.1}, {0.7, 0.1}, {1.1, 0.1}, {1.5, 0.1}}, 2.5});
  v.push_back({State::estop, Json::array({cmd(0.5, "estop")}), {}, 1.0});
  return v;
}

/// The table in axis_supervisor.hpp: the state right after `command` in `from` (the mount at
/// speed in slewing, parking, stopping, acquiring and tracking; at rest otherwise), and whether
/// it is refused.
std::pair<State, bool> expected(State from, const std::string& command) {
  const bool braked_latch = from == State::estop, parked = from == State::parked;
  if (command == "slew") return braked_latch || parked ? std::pair{from, true} : std::pair{State::slewing, false};
  if (command == "park") return braked_latch || parked ? std::pair{from, true} : std::pair{State::parking, false};
  if (command == "stop") {
    if (braked_latch) return {from, true};
    if (parked) return {from, false};
    const bool at_speed = from == State::slewing || from == State::parking || from == State::stopping ||
                          from == State::acquiring || from == State::tracking;
    return {at_speed ? State::stopping : State::holding, false};
  }
  if (command == "estop") return {State::estop, false};
  if (command == "reset")
    return from == State::fault || from == State::estop ? std::pair{State::holding, false} : std::pair{from, true};
  if (command == "offset") return {from, from != State::tracking};
  if (command == "unpark") return parked ? std::pair{State::holding, false} : std::pair{from, true};
  if (command == "track") return braked_latch || parked ? std::pair{from, true} : std::pair{State::acquiring, false};
  return {from, false};  // controller, gains
}

}  // namespace

TEST(TransitionTable, EveryStateAndCommandGoesWhereTheTableSaysWithoutTrippingTheDrive) {
  spdlog::set_level(spdlog::level::err);
  const std::vector<std::pair<std::string, Json>> commands{
      {"slew", {{"az_deg", 95.0}, {"alt_deg", 50.0}}},
      {"park", Json::object()},
      {"stop", Json::object()},
      {"estop", Json::object()},
      {"reset", Json::object()},
      {"offset", {{"daz_arcsec", 30}, {"dalt_arcsec", -20}}},
      {"unpark", Json::object()},
      {"controller", {{"controller", "nbc-stsm"}}},
      {"gains", {{"controller", "idc"}, {"gains", {{"omega_rad_s", {4.0, 4.0}}}}}},
      {"track", {{"star", "Regulus"}, {"duration_s", 600}}},
  };
#if defined(__SANITIZE_ADDRESS__)
  const std::vector<std::string> laws{"nbc-stsm"};  // the ASan+UBSan run: one law
#else
  const std::vector<std::string>& laws = control::controller_names();
#endif
  int pairs = 0;
  for (const std::string& law : laws)
    for (const Recipe& rc : recipes())
      for (const auto& [name, args] : commands) {
        SCOPED_TRACE(law + ", " + supervisor::state_name(rc.state) + " + " + name);
        Json cmds = rc.before;
        cmds.push_back({{"t_s", rc.at_s}, {"name", name}, {"args", args}, {"id", "under-test"}});
        cmds.push_back({{"t_s", rc.at_s + 12.0}, {"name", "stop"}, {"id", "final-stop"}});
        const double end_s = rc.at_s + 16.0;
        const Scenario sc = timeline(law, cmds, end_s + 1.0, rc.az0, rc.alt0);
        const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
        ClosedLoop loop(sc, env(), none, law);
        std::size_t next_stall = 0;
        const long at = std::lround(rc.at_s / sc.step_s), n = std::lround(end_s / sc.step_s);
        for (long k = 0; k < n; ++k) {
          if (next_stall < rc.stalls.size() && rc.stalls[next_stall].first <= loop.t())
            loop.stall(rc.stalls[next_stall++].second);
          if (k == at) {
            ASSERT_EQ(loop.supervisor().state(), rc.state) << "the recipe did not reach its state";
          }
          loop.step();
          if (k == at) {
            const auto [to, refused] = expected(rc.state, name);
            EXPECT_EQ(loop.supervisor().state(), to) << supervisor::state_name(loop.supervisor().state());
            bool was_refused = false;
            for (const auto& a : loop.acks()) was_refused |= a.command_id == "under-test" && a.state == AckState::rejected;
            EXPECT_EQ(was_refused, refused);
          }
        }
        EXPECT_EQ(drive_trips(loop.events()), std::vector<std::string>{});
        int finals = 0;
        for (const auto& a : loop.acks())
          finals += a.command_id == "under-test" && supervisor::is_final(a.state);
        EXPECT_EQ(finals, 1);
        ++pairs;
      }
  std::printf("transition table: %d (law, state, command) runs\n", pairs);
}

// A stall beyond the watchdog during a park, a slew or a track, under every law: the controller
// holds the measured state through the brakes, the plant releases them, and the motion resumes
// from the measured state to its end (park and slew COMPLETE, each re-plan announced with its ETA;
// the track on target again), with no
// envelope trip.
TEST(StallRecovery, AParkSlewOrTrackUnderWayResumesAfterTheWatchdogWithoutATrip) {
  spdlog::set_level(spdlog::level::err);
  for (const std::string& law : control::controller_names())
    for (const std::string what : {"park", "slew", "track"}) {
      SCOPED_TRACE(law + " " + what);
      const Json args = what == "slew"    ? Json{{"az_deg", 110.0}, {"alt_deg", 60.0}}
                        : what == "track" ? Json{{"star", "Regulus"}, {"duration_s", 600}}
                                          : Json::object();
      const Scenario sc = timeline(law, Json::array({{{"t_s", 0.5}, {"name", what}, {"args", args}, {"id", "m"}}}), 60.0);
      const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
      ClosedLoop loop(sc, env(), none, law);
      for (long k = 0; k < sc.steps(); ++k) {
        if (k == 2500 || k == 4200) loop.stall(k == 2500 ? 0.3 : 0.08);  // mid-motion, twice
        loop.step();
      }
      EXPECT_EQ(drive_trips(loop.events()), std::vector<std::string>{});
      int watchdogs = 0, recovered = 0;
      for (const auto& e : loop.events()) {
        watchdogs += e.source == "lmt-plant" && e.code == "watchdog";
        recovered += e.code == "recovered";
      }
      EXPECT_EQ(watchdogs, 2);
      EXPECT_EQ(recovered, 2);
      if (what == "track") {
        EXPECT_EQ(loop.supervisor().state(), State::tracking);
        EXPECT_TRUE(loop.supervisor().status().on_target);
      } else {
        ASSERT_FALSE(loop.acks().empty());
        EXPECT_EQ(loop.acks().back().state, AckState::complete) << loop.acks().back().reason;
        EXPECT_EQ(loop.supervisor().state(), what == "park" ? State::parked : State::holding);
        // Each re-plan after the brakes' release was announced: the last ETA is when it completed.
        const AckRecord* last = nullptr;
        int announced = 0;
        for (const auto& a : loop.acks())
          if (a.command_id == "m" && a.state == AckState::in_progress) last = &a, ++announced;
        ASSERT_NE(last, nullptr);
        EXPECT_GE(announced, 3);  // the plan, and at least one re-plan per stall
        EXPECT_NEAR(last->t_s + last->expected_s, loop.acks().back().t_s, 0.002);
      }
    }
}

// Short stalls under the watchdog (the plant holds the last torque, no brake) every 0.7 s of a
// slew, under every law: no envelope trip.
TEST(ShortStall, StallsUnderTheWatchdogDuringASlewTripNothing) {
  spdlog::set_level(spdlog::level::err);
  for (const std::string& law : control::controller_names())
    for (const double gap : {0.01, 0.02, 0.03, 0.045}) {
      const Scenario sc = timeline(law, Json::array({{{"t_s", 0.5}, {"name", "slew"}, {"args", {{"az_deg", 107.0}, {"alt_deg", 43.0}}}, {"id", "m"}}}), 12.0);
      const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
      ClosedLoop loop(sc, env(), none, law);
      for (long k = 0; k < sc.steps(); ++k) {
        if (k % 700 == 300) loop.stall(gap);
        loop.step();
      }
      EXPECT_EQ(drive_trips(loop.events()), std::vector<std::string>{}) << law << " gap " << gap;
      EXPECT_EQ(loop.acks().back().state, AckState::complete) << law << " gap " << gap;
    }
}

// ---- acks that say when it is done (issue 23 item 5) -------------------------------------------

namespace {

const std::vector<std::string> kEtaStars{"Regulus", "Arcturus", "Spica", "Procyon", "Sirius"};

/// The acks of one command, in order.
std::vector<AckRecord> acks_of(const std::vector<AckRecord>& all, const std::string& id) {
  std::vector<AckRecord> v;
  for (const auto& a : all)
    if (a.command_id == id) v.push_back(a);
  return v;
}

/// ACCEPTED, then IN_PROGRESS (zero or more), then exactly one final ack, nothing after it.
::testing::AssertionResult well_formed(const std::vector<AckRecord>& v) {
  if (v.empty()) return ::testing::AssertionFailure() << "no ack";
  if (v.front().state != AckState::accepted)
    return ::testing::AssertionFailure() << "first " << supervisor::ack_state_name(v.front().state) << ": "
                                         << v.front().reason;
  for (std::size_t i = 1; i + 1 < v.size(); ++i)
    if (v[i].state != AckState::in_progress)
      return ::testing::AssertionFailure() << "ack " << i << " " << supervisor::ack_state_name(v[i].state)
                                           << " before the last";
  if (!supervisor::is_final(v.back().state)) return ::testing::AssertionFailure() << "no final ack";
  return ::testing::AssertionSuccess();
}

Json motion_args(const std::string& kind, std::mt19937& rng) {
  std::uniform_real_distribution<double> az(0, 360), alt(20, 85);
  if (kind == "slew") return {{"az_deg", az(rng)}, {"alt_deg", alt(rng)}};
  if (kind == "track") return {{"star", kEtaStars[rng() % kEtaStars.size()]}, {"duration_s", 900}};
  return Json::object();
}

}  // namespace

// Random slews, parks and tracks from random start states under every law, lockstep: each is
// ACCEPTED, IN_PROGRESS with the plan's ETA (also ControllerStatus.eta_s at that step), then
// COMPLETE; the ETA last announced is the time the motion took from that ack to COMPLETE, to
// 2 ms for a slew or park (COMPLETE at the plan's end) and, for a track, to the 0.15 s plus a
// quarter of the ETA: the join ends at its ETA, and a short, steep join may leave the law settling
// onto the target (within on_target_arcsec) after it.
TEST(EtaAcks, TheAnnouncedEtaIsTheTimeTheMotionTookAndIsInTheStatus) {
  spdlog::set_level(spdlog::level::err);
  const std::vector<std::string> kinds{"slew", "park", "track"};
  const auto laws = control::controller_names();
  double worst_fixed = 0, worst_track = 0;
  int n = 0, tracks = 0, tracks_within_2ms = 0;
  for (unsigned seed = 1; seed <= 24; ++seed) {
    std::mt19937 rng(seed);
    const std::string kind = kinds[seed % 3];
    const std::string law = laws[rng() % laws.size()];
    std::uniform_real_distribution<double> az0(-150, 150), alt0(20, 80);
    const Json args = motion_args(kind, rng);
    const Scenario sc = timeline(law, Json::array({{{"t_s", 0.5}, {"name", kind}, {"args", args}, {"id", "m"}}}), 400.0,
                                 kind == "park" ? az0(rng) / 10 : az0(rng), alt0(rng));
    SCOPED_TRACE(fmt::format("seed {} {} {} under {}", seed, kind, args.dump(), law));
    const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
    ClosedLoop loop(sc, env(), none, law);
    std::size_t seen = 0;
    double announced_at = -1, eta = 0;
    for (long k = 0; k < sc.steps(); ++k) {
      loop.step();
      const auto& all = loop.acks();
      for (; seen < all.size(); ++seen)
        if (all[seen].state == AckState::in_progress && all[seen].expected_s > 0) {
          announced_at = all[seen].t_s;
          eta = all[seen].expected_s;
          ASSERT_NEAR(loop.supervisor().status().eta_s, eta, 0.0011);  // everyone sees it
        }
      if (!all.empty() && supervisor::is_final(all.back().state)) break;
    }
    const auto v = acks_of(loop.acks(), "m");
    ASSERT_TRUE(well_formed(v));
    ASSERT_EQ(v.back().state, AckState::complete) << v.back().reason;
    ASSERT_GT(announced_at, 0) << "no IN_PROGRESS with an ETA";
    const double took = v.back().t_s - announced_at, err = std::abs(took - eta);
    if (kind == "track") {
      // The join ends at its ETA; a short, steep one may leave the law settling onto the target
      // for a while after it (a quarter of the ETA at most).
      EXPECT_LE(err, 0.15 + 0.25 * eta) << "took " << took << " s, announced " << eta << " s";
      worst_track = std::max(worst_track, err);
      tracks_within_2ms += err <= 0.002;
      ++tracks;
    } else {
      EXPECT_LE(err, 0.002) << "took " << took << " s, announced " << eta << " s";
      worst_fixed = std::max(worst_fixed, err);
    }
    EXPECT_EQ(loop.supervisor().status().eta_s, -1.0);  // nothing planned any more
    EXPECT_EQ(drive_trips(loop.events()), std::vector<std::string>{});
    ++n;
  }
  std::printf("eta acks: %d motions; |took - announced ETA| at most %.4f s (slew, park), %.4f s (track; %d of %d "
              "tracks within 2 ms)\n",
              n, worst_fixed, worst_track, tracks_within_2ms, tracks);
}

// A newer motion supersedes the older command, whose final ack says which: every ordered pair
// of slew, park and track, the second at a random instant within the first's motion.
TEST(EtaAcks, ANewerMotionSupersedesTheOlderCommandWithTheReason) {
  spdlog::set_level(spdlog::level::err);
  const std::vector<std::string> kinds{"slew", "park", "track"};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> when(0.6, 2.5);
  for (const auto& first : kinds)
    for (const auto& second : kinds) {
      const double t2 = 0.5 + when(rng);
      const Json cmds = Json::array({{{"t_s", 0.5}, {"name", first}, {"args", motion_args(first, rng)}, {"id", "a"}},
                                     {{"t_s", t2}, {"name", second}, {"args", motion_args(second, rng)}, {"id", "b"}}});
      SCOPED_TRACE(first + " then " + second + " at " + std::to_string(t2) + " s: " + cmds.dump());
      const Outcome o = run(timeline("idc", cmds, 120.0, 20.0, 40.0));
      const auto a = acks_of(o.acks, "a"), b = acks_of(o.acks, "b");
      ASSERT_TRUE(well_formed(a));
      ASSERT_TRUE(well_formed(b));
      EXPECT_EQ(a.back().state, AckState::superseded) << a.back().reason;
      // The reason names the newer command (a track by its target: the supervisor sees tracks, not their commands).
      EXPECT_NE(a.back().reason.find(second == "track" && first != "track" ? "new track" : "b"), std::string::npos)
          << a.back().reason;
      EXPECT_NEAR(a.back().t_s, t2, 0.3);  // when the newer one took over (a track: once its samples arrive)
      EXPECT_EQ(b.back().state, AckState::complete) << b.back().reason;
      EXPECT_EQ(drive_trips(o.events), std::vector<std::string>{});
    }
}

// An emergency stop, or a fault (the watchdog a fourth time within 10 minutes: STALL), fails the
// command under way with the reason.
TEST(EtaAcks, AnEstopOrAFaultFailsTheCommandWithTheReason) {
  spdlog::set_level(spdlog::level::err);
  std::mt19937 rng(11);
  for (const std::string kind : {"slew", "park", "track"})
    for (const bool estop : {true, false}) {
      Json cmds = Json::array({{{"t_s", 0.5}, {"name", kind}, {"args", motion_args(kind, rng)}, {"id", "m"}}});
      if (estop) cmds.push_back({{"t_s", 2.0}, {"name", "estop"}, {"id", "e"}});
      const Scenario sc = timeline("nbc-stsm", cmds, 20.0, 20.0, 40.0);
      SCOPED_TRACE(kind + (estop ? " then estop" : " then four stalls"));
      const auto none = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
      ClosedLoop loop(sc, env(), none, "nbc-stsm");
      for (long k = 0; k < sc.steps(); ++k) {
        if (!estop && (k == 1000 || k == 1400 || k == 1800 || k == 2200)) loop.stall(0.1);
        loop.step();
      }
      const auto v = acks_of(loop.acks(), "m");
      ASSERT_TRUE(well_formed(v));
      EXPECT_EQ(v.back().state, AckState::failed) << v.back().reason;
      std::string why = v.back().reason;
      std::transform(why.begin(), why.end(), why.begin(), [](unsigned char c) { return std::tolower(c); });
      EXPECT_NE(why.find(estop ? "emergency stop" : "stall"), std::string::npos) << v.back().reason;
    }
}

// A timeline's track takes coordinates as astronomers write them ("ra"/"dec", "frame"), as the
// operator command does: apparent ones are the sky at the instant the command is due (the sim's
// clock), so the JNow place of Regulus's position then is tracked as that position; a bad form is
// refused naming the field and nothing is tracked.
TEST(TimelineTrack, CoordinatesAsWrittenAndApparentOnesAtTheCommandsInstant) {
  const astro::Star& cat = env().catalogue.find("Regulus");
  const astro::Star icrs = astro::star_from_radec(cat.ra_rad * 180 / std::numbers::pi, cat.dec_rad * 180 / std::numbers::pi);
  const double ra = icrs.ra_rad * 180 / std::numbers::pi, dec = icrs.dec_rad * 180 / std::numbers::pi;
  const TimeNs due = parse_utc_iso8601("2023-03-02T04:00:00Z") + seconds_to_ns(0.5);
  const astro::RaDec jnow = astro::jnow_from_icrs(icrs, due);
  const Json cmds = Json::array(
      {{{"t_s", 0.2}, {"name", "track"}, {"args", {{"ra", "25h"}, {"dec", 0}}}, {"id", "bad"}},
       {{"t_s", 0.3}, {"name", "track"}, {"args", {{"ra", "10h"}, {"ra_deg", 150}, {"dec", 0}}}, {"id", "both"}},
       {{"t_s", 0.5},
        {"name", "track"},
        {"args",
         {{"ra", astro::format_ra(jnow.ra_rad * 180 / std::numbers::pi, 4, astro::Sexagesimal::colons)},
          {"dec", astro::format_dec(jnow.dec_rad * 180 / std::numbers::pi, 3)},
          {"frame", "apparent"},
          {"duration_s", 600}}},
        {"id", "jnow"}}});
  const Scenario sc = timeline("idc", cmds, 1.0);
  ClosedLoop loop(sc, env(), astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s), "idc");
  for (long k = 0; k < sc.steps(); ++k) loop.step();
  const Outcome o{loop.events(), loop.acks(), {}};
  const auto first = [&](const std::string& id) {
    for (const auto& a : o.acks)
      if (a.command_id == id) return a;
    ADD_FAILURE() << "no ack of " << id;
    return AckRecord{};
  };
  EXPECT_EQ(first("bad").state, AckState::rejected);
  EXPECT_EQ(first("bad").reason.rfind("track.ra: '25h' is not a right ascension: hours 25 are not < 24", 0), 0u)
      << first("bad").reason;
  EXPECT_EQ(first("both").state, AckState::rejected);
  EXPECT_NE(first("both").reason.find("track.ra: give \"ra\" or \"ra_deg\", not both"), std::string::npos);
  EXPECT_EQ(first("jnow").state, AckState::accepted) << first("jnow").reason;
  // The ICRS position it became, as the status names the target (4 decimals of a degree).
  EXPECT_EQ(loop.status().target, fmt::format("RA {:.4f} Dec {:+.4f}", ra, dec));
}

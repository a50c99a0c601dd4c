// The supervisor's transition table as data (common/supervisor/transitions.hpp) and the plant's
// liveliness (plant_liveliness.hpp). Every pair of states is generated from the table itself:
// each allowed one is entered, each refused one brakes loudly (FAULT, or ESTOP kept; a critical
// log line and one ERROR Event) and only an operator's command releases it. A refused transition
// inside a control step, a TrackReference sample or a command is answered braked, dropped, or
// FAILED once. The README shows the table the code has. The liveliness class: properties over
// random sequences of writer counts and own stalls.
#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <functional>
#include <numbers>
#include <random>
#include <sstream>

#include "sim/simulation.hpp"
#include "supervisor/axis_supervisor.hpp"
#include "supervisor/plant_liveliness.hpp"
#include "supervisor/transitions.hpp"

namespace lmt::supervisor {
/// Reaches inside the supervisor to put it in any state and ask for any change (the table's
/// pairs that no command or step would ask for).
struct AxisSupervisorProbe {
  static void force(AxisSupervisor& s, State st) { s.state_ = st; }
  static void enter(AxisSupervisor& s, State to) { s.enter(to, "asked by the test"); }
};
}  // namespace lmt::supervisor

using namespace lmt;
using namespace lmt::supervisor;

namespace {

constexpr double kRad = std::numbers::pi / 180.0;
constexpr TimeNs kStart = 1'677'729'600'000'000'000;  // 2023-03-02T04:00:00Z
using Probe = AxisSupervisorProbe;

const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

/// A supervisor fed states at rest by hand (no plant): what it answers, says and acknowledges.
struct Bench : Outputs {
  struct Ev {
    Severity severity;
    std::string code, text;
  };
  Clock clock{Clock::Source::sim};
  std::vector<Ack> acks;
  CommandDesk desk{[this](const Ack& a) { acks.push_back(a); }, clock};
  model::MountModel model{env().telescope.params};
  AxisSupervisor sup{config::supervisor_config(env(), nullptr), model, desk, *this};
  std::vector<Ev> events;
  std::vector<Status> statuses;
  std::function<void()> at_next_status;  ///< run once, inside the next status the supervisor publishes
  std::uint64_t seq = 0;
  int n_commands = 0;

  void event(TimeNs, Severity s, const std::string& code, const std::string& text) override {
    events.push_back({s, code, text});
  }
  void status(const Status& s) override {
    statuses.push_back(s);
    if (at_next_status) std::exchange(at_next_status, nullptr)();
  }
  Measured at_rest() {
    Measured m;
    m.t_ns = kStart + static_cast<TimeNs>(seq) * 1'000'000;
    m.seq = seq++;
    m.x = {{30 * kRad, 40 * kRad}, {0, 0}};
    return m;
  }
  Drive step() {
    const auto a = sup.step(at_rest(), true);
    EXPECT_EQ(a.outcome, AxisSupervisor::Outcome::answered);
    return a.drive;
  }
  std::string command(const std::string& name, const Json& args = Json::object()) {
    const std::string id = "c" + std::to_string(++n_commands);
    desk.handle(id, "operator", name, args.dump());
    return id;
  }
  std::vector<Ack> acks_of(const std::string& id) const {
    std::vector<Ack> v;
    std::copy_if(acks.begin(), acks.end(), std::back_inserter(v), [&](const Ack& a) { return a.command_id == id; });
    return v;
  }
  std::vector<Ev> events_of(const std::string& code) const {
    std::vector<Ev> v;
    std::copy_if(events.begin(), events.end(), std::back_inserter(v), [&](const Ev& e) { return e.code == code; });
    return v;
  }
};

/// The critical lines the default logger writes while it lives.
struct CriticalLines {
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
  CriticalLines() {
    sink->set_level(spdlog::level::critical);
    spdlog::default_logger()->sinks().push_back(sink);
  }
  ~CriticalLines() {
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::find(sinks.begin(), sinks.end(), sink));
  }
  std::vector<std::string> lines() { return sink->last_formatted(); }
};

std::string pair_name(State from, State to) { return std::string(state_name(from)) + " -> " + state_name(to); }

}  // namespace

// ---- the table --------------------------------------------------------------------------------

TEST(SupervisorTable, EveryPairIsAllowedExactlyWhenTheTableListsItWithItsReason) {
  std::size_t allowed = 0;
  for (State from : kAllStates)
    for (State to : kAllStates) {
      const auto n = std::count_if(std::begin(kTransitions), std::end(kTransitions),
                                   [&](const Transition& t) { return t.from == from && t.to == to; });
      ASSERT_LE(n, 1) << pair_name(from, to);
      EXPECT_EQ(transition_allowed(from, to), n == 1) << pair_name(from, to);
      if (const Transition* t = find_transition(from, to)) {
        EXPECT_EQ(t->from, from);
        EXPECT_EQ(t->to, to);
        EXPECT_GT(std::string(t->why).size(), 3u) << pair_name(from, to);
        ++allowed;
      }
    }
  EXPECT_EQ(allowed, std::size(kTransitions));
  EXPECT_LT(allowed, kStateCount * kStateCount);  // some pairs are refused: the table is not "anything goes"
}

// The README shows the table the code has (paste the expected text printed on failure).
TEST(SupervisorTable, TheReadmeShowsTheTableOfTheCode) {
  std::ifstream in(std::string(LMT_SOURCE_DIR) + "/common/supervisor/README.md");
  ASSERT_TRUE(in) << "common/supervisor/README.md not found";
  std::stringstream text;
  text << in.rdbuf();
  const std::string readme = text.str();
  const std::string begin = "<!-- transitions_markdown() begin -->\n", end = "<!-- transitions_markdown() end -->";
  const auto b = readme.find(begin), e = readme.find(end);
  ASSERT_NE(b, std::string::npos) << "README.md: no '" << begin << "'";
  ASSERT_NE(e, std::string::npos) << "README.md: no '" << end << "'";
  ASSERT_LT(b, e);
  EXPECT_EQ(readme.substr(b + begin.size(), e - b - begin.size()), transitions_markdown())
      << "common/supervisor/README.md: put between the markers:\n"
      << transitions_markdown();
  // Every arrow of its diagram is a transition of the table.
  const auto m = readme.find("```mermaid\n"), m_end = readme.find("```\n", m + 4);
  ASSERT_NE(m, std::string::npos);
  std::istringstream diagram(readme.substr(m, m_end - m));
  int arrows = 0;
  for (std::string line; std::getline(diagram, line);) {
    std::istringstream words(line);
    std::string from, arrow, to;
    if (!(words >> from >> arrow >> to) || arrow != "-->" || from == "[*]") continue;
    if (to.back() == ':') to.pop_back();
    const auto state = [](const std::string& name) -> std::optional<State> {
      for (State s : kAllStates)
        if (name == state_name(s)) return s;
      return std::nullopt;
    };
    ASSERT_TRUE(state(from) && state(to)) << line;
    EXPECT_TRUE(transition_allowed(*state(from), *state(to))) << "README diagram: " << line;
    ++arrows;
  }
  EXPECT_GT(arrows, 20);
}

// ---- the supervisor checks it -----------------------------------------------------------------

TEST(SupervisorTransitions, EveryAllowedTransitionIsEntered) {
  for (const Transition& t : kTransitions) {
    SCOPED_TRACE(pair_name(t.from, t.to));
    Bench b;
    b.step();
    Probe::force(b.sup, t.from);
    ASSERT_NO_THROW(Probe::enter(b.sup, t.to));
    EXPECT_EQ(b.sup.state(), t.to);
    ASSERT_FALSE(b.statuses.empty());
    EXPECT_EQ(b.statuses.back().state, t.to);
    EXPECT_TRUE(b.events_of("illegal_transition").empty());
  }
}

// Every pair the table does not have: loud (one critical line, one ERROR Event naming both states),
// braked at once (FAULT; from ESTOP, ESTOP kept), nothing followed, and only an operator's
// command releases it.
TEST(SupervisorTransitions, EveryRefusedTransitionBrakesLoudlyUntilAnOperatorsCommand) {
  std::size_t refused = 0;
  for (State from : kAllStates)
    for (State to : kAllStates) {
      if (transition_allowed(from, to)) continue;
      ++refused;
      SCOPED_TRACE(pair_name(from, to));
      Bench b;
      b.step();
      Probe::force(b.sup, from);
      CriticalLines critical;
      try {
        Probe::enter(b.sup, to);
        ADD_FAILURE() << "entered";
      } catch (const IllegalTransition& e) {
        EXPECT_EQ(e.from, from);
        EXPECT_EQ(e.to, to);
      }
      const State braked = from == State::estop ? State::estop : State::fault;
      EXPECT_EQ(b.sup.state(), braked);
      const auto ev = b.events_of("illegal_transition");
      ASSERT_EQ(ev.size(), 1u);
      EXPECT_EQ(ev[0].severity, Severity::error);
      EXPECT_NE(ev[0].text.find("illegal transition " + pair_name(from, to)), std::string::npos) << ev[0].text;
      const auto lines = critical.lines();
      ASSERT_EQ(lines.size(), 1u);
      EXPECT_NE(lines[0].find("illegal transition " + pair_name(from, to)), std::string::npos) << lines[0];
      const Status& st = b.sup.status();
      EXPECT_EQ(st.mode, Mode::fault);
      EXPECT_LT(st.eta_s, 0);  // no motion
      EXPECT_TRUE(st.target.empty());
      EXPECT_EQ(st.track_id, 0u);
      if (braked == State::fault) {
        EXPECT_EQ(st.fault_code, FaultCode::none);
      }
      for (int k = 0; k < 5; ++k) {
        const Drive d = b.step();
        EXPECT_FALSE(d.enable);
        EXPECT_FALSE(d.clear_fault);
        EXPECT_EQ(d.estop, braked == State::estop);
        EXPECT_EQ(d.tau, Eigen::Vector2d::Zero());
        EXPECT_EQ(b.sup.state(), braked);
      }
      const std::string reset = b.command("reset");
      ASSERT_EQ(b.acks_of(reset).back().state, AckState::complete);
      EXPECT_EQ(b.sup.state(), State::holding);
    }
  EXPECT_EQ(refused, kStateCount * kStateCount - std::size(kTransitions));
}

// The supervisor's own logic asking for a change the table lacks, from inside a control step (at
// the status it publishes there): that step's answer already has the brakes on, and so do the
// next; the slew under way ends FAILED, once.
TEST(SupervisorTransitions, ARefusedTransitionInAControlStepIsAnsweredWithTheBrakesOn) {
  Bench b;
  b.step();
  const std::string slew = b.command("slew", {{"az_deg", 60}, {"alt_deg", 50}});
  ASSERT_EQ(b.sup.state(), State::slewing);
  Drive d;
  for (int k = 0; k < 10; ++k) d = b.step();
  ASSERT_TRUE(d.enable);
  b.at_next_status = [&] { Probe::enter(b.sup, State::idle); };
  for (int k = 0; k < 200 && b.at_next_status; ++k) d = b.step();
  ASSERT_FALSE(b.at_next_status) << "no status published";
  EXPECT_FALSE(d.enable);
  EXPECT_EQ(d.tau, Eigen::Vector2d::Zero());
  EXPECT_EQ(b.sup.state(), State::fault);
  EXPECT_EQ(b.events_of("illegal_transition").size(), 1u);
  for (int k = 0; k < 10; ++k) EXPECT_FALSE(b.step().enable);
  const auto acks = b.acks_of(slew);
  ASSERT_FALSE(acks.empty());
  EXPECT_EQ(acks.back().state, AckState::failed);
  EXPECT_EQ(std::count_if(acks.begin(), acks.end(), [](const Ack& a) { return is_final(a.state); }), 1);
}

TEST(SupervisorTransitions, ARefusedTransitionOnATrackSampleDropsItBraked) {
  Bench b;
  b.step();
  TrackSample s;
  s.track_id = static_cast<std::uint64_t>(kStart);
  s.t_ns = kStart;
  s.q = {31 * kRad, 40 * kRad};
  s.target = "test star";
  b.at_next_status = [&] { Probe::enter(b.sup, State::idle); };  // at acquiring's status
  EXPECT_NO_THROW(b.sup.reference(s));
  EXPECT_EQ(b.sup.state(), State::fault);
  EXPECT_EQ(b.events_of("illegal_transition").size(), 1u);
  EXPECT_FALSE(b.step().enable);
}

// A command whose handler meets a refused transition is answered FAILED with the reason, once
// (a long one too, whose FAILED the supervisor gave as it braked).
TEST(SupervisorTransitions, ARefusedTransitionInACommandFailsItOnce) {
  for (const std::string name : {"slew", "park", "stop"}) {
    SCOPED_TRACE(name);
    Bench b;
    b.step();
    b.at_next_status = [&] { Probe::enter(b.sup, State::idle); };
    const std::string id =
        b.command(name, name == "slew" ? Json{{"az_deg", 60}, {"alt_deg", 50}} : Json::object());
    const auto acks = b.acks_of(id);
    ASSERT_EQ(acks.size(), 1u);
    EXPECT_EQ(acks[0].state, AckState::failed);
    EXPECT_NE(acks[0].reason.find("illegal transition"), std::string::npos) << acks[0].reason;
    EXPECT_EQ(acks[0].sender, "operator");
    EXPECT_EQ(b.sup.state(), State::fault);
    EXPECT_FALSE(b.step().enable);
  }
}

TEST(CommandDesk, ALongHandlerThatThrowsAfterItsFinalAnswerIsNotAnsweredAgain) {
  Clock clock{Clock::Source::sim};
  std::vector<Ack> acks;
  CommandDesk desk([&](const Ack& a) { acks.push_back(a); }, clock);
  desk.own_long("go", [&](const std::string& id, const Json&) -> double {
    desk.ack(id, AckState::failed, "braked");
    throw std::logic_error("after its answer");
  });
  desk.handle("1", "A", "go", "{}");
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].state, AckState::failed);
  EXPECT_EQ(acks[0].reason, "braked");
  EXPECT_EQ(acks[0].sender, "A");
  EXPECT_TRUE(desk.remembers("1"));  // reusing its id is still refused
  // A long handler that throws without an answer is answered FAILED, as before.
  desk.own_long("fail", [](const std::string&, const Json&) -> double { throw std::logic_error("broken"); });
  desk.handle("2", "A", "fail", "{}");
  ASSERT_EQ(acks.size(), 2u);
  EXPECT_EQ(acks[1].state, AckState::failed);
  EXPECT_EQ(acks[1].reason, "broken");
}

// ---- the plant's liveliness -------------------------------------------------------------------

TEST(PlantLiveliness, StartsUnseenAndNothingIsLostBeforeAWriterWasAlive) {
  PlantLiveliness p;
  EXPECT_EQ(p.state(), PlantLiveliness::State::unseen);
  EXPECT_EQ(p.update(0, 0), PlantLiveliness::Change::none);
  EXPECT_EQ(p.state(), PlantLiveliness::State::unseen);
  EXPECT_EQ(p.update(1, 1), PlantLiveliness::Change::none);
  EXPECT_EQ(p.state(), PlantLiveliness::State::alive);
  EXPECT_EQ(p.update(0, 2), PlantLiveliness::Change::lost);
  EXPECT_EQ(p.state(), PlantLiveliness::State::lost);
  EXPECT_EQ(p.update(1, 3), PlantLiveliness::Change::back);
  EXPECT_EQ(p.state(), PlantLiveliness::State::alive);
}

TEST(PlantLiveliness, ANegativeCountIsRefusedNamingTheFieldAndChangesNothing) {
  PlantLiveliness p;
  p.update(1, 0);
  try {
    p.update(-1, 1);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("writers alive -1; allowed 0 or more"), std::string::npos) << e.what();
  }
  EXPECT_EQ(p.state(), PlantLiveliness::State::alive);
  EXPECT_EQ(p.writers(), 1);
}

// Random writer counts and own stalls at random times: changes alternate lost, back, ... from
// lost; a lost plant is reported exactly when a lapse is seen while alive and not excused, a
// return exactly when a writer is seen while lost; a lapse within the grace of an own stall is
// never reported and leaves the state alive; the grace lasts kOwnStallGrace_s unless another
// change is taken; alive exactly while a writer is counted.
TEST(PlantLiveliness, RandomSequencesReportEveryLossAndReturnOnceAndNeverAnExcusedLapse) {
  using S = PlantLiveliness::State;
  using C = PlantLiveliness::Change;
  const std::int64_t grace_ns = seconds_to_ns(PlantLiveliness::kOwnStallGrace_s);
  int lost = 0, back = 0, excused_lapses = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<std::int64_t> dt(0, 1'500'000'000);
    std::uniform_int_distribution<int> count(0, 2), one_in(0, 5);
    PlantLiveliness p;
    std::int64_t now = 0;
    std::optional<std::int64_t> grace_end;  // of the last own stall, while no change was taken since
    C last = C::none;
    for (int k = 0; k < 3000; ++k) {
      now += dt(rng);
      if (one_in(rng) == 0) {
        p.own_stall(now);
        grace_end = now + grace_ns;
        continue;
      }
      const int w = count(rng);
      const S before = p.state();
      const int writers_before = p.writers();
      const bool excused = p.excused(now);
      ASSERT_EQ(excused, grace_end && now < *grace_end) << "seed " << seed << " step " << k;
      const C c = p.update(w, now);
      const bool lapse = w == 0 && before == S::alive;
      const bool taken = w != writers_before && !(w == 0 && excused);
      if (taken) grace_end.reset();
      ASSERT_EQ(c == C::lost, lapse && !excused) << "seed " << seed << " step " << k;
      ASSERT_EQ(c == C::back, w > 0 && before == S::lost) << "seed " << seed << " step " << k;
      if (c != C::none) {
        ASSERT_NE(c, last) << "changes alternate";
        if (last == C::none) {
          ASSERT_EQ(c, C::lost) << "the first change is a loss";
        }
        last = c;
        (c == C::lost ? lost : back)++;
      }
      if (lapse && excused) {
        ++excused_lapses;
        ASSERT_EQ(p.state(), S::alive);
        ASSERT_EQ(p.writers(), writers_before);
      }
      ASSERT_EQ(p.state() == S::alive, p.writers() > 0);
      ASSERT_EQ(p.state() == S::lost, last == C::lost);
      if (p.update(p.writers(), now) != C::none) FAIL() << "the same count again changed something";
    }
  }
  // The sequences reach every case.
  EXPECT_GT(lost, 100);
  EXPECT_GT(back, 100);
  EXPECT_GT(excused_lapses, 20);
}

// After its own stall while alive: a lapse seen any time before the grace's end is excused, and
// one seen at or after it is a loss, wherever the stall and the lapse fall.
TEST(PlantLiveliness, AnOwnStallExcusesALapseUntilTheGraceEndsAndNotAfter) {
  const std::int64_t grace_ns = seconds_to_ns(PlantLiveliness::kOwnStallGrace_s);
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::int64_t> at(1, 1'000'000'000'000), within(0, grace_ns - 1);
  for (int k = 0; k < 500; ++k) {
    PlantLiveliness p;
    const std::int64_t t = at(rng);
    p.update(1, t - 1);
    p.own_stall(t);
    const std::int64_t lapse = t + within(rng);
    ASSERT_EQ(p.update(0, lapse), PlantLiveliness::Change::none);
    ASSERT_EQ(p.state(), PlantLiveliness::State::alive);
    ASSERT_EQ(p.update(1, lapse + 1), PlantLiveliness::Change::none);  // it was alive all along
    ASSERT_EQ(p.update(0, t + grace_ns - 1), PlantLiveliness::Change::none);
    ASSERT_EQ(p.update(0, t + grace_ns), PlantLiveliness::Change::lost);
  }
}

// The mount's supervisor without transport (common/supervisor): every transition of its table,
// every refusal (a rejected command changes nothing), and properties over random command
// sequences: the mount never leaves the soft limits, |tau| never exceeds u_max, an estop brakes
// within one step, every command gets exactly one final acknowledgement.
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <map>
#include <numbers>
#include <random>

#include "plant/interlock.hpp"
#include "sim/simulation.hpp"
#include "astro/sky.hpp"
#include "supervisor/axis_supervisor.hpp"

using namespace lmt;
using namespace lmt::supervisor;

namespace {

constexpr double kRad = std::numbers::pi / 180.0;
constexpr double kArcsec = kRad / 3600.0;
constexpr TimeNs kStart = 1'677'729'600'000'000'000;  // 2023-03-02T04:00:00Z

const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

bool final_state(AckState s) { return is_final(s); }

/// The supervisor, the plant and its interlock in one process, as lmt-sim wires them, with
/// commands, track samples and plant faults injected by the test.
struct Rig : Outputs {
  struct Ev {
    Severity severity;
    std::string code, text;
  };
  Clock clock{Clock::Source::sim};
  CommandDesk desk{[this](const Ack& a) { acks.push_back(a); }, clock};
  model::MountModel model{env().telescope.params};
  AxisSupervisor sup;
  plant::MountPlant plant;
  plant::Interlock interlock{true};
  std::vector<Ack> acks;
  std::vector<Ev> events;
  std::vector<Status> statuses;
  Drive last;
  int n_commands = 0;
  std::uint64_t track_id = 0;

  explicit Rig(const model::AxisState& x0 = {{30 * kRad, 40 * kRad}, {0, 0}},
               std::shared_ptr<const astro::PointingModel> pointing = nullptr)
      : sup(
            [&] {
              auto c = config::supervisor_config(env(), nullptr);
              if (pointing) c.pointing_model = pointing;
              return c;
            }(),
            model, desk, *this),
        plant(env().telescope.params, {}, x0) {
    const motion::SoftLimits lim(env().telescope.limits);
    interlock.set_end_stops(lim.end_stop_lo(), lim.end_stop_hi());
  }
  void event(TimeNs, Severity s, const std::string& code, const std::string& text) override {
    events.push_back({s, code, text});
  }
  void status(const Status& s) override { statuses.push_back(s); }

  TimeNs now() const { return kStart + seconds_to_ns(plant.t()); }
  Measured measured() {
    Measured m;
    m.t_ns = now();
    m.seq = static_cast<std::uint64_t>(plant.steps());
    m.x = plant.measure();
    m.fault = interlock.fault().latched();
    m.fault_code = interlock.fault().code;
    m.fault_reason = interlock.fault().reason;
    m.operator_needed = interlock.fault().operator_needed;
    m.commands_received = m.seq;
    m.braked = interlock.braked();
    return m;
  }
  void step() {
    interlock.set_time(plant.t());
    const auto a = sup.step(measured(), true);
    ASSERT_EQ(a.outcome, AxisSupervisor::Outcome::answered);
    last = a.drive;
    interlock.apply({a.drive.tau, a.drive.enable, a.drive.clear_fault, a.drive.estop});
    if (interlock.braked()) plant.step_braked();
    else {
      plant.step(interlock.torque());
      interlock.check_end_stops(plant.true_state().q, plant.true_state().qd);
    }
  }
  void run(double seconds) {
    const long n = std::lround(seconds / 0.001);
    for (long k = 0; k < n; ++k) step();
  }
  /// Sends a command; returns the acks it got at once.
  std::vector<Ack> command(const std::string& name, const Json& args = Json::object()) {
    const std::string id = "c" + std::to_string(++n_commands);
    const std::size_t before = acks.size();
    // The plant hears the operator itself, as lmt-plant and lmt-sim's ClosedLoop do.
    std::string why;
    interlock.operator_command(config::drive_action(name, args.dump(), env(), why),
                               config::operator_label(name, id, "operator"));
    desk.handle(id, "operator", name, args.dump());
    return {acks.begin() + static_cast<long>(before), acks.end()};
  }
  std::vector<AckState> acks_of(const std::string& id) const {
    std::vector<AckState> v;
    for (const auto& a : acks)
      if (a.command_id == id) v.push_back(a.state);
    return v;
  }
  bool has_event(const std::string& code) const {
    for (const auto& e : events)
      if (e.code == code) return true;
    return false;
  }
  /// A track at constant rates from (az, alt) now, `seconds` long, samples up to `until_s` fed.
  void feed_track(double az_deg, double alt_deg, double daz_deg_s, double dalt_deg_s, double from_s, double until_s,
                  bool last_at_until = false, std::uint64_t id = 0) {
    if (id == 0) id = track_id;
    for (int k = static_cast<int>(std::lround(from_s / 0.1)); k <= std::lround(until_s / 0.1); ++k) {
      TrackSample s;
      s.track_id = id;
      s.seq = static_cast<std::uint64_t>(k);
      const double t = k * 0.1;
      s.t_ns = static_cast<TimeNs>(id) + seconds_to_ns(t);
      s.q = {(az_deg + daz_deg_s * t) * kRad, (alt_deg + dalt_deg_s * t) * kRad};
      s.qd = {daz_deg_s * kRad, dalt_deg_s * kRad};
      s.target = "test star";
      s.last = last_at_until && k == std::lround(until_s / 0.1);
      sup.reference(s);
    }
  }
  std::uint64_t new_track() { return track_id = static_cast<std::uint64_t>(now()); }
};

/// A rejected command changes nothing: state, status and the mount's motion are as before.
void expect_refused(Rig& rig, const std::string& name, const Json& args, const std::string& needle) {
  const State before = rig.sup.state();
  const Status st = rig.sup.status();
  const auto acks = rig.command(name, args);
  ASSERT_EQ(acks.size(), 1u) << name;
  EXPECT_EQ(acks[0].state, AckState::rejected) << name;
  EXPECT_NE(acks[0].reason.find(needle), std::string::npos) << acks[0].reason;
  EXPECT_EQ(rig.sup.state(), before) << name;
  const Status after = rig.sup.status();
  EXPECT_EQ(after.target, st.target);
  EXPECT_EQ(after.offset_arcsec, st.offset_arcsec);
  EXPECT_EQ(after.controller, st.controller);
}

}  // namespace

TEST(Supervisor, StartsIdleBrakedAndRefusesWhatNeedsAState) {
  Rig rig;
  EXPECT_EQ(rig.sup.state(), State::idle);
  expect_refused(rig, "slew", {{"az_deg", 40}, {"alt_deg", 40}}, "no AxisState");
  rig.step();
  EXPECT_FALSE(rig.last.enable);
  EXPECT_TRUE(rig.interlock.braked());
}

TEST(Supervisor, SlewThenHoldingAnswersAcceptedInProgressComplete) {
  Rig rig;
  rig.step();
  const auto a = rig.command("slew", {{"az_deg", 32}, {"alt_deg", 41}});
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].state, AckState::accepted);
  EXPECT_EQ(a[1].state, AckState::in_progress);
  EXPECT_GT(a[1].expected_duration_s, 1.0);
  EXPECT_EQ(rig.sup.state(), State::slewing);
  EXPECT_EQ(rig.sup.mode(), Mode::slewing);
  rig.run(a[1].expected_duration_s + 0.01);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::complete);
  rig.run(2.0);
  EXPECT_NEAR(rig.plant.true_state().q[0], 32 * kRad, 1 * kArcsec);
  EXPECT_NEAR(rig.plant.true_state().q[1], 41 * kRad, 1 * kArcsec);
}

// With a pointing model a slew's az/alt are on the sky: the mount goes to the model's axis angles
// of them; park is an axis angle and goes where it always does; a sky position whose axis angle
// lies outside the soft limits is refused naming the model.
TEST(Supervisor, WithAPointingModelASlewGoesToTheAxisAnglesOfItsSkyPositionAndParkDoesNot) {
  const auto pm = std::make_shared<const astro::PointingModel>(
      astro::PointingModel("test mount", {{"IA", 60.0}, {"IE", -30.0}, {"AN", 20.0}, {"TF", 15.0}}));
  Rig rig({{30 * kRad, 40 * kRad}, {0, 0}}, pm);
  rig.step();
  const auto a = rig.command("slew", {{"az_deg", 32}, {"alt_deg", 41}});
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(rig.sup.status().target, "az 32.0000 alt 41.0000");
  rig.run(a[1].expected_duration_s + 2.0);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::complete);
  const astro::AzEl q = pm->sky_to_axis({32 * kRad, 41 * kRad});
  EXPECT_GT(std::abs(q.az_rad - 32 * kRad), 50 * kArcsec);  // the model moves it by about a minute of arc
  EXPECT_NEAR(rig.plant.true_state().q[0], q.az_rad, 1 * kArcsec);
  EXPECT_NEAR(rig.plant.true_state().q[1], q.el_rad, 1 * kArcsec);
  // IE = -30" and AN = 20": near the sky's zenith the axis angle is beyond the 90 deg soft limit.
  const double zenith_axis_deg = pm->sky_to_axis({10 * kRad, 90 * kRad}).el_rad / kRad;
  EXPECT_GT(zenith_axis_deg, 90.0);
  expect_refused(rig, "slew", {{"az_deg", 10}, {"alt_deg", 90}},
                 fmt::format("slew: alt 90 deg on the sky is the axis angle {:.6f} deg after the pointing model "
                             "'test mount', outside the soft limits [0, 90] deg",
                             zenith_axis_deg));
  const auto p = rig.command("park");
  ASSERT_EQ(p.size(), 2u);
  rig.run(p[1].expected_duration_s + 2.0);
  EXPECT_NEAR(rig.plant.true_state().q[1], env().telescope.limits.park_deg[1] * kRad, 1 * kArcsec);
}

TEST(Supervisor, AStopDuringASlewDeceleratesToRestAndFailsTheSlew) {
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 40}, {"alt_deg", 40}});
  rig.run(1.5);
  rig.command("stop");
  EXPECT_EQ(rig.sup.state(), State::stopping);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::failed);
  rig.run(5.0);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_LT(rig.plant.true_state().qd.norm(), 1e-4);
}

TEST(Supervisor, AStopWhileIdleHoldsWhereTheMountIs) {
  Rig rig;
  rig.step();
  rig.command("stop");
  EXPECT_EQ(rig.sup.state(), State::holding);
  rig.run(0.5);
  EXPECT_NEAR(rig.plant.true_state().q[0], 30 * kRad, 1 * kArcsec);
}

TEST(Supervisor, ParkRefusesMotionUntilUnpark) {
  Rig rig;
  rig.step();
  rig.command("park");
  EXPECT_EQ(rig.sup.state(), State::parking);
  expect_refused(rig, "unpark", Json::object(), "still slewing to the park position");
  rig.run(40.0);
  ASSERT_EQ(rig.sup.state(), State::parked);
  const Eigen::Vector2d park = env().telescope.limits.park_deg * kRad;
  EXPECT_LT((rig.plant.true_state().q - park).cwiseAbs().maxCoeff(), 0.5 * kArcsec);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::complete);
  EXPECT_TRUE(rig.sup.status().parked);
  expect_refused(rig, "slew", {{"az_deg", 10}, {"alt_deg", 40}}, "send 'unpark' first");
  expect_refused(rig, "park", Json::object(), "already parked");
  // A track is not followed while parked.
  rig.new_track();
  rig.feed_track(10, 40, 0.01, 0, 0, 5);
  EXPECT_EQ(rig.sup.state(), State::parked);
  rig.command("unpark");
  EXPECT_EQ(rig.sup.state(), State::holding);
  expect_refused(rig, "unpark", Json::object(), "not parked");
}

TEST(Supervisor, AnEmergencyStopBrakesWithinOneStepAndRefusesMotionUntilReset) {
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 40}, {"alt_deg", 40}});
  rig.run(1.0);
  ASSERT_GT(rig.plant.true_state().qd.norm(), 1e-3);
  rig.command("estop");
  EXPECT_EQ(rig.sup.state(), State::estop);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::failed);
  rig.step();
  EXPECT_FALSE(rig.last.enable);
  EXPECT_TRUE(rig.last.estop);
  EXPECT_TRUE(rig.interlock.braked());
  EXPECT_EQ(rig.interlock.fault().code, FaultCode::estop);
  EXPECT_EQ(rig.plant.true_state().qd.norm(), 0.0);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::estop);
  for (const char* c : {"slew", "park", "stop"}) {
    const Json args = std::string(c) == "slew" ? Json{{"az_deg", 40}, {"alt_deg", 40}} : Json::object();
    expect_refused(rig, c, args, "send 'reset' first");
  }
  rig.new_track();
  rig.feed_track(40, 40, 0.01, 0, 0, 5);
  EXPECT_EQ(rig.sup.state(), State::estop);
  const Eigen::Vector2d braked_at = rig.plant.true_state().q;
  rig.command("reset");
  EXPECT_EQ(rig.sup.state(), State::holding);
  rig.run(1.0);
  EXPECT_FALSE(rig.interlock.fault().latched());
  EXPECT_LT((rig.plant.true_state().q - braked_at).norm(), 5 * kArcsec);
}

TEST(Supervisor, ResetWithNothingLatchedAndOffsetWhenNotTrackingAreRefused) {
  Rig rig;
  rig.step();
  expect_refused(rig, "reset", Json::object(), "nothing to reset");
  expect_refused(rig, "offset", {{"daz_arcsec", 10}, {"dalt_arcsec", 0}}, "only while tracking");
  expect_refused(rig, "controller", {{"controller", "pid"}}, "controller");
  expect_refused(rig, "gains", {{"controller", "idc"}, {"gains", {{"omega_rad_s", {-1, 4}}}}}, "omega");
  expect_refused(rig, "slew", {{"az_deg", 40}, {"alt_deg", 120}}, "alt");
  expect_refused(rig, "slew", {{"az_deg", "north"}, {"alt_deg", 40}}, "az");
  expect_refused(rig, "stop", {{"now", true}}, "stop");
  EXPECT_EQ(rig.desk.owns("track"), false);  // the ephemeris's
}

TEST(Supervisor, ANewTrackIsAcquiredThenTrackedThenCompletesAtItsLastSample) {
  Rig rig;
  rig.run(0.01);
  rig.new_track();
  rig.feed_track(31, 40.5, 0.004, 0.002, 0, 8, true);
  EXPECT_EQ(rig.sup.state(), State::acquiring);
  rig.run(4.0);
  ASSERT_EQ(rig.sup.state(), State::tracking);
  EXPECT_TRUE(rig.sup.status().on_target);
  // An offset moves the reference by the offset: the error jumps by it, and settles on target.
  ASSERT_EQ(rig.command("offset", {{"daz_arcsec", 20}, {"dalt_arcsec", -10}}).back().state, AckState::complete);
  double jump = 0;
  for (int k = 0; k < 3000; ++k) {
    rig.step();
    jump = std::max(jump, rig.sup.status().err_arcsec.cwiseAbs().maxCoeff());
  }
  EXPECT_GT(jump, 9.0);
  EXPECT_TRUE(rig.sup.status().on_target);
  EXPECT_EQ(rig.sup.status().offset_arcsec, Eigen::Vector2d(20, -10));
  expect_refused(rig, "offset", {{"daz_arcsec", 4000}, {"dalt_arcsec", 0}}, "daz_arcsec");
  rig.run(1.5);  // past the last sample at 8 s
  EXPECT_TRUE(rig.has_event("track_complete"));
  rig.run(3.0);
  EXPECT_EQ(rig.sup.state(), State::holding);
}

TEST(Supervisor, ALostReferenceStopsAndIsAcquiredAgainWhenItReturns) {
  Rig rig;
  rig.run(0.01);
  const auto id = rig.new_track();
  rig.feed_track(31, 40.5, 0.004, 0.0, 0, 4);
  rig.run(4.0 + Track::kReferenceTimeout_s + 0.2);
  EXPECT_EQ(rig.sup.state(), State::reference_lost);
  EXPECT_TRUE(rig.has_event("reference_lost"));
  rig.run(2.0);  // its planned stop has ended
  EXPECT_EQ(rig.sup.mode(), Mode::holding);
  const double t = rig.plant.t();
  rig.feed_track(31, 40.5, 0.004, 0.0, t - 0.5, t + 10, false, id);
  rig.run(0.01);
  EXPECT_TRUE(rig.has_event("reference_back"));
  EXPECT_EQ(rig.sup.state(), State::acquiring);
  rig.run(5.0);
  EXPECT_EQ(rig.sup.state(), State::tracking);
}

TEST(Supervisor, ATargetSettingBelowTheAltitudeLimitEndsItsTrack) {
  Rig rig({{30 * kRad, 0.04 * kRad}, {0, 0}});
  rig.run(0.01);
  rig.new_track();
  rig.feed_track(30, 0.04, 0.0, -0.004, 0, 300);  // a star's rate: below the 0 deg limit at 10 s
  rig.run(12.0);
  EXPECT_TRUE(rig.has_event("target_set"));
  rig.run(5.0);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_GE(rig.plant.true_state().q[1], env().telescope.limits.min_altitude_deg * kRad - 0.01 * kRad);  // at the limit
}

TEST(Supervisor, ASoftLimitViolationBrakesAndLatchesUntilReset) {
  // Altitude 85 deg rising at 6 deg/s would stop at 94 deg, beyond 90.
  Rig rig({{30 * kRad, 85 * kRad}, {0, 6 * kRad}});
  rig.interlock = plant::Interlock(false);
  ASSERT_EQ(rig.sup.step(rig.measured(), true).outcome, AxisSupervisor::Outcome::answered);  // idle: braked
  rig.command("stop");  // holding: enabled, so the limits apply
  EXPECT_EQ(rig.sup.state(), State::holding);
  rig.step();
  EXPECT_EQ(rig.sup.state(), State::fault);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::soft_limit);
  EXPECT_FALSE(rig.last.enable);
  EXPECT_TRUE(rig.has_event("soft_limit"));
  rig.command("reset");
  EXPECT_EQ(rig.sup.state(), State::holding);
}

TEST(Supervisor, AStallIsRecoveredThreeTimesThenLatchedAsStall) {
  // Stalls 61 s apart: the plant's escalation (3 trips within 60 s) does not count them together.
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 31}, {"alt_deg", 40}});
  for (int k = 0; k < 3; ++k) {
    rig.run(61);
    rig.interlock.watchdog("no valid AxisCommand for 50 ms");  // as lmt-plant's watchdog
    rig.step();
    EXPECT_NE(rig.sup.mode(), Mode::fault) << k;
    rig.run(plant::Interlock::kWatchdogRearm_s - 0.01);
    EXPECT_TRUE(rig.interlock.fault().latched()) << k << ": released before 0.2 s of re-armed commands";
    rig.run(0.02);
    EXPECT_FALSE(rig.interlock.fault().latched()) << k;
  }
  EXPECT_EQ(std::count_if(rig.events.begin(), rig.events.end(), [](const auto& e) { return e.code == "recovered"; }),
            3);
  rig.run(61);
  rig.interlock.watchdog("no valid AxisCommand for 50 ms");
  rig.step();
  EXPECT_EQ(rig.sup.state(), State::fault);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::stall);
  EXPECT_TRUE(rig.has_event("stall_fault"));
  rig.command("reset");
  rig.run(0.3);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_FALSE(rig.interlock.fault().latched());
}

TEST(Supervisor, AWatchdogTheDriveHoldsForAnOperatorCostsNoRecoveryAndIsNotRetried) {
  // Two stalls 0.5 s apart: the second trips within 1 s of the first's re-arm, and the plant
  // holds it for an operator. The supervisor spends no recovery on it, latches FAULT with the
  // plant's reason (an operator's reset), and stops asking the plant to clear it.
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 31}, {"alt_deg", 40}});
  rig.run(1.0);
  rig.interlock.watchdog("no valid AxisCommand for 50 ms");
  rig.run(0.3);
  ASSERT_FALSE(rig.interlock.fault().latched());
  rig.run(0.5);
  rig.interlock.watchdog("no valid AxisCommand for 50 ms");
  ASSERT_TRUE(rig.interlock.fault().operator_needed);
  rig.run(0.01);
  EXPECT_EQ(rig.sup.state(), State::fault);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::watchdog);
  EXPECT_NE(rig.sup.status().fault_reason.find("operator's 'reset'"), std::string::npos) << rig.sup.status().fault_reason;
  EXPECT_EQ(std::count_if(rig.events.begin(), rig.events.end(), [](const auto& e) { return e.code == "recovered"; }),
            1);
  EXPECT_FALSE(rig.last.clear_fault);
  rig.run(3.0);
  EXPECT_TRUE(rig.interlock.fault().latched());
  EXPECT_EQ(rig.sup.state(), State::fault);
  rig.command("reset");
  rig.run(0.01);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_FALSE(rig.interlock.fault().latched());
}

TEST(Supervisor, AReArmThePlantDoesNotFollowIsGivenUpAfterTwoSeconds) {
  // The operator's reset reaches the controller but not the plant (lost, or not permitted): the
  // controller asks for kPlantReleaseTimeout_s, then latches it again (an estop stays ESTOP) and
  // says why; no spinning.
  Rig rig;
  rig.step();
  rig.command("stop");
  rig.run(0.1);
  rig.interlock.operator_command(plant::OperatorAction::estop, "a test's estop");
  rig.run(0.01);
  ASSERT_EQ(rig.sup.state(), State::estop);
  rig.desk.handle("only-the-controller", "operator", "reset", "{}");  // the plant never hears it
  EXPECT_EQ(rig.sup.state(), State::holding);
  rig.run(AxisSupervisor::kPlantReleaseTimeout_s + 0.1);
  EXPECT_EQ(rig.sup.state(), State::estop) << "the plant's estop is still latched";
  EXPECT_TRUE(rig.has_event("plant_not_released"));
  EXPECT_FALSE(rig.last.clear_fault);
  EXPECT_TRUE(rig.interlock.fault().latched());
}

TEST(Supervisor, AnEstopThePlantHeardFirstIsAnEstopHereUntilReset) {
  // The plant latches an estop this controller did not command (the operator's estop reached the
  // plant first, or the plant's own button): the controller says ESTOP at once, braked, with no
  // FAULT in between; a slew is refused (not a re-arm), and only 'reset' releases it.
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 33}, {"alt_deg", 40}});
  rig.run(0.5);
  ASSERT_EQ(rig.sup.state(), State::slewing);
  rig.interlock.operator_command(plant::OperatorAction::estop, "the plant's estop button");
  rig.step();
  EXPECT_EQ(rig.sup.state(), State::estop);
  EXPECT_TRUE(rig.sup.status().estop);
  EXPECT_EQ(rig.sup.status().mode, Mode::fault);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::estop);
  EXPECT_TRUE(rig.last.estop);
  EXPECT_FALSE(rig.last.enable);
  const auto refused = rig.command("slew", {{"az_deg", 30}, {"alt_deg", 40}});
  ASSERT_FALSE(refused.empty());
  EXPECT_EQ(refused.back().state, AckState::rejected);
  EXPECT_NE(refused.back().reason.find("emergency stop is latched"), std::string::npos) << refused.back().reason;
  rig.run(0.05);
  EXPECT_EQ(rig.sup.state(), State::estop);
  EXPECT_TRUE(rig.interlock.fault().latched());
  rig.command("reset");
  rig.run(0.05);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_FALSE(rig.interlock.fault().latched());
}

TEST(Supervisor, AnEndStopFaultWaitsForAnOperatorAndCarriesItsCode) {
  Rig rig;
  rig.step();
  rig.command("stop");
  rig.run(0.01);
  // As if an end-stop had tripped in the plant.
  rig.interlock.set_end_stops({-10, -10}, {0.1 * kRad, 10});
  rig.plant = plant::MountPlant(env().telescope.params, {}, {{30 * kRad, 40 * kRad}, {0.1, 0}});
  rig.interlock.apply({{1, 0}, true, false, false});
  rig.plant.step(rig.interlock.torque());
  ASSERT_TRUE(rig.interlock.check_end_stops(rig.plant.true_state().q, rig.plant.true_state().qd));
  rig.step();
  EXPECT_EQ(rig.sup.state(), State::fault);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::end_stop);
}

TEST(Supervisor, FirstStatesAfterARestartKeepAnEstopAndClearAWatchdog) {
  {
    Rig rig;
    rig.interlock.apply({{0, 0}, false, false, true});  // the plant latched a previous estop
    rig.step();
    EXPECT_EQ(rig.sup.state(), State::estop);
    EXPECT_TRUE(rig.has_event("estop_latched"));
  }
  {
    Rig rig;
    rig.interlock.watchdog("no valid AxisCommand for 50 ms");
    rig.step();
    EXPECT_EQ(rig.sup.state(), State::holding);
    EXPECT_TRUE(rig.has_event("recovered"));
    rig.run(plant::Interlock::kWatchdogRearm_s + 0.01);
    EXPECT_FALSE(rig.interlock.fault().latched());
  }
}

TEST(Supervisor, APlantRestartReplansTheSlew) {
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 33}, {"alt_deg", 40}});
  rig.run(1.0);
  rig.plant = plant::MountPlant(env().telescope.params, {}, {{31 * kRad, 40 * kRad}, {0, 0}});
  rig.run(0.01);
  EXPECT_TRUE(rig.has_event("plant_restarted"));
  EXPECT_EQ(rig.sup.state(), State::slewing);
  rig.run(5.0);
  EXPECT_EQ(rig.acks_of("c1").back(), AckState::complete);
  EXPECT_NEAR(rig.plant.true_state().q[0], 33 * kRad, 1 * kArcsec);
}

TEST(Supervisor, LawSwitchAndGainsApplyInAnyState) {
  Rig rig;
  rig.step();
  rig.command("stop");  // the switch takes effect at the next control step of a law
  ASSERT_EQ(rig.command("controller", {{"controller", "idc"}}).back().state, AckState::complete);
  rig.step();
  EXPECT_EQ(std::string(rig.sup.bank().active()), "idc");
  ASSERT_EQ(rig.command("gains", {{"controller", "idc"}, {"gains", {{"omega_rad_s", {4, 4}}}}}).back().state,
            AckState::complete);
}

TEST(Supervisor, ALawSwitchedWhileBrakedIsTheActiveLawAtOnceAndShownSo) {
  // IDLE: the brakes hold the axes and no law runs, so nothing waits for a control step that an
  // idle mount never takes; the status says so at once (it showed the old law until the next
  // enabled step). The release then starts the new law from the hold (BumplessRelease.*).
  Rig rig;
  rig.step();
  ASSERT_EQ(rig.sup.state(), State::idle);
  ASSERT_NE(std::string(rig.sup.bank().active()), "nbc-stsm");
  const std::size_t published = rig.statuses.size();
  ASSERT_EQ(rig.command("controller", {{"controller", "nbc-stsm"}}).back().state, AckState::complete);
  EXPECT_EQ(std::string(rig.sup.bank().active()), "nbc-stsm");
  EXPECT_FALSE(rig.sup.bank().pending());
  ASSERT_GT(rig.statuses.size(), published);
  EXPECT_EQ(rig.statuses.back().controller, "nbc-stsm");
  EXPECT_EQ(rig.statuses.back().switches, 1u);
  rig.step();
  rig.step();
  EXPECT_EQ(std::string(rig.sup.bank().active()), "nbc-stsm");
  ASSERT_EQ(rig.command("stop").back().state, AckState::complete);
  rig.run(1.0);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_EQ(std::string(rig.sup.bank().active()), "nbc-stsm");
  EXPECT_EQ(rig.sup.bank().switches(), 1);
  EXPECT_FALSE(rig.interlock.fault().latched()) << rig.interlock.fault().reason;
}

TEST(Supervisor, ALawSwitchedInAnEstopIsTakenAtOnceOnlyOnceThePlantHasBeenToldToBrake) {
  Rig rig;
  rig.step();
  ASSERT_EQ(rig.command("stop").back().state, AckState::complete);
  rig.run(0.5);
  ASSERT_EQ(rig.sup.state(), State::holding);
  const std::string first(rig.sup.bank().active());
  const std::string other = first == "idc" ? "nbc-stsm" : "idc";
  // The estop is commanded, but the plant has not had the braked answer yet: it still applies
  // the holding law's torque, so the switch waits for the release (and is seeded there).
  rig.command("estop");
  ASSERT_EQ(rig.sup.state(), State::estop);
  ASSERT_EQ(rig.command("controller", {{"controller", other}}).back().state, AckState::complete);
  EXPECT_EQ(std::string(rig.sup.bank().active()), first);
  EXPECT_EQ(rig.sup.bank().pending(), other);
  rig.step();  // the braked answer
  EXPECT_FALSE(rig.last.enable);
  // Now no law's torque reaches the axes: a switch is the active law at once, each one counted.
  ASSERT_EQ(rig.command("controller", {{"controller", first}}).back().state, AckState::complete);
  EXPECT_EQ(std::string(rig.sup.bank().active()), first);
  ASSERT_EQ(rig.command("controller", {{"controller", other}}).back().state, AckState::complete);
  EXPECT_EQ(std::string(rig.sup.bank().active()), other);
  EXPECT_EQ(rig.statuses.back().controller, other);
  EXPECT_EQ(rig.sup.bank().switches(), 1) << "the pending switch was never taken: one switch, to " << other;
  ASSERT_EQ(rig.command("reset").back().state, AckState::complete);
  rig.run(0.2);
  ASSERT_EQ(rig.command("stop").back().state, AckState::complete);
  rig.run(1.0);
  EXPECT_EQ(rig.sup.state(), State::holding);
  EXPECT_EQ(std::string(rig.sup.bank().active()), other);
  EXPECT_FALSE(rig.interlock.fault().latched()) << rig.interlock.fault().reason;
}

TEST(Supervisor, PlantLivelinessLossAndReturnAreEvents) {
  Rig rig;
  rig.sup.plant_liveliness(1);
  rig.sup.plant_liveliness(0);
  EXPECT_TRUE(rig.has_event("plant_lost"));
  rig.sup.plant_liveliness(1);
  EXPECT_TRUE(rig.has_event("plant_back"));
}

TEST(Supervisor, WithoutAReferenceTheLockstepAnswerWaitsAndChangesNothing) {
  Rig rig;
  rig.run(0.01);
  rig.new_track();
  rig.feed_track(31, 40, 0.004, 0, 1.0, 3.0);  // starts 1 s ahead
  const auto steps = rig.sup.steps();
  const auto a = rig.sup.step(rig.measured(), false);
  EXPECT_EQ(a.outcome, AxisSupervisor::Outcome::no_reference);
  EXPECT_EQ(rig.sup.steps(), steps);
  EXPECT_EQ(rig.sup.state(), State::acquiring);
}

TEST(CommandDesk, RefusesEmptyDuplicateOversizedAndMalformed) {
  std::vector<Ack> acks;
  const Clock clock;
  CommandDesk desk([&](const Ack& a) { acks.push_back(a); }, clock);
  int calls = 0;
  desk.own("stop", [&](const Json&) { ++calls; });
  desk.handle("", "op", "stop", "{}");
  desk.handle("a", "op", "stop", "{}");
  desk.handle("a", "op", "stop", "{}");
  desk.handle(std::string(CommandDesk::kMaxIdBytes + 1, 'x'), "op", "stop", "{}");
  desk.handle("b", "op", "stop", std::string(CommandDesk::kMaxArgsBytes + 1, ' '));
  desk.handle("c", "op", "stop", "{not json");
  desk.handle("d", "op", "stop", "[1]");
  desk.handle("e", "op", "track", "{}");  // not this desk's
  EXPECT_EQ(calls, 1);
  std::vector<std::string> reasons;
  for (const auto& a : acks)
    if (a.state == AckState::rejected) reasons.push_back(a.reason);
  ASSERT_EQ(reasons.size(), 6u);
  EXPECT_NE(reasons[0].find("empty"), std::string::npos);
  EXPECT_NE(reasons[1].find("command_id 'a' already used (by this sender)"), std::string::npos) << reasons[1];
  EXPECT_NE(reasons[2].find("allowed 1 to 256"), std::string::npos);
  EXPECT_NE(reasons[3].find("allowed at most"), std::string::npos);
  EXPECT_NE(reasons[5].find("expected a JSON object"), std::string::npos);
}

/// A desk owning one long command ("slew", answered later by the test) and one short ("stop").
struct DeskRig {
  Clock clock{Clock::Source::sim};
  std::vector<Ack> acks;
  std::vector<std::string> started;
  int stops = 0;
  CommandDesk desk{[this](const Ack& a) { acks.push_back(a); }, clock};
  DeskRig() {
    clock.set_sim_time(1'700'000'000 * kNsPerSecond);
    desk.own_long("slew", [this](const std::string& id, const Json&) {
      started.push_back(id);
      return 5.0;
    });
    desk.own("stop", [this](const Json&) { ++stops; });
  }
  void advance(std::int64_t ns) { clock.set_sim_time(clock.now() + ns); }
  /// The states answered to `sender` for `id`, in order.
  std::vector<AckState> to(const std::string& sender, const std::string& id) const {
    std::vector<AckState> v;
    for (const auto& a : acks)
      if (a.sender == sender && a.command_id == id) v.push_back(a.state);
    return v;
  }
};

// Issue 13, case 7: a second sender reuses the id of a slew in progress. It is refused, to it;
// the first sender hears ACCEPTED, IN_PROGRESS and then COMPLETE, and nothing else.
TEST(CommandDesk, EveryAckNamesTheCommandsOperatorAndANameNotOfTheFormIsRefused) {
  std::vector<Ack> acks;
  const Clock clock;
  CommandDesk desk([&](const Ack& a) { acks.push_back(a); }, clock);
  std::vector<std::string> seen;  // who the handler saw commanding
  desk.own("stop", [&](const Json&) { seen.push_back(desk.current_operator()); });
  desk.own_long("slew", [&](const std::string&, const Json&) { return 2.0; });
  desk.handle("a", "w1", "stop", "{}", "alice");
  desk.handle("b", "w1", "slew", "{}", "bob");
  desk.ack("b", AckState::complete, "");
  desk.handle("c", "w1", "stop", "{}");  // not named: accepted, "(unnamed)" in the log
  for (const char* bad : {"al ice", "x\ny", "a/b"}) desk.handle(std::string("bad-") + bad, "w1", "stop", "{}", bad);
  desk.handle("long", "w1", "stop", "{}", std::string(65, 'x'));
  EXPECT_EQ(seen, (std::vector<std::string>{"alice", ""}));
  EXPECT_EQ(desk.current_operator(), "") << "outside a handler";
  std::map<std::string, std::vector<std::string>> ops;
  for (const auto& a : acks) ops[a.command_id].push_back(a.operator_name);
  EXPECT_EQ(ops["a"], (std::vector<std::string>{"alice", "alice"}));
  EXPECT_EQ(ops["b"], (std::vector<std::string>{"bob", "bob", "bob"})) << "the later COMPLETE too";
  int refused = 0;
  for (const auto& a : acks)
    if (a.state == AckState::rejected) {
      ++refused;
      EXPECT_NE(a.reason.find("operator_name: not an operator's name: 1 to 64 characters"), std::string::npos) << a.reason;
    }
  EXPECT_EQ(refused, 4);
  EXPECT_EQ(CommandDesk::operator_label(""), "(unnamed)");
  EXPECT_EQ(CommandDesk::operator_label("a b"), "(not an operator's name)");
}

TEST(CommandDesk, AReusedIdIsRefusedToItsSenderAndTheFirstCommandGoesOn) {
  DeskRig r;
  r.desk.handle("x", "A", "slew", "{}");
  r.desk.handle("x", "B", "slew", R"({"az_deg": 90})");
  r.desk.handle("x", "B", "stop", "{}");  // another command under the same id: refused too
  EXPECT_EQ(r.started, std::vector<std::string>{"x"});
  EXPECT_EQ(r.stops, 0);
  r.desk.ack("x", AckState::complete, "");
  EXPECT_EQ(r.to("A", "x"), (std::vector<AckState>{AckState::accepted, AckState::in_progress, AckState::complete}));
  EXPECT_EQ(r.to("B", "x"), (std::vector<AckState>{AckState::rejected, AckState::rejected}));
  for (const auto& a : r.acks)
    if (a.sender == "B") {
      EXPECT_NE(a.reason.find("command_id 'x' already used (by another sender)"), std::string::npos) << a.reason;
    }
  EXPECT_EQ(r.acks.size(), 5u);
}

// The ids seen are forgotten after kRememberFor_ns (the desk's Clock); a long command is not
// forgotten before its final answer, which still goes to its sender.
TEST(CommandDesk, SeenIdsAreForgottenAfterTheTimeBoundButNotWhileTheirCommandIsOpen) {
  DeskRig r;
  r.desk.handle("a", "A", "stop", "{}");
  r.desk.handle("m", "A", "slew", "{}");
  r.advance(CommandDesk::kRememberFor_ns);
  r.desk.handle("a", "B", "stop", "{}");  // exactly at the bound: still remembered
  EXPECT_EQ(r.stops, 1);
  EXPECT_EQ(r.to("B", "a"), std::vector<AckState>{AckState::rejected});
  r.advance(1);
  EXPECT_TRUE(r.desk.remembers("a"));  // forgotten when the desk next looks, not by a timer
  r.desk.handle("a", "B", "stop", "{}");  // past it: a new command
  EXPECT_EQ(r.stops, 2);
  EXPECT_EQ(r.to("B", "a"), (std::vector<AckState>{AckState::rejected, AckState::accepted, AckState::complete}));
  // "m", 10 min on, is still in progress: its id stays taken, and its answer goes to A.
  EXPECT_TRUE(r.desk.remembers("m"));
  r.desk.handle("m", "B", "slew", "{}");
  EXPECT_EQ(r.started.size(), 1u);
  r.desk.ack("m", AckState::complete, "");
  EXPECT_EQ(r.to("A", "m"), (std::vector<AckState>{AckState::accepted, AckState::in_progress, AckState::complete}));
  EXPECT_EQ(r.to("B", "m"), std::vector<AckState>{AckState::rejected});
  // Answered, and older than the bound: forgotten.
  r.desk.handle("n", "C", "stop", "{}");
  EXPECT_FALSE(r.desk.remembers("m"));
  EXPECT_EQ(r.desk.remembered(), 2u);  // "a" (again) and "n"
}

TEST(CommandDesk, SeenIdsAreBoundedByCount) {
  DeskRig r;
  const auto level = spdlog::get_level();
  spdlog::set_level(spdlog::level::warn);  // ten thousand "complete" lines are not the point
  for (std::size_t k = 0; k <= CommandDesk::kRememberedIds; ++k) r.desk.handle(std::to_string(k), "A", "stop", "{}");
  spdlog::set_level(level);
  EXPECT_EQ(r.desk.remembered(), CommandDesk::kRememberedIds);
  EXPECT_FALSE(r.desk.remembers("0"));  // the oldest went
  EXPECT_TRUE(r.desk.remembers("1"));
  EXPECT_TRUE(r.desk.remembers(std::to_string(CommandDesk::kRememberedIds)));
}

// Random operator command sequences (guide and jog among them), with tracks coming and going: the
// mount never leaves the soft limits, |tau| <= u_max at every step, an estop has the axes braked at the next step, and
// every command ends with exactly one final acknowledgement (long ones by the end of the run).
TEST(SupervisorProperty, RandomCommandSequencesStayInsideTheLimits) {
  const auto& lim = env().telescope.limits;
  const motion::SoftLimits soft(lim);
  for (unsigned seed = 1; seed <= 6; ++seed) {
    std::mt19937 rng(seed);
    Rig rig({{std::uniform_real_distribution<double>(-200, 200)(rng) * kRad,
              std::uniform_real_distribution<double>(10, 80)(rng) * kRad},
             {0, 0}});
    std::uniform_int_distribution<int> pick(0, 13);
    std::uniform_real_distribution<double> az(-30, 390), alt(-20, 110), off(-4000, 4000), when(0.05, 4.0);
    const std::vector<std::string> laws{"tida-pbc", "idc", "nbc-stsm"};
    rig.step();
    for (int c = 0; c < 25; ++c) {
      switch (pick(rng)) {
        case 0:
        case 1: rig.command("slew", {{"az_deg", az(rng)}, {"alt_deg", alt(rng)}}); break;
        case 2: rig.command("stop"); break;
        case 3: rig.command("estop"); break;
        case 4: rig.command("reset"); break;
        case 5: rig.command("park"); break;
        case 6: rig.command("unpark"); break;
        case 7: rig.command("offset", {{"daz_arcsec", off(rng)}, {"dalt_arcsec", off(rng)}}); break;
        case 8: rig.command("controller", {{"controller", laws[rng() % 3]}}); break;
        case 9: rig.command("gains", {{"controller", "idc"}, {"gains", {{"omega_rad_s", {az(rng) / 50, 3}}}}}); break;
        case 10:  // guide and jog: any direction, duration and rate, in range or not
        case 11: {
          static const char* dirs[] = {"north", "south", "east", "west", "up"};
          rig.command(c % 2 ? "guide" : "jog", {{"direction", dirs[rng() % 5]},
                                                {"duration_ms", std::uniform_real_distribution<double>(-100, 12000)(rng)},
                                                {"rate", std::uniform_real_distribution<double>(-1, 70)(rng)}});
          break;
        }
        default: {  // a track from where the mount points, drifting
          const Eigen::Vector2d q = rig.plant.true_state().q;
          rig.new_track();
          rig.feed_track(q[0] / kRad + 0.5, std::clamp(q[1] / kRad, 5.0, 80.0), 0.004, 0.003, 0, 30);
        }
      }
      const bool estop = rig.sup.state() == State::estop;
      const long n = std::lround(when(rng) / 0.001);
      for (long k = 0; k < n; ++k) {
        rig.step();
        ASSERT_LE(std::abs(rig.last.tau[0]), lim.u_max[0] + 1e-12);
        ASSERT_LE(std::abs(rig.last.tau[1]), lim.u_max[1] + 1e-12);
        const auto& x = rig.plant.true_state();
        for (int i = 0; i < 2; ++i) {
          ASSERT_GE(x.q[i], soft.lo()[i] - motion::SoftLimits::kOvertravel_deg * kRad) << "seed " << seed;
          ASSERT_LE(x.q[i], soft.hi()[i] + motion::SoftLimits::kOvertravel_deg * kRad) << "seed " << seed;
        }
        if (estop && k == 0) {
          ASSERT_TRUE(rig.interlock.braked());
        }
      }
    }
    rig.command("stop");
    rig.run(60.0);  // long commands in flight end
    std::map<std::string, int> finals;
    for (const auto& a : rig.acks)
      if (final_state(a.state)) ++finals[a.command_id];
    EXPECT_EQ(static_cast<int>(finals.size()), rig.n_commands) << "seed " << seed;
    for (const auto& [id, n] : finals) EXPECT_EQ(n, 1) << id << " seed " << seed;
    EXPECT_FALSE(rig.has_event("illegal_transition")) << "seed " << seed;  // every change it made is in the table
  }
}

// ---- implausible references (issue 13) --------------------------------------------------------

namespace {
/// A tracking rig: on track (constant rates) at 8 s; samples to 30 s fed.
struct TrackingRig : Rig {
  TrackingRig() {
    step();
    new_track();
    feed_track(31, 40.5, 0.004, 0.002, 0, 30);
    run(8.0);
  }
  TrackSample sample(std::uint64_t seq, double daz_deg = 0) const {
    TrackSample s;
    s.track_id = track_id;
    s.seq = seq;
    const double t = static_cast<double>(seq) * 0.1;
    s.t_ns = static_cast<TimeNs>(track_id) + seconds_to_ns(t);
    s.q = {(31 + 0.004 * t + daz_deg) * kRad, (40.5 + 0.002 * t) * kRad};
    s.qd = {0.004 * kRad, 0.002 * kRad};
    s.target = "test star";
    return s;
  }
  int count(const std::string& code) const {
    int n = 0;
    for (const auto& e : events) n += e.code == code;
    return n;
  }
};
}  // namespace

TEST(SupervisorReference, ASpikeIsRefusedWithOneEventAndTheTrackGoesOn) {
  for (const double spike_deg : {3.0, 90.0}) {
    TrackingRig rig;
    ASSERT_EQ(rig.sup.state(), State::tracking) << spike_deg;
    rig.sup.reference(rig.sample(301, spike_deg));  // the next sample, +3 deg (+90 deg) in azimuth
    EXPECT_EQ(rig.count("reference_refused"), 1) << spike_deg;
    for (std::uint64_t k = 302; k <= 400; ++k) rig.sup.reference(rig.sample(k));  // the real ones go on
    EXPECT_EQ(rig.count("reference_refused"), 1);
    double max_err = 0, max_v = 0;
    for (int k = 0; k < 25000; ++k) {  // through the refused sample's instant (30.1 s) to 33 s
      rig.step();
      max_err = std::max(max_err, rig.sup.status().err_arcsec.cwiseAbs().maxCoeff());
      max_v = std::max(max_v, rig.plant.true_state().qd.cwiseAbs().maxCoeff());
    }
    EXPECT_EQ(rig.sup.state(), State::tracking) << rig.events.back().code;
    EXPECT_LT(max_err, 1.0) << "arcsec";
    EXPECT_LT(max_v, 0.01 * kRad);
  }
}

TEST(SupervisorReference, FarAheadSeqAndAHugeTrackIdAreRefusedAndTheTrackGoesOn) {
  TrackingRig rig;
  TrackSample far = rig.sample(301 + 100000);
  rig.sup.reference(far);
  TrackSample huge = rig.sample(301);
  huge.track_id = std::numeric_limits<std::uint64_t>::max();
  rig.sup.reference(huge);
  EXPECT_EQ(rig.count("reference_refused"), 2);
  for (std::uint64_t k = 301; k <= 400; ++k) rig.sup.reference(rig.sample(k));
  EXPECT_EQ(rig.count("reference_refused"), 2);
  rig.run(25.0);  // past the 30 s of the first samples: the real ones go on being followed
  EXPECT_EQ(rig.sup.state(), State::tracking);
  EXPECT_TRUE(rig.sup.status().on_target);
  // A new, real track afterwards is followed.
  rig.new_track();
  rig.feed_track(31.2, 40.6, 0.004, 0.002, 0, 30);
  rig.run(8.0);
  EXPECT_EQ(rig.sup.state(), State::tracking);
  EXPECT_EQ(rig.sup.track().id(), rig.track_id);
}

TEST(SupervisorReference, AnUnfollowableTrackStopsTheMountWithAnEventAndIsNotShownTracking) {
  TrackingRig rig;
  for (std::uint64_t k = 301; k < 301 + AxisSupervisor::kMaxRefusedInARow; ++k) rig.sup.reference(rig.sample(k, 3.0));
  EXPECT_EQ(rig.count("reference_refused"), static_cast<int>(AxisSupervisor::kMaxRefusedInARow));
  EXPECT_EQ(rig.count("track_unfollowable"), 1);
  EXPECT_EQ(rig.sup.mode(), Mode::slewing);  // stopping
  rig.run(5.0);
  EXPECT_EQ(rig.sup.mode(), Mode::holding);
  EXPECT_LT(rig.plant.true_state().qd.cwiseAbs().maxCoeff(), 1e-5);
  rig.sup.reference(rig.sample(320));  // the track's further samples are not followed
  rig.run(1.0);
  EXPECT_EQ(rig.sup.mode(), Mode::holding);
}

TEST(SupervisorReference, SamplesResumingAheadOfNowAreNotShownAsTracking) {
  TrackingRig rig;
  // A gap: the stream resumes 20 s ahead (within the seq bound), while now is 8 s.
  for (std::uint64_t k = 500; k <= 600; ++k) rig.sup.reference(rig.sample(k));
  rig.run(23.0);  // the held samples were dropped for the ones at 50 s: nothing covers now
  EXPECT_NE(rig.sup.mode(), Mode::tracking);
  EXPECT_TRUE(rig.has_event("reference_lost"));
  rig.run(22.0);  // then they cover now: acquired again
  EXPECT_EQ(rig.sup.mode(), Mode::tracking);
}

TEST(SupervisorBlame, AfterItsOwnStallTheControllerBlamesItselfNotThePlant) {
  Rig rig;
  rig.sup.plant_liveliness(1, 0);
  rig.sup.own_stall(3.0, 1'000'000'000);
  rig.sup.plant_liveliness(0, 1'100'000'000);  // the lease lapsed as seen from the stalled controller
  rig.sup.plant_liveliness(1, 1'200'000'000);
  EXPECT_TRUE(rig.has_event("controller_stalled"));
  EXPECT_FALSE(rig.has_event("plant_lost"));
  EXPECT_FALSE(rig.has_event("plant_back"));
  // A plant still not alive after the grace is lost.
  rig.sup.own_stall(3.0, 10'000'000'000);
  rig.sup.plant_liveliness(0, 10'100'000'000);
  EXPECT_FALSE(rig.has_event("plant_lost"));
  rig.sup.plant_liveliness(0, 10'000'000'000 + seconds_to_ns(AxisSupervisor::kOwnStallGrace_s) + 1);
  EXPECT_TRUE(rig.has_event("plant_lost"));
}

// A followed state that jumped (supervisor::StateContinuity in lmt-axis-controller): the mount
// brakes in FAULT with code STATE_JUMP and the reason, one ERROR Event, until an operator's reset.
TEST(Supervisor, AStateJumpBrakesInFaultWithItsCodeUntilReset) {
  Rig rig;
  rig.step();
  rig.command("slew", {{"az_deg", 40}, {"alt_deg", 40}});
  rig.run(0.5);
  ASSERT_EQ(rig.sup.state(), State::slewing);
  rig.sup.state_jump("state jump: altitude axis at step 500 is 51480.0\" off q + qd dt");
  rig.step();
  EXPECT_FALSE(rig.last.enable);
  EXPECT_EQ(rig.sup.state(), State::fault);
  const Status st = rig.sup.status();
  EXPECT_EQ(st.mode, Mode::fault);
  EXPECT_EQ(st.fault_code, FaultCode::state_jump);
  EXPECT_STREQ(fault_code_name(st.fault_code), "STATE_JUMP");
  int events = 0;
  for (const auto& e : rig.events) events += e.code == "state_jump" && e.severity == Severity::error;
  EXPECT_EQ(events, 1);
  rig.sup.state_jump("state jump: again");  // braked already: its Event, the first reason kept
  rig.run(0.2);
  EXPECT_FALSE(rig.last.enable);
  events = 0;
  for (const auto& e : rig.events) events += e.code == "state_jump";
  EXPECT_EQ(events, 2);
  EXPECT_EQ(rig.sup.status().fault_code, FaultCode::state_jump);
  rig.command("reset");
  EXPECT_EQ(rig.sup.state(), State::holding);
  rig.run(0.2);
  EXPECT_TRUE(rig.last.enable);
}

// ---- the acks of `track` from the mount's status (TrackAcks) ----------------------------------

// Random status sequences (modes, track ids, ETAs, on target, estop, faults, slew commands) and
// newer track commands: every track command gets exactly one final ack after zero or more
// IN_PROGRESS, nothing after it; IN_PROGRESS carries the status's ETA only while the status shows
// that command's track; COMPLETE only on target while tracking it.
TEST(TrackAcks, EveryTrackCommandEndsOnceWhateverTheStatusesSay) {
  for (unsigned seed = 1; seed <= 40; ++seed) {
    std::mt19937 rng(seed);
    DeskRig r;
    r.desk.own_long("track", [](const std::string&, const Json&) { return 0.0; });
    TrackAcks t(r.desk);
    std::vector<std::string> ids;
    std::uint64_t track = 100;
    TimeNs now = 1'700'000'000 * kNsPerSecond;
    std::vector<TrackProgress> shown;  // the status each ack answered
    for (int i = 0; i < 60; ++i) {
      if (rng() % 6 == 0) {
        std::string id = "t";
        id += std::to_string(ids.size());  // (not "t" + ...: GCC 12 -Wrestrict false positive)
        r.desk.handle(id, "A", "track", "{}");
        t.started(id, ++track);
        ids.push_back(id);
      }
      TrackProgress p;
      now += (1 + rng() % 20) * 100'000'000;
      p.t_ns = now;
      p.mode = static_cast<int>(rng() % 5);
      const int which = static_cast<int>(rng() % 4);
      p.track_id = which == 0 ? 0 : which == 1 ? track - 1 : which == 2 ? track : track + 1;
      p.eta_s = rng() % 3 == 0 ? -1.0 : static_cast<double>(rng() % 300) / 10;
      p.on_target = rng() % 3 == 0;
      p.estop = rng() % 25 == 0;
      p.motion_command = rng() % 5 == 0 ? "s1" : "";
      p.fault_code = p.mode == 4 ? FaultCode::end_stop : FaultCode::none;
      p.fault_reason = p.mode == 4 ? "end-stop" : "";
      const std::size_t before = r.acks.size();
      t.status(p);
      for (std::size_t k = before; k < r.acks.size(); ++k) {
        const Ack& a = r.acks[k];
        if (a.state == AckState::in_progress) {
          EXPECT_EQ(p.track_id, track);
          EXPECT_DOUBLE_EQ(a.expected_duration_s, p.eta_s);
        }
        if (a.state == AckState::complete) {
          EXPECT_TRUE(p.mode == 2 && p.on_target && p.track_id == track);
        }
        if (a.state == AckState::failed && p.estop) {
          EXPECT_NE(a.reason.find("emergency stop"), std::string::npos);
        }
      }
    }
    for (const auto& id : ids) {
      const auto v = r.to("A", id);
      ASSERT_GE(v.size(), 2u) << id;
      EXPECT_EQ(v[0], AckState::accepted);
      int finals = 0;
      for (std::size_t k = 1; k < v.size(); ++k) {
        if (finals) ADD_FAILURE() << id << ": an ack after its final one";
        finals += is_final(v[k]);
        if (!is_final(v[k])) {
          EXPECT_EQ(v[k], AckState::in_progress);
        }
      }
      // The last command may still be open at the end; every earlier one was superseded if not ended.
      EXPECT_EQ(finals, id == ids.back() ? static_cast<int>(!t.open()) : 1) << id << " seed " << seed;
    }
  }
}

// The reasons: a newer track names its command, a slew or park its command id, a fault its code.
TEST(TrackAcks, TheFinalAckSaysWhatEndedTheTrack) {
  DeskRig r;
  r.desk.own_long("track", [](const std::string&, const Json&) { return 0.0; });
  TrackAcks t(r.desk);
  auto last = [&] { return r.acks.back(); };
  r.desk.handle("a", "A", "track", "{}");
  t.started("a", 1);
  t.status({0, 3, 0, -1, "", false, false, FaultCode::none, ""});  // the old state: not adopted yet
  EXPECT_EQ(last().state, AckState::in_progress);
  t.status({1, 1, 1, 12.8, "", false, false, FaultCode::none, ""});  // join planned: announced
  t.status({2, 1, 1, 14.0, "", false, false, FaultCode::none, ""});  // re-planned later: announced again
  EXPECT_DOUBLE_EQ(last().expected_duration_s, 14.0);
  t.status({3, 1, 1, 12.8, "", false, false, FaultCode::none, ""});
  EXPECT_EQ(last().state, AckState::in_progress);
  EXPECT_DOUBLE_EQ(last().expected_duration_s, 12.8);
  t.status({kNsPerSecond + 1, 1, 1, 11.8, "", false, false, FaultCode::none, ""});  // the same plan: not again
  EXPECT_EQ(r.acks.size(), 5u);
  r.desk.handle("b", "A", "track", "{}");
  t.started("b", 2);
  EXPECT_EQ(r.to("A", "a").back(), AckState::superseded);
  EXPECT_EQ(last().reason, "superseded by track b");
  t.status({3, 1, 2, 5.0, "", false, false, FaultCode::none, ""});
  t.status({4, 1, 0, 40.0, "p1", false, false, FaultCode::none, ""});
  EXPECT_EQ(last().state, AckState::superseded);
  EXPECT_EQ(last().reason, "superseded by the motion of command p1");
  r.desk.handle("c", "A", "track", "{}");
  t.started("c", 3);
  t.status({5, 2, 3, -1, "", false, false, FaultCode::none, ""});
  t.status({6, 4, 0, -1, "", false, false, FaultCode::soft_limit, "soft limit: altitude"});
  EXPECT_EQ(last().state, AckState::failed);
  EXPECT_EQ(last().reason, "fault SOFT_LIMIT: soft limit: altitude");
  r.desk.handle("d", "A", "track", "{}");
  t.started("d", 4);
  t.status({7, 2, 4, -1, "", true, false, FaultCode::none, ""});
  EXPECT_EQ(last().state, AckState::complete);
  EXPECT_FALSE(t.open());
}

// A track restarted with a new pointing model (TrackAcks::continued): the open command follows the
// new track and completes on target on it, not superseded by it.
TEST(TrackAcks, ATrackRestartedWithANewPointingModelIsTheSameCommand) {
  DeskRig r;
  r.desk.own_long("track", [](const std::string&, const Json&) { return 0.0; });
  TrackAcks t(r.desk);
  r.desk.handle("a", "A", "track", "{}");
  t.started("a", 1);
  t.status({1, 2, 1, -1, "", false, false, FaultCode::none, ""});
  t.continued(7);
  t.status({2, 2, 1, -1, "", false, false, FaultCode::none, ""});  // not adopted yet: the old track
  t.status({3, 2, 7, 2.0, "", false, false, FaultCode::none, ""});
  ASSERT_TRUE(t.open());
  t.status({4, 2, 7, -1, "", true, false, FaultCode::none, ""});
  EXPECT_EQ(r.to("A", "a").back(), AckState::complete);
  EXPECT_FALSE(t.open());
  t.continued(8);  // nothing open: nothing to follow
  EXPECT_FALSE(t.open());
}

// pointing-load / pointing-sync (ModelAcks): COMPLETE once the axis controller's status shows the
// model's id, not before; a later model supersedes an open one; each command answered once.
TEST(ModelAcks, AModelCommandCompletesWhenTheAxisControllerHasAdoptedItsModel) {
  DeskRig r;
  r.desk.own_long("pointing-load", [](const std::string&, const Json&) { return 0.0; });
  ModelAcks m(r.desk);
  r.desk.handle("a", "A", "pointing-load", "{}");
  m.started("a", 100, 0);
  m.status(99);
  EXPECT_EQ(r.to("A", "a").back(), AckState::in_progress);
  r.desk.handle("b", "A", "pointing-load", "{}");
  m.started("b", 101, 0);
  EXPECT_EQ(r.to("A", "a").back(), AckState::superseded);
  m.status(100);  // the superseded model adopted on its way: nothing for b yet
  EXPECT_EQ(r.to("A", "b").back(), AckState::in_progress);
  m.status(101);
  EXPECT_EQ(r.to("A", "b").back(), AckState::complete);
  const std::size_t n = r.acks.size();
  m.status(101);
  EXPECT_EQ(r.acks.size(), n);
  // Never adopted: FAILED after kAdoptTimeoutNs, saying what to look at, once.
  r.desk.handle("c", "A", "pointing-load", "{}");
  m.started("c", 102, 1'000);
  m.check(1'000 + ModelAcks::kAdoptTimeoutNs - 1);
  EXPECT_EQ(r.to("A", "c").back(), AckState::in_progress);
  m.check(1'000 + ModelAcks::kAdoptTimeoutNs);
  EXPECT_EQ(r.to("A", "c").back(), AckState::failed);
  EXPECT_NE(r.acks.back().reason.find("is lmt-axis-controller running?"), std::string::npos) << r.acks.back().reason;
  m.check(1'000 + 2 * ModelAcks::kAdoptTimeoutNs);
  m.status(102);
  EXPECT_EQ(r.to("A", "c").size(), 3u);  // ACCEPTED, IN_PROGRESS, FAILED
}

// `guide` and `jog` (INDI's timed guide pulses and manual motion) while tracking: a pulse of N ms
// at rate r moves the mount on the sky by r x 15.041"/s x N / 1000 (times cos dec in RA), turned
// into az/alt at the mount's place (astro::sky_offset_frame); the followed reference carries it on
// top of the track, and the mount settles on target there. Acks: IN_PROGRESS with the pulse's
// duration, COMPLETE at its end; a jog stops at max_offset_arcsec; a release ends it; a stop fails
// the one under way; refused when not tracking and beyond the ranges; a new track starts without it.
TEST(Supervisor, AGuidePulseMovesTheMountOnTheSkyByRateTimesDurationAndEndsWithItsAck) {
  Rig rig;
  rig.run(0.01);
  expect_refused(rig, "guide", {{"direction", "north"}, {"duration_ms", 100}}, "only while tracking");
  const double t0 = rig.plant.t();
  rig.new_track();
  rig.feed_track(31, 40.5, 0.004, 0.002, 0, 40);
  rig.run(4.0);
  ASSERT_EQ(rig.sup.state(), State::tracking);
  expect_refused(rig, "guide", {{"direction", "up"}, {"duration_ms", 100}}, "guide.direction");
  expect_refused(rig, "guide", {{"direction", "north"}, {"duration_ms", 100}, {"rate", 2}}, "guide.rate");
  expect_refused(rig, "guide", {{"direction", "north"}, {"duration_ms", 20000}}, "guide.duration_ms");
  const auto track_q = [&] {
    const double t = rig.plant.t() - t0;
    return Eigen::Vector2d((31 + 0.004 * t) * kRad, (40.5 + 0.002 * t) * kRad);
  };
  auto acks = rig.command("guide", {{"direction", "north"}, {"duration_ms", 2000}, {"rate", 0.5}});
  ASSERT_EQ(acks.size(), 2u);
  EXPECT_EQ(acks[1].state, AckState::in_progress);
  EXPECT_DOUBLE_EQ(acks[1].expected_duration_s, 2.0);
  const std::string north = acks[0].command_id;
  rig.run(1.0);
  EXPECT_NEAR(rig.sup.status().guide_arcsec[1], 0.5 * 15.041067 * 1.0, 0.01);  // half way
  rig.run(3.0);
  EXPECT_EQ(rig.acks_of(north).back(), AckState::complete);
  Status st = rig.sup.status();
  EXPECT_NEAR(st.guide_arcsec[1], 0.5 * 15.041067 * 2.0, 1e-6);
  EXPECT_EQ(st.guide_arcsec[0], 0.0);
  EXPECT_TRUE(st.on_target);
  const double lat = env().site.latitude_deg * kRad;
  astro::SkyOffsetFrame f = astro::sky_offset_frame(st.ref[0], st.ref[1], lat);
  const Eigen::Vector2d want = f.jacobian * Eigen::Vector2d(0, st.guide_arcsec[1] * kArcsec);
  EXPECT_LT(((st.ref - track_q()) - want).cwiseAbs().maxCoeff() / kArcsec, 0.05)
      << (st.ref - track_q()).transpose() / kArcsec << " vs " << want.transpose() / kArcsec;
  // East at the full rate: RA moves by 15.041"/s, the sky by cos dec of it.
  acks = rig.command("guide", {{"direction", "east"}, {"duration_ms", 1000}, {"rate", 1.0}});
  rig.run(1.5);
  st = rig.sup.status();
  f = astro::sky_offset_frame(st.ref[0], st.ref[1], lat);
  EXPECT_NEAR(st.guide_arcsec[0], 15.041067 * std::cos(f.dec_rad), 0.01);
  EXPECT_EQ(rig.acks_of(acks[0].command_id).back(), AckState::complete);

  // A jog at 64x stops at max_offset_arcsec (3600") with COMPLETE; a release ends one under way.
  acks = rig.command("jog", {{"direction", "south"}, {"duration_ms", 10000}, {"rate", 64}});
  rig.run(5.0);
  EXPECT_EQ(rig.acks_of(acks[0].command_id).back(), AckState::complete);
  EXPECT_NEAR(rig.sup.status().guide_arcsec[1], -3600.0, 1e-9);
  EXPECT_FALSE(rig.interlock.fault().latched()) << rig.interlock.fault().reason;  // the velocity steps trip nothing
  EXPECT_EQ(rig.sup.state(), State::tracking);
  acks = rig.command("jog", {{"direction", "north"}, {"duration_ms", 10000}, {"rate", 1}});
  rig.run(0.5);
  const auto release = rig.command("jog", {{"direction", "north"}, {"duration_ms", 0}});
  EXPECT_EQ(rig.acks_of(acks[0].command_id).back(), AckState::complete);
  rig.run(0.01);
  EXPECT_EQ(rig.acks_of(release[0].command_id).back(), AckState::complete);
  const double released_at = rig.sup.status().guide_arcsec[1];
  rig.run(0.5);
  EXPECT_EQ(rig.sup.status().guide_arcsec[1], released_at);
  // A stop fails the pulse under way; a new track starts without the guiding.
  acks = rig.command("guide", {{"direction", "west"}, {"duration_ms", 5000}});
  rig.command("stop");
  EXPECT_EQ(rig.acks_of(acks[0].command_id).back(), AckState::failed);
  rig.run(3.0);
  rig.new_track();
  rig.feed_track(31.2, 40.6, 0.004, 0.002, 0, 20);
  rig.run(0.01);
  EXPECT_TRUE(rig.sup.status().guide_arcsec.isZero());
}

// A correction's rate on the axes is bounded (a tenth of v_max): near the zenith a jog east at 64x
// sidereal needs 1 / cos(alt) of it in azimuth and is refused, naming the rate; a slower one is not.
TEST(Supervisor, AJogTooFastForTheAxesHereIsRefusedNamingItsRate) {
  Rig rig({{30 * kRad, 80 * kRad}, {0, 0}});
  rig.run(0.01);
  rig.new_track();
  rig.feed_track(30, 80, 0.002, 0.0, 0, 40);
  rig.run(3.0);
  ASSERT_EQ(rig.sup.state(), State::tracking);
  expect_refused(rig, "jog", {{"direction", "east"}, {"duration_ms", 1000}, {"rate", 64}}, "deg/s of azimuth here");
  const auto ok = rig.command("jog", {{"direction", "east"}, {"duration_ms", 500}, {"rate", 4}});
  EXPECT_EQ(ok.back().state, AckState::in_progress);
  rig.run(1.0);
  EXPECT_EQ(rig.acks_of(ok[0].command_id).back(), AckState::complete);
  EXPECT_FALSE(rig.interlock.fault().latched());
}

// Guiding carried towards the zenith: the frame's 1 / cos alt makes the az/alt of a fixed sky
// offset swing faster and faster; before it would need a tenth of v_max by itself, the guiding is
// kept as a fixed az/alt offset (an Event guide_folded), the pulse under way FAILS, and the drive
// trips nothing.
TEST(Supervisor, GuidingCarriedTowardsTheZenithIsFoldedIntoAFixedOffsetBeforeItSwings) {
  Rig rig({{180 * kRad, 85 * kRad}, {0, 0}});
  rig.run(0.01);
  rig.new_track();
  rig.feed_track(180, 85, 0.0, 0.3, 0, 16);
  rig.run(3.0);
  ASSERT_EQ(rig.sup.state(), State::tracking);
  const auto acks = rig.command("guide", {{"direction", "east"}, {"duration_ms", 10000}, {"rate", 1}});
  ASSERT_EQ(acks.back().state, AckState::in_progress);
  rig.run(12.0);
  EXPECT_TRUE(rig.has_event("guide_folded"));
  EXPECT_EQ(rig.acks_of(acks[0].command_id).back(), AckState::failed);
  EXPECT_TRUE(rig.sup.status().guide_arcsec.isZero());
  EXPECT_NE(rig.sup.status().offset_arcsec[0], 0.0);  // kept in az/alt
  EXPECT_FALSE(rig.interlock.fault().latched()) << rig.interlock.fault().reason;
  EXPECT_FALSE(rig.has_event("illegal_transition"));
  for (const auto& e : rig.events)
    if (e.code == "guide_folded") std::printf("%s\n", e.text.c_str());
}

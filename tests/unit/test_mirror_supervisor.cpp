// The mirror's supervisor (common/mirror/supervisor.hpp) without a process: every transition of
// its table against a simulated drive and a plant that latches faults as lmt-plant does (0 V while
// latched, cleared by a command with clear_fault), every refusal (nothing changes: the answers
// that follow equal those of a twin that never saw the command), the stall budget, the restart
// resume and what the state file keeps.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "mirror/drive.hpp"
#include "mirror/supervisor.hpp"

using namespace lmt;
using namespace lmt::mirror;

namespace {

using M = MirrorMode;
using supervisor::FaultCode;
constexpr std::int64_t kSecond = 1'000'000'000;
constexpr double kHold_s = 0.5;

/// The deployed mirror made quick as the integration tests make it (tau_f 0.5 s, 0.25 rad/s^2),
/// without noise or ripple so that twins stay bit-identical.
MirrorConfig quick() {
  Json m = load_json_file(default_deploy_dir() / "config" / "mirror.json");
  m["params"]["mirror"]["spin_up_time_constant_s"] = 0.5;
  m["params"]["limits"]["acceleration_max_rad_s2"] = 0.25;
  m["control"]["acceleration_rad_s2"] = 0.2;
  m["control"]["jerk_rad_s3"] = 0.5;
  MirrorConfig c = MirrorConfig::from_json(m, "mirror.json");
  c.params.ripple_amplitude_nm = 0;
  c.params.noise_torque_nm = 0;
  c.params.speed_noise_rad_s = 0;
  c.params.speed_quantum_rad_s = 0;
  c.params.current_noise_a = 0;
  return c;
}

/// The supervisor, the drive and a plant's fault latch, wired as lmt-plant and the daemon wire them.
struct Rig {
  MirrorConfig cfg = quick();
  MirrorSupervisor sup{cfg.params, cfg.control, kHold_s};
  MirrorDrive drive{cfg.params};
  std::uint64_t seq = 0;
  std::int64_t mono_ns = 0;
  std::optional<FaultCode> latched;  ///< the plant's latched fault
  std::string reason;
  std::vector<M> modes{M::kStopped};  ///< every mode seen, consecutive duplicates dropped
  std::vector<MirrorEvent> events;
  MirrorOutput last;

  void latch(FaultCode f) {
    latched = f;
    // The text is for a person only: a watchdog's worded as something else is still a watchdog.
    reason = f == FaultCode::watchdog ? "no valid MirrorCommand for 50 ms" : "drive: over-current";
  }
  MirrorOutput step() {
    MirrorInput in{static_cast<TimeNs>(1'700'000'000) * kSecond + static_cast<TimeNs>(seq) * 1'000'000,
                   seq,
                   drive.measure(),
                   latched.has_value(),
                   latched.value_or(FaultCode::none),
                   latched ? reason : "",
                   mono_ns};
    last = sup.step(in);
    EXPECT_TRUE(last.answered);
    if (last.clear_fault) latched.reset();  // the plant clears it for a re-armed controller
    drive.step(!latched ? last.voltage_v : 0.0);
    ++seq;
    mono_ns += 1'000'000;
    if (sup.mode() != modes.back()) {
      modes.push_back(sup.mode());
      EXPECT_TRUE(last.publish_status) << "a mode change is published at once";
    }
    events.insert(events.end(), last.events.begin(), last.events.end());
    return last;
  }
  /// Steps until `mode` (true) or `max_s` of drive time have passed (false).
  bool run_until(M mode, double max_s) {
    for (int k = 0; k < static_cast<int>(max_s * 1000); ++k) {
      step();
      if (sup.mode() == mode) return true;
    }
    return false;
  }
  void run(double s) {
    for (int k = 0; k < static_cast<int>(s * 1000); ++k) step();
  }
};

Json focal(double f) { return Json{{"focal_length_m", f}}; }

std::string refusal(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "accepted";
  return "";
}

TEST(MirrorSupervisor, SpinUpToReadyRefocusOutOfBandAndSpinDownFollowTheTable) {
  Rig r;
  EXPECT_EQ(r.sup.mode(), M::kStopped);
  r.run(0.01);
  EXPECT_EQ(r.sup.mode(), M::kStopped);  // nothing asked: the law holds the container at rest
  r.sup.do_focal_length(focal(1.0));
  auto s = r.sup.take_save();
  ASSERT_TRUE(s);
  EXPECT_EQ(s->target, (MirrorTarget{false, 1.0}));
  EXPECT_FALSE(s->ended);
  EXPECT_FALSE(r.sup.take_save());  // once per change
  ASSERT_TRUE(r.run_until(M::kReady, 120));
  EXPECT_EQ(r.modes, (std::vector<M>{M::kStopped, M::kSpinningUp, M::kSettling, M::kReady}));
  const MirrorStatusView v = r.sup.status();
  EXPECT_TRUE(v.ready);
  EXPECT_NEAR(v.focal_length_target_m, 1.0, 1e-12);
  EXPECT_LE(std::abs(v.focal_error_um), v.depth_of_focus_um);

  // Out of the band: the fluid knocked 1 % slower -> SETTLING, then READY again.
  DriveState x = r.drive.state();
  x.w_f *= 0.99;
  x.w_c *= 0.99;
  r.drive.set_state(x);
  ASSERT_TRUE(r.run_until(M::kSettling, 1));
  ASSERT_TRUE(r.run_until(M::kReady, 60));

  r.sup.do_focal_length(focal(1.2));  // refocus
  ASSERT_TRUE(r.run_until(M::kReady, 120));
  r.sup.do_stop(Json::object());
  EXPECT_EQ(r.sup.take_save()->target, (MirrorTarget{true, 0.0}));
  ASSERT_TRUE(r.run_until(M::kStopped, 120));
  EXPECT_EQ(r.modes, (std::vector<M>{M::kStopped, M::kSpinningUp, M::kSettling, M::kReady, M::kSettling, M::kReady,
                                     M::kSpinningUp, M::kSettling, M::kReady, M::kSpinningDown, M::kStopped}));
  EXPECT_LT(std::abs(r.drive.state().w_c), 1e-3);
  EXPECT_TRUE(r.events.empty());  // the operator's doing: no Event
}

TEST(MirrorSupervisor, EveryRefusedCommandChangesNothing) {
  Rig a, b;  // twins: b sees the refused commands, a does not
  for (Rig* r : {&a, &b}) {
    r->sup.do_focal_length(focal(1.0));
    (void)r->sup.take_save();
    r->run(3.0);
  }
  ASSERT_EQ(b.sup.mode(), M::kSpinningUp);
  const std::vector<std::pair<Json, std::string>> bad_focal = {
      {Json::object(), "focal_length_m"},
      {Json{{"focal_length_m", "1"}}, "focal_length_m: expected a number of metres, got string"},
      {focal(-1), "focal_length_m"},
      {focal(0), "focal_length_m"},
      {focal(1e-4), "focal_length_m"},  // faster than the drive may spin
      {Json{{"focal_length_m", 1.0}, {"speed", 2}}, "speed"},
  };
  for (const auto& [args, needle] : bad_focal) {
    const std::string why = refusal([&, &args = args] { b.sup.do_focal_length(args); });
    EXPECT_NE(why.find(needle), std::string::npos) << why;
  }
  EXPECT_NE(refusal([&] { b.sup.do_stop(Json{{"now", true}}); }).find("now"), std::string::npos);
  EXPECT_FALSE(b.sup.take_save());
  EXPECT_EQ(b.sup.target(), a.sup.target());
  for (int k = 0; k < 3000; ++k) {
    const MirrorOutput oa = a.step(), ob = b.step();
    ASSERT_EQ(oa.voltage_v, ob.voltage_v) << "step " << k;
    ASSERT_EQ(a.sup.mode(), b.sup.mode());
  }

  // Refused while in FAULT: no re-arm, the fault stays.
  b.latch(FaultCode::end_stop);
  b.step();
  ASSERT_EQ(b.sup.mode(), M::kFault);
  refusal([&] { b.sup.do_focal_length(focal(-1)); });
  refusal([&] { b.sup.do_stop(Json{{"x", 1}}); });
  b.step();
  EXPECT_EQ(b.sup.mode(), M::kFault);
  EXPECT_FALSE(b.sup.rearmed());
  EXPECT_FALSE(b.last.clear_fault);
}

TEST(MirrorSupervisor, AnyOtherFaultLatchesUntilAnOperatorsCommandReArms) {
  for (const bool by_stop : {false, true}) {
    Rig r;
    r.sup.do_focal_length(focal(1.0));
    ASSERT_TRUE(r.run_until(M::kSettling, 60));
    r.latch(FaultCode::end_stop);
    r.run(2.0);
    EXPECT_EQ(r.sup.mode(), M::kFault);
    EXPECT_TRUE(r.sup.status().fault);
    EXPECT_EQ(r.sup.status().fault_reason, "drive: over-current");
    EXPECT_EQ(r.sup.status().fault_code, FaultCode::end_stop);
    EXPECT_FALSE(r.last.clear_fault);
    EXPECT_TRUE(r.events.empty());  // not a stall: nothing by itself
    if (by_stop) r.sup.do_stop(Json::object());
    else r.sup.do_focal_length(focal(1.0));
    EXPECT_TRUE(r.sup.rearmed());
    r.step();  // answered with clear_fault; the plant clears its fault
    EXPECT_TRUE(r.last.clear_fault);
    EXPECT_NE(r.sup.mode(), M::kFault);
    r.step();  // the first state without the fault ends the re-arm (this answer still clears)
    EXPECT_FALSE(r.sup.rearmed());
    r.step();
    EXPECT_FALSE(r.last.clear_fault);
    EXPECT_EQ(r.sup.mode(), by_stop ? M::kSpinningDown : M::kSpinningUp);
    ASSERT_TRUE(r.run_until(by_stop ? M::kStopped : M::kReady, 120));
  }
}

TEST(MirrorSupervisor, AStallIsRecoveredThreeTimesInTenMinutesThenLatchedAndTheBudgetRefills) {
  Rig r;
  r.sup.do_focal_length(focal(1.0));
  ASSERT_TRUE(r.run_until(M::kReady, 120));
  auto stall = [&] {
    r.latch(FaultCode::watchdog);
    r.step();
  };
  for (int n = 1; n <= 3; ++n) {
    r.events.clear();
    stall();
    ASSERT_EQ(r.events.size(), 1u);
    EXPECT_EQ(r.events[0].code, "recovered");
    EXPECT_EQ(r.events[0].severity, MirrorEvent::Severity::kWarning);
    EXPECT_NE(r.events[0].text.find(std::to_string(n) + " of 3 within 600 s"), std::string::npos) << r.events[0].text;
    EXPECT_TRUE(r.last.clear_fault);
    EXPECT_NE(r.sup.mode(), M::kFault);
    ASSERT_TRUE(r.run_until(M::kReady, 60));
  }
  r.events.clear();
  stall();
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_EQ(r.events[0].code, "stall_fault");
  EXPECT_EQ(r.events[0].severity, MirrorEvent::Severity::kError);
  EXPECT_EQ(r.sup.mode(), M::kFault);
  EXPECT_EQ(r.sup.status().fault_code, FaultCode::stall);  // the budget, not the plant, latched it
  r.mono_ns += 700 * kSecond;  // the budget refills, but a latched fault stays the operator's
  r.run(1.0);
  EXPECT_EQ(r.sup.mode(), M::kFault);
  EXPECT_EQ(r.events.size(), 1u);
  r.sup.do_focal_length(focal(1.0));
  ASSERT_TRUE(r.run_until(M::kReady, 120));
  r.events.clear();
  stall();  // a new window: recovered again
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_EQ(r.events[0].code, "recovered");
  EXPECT_NE(r.events[0].text.find("1 of 3"), std::string::npos) << r.events[0].text;
}

TEST(MirrorSupervisor, FaultsAreToldApartByTheirCodeNotTheirText) {
  Rig r;
  r.sup.do_focal_length(focal(1.0));
  ASSERT_TRUE(r.run_until(M::kSettling, 60));
  r.latch(FaultCode::end_stop);
  r.reason = "watchdog: worded like the watchdog";
  r.step();
  EXPECT_EQ(r.sup.mode(), M::kFault);  // not taken for a stall
  EXPECT_TRUE(r.events.empty());
  EXPECT_FALSE(r.last.clear_fault);
}

TEST(MirrorSupervisor, AWatchdogFaultBeforeTheFirstAnswerIsNotAStall) {
  Rig r;
  r.latch(FaultCode::watchdog);
  r.step();
  EXPECT_EQ(r.sup.mode(), M::kFault);
  EXPECT_TRUE(r.events.empty());
  EXPECT_FALSE(r.last.clear_fault);
}

/// A drive coasting at `w` (the fluid co-rotating), its controller killed.
Rig restarted(double w) {
  Rig r;
  DriveState x;
  x.w_c = x.w_f = w;
  r.drive.set_state(x);
  return r;
}

TEST(MirrorSupervisor, ARestartResumesTheSavedTargetOnlyAfterThePlantsWatchdog) {
  const double w = quick().params.default_rate_rad_s() - 0.03;
  {
    Rig r = restarted(w);
    r.sup.restore({{false, 1.0}, false, 0});
    EXPECT_TRUE(r.sup.resume_pending());
    r.latch(FaultCode::watchdog);
    r.step();
    EXPECT_FALSE(r.sup.resume_pending());
    ASSERT_EQ(r.events.size(), 1u);
    EXPECT_EQ(r.events[0].code, "recovered");
    EXPECT_EQ(r.events[0].severity, MirrorEvent::Severity::kInfo);
    EXPECT_NE(r.events[0].text.find("restarted after a crash"), std::string::npos);
    EXPECT_TRUE(r.last.clear_fault);
    EXPECT_LT(std::abs(r.last.voltage_v), 1.0);  // planned from the measured rate: no jump
    const auto s = r.sup.take_save();
    ASSERT_TRUE(s);
    EXPECT_EQ(s->target, (MirrorTarget{false, 1.0}));
    EXPECT_FALSE(s->ended);
    EXPECT_EQ(r.sup.target(), (MirrorTarget{false, 1.0}));
    ASSERT_TRUE(r.run_until(M::kReady, 60));
    EXPECT_EQ(r.modes.front(), M::kStopped);
    for (M m : r.modes) EXPECT_NE(m, M::kFault);
  }
  {  // a saved stop is resumed as a spin-down
    Rig r = restarted(w);
    r.sup.restore({{true, 0.0}, false, 0});
    r.latch(FaultCode::watchdog);
    r.step();
    r.step();
    EXPECT_EQ(r.sup.mode(), M::kSpinningDown);
    ASSERT_TRUE(r.run_until(M::kStopped, 120));
  }
  for (const std::optional<FaultCode> f : {std::optional<FaultCode>(), std::optional(FaultCode::end_stop)}) {
    // not resumed: the operator acts
    Rig r = restarted(w);
    r.sup.restore({{false, 1.0}, false, 0});
    if (f) r.latch(*f);
    r.step();
    EXPECT_TRUE(r.events.empty());
    EXPECT_FALSE(r.sup.resume_pending());
    EXPECT_FALSE(r.sup.target());
    const auto s = r.sup.take_save();
    ASSERT_TRUE(s);
    EXPECT_TRUE(s->ended);
    EXPECT_EQ(s->target, (MirrorTarget{false, 1.0}));
    // No fault: the law, seeded from the measured state, holds the coasting rate.
    if (!f) EXPECT_NE(r.sup.mode(), M::kFault);
    else EXPECT_EQ(r.sup.mode(), M::kFault);
    EXPECT_FALSE(r.last.clear_fault);
  }
  {  // an ended target (a clean stop) is nothing to resume
    Rig r = restarted(w);
    r.sup.restore({{false, 1.0}, true, 0});
    EXPECT_FALSE(r.sup.resume_pending());
    r.latch(FaultCode::watchdog);
    r.step();
    EXPECT_EQ(r.sup.mode(), M::kFault);
    EXPECT_TRUE(r.events.empty());
  }
  {  // an operator's command before the first state supersedes the saved target
    Rig r = restarted(w);
    r.sup.restore({{false, 1.0}, false, 0});
    r.sup.do_focal_length(focal(1.2));
    EXPECT_FALSE(r.sup.resume_pending());
    EXPECT_EQ(r.sup.take_save()->target, (MirrorTarget{false, 1.2}));
  }
}

TEST(MirrorSupervisor, ACleanStopEndsTheSavedTarget) {
  Rig r;
  r.sup.shutdown();
  EXPECT_FALSE(r.sup.take_save());  // nothing to end
  r.sup.do_focal_length(focal(1.0));
  (void)r.sup.take_save();
  r.run(0.1);
  r.sup.shutdown();
  auto s = r.sup.take_save();
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->ended);
  EXPECT_GT(s->t_ns, 0);
  Rig p;  // a saved target still waiting is ended too
  p.sup.restore({{false, 1.0}, false, 0});
  p.sup.shutdown();
  s = p.sup.take_save();
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->ended);
  EXPECT_EQ(s->target, (MirrorTarget{false, 1.0}));
}

TEST(MirrorSupervisor, ANonFiniteStateIsNotAnsweredAndChangesNothing) {
  Rig r;
  r.sup.do_focal_length(focal(1.0));
  r.run(1.0);
  const auto steps = r.sup.steps();
  const M mode = r.sup.mode();
  MirrorInput in{1, 5, {std::nan(""), 0.0}, false, FaultCode::none, "", 0};
  EXPECT_FALSE(r.sup.step(in).answered);
  in.m = {1.0, INFINITY};
  EXPECT_FALSE(r.sup.step(in).answered);
  EXPECT_EQ(r.sup.steps(), steps);
  EXPECT_EQ(r.sup.mode(), mode);
}

TEST(MirrorSupervisor, TheStateFileRoundTripsAndABadOneIsRefusedNamingTheField) {
  for (const SavedMirrorTarget& s : {SavedMirrorTarget{{false, 1.2}, false, 17}, SavedMirrorTarget{{true, 0}, true, 5}}) {
    const SavedMirrorTarget back = SavedMirrorTarget::from_json(s.to_json(), "state.json");
    EXPECT_EQ(back.target, s.target);
    EXPECT_EQ(back.ended, s.ended);
    EXPECT_EQ(back.t_ns, s.t_ns);
  }
  Json j = SavedMirrorTarget{{false, 1.2}, false, 17}.to_json();
  j["focal_length_m"] = -2;
  EXPECT_NE(refusal([&] { (void)SavedMirrorTarget::from_json(j, "state.json"); }).find("focal_length_m"),
            std::string::npos);
  j = SavedMirrorTarget{{false, 1.2}, false, 17}.to_json();
  j["target"] = "spinning";
  EXPECT_NE(refusal([&] { (void)SavedMirrorTarget::from_json(j, "state.json"); }).find("target"), std::string::npos);
  EXPECT_STREQ(to_string(M::kSpinningDown), "SPINNING_DOWN");
}

}  // namespace

// ---- mirror-focal-length acks that say when it is done (issue 23 item 5) -----------------------

namespace {

struct TimedAck {
  double t_s;
  supervisor::Ack ack;
};

/// A rig that answers one command as the daemon's desk does: the handler's expected duration
/// (ACCEPTED, IN_PROGRESS), then the supervisor's later acks after each step.
struct AckRig : Rig {
  std::vector<TimedAck> acks;
  double t() const { return static_cast<double>(seq) * 1e-3; }
  void command(const std::string& id, double f) {
    const double eta = sup.do_focal_length(focal(f), id);
    acks.push_back({t(), {id, "", supervisor::AckState::accepted, "", eta, ""}});
    acks.push_back({t(), {id, "", supervisor::AckState::in_progress, "", eta, ""}});
    drain();
  }
  void drain() {
    for (auto& a : sup.take_acks()) acks.push_back({t(), a});
  }
  /// Steps until `id` has its final ack, at most max_s.
  bool run_to_final(const std::string& id, double max_s) {
    for (int k = 0; k < static_cast<int>(max_s * 1000); ++k) {
      step();
      drain();
      if (final_of(id)) return true;
    }
    return false;
  }
  const TimedAck* final_of(const std::string& id) const {
    for (const auto& a : acks)
      if (a.ack.command_id == id && supervisor::is_final(a.ack.state)) return &a;
    return nullptr;
  }
  /// The last IN_PROGRESS of `id` that announced an ETA.
  const TimedAck* announced(const std::string& id) const {
    const TimedAck* last = nullptr;
    for (const auto& a : acks)
      if (a.ack.command_id == id && a.ack.state == supervisor::AckState::in_progress && a.ack.expected_duration_s > 0)
        last = &a;
    return last;
  }
  int finals(const std::string& id) const {
    int n = 0;
    for (const auto& a : acks) n += a.ack.command_id == id && supervisor::is_final(a.ack.state);
    return n;
  }
};

}  // namespace

// Random focal lengths, from rest and as refocuses from READY: IN_PROGRESS with the ETA from the
// spin-up profile's remaining time plus the ready hold (also MirrorStatus.eta_s), then COMPLETE
// when READY; the ETA (the profile and the fluid's settle predicted along it) is the time it took,
// to 1 s: the prediction runs the law's fluid model on the reference, the mirror follows it with
// the speed loop's error.
TEST(MirrorAcks, TheAnnouncedEtaIsTheTimeToReadyAndIsInTheStatus) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> f(0.8, 3.0);
  AckRig r;
  r.run(0.01);
  double worst = 0;
  for (int i = 0; i < 8; ++i) {
    const std::string id = "f" + std::to_string(i);
    r.command(id, f(rng));
    if (r.announced(id) == nullptr) {  // planned at the first step when the law was inactive
      r.step();
      r.drain();
    }
    const TimedAck* a = r.announced(id);
    ASSERT_NE(a, nullptr) << id;
    EXPECT_NEAR(r.sup.status().eta_s, a->ack.expected_duration_s, 1e-9);  // everyone sees it
    EXPECT_EQ(r.sup.status().command, id);
    const double at = a->t_s, eta = a->ack.expected_duration_s;
    ASSERT_TRUE(r.run_to_final(id, 300)) << id;
    const TimedAck* done = r.final_of(id);
    EXPECT_EQ(done->ack.state, supervisor::AckState::complete) << done->ack.reason;
    EXPECT_EQ(r.sup.mode(), M::kReady);
    const double err = std::abs(done->t_s - at - eta);
    EXPECT_LE(err, 1.0) << id << ": took " << done->t_s - at << " s, announced " << eta << " s";
    worst = std::max(worst, err);
    EXPECT_EQ(r.finals(id), 1);
    EXPECT_EQ(r.sup.status().eta_s, -1.0);  // READY: nothing to reach
    EXPECT_EQ(r.sup.status().command, "");
    r.run(0.5);
    EXPECT_EQ(r.finals(id), 1);  // nothing after the final ack
  }
  std::printf("mirror acks: 8 focal lengths, |took - announced ETA| at most %.3f s\n", worst);
}

// The deployed mirror (the ~3 minute spin-up of the issue): the ETA comes from its profile.
TEST(MirrorAcks, TheDeployedSpinUpAnnouncesItsMinutesAndTakesThem) {
  AckRig r;
  r.cfg = MirrorConfig::load(default_deploy_dir() / "config" / "mirror.json");
  r.sup = MirrorSupervisor{r.cfg.params, r.cfg.control, kHold_s};
  r.drive = MirrorDrive{r.cfg.params};
  r.run(0.01);
  r.command("f", r.cfg.params.focal_length_m);
  const TimedAck* a = r.announced("f");
  ASSERT_NE(a, nullptr);
  const double at = a->t_s, eta = a->ack.expected_duration_s;
  EXPECT_GT(eta, 60.0);  // minutes, not an instant COMPLETE
  ASSERT_TRUE(r.run_to_final("f", 2 * eta + 60));
  const TimedAck* done = r.final_of("f");
  EXPECT_EQ(done->ack.state, supervisor::AckState::complete) << done->ack.reason;
  const double took = done->t_s - at;
  EXPECT_NEAR(took, eta, 0.01 * eta) << "announced " << eta << " s";
  std::printf("deployed mirror: spin-up to %.3f m announced %.1f s, READY after %.1f s\n", r.cfg.params.focal_length_m,
              eta, took);
}

// A newer mirror command supersedes the open one with the reason; a latched fault fails it with
// the fault's code and reason; a stall within the budget is recovered, re-planned, announced
// again, and the command still completes.
TEST(MirrorAcks, ANewerCommandSupersedesAFaultFailsAndARecoveredStallGoesOn) {
  {
    AckRig r;
    r.run(0.01);
    r.command("a", 1.0);
    r.run(0.5);
    r.command("b", 1.5);
    ASSERT_TRUE(r.final_of("a"));
    EXPECT_EQ(r.final_of("a")->ack.state, supervisor::AckState::superseded);
    EXPECT_EQ(r.final_of("a")->ack.reason, "superseded by mirror-focal-length b");
    r.run(0.5);
    r.sup.do_stop(Json::object());
    r.drain();
    ASSERT_TRUE(r.final_of("b"));
    EXPECT_EQ(r.final_of("b")->ack.state, supervisor::AckState::superseded);
    EXPECT_EQ(r.final_of("b")->ack.reason, "superseded by mirror-stop");
    EXPECT_EQ(r.finals("a") + r.finals("b"), 2);
  }
  {
    AckRig r;
    r.run(0.01);
    r.command("c", 1.0);
    r.run(1.0);
    r.latch(FaultCode::end_stop);
    ASSERT_TRUE(r.run_to_final("c", 1));
    EXPECT_EQ(r.final_of("c")->ack.state, supervisor::AckState::failed);
    EXPECT_NE(r.final_of("c")->ack.reason.find("END_STOP"), std::string::npos) << r.final_of("c")->ack.reason;
    EXPECT_NE(r.final_of("c")->ack.reason.find("over-current"), std::string::npos) << r.final_of("c")->ack.reason;
  }
  {
    AckRig r;
    r.run(0.01);
    r.command("d", 1.0);
    r.run(1.0);
    const TimedAck first = *r.announced("d");
    r.latch(FaultCode::watchdog);  // this controller stalled: recovered, planned again from the measured rate
    r.run(1.0);
    r.drain();
    ASSERT_TRUE(r.run_to_final("d", 300));
    EXPECT_EQ(r.final_of("d")->ack.state, supervisor::AckState::complete) << r.final_of("d")->ack.reason;
    EXPECT_EQ(r.finals("d"), 1);
    EXPECT_GE(r.announced("d")->t_s, first.t_s);
  }
}

// Defence in depth (issue 13) without transport: one voice per stream (service::OneVoice), Events
// that stay useful under a flood (service::EventCoalescer), the plausible reference
// (tracking::PlausibleReference) and bounded quotes of outside input.
#include <gtest/gtest.h>

#include <limits>
#include <numbers>
#include <random>

#include "service/events.hpp"
#include "service/one_voice.hpp"
#include "service/sim_clock_voice.hpp"
#include "plant/interlock.hpp"
#include "plant/plant.hpp"
#include "config/scenario.hpp"
#include "supervisor/state_continuity.hpp"
#include "tracking/plausible.hpp"
#include "util/log.hpp"

using namespace lmt;

namespace {
constexpr double kRad = std::numbers::pi / 180.0;
constexpr std::int64_t kMs = 1'000'000;
}  // namespace

// ---- the Event history's marks --------------------------------------------------------------------

TEST(EventMarks, TheFirstOfACodeIsItsFirstMarkEveryLaterOneItsLastAndTheCodesAreBounded) {
  service::EventMarks m;
  using Mark = service::EventMarks::Mark;
  EXPECT_EQ(m.mark("a"), Mark::first);
  EXPECT_EQ(m.mark("a"), Mark::last);
  EXPECT_EQ(m.mark("a"), Mark::last);
  EXPECT_EQ(m.mark("b"), Mark::first);
  for (std::size_t k = 2; k < service::EventMarks::kMaxCodes; ++k) EXPECT_EQ(m.mark(std::to_string(k)), Mark::first);
  EXPECT_EQ(m.mark("one too many"), Mark::none);  // published all the same, unmarked
  EXPECT_EQ(m.mark("one too many"), Mark::none);
  EXPECT_EQ(m.mark("b"), Mark::last);  // the codes already marked go on
}

// ---- one voice ---------------------------------------------------------------------------------

using Verdict = service::OneVoice::Verdict;
using Fact = service::OneVoice::Fact;

TEST(OneVoice, TheFirstWriterIsFollowedASecondIsRefusedAndReportedOnce) {
  service::OneVoice v;
  EXPECT_EQ(v.judge(11), Verdict::adopt);
  EXPECT_EQ(v.previous(), 0u);
  for (int k = 1; k < 2000; ++k) {  // both at 1 kHz: the voice's samples followed, the other's never
    EXPECT_EQ(v.judge(11), Verdict::follow);
    EXPECT_EQ(v.judge(22), k == 1 ? Verdict::refuse_new : Verdict::refuse);
  }
  EXPECT_EQ(v.voice(), 11u);
  EXPECT_EQ(v.refused(), 1999u);
  EXPECT_EQ(v.alive(), 2);  // this mount's writers heard, both alive
}

// The review's takeover: the voice silent (a stall), another writer speaking all the while. As
// long as the voice's liveliness holds, however long the silence, it keeps the voice.
TEST(OneVoice, ASilenceOfALiveWriterNeverHandsOver) {
  service::OneVoice v;
  v.judge(11);
  for (int k = 0; k < 100'000; ++k) EXPECT_NE(v.judge(22), Verdict::adopt) << k;  // 11 silent, alive
  EXPECT_TRUE(v.learn(11, Fact::alive));  // its liveliness asserted again: nothing changes
  EXPECT_EQ(v.judge(22), Verdict::refuse);
  EXPECT_EQ(v.voice(), 11u);
  EXPECT_EQ(v.judge(11), Verdict::follow);
}

TEST(OneVoice, LivelinessLossDisposeOrParticipantLossHandsOverAndTheNewVoiceIsNamed) {
  // The lease expired: gone for the voice.
  {
    service::OneVoice v;
    v.judge(11);
    EXPECT_EQ(v.judge(22), Verdict::refuse_new);
    EXPECT_TRUE(v.learn(11, Fact::lapsed));
    EXPECT_FALSE(v.voice_alive());
    EXPECT_EQ(v.judge(22), Verdict::adopt);
    EXPECT_EQ(v.voice(), 22u);
    EXPECT_EQ(v.previous(), 11u);
    EXPECT_EQ(v.previous_life(), Fact::lapsed);
  }
  // Disposed by the voice (an orderly stop); a dispose by another writer changes nothing.
  {
    service::OneVoice v;
    v.judge(11);
    EXPECT_FALSE(v.disposed(22));
    EXPECT_EQ(v.judge(22), Verdict::refuse_new);
    EXPECT_TRUE(v.disposed(11));
    EXPECT_EQ(v.judge(22), Verdict::adopt);
    EXPECT_EQ(v.previous_life(), Fact::gone);
    EXPECT_EQ(v.judge(11), Verdict::refuse_new);  // a gone voice never takes it back
  }
  // Deleted, or its participant left discovery.
  {
    service::OneVoice v;
    v.judge(11);
    EXPECT_TRUE(v.learn(11, Fact::gone));
    EXPECT_EQ(v.judge(33), Verdict::adopt);
    EXPECT_EQ(v.previous(), 11u);
    EXPECT_EQ(v.alive(), 1);
    EXPECT_FALSE(v.learn(11, Fact::alive)) << "forgotten";
  }
}

// How the review's real controller came to be blamed: it stalled past its lease, a rogue that
// spoke meanwhile became the voice, and the real one, back, was refused and named. Now the real
// one, the same writer, takes its voice back, and the blame goes to the rogue.
TEST(OneVoice, ALapsedVoiceThatSpeaksAgainTakesItBackAndTheBlameGoesToTheWriterNotFollowed) {
  service::OneVoice v;
  const std::uint64_t real = 11, rogue = 22;
  v.judge(real);
  EXPECT_EQ(v.judge(rogue), Verdict::refuse_new);  // blamed while the real one speaks
  v.learn(real, Fact::lapsed);                      // the real one held past its lease
  EXPECT_EQ(v.judge(rogue), Verdict::adopt);
  EXPECT_EQ(v.judge(rogue), Verdict::follow);
  EXPECT_EQ(v.judge(real), Verdict::reclaim);       // it was not gone: the voice again
  EXPECT_EQ(v.voice(), real);
  EXPECT_EQ(v.previous(), rogue);
  EXPECT_EQ(v.judge(rogue), Verdict::refuse_new);   // the rogue, not followed, blamed (again)
  EXPECT_EQ(v.judge(rogue), Verdict::refuse);
  EXPECT_EQ(v.judge(real), Verdict::follow);
  // A voice replaced after its lease expired and then deleted never comes back.
  service::OneVoice w;
  w.judge(real);
  w.learn(real, Fact::lapsed);
  w.judge(rogue);
  w.learn(real, Fact::gone);
  EXPECT_EQ(w.judge(real), Verdict::refuse_new);
  EXPECT_EQ(w.voice(), rogue);
}

// Property: whatever the order of samples and facts, the voice changes only on the sample of a
// writer after the voice has gone (lapsed, disposed, deleted) or by the reclaim of a lapsed
// voice; and a refusal never names the voice.
TEST(OneVoice, RandomSequencesChangeTheVoiceOnlyAfterItHasGone) {
  std::mt19937_64 rng(7);
  int changes = 0, reclaims = 0;
  for (int run = 0; run < 200; ++run) {
    service::OneVoice v;
    std::uint64_t replaced = 0;  // the voice before the last adopt
    for (int k = 0; k < 500; ++k) {
      const std::uint64_t w = 1 + rng() % 5;
      const int what = static_cast<int>(rng() % 10);
      const std::uint64_t before = v.voice();
      const bool was_alive = v.voice_alive();
      if (what < 7) {
        const Verdict r = v.judge(w);
        if (v.voice() != before) {
          ++changes;
          ASSERT_TRUE(!was_alive || r == Verdict::reclaim) << run << " " << k;  // a live voice is never replaced ...
          if (r == Verdict::reclaim) {
            ++reclaims;
            ASSERT_EQ(w, replaced) << run << " " << k;  // ... but by the lapsed one it replaced
          }
          if (r == Verdict::adopt) replaced = before;
        }
        if (r == Verdict::refuse_new || r == Verdict::refuse) {
          ASSERT_NE(w, v.voice());  // never blames the voice
        }
        ASSERT_EQ(w == v.voice(), r == Verdict::follow || r == Verdict::adopt || r == Verdict::reclaim);
        if (w == v.voice()) {
          ASSERT_TRUE(v.voice_alive());
        }
      } else if (what == 7) {
        v.learn(w, Fact::lapsed);
      } else if (what == 8) {
        v.learn(w, Fact::gone);
      } else {
        v.disposed(w);
      }
      if (what >= 7) {
        ASSERT_EQ(v.voice(), before);  // facts alone never change the voice
      }
    }
  }
  EXPECT_GT(changes, 1000);  // the sequences did exercise changes and reclaims
  EXPECT_GT(reclaims, 10);
}

// The Events: a change of voice is a WARNING naming both writers; the ERROR names the writer that
// is not followed first, never the voice as the intruder.
TEST(OneVoice, AChangeIsAWarningNamingBothAndTheBlameNamesTheWriterNotFollowed) {
  const auto guid = [](std::uint64_t w) { return "guid-" + std::to_string(w); };
  service::OneVoice v;
  auto e = service::voice_event("AxisState", v.judge(11), 11, v, guid);
  EXPECT_TRUE(e.code.empty()) << "the first voice is no change";
  e = service::voice_event("AxisState", v.judge(22), 22, v, guid);
  EXPECT_EQ(e.severity, lmt_EVENT_ERROR);
  EXPECT_EQ(e.code, "second_writer");
  EXPECT_LT(e.text.find("guid-22"), e.text.find("guid-11")) << e.text;  // the refused one named first
  EXPECT_NE(e.text.find("writer guid-22 is not this mount's followed writer (guid-11)"), std::string::npos) << e.text;
  v.learn(11, Fact::lapsed);
  e = service::voice_event("AxisState", v.judge(22), 22, v, guid);
  EXPECT_EQ(e.severity, lmt_EVENT_WARNING);
  EXPECT_EQ(e.code, "voice_changed");
  EXPECT_NE(e.text.find("now following writer guid-22"), std::string::npos) << e.text;
  EXPECT_NE(e.text.find("guid-11"), std::string::npos) << e.text;
  e = service::voice_event("AxisState", v.judge(11), 11, v, guid);  // the real one back
  EXPECT_EQ(e.severity, lmt_EVENT_WARNING);
  EXPECT_NE(e.text.find("writer guid-11, followed until its liveliness lease expired"), std::string::npos) << e.text;
  EXPECT_NE(e.text.find("writer guid-22, which took over meanwhile, is refused"), std::string::npos) << e.text;
  e = service::voice_event("AxisState", v.judge(22), 22, v, guid);
  EXPECT_EQ(e.code, "second_writer");
  EXPECT_NE(e.text.find("writer guid-22 is not this mount's followed writer (guid-11)"), std::string::npos) << e.text;
}

TEST(OneVoice, ManyWritersAreRefusedWithBoundedMemoryAndBoundedReports) {
  service::OneVoice v;
  v.judge(1);
  int reports = 0;
  for (std::uint64_t w = 2; w < 10'000; ++w) {
    v.judge(1);
    reports += v.judge(w) == Verdict::refuse_new;
  }
  EXPECT_EQ(reports, static_cast<int>(service::OneVoice::kMaxRemembered) - 1 + 1);  // each remembered one, then once
  EXPECT_EQ(v.voice(), 1u);
  EXPECT_LE(v.alive(), static_cast<int>(service::OneVoice::kMaxRemembered));
}

// ---- SimClock's bound --------------------------------------------------------------------------

namespace {
constexpr TimeNs kT0 = 1'677'729'600'000'000'000;  // 2023-03-02T04:00:00Z
constexpr TimeNs kSecond = 1'000'000'000;
}  // namespace

// Realtime: a clock that follows its steps and the wall is believed, published every 10 ms and
// read at any moment up to 50 ms late; the review's forged "300 s ahead" is refused, once.
TEST(ClockContinuity, RealtimeBelievesAClockOnTheWallAndRefusesOneThatRunsAheadWithOneReport) {
  using V = service::ClockContinuity::Verdict;
  service::ClockContinuity c(true);
  const double h = 0.001;
  EXPECT_EQ(service::ClockContinuity::bound_ns(h), kSecond);        // max(1 s, 10 h)
  EXPECT_EQ(service::ClockContinuity::bound_ns(0.5), 5 * kSecond);  // a coarse clock: 10 periods
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<std::int64_t> late(0, 50 * kMs);
  for (std::uint64_t k = 0; k <= 60'000; k += 10) {
    const std::int64_t m = static_cast<std::int64_t>(k) * kMs + late(rng);  // read up to 50 ms late
    ASSERT_EQ(c.judge(kT0 + static_cast<TimeNs>(k) * kMs, k, h, m), V::take) << k << ": " << c.why();
  }
  const std::int64_t m = 60'000 * kMs;
  // 300 s ahead, its steps consistent with it: ahead of the wall. Refused, reported once per run.
  EXPECT_EQ(c.judge(kT0 + 360 * kSecond, 360'000, h, m + 1 * kMs), V::refuse_new);
  EXPECT_NE(c.why().find("ahead of the wall clock"), std::string::npos) << c.why();
  for (int k = 0; k < 100; ++k) EXPECT_EQ(c.judge(kT0 + 360 * kSecond + k * 10 * kMs, 360'000 + 10 * k, h, m), V::refuse);
  // 300 s ahead with the steps of now: off its steps.
  EXPECT_EQ(c.judge(kT0 + 360 * kSecond, 60'010, h, m + 10 * kMs), V::refuse);
  // The real clock again: believed, and a new jump is a new report.
  EXPECT_EQ(c.judge(kT0 + 60'020 * kMs, 60'020, h, m + 20 * kMs), V::take);
  EXPECT_EQ(c.judge(kT0 + 61'030 * kMs + 5, 60'030, h, m + 30 * kMs), V::refuse_new);  // 1 s off its steps
  EXPECT_NE(c.why().find("off its steps' continuation"), std::string::npos) << c.why();
  EXPECT_EQ(c.judge(kT0 + 60'030 * kMs - kSecond + kMs, 60'030, h, m + 30 * kMs), V::take);  // 0.999 s: inside
  EXPECT_EQ(c.judge(kT0, 0, h, m + 40 * kMs), V::refuse_new);  // steps back: never, for one writer
  EXPECT_EQ(c.judge(kT0 + 60'040 * kMs, 60'040, 0.002, m + 40 * kMs), V::refuse);  // h changed
  EXPECT_EQ(c.judge(kT0 + 60'040 * kMs, 60'040, std::nan(""), m + 40 * kMs), V::refuse);
  EXPECT_NE(c.why().find("step_s"), std::string::npos) << c.why();
}

// A plant held for 5 s falls behind the wall and catches up at once: believed throughout. A
// restarted plant (a new voice) counts its steps from 0: believed; one that starts ahead of the
// wall is not.
TEST(ClockContinuity, AHeldPlantThatCatchesUpAndARestartedOneAreBelieved) {
  using V = service::ClockContinuity::Verdict;
  service::ClockContinuity c(true);
  const double h = 0.001;
  ASSERT_EQ(c.judge(kT0, 0, h, 0), V::take);
  ASSERT_EQ(c.judge(kT0 + kSecond, 1000, h, kSecond), V::take);
  for (std::uint64_t k = 1010; k <= 6000; k += 10)  // the catch-up: 5 s of steps in 0.25 s, from 6 s on
    ASSERT_EQ(c.judge(kT0 + static_cast<TimeNs>(k) * kMs, k, h, 6 * kSecond + static_cast<std::int64_t>(k - 1000) * 50'000),
              V::take)
        << k << ": " << c.why();
  c.new_voice();
  EXPECT_EQ(c.judge(kT0 + 7 * kSecond, 0, h, 7 * kSecond), V::take) << c.why();  // restarted: from step 0
  EXPECT_EQ(c.judge(kT0 + 7 * kSecond + 10 * kMs, 10, h, 7 * kSecond + 10 * kMs), V::take);
  c.new_voice();
  EXPECT_EQ(c.judge(kT0 + 307 * kSecond, 0, h, 7 * kSecond + 20 * kMs), V::refuse_new) << "ahead of the wall";
}

// Lockstep: steps come as fast as the answers, at no fixed rate; t must follow its steps.
TEST(ClockContinuity, LockstepBelievesAnyPaceButNotATimeOffItsSteps) {
  using V = service::ClockContinuity::Verdict;
  service::ClockContinuity c(false);
  const double h = 0.001;
  ASSERT_EQ(c.judge(kT0, 0, h, 0), V::take);
  ASSERT_EQ(c.judge(kT0 + 50 * kSecond, 50'000, h, kSecond), V::take);  // 50 s of sim time in 1 s
  EXPECT_EQ(c.judge(kT0 + 350 * kSecond, 50'010, h, kSecond), V::refuse_new);
  EXPECT_EQ(c.judge(kT0 + 50 * kSecond + 20 * kMs, 50'020, h, kSecond), V::take);
}

// ---- the followed state's continuity -----------------------------------------------------------

namespace {
const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}
supervisor::StateContinuity::Noise deployed_like_noise() {
  supervisor::StateContinuity::Noise n;  // a 26-bit encoder, 0.05" and 0.1"/s of white noise
  n.position_rad = Eigen::Vector2d::Constant(0.05 / 206265.0);
  n.velocity_rad_s = Eigen::Vector2d::Constant(0.1 / 206265.0);
  n.quantum_rad = Eigen::Vector2d::Constant(2 * std::numbers::pi / (1 << 26));
  return n;
}
}  // namespace

// Property: the real mount (plant::MountPlant, the encoders on) under any torque within u_max --
// random, switching every step, the worst chattering a law could do -- inside its envelope and
// through its trips and brakes, never makes a followed state jump. Each run ends braked.
TEST(StateContinuity, NoTorqueWithinTheDriveMakesTheRealMountJump) {
  const auto& limits = env().telescope.limits;
  const model::MountModel model(env().telescope.params);
  const auto noise = deployed_like_noise();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1, 1);
  int trips = 0;
  for (int run = 0; run < 20; ++run) {
    plant::PlantConfig cfg;
    cfg.encoder.position_noise_rad = noise.position_rad;
    cfg.encoder.velocity_noise_rad_s = noise.velocity_rad_s;
    cfg.encoder.counts_per_rev = Eigen::Vector2d::Constant(1 << 26);
    cfg.encoder.seed = static_cast<std::uint64_t>(run + 1);
    plant::MountPlant p(env().telescope.params, cfg, {{unit(rng), 0.7 + 0.5 * unit(rng)}, {0, 0}});
    plant::Interlock il(false);
    il.set_envelope(plant::Envelope::from_limits(limits, 0.001));
    supervisor::StateContinuity c(model, limits, 0.001, noise, true);
    const double scale = run % 2 ? 1.0 : 0.02;  // saturated, or gentle (a law tracking)
    for (int k = 0; k < 3000; ++k) {
      const auto m = p.measure();
      const auto why = c.judge(1, static_cast<std::uint64_t>(p.steps()), m.q, m.qd, il.braked());
      ASSERT_FALSE(why) << "run " << run << " step " << k << ": " << *why;
      const Eigen::Vector2d u(scale * limits.u_max[0] * unit(rng), scale * limits.u_max[1] * unit(rng));
      il.apply({u, k < 2500, false, false});  // the last 0.5 s braked (enable false)
      if (il.braked()) p.step_braked();
      else p.step(il.torque());
      trips += il.check_envelope(p.true_state().qd).has_value();
    }
  }
  EXPECT_GT(trips, 0) << "the saturated runs reached the drive's trips";
}

// The review's forged state: the altitude shifted. A shift above the per-step bound (from the
// drive's torque and gravity through D(q)^-1, 1 ms) is a jump naming the axis; the steps of the
// same writer going back are one too; a restarted plant (a new writer from step 0) is not.
TEST(StateContinuity, AShiftedOrRewoundStateIsAJumpARestartedPlantIsNot) {
  const auto& limits = env().telescope.limits;
  const model::MountModel model(env().telescope.params);
  supervisor::StateContinuity c(model, limits, 0.001, deployed_like_noise(), true);
  const Eigen::Vector2d b = c.position_bound(0.001, Eigen::Vector2d::Zero(), false);
  std::printf("per-step position bound: azimuth %.2f\", altitude %.2f\" (|qdd| <= %.1f, %.1f rad/s^2)\n",
              b[0] * 206265, b[1] * 206265, c.accel_bound()[0], c.accel_bound()[1]);
  EXPECT_LT(b.maxCoeff(), 0.02 * kRad) << "a shift of 0.02 deg is caught at the step it appears";
  const Eigen::Vector2d q(0.3, 13.4 * kRad), qd(1e-4, 5e-5);
  for (const double shift_deg : {0.02, 1.0, 14.3}) {
    supervisor::StateContinuity c1(model, limits, 0.001, deployed_like_noise(), true);
    EXPECT_FALSE(c1.judge(1, 100, q, qd, false));
    EXPECT_FALSE(c1.judge(1, 101, q + qd * 0.001, qd, false));
    // A writer that took over (the voice's lease expired) and shifts the altitude.
    const auto why = c1.judge(2, 102, q + qd * 0.002 + Eigen::Vector2d(0, shift_deg * kRad), qd, false);
    ASSERT_TRUE(why) << shift_deg;
    EXPECT_NE(why->find("altitude"), std::string::npos) << *why;
    // The real plant back (its voice taken back): it continues its own last state.
    EXPECT_FALSE(c1.judge(1, 103, q + qd * 0.003, qd, false)) << shift_deg;
  }
  // The review's stall: the rogue followed after the plant's 500 ms lease, its state 0.5 s on
  // and shifted 14.3 deg: the speed bound (v_trip) catches it; the plant taking its voice back
  // continues from its own last state (not a jump, not a restart).
  {
    supervisor::StateContinuity g(model, limits, 0.001, deployed_like_noise(), true);
    g.judge(1, 1000, q, qd, false);
    const auto why = g.judge(2, 1500, q + qd * 0.5 + Eigen::Vector2d(0, 14.3 * kRad), qd, false);
    ASSERT_TRUE(why);
    EXPECT_NE(why->find("altitude"), std::string::npos) << *why;
    EXPECT_FALSE(g.judge(1, 1001, q + qd * 0.001, qd, false)) << "the plant, back, continues itself";
    const Eigen::Vector2d gap = g.position_bound(0.5, qd, false);
    std::printf("position bound over a 0.5 s gap: azimuth %.3f, altitude %.3f deg\n", gap[0] / kRad, gap[1] / kRad);
    EXPECT_LT(gap.maxCoeff(), 5 * kRad);
  }
  // A forged velocity: a jump too.
  supervisor::StateContinuity d(model, limits, 0.001, deployed_like_noise(), true);
  d.judge(1, 0, q, qd, false);
  EXPECT_TRUE(d.judge(1, 1, q + qd * 0.001, qd + Eigen::Vector2d(1.0, 0), false));
  // The same writer's steps going back: a jump; a new writer from step 0: a restarted plant.
  supervisor::StateContinuity e(model, limits, 0.001, deployed_like_noise(), true);
  e.judge(1, 500, q, qd, false);
  EXPECT_TRUE(e.judge(1, 10, q, qd, false));
  e.judge(1, 500, q, qd, false);
  EXPECT_FALSE(e.judge(2, 0, q + Eigen::Vector2d(0.01, 0.01), Eigen::Vector2d::Zero(), true));
  // Braking at v_max stops an axis within a step: not a jump.
  supervisor::StateContinuity f(model, limits, 0.001, deployed_like_noise(), true);
  const Eigen::Vector2d vmax = limits.v_max_deg_s * kRad;
  f.judge(1, 0, q, vmax, false);
  EXPECT_FALSE(f.judge(1, 1, q, Eigen::Vector2d::Zero(), true));
  // Without the envelope (a scenario with "limits": false) nothing is judged.
  supervisor::StateContinuity off(model, limits, 0.001, deployed_like_noise(), false);
  off.judge(1, 0, q, qd, false);
  EXPECT_FALSE(off.judge(1, 1, q + Eigen::Vector2d(0, 1), qd, false));
}

// ---- Events under a flood ---------------------------------------------------------------------

TEST(EventCoalescer, AFloodIsTheFirstFewThenOneSummaryWithTheCount) {
  service::EventCoalescer c;
  int published = 0;
  std::vector<service::EventCoalescer::Summary> summaries;
  // 13305 plant_restarted in 40 s (the second plant), with the flush every 100 ms.
  const int n = 13305;
  for (int k = 0; k < n; ++k) {
    const std::int64_t t = static_cast<std::int64_t>(k) * 40'000 * kMs / n;
    published += c.offer("plant_restarted", 1, "restarted at step " + std::to_string(k), t);
    if (k % 33 == 0)
      for (auto& s : c.flush(t)) summaries.push_back(s);
  }
  for (auto& s : c.flush(40'000 * kMs + 5'001 * kMs)) summaries.push_back(s);
  EXPECT_EQ(published, service::EventCoalescer::kBurstFree);
  ASSERT_EQ(summaries.size(), 1u);
  EXPECT_EQ(summaries[0].code, "plant_restarted");
  EXPECT_NE(summaries[0].text.find("x13305 in 40.0 s"), std::string::npos) << summaries[0].text;
  EXPECT_NE(summaries[0].text.find("restarted at step 13304"), std::string::npos) << summaries[0].text;  // the last
  // After the burst, the next one is published again as it comes.
  EXPECT_TRUE(c.offer("plant_restarted", 1, "again", 50'000 * kMs));
}

TEST(EventCoalescer, CodesAreIndependentAndAFewRepeatsAreAllPublished) {
  service::EventCoalescer c;
  for (int k = 0; k < service::EventCoalescer::kBurstFree; ++k) {
    EXPECT_TRUE(c.offer("recovered", 1, "r", k * 1000 * kMs));
    EXPECT_TRUE(c.offer("stall_fault", 2, "s", k * 1000 * kMs));
  }
  EXPECT_TRUE(c.flush(100'000 * kMs).empty());  // nothing held back: no summary
}

TEST(EventCoalescer, ALongBurstIsSummarisedAtLeastEveryMaxBurst) {
  service::EventCoalescer c;
  int summaries = 0;
  for (std::int64_t t = 0; t < 300'000 * kMs; t += 100 * kMs) {
    c.offer("x", 0, "x", t);
    summaries += static_cast<int>(c.flush(t).size());
  }
  EXPECT_GE(summaries, 4);  // 300 s of a continuous burst: one each 60 s, not none
  EXPECT_LE(summaries, 5);
}

TEST(Bounded, QuotesAtMostThePrefixAndSaysHowLongTheWholeWas) {
  const std::string big(1 << 20, 'x');
  const std::string b = bounded(big, 200);
  EXPECT_LT(b.size(), 260u);
  EXPECT_NE(b.find("1048576 bytes"), std::string::npos);
  EXPECT_EQ(bounded("short"), "short");
}

// ---- the plausible reference ------------------------------------------------------------------

namespace {
constexpr TimeNs kNow = 1'800'000'000'000'000'000;

/// A star-like track: constant acceleration from (az, alt) at the rates given, from now.
tracking::ReferenceSample star(std::uint64_t seq, std::uint64_t id = kNow) {
  const double t = static_cast<double>(seq) * 0.1;
  tracking::ReferenceSample s;
  s.track_id = id;
  s.seq = seq;
  s.t_ns = static_cast<TimeNs>(id) + static_cast<TimeNs>(seq) * 100'000'000;
  const Eigen::Vector2d q0(120 * kRad, 40 * kRad), v(0.004 * kRad, -0.003 * kRad), a(1e-7 * kRad, 2e-7 * kRad);
  s.q = q0 + v * t + 0.5 * a * t * t;
  s.qd = v + a * t;
  s.qdd = a;
  return s;
}
}  // namespace

TEST(PlausibleReference, AStarTrackIsAcceptedAllTheWay) {
  tracking::PlausibleReference p({}, 0.1);
  for (std::uint64_t k = 0; k < 36000; ++k) {  // an hour, each sample 20 s ahead of now
    const TimeNs now = star(k).t_ns - 20 * kNsPerSecond;
    ASSERT_FALSE(p.check(star(k), now)) << k << ": " << *p.check(star(k), now);
  }
}

TEST(PlausibleReference, AJerkLimitedProfileAtTheLimitsIsAcceptedBeyondThemRefused) {
  // A bang-bang jerk at j_max on the azimuth axis: the largest change the profile allows.
  const model::MountLimits lim;
  tracking::PlausibleReference p(lim, 0.1);
  const double j = lim.j_max_deg_s3[0] * kRad;
  tracking::ReferenceSample s = star(0);
  s.qd.setZero();
  s.qdd.setZero();
  ASSERT_FALSE(p.check(s, kNow));
  for (int k = 1; k <= 2; ++k) {  // jerk +j for 0.2 s (a reaches 1.6 deg/s^2 < a_max)
    const double dt = 0.1;
    tracking::ReferenceSample n = s;
    n.seq = s.seq + 1;
    n.t_ns = s.t_ns + 100'000'000;
    n.q[0] = s.q[0] + s.qd[0] * dt + 0.5 * s.qdd[0] * dt * dt + j * dt * dt * dt / 6;
    n.qd[0] = s.qd[0] + s.qdd[0] * dt + 0.5 * j * dt * dt;
    n.qdd[0] = s.qdd[0] + j * dt;
    ASSERT_FALSE(p.check(n, kNow)) << k << ": " << *p.check(n, kNow);
    s = n;
  }
  tracking::ReferenceSample bad = s;  // twice the jerk bound in acceleration
  bad.seq = s.seq + 1;
  bad.t_ns = s.t_ns + 100'000'000;
  bad.q[0] = s.q[0] + s.qd[0] * 0.1 + 0.5 * s.qdd[0] * 0.01;
  bad.qd[0] = s.qd[0] + s.qdd[0] * 0.1;
  bad.qdd[0] = s.qdd[0] + 2.5 * j * 0.1;
  const auto why = p.check(bad, kNow);
  ASSERT_TRUE(why);
  EXPECT_NE(why->find("qdd[0]"), std::string::npos) << *why;
}

TEST(PlausibleReference, EachHostileSampleIsRefusedNamingTheFieldAndTheRealOnesGoOn) {
  tracking::PlausibleReference p({}, 0.1);
  for (std::uint64_t k = 0; k <= 100; ++k) ASSERT_FALSE(p.check(star(k), kNow));
  const auto refused = [&](tracking::ReferenceSample s, const std::string& needle) {
    const auto why = p.check(s, kNow);
    ASSERT_TRUE(why) << needle;
    EXPECT_NE(why->find(needle), std::string::npos) << *why;
  };
  auto s = star(101);
  s.q[0] += 3 * kRad;
  refused(s, "q[0]");
  s = star(101);
  s.q[0] += 90 * kRad;
  refused(s, "q[0]");
  refused(star(101 + 100000), "seq");
  s = star(101);
  s.t_ns += 5'000'000'000;
  refused(s, "t_ns");
  s = star(101);
  s.track_id = std::numeric_limits<std::uint64_t>::max();
  refused(s, "track_id");
  s = star(101);
  s.qd[1] = 6 * kRad;
  refused(s, "v_max");
  s = star(101);
  s.qdd[0] = std::numeric_limits<double>::quiet_NaN();
  refused(s, "not finite");
  auto ahead = star(0, kNow + 1000'000'000'000);  // a new track starting 1000 s from now
  refused(ahead, "ahead of now");
  // None of them changed what the next real sample is judged against.
  for (std::uint64_t k = 101; k <= 200; ++k) ASSERT_FALSE(p.check(star(k), kNow)) << k;
  // A new track (a later id, near now) is accepted; the older track's samples then are not judged.
  EXPECT_FALSE(p.check(star(0, kNow + 60'000'000'000), kNow + 60'000'000'000));
  EXPECT_FALSE(p.check(star(201), kNow + 60'000'000'000));
}

TEST(PlausibleReference, RandomSamplesNeverCrashAndEveryAcceptedOneIsWithinTheLimits) {
  const model::MountLimits lim;
  tracking::PlausibleReference p(lim, 0.1);
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-1, 1);
  tracking::ReferenceSample s = star(0);
  for (int k = 0; k < 100000; ++k) {
    tracking::ReferenceSample n = s;
    n.seq = s.seq + (rng() % 3);
    n.t_ns = s.t_ns + static_cast<TimeNs>(n.seq - s.seq) * 100'000'000 + (rng() % 4 == 0 ? 3'000'000 : 0);
    n.q += Eigen::Vector2d(u(rng), u(rng)) * 1e-4;
    n.qd += Eigen::Vector2d(u(rng), u(rng)) * 1e-3;
    n.qdd += Eigen::Vector2d(u(rng), u(rng)) * 1e-2;
    if (!p.check(n, kNow)) {
      EXPECT_LE(n.qd.cwiseAbs().maxCoeff(), lim.v_max_deg_s.maxCoeff() * kRad);
      EXPECT_LE(n.qdd.cwiseAbs().maxCoeff(), lim.a_max_deg_s2.maxCoeff() * kRad);
      s = n;
    }
  }
}

// The batch simulator's pieces: Table 2 metrics on signals with known answers, scenario
// validation, and closed-loop properties of the batch loop (exact tracking under a perfect model,
// bounded error through law switches, determinism across threads).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "astro/bodies.hpp"
#include "astro/coordinates.hpp"
#include "sim/simulation.hpp"

using namespace lmt;
using namespace lmt::sim;
using namespace lmt::config;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

const Environment& env() {
  static const Environment e = Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

Scenario regulus(double duration_s) {
  Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  s.duration_s = duration_s;
  return s;
}

template <class F>
void expect_config_error(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "accepted; expected an error mentioning '" << needle << "'";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(Metrics, SettlingRmsAndMaximaOnAKnownSignal) {
  // Reference 100 deg; error 50 deg until 2 s, then a 0.1 deg sine (inside the 1 % band).
  MetricsConfig c;
  c.steady_from_s = 5.0;
  TrackingMetrics m(c);
  const double h = 1e-3;
  for (int k = 0; k < 20000; ++k) {
    const double t = k * h;
    const double e = t < 2.0 ? 50 * kDeg : 0.1 * kDeg * std::sin(2 * std::numbers::pi * t);
    const Eigen::Vector2d ref(100 * kDeg, 40 * kDeg);
    m.add(t, ref, ref - Eigen::Vector2d(e, 0.0), Eigen::Vector2d(t < 1 ? -7.0 : 1.0, 0.5));
  }
  const auto r = m.result();
  EXPECT_NEAR(r[0].settling_time_s.value(), 2.0, 1e-9);
  EXPECT_NEAR(r[0].rms_error_deg, 0.1 / std::sqrt(2.0), 1e-4);  // RMS of a sine over whole periods
  EXPECT_NEAR(r[0].max_abs_error_deg_steady, 0.1, 1e-6);
  EXPECT_DOUBLE_EQ(r[0].max_abs_torque_nm, 7.0);
  EXPECT_DOUBLE_EQ(r[1].settling_time_s.value(), 0.0);
  EXPECT_DOUBLE_EQ(r[1].rms_error_deg, 0.0);
  EXPECT_EQ(r[0].steady_samples, 15000);
}

TEST(Metrics, SteadyPartRestartsAfterALateExcursion) {
  MetricsConfig c;
  c.steady_from_s = 1.0;
  TrackingMetrics m(c);
  const Eigen::Vector2d ref(10 * kDeg, 10 * kDeg);
  for (int k = 0; k < 5000; ++k) {
    const double t = k * 1e-3;
    const double e = (t >= 3.0 && t < 3.5) ? 1.0 * kDeg : 0.01 * kDeg;  // 1 deg > 1 % of 10 deg
    m.add(t, ref, ref - Eigen::Vector2d(e, e), Eigen::Vector2d::Zero());
  }
  const auto r = m.result();
  EXPECT_NEAR(r[0].settling_time_s.value(), 3.5, 1e-9);
  EXPECT_NEAR(r[0].rms_error_deg, 0.01, 1e-12);
  EXPECT_EQ(r[0].steady_samples, 1500);
}

TEST(Metrics, DisturbanceDeviationAndRecovery) {
  MetricsConfig c;
  c.disturbance_on_s = 1.0;
  c.disturbance_off_s = 2.0;
  c.recovery_band_arcsec = 1.0;
  TrackingMetrics m(c);
  const Eigen::Vector2d ref(1.0, 1.0);
  for (int k = 0; k < 4000; ++k) {
    const double t = k * 1e-3;
    double e1 = 0, e2 = 0;
    if (t >= 1.0 && t < 1.5) e1 = 10 * kArcsec;           // settles under the disturbance at 1.5 s
    if (t >= 1.0 && t < 2.7) e2 = 20 * kArcsec;           // recovers 0.7 s after it ends
    m.add(t, ref, ref - Eigen::Vector2d(e1, e2), Eigen::Vector2d::Zero());
  }
  const auto r = m.result();
  EXPECT_NEAR(r[0].max_deviation_deg * 3600, 10.0, 1e-9);
  ASSERT_TRUE(r[0].settled_under_disturbance_s);
  EXPECT_NEAR(*r[0].settled_under_disturbance_s, 0.5, 1e-9);
  ASSERT_TRUE(r[0].recovery_time_s);
  EXPECT_NEAR(*r[0].recovery_time_s, 0.0, 1e-12);
  EXPECT_FALSE(r[1].settled_under_disturbance_s);
  ASSERT_TRUE(r[1].recovery_time_s);
  EXPECT_NEAR(*r[1].recovery_time_s, 0.7, 1e-9);
}

TEST(Metrics, NeverSettledAndRunEndingInsideTheDisturbanceReportNothing) {
  MetricsConfig c;
  c.disturbance_on_s = 1.0;
  c.disturbance_off_s = 5.0;  // the run ends at 2 s, inside the disturbance
  TrackingMetrics m(c);
  const Eigen::Vector2d ref(1.0, 1.0);
  for (int k = 0; k < 2000; ++k) m.add(k * 1e-3, ref, Eigen::Vector2d(0.5, 1.0), Eigen::Vector2d::Zero());
  const auto r = m.result();
  EXPECT_FALSE(r[0].settling_time_s) << "still 50 % off at the end: not settled";
  EXPECT_TRUE(r[1].settling_time_s);
  EXPECT_FALSE(r[0].recovery_time_s) << "the disturbance never ended: no recovery to report";
  EXPECT_FALSE(r[1].recovery_time_s);
}

TEST(Metrics, WrapPi) {
  for (double a = -20; a < 20; a += 0.37) {
    const double w = wrap_pi(a);
    EXPECT_GT(w, -std::numbers::pi);
    EXPECT_LE(w, std::numbers::pi);
    EXPECT_NEAR(std::remainder(a - w, 2 * std::numbers::pi), 0.0, 1e-12);
  }
}

TEST(Scenario, ShippedScenariosLoad) {
  const Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  EXPECT_EQ(s.steps(), 14'400'000);
  EXPECT_EQ(format_utc_iso8601(s.start, 0), "2023-03-02T04:00:00Z");
  EXPECT_EQ(s.target.star.value_or(""), "Regulus");
  const Scenario d = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-disturbance.json");
  ASSERT_EQ(d.plant.disturbances.size(), 1u);
  EXPECT_DOUBLE_EQ(*d.metrics.disturbance_on_s, 10.0);
  EXPECT_DOUBLE_EQ(*d.metrics.disturbance_off_s, 20.0);
}

TEST(Scenario, RejectsBadFieldsNamingThem) {
  const Json good = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  auto with = [&](const std::string& key, const Json& v) {
    Json j = good;
    j[key] = v;
    return j;
  };
  expect_config_error([&] { Scenario::from_json(with("duration_s", -5), "s"); }, "s.duration_s");
  expect_config_error([&] { Scenario::from_json(with("duration_s", "long"), "s"); }, "s.duration_s");
  expect_config_error([&] { Scenario::from_json(with("step_s", 0.0), "s"); }, "s.step_s");
  expect_config_error([&] { Scenario::from_json(with("start_utc", "2023-02-30T00:00:00Z"), "s"); }, "s.start_utc");
  expect_config_error([&] { Scenario::from_json(with("controller", "pid"), "s"); }, "tida-pbc, idc, nbc-stsm");
  expect_config_error([&] { Scenario::from_json(with("target", Json::object()), "s"); }, "\"star\"");
  expect_config_error([&] { Scenario::from_json(with("target", Json{{"ra_deg", 400}, {"dec_deg", 0}}), "s"); },
                      "s.target.ra_deg");
  expect_config_error([&] { Scenario::from_json(with("target", Json{{"ra_deg", 10}, {"dec_deg", NAN}}), "s"); },
                      "s.target.dec_deg");
  expect_config_error([&] { Scenario::from_json(with("speed", 3), "s"); }, "speed");
  expect_config_error([&] { Scenario::from_json(with("ephemeris", Json{{"model", "vsop"}}), "s"); }, "erfa, eq83");
}

// The target as astronomers write it: "ra"/"dec" strings or degrees beside "ra_deg"/"dec_deg",
// and "frame": "apparent" taken to ICRS at start_utc (the scenario keeps ICRS from then on).
TEST(Scenario, ATargetAsAstronomersWriteItIsItsIcrsPlace) {
  Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  j["target"] = Json{{"ra", "10h08m22.3s"}, {"dec", "+11:58:02"}};
  Scenario s = Scenario::from_json(j, "s");
  EXPECT_EQ(s.target.ra_deg, astro::parse_ra("10h08m22.3s", "ra"));
  EXPECT_EQ(s.target.dec_deg, astro::parse_dec("+11:58:02", "dec"));
  EXPECT_FALSE(s.target.star);
  const astro::Star star = astro::star_from_radec(s.target.ra_deg, s.target.dec_deg);
  const astro::RaDec jnow = astro::jnow_from_icrs(star, s.start);
  j["target"] = Json{{"ra", jnow.ra_rad * 180 / std::numbers::pi}, {"dec", jnow.dec_rad * 180 / std::numbers::pi},
                     {"frame", "apparent"}};
  const Scenario a = Scenario::from_json(j, "s");
  EXPECT_NEAR(a.target.ra_deg, s.target.ra_deg, 1e-9);  // eraAtic13 inverts eraAtci13 to ~1e-7 arcsec
  EXPECT_NEAR(a.target.dec_deg, s.target.dec_deg, 1e-9);
  EXPECT_GT(std::abs(jnow.ra_rad * 180 / std::numbers::pi - s.target.ra_deg), 0.1);  // and JNow is not ICRS
  for (const auto& [target, needle] :
       {std::pair{Json{{"ra", "10h"}, {"ra_deg", 150}, {"dec", 0}}, "s.target.ra: give \"ra\" or \"ra_deg\", not both"},
        std::pair{Json{{"ra", "24h"}, {"dec", 0}}, "s.target.ra: '24h' is not a right ascension: hours 24 are not < 24"},
        std::pair{Json{{"ra", "10h"}, {"dec", "+11d58m60s"}}, "s.target.dec: '+11d58m60s' is not a declination"},
        std::pair{Json{{"star", "Regulus"}, {"frame", "apparent"}}, "s.target.frame: a frame applies to coordinates"},
        std::pair{Json{{"ra", "10h"}, {"dec", 0}, {"frame", "b1950"}}, "s.target.frame: 'b1950' is not one of"}}) {
    j["target"] = target;
    expect_config_error([&] { Scenario::from_json(j, "s"); }, needle);
  }
}

TEST(Scenario, UnknownStarAndTargetBelowTheHorizonAreRejected) {
  Scenario s = regulus(10);
  s.target.star = "Regulsu";
  expect_config_error([&] { make_reference(s, env()); }, "unknown star 'Regulsu'");
  s.target.star.reset();
  s.target.ra_deg = 150.0;
  s.target.dec_deg = -80.0;  // never rises at latitude +21
  expect_config_error([&] { make_reference(s, env()); }, "altitude limit");
}

TEST(ClosedLoop, ExactTrackingUnderAPerfectModel) {
  // Started on the reference (position and velocity), a perfect-model law keeps the mount on
  // it; only the zero-order hold of the torque over 1 ms is left (sub-milliarcsecond).
  Scenario s = regulus(20);
  const auto ref = make_reference(s, env());
  const auto r0 = ref.at(0);
  s.x0 = {r0.q, r0.qd};
  for (const char* law : {"tida-pbc", "idc"}) {
    const RunResult r = run_closed_loop(s, env(), ref, law, {});
    for (int i = 0; i < 2; ++i) {
      EXPECT_EQ(r.axes[static_cast<std::size_t>(i)].settling_time_s, 0.0) << law;
      EXPECT_LT(r.axes[static_cast<std::size_t>(i)].max_abs_error_deg_steady * 3600, 0.02) << law << " q" << i + 1;
    }
  }
}

TEST(ClosedLoop, PaperScenarioSettlesInOneToFourSecondsUnderEveryLaw) {
  const Scenario s = regulus(20);
  const auto ref = make_reference(s, env());
  for (const auto& law : control::controller_names()) {
    const RunResult r = run_closed_loop(s, env(), ref, law, {});
    for (std::size_t i = 0; i < 2; ++i) {
      ASSERT_TRUE(r.axes[i].settling_time_s) << law;
      EXPECT_GE(*r.axes[i].settling_time_s, 1.0) << law;
      EXPECT_LE(*r.axes[i].settling_time_s, 4.0) << law;
      EXPECT_LT(std::abs(r.final_error[static_cast<int>(i)]) / kArcsec, 1.0) << law;
      EXPECT_LT(r.axes[i].max_abs_torque_nm, env().telescope.limits.u_max[static_cast<int>(i)]) << law;
    }
  }
}

TEST(ClosedLoop, ErrorStaysBoundedThroughLawSwitches) {
  // idc -> nbc-stsm at 10 s -> tida-pbc at 15 s while tracking: the error never leaves 1 arcsec.
  Scenario s = regulus(20);
  const auto ref = make_reference(s, env());
  const auto r0 = ref.at(0);
  s.x0 = {r0.q, r0.qd};
  s.metrics.steady_from_s = 5.0;
  RunOptions o;
  o.switches = {{10.0, "nbc-stsm"}, {15.0, "tida-pbc"}};
  const RunResult r = run_closed_loop(s, env(), ref, "idc", o);
  EXPECT_EQ(r.switches, 2);
  for (std::size_t i = 0; i < 2; ++i) EXPECT_LT(r.axes[i].max_abs_error_deg_steady * 3600, 1.0) << "q" << i + 1;
}

TEST(ClosedLoop, ASwitchAwayFromNbcStsmIsBumplessAtEveryPhaseOfTheStep) {
  // A stateless law takes over from whatever velocity error the outgoing law leaves. With the
  // explicit discretisation that was its 4 ms limit cycle (+-29 arcsec/s on altitude) and up to
  // 3.4 arcsec of excursion depending on the phase; the implicit one leaves none. 16 phases
  // inside 4.8 ms, to each stateless law: the error stays under 0.05 arcsec (measured 0.008).
  Scenario s = regulus(22);
  const auto ref = make_reference(s, env());
  const auto r0 = ref.at(0);
  s.x0 = {r0.q, r0.qd};
  double worst = 0;
  for (int k = 0; k < 16; ++k) {
    const double ts = 20.0 + k * 0.0003;
    for (const char* to : {"tida-pbc", "idc"}) {
      s.metrics.steady_from_s = ts - 0.01;
      RunOptions o;
      o.switches = {{ts, to}};
      const RunResult r = run_closed_loop(s, env(), ref, "nbc-stsm", o);
      for (std::size_t i = 0; i < 2; ++i) worst = std::max(worst, r.axes[i].max_abs_error_deg_steady * 3600);
    }
  }
  std::printf("worst |error| from 10 ms before a switch away from nbc-stsm: %.4f arcsec\n", worst);
  EXPECT_LT(worst, 0.05);
}

TEST(ClosedLoop, ThreadsDoNotChangeResults) {
  const Scenario s = regulus(5);
  const auto ref = make_reference(s, env());
  const auto a = run_all(s, env(), ref, control::controller_names(), {}, {}, 3);
  const auto b = run_all(s, env(), ref, control::controller_names(), {}, {}, 1);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].controller, b[i].controller);
    EXPECT_EQ(a[i].final_state.q, b[i].final_state.q);
    EXPECT_EQ(a[i].final_state.qd, b[i].final_state.qd);
  }
}

TEST(ClosedLoop, TheMirrorSpinsUpAndHoldsItsRateToOnePpmWhileTheMountTracks) {
  // deploy/config/mirror.json as shipped: torque ripple, noise torque, encoder noise and
  // quantisation on. What must hold: at most 1 ppm RMS on the fluid's rate in steady state, and
  // the focus inside the depth of focus.
  Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-mirror.json");
  s.duration_s = 300;
  const auto ref = make_reference(s, env());
  const RunResult r = run_closed_loop(s, env(), ref, "tida-pbc", {});
  ASSERT_TRUE(r.mirror);
  ASSERT_TRUE(r.mirror->spinup_time_s);
  std::printf("mirror: in focus from %.1f s, rate %.3f ppm RMS, focal error %.3f um RMS (max %.3f, depth +-%.2f)\n",
              *r.mirror->spinup_time_s, r.mirror->speed_rms_ppm, r.mirror->focal_error_rms_um,
              r.mirror->focal_error_max_um, r.mirror->depth_of_focus_um);
  EXPECT_GT(*r.mirror->spinup_time_s, 110.0);  // 2.2 rad/s at <= 0.02 rad/s^2 cannot be faster
  EXPECT_LT(*r.mirror->spinup_time_s, 250.0);
  EXPECT_LE(r.mirror->speed_rms_ppm, 1.0);
  EXPECT_LE(r.mirror->focal_error_max_um, r.mirror->depth_of_focus_um);
  EXPECT_LE(r.mirror->max_abs_voltage_v, env().mirror.params.V_max_v);
  // The mount's track is unaffected by the mirror running beside it.
  EXPECT_LT(std::abs(r.final_error[0]) / kArcsec, 0.01);
}

TEST(Scenario, RejectsABadMirrorFocalLength) {
  Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-mirror.json");
  j["mirror"]["focal_length_m"] = -1.0;
  expect_config_error([&] { Scenario::from_json(j, "s"); }, "s.mirror.focal_length_m");
  j["mirror"] = Json{{"focal_length_m", 0.1}};  // needs a rate beyond the drive
  const Scenario s = Scenario::from_json(j, "s");
  const auto ref = make_reference(s, env());
  expect_config_error([&] { run_closed_loop(s, env(), ref, "idc", {}); }, "above the drive's limit");
}

TEST(ClosedLoop, WithLimitsASoftLimitBrakesTheMountAsTheAxisControllerDoes) {
  constexpr double kRad = std::numbers::pi / 180.0;
  // Altitude 85 deg rising at 6 deg/s: decelerating at 2 deg/s^2 it would stop at 94 deg, beyond
  // 90. With "limits" the run brakes at its first step and stays there; without, the law is free.
  Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  s.duration_s = 2.0;
  s.x0.q = {100.0 * kRad, 85.0 * kRad};
  s.x0.qd = {0.0, 6.0 * kRad};
  const auto ref = make_reference(s, env());
  s.limits = true;
  const RunResult braked = run_closed_loop(s, env(), ref, "idc", {});
  ASSERT_TRUE(braked.limit_trip);
  EXPECT_EQ(braked.limit_trip->first, 0.0);
  EXPECT_NE(braked.limit_trip->second.find("would stop at 94.0000 deg"), std::string::npos) << braked.limit_trip->second;
  EXPECT_EQ(braked.final_state.q[1], 85.0 * kRad);  // braked where it was
  EXPECT_FALSE(summary_json(s, {braked})["controllers"]["idc"]["soft_limit"].is_null());
  s.limits = false;  // the seed's experiment
  const RunResult free = run_closed_loop(s, env(), ref, "idc", {});
  EXPECT_FALSE(free.limit_trip);
  EXPECT_NE(free.final_state.q[1], 85.0 * kRad);
}

// The drive hears the operator itself in the batch too (issue 22), as lmt-plant does: the
// timeline's estop brakes the plant at its step and latches ESTOP; the slew refused meanwhile
// re-arms nothing; the reset re-arms it and the supervisor's clear_fault releases it. Each is an
// Event of lmt-plant naming the command.
TEST(ClosedLoop, TheTimelinesEstopBrakesThePlantItselfAndOnlyItsResetReArmsIt) {
  Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "night-timeline.json");
  s.duration_s = 32;
  const auto ref = astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
  ClosedLoop loop(s, env(), ref, "tida-pbc");
  const auto estop = std::find_if(s.commands.begin(), s.commands.end(), [](const auto& c) { return c.name == "estop"; });
  const auto reset = std::find_if(s.commands.begin(), s.commands.end(), [](const auto& c) { return c.name == "reset"; });
  ASSERT_NE(estop, s.commands.end());
  ASSERT_NE(reset, s.commands.end());
  while (loop.t() < estop->t_s - 1e-9) loop.step();
  ASSERT_GT(loop.plant().true_state().qd.norm(), 0.0);  // moving, until the estop's step
  loop.step();
  EXPECT_EQ(loop.plant().true_state().qd.norm(), 0.0);
  while (loop.t() < s.duration_s) loop.step();
  std::vector<EventRecord> plant;
  for (const auto& e : loop.events())
    if (e.source == "lmt-plant") plant.push_back(e);
  ASSERT_EQ(plant.size(), 2u);
  EXPECT_EQ(plant[0].code, "estop");
  EXPECT_NE(plant[0].text.find("'estop' (command " + estop->id + " from timeline)"), std::string::npos)
      << plant[0].text;
  EXPECT_NEAR(plant[0].t_s, estop->t_s, 1e-9);
  EXPECT_EQ(plant[1].code, "rearmed");
  EXPECT_NE(plant[1].text.find("ESTOP released: re-armed by the operator's 'reset' (command " + reset->id),
            std::string::npos)
      << plant[1].text;
  EXPECT_NEAR(plant[1].t_s, reset->t_s, 0.002);
  EXPECT_NE(loop.supervisor().mode(), supervisor::Mode::fault);
}

// "target": {"body": ...} (issue 27): the reference is the body's observed place; an unknown body
// or the star-only eq. 83 model is refused naming the field.
TEST(Scenario, ABodyTargetsReferenceIsTheBodysObservedPlace) {
  Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  j["target"] = {{"body", "jupiter"}};
  j["duration_s"] = 20.0;
  j["start_utc"] = "2023-03-02T01:00:00Z";  // Jupiter in the west after sunset
  const Scenario s = Scenario::from_json(j, "jupiter.json");
  ASSERT_TRUE(s.target.body);
  EXPECT_EQ(s.target.to_json().dump(), R"({"body":"jupiter"})");
  const auto ref = make_reference(s, env());
  ASSERT_GT(ref.samples().size(), 100u);
  astro::Site site = env().site;
  site.refraction = s.refraction.value_or(site.refraction);  // the scenario's own: off
  for (const auto& r : ref.samples()) {
    const auto p = astro::body_observed(astro::Body::jupiter, site, s.start + seconds_to_ns(r.t_s));
    EXPECT_NEAR(std::remainder(r.q[0] - p.az_rad, 2 * std::numbers::pi), 0.0, 1e-12);
    EXPECT_NEAR(r.q[1], p.alt_rad, 1e-12);
  }
  j["target"] = {{"body", "pluto"}};
  expect_config_error([&] { Scenario::from_json(j, "s.json"); }, "s.json.target.body: body 'pluto' is not one of: moon");
  j["target"] = {{"body", "moon"}};
  j["ephemeris"] = {{"model", "eq83"}};
  expect_config_error([&] { Scenario::from_json(j, "s.json"); }, "the eq83 model has stars only");
}

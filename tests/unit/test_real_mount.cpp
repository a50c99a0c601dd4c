// The laws on a mount that exists (issue 24): the integral laws' bumpless activation and
// anti-windup, each law's gain and phase margins with the latency included (from its own
// linearisation, common/control/margins.hpp), the super-twisting law's largest delay without a
// limit cycle, and the realistic scenario's on-sky error.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <complex>
#include <cstdlib>
#include <random>
#include <fstream>
#include <filesystem>
#include <unistd.h>
#include <numbers>

#include "control/bank.hpp"
#include "control/design.hpp"
#include "control/idc_i.hpp"
#include "control/load_twist.hpp"
#include "control/margins.hpp"
#include "control/nbc_stsm_d.hpp"
#include "control/tida_pbc_i.hpp"
#include "sim/simulation.hpp"
#include "study/rejection.hpp"

using namespace lmt;
using namespace lmt::control;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

config::Scenario realistic() { return config::Scenario::load(default_deploy_dir() / "scenarios" / "regulus-realistic.json"); }

/// Axis i's loop on the scenario's plant at altitude q2 with `delay` steps of latency.
AxisLoop axis_loop(const config::Scenario& s, int i, double q2, int delay) { return study::axis_loop(s, env(), i, q2, delay); }

double m_D22() { return model::MountModel(env().telescope.params).D(Vec2(0, 1))(1, 1); }

std::function<std::unique_ptr<Controller>()> maker(const std::string& law, const Json& gains) {
  return [law, gains] {
    const model::MountModel m(env().telescope.params);
    auto c = make_controller(law, m);
    if (gains.contains(law)) c->configure(gains.at(law));
    return c;
  };
}

}  // namespace

namespace {

struct LawMargins {
  std::string law;
  int axis, delay;
  Margins m;
};

// Every law's margins on the realistic scenario's plant, at 55 deg altitude (the track's mean).
const std::vector<LawMargins>& realistic_margins() {
  static const std::vector<LawMargins> out = [] {
    std::vector<LawMargins> v;
    const config::Scenario s = realistic();
    const ControllersConfig cfg = config::controllers_for(s, env());
    model::AxisState x0;
    x0.q = {1.0, 55 * kDeg};
    for (const std::string& law : controller_names())
      for (int i = 0; i < 2; ++i) {
        const LawResponse lr = linearise(maker(law, cfg.gains), i, x0, s.step_s);
        for (int d : {1, 2, 3}) {
          const AxisLoop a = axis_loop(s, i, x0.q[1], d);
          v.push_back({law, i, d, margins([&](double w) { return loop_response(lr, a, w); }, s.step_s)});
        }
      }
    return v;
  }();
  return out;
}

}  // namespace

TEST(Margins, OfAKnownLoopMatchTheAnalyticValues) {
  // A PD law on a rigid inertia with a pure delay, the continuous approximation: L = (K + R s)
  // e^(-s tau) / (J s^2). With K = J w^2, R = 2 J w the crossover is where |K + R j w_c| = J w_c^2
  // and the phase margin is atan(R w_c / K) - w_c (tau + h/2 + h/2) (ZOH h/2; the measured velocity's
  // lag is zero: truth). Checked to 1 deg against the sampled-loop computation at w = 2 pi 2 Hz.
  const double J = 1.7, w = 2 * std::numbers::pi * 2.0, h = 1e-3;
  const Json gains{{"idc", {{"omega_rad_s", {w, w}}}}};
  model::AxisState x0;
  x0.q = {0.3, 0.0};
  model::TelescopeParams p = env().telescope.params;
  const model::MountModel m(p);
  const LawResponse lr = linearise(maker("idc", gains), 0, x0, h);
  AxisLoop a;
  a.h = h;
  a.inertia = m.D(x0.q)(0, 0);
  a.delay_steps = 3;
  const Margins mg = margins([&](double ww) { return loop_response(lr, a, ww); }, h);
  // IDC: u = D (-w^2 e - 2 w e'): K = D w^2, R = 2 D w exactly (D cancels the plant's).
  double wc = w;
  for (int i = 0; i < 100; ++i) wc = std::sqrt(std::hypot(w * w, 2 * w * wc));  // |w^2 + 2 w j wc| = wc^2
  const double pm = (std::atan2(2 * w * wc, w * w) - wc * (3 * h + h / 2)) * 180 / std::numbers::pi;
  EXPECT_NEAR(mg.crossover_hz, wc / (2 * std::numbers::pi), 0.01 * wc / (2 * std::numbers::pi));
  EXPECT_NEAR(mg.phase_margin_deg, pm, 1.0);
  (void)J;
}

TEST(Margins, EveryIntegralLawKeeps6dBAnd40DegWith3msOfLatencyOnTheRealisticMount) {
  for (const auto& r : realistic_margins()) {
    const bool is_new = r.law == "tida-pbc-i" || r.law == "idc-i" || r.law == "nbc-stsm-d";
    std::printf("%-11s q%d delay %d ms: GM %6.2f dB (at %6.2f Hz), lower GM %6.2f dB, PM %6.2f deg (crossover %5.2f Hz)\n",
                r.law.c_str(), r.axis + 1, r.delay, r.m.gain_margin_db, r.m.phase_crossover_hz,
                r.m.lower_gain_margin_db, r.m.phase_margin_deg, r.m.crossover_hz);
    if (!is_new) continue;
    EXPECT_GE(r.m.gain_margin_db, 6.0) << r.law << " q" << r.axis + 1 << " delay " << r.delay;
    EXPECT_GE(r.m.lower_gain_margin_db, 6.0) << r.law << " q" << r.axis + 1 << " delay " << r.delay;
    EXPECT_GE(r.m.phase_margin_deg, 40.0) << r.law << " q" << r.axis + 1 << " delay " << r.delay;
  }
}

namespace {

const std::vector<std::string> kIntegralLaws{"tida-pbc-i", "idc-i", "nbc-stsm-d"};

// The realistic scenario with some of its parts removed and `delay` steps of latency, `seconds` long.
config::Scenario variant(const std::vector<std::string>& drop, int delay, double seconds) {
  Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-realistic.json");
  for (const auto& d : drop) j["plant"].erase(d);
  j["plant"]["delay_steps"] = delay;
  j["duration_s"] = seconds;
  return config::Scenario::from_json(j, "variant");
}

// The largest peak of the torque's amplitude spectrum above 5 Hz relative to its RMS over the
// same band: a limit cycle is one line carrying most of the power (ratio -> sqrt 2), broadband
// noise spreads it (ratio ~ sqrt(2 / N) for N bins).
struct Spectrum {
  double peak_hz = 0, peak_over_rms = 0, rms_nm = 0, peak_nm = 0;
  /// A limit cycle: one line carries most of the band's power and is large enough to matter:
  /// 1e-3 N m at 40 Hz moves the altitude axis by 1e-3 / (D22 w^2) = 0.1". (The encoder's
  /// count-crossing tone, ~360 Hz at 4e-5 N m here, is a line too, but harmless.)
  bool limit_cycle() const { return peak_over_rms > 0.5 && peak_nm > 1e-3; }
};
Spectrum torque_spectrum(const std::vector<double>& u, double h) {
  const std::size_t n = u.size();
  double mean = 0;
  for (double x : u) mean += x / n;
  Spectrum sp;
  double power = 0, best = 0;
  for (std::size_t k = static_cast<std::size_t>(5.0 * n * h); k < n / 2; ++k) {
    std::complex<double> acc = 0;
    const double w = 2 * std::numbers::pi * k / n;
    for (std::size_t i = 0; i < n; ++i) acc += (u[i] - mean) * std::exp(std::complex<double>(0, -w * i));
    const double a = 2 * std::abs(acc) / n;  // amplitude of that line
    power += a * a / 2;
    if (a > best) {
      best = a;
      sp.peak_hz = k / (n * h);
    }
  }
  sp.rms_nm = std::sqrt(power);
  sp.peak_over_rms = sp.rms_nm > 0 ? best / sp.rms_nm : 0;
  sp.peak_nm = best;
  return sp;
}

struct LawRun {
  sim::RunResult result;
  Spectrum spectrum;
};

// Runs `law`, recording the altitude torque over the last 2.048 s.
LawRun run(const config::Scenario& s, const std::string& law) {
  const auto ref = config::make_reference(s, env());
  struct Rec : sim::StepObserver {
    std::vector<double> u;
    long from = 0;
    void step(long k, double, const model::AxisState&, const Reference&, const Eigen::Vector2d& tau,
              const sim::ClosedLoop&) override {
      if (k >= from) u.push_back(tau[1]);
    }
    void end(long, double, const model::AxisState&, const sim::ClosedLoop&) override {}
  } rec;
  rec.from = s.steps() - 2048;
  sim::RunOptions o;
  o.csv_every = 0;
  o.observer = &rec;
  LawRun r;
  r.result = sim::run_closed_loop(s, env(), ref, law, o);
  r.spectrum = torque_spectrum(rec.u, s.step_s);
  return r;
}

}  // namespace

TEST(IntegralLaws, ActivationIsBumplessWhateverTheLastTorque) {
  // Seeded between two steps, the first torque equals the last one applied, exactly (to rounding),
  // for random states, references and last torques within the limits.
  const model::MountModel m(env().telescope.params);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-1, 1);
  for (const auto& law : kIntegralLaws)
    for (int trial = 0; trial < 50; ++trial) {
      auto c = make_controller(law, m);
      c->set_torque_limit(Vec2(60, 15));
      model::AxisState x;
      x.q = {3 * U(rng), 0.8 + 0.6 * U(rng)};
      x.qd = {0.01 * U(rng), 0.01 * U(rng)};
      Reference r;
      r.q = x.q + Vec2(1e-3 * U(rng), 1e-3 * U(rng));
      r.qd = {1e-4 * U(rng), 1e-4 * U(rng)};
      const Vec2 last(5 * U(rng), 0.3 * U(rng));
      c->activate(7.0, x, r, last);
      const Vec2 u = c->update(7.0, x, r);
      ASSERT_LT((u - last).cwiseAbs().maxCoeff(), 1e-9) << law << " trial " << trial;
    }
}

TEST(IntegralLaws, TheIntegralDoesNotWindUpUnderSaturation) {
  // A constant error the torque limit cannot remove for 20 s: the integral stops where it alone
  // would ask for the limit (|M_ii xi_i| <= u_max), and when the error reverses the azimuth
  // torque leaves its limit within 50 ms (a wound-up integral would hold it there for seconds).
  const model::MountModel m(env().telescope.params);
  for (const auto& law : kIntegralLaws) {
    auto c = make_controller(law, m);
    const Vec2 u_max(2.0, 0.5);
    c->set_torque_limit(u_max);
    model::AxisState x;
    x.q = {0.0, 0.9};
    Reference r;
    r.q = x.q + Vec2(0.05, 0.05);  // 0.05 rad behind on both axes
    c->activate(0, x, r, std::nullopt);
    const double h = 1e-3;
    Vec2 u;
    auto* integral = dynamic_cast<IntegralLaw*>(c.get());
    ASSERT_NE(integral, nullptr);
    for (int k = 0; k <= 20000; ++k) {
      u = saturate(c->update(k * h, x, r), u_max);
      const Vec2 ui = integral->integral_torque(x);
      ASSERT_LE(std::abs(ui[0]), u_max[0] * (1 + 1e-12)) << law << " " << k;
      ASSERT_LE(std::abs(ui[1]), u_max[1] * (1 + 1e-12)) << law << " " << k;
    }
    // The azimuth at (or, where the last increment was held, just below) its limit; on altitude
    // gravity takes part of the range.
    EXPECT_NEAR(u[0], u_max[0], 0.01 * u_max[0]) << law;
    r.q = x.q - Vec2(0.05, 0.05);  // the error reverses
    int k_leave = -1;
    for (int k = 1; k <= 2000 && k_leave < 0; ++k) {
      u = saturate(c->update(20.0 + k * h, x, r), u_max);
      if (u[0] < u_max[0]) k_leave = k;
    }
    EXPECT_GE(k_leave, 0) << law;
    EXPECT_LE(k_leave, 50) << law << " left the limit after " << k_leave << " ms";
  }
}

TEST(IntegralLaws, AConstantLoadLeavesNoSteadyErrorWhereThePdLawsKeepDOverK) {
  // 0.1 N m on both axes from t = 0 on the realistic sensors without friction, wind or mode: the
  // integral laws' error after 20 s is below 0.01", the paper's PD laws keep d / K.
  config::Scenario s = variant({"wind", "lugre", "structure"}, 1, 30.0);
  plant::Disturbance d;
  d.axis[0] = d.axis[1] = true;
  d.t_on_s = 0;
  d.t_off_s = 1e6;
  d.torque_nm = 0.1;
  s.plant.disturbances.push_back(d);
  s.metrics.disturbance_on_s = 0;
  s.metrics.disturbance_off_s = 1e6;
  for (const std::string law : {"tida-pbc-i", "idc-i", "nbc-stsm-d", "idc"}) {
    const LawRun r = run(s, law);
    const double e = std::abs(r.result.final_error[1]) / kDeg * 3600;
    RecordProperty(law + "_q2_final_arcsec", e);
    if (law == "idc") {
      const double K = m_D22() * std::pow(2 * std::numbers::pi * (*s.bandwidth_hz)[1], 2);  // the scenario's design
      EXPECT_NEAR(e, 0.1 / K / kDeg * 3600, 0.05 * 0.1 / K / kDeg * 3600) << law;
    } else {
      EXPECT_LT(e, 0.01) << law;
    }
  }
}

TEST(IntegralLaws, NoLimitCycleUpTo3msOfLatencyWhereThePapersNbcStsmCycles) {
  // The realistic sensors, drive and structural mode (friction and wind off: they are not limit
  // cycles of the law), 1-3 ms of latency, 12 s: every integral law tracks to <= 0.1" on the sky
  // at the optics and its altitude torque has no dominant line above 5 Hz; the paper's implicit
  // nbc-stsm has (its dead-beat step cycles under the delay).
  for (int delay : {1, 2, 3}) {
    const config::Scenario s = variant({"wind", "lugre"}, delay, 12.0);
    for (const auto& law : kIntegralLaws) {
      config::Scenario sl = s;
      sl.metrics.steady_from_s = 8.0;
      const LawRun r = run(sl, law);
      std::printf("%-11s delay %d ms: on-sky RMS %.3e\" max %.3e\", torque line %.1f Hz at %.2f of the band's RMS %.2e N m\n",
                  law.c_str(), delay, r.result.on_sky.rms_arcsec, r.result.on_sky.max_arcsec, r.spectrum.peak_hz,
                  r.spectrum.peak_over_rms, r.spectrum.rms_nm);
      EXPECT_LE(r.result.on_sky.rms_arcsec, 0.1) << law << " delay " << delay;
      EXPECT_FALSE(r.spectrum.limit_cycle()) << law << " delay " << delay << ": a line at " << r.spectrum.peak_hz << " Hz";
    }
    config::Scenario sl = s;
    sl.metrics.steady_from_s = 8.0;
    const LawRun paper = run(sl, "nbc-stsm");
    std::printf("nbc-stsm    delay %d ms: on-sky RMS %.3e\", torque line %.1f Hz at %.2f of the band's RMS %.2e N m\n", delay,
                paper.result.on_sky.rms_arcsec, paper.spectrum.peak_hz, paper.spectrum.peak_over_rms, paper.spectrum.rms_nm);
    EXPECT_TRUE(paper.spectrum.limit_cycle()) << "the check must catch the paper's nbc-stsm at " << delay << " ms";
  }
}

TEST(IntegralLaws, EverythingButTheWindTracksAtATenthOfAnArcsecondWithoutALimitCycleUpTo3ms) {
  // regulus-realistic without its wind: LuGre stick-slip, the 15 Hz mode, the 300 Hz drive, the
  // encoder-differenced velocity, 1 and 3 ms of latency, 40 s from the track's start, metrics over
  // t >= 20 s: every integral law at <= 0.1" on the sky (issue 24 item 6's target) with no
  // torque line of a limit cycle. (With the wind no law can: docs/RESULTS.md, lmt-rejection.)
  for (int delay : {1, 3}) {
    const config::Scenario s = variant({"wind"}, delay, 40.0);
    for (const auto& law : kIntegralLaws) {
      const LawRun r = run(s, law);
      std::printf("%-11s delay %d ms: on-sky RMS %.3e\" max %.3e\", torque line %.1f Hz at %.2f, %.2e N m\n", law.c_str(),
                  delay, r.result.on_sky.rms_arcsec, r.result.on_sky.max_arcsec, r.spectrum.peak_hz,
                  r.spectrum.peak_over_rms, r.spectrum.peak_nm);
      EXPECT_LE(r.result.on_sky.rms_arcsec, 0.1) << law << " delay " << delay;
      EXPECT_FALSE(r.spectrum.limit_cycle()) << law << " delay " << delay << ": a line at " << r.spectrum.peak_hz << " Hz";
    }
  }
}

TEST(OnSky, TheErrorOnTheSkyWeighsAzimuthByTheCosineOfTheAltitude) {
  config::MetricsConfig mc;
  mc.steady_from_s = 1.0;
  sim::TrackingMetrics m(mc);
  const double alt = 60 * kDeg, ea = 2.0 / 3600 * kDeg, eb = 1.5 / 3600 * kDeg;
  for (int k = 0; k < 2000; ++k) {
    const double t = k * 1e-3, s = k % 2 ? 1.0 : -1.0;  // +-: RMS = |amplitude|
    m.add(t, Eigen::Vector2d(1.0, alt), Eigen::Vector2d(1.0 - s * ea, alt - s * eb), Eigen::Vector2d::Zero());
  }
  const sim::OnSkyMetrics o = m.on_sky();
  EXPECT_EQ(o.samples, 1000);
  EXPECT_NEAR(o.rms_arcsec, std::hypot(2.0 * 0.5, 1.5), 1e-9);  // cos 60 deg = 1/2
  EXPECT_NEAR(o.max_arcsec, std::hypot(1.0, 1.5), 1e-9);
}

TEST(Transient, OvershootAndTheLargestErrorCoverTheWholeRunNotOnlyTheSteadyPart) {
  // A damped second-order step response, e = e0 exp(-zeta w t) (cos w_d t + zeta / sqrt(1 - zeta^2)
  // sin w_d t): its overshoot is
  // e0 exp(-pi zeta / sqrt(1 - zeta^2)) past the reference, at t = pi / w_d, long before the
  // steady part; a run started on the track (e0 = 0) reports none.
  config::MetricsConfig mc;
  mc.steady_from_s = 20.0;
  sim::TrackingMetrics m(mc), on_track(mc);
  const double e0 = 10 * kDeg, zeta = 0.3, w = 2 * std::numbers::pi, wd = w * std::sqrt(1 - zeta * zeta);
  for (int k = 0; k <= 30000; ++k) {
    const double t = k * 1e-3,
                 e = e0 * std::exp(-zeta * w * t) * (std::cos(wd * t) + zeta / std::sqrt(1 - zeta * zeta) * std::sin(wd * t));
    m.add(t, Eigen::Vector2d(1.0, 1.0), Eigen::Vector2d(1.0 - e, 1.0 + e), Eigen::Vector2d::Zero());
    on_track.add(t, Eigen::Vector2d(1.0, 1.0), Eigen::Vector2d(1.0, 1.0 + (k ? e : 0.0)), Eigen::Vector2d::Zero());
  }
  const auto r = m.result();
  const double expected = e0 * std::exp(-std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta)) / kDeg;
  EXPECT_NEAR(r[0].overshoot_deg, expected, 1e-4 * expected);
  EXPECT_NEAR(r[1].overshoot_deg, expected, 1e-4 * expected);  // the other sign
  EXPECT_NEAR(r[0].max_abs_error_deg, 10.0, 1e-12);
  EXPECT_LT(r[0].max_abs_error_deg_steady, 1e-6);  // the steady part hides it
  EXPECT_EQ(on_track.result()[1].overshoot_deg, 0.0);
  EXPECT_GT(on_track.result()[1].max_abs_error_deg, 1.0);
}

TEST(RealisticScenario, MeetsTheIssuesMinimumRealism) {
  // Issue 24: an encoder of at most 2^25 counts/rev with velocity from it, >= 1 step of latency,
  // a structural mode <= 20 Hz with damping <= 0.05, a drive <= 500 Hz, stick-slip at the study's
  // friction-low level, wind >= 5 m/s with the study's turbulence.
  const config::Scenario s = realistic();
  const plant::PlantConfig& p = s.plant;
  const Json study = load_json_file(default_deploy_dir() / "studies" / "robustness.json");
  Json low, wind;
  for (const auto& c : study["conditions"]) {
    if (c["name"] == "friction-low") low = c["plant"]["friction"];
    if (c["name"] == "wind-5") wind = c["plant"]["wind"];
  }
  ASSERT_TRUE(low.is_object());
  for (int i = 0; i < 2; ++i) {
    EXPECT_GT(p.encoder.counts_per_rev[i], 0);
    EXPECT_LE(p.encoder.counts_per_rev[i], std::pow(2.0, 25));
    EXPECT_GT(p.structure.frequency_hz[i], 0);
    EXPECT_LE(p.structure.frequency_hz[i], 20);
    EXPECT_LE(p.structure.damping[i], 0.05);
    EXPECT_GT(p.drive.bandwidth_hz[i], 0);
    EXPECT_LE(p.drive.bandwidth_hz[i], 500);
    EXPECT_EQ(p.lugre.coulomb_nm[i], low["coulomb_nm"][i].get<double>());
    EXPECT_NEAR(p.lugre.static_nm[i] - p.lugre.coulomb_nm[i], low["stribeck_nm"][i].get<double>(), 1e-12);
    EXPECT_EQ(p.lugre.viscous_nms_per_rad[i], low["viscous_nms_per_rad"][i].get<double>());
  }
  EXPECT_EQ(p.lugre.stribeck_velocity_rad_s, low["stribeck_velocity_rad_s"].get<double>());
  EXPECT_TRUE(p.velocity.from_encoder);
  EXPECT_GE(p.delay_steps, 1);
  EXPECT_GE(p.wind.mean_speed_m_s, 5.0);
  ASSERT_TRUE(wind.is_object());
  EXPECT_EQ(p.wind.turbulence_intensity, wind["turbulence_intensity"].get<double>());
  EXPECT_EQ(p.wind.length_scale_m, wind["length_scale_m"].get<double>());
  EXPECT_TRUE(s.start_on_track);
}

TEST(Rejection, TheWindsErrorIsTheLinearPredictionOfEachLawsDisturbanceResponse) {
  // lmt-rejection's claim (docs/RESULTS.md): under wind the integral laws' tube error is their
  // linear disturbance response to the plant's own gust torque. Wind alone on the realistic
  // mount (mode, drive, encoder velocity, 1 ms), and on the rigid ideal one, metrics over
  // [20, 183.84) (2^14 samples of the wind grid): the simulated on-sky RMS against control::disturbance_response applied to the same
  // wind record's spectrum.
  for (const bool rigid : {false, true}) {
    std::vector<std::string> drop{"lugre"};
    if (rigid) drop.insert(drop.end(), {"structure", "drive", "encoder", "velocity"});
    config::Scenario s = variant(drop, rigid ? 0 : 1, 20.0 + 163.84);  // 2^14 wind samples: a radix-2 DFT
    s.metrics.steady_from_s = 20.0;
    s.load_twist.reset();  // the prediction is the laws' own disturbance response, uncompensated
    for (const std::string law : {"idc-i", "tida-pbc-i"}) {
      const LawRun r = run(s, law);
      const double predicted = study::predicted_wind_on_sky_arcsec(s, env(), law, 20.0, 20.0 + 163.84);
      std::printf("%-10s %s: on-sky RMS %.1f\" simulated, %.1f\" predicted\n", law.c_str(), rigid ? "rigid" : "realistic",
                  r.result.on_sky.rms_arcsec, predicted);
      EXPECT_NEAR(r.result.on_sky.rms_arcsec / predicted, 1.0, 0.15) << law << (rigid ? " rigid" : " realistic");
    }
  }
}

TEST(Rejection, TheModesTwistBoundsTheWindsErrorWhateverTheBandwidth) {
  // Above the mode's reach the loop holds the motor side and the gusts twist the spring:
  // the predicted error tends to sd(d) / k from above, however high the design's bandwidth
  // (without the load-twist compensation, which feeds the twist forward: the next test).
  config::Scenario off = realistic();
  off.load_twist.reset();
  const study::Rejection r = study::analyse_rejection(off, env(), {"idc-i"}, 163.84);
  EXPECT_FALSE(r.load_twist_compensation);
  ASSERT_GT(r.twist_floor_on_sky_arcsec, 0);
  for (const auto& b : r.sweep) {
    EXPECT_GT(b.wind_on_sky_arcsec, 0.9 * r.twist_floor_on_sky_arcsec) << b.bandwidth_hz << " Hz";
    EXPECT_LT(b.wind_on_sky_ideal_arcsec, b.wind_on_sky_arcsec * 1.05) << b.bandwidth_hz << " Hz";
  }
  EXPECT_GT(r.twist_floor_on_sky_arcsec, 100 * r.target_arcsec);
  // the stick-slip bound falls with the loop's stiffness: K_P ~ w^2, K_I ~ w^3
  EXPECT_GT(r.sweep.front().stick_slip_alt_arcsec, r.sweep.back().stick_slip_alt_arcsec);
}

// lmt-rejection on the shipped regulus-realistic (its load-twist compensation on): each law's
// wind figure is the compensated loop's, the one the simulation is checked against
// (LoadTwist.TheWindsErrorWithItIsTheLinearPredictionOfTheCompensatedLoop), and below the same
// loop's without it; the design's sweep follows the compensation too (at the scenario's 3 Hz
// below the uncompensated sweep's figure).
TEST(Rejection, TheShippedRealisticScenariosAnalysisIncludesItsLoadTwistCompensation) {
  const config::Scenario s = realistic();
  ASSERT_TRUE(s.load_twist);
  config::Scenario off = s;
  off.load_twist.reset();
  const double record = 163.84;
  const study::Rejection r = study::analyse_rejection(s, env(), {"idc-i", "tida-pbc-i"}, record);
  const study::Rejection r_off = study::analyse_rejection(off, env(), {"idc-i", "tida-pbc-i"}, record);
  EXPECT_TRUE(r.load_twist_compensation);
  ASSERT_EQ(r.laws.size(), 2u);
  for (std::size_t k = 0; k < r.laws.size(); ++k) {
    const auto& l = r.laws[k];
    const double predicted = study::predicted_wind_on_sky_arcsec(s, env(), l.law, 0.0, record);
    std::printf("%-10s wind on the sky: %.2f\" with the compensation (predicted %.2f\"), %.2f\" without\n", l.law.c_str(),
                l.wind_rms_on_sky_arcsec, predicted, l.wind_rms_on_sky_without_compensation_arcsec);
    EXPECT_NEAR(l.wind_rms_on_sky_arcsec / predicted, 1.0, 1e-9) << l.law;
    EXPECT_NEAR(l.wind_rms_on_sky_without_compensation_arcsec / r_off.laws[k].wind_rms_on_sky_arcsec, 1.0, 1e-9) << l.law;
    EXPECT_LT(l.wind_rms_on_sky_arcsec, 0.6 * l.wind_rms_on_sky_without_compensation_arcsec) << l.law;
  }
  ASSERT_EQ(r.sweep.size(), r_off.sweep.size());
  for (std::size_t k = 0; k < r.sweep.size(); ++k) {
    if (r.sweep[k].bandwidth_hz == 3.0) {
      EXPECT_LT(r.sweep[k].wind_on_sky_arcsec, r_off.sweep[k].wind_on_sky_arcsec);
    }
  }
}

TEST(ZohFloor, ThePdLawsIdealErrorIsTheHoldsGravityBiasOverTheirStiffness) {
  // The ideal case (every plant part off, started on the track): the torque is computed at t_k
  // and held over [t_k, t_k + h] while the gravity torque g2(q2) changes along the track by
  // g' q2' h, a mean bias over the step of dtau = g' q2' h / 2 (issue 24's review). A law without
  // an integral holds it at dtau / K_eff on altitude: IDC cancels g at the measured q, K_eff =
  // D22 w^2; tIDA-PBC feeds g forward at q*, its gradient stays in the loop, K_eff = K2 + g'.
  // Measured against predicted with the shipped gains (controllers.json) and the scenario's
  // bandwidth design; the integral laws remove the bias (< 1 % of it).
  const model::MountModel m(env().telescope.params);
  const double h = 1e-3;
  for (const bool shipped : {true, false}) {
    config::Scenario s = variant({"encoder", "velocity", "drive", "structure", "lugre", "wind"}, 0, 40.0);
    if (shipped) s.bandwidth_hz.reset();
    const ControllersConfig cfg = config::controllers_for(s, env());
    const auto ref = config::make_reference(s, env());
    const auto mid = ref.at(30.0);
    const double gp = gravity_gradient(m, mid.q[1])[1], D22 = m.D(mid.q)(1, 1);
    const double dtau = gp * mid.qd[1] * h / 2;
    double K_idc, K_tida;
    if (shipped) {
      K_idc = D22 * std::pow(cfg.gains["idc"]["omega_rad_s"][1].get<double>(), 2);
      K_tida = cfg.gains["tida-pbc"]["K_nm_per_rad"][1].get<double>() + gp;
    } else {
      K_idc = K_tida = D22 * std::pow(2 * std::numbers::pi * (*s.bandwidth_hz)[1], 2);  // design.hpp
    }
    for (const auto& [law, K] : {std::pair{std::string("idc"), K_idc}, std::pair{std::string("tida-pbc"), K_tida}}) {
      const LawRun r = run(s, law);
      const double measured = r.result.axes[1].rms_error_deg * 3600, predicted = std::abs(dtau / K) / kDeg * 3600;
      std::printf("%-8s %s: altitude RMS %.3e\" measured, g' q2' h / (2 K) = %.3e\" predicted (dtau %.3e N m, K %.4g)\n",
                  law.c_str(), shipped ? "shipped gains" : "3 Hz design  ", measured, predicted, dtau, K);
      EXPECT_NEAR(measured / predicted, 1.0, shipped ? 0.1 : 0.03) << law << (shipped ? " shipped" : " design");
      for (const auto& il : kIntegralLaws)
        if (!shipped) {
          const LawRun ri = run(s, il);
          EXPECT_LT(ri.result.axes[1].rms_error_deg * 3600, 0.01 * predicted) << il;
        }
    }
  }
}

namespace {
/// A file in the temporary directory, removed at the end of the scope.
struct TempFile {
  TempFile(const std::string& name, const std::string& text)
      : path_(std::filesystem::temp_directory_path() / ("lmt-test-" + std::to_string(::getpid()) + "-" + name)) {
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path path_;
};

Json bench_loop_json(double miss, double p50, double p99, double p999, double mx) {
  return Json{{"budget_us", 600},
              {"realtime", {{"miss_fraction", miss}, {"latency", {{"p50_us", p50}, {"p99_us", p99}, {"p999_us", p999}, {"max_us", mx}}}}}};
}
}  // namespace

TEST(Latency, ADistributionFromBenchLoopDelaysEachCommandAsMeasured) {
  // miss fraction 0.05 and a tail reaching 3.6 ms: P(d >= 1) = 0.05, P(d >= n) from the survival
  // between the quantiles. The plant applies the newest command that has arrived: with u_k = k
  // the applied torque tells each step's delay; its histogram matches the distribution.
  TempFile f("bench.json", bench_loop_json(0.05, 200, 1200, 2400, 3600).dump());
  const Json j{{"latency", {{"bench_loop_json", f.path().string()}, {"seed", 5}}}};
  const plant::PlantConfig c = plant::PlantConfig::from_json(j, "plant");
  ASSERT_TRUE(c.latency.enabled());
  const auto& p = c.latency.p_at_least;
  ASSERT_GE(p.size(), 3u);
  EXPECT_DOUBLE_EQ(p[0], 0.05);
  // S(600 + 1000) between p99 (1200 us, 0.01) and p999 (2400, 0.001): 0.01 - 0.009 * 400 / 1200
  EXPECT_NEAR(p[1], 0.01 - 0.009 * 400.0 / 1200.0, 1e-12);
  plant::MountPlant plant(env().telescope.params, c, model::AxisState{});
  std::vector<long> held(6, 0);
  const long n = 200000;
  for (long k = 0; k < n; ++k) {
    plant.step(Eigen::Vector2d(static_cast<double>(k), 0.0));
    const long lag = k - static_cast<long>(plant.drive_torque()[0]);
    ++held[static_cast<std::size_t>(std::clamp(lag, 0L, 5L))];
  }
  const double late = 1.0 - static_cast<double>(held[0]) / n;
  EXPECT_NEAR(late, 0.05, 4 * std::sqrt(0.05 * 0.95 / n));
  EXPECT_GT(held[2], 0);  // two steps behind happens (a late command after a late one, or d = 2)
  EXPECT_EQ(held[5], 0);  // never beyond the measured maximum (3.6 ms: d <= 4)
}

TEST(Latency, ABadBenchLoopFileOrValueIsRefusedNamingTheKey) {
  auto error = [](const Json& j) {
    try {
      plant::PlantConfig::from_json(j, "plant");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(error({{"latency", {{"bench_loop_json", "/nonexistent/bench.json"}}}}).find("plant.latency.bench_loop_json"),
            std::string::npos);
  TempFile bad("bad.json", bench_loop_json(2.0, 200, 1200, 2400, 3600).dump());
  const std::string e = error({{"latency", {{"bench_loop_json", bad.path().string()}}}});
  EXPECT_NE(e.find("miss_fraction"), std::string::npos) << e;
  EXPECT_NE(e.find("[0, 1]"), std::string::npos) << e;
  TempFile unordered("unordered.json", bench_loop_json(0.01, 500, 100, 2400, 3600).dump());
  EXPECT_NE(error({{"latency", {{"bench_loop_json", unordered.path().string()}}}}).find("p99_us"), std::string::npos);
  TempFile ok("ok.json", bench_loop_json(0.01, 100, 200, 300, 400).dump());
  EXPECT_NE(error({{"latency", {{"bench_loop_json", ok.path().string()}, {"sed", 1}}}}).find("sed"), std::string::npos);
}

// ---- Load-twist compensation (control/load_twist.hpp, common/control/README.md) -------------

namespace {

// regulus-realistic without wind and friction, a constant load `d_nm` on the altitude tube from
// t = 0, with or without its load_twist_compensation, 30 s, metrics over t >= 20 s.
config::Scenario tube_load(double d_nm, bool compensation, double seconds = 30.0) {
  Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-realistic.json");
  j["plant"].erase("wind");
  j["plant"].erase("lugre");
  j["plant"]["disturbances"] = Json::array({{{"axes", {2}}, {"t_on_s", 0.0}, {"t_off_s", 1e4}, {"torque_nm", d_nm}}});
  if (!compensation) j.erase("load_twist_compensation");
  j["duration_s"] = seconds;
  return config::Scenario::from_json(j, "tube-load");
}

double altitude_stiffness(const config::Scenario& s) {
  return plant::MountPlant(env().telescope.params, s.plant, model::AxisState{}).structure_stiffness()[1];
}

}  // namespace

TEST(LoadTwist, AConstantTubeLoadLeavesDOverKWithoutItAndAlmostNothingWithIt) {
  // The encoder is on the motor side: a constant load d on the tube leaves the spring twisted by
  // d / k, on the sky, under every integral law (to 1 %). With the compensation the motor-side
  // reference leads by the estimated twist and the tube points at the track: < 0.05" (0.02 % of
  // d / k; what is left is the encoder's noise through the loop, 0.004").
  const double d = 0.1;
  const double k = altitude_stiffness(tube_load(d, false));
  const double twist_arcsec = d / k * 206264.806;
  ASSERT_GT(twist_arcsec, 100.0);
  for (const auto& law : kIntegralLaws) {
    const LawRun off = run(tube_load(d, false), law);
    const LawRun on = run(tube_load(d, true), law);
    std::printf("%-11s tube load %.2f N m: d/k = %.1f\"; on-sky RMS %.3f\" without, %.4f\" with the compensation\n",
                law.c_str(), d, twist_arcsec, off.result.on_sky.rms_arcsec, on.result.on_sky.rms_arcsec);
    EXPECT_NEAR(off.result.on_sky.rms_arcsec / twist_arcsec, 1.0, 0.01) << law;
    EXPECT_LT(on.result.on_sky.rms_arcsec, 0.05) << law;
    EXPECT_FALSE(on.spectrum.limit_cycle()) << law << ": a line at " << on.spectrum.peak_hz << " Hz";
  }
}

TEST(LoadTwist, ItsOnsetAtATracksStartStaysFarInsideTheDrivesAccelerationEnvelope) {
  // A track starts with the load already held: the estimate is at its clamp from the first step.
  // The offset the reference gets must not step: its acceleration (second differences at 1 kHz)
  // stays below max (pi / T)^2 / 2 of the onset ramp, 0.34 deg/s^2 for the 1000" clamp, a
  // twentieth of the drive's 8 deg/s^2 envelope; the two 2 Hz stages alone would give max w^2.
  LoadTwistConfig c;
  c.stiffness_nm_per_rad = {0, 73};
  c.filter_hz = {2, 2};
  c.max_rad = 1000.0 / 206264.806;
  const model::MountModel m(env().telescope.params);
  const Reference r{Vec2(1.0, 0.9), Vec2::Zero(), Vec2::Zero()};
  const Vec2 u = m.gravity(r.q) + Vec2(0, 10.0);  // a load far beyond the clamp
  const double h = 1e-3;
  for (int engage = 0; engage < 2; ++engage) {  // also after a reset (the next track)
    LoadTwist t(c);
    if (engage == 1) {
      for (int k = 0; k < 3000; ++k) t.update(k * h, u, r, AxisState{r.q, Vec2::Zero()}, m);
      t.reset();
    }
    double a_max = 0, prev = 0, prev2 = 0;
    for (int k = 0; k < 6000; ++k) {
      t.update(10.0 + k * h, u, r, AxisState{r.q, Vec2::Zero()}, m);
      const double y = t.offset()[1];
      if (k >= 2) a_max = std::max(a_max, std::abs(y - 2 * prev + prev2) / (h * h));
      prev2 = prev;
      prev = y;
    }
    const double bound = c.max_rad * std::pow(std::numbers::pi / LoadTwist::kOnset_s, 2) / 2;
    std::printf("onset: reference acceleration at most %.3f deg/s^2 (bound %.3f; a step through the filter: %.1f)\n",
                a_max * 180 / std::numbers::pi, bound * 180 / std::numbers::pi,
                c.max_rad * std::pow(2 * std::numbers::pi * 2, 2) * 180 / std::numbers::pi);
    EXPECT_LE(a_max, bound * 1.001);
    EXPECT_NEAR(prev, c.max_rad, 1e-3 * c.max_rad);  // and it gets there
  }
}

TEST(LoadTwist, IsExactlyZeroWithoutAMode) {
  // Without a structural mode (k = 0) the compensation adds nothing: the run is the same bit for
  // bit as without the key, and the class's offset stays exactly 0 whatever it is fed.
  auto rigid = [](bool comp) {
    // regulus-realistic (wind, stick-slip, sensors, drive) without its mode, 5 s
    Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-realistic.json");
    j["plant"].erase("structure");
    if (!comp) j.erase("load_twist_compensation");
    j["duration_s"] = 5.0;
    j["metrics"]["steady_from_s"] = 2.0;
    const config::Scenario s = config::Scenario::from_json(j, "rigid");
    return run(s, "idc-i").result;
  };
  const sim::RunResult a = rigid(false), b = rigid(true);
  EXPECT_EQ(a.on_sky.rms_arcsec, b.on_sky.rms_arcsec);
  EXPECT_EQ(a.final_state.q, b.final_state.q);
  EXPECT_EQ(a.final_state.qd, b.final_state.qd);

  LoadTwistConfig c;
  c.filter_hz = {2, 2};
  c.max_rad = 1e-2;
  LoadTwist t(c);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-10, 10);
  const model::MountModel m(env().telescope.params);
  for (int k = 0; k < 1000; ++k) {
    t.update(k * 1e-3, Vec2(U(rng), U(rng)), Reference{Vec2(U(rng), U(rng)), Vec2(U(rng), U(rng)), Vec2::Zero()},
             AxisState{Vec2(U(rng), U(rng)), Vec2(U(rng), U(rng))}, m);
    ASSERT_EQ(t.offset(), Vec2::Zero());
    ASSERT_EQ(t.rate(), Vec2::Zero());
  }
}

TEST(LoadTwist, ABadConfigurationIsRefusedNamingTheKeyAndItsRange) {
  auto with = [](const Json& spec) {
    Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-realistic.json");
    j["load_twist_compensation"] = spec;
    const config::Scenario s = config::Scenario::from_json(j, "bad");
    return config::supervisor_config(env(), &s);  // the mode's bound is checked here
  };
  // A value out of range names the key and the range; a wrong type, a missing or an unknown key
  // names the key.
  auto refused = [&](const Json& spec, const std::string& key, bool range) {
    try {
      with(spec);
      ADD_FAILURE() << spec.dump() << " accepted";
    } catch (const ConfigError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("load_twist_compensation"), std::string::npos) << what;
      EXPECT_NE(what.find(key), std::string::npos) << what;
      if (range) {
        EXPECT_NE(what.find("allowed"), std::string::npos) << what;
      }
    }
  };
  for (const Json& f : {Json::array({0.0, 2.0}), Json::array({2.0, -1.0}), Json::array({2.0, 5.5}), Json::array({2.0, 4.0})})
    refused({{"filter_hz", f}, {"max_arcsec", 1000}}, "filter_hz", true);
  for (const Json& f : {Json::array({2.0}), Json::array({"2", 2.0}), Json(2.0)})
    refused({{"filter_hz", f}, {"max_arcsec", 1000}}, "filter_hz", false);
  for (const Json& m : {Json(0.0), Json(-5.0), Json(3601.0)})
    refused({{"filter_hz", {2.0, 2.0}}, {"max_arcsec", m}}, "max_arcsec", true);
  refused({{"filter_hz", {2.0, 2.0}}, {"max_arcsec", "1000"}}, "max_arcsec", false);
  refused({{"filter_hz", {2.0, 2.0}}}, "max_arcsec", false);
  refused({{"max_arcsec", 1000}}, "filter_hz", false);
  refused({{"filter_hz", {2.0, 2.0}}, {"max_arcsec", 1000}, {"max_arcsc", 1}}, "max_arcsc", false);
  // the mode's bound: (f_c / 15 Hz)^2 / 0.25 <= 0.25 -> f_c <= 3.75 Hz
  EXPECT_NO_THROW(with({{"filter_hz", {3.7, 3.7}}, {"max_arcsec", 1000}}));
  EXPECT_TRUE(with({{"filter_hz", {2.0, 2.0}}, {"max_arcsec", 1000}}).load_twist.has_value());
}

TEST(LoadTwist, TheIntegralLawsKeep6dBAnd40DegAt3msWithTheCompensationInTheirLoop) {
  // The compensation closes a loop around the law (torque -> low-passed twist -> reference),
  // broken here at the torque command with the plant's (control::load_twist_loop_response) on
  // regulus-realistic's plant at 55 deg, 1 and 3 ms of latency. Its gain is below
  // (f_c / f_mode)^2 / (r (1 - r)) = 0.071: the margins move by less than that.
  const config::Scenario s = realistic();
  ASSERT_TRUE(s.load_twist);
  const plant::MountPlant p(env().telescope.params, s.plant, model::AxisState{});
  const ControllersConfig cfg = config::controllers_for(s, env());
  model::AxisState x0;
  x0.q = {1.0, 55 * kDeg};
  for (const auto& law : kIntegralLaws)
    for (int i = 0; i < 2; ++i) {
      const LawResponse lr = linearise(maker(law, cfg.gains), i, x0, s.step_s);
      const LawResponse rr = linearise(maker(law, cfg.gains), i, x0, s.step_s, 400, 1e-9, true);
      for (int d : {1, 3}) {
        const AxisLoop a = axis_loop(s, i, x0.q[1], d);
        const double k = p.structure_stiffness()[i], fc = s.load_twist->filter_hz[i];
        const Margins mo = margins([&](double w) { return loop_response(lr, a, w); }, s.step_s);
        const Margins mw = margins([&](double w) { return load_twist_loop_response(lr, rr, a, k, fc, w); }, s.step_s);
        std::printf("%-11s q%d %d ms: without %.2f dB (lower %.1f) %.1f deg; with the compensation %.2f dB (lower %.1f) %.1f deg\n",
                    law.c_str(), i + 1, d, mo.gain_margin_db, mo.lower_gain_margin_db, mo.phase_margin_deg,
                    mw.gain_margin_db, mw.lower_gain_margin_db, mw.phase_margin_deg);
        EXPECT_NEAR(mw.gain_margin_db, mo.gain_margin_db, 20 * std::log10(1 / (1 - 0.071))) << law << " q" << i + 1;
        if (d == 3) {
          EXPECT_GE(mw.gain_margin_db, 6.0) << law << " q" << i + 1;
          EXPECT_GE(mw.phase_margin_deg, 40.0) << law << " q" << i + 1;
        }
      }
    }
}

TEST(LoadTwist, TheWindsErrorWithItIsTheLinearPredictionOfTheCompensatedLoop) {
  // Wind alone on the realistic mount (mode, drive, encoder velocity, 1 ms; no friction: the
  // linear model has none), the compensation on: the simulated on-sky RMS over [20, 183.84)
  // against control::disturbance_response with the compensation's loop (T / (1 - M)) applied to
  // the same wind record; and well below the uncompensated prediction.
  config::Scenario s = variant({"lugre"}, 1, 20.0 + 163.84);
  s.metrics.steady_from_s = 20.0;
  ASSERT_TRUE(s.load_twist);
  config::Scenario off = s;
  off.load_twist.reset();
  for (const std::string law : {"idc-i", "tida-pbc-i"}) {
    const LawRun r = run(s, law);
    const double predicted = study::predicted_wind_on_sky_arcsec(s, env(), law, 20.0, 20.0 + 163.84);
    const double without = study::predicted_wind_on_sky_arcsec(off, env(), law, 20.0, 20.0 + 163.84);
    std::printf("%-10s with the compensation: on-sky RMS %.1f\" simulated, %.1f\" predicted (%.1f\" predicted without)\n",
                law.c_str(), r.result.on_sky.rms_arcsec, predicted, without);
    EXPECT_NEAR(r.result.on_sky.rms_arcsec / predicted, 1.0, 0.15) << law;
    EXPECT_LT(predicted, 0.6 * without) << law;
  }
}

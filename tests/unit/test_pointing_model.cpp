// The TPOINT-style pointing model (common/astro/pointing_model.hpp, pointing_fit.hpp): the terms
// against the exact geometry of a tilted azimuth axis, the forward map and its inverse, a fit from
// synthetic stars (known terms + Gaussian noise, fixed seed) against chi-square statistics, and
// every refusal of a bad model, a bad CSV line, too few observations and a degenerate coverage.
#include <gtest/gtest.h>

#include <cstdio>
#include <functional>

#include <cmath>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "astro/pointing_fit.hpp"
#include "astro/pointing_model.hpp"

namespace {

using namespace lmt;
using namespace lmt::astro;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kAs = 1.0 / kArcsecPerRad;  // one arcsec in rad

/// Angular separation on the sky of two directions, arcsec.
double separation_arcsec(const AzEl& a, const AzEl& b) {
  auto v = [](const AzEl& p) {
    return Eigen::Vector3d(std::cos(p.el_rad) * std::cos(p.az_rad), std::cos(p.el_rad) * std::sin(p.az_rad),
                           std::sin(p.el_rad));
  };
  const Eigen::Vector3d x = v(a), y = v(b);
  return std::atan2(x.cross(y).norm(), x.dot(y)) * kArcsecPerRad;
}

const std::vector<std::pair<std::string, double>> kTruth{
    {"IA", 31.0}, {"IE", -22.0}, {"CA", 12.5},    {"NPAE", 8.0},   {"AN", -15.0},
    {"AW", 10.0}, {"TF", 25.0},  {"HZSA2", 4.0}, {"HZCA2", -3.0},
};

std::vector<std::string> names_of(const std::vector<std::pair<std::string, double>>& t) {
  std::vector<std::string> n;
  for (const auto& [k, v] : t) n.push_back(k);
  return n;
}

std::string refusal(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(PointingModel, AZeroModelIsTheIdentity) {
  const PointingModel none;
  std::vector<std::pair<std::string, double>> zeros;
  for (const auto& [k, v] : kTruth) zeros.emplace_back(k, 0.0);
  zeros.emplace_back("TX", 0.0);
  const PointingModel zero("zero", zeros);
  for (double az = 0; az < 360; az += 13.7)
    for (double el = 0.5; el < 90; el += 6.1) {
      const AzEl p{az * kDeg, el * kDeg};
      for (const PointingModel* m : {&none, &zero}) {
        const AzEl a = m->sky_to_axis(p), s = m->axis_to_sky(p);
        EXPECT_EQ(a.az_rad, p.az_rad);
        EXPECT_EQ(a.el_rad, p.el_rad);
        EXPECT_EQ(s.az_rad, p.az_rad);
        EXPECT_EQ(s.el_rad, p.el_rad);
      }
    }
}

TEST(PointingModel, ForwardThenInverseReturnsTheSkyPositionOverTheWholeSky) {
  auto t = kTruth;
  t.insert(t.end(), {{"TX", 2.0}, {"HECE", 3.0}, {"HSCA", -2.0}, {"HASA", 5.0}, {"HESE3", 1.5}});
  const PointingModel m("round trip", t);
  double worst = 0, moved = 0;
  for (double az = 0; az < 360; az += 5)
    for (double el = 1; el <= 88; el += 3) {
      const AzEl sky{az * kDeg, el * kDeg};
      const AzEl axis = m.sky_to_axis(sky);
      moved = std::max(moved, separation_arcsec(sky, axis));
      worst = std::max(worst, separation_arcsec(sky, m.axis_to_sky(axis)));
      // And the other way round, starting from axis angles.
      worst = std::max(worst, separation_arcsec(sky, m.sky_to_axis(m.axis_to_sky(sky))));
    }
  EXPECT_LT(worst, 1e-6);
  EXPECT_GT(moved, 60.0);  // the model does move the mount (tens of arcsec, more near the zenith)
  std::printf("round trip over the sky: worst %.2e arcsec (the model moves up to %.1f arcsec)\n", worst, moved);
}

/// The axis angles of a sky direction for a mount whose azimuth axis is tilted by `tilt` (rad)
/// towards the horizontal direction of azimuth `toward` (rad): exact vector geometry.
AzEl tilted_mount(const AzEl& sky, double toward, double tilt) {
  const Eigen::Vector3d d(std::cos(sky.el_rad) * std::cos(sky.az_rad), std::cos(sky.el_rad) * std::sin(sky.az_rad),
                          std::sin(sky.el_rad));  // north, east, up
  const Eigen::Vector3d axis_of_rotation(-std::sin(toward), std::cos(toward), 0.0);  // horizontal, across `toward`
  // The mount's frame is the local one turned by `tilt` about that axis (its zenith towards `toward`).
  const Eigen::Matrix3d R = Eigen::AngleAxisd(tilt, axis_of_rotation).toRotationMatrix();
  const Eigen::Vector3d m = R.transpose() * d;  // d in the mount's frame
  return {std::fmod(std::atan2(m.y(), m.x()) + 2 * std::numbers::pi, 2 * std::numbers::pi), std::asin(m.z())};
}

TEST(PointingModel, AnAndAwAreTheTiltOfTheAzimuthAxisTowardsNorthAndWest) {
  const double tilt_as = 20.0;
  const PointingModel an("an", {{"AN", tilt_as}}), aw("aw", {{"AW", tilt_as}});
  double worst = 0;
  for (double az = 0; az < 360; az += 10)
    for (double el = 5; el <= 70; el += 5) {
      const AzEl sky{az * kDeg, el * kDeg};
      const AzEl n = tilted_mount(sky, 0.0, tilt_as * kAs), w = tilted_mount(sky, 270.0 * kDeg, tilt_as * kAs);
      worst = std::max(worst, separation_arcsec(n, an.sky_to_axis(sky)));
      worst = std::max(worst, separation_arcsec(w, aw.sky_to_axis(sky)));
    }
  // The first-order form's own error: of order tilt^2 tan^2 E (rad), at 70 deg 0.015".
  EXPECT_LT(worst, std::pow(tilt_as * kAs, 2) * std::pow(std::tan(70 * kDeg), 2) * kArcsecPerRad);
  // The sign is what decides: tilted towards the south (or east) is 2 x 20" away looking north (west).
  const AzEl north{0.0, 10 * kDeg}, west{270 * kDeg, 10 * kDeg};
  EXPECT_GT(separation_arcsec(tilted_mount(north, std::numbers::pi, tilt_as * kAs), an.sky_to_axis(north)), 39.0);
  EXPECT_GT(separation_arcsec(tilted_mount(west, 90 * kDeg, tilt_as * kAs), aw.sky_to_axis(west)), 39.0);
  std::printf("AN, AW against a tilted azimuth axis (20\"): worst %.2e arcsec\n", worst);
}


// 30 stars over the sky (15-85 deg), 1" of Gaussian noise per axis on the sky, seed 27: every term
// within 3 sigma of the truth, and chi2 = sum (r/sigma)^2 with dof = 2N - p = 51 within
// dof +- 3 sqrt(2 dof) (chi-square's mean and standard deviation): the residual RMS matches the
// noise. The radial RMS after the fit is sqrt(chi2 / N) sigma, expected sqrt(dof / N) sigma.
TEST(PointingFit, ThirtySyntheticStarsRecoverEveryTermWithinThreeSigmaAndTheNoise) {
  const PointingModel truth("truth", kTruth);
  const double noise = 1.0;
  const auto obs = synthetic_observations(truth, 30, noise, 27);
  const PointingFit f = fit_pointing_model(obs, names_of(kTruth), "fitted");
  ASSERT_EQ(f.dof, 2 * 30 - kTruth.size());
  double worst_z = 0;
  for (const auto& [k, v] : kTruth) {
    const double got = f.model.coefficient_arcsec(k), sigma = f.model.sigma_arcsec.at(k);
    EXPECT_GT(sigma, 0.0) << k;
    EXPECT_LT(std::abs(got - v), 3 * sigma) << k << ": fitted " << got << " +- " << sigma << ", truth " << v;
    worst_z = std::max(worst_z, std::abs(got - v) / sigma);
    std::printf("  %-6s truth %7.2f  fitted %8.3f +- %.3f  (%.2f sigma)\n", k.c_str(), v, got, sigma,
                std::abs(got - v) / sigma);
  }
  const double dof = static_cast<double>(f.dof);
  EXPECT_GT(f.chi2, dof - 3 * std::sqrt(2 * dof));
  EXPECT_LT(f.chi2, dof + 3 * std::sqrt(2 * dof));
  const double expected_rms = noise * std::sqrt(dof / 30.0);
  EXPECT_NEAR(*f.model.rms_after_arcsec, noise * std::sqrt(f.chi2 / 30.0), 1e-9);
  EXPECT_GT(*f.model.rms_before_arcsec, 20 * *f.model.rms_after_arcsec);
  std::printf("30 stars, 1\" noise: chi2 %.1f for %zu dof (allowed %.1f..%.1f), rms before %.2f\" after %.3f\" "
              "(expected %.3f\"), worst term %.2f sigma, condition %.1f\n",
              f.chi2, f.dof, dof - 3 * std::sqrt(2 * dof), dof + 3 * std::sqrt(2 * dof), *f.model.rms_before_arcsec,
              *f.model.rms_after_arcsec, expected_rms, worst_z, f.condition);
  // The fitted model takes the stars' axis angles back to their sky positions to the noise.
  for (const auto& o : obs) EXPECT_LT(separation_arcsec(f.model.axis_to_sky(o.axis), o.sky), 5 * noise);
}

TEST(PointingFit, WithoutNoiseTheTermsAreRecoveredExactly) {
  const PointingModel truth("truth", kTruth);
  const PointingFit f = fit_pointing_model(synthetic_observations(truth, 12, 0.0, 3), names_of(kTruth), "exact");
  for (const auto& [k, v] : kTruth) EXPECT_NEAR(f.model.coefficient_arcsec(k), v, 1e-6) << k;
  EXPECT_LT(*f.model.rms_after_arcsec, 1e-6);
}

TEST(PointingFit, TooFewObservationsAreRefusedSayingHowManyAreNeeded) {
  const PointingModel truth("truth", kTruth);
  const std::string e =
      refusal([&] { fit_pointing_model(synthetic_observations(truth, 4, 1.0, 1), names_of(kTruth), "x"); });
  EXPECT_NE(e.find("too few observations: 4 observation(s) give 8 equations"), std::string::npos) << e;
  EXPECT_NE(e.find("9 terms need at least 10 equations (5 observations)"), std::string::npos) << e;
  EXPECT_NO_THROW(fit_pointing_model(synthetic_observations(truth, 5, 1.0, 1), names_of(kTruth), "x"));
}

TEST(PointingFit, ACoefficientBeyondTheModelsReachIsRefused) {
  // Axis angles 1.5 deg off in azimuth everywhere (5400"): not a pointing model's error.
  auto obs = synthetic_observations(PointingModel(), 20, 1.0, 2);
  for (auto& o : obs) o.axis.az_rad += 1.5 * kDeg;
  const std::string e = refusal([&] { fit_pointing_model(obs, {"IA", "IE"}, "x"); });
  EXPECT_NE(e.find("the fitted IA is"), std::string::npos) << e;
  EXPECT_NE(e.find("beyond the +-3600 arcsec"), std::string::npos) << e;
  EXPECT_NE(refusal([&] { fit_pointing_model(synthetic_observations(PointingModel(), 20, 1.0, 2), {"IA"}, ""); })
                .find("MODEL.json.name: must be 1 to 64 characters"),
            std::string::npos);
}

TEST(PointingFit, ADegenerateSkyCoverageIsRefusedNamingTheTermsItCannotSeparate) {
  const PointingModel truth("truth", kTruth);
  // Every star at one elevation: IA, CA and NPAE all shift the azimuth by a constant; IE and TF the elevation.
  const auto ring = synthetic_observations(truth, 30, 1.0, 5, 40.0, 40.0);
  const std::string e = refusal([&] { fit_pointing_model(ring, {"IA", "IE", "CA", "NPAE", "AN", "AW", "TF"}, "x"); });
  EXPECT_NE(e.find("degenerate sky coverage: the 30 observations cannot separate IA, IE, CA, NPAE, TF"),
            std::string::npos)
      << e;
  EXPECT_EQ(e.find("AN"), std::string::npos) << e;
  // Two terms that are one function (TF: dE = -TF cos E, HECE: dE = HECE cos E) over any sky.
  const auto sky = synthetic_observations(truth, 30, 1.0, 5);
  const std::string e2 = refusal([&] { fit_pointing_model(sky, {"IA", "IE", "TF", "HECE"}, "x"); });
  EXPECT_NE(e2.find("cannot separate TF, HECE"), std::string::npos) << e2;
  // The same sky separates them once one is dropped.
  EXPECT_NO_THROW(fit_pointing_model(sky, {"IA", "IE", "TF"}, "x"));
  EXPECT_NE(refusal([&] { fit_pointing_model(sky, {"IA", "XY"}, "x"); }).find("--terms: term 'XY' is not a term"),
            std::string::npos);
  EXPECT_NE(refusal([&] { fit_pointing_model(sky, {"IA", "IA"}, "x"); }).find("IA is given twice"), std::string::npos);
  EXPECT_NE(refusal([&] { fit_pointing_model(sky, {}, "x"); }).find("no terms"), std::string::npos);
}

// A SYNC as an index correction: IA and IE change so that the forward map takes the synced sky
// place exactly to the axis angles (to 1e-12 rad: IA and IE are constants of the forward map);
// every other term is kept; a sync larger than its bound is refused saying how large it was.
TEST(PointingSync, IaAndIeChangeSoThatTheSyncedPlaceMapsExactlyToTheAxisAngles) {
  const astro::PointingModel m("night", {{"IE", 5.0}, {"CA", 10.0}, {"NPAE", -4.0}, {"AN", 12.0}, {"TF", 20.0}});
  std::mt19937_64 rng(28);
  std::uniform_real_distribution<double> az(0, 2 * std::numbers::pi), el(10 * kDeg, 85 * kDeg), d(-300, 300);
  for (int i = 0; i < 200; ++i) {
    const astro::AzEl sky{az(rng), el(rng)};
    // The axis angles the mount actually has: the model's forward map off by up to 300".
    const astro::AzEl fwd = m.sky_to_axis(sky);
    const astro::AzEl axis{fwd.az_rad + d(rng) / astro::kArcsecPerRad + (i % 2 ? 4 * std::numbers::pi : 0.0),
                           fwd.el_rad + d(rng) / astro::kArcsecPerRad};
    const astro::IndexSync s = astro::IndexSync::make(&m, sky, axis, "night +sync", 3600, "sync");
    const astro::AzEl got = s.model.sky_to_axis(sky);
    EXPECT_NEAR(std::remainder(got.az_rad - axis.az_rad, 2 * std::numbers::pi), 0.0, 1e-12);
    EXPECT_NEAR(got.el_rad, axis.el_rad, 1e-12);
    EXPECT_DOUBLE_EQ(s.model.coefficient_arcsec("CA"), 10.0);
    EXPECT_DOUBLE_EQ(s.model.coefficient_arcsec("TF"), 20.0);
    EXPECT_NEAR(s.model.coefficient_arcsec("IE"), 5.0 + s.d_ie_arcsec, 1e-9);
    EXPECT_NEAR(s.model.coefficient_arcsec("IA"), s.d_ia_arcsec, 1e-9);
    // And the readback of those axis angles is the synced place.
    const astro::AzEl back = s.model.axis_to_sky(axis);
    EXPECT_NEAR(std::remainder(back.az_rad - sky.az_rad, 2 * std::numbers::pi) * std::cos(sky.el_rad), 0.0, 1e-11);
    EXPECT_NEAR(back.el_rad, sky.el_rad, 1e-11);
  }
  // No model: the result has IA and IE only.
  const astro::IndexSync s0 = astro::IndexSync::make(nullptr, {1.0, 0.7}, {1.0 + 1e-4, 0.7 - 2e-4}, "sync", 3600, "sync");
  EXPECT_EQ(s0.model.terms().size(), 2u);
  EXPECT_NEAR(s0.d_ia_arcsec, 1e-4 * astro::kArcsecPerRad, 1e-6);
  EXPECT_NEAR(s0.d_ie_arcsec, 2e-4 * astro::kArcsecPerRad, 1e-6);
  EXPECT_NEAR(s0.on_sky_arcsec, std::hypot(1e-4 * std::cos(0.7), 2e-4) * astro::kArcsecPerRad, 1e-6);
  // Too large a sync: refused, saying how large.
  try {
    astro::IndexSync::make(&m, {1.0, 0.7}, {1.0 + 0.03, 0.7}, "x", 3600, "pointing-sync");
    ADD_FAILURE() << "a 1.3 deg sync accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("pointing-sync: the position given is"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("at most 3600 arcsec"), std::string::npos) << e.what();
  }
}

TEST(PointingModelJson, AModelIsWrittenAndReadBackAsItWas) {
  const PointingModel truth("truth", kTruth);
  const PointingFit f = fit_pointing_model(synthetic_observations(truth, 30, 1.0, 27), names_of(kTruth), "night 1");
  const PointingModel back = PointingModel::parse(f.model.to_json().dump(2), "MODEL.json");
  EXPECT_EQ(back.name(), "night 1");
  EXPECT_EQ(back.to_json(), f.model.to_json());
  for (const auto& [k, v] : kTruth) EXPECT_EQ(back.coefficient_arcsec(k), f.model.coefficient_arcsec(k));
  EXPECT_EQ(back.n_observations, 30);
}

TEST(PointingModelJson, EveryBadModelIsRefusedNamingTheField) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {R"([1, 2])", "m: must be a JSON object"},
      {R"({"terms": {}})", "m.name"},
      {R"({"name": "a"})", "m.terms"},
      {R"({"name": "a", "terms": {}, "colour": 1})", "m: unknown field(s): colour"},
      {R"({"name": "a", "terms": {"IB": 1}})", "m.terms: term 'IB' is not a term of this model: allowed IA, IE, CA"},
      {R"({"name": "a", "terms": {"HQSA": 1}})", "term 'HQSA' is not a term"},
      {R"({"name": "a", "terms": {"HZSA0": 1}})", "term 'HZSA0' is not a term"},
      {R"({"name": "a", "terms": {"IA": "3"}})", "m.terms.IA"},
      {R"({"name": "a", "terms": {"IA": 3601}})", "m.terms.IA"},
      {R"({"name": "a", "terms": {"HZSA": 1, "HZSA1": 2}})", "m.terms.HZSA1: given twice"},
      {R"({"name": "", "terms": {}})", "m.name: must be 1 to 64 characters"},
      {R"({"name": "a\u0007b", "terms": {}})", "m.name: printable ASCII only"},
      {R"({"name": "a", "terms": {"IA": 1}, "sigma_arcsec": {"IE": 1}})", "m.sigma_arcsec.IE: not a term"},
      {R"({"name": "a", "terms": {"IA": 1}, "sigma_arcsec": {"IA": -1}})", "m.sigma_arcsec.IA"},
      {R"({"name": "a", "terms": {}, "rms_after_arcsec": -0.5})", "m.rms_after_arcsec"},
      {R"({"name": "a", "terms": {}, "n_observations": 1.5})", "m.n_observations"},
      {R"({"name": "a", "terms": {"IA": 1e999}})", "m"},
      {R"({"name": "a", "terms": )", "m"},
  };
  for (const auto& [text, want] : cases) {
    const std::string e = refusal([&] { PointingModel::parse(text, "m"); });
    EXPECT_NE(e.find(want), std::string::npos) << text << "\n  -> " << e;
  }
  std::string big = R"({"name": "a", "terms": {}, "_doc": ")" + std::string(PointingModel::kMaxTextBytes, 'x') + "\"}";
  EXPECT_NE(refusal([&] { PointingModel::parse(big, "cmd"); }).find("more than the 65536 a pointing model may have"),
            std::string::npos);
  EXPECT_NO_THROW(PointingModel::parse(R"({"name": "a", "terms": {"IA": -3600, "HZSA": 1}, "_doc": "x"})", "m"));
}

TEST(PointingObservations, TheCsvIsReadBackAsWritten) {
  const auto obs = synthetic_observations(PointingModel("truth", kTruth), 30, 1.0, 27);
  std::istringstream in(observations_csv(obs));
  const auto back = parse_observations(in, "OBS.csv");
  ASSERT_EQ(back.size(), obs.size());
  for (std::size_t i = 0; i < obs.size(); ++i) {
    EXPECT_EQ(back[i].line, i + 2);
    EXPECT_NEAR(back[i].sky.az_rad, obs[i].sky.az_rad, 1e-14);
    EXPECT_NEAR(back[i].sky.el_rad, obs[i].sky.el_rad, 1e-14);
    EXPECT_NEAR(back[i].axis.az_rad, obs[i].axis.az_rad, 1e-14);
    EXPECT_NEAR(back[i].axis.el_rad, obs[i].axis.el_rad, 1e-14);
    EXPECT_EQ(back[i].utc, obs[i].utc);
  }
  // Columns in any order, extra columns ignored, comments and blank lines skipped, axis azimuth unwrapped.
  std::istringstream other(
      "# night 1\nstar,alt_axis_deg,az_axis_deg,utc,alt_sky_deg,az_sky_deg\n\nRegulus,45.01,-299.99,"
      "2026-01-15T03:00:00Z,45,60\r\n");
  const auto o = parse_observations(other, "x.csv");
  ASSERT_EQ(o.size(), 1u);
  EXPECT_NEAR(o[0].axis.az_rad / kDeg, 60.01, 1e-9);
  EXPECT_EQ(o[0].line, 4u);
}

TEST(PointingObservations, EveryMalformedLineIsRefusedNamingTheLineAndTheField) {
  const std::string h = "utc,az_sky_deg,alt_sky_deg,az_axis_deg,alt_axis_deg\n";
  const std::string ok = "2026-01-15T03:00:00Z,10,45,10.001,45.002\n";
  const std::vector<std::pair<std::string, std::string>> cases{
      {"", "o.csv: no header row"},
      {"utc,az_sky_deg,alt_sky_deg,az_axis_deg\n", "o.csv line 1: the header has no column 'alt_axis_deg'"},
      {"utc,utc,az_sky_deg\n", "o.csv line 1: header column 'utc' appears twice"},
      {"utc,,az_sky_deg\n", "o.csv line 1: header column 2 is empty"},
      {h + ok + "2026-01-15T03:00:00Z,ten,45,10,45\n", "o.csv line 3: az_sky_deg 'ten' is not a number"},
      {h + "2026-01-15T03:00:00Z,10,45,10,\n", "o.csv line 2: alt_axis_deg '' is not a number"},
      {h + "2026-01-15T03:00:00Z,10,45x,10,45\n", "o.csv line 2: alt_sky_deg '45x' is not a number"},
      {h + "2026-01-15T03:00:00Z,360,45,10,45\n", "o.csv line 2: az_sky_deg 360 is outside the allowed"},
      {h + "2026-01-15T03:00:00Z,10,91,10,45\n", "o.csv line 2: alt_sky_deg 91 is outside the allowed"},
      {h + "2026-01-15T03:00:00Z,10,45,10,nan\n", "o.csv line 2: alt_axis_deg 'nan' is not a number"},
      {h + "yesterday,10,45,10,45\n", "o.csv line 2: utc 'yesterday' is not an ISO-8601 UTC instant"},
      {h + "2026-01-15T03:00:00Z,10,45,10\n", "o.csv line 2: 4 fields, the header has 5"},
      {h + "2026-01-15T03:00:00Z,10,45,13,45\n", "o.csv line 2: the axis angles are 2.121 deg from the sky position"},
      {"utc,az_sky_deg,alt_sky_deg,az_axis_deg,alt_axis_deg,sigma_arcsec\n2026-01-15T03:00:00Z,10,45,10,45,0\n",
       "o.csv line 2: sigma_arcsec 0 is outside the allowed"},
      {h + std::string(2000, ' ') + "\n", "o.csv line 2: 2000 characters, more than 1024"},
  };
  for (const auto& [text, want] : cases) {
    std::istringstream in(text);
    const std::string e = refusal([&] { parse_observations(in, "o.csv"); });
    EXPECT_NE(e.find(want), std::string::npos) << text << "\n  -> " << e;
  }
}

}  // namespace

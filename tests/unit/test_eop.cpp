// IERS Earth orientation (common/astro/eop.hpp): the finals2000A parser on the shipped excerpt of
// the real file (deploy/eop) and on malformed lines, the interpolation (exact at the tabulated days,
// cubic between them, continuous across days and across the leap second of 2016-12-31), the
// observed place with the table against the same values typed in as constants, and the fallback
// outside the table. Expected values come from the file itself, read another way (the Bulletin B
// columns, whitespace tokens), from ERFA, or from physical properties, never typed in.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <erfa.h>
#include <erfam.h>

#include "astro/catalogue.hpp"
#include "astro/eop.hpp"
#include "astro/erfa_detail.hpp"
#include "astro/observer.hpp"

namespace {

using namespace lmt;
using namespace lmt::astro;

constexpr TimeNs kNsPerDay = 86400 * kNsPerSecond;
constexpr int kUnixEpochMjd = 40587;
constexpr double kArcsecPerUt1Second = 15.0 * 1.00273781191135448;

std::filesystem::path excerpt_path() { return default_deploy_dir() / "eop" / "finals2000A-excerpt.txt"; }

std::vector<std::string> excerpt_lines() {
  std::ifstream in(excerpt_path());
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}

const EopTable& excerpt() {
  static const EopTable t = EopTable::load(excerpt_path());
  return t;
}

TimeNs start_of_day(int mjd) { return static_cast<TimeNs>(mjd - kUnixEpochMjd) * kNsPerDay; }
TimeNs utc(const char* iso) { return parse_utc_iso8601(iso); }

double tai_minus_utc(TimeNs t) {
  int iy = 0, im = 0, id = 0;
  double fd = 0, dat = 0;
  const JulianDate2 jd = utc_to_jd(t);
  EXPECT_EQ(eraJd2cal(jd.jd1, jd.jd2, &iy, &im, &id, &fd), 0);
  EXPECT_GE(eraDat(iy, im, id, fd, &dat), 0);
  return dat;
}

/// One record in the published layout (readme.finals2000A: I2,I2,I2,1X,F8.2,1X,A1,1X,F9.6,F9.6,1X,
/// F9.6,F9.6,2X,A1,F10.7,F10.7), the first 78 columns, as IERS writes them.
std::string record(int mjd, char flag, double x, double ex, double y, double ey, double ut1, double eut1) {
  int iy = 0, im = 0, id = 0;
  double fd = 0;
  eraJd2cal(2400000.5, mjd, &iy, &im, &id, &fd);
  return fmt::format("{:2d}{:2d}{:2d} {:8.2f} {} {:9.6f}{:9.6f} {:9.6f}{:9.6f}  {}{:10.7f}{:10.7f}", iy % 100, im, id,
                     static_cast<double>(mjd), flag, x, ex, y, ey, flag, ut1, eut1);
}

EopTable parse_text(const std::string& text, const std::string& name = "test.finals") {
  std::istringstream in(text);
  return EopTable::parse(in, name);
}

std::string join(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

/// The message of the ConfigError that parsing `text` throws ("" if none).
std::string refusal(const std::string& text) {
  try {
    parse_text(text);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

const Star& regulus() {
  static const Catalogue cat = Catalogue::load_default();
  static const Star& s = cat.find("Regulus");
  return s;
}

Site excerpt_site() {
  Site s;
  s.eop = std::make_shared<const EopTable>(excerpt());
  return s;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The parser

TEST(EopTable, ReadsEveryValuedLineOfTheExcerptAndSkipsTheReservedDays) {
  const auto lines = excerpt_lines();
  ASSERT_FALSE(lines.empty());
  std::size_t valued = 0;
  for (const auto& l : lines) valued += l.size() > 20 && l[16] != ' ';
  const EopTable& t = excerpt();
  EXPECT_EQ(t.rows().size(), valued);
  EXPECT_LT(valued, lines.size());  // the excerpt ends with days reserved but not yet given values
  std::printf("%s\n", t.describe().c_str());
  // Each row written back in the published layout is the line's first 78 columns, character for
  // character: the columns, signs and units are IERS's.
  std::size_t k = 0;
  for (const auto& l : lines) {
    if (l[16] == ' ') continue;
    const EopRow& r = t.rows()[k++];
    const double ex = std::stod(l.substr(27, 9)), ey = std::stod(l.substr(46, 9)), eut = std::stod(l.substr(68, 10));
    EXPECT_EQ(record(r.mjd, l[16], r.xp_arcsec, ex, r.yp_arcsec, ey, r.dut1_s, eut), l.substr(0, 78)) << l;
  }
}

TEST(EopTable, BulletinAAgreesWithTheSameLinesBulletinBReadAsTokens) {
  // Bulletin B (the last five whitespace-separated tokens of a final line: x, y, UT1-UTC, dX, dY)
  // is an independent solution of the same days: a column misread would show as 0.1" or 0.1 s.
  double max_pole = 0, max_ut1 = 0;
  std::size_t k = 0, compared = 0;
  for (const auto& l : excerpt_lines()) {
    if (l[16] == ' ') continue;
    const EopRow& r = excerpt().rows()[k++];
    std::istringstream tok(l);
    std::vector<std::string> v;
    for (std::string s; tok >> s;) v.push_back(s);
    if (l.size() < 185 || l.substr(134).find_first_not_of(' ') == std::string::npos) continue;  // no B
    const double bx = std::stod(v[v.size() - 5]), by = std::stod(v[v.size() - 4]), bu = std::stod(v[v.size() - 3]);
    max_pole = std::max({max_pole, std::abs(bx - r.xp_arcsec), std::abs(by - r.yp_arcsec)});
    max_ut1 = std::max(max_ut1, std::abs(bu - r.dut1_s));
    ++compared;
  }
  std::printf("Bulletin A - B over %zu days: pole %.6f arcsec, UT1-UTC %.7f s\n", compared, max_pole, max_ut1);
  EXPECT_GT(compared, 50u);
  EXPECT_LT(max_pole, 0.002);
  EXPECT_LT(max_ut1, 0.0002);
}

TEST(EopTable, ObservedAndPredictedDaysAreToldApart) {
  const auto obs = excerpt().last_observed();
  ASSERT_TRUE(obs);
  for (const auto& l : excerpt_lines())
    if (l[16] == 'P') {
      EXPECT_GT(std::stoi(l.substr(7, 5)), obs->mjd) << l;
    }
  for (const EopRow& r : excerpt().rows()) EXPECT_EQ(r.observed, r.mjd <= obs->mjd) << r.mjd;
}

TEST(EopTable, EachMalformedLineIsRefusedNamingTheLineAndTheField) {
  const auto good = excerpt_lines();
  const std::size_t n = 5;  // the line broken (0-based): reported as line 6
  struct Case {
    const char* what;
    std::string line;
    const char* field;
    const char* problem;
  };
  const std::string l = good[n];
  auto with = [&](std::size_t at, const std::string& s) { return l.substr(0, at) + s + l.substr(at + s.size()); };
  const std::vector<Case> cases{
      {"a letter in PM-x", with(21, "x"), "PM-x (columns 19-27)", "not a number"},
      {"PM-y out of range", with(37, " 3.263094"), "PM-y (columns 38-46)", "outside [-1, 1] arcsec"},
      {"UT1-UTC out of range", with(58, " 1.5000000"), "UT1-UTC (columns 59-68)", "outside [-1, 1] s"},
      {"UT1-UTC blank", with(58, "          "), "UT1-UTC (columns 59-68)", "blank"},
      {"a flag that is not I or P", with(57, "X"), "UT1-UTC flag (columns 58-58)", "not I (IERS) or P"},
      {"values without a pole flag", with(16, " "), "pole flag (columns 17-17)", "blank"},
      {"the MJD of another date", with(7, "57000.00"), "MJD (columns 8-15)", "is not the date in columns 1-6"},
      {"an MJD that is not 0h", with(12, ".50"), "MJD (columns 8-15)", "not 0h UTC"},
      {"month 13", with(2, "13"), "month (columns 3-4)", "outside [1, 12]"},
      {"cut in the UT1-UTC field", l.substr(0, 62), "UT1-UTC (columns 59-68)", "cut short"},
      {"an empty line", "", "year (columns 1-2)", "cut short"},
      {"the previous day again", good[n - 1], "MJD (columns 8-15)", "does not follow the previous line's MJD"},
      {"a line too long", l + std::string(600, ' '), "characters, more than 512", ""},
  };
  for (const Case& c : cases) {
    auto lines = good;
    lines[n] = c.line;
    const std::string m = refusal(join(lines));
    EXPECT_NE(m.find("test.finals line 6"), std::string::npos) << c.what << ": " << m;
    EXPECT_NE(m.find(c.field), std::string::npos) << c.what << ": " << m;
    EXPECT_NE(m.find(c.problem), std::string::npos) << c.what << ": " << m;
  }
  EXPECT_NE(refusal("").find("no line with values"), std::string::npos);
  // DOS line ends are the same file.
  std::string dos;
  for (const auto& g : good) dos += g + "\r\n";
  EXPECT_EQ(parse_text(dos).rows().size(), excerpt().rows().size());
}

TEST(EopTable, ABadFileLeavesTheSitesTableAsItWas) {
  Site s = excerpt_site();
  const auto before = s.eop;
  const auto dir = std::filesystem::temp_directory_path() / ("test_eop_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  {
    auto lines = excerpt_lines();
    lines[3][21] = '?';
    std::ofstream(dir / "bad.txt") << join(lines);
  }
  try {
    s.load_eop(dir / "bad.txt", "--eop");
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("--eop: bad.txt line 4: PM-x (columns 19-27)"), std::string::npos) << e.what();
  }
  EXPECT_EQ(s.eop, before);
  EXPECT_THROW(s.load_eop(dir / "absent.txt", "--eop"), ConfigError);
  EXPECT_THROW(s.load_eop("", "--eop"), ConfigError);
  EXPECT_EQ(s.eop, before);
  std::filesystem::remove_all(dir);
}

TEST(EopTable, SiteJsonNamesTheFileRelativeToItselfAndRefusesBadValues) {
  const auto dir = std::filesystem::temp_directory_path() / ("test_eop_site_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::filesystem::copy_file(excerpt_path(), dir / "finals.txt", std::filesystem::copy_options::overwrite_existing);
  std::ofstream(dir / "site.json") << R"({"eop_file": "finals.txt"})";
  const Site s = Site::load(dir / "site.json");
  ASSERT_TRUE(s.eop);
  EXPECT_EQ(s.eop->rows().size(), excerpt().rows().size());
  auto message = [&](const std::string& text) {
    try {
      Site::from_json(Json::parse(text), "site.json", dir);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message(R"({"eop_file": 5})").find("site.json.eop_file"), std::string::npos);
  EXPECT_NE(message(R"({"eop_file": ""})").find("site.json.eop_file: must name"), std::string::npos);
  EXPECT_NE(message(R"({"eop_file": "none.txt"})").find("site.json.eop_file: cannot read"), std::string::npos);
  EXPECT_NE(message(R"({"eop_file": "site.json"})").find("site.json.eop_file: site.json line 1"), std::string::npos);
  EXPECT_EQ(message(R"({"eop_file": "finals.txt"})"), "");
  std::filesystem::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------
// Interpolation

TEST(EopInterpolation, AtEachTabulatedDaysMidnightItIsTheTabulatedValueExactly) {
  for (const EopRow& r : excerpt().rows()) {
    const auto e = excerpt().at(start_of_day(r.mjd));
    ASSERT_TRUE(e) << r.mjd;
    EXPECT_EQ(e->dut1_s, r.dut1_s);
    EXPECT_EQ(e->xp_arcsec, r.xp_arcsec);
    EXPECT_EQ(e->yp_arcsec, r.yp_arcsec);
  }
}

TEST(EopInterpolation, ACubicIsReproducedBetweenTheDaysAndALineAtTheEndsOfARun) {
  // A synthetic table (for this test only) written in the published layout from smooth cubics of
  // the day number: 4-point Lagrange reproduces a cubic to the 7 (UT1) and 6 (pole) decimals the
  // format keeps; a line through two days (linear) would miss it by the curvature, here ~1e-4.
  const int m0 = 60000;  // 2023-02-25, no leap second nearby
  auto ut1 = [&](double d) { return 0.01 - 0.0012 * (d - m0) + 2e-4 * std::pow(d - m0 - 3, 2) - 1e-5 * std::pow(d - m0 - 3, 3); };
  auto x = [&](double d) { return 0.1 + 0.002 * (d - m0) - 3e-4 * std::pow(d - m0 - 2, 2); };
  auto y = [&](double d) { return 0.3 - 0.001 * (d - m0) + 1e-5 * std::pow(d - m0, 3); };
  std::string text;
  for (int m = m0; m < m0 + 8; ++m) text += record(m, 'I', x(m), 1e-5, y(m), 1e-5, ut1(m), 1e-6) + "\n";
  const EopTable t = parse_text(text);
  double max_cubic = 0, max_linear_miss = 0;
  for (int k = 1; k < 6; ++k)
    for (double u = 0.05; u < 1; u += 0.1) {
      const double d = m0 + k + u;
      const auto e = t.at(start_of_day(m0 + k) + static_cast<TimeNs>(u * kNsPerDay));
      ASSERT_TRUE(e);
      max_cubic = std::max({max_cubic, std::abs(e->dut1_s - ut1(d)), std::abs(e->xp_arcsec - x(d)) / 10,
                            std::abs(e->yp_arcsec - y(d)) / 10});
      max_linear_miss = std::max(max_linear_miss, std::abs((1 - u) * ut1(m0 + k) + u * ut1(m0 + k + 1) - ut1(d)));
    }
  std::printf("cubic reproduced to %.2e; a line would miss it by %.2e s\n", max_cubic, max_linear_miss);
  EXPECT_LT(max_cubic, 1e-7);
  EXPECT_GT(max_linear_miss, 1e-5);
  // The first and last day of the run: linear between the two days that bracket the instant.
  const auto first = t.at(start_of_day(m0) + kNsPerDay / 4);
  ASSERT_TRUE(first);
  EXPECT_NEAR(first->dut1_s, 0.75 * t.rows()[0].dut1_s + 0.25 * t.rows()[1].dut1_s, 1e-12);
  const auto last = t.at(start_of_day(m0 + 6) + kNsPerDay / 2);
  ASSERT_TRUE(last);
  EXPECT_NEAR(last->xp_arcsec, 0.5 * (t.rows()[6].xp_arcsec + t.rows()[7].xp_arcsec), 1e-12);
  // Past the last day: not covered.
  EXPECT_FALSE(t.at(start_of_day(m0 + 7) + 1));
  EXPECT_TRUE(t.at(start_of_day(m0 + 7)));
  EXPECT_FALSE(t.at(start_of_day(m0) - 1));
}

TEST(EopInterpolation, UT1MinusTaiIsContinuousAcrossEveryMidnightOfTheExcerpt) {
  // Each day's cubic passes through the tabulated value at both ends, so UT1-TAI (UT1-UTC with
  // TAI-UTC taken off) has no step at any midnight, leap second included.
  double max_step = 0;
  for (const EopRow& r : excerpt().rows()) {
    const TimeNs t = start_of_day(r.mjd);
    const auto before = excerpt().at(t - 1), at = excerpt().at(t);
    if (!before || !at) continue;
    max_step = std::max(max_step, std::abs((at->dut1_s - tai_minus_utc(t)) - (before->dut1_s - tai_minus_utc(t - 1))));
  }
  std::printf("largest step of UT1-TAI at a midnight: %.2e s\n", max_step);
  EXPECT_LT(max_step, 1e-9);
  // What the cubic adds to a line through the two days, at midday on the real table: small (the
  // curvature of a day), so either would do at the 0.05" level; the cubic is IERS's recommendation.
  double max_ut1 = 0, max_pole = 0;
  const auto& rows = excerpt().rows();
  for (std::size_t i = 1; i + 2 < rows.size(); ++i) {
    if (rows[i + 2].mjd - rows[i - 1].mjd != 3) continue;
    const TimeNs noon = start_of_day(rows[i].mjd) + kNsPerDay / 2;
    const auto e = excerpt().at(noon);
    ASSERT_TRUE(e);
    const double line = 0.5 * (rows[i].ut1_tai_s + rows[i + 1].ut1_tai_s) + tai_minus_utc(noon);
    max_ut1 = std::max(max_ut1, std::abs(e->dut1_s - line));
    max_pole = std::max(max_pole, std::abs(e->xp_arcsec - 0.5 * (rows[i].xp_arcsec + rows[i + 1].xp_arcsec)));
  }
  std::printf("cubic - linear at midday on the excerpt: UT1 %.2e s (%.4f arcsec), pole %.2e arcsec\n", max_ut1,
              max_ut1 * kArcsecPerUt1Second, max_pole);
  EXPECT_GT(max_ut1, 0.0);
  EXPECT_LT(max_ut1, 1e-3);
  EXPECT_LT(max_pole, 1e-3);
}

TEST(EopInterpolation, TheLeapSecondOf2016IsInUtcNotInUt1) {
  const TimeNs midnight = utc("2017-01-01T00:00:00Z");
  EXPECT_EQ(tai_minus_utc(midnight) - tai_minus_utc(midnight - kNsPerSecond), 1.0);  // ERFA's leap
  const auto before = excerpt().at(midnight - kNsPerSecond), after = excerpt().at(midnight);
  ASSERT_TRUE(before && after);
  // UT1-UTC steps up by the leap second, less the ~1 ms/day UT1 drifts in one second.
  EXPECT_NEAR(after->dut1_s - before->dut1_s, 1.0, 1e-6);
  // At noon on the last day of 2016 UT1-UTC is near its neighbours' -0.41 s, not the +0.09 s that
  // interpolating UT1-UTC itself across the step would give.
  const auto noon = excerpt().at(utc("2016-12-31T12:00:00Z"));
  ASSERT_TRUE(noon);
  const EopRow* d31 = nullptr;
  const EopRow* j1 = nullptr;
  for (const EopRow& r : excerpt().rows()) {
    if (start_of_day(r.mjd) == midnight - kNsPerDay) d31 = &r;
    if (start_of_day(r.mjd) == midnight) j1 = &r;
  }
  ASSERT_TRUE(d31 && j1);
  const double ut1_tai_31 = d31->dut1_s - tai_minus_utc(midnight - kNsPerDay);
  const double ut1_tai_1 = j1->dut1_s - tai_minus_utc(midnight);
  EXPECT_GT(noon->dut1_s - tai_minus_utc(midnight - kNsPerSecond), std::min(ut1_tai_31, ut1_tai_1) - 1e-4);
  EXPECT_LT(noon->dut1_s - tai_minus_utc(midnight - kNsPerSecond), std::max(ut1_tai_31, ut1_tai_1) + 1e-4);
  EXPECT_GT(std::abs(noon->dut1_s - 0.5 * (d31->dut1_s + j1->dut1_s)), 0.49);
}

// ---------------------------------------------------------------------------------------------
// In the observed place

TEST(EopPlace, TheTableGivesTheSamePlaceAsItsValuesTypedInAsConstants) {
  const Site with_table = excerpt_site();
  for (const char* iso : {"2023-03-02T04:00:00Z", "2023-03-02T07:59:59.5Z", "2016-12-31T23:59:59Z",
                          "2017-01-01T00:00:00Z", "2026-05-25T03:17:00Z"}) {
    const TimeNs t = utc(iso);
    const auto e = with_table.eop->at(t);
    ASSERT_TRUE(e) << iso;
    Site typed;  // no table: the same numbers as constants
    typed.dut1_s = e->dut1_s;
    typed.polar_x_arcsec = e->xp_arcsec;
    typed.polar_y_arcsec = e->yp_arcsec;
    const HorizontalPlace a = ErfaObserver::observe_direct(regulus(), with_table, t);
    const HorizontalPlace b = ErfaObserver::observe_direct(regulus(), typed, t);
    EXPECT_EQ(a.az_rad, b.az_rad) << iso;
    EXPECT_EQ(a.alt_rad, b.alt_rad) << iso;
    const RaDec ja = jnow_from_observed(a, with_table, t), jb = jnow_from_observed(a, typed, t);
    EXPECT_EQ(ja.ra_rad, jb.ra_rad) << iso;
    EXPECT_EQ(ja.dec_rad, jb.dec_rad) << iso;
    EXPECT_EQ(eq83_place(regulus(), with_table, t).az_rad, eq83_place(regulus(), typed, t).az_rad) << iso;
    // The fast path with the table agrees with eraAtco13 with the table.
    ErfaObserver fast(with_table);
    const HorizontalPlace f = fast.observe(regulus(), t);
    EXPECT_LT(eraSeps(f.az_rad, f.alt_rad, a.az_rad, a.alt_rad), 1e-9) << iso;
    // And the table moves the star as UT1 should: 15.04 dut1 cos(dec) arcsec of hour angle, give
    // or take the pole (|p| at most, as an arc on the sky).
    const HorizontalPlace zero = ErfaObserver::observe_direct(regulus(), Site{}, t);
    const double moved = eraSeps(a.az_rad, a.alt_rad, zero.az_rad, zero.alt_rad) / ERFA_DAS2R;
    const double by_ut1 = kArcsecPerUt1Second * std::abs(e->dut1_s) * std::cos(regulus().dec_rad);
    const double pole = std::hypot(e->xp_arcsec, e->yp_arcsec);
    EXPECT_NEAR(moved, by_ut1, pole + 0.01) << iso << ": dut1 " << e->dut1_s;
  }
}

// Issue 27's accuracy target: with the same EOP (the excerpt's), refraction and site, the observed
// place the ephemeris streams (ErfaObserver's fast path, as tracking::make_place builds it) agrees
// with SOFA/ERFA's eraAtco13, called here directly with the table's values, to 0.05" over a
// night: every catalogue star above 5 deg, every 10 min (plus a few s, off the second) for 12 h.
TEST(EopPlace, OverANightTheStreamedPlaceIsEraAtco13sWithTheSameTableAndRefraction) {
  Site site = excerpt_site();
  site.refraction = true;
  site.pressure_hpa = 780.0;  // a station's values, not the defaults
  site.temperature_c = 4.0;
  site.relative_humidity = 0.6;
  const Catalogue cat = Catalogue::load_default();
  ErfaObserver fast(site);
  const TimeNs t0 = utc("2023-03-01T18:00:00Z");
  double worst = 0;
  int n = 0;
  for (int k = 0; k <= 72; ++k) {
    const TimeNs t = t0 + k * 600 * kNsPerSecond + k * 7'919'000'000LL / 10;
    const auto e = site.eop->at(t);
    ASSERT_TRUE(e);
    const double days = static_cast<double>(t) / (86400.0 * 1e9);  // no leap second in this night
    const double jd1 = 2440587.5 + std::floor(days), jd2 = days - std::floor(days);
    for (const Star& s : cat.stars()) {
      double aob = 0, zob = 0, hob = 0, dob = 0, rob = 0, eo = 0;
      ASSERT_EQ(eraAtco13(s.ra_rad, s.dec_rad, s.pm_ra_rad_per_yr, s.pm_dec_rad_per_yr, s.parallax_arcsec, s.rv_km_s,
                          jd1, jd2, e->dut1_s, site.longitude_deg * ERFA_DD2R, site.latitude_deg * ERFA_DD2R,
                          site.height_m, e->xp_arcsec * ERFA_DAS2R, e->yp_arcsec * ERFA_DAS2R, site.pressure_hpa,
                          site.temperature_c, site.relative_humidity, site.wavelength_um, &aob, &zob, &hob, &dob, &rob,
                          &eo),
                0);
      const double alt = ERFA_DPI / 2 - zob;
      if (alt < 5 * ERFA_DD2R) continue;
      const HorizontalPlace f = fast.observe(s, t);
      worst = std::max(worst, eraSeps(f.az_rad, f.alt_rad, aob, alt) / ERFA_DAS2R);
      ++n;
    }
  }
  std::printf("over 12 h, %d places of catalogue stars above 5 deg (refraction at 780 hPa, 4 C, the excerpt's "
              "EOP): the streamed place within %.2e arcsec of eraAtco13\n",
              n, worst);
  EXPECT_GT(n, 2000);
  EXPECT_LT(worst, 0.05);
}

// ---------------------------------------------------------------------------------------------
// Outside the table

TEST(EopFallback, OutsideTheTableTheConstantsAreUsedAndOneWarningSaysHowStaleAndWhatItCosts) {
  Site s = excerpt_site();
  s.dut1_s = 0.1;
  s.polar_x_arcsec = 0.2;
  const auto obs = excerpt().last_observed();
  ASSERT_TRUE(obs);
  const EopRow& last = excerpt().rows().back();
  // 30 days past the last day: the constants, and a warning naming the days and the cost.
  const TimeNs t = start_of_day(last.mjd) + 30 * kNsPerDay;
  const EarthOrientation e = s.earth_orientation(t);
  EXPECT_EQ(e.dut1_s, 0.1);
  EXPECT_EQ(e.xp_arcsec, 0.2);
  EXPECT_EQ(e.yp_arcsec, 0.0);
  const auto f = eop_fallback(s, t - kNsPerDay, t);
  ASSERT_TRUE(f);
  const double days = last.mjd + 29 - obs->mjd;  // from t - 1 day, the first instant not covered
  const double s_t = ut1_prediction_sigma_s(days);
  EXPECT_NE(f->text.find(fmt::format("{:.1f} days after its last day", 29.0)), std::string::npos) << f->text;
  EXPECT_NE(f->text.find(fmt::format("{:.1f} days from an observation", days)), std::string::npos) << f->text;
  EXPECT_NE(f->text.find(fmt::format("uncertain by {:.4f} s of UT1 ({:.2f} arcsec)", s_t, s_t * kArcsecPerUt1Second)),
            std::string::npos)
      << f->text;
  const double d_ut1 = std::abs(0.1 - last.dut1_s);
  EXPECT_NE(f->text.find(fmt::format("by {:.4f} s of UT1 = {:.2f} arcsec", d_ut1, d_ut1 * kArcsecPerUt1Second)),
            std::string::npos)
      << f->text;
  std::printf("%s\n", f->text.c_str());
  // IERS's own figures at 10 and 40 days (Bulletin A prints 0.0014 s / 0.004" and 0.0040 s / 0.013").
  EXPECT_NEAR(ut1_prediction_sigma_s(10), 0.0014, 0.00005);
  EXPECT_NEAR(ut1_prediction_sigma_s(40), 0.0040, 0.00005);
  EXPECT_NEAR(pole_prediction_sigma_arcsec(10), 0.004, 0.0005);
  EXPECT_NEAR(pole_prediction_sigma_arcsec(40), 0.013, 0.0005);
  // Said once per edge of the table; another edge (before it, a gap) is said once too.
  EopWarnings w;
  EXPECT_TRUE(w.check(s, t, t + kNsPerDay));
  EXPECT_FALSE(w.check(s, t + 5 * kNsPerDay, t + 6 * kNsPerDay));
  const TimeNs before = start_of_day(excerpt().rows().front().mjd) - 3 * kNsPerDay;
  const auto b = w.check(s, before, before + kNsPerSecond);
  ASSERT_TRUE(b);
  EXPECT_NE(b->find("3.0 days before its first day"), std::string::npos) << *b;
  const auto gap = w.check(s, utc("2026-12-23T04:00:00Z"), utc("2026-12-23T05:00:00Z"));
  ASSERT_TRUE(gap);
  EXPECT_NE(gap->find("in its gap from 2026-06-10 to 2027-05-25"), std::string::npos) << *gap;
  // Inside the table: nothing to say, and no table at all: nothing either.
  EXPECT_FALSE(eop_fallback(s, utc("2023-03-02T04:00:00Z"), utc("2023-03-02T08:00:00Z")));
  EXPECT_FALSE(eop_fallback(Site{}, t, t));
  // A track that runs off the end of a run of days is caught at the first instant past it.
  const TimeNs run_end = utc("2023-03-16T00:00:00Z");
  const auto off = eop_fallback(s, run_end - 3600 * kNsPerSecond, run_end + 3600 * kNsPerSecond);
  ASSERT_TRUE(off);
  EXPECT_NE(off->text.find("does not cover 2023-03-16T00:00:00Z"), std::string::npos) << off->text;
  EXPECT_FALSE(eop_fallback(s, run_end - 3600 * kNsPerSecond, run_end));
}

// ERFA's UTC quasi Julian date divides a day by its length, 86401 s on a day that ends in a leap
// second; Unix time (TimeNs) has 86400 s in every day. On 2016-12-31 each instant must reach ERFA
// as the time it is (eraD2dtf reads it back), TAI must advance 86401 s over that day, and on every
// other day the date is util::utc_to_jd's, bit for bit.
TEST(ErfaUtc, OnALeapSecondDayTheTimeReachesErfaAsItIsAndEveryOtherDayIsUnchanged) {
  const auto hms = [](const JulianDate2& u) {
    int ymdf[4] = {0, 0, 0, 0};
    int ihmsf[4] = {0, 0, 0, 0};
    EXPECT_EQ(eraD2dtf("UTC", 6, u.jd1, u.jd2, &ymdf[0], &ymdf[1], &ymdf[2], ihmsf), 0);
    return fmt::format("{:04d}-{:02d}-{:02d} {:02d}:{:02d}:{:02d}.{:06d}", ymdf[0], ymdf[1], ymdf[2], ihmsf[0],
                       ihmsf[1], ihmsf[2], ihmsf[3]);
  };
  for (const char* when : {"2016-12-31T23:59:59Z", "2016-12-31T12:00:00Z", "2016-12-31T06:30:15Z"}) {
    const TimeNs t = parse_utc_iso8601(when);
    std::string expect(when);
    expect = expect.substr(0, 10) + " " + expect.substr(11, 8) + ".000000";
    EXPECT_EQ(hms(detail::erfa_utc(t)), expect) << when;
  }
  // Unix days divided by 86400 s read 23:59:59 as nearly a second later on that day.
  EXPECT_EQ(hms(utc_to_jd(parse_utc_iso8601("2016-12-31T23:59:59Z"))), "2016-12-31 23:59:59.999988");
  const auto tai_s = [](TimeNs t) {
    const JulianDate2 u = detail::erfa_utc(t);
    double a = 0, b = 0;
    EXPECT_EQ(eraUtctai(u.jd1, u.jd2, &a, &b), 0);
    return ((a - 2457000.0) + b) * 86400.0;
  };
  EXPECT_NEAR(tai_s(parse_utc_iso8601("2017-01-01T00:00:00Z")) - tai_s(parse_utc_iso8601("2016-12-31T00:00:00Z")),
              86401.0, 1e-5);
  EXPECT_NEAR(tai_s(parse_utc_iso8601("2016-12-31T23:59:59Z")) - tai_s(parse_utc_iso8601("2016-12-31T00:00:00Z")),
              86399.0, 1e-5);
  for (const char* when : {"2016-12-30T23:59:59Z", "2017-01-01T00:00:00Z", "2023-03-02T04:00:00.123Z", "2026-12-24T01:00:00Z"}) {
    const TimeNs t = parse_utc_iso8601(when);
    const JulianDate2 a = detail::erfa_utc(t), b = utc_to_jd(t);
    EXPECT_EQ(a.jd1, b.jd1) << when;
    EXPECT_EQ(a.jd2, b.jd2) << when;
  }
}

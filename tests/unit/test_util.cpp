// common/util: UTC parsing and formatting against libc's timegm and an independent civil-date
// algorithm, the two-part Julian Date, and the validating configuration reader and logging setup.
#include <gtest/gtest.h>

#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "service/recovery.hpp"
#include "util/config.hpp"
#include "util/log.hpp"
#include "util/time.hpp"

using namespace lmt;

namespace {

constexpr TimeNs kNsPerDay = 86400 * kNsPerSecond;

// Days from 1970-01-01 of a proleptic Gregorian date (H. Hinnant's days_from_civil, written out
// independently of the library's use of std::chrono).
std::int64_t days_from_civil(std::int64_t y, unsigned m, unsigned d) {
  y -= m <= 2;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const unsigned yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

bool leap(int y) { return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0; }
int days_in_month(int y, int m) {
  static const int n[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  return m == 2 && leap(y) ? 29 : n[m - 1];
}

std::int64_t floor_div(std::int64_t a, std::int64_t b) { return a / b - ((a % b != 0) && ((a < 0) != (b < 0))); }

std::string config_error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string time_error_of(const std::string& text) {
  try {
    (void)parse_utc_iso8601(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// f() throws a ConfigError whose message contains `part`.
::testing::AssertionResult ConfigErrorContains(const std::function<void()>& f, const std::string& part) {
  const std::string msg = config_error_of(f);
  if (msg.empty()) return ::testing::AssertionFailure() << "no ConfigError thrown (wanted one naming '" << part << "')";
  if (!contains(msg, part)) return ::testing::AssertionFailure() << "message '" << msg << "' lacks '" << part << "'";
  return ::testing::AssertionSuccess();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// parse_utc_iso8601 / format_utc_iso8601

TEST(UtcTime, KnownInstants) {
  EXPECT_EQ(parse_utc_iso8601("1970-01-01T00:00:00Z"), 0);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00Z"), 1677729600 * kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("2000-01-01T12:00:00Z"), 946728000 * kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("2024-02-29T23:59:59Z"), 1709251199 * kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("2000-02-29T00:00:00Z"), 951782400 * kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("1969-12-31T23:59:59Z"), -kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("1900-03-01T00:00:00Z"), -2203891200 * kNsPerSecond);
  EXPECT_EQ(parse_utc_iso8601("2262-04-11T23:47:16.854775807Z"), std::numeric_limits<TimeNs>::max());

  EXPECT_EQ(format_utc_iso8601(0), "1970-01-01T00:00:00.000Z");
  EXPECT_EQ(format_utc_iso8601(1677729600 * kNsPerSecond, 0), "2023-03-02T04:00:00Z");
  EXPECT_EQ(format_utc_iso8601(-1, 9), "1969-12-31T23:59:59.999999999Z");
  EXPECT_EQ(format_utc_iso8601(-1, 3), "1969-12-31T23:59:59.999Z");
  EXPECT_EQ(format_utc_iso8601(-kNsPerDay, 0), "1969-12-31T00:00:00Z");
  EXPECT_EQ(format_utc_iso8601(1500000000, 1), "1970-01-01T00:00:01.5Z");
  EXPECT_EQ(format_utc_iso8601(std::numeric_limits<TimeNs>::max(), 9), "2262-04-11T23:47:16.854775807Z");
  EXPECT_EQ(format_utc_iso8601(std::numeric_limits<TimeNs>::min(), 9), "1677-09-21T00:12:43.145224192Z");
}

TEST(UtcTime, FractionalSeconds) {
  const TimeNs base = 1677729600 * kNsPerSecond;
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.5Z"), base + 500000000);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.05Z"), base + 50000000);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.123Z"), base + 123000000);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.123456789Z"), base + 123456789);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.000000001Z"), base + 1);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.999999999Z"), base + 999999999);
  EXPECT_EQ(parse_utc_iso8601("2023-03-02T04:00:00.000Z"), base);
  EXPECT_EQ(parse_utc_iso8601("1969-12-31T23:59:59.25Z"), -750000000);
}

TEST(UtcTime, RandomCalendarFieldsAgreeWithTimegmAndCivilDays) {
  std::mt19937_64 rng(20230302);
  std::uniform_int_distribution<int> year(1678, 2261), month(1, 12), hour(0, 23), minsec(0, 59), ndig(0, 9);
  std::uniform_int_distribution<long> frac(0, 999999999);
  for (int i = 0; i < 20000; ++i) {
    const int y = year(rng), mo = month(rng);
    const int d = std::uniform_int_distribution<int>(1, days_in_month(y, mo))(rng);
    const int h = hour(rng), mi = minsec(rng), s = minsec(rng);
    const int digits = ndig(rng);
    long f = frac(rng);
    for (int k = digits; k < 9; ++k) f /= 10;  // `digits` significant digits
    char text[64];
    int n = std::snprintf(text, sizeof text, "%04d-%02d-%02dT%02d:%02d:%02d", y, mo, d, h, mi, s);
    if (digits > 0) n += std::snprintf(text + n, sizeof text - n, ".%0*ld", digits, f);
    std::snprintf(text + n, sizeof text - n, "Z");
    SCOPED_TRACE(text);

    long frac_ns = f;
    for (int k = digits; k < 9; ++k) frac_ns *= 10;
    const std::int64_t secs = days_from_civil(y, mo, d) * 86400 + h * 3600 + mi * 60 + s;
    std::tm tm{};
    tm.tm_year = y - 1900;
    tm.tm_mon = mo - 1;
    tm.tm_mday = d;
    tm.tm_hour = h;
    tm.tm_min = mi;
    tm.tm_sec = s;
    ASSERT_EQ(static_cast<std::int64_t>(timegm(&tm)), secs);

    const TimeNs t = parse_utc_iso8601(text);
    ASSERT_EQ(t, secs * kNsPerSecond + frac_ns);
    ASSERT_EQ(format_utc_iso8601(t, digits), text) << "format does not reproduce the parsed text";
  }
}

TEST(UtcTime, FormatParseRoundTripAtEveryPrecision) {
  // parse(format(t, d)) is t truncated (towards the past) to 10^(9-d) ns, for all d; d = 9 is
  // exact. Instants spread over the whole int64 range, plus ones within a second of midnight.
  std::mt19937_64 rng(77);
  std::uniform_int_distribution<TimeNs> any(std::numeric_limits<TimeNs>::min(), std::numeric_limits<TimeNs>::max());
  std::uniform_int_distribution<TimeNs> day(-40000, 40000), near(-kNsPerSecond, kNsPerSecond);
  for (int i = 0; i < 20000; ++i) {
    const TimeNs t = (i % 2) ? any(rng) : day(rng) * kNsPerDay + near(rng);
    if (t < std::numeric_limits<TimeNs>::min() + kNsPerSecond) continue;  // truncation below the minimum
    TimeNs unit = 1;
    for (int dec = 9; dec >= 0; --dec) {
      const std::string s = format_utc_iso8601(t, dec);
      ASSERT_EQ(s.size(), 20u + (dec > 0 ? dec + 1 : 0)) << s;
      ASSERT_EQ(s.back(), 'Z');
      ASSERT_EQ(parse_utc_iso8601(s), floor_div(t, unit) * unit) << s << " from " << t;
      unit *= 10;
    }
  }
}

TEST(UtcTime, FormatRejectsBadDecimals) {
  EXPECT_THROW((void)format_utc_iso8601(0, -1), std::invalid_argument);
  EXPECT_THROW((void)format_utc_iso8601(0, 10), std::invalid_argument);
}

TEST(UtcTime, RejectsMalformedInputNamingIt) {
  const char* bad[] = {
      "2023-03-02T04:00:00",             // missing Z
      "2023-13-02T04:00:00Z",            // month 13
      "2023-00-02T04:00:00Z",            // month 0
      "2023-02-30T04:00:00Z",            // Feb 30
      "2023-02-29T04:00:00Z",            // not a leap year
      "1900-02-29T04:00:00Z",            // century, not a leap year
      "2023-04-31T04:00:00Z",            // April has 30 days
      "2023-03-00T04:00:00Z",            // day 0
      "2023-03-02T25:00:00Z",            // hour 25
      "2023-03-02T24:00:00Z",            // hour 24
      "2023-03-02T04:60:00Z",            // minute 60
      "2023-03-02T04:00:60Z",            // leap second (not representable on this time axis)
      "2023-03-02T04:00:00Zx",           // trailing characters
      "2023-03-02T04:00:00Z ",           // trailing space
      "",                                // empty
      "2023-03-02T04:00:00.1234567890Z",  // 10 fractional digits
      "2023-03-02T04:00:00.Z",           // '.' without digits
      "2023-03-02T04:00:00z",            // lower-case z
      "2023-03-02 04:00:00Z",            // space for T
      "2023-3-02T04:00:00Z",             // one-digit month
      "2023-03-02T04:00Z",               // no seconds
      "2023-03-02",                      // a date only
      "+2023-03-02T04:00:00Z",           // sign
      "2023-03-02T04:00:00+00:00",       // offset instead of Z
      "2023-03-02T04:00:00.5.5Z",        // two fractions
      "2023-03-02T0a:00:00Z",            // letter
  };
  for (const char* text : bad) {
    SCOPED_TRACE(text);
    const std::string msg = time_error_of(text);
    EXPECT_NE(msg, "") << "accepted";
    EXPECT_TRUE(contains(msg, std::string("'") + text + "'")) << "message does not quote the input: " << msg;
  }
}

// ---------------------------------------------------------------------------------------------
// utc_to_jd, seconds_to_ns

TEST(UtcToJd, KnownValues) {
  const JulianDate2 epoch = utc_to_jd(0);
  EXPECT_EQ(epoch.jd1, 2440587.5);
  EXPECT_EQ(epoch.jd2, 0.0);
  const JulianDate2 j2000 = utc_to_jd(parse_utc_iso8601("2000-01-01T12:00:00Z"));
  EXPECT_EQ(j2000.jd1, 2451544.5);
  EXPECT_EQ(j2000.jd2, 0.5);
  const JulianDate2 before = utc_to_jd(-1);
  EXPECT_EQ(before.jd1, 2440586.5);
  EXPECT_LT(before.jd2, 1.0);
  EXPECT_NEAR(before.jd2, 1.0, 1e-13);
}

TEST(UtcToJd, SplitIsAMidnightPlusAFractionThatLosesNothing) {
  std::mt19937_64 rng(1);
  std::uniform_int_distribution<TimeNs> any(std::numeric_limits<TimeNs>::min(), std::numeric_limits<TimeNs>::max());
  std::uniform_int_distribution<TimeNs> day(-40000, 40000), offs(0, kNsPerDay - 1);
  for (int i = 0; i < 50000; ++i) {
    TimeNs t = (i % 2) ? any(rng) : day(rng) * kNsPerDay + offs(rng);
    if (i % 1000 == 0) t = day(rng) * kNsPerDay;                 // exactly midnight
    if (i % 1000 == 1) t = day(rng) * kNsPerDay + kNsPerDay - 1;  // 1 ns before midnight
    const JulianDate2 jd = utc_to_jd(t);
    ASSERT_EQ(jd.jd1 - std::floor(jd.jd1), 0.5) << t;
    ASSERT_GE(jd.jd2, 0.0) << t;
    ASSERT_LT(jd.jd2, 1.0) << t;
    // jd1 is the UTC midnight at or before t, exactly.
    const TimeNs days = floor_div(t, kNsPerDay);
    ASSERT_EQ(jd.jd1, 2440587.5 + static_cast<double>(days)) << t;
    // jd2 is the fraction of the day to within one rounding (<= 1.1e-16 d = 10 ns), so
    // jd1 + jd2 = 2440587.5 + unix_s / 86400 far better than 1e-12 d.
    const TimeNs rem = t - days * kNsPerDay;
    const long double frac = static_cast<long double>(rem) / static_cast<long double>(kNsPerDay);
    ASSERT_LE(std::abs(static_cast<double>(jd.jd2 - frac)), 1.2e-16) << t;
    const long double sum = static_cast<long double>(jd.jd1) + jd.jd2;
    const long double ref = 2440587.5L + static_cast<long double>(t) / 86400.0e9L;
    ASSERT_LT(std::abs(static_cast<double>(sum - ref)), 1e-12) << t;
  }
}

TEST(SecondsToNs, RoundsToTheNearestNanosecond) {
  EXPECT_EQ(seconds_to_ns(0.0), 0);
  EXPECT_EQ(seconds_to_ns(1.5), 1500000000);
  EXPECT_EQ(seconds_to_ns(0.001), 1000000);
  EXPECT_EQ(seconds_to_ns(0.1), 100000000);
  EXPECT_EQ(seconds_to_ns(-2.25), -2250000000);
  EXPECT_EQ(seconds_to_ns(1.4e-9), 1);
  EXPECT_EQ(seconds_to_ns(1.6e-9), 2);
  EXPECT_EQ(seconds_to_ns(-1.6e-9), -2);
  EXPECT_EQ(seconds_to_ns(86400.0 * 365.25 * 100), 3155760000 * kNsPerSecond);
  // Property: n ns written as seconds comes back as n, up to 10^6 s.
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<TimeNs> n(-1'000'000 * kNsPerSecond, 1'000'000 * kNsPerSecond);
  for (int i = 0; i < 100000; ++i) {
    const TimeNs v = n(rng);
    ASSERT_EQ(seconds_to_ns(static_cast<double>(v) / 1e9), v);
  }
}

// ---------------------------------------------------------------------------------------------
// Range

TEST(Range, DescribeAndContains) {
  EXPECT_EQ(Range::closed(-1, 2.5).describe(), "[-1, 2.5] (finite)");
  EXPECT_EQ(Range::positive().describe(), "(0, inf) (finite)");
  EXPECT_EQ(Range::non_negative().describe(), "[0, inf) (finite)");
  EXPECT_EQ((Range{0.0, 0.1, true, false}).describe(), "(0, 0.1] (finite)");
  EXPECT_EQ((Range{0.0, 1.0, false, true}).describe(), "[0, 1) (finite)");

  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(Range::closed(0, 1).contains(0));
  EXPECT_TRUE(Range::closed(0, 1).contains(1));
  EXPECT_FALSE(Range::positive().contains(0));
  EXPECT_TRUE(Range::positive().contains(5e-324));
  EXPECT_FALSE((Range{0.0, 1.0, false, true}).contains(1.0));
  EXPECT_TRUE((Range{0.0, 1.0, false, true}).contains(std::nextafter(1.0, 0.0)));
  for (const Range& r : {Range::any(), Range::positive(), Range::non_negative()}) {
    EXPECT_FALSE(r.contains(inf));
    EXPECT_FALSE(r.contains(-inf));
    EXPECT_FALSE(r.contains(nan));
  }
  EXPECT_TRUE(Range::any().contains(-1e308));
  // Property: contains() agrees with the interval's definition.
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> v(-3, 3);
  for (int i = 0; i < 10000; ++i) {
    double lo = v(rng), hi = v(rng);
    if (lo > hi) std::swap(lo, hi);
    const bool lo_open = i & 1, hi_open = i & 2;
    const Range r{lo, hi, lo_open, hi_open};
    const double x = (i % 7 == 0) ? lo : (i % 7 == 1) ? hi : v(rng);
    const bool in = (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
    ASSERT_EQ(r.contains(x), in) << r.describe() << " " << x;
  }
}

// ---------------------------------------------------------------------------------------------
// ObjectReader

namespace {
const Json kDoc = Json::parse(R"({
  "_doc": "comment",
  "x": 1.5, "n": 7, "big": 12345678901, "flag": true, "name": "erfa", "s": "hello",
  "v": [1, 2, 3], "mixed": [1, "two", 3], "empty": [], "obj": {"a": 1, "b": {"c": -2}},
  "null": null, "neg": -3
})");
}

TEST(ObjectReader, NumberAccessors) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_EQ(r.number("x", Range::any()), 1.5);
  EXPECT_EQ(r.number("n", Range::closed(7, 7)), 7.0);
  EXPECT_EQ(r.number_or("x", Range::any(), 9), 1.5);
  EXPECT_EQ(r.number_or("absent", Range::positive(), -4), -4) << "the fallback is not range-checked";
  EXPECT_TRUE(ConfigErrorContains([&] { r.number("s", Range::any()); }, "ctx.s: expected a number, got string"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.number("flag", Range::any()); }, "ctx.flag: expected a number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.number("null", Range::any()); }, "ctx.null: expected a number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.number("v", Range::any()); }, "ctx.v: expected a number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.number("absent", Range::any()); },
                       "ctx.absent: required field is missing"));
  const std::string range_msg = config_error_of([&] { r.number("x", Range::closed(0, 1)); });
  EXPECT_TRUE(contains(range_msg, "ctx.x: 1.5 is outside the allowed range [0, 1] (finite)")) << range_msg;
  EXPECT_TRUE(ConfigErrorContains([&] { r.number_or("x", Range::closed(2, 3), 2.5); }, "ctx.x"))
      << "present but invalid must not fall back";
}

TEST(ObjectReader, NumbersAccessors) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_EQ(r.numbers("v", 3, Range::any()), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(r.numbers("empty", 0, Range::any()), std::vector<double>{});
  EXPECT_EQ(r.numbers_or("absent", 2, Range::any(), {4, 5}), (std::vector<double>{4, 5}));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("v", 2, Range::any()); },
                       "ctx.v: expected an array of 2 numbers"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("v", 4, Range::any()); },
                       "ctx.v: expected an array of 4 numbers"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("x", 1, Range::any()); }, "ctx.x: expected an array of 1"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("mixed", 3, Range::any()); },
                       "ctx.mixed[1]: expected a number, got string"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("v", 3, Range::closed(0, 2.5)); },
                       "ctx.v[2]: 3 is outside the allowed range [0, 2.5]"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers("absent", 3, Range::any()); },
                       "ctx.absent: required field is missing"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.numbers_or("v", 2, Range::any(), {0, 0}); }, "ctx.v"));
}

TEST(ObjectReader, IntegerAccessors) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_EQ(r.integer("n", 0, 10), 7);
  EXPECT_EQ(r.integer("big", 0, INT64_MAX), 12345678901);
  EXPECT_EQ(r.integer("neg", -5, 5), -3);
  EXPECT_EQ(r.integer_or("absent", 0, 1, 99), 99);
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer("x", 0, 10); }, "ctx.x: expected an integer, got number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer("s", 0, 10); }, "ctx.s: expected an integer, got string"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer("n", 8, 10); }, "ctx.n: 7 is outside the allowed range [8, 10]"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer("big", 0, INT32_MAX); }, "ctx.big"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer("absent", 0, 10); }, "ctx.absent: required field is missing"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.integer_or("n", 0, 1, 0); }, "ctx.n"));
}

TEST(ObjectReader, IntegerRejectsUnsignedValuesBeyondInt64) {
  // 2^64 - 1 and 2^63 are valid JSON integers (nlohmann stores them unsigned). They are not in
  // [-10, 10] and not in [0, INT64_MAX]; they must not wrap to -1 / INT64_MIN.
  const Json j = Json::parse(R"({"u64max": 18446744073709551615, "two63": 9223372036854775808})");
  const ObjectReader r(j, "ctx");
  const std::string a = config_error_of([&] { (void)r.integer("u64max", -10, 10); });
  EXPECT_TRUE(contains(a, "ctx.u64max")) << "accepted 18446744073709551615 in [-10, 10]; message: '" << a << "'";
  const std::string b = config_error_of([&] { (void)r.integer("two63", INT64_MIN, INT64_MAX); });
  EXPECT_TRUE(contains(b, "ctx.two63")) << "accepted 9223372036854775808 in the int64 range; message: '" << b << "'";
  const std::string c = config_error_of([&] { (void)r.integer("u64max", 0, INT64_MAX); });
  EXPECT_TRUE(contains(c, "ctx.u64max")) << c;
}

TEST(ObjectReader, BooleanAndStringAccessors) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_TRUE(r.boolean_or("flag", false));
  EXPECT_FALSE(r.boolean_or("absent", false));
  EXPECT_TRUE(r.boolean_or("absent", true));
  EXPECT_TRUE(ConfigErrorContains([&] { r.boolean_or("n", false); }, "ctx.n: expected true or false, got number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.boolean_or("s", false); }, "ctx.s: expected true or false"));
  EXPECT_EQ(r.string("s"), "hello");
  EXPECT_EQ(r.string_or("absent", "dflt"), "dflt");
  EXPECT_EQ(r.string_or("s", "dflt"), "hello");
  EXPECT_TRUE(ConfigErrorContains([&] { r.string("n"); }, "ctx.n: expected a string, got number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.string("absent"); }, "ctx.absent: required field is missing"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.string_or("x", ""); }, "ctx.x: expected a string"));
}

TEST(ObjectReader, OneOfListsTheAllowedValues) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_EQ(r.one_of("name", {"analytic", "erfa"}), "erfa");
  EXPECT_EQ(r.one_of_or("absent", {"a", "b"}, "b"), "b");
  const std::string msg = config_error_of([&] { r.one_of("s", {"analytic", "erfa", "table"}); });
  EXPECT_TRUE(contains(msg, "ctx.s: 'hello' is not one of: analytic, erfa, table")) << msg;
  EXPECT_TRUE(ConfigErrorContains([&] { r.one_of_or("s", {"a"}, "a"); }, "ctx.s: 'hello' is not one of: a"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.one_of("n", {"a"}); }, "ctx.n: expected a string"));
  // Matching is exact: no case folding, no prefixes.
  EXPECT_NE(config_error_of([&] { r.one_of("name", {"ERFA", "erf"}); }), "");
}

TEST(ObjectReader, ObjectsChildrenAndRaw) {
  const ObjectReader r(kDoc, "ctx");
  EXPECT_EQ(r.object("obj")["a"], 1);
  const ObjectReader c = r.child("obj");
  EXPECT_EQ(c.context(), "ctx.obj");
  EXPECT_EQ(c.field("a"), "ctx.obj.a");
  const ObjectReader g = c.child("b");
  EXPECT_TRUE(ConfigErrorContains([&] { g.number("c", Range::non_negative()); },
                       "ctx.obj.b.c: -2 is outside the allowed range [0, inf)"));
  EXPECT_TRUE(ConfigErrorContains([&] { g.number("zz", Range::any()); }, "ctx.obj.b.zz: required field is missing"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.object("v"); }, "ctx.v: expected an object, got array"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.child("x"); }, "ctx.x: expected an object, got number"));
  EXPECT_TRUE(ConfigErrorContains([&] { r.child("absent"); }, "ctx.absent: required field is missing"));
  EXPECT_TRUE(r.raw("null").is_null());
  EXPECT_TRUE(ConfigErrorContains([&] { r.raw("absent"); }, "ctx.absent: required field is missing"));
  EXPECT_TRUE(r.has("null"));
  EXPECT_FALSE(r.has("absent"));
  const Json array = Json::array(), three = Json(3);
  EXPECT_TRUE(ConfigErrorContains([&] { ObjectReader bad(array, "top"); }, "top: expected a JSON object, got array"));
  EXPECT_TRUE(ConfigErrorContains([&] { ObjectReader bad(three, "top"); }, "top: expected a JSON object"));
}

TEST(ObjectReader, FinishListsEveryUnreadKeyButIgnoresComments) {
  const Json j = Json::parse(R"({"_doc": "x", "_": 1, "a": 1, "b": 2, "typo": 3, "doc_": 4})");
  {
    const ObjectReader r(j, "cfg");
    r.number("a", Range::any());
    const std::string msg = config_error_of([&] { r.finish(); });
    EXPECT_TRUE(contains(msg, "cfg: unknown field(s): ")) << msg;
    for (const char* k : {"b", "typo", "doc_"}) EXPECT_TRUE(contains(msg, k)) << msg;
    EXPECT_FALSE(contains(msg, "_doc")) << msg;
    EXPECT_FALSE(contains(msg, " a")) << msg;
  }
  {
    const ObjectReader r(j, "cfg");
    for (const char* k : {"a", "b", "typo", "doc_"}) r.number(k, Range::any());
    EXPECT_NO_THROW(r.finish());
  }
  {
    // has() alone does not count as reading; a defaulted read of an absent key is fine.
    const Json k = Json::parse(R"({"a": 1})");
    const ObjectReader r(k, "cfg");
    EXPECT_TRUE(r.has("a"));
    EXPECT_EQ(r.number_or("absent", Range::any(), 2), 2);
    EXPECT_TRUE(ConfigErrorContains([&] { r.finish(); }, "cfg: unknown field(s): a"));
  }
  {
    const Json empty = Json::object();  // ObjectReader keeps a reference: no temporaries
    const ObjectReader r(empty, "cfg");
    EXPECT_NO_THROW(r.finish());
  }
}

// ---------------------------------------------------------------------------------------------
// load_json_file, parse_json_text, default_deploy_dir

TEST(JsonFiles, LoadAndParseErrorsNameTheSource) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "lmt_test_util";
  std::filesystem::create_directories(dir);
  const auto good = dir / "good.json", bad = dir / "bad.json", commented = dir / "commented.json";
  std::ofstream(good) << R"({"a": [1, 2], "b": {"c": "d"}})";
  std::ofstream(bad) << R"({"a": [1, 2,]})";
  std::ofstream(commented) << "{\"a\": 1 // no comments in config files\n}";
  const Json j = load_json_file(good);
  EXPECT_EQ(j["a"][1], 2);
  EXPECT_EQ(j["b"]["c"], "d");
  const std::string missing = config_error_of([&] { load_json_file(dir / "nope.json"); });
  EXPECT_TRUE(contains(missing, "cannot open config file")) << missing;
  EXPECT_TRUE(contains(missing, (dir / "nope.json").string())) << missing;
  const std::string syntax = config_error_of([&] { load_json_file(bad); });
  EXPECT_TRUE(contains(syntax, bad.string()) && contains(syntax, "is not valid JSON")) << syntax;
  EXPECT_TRUE(ConfigErrorContains([&] { load_json_file(commented); }, "is not valid JSON"));

  EXPECT_EQ(parse_json_text(R"({"kp": [1.5, 2]})", "gains")["kp"][0], 1.5);
  const std::string t = config_error_of([] { parse_json_text("{kp: 1}", "operator gains"); });
  EXPECT_EQ(t.rfind("operator gains is not valid JSON", 0), 0u) << t;
  EXPECT_NE(config_error_of([] { parse_json_text("", "empty"); }), "");
  // A number beyond a double is nlohmann's out_of_range, not a parse_error (found by fuzz_inputs).
  const std::string big = config_error_of([] { parse_json_text(R"({"v_max_deg_s": 1e999})", "telescope.json"); });
  EXPECT_EQ(big.rfind("telescope.json is not valid JSON", 0), 0u) << big;
  std::ofstream(dir / "big.json") << R"({"x": -1e400})";
  EXPECT_NE(config_error_of([&] { load_json_file(dir / "big.json"); }).find("big.json"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(JsonFiles, DefaultDeployDirHonoursTheEnvironment) {
  const char* old = std::getenv("LMT_DEPLOY_DIR");
  const std::string saved = old ? old : "";
  ::setenv("LMT_DEPLOY_DIR", "/tmp/some/where", 1);
  EXPECT_EQ(default_deploy_dir(), std::filesystem::path("/tmp/some/where"));
  ::setenv("LMT_DEPLOY_DIR", "", 1);
  EXPECT_EQ(default_deploy_dir(), std::filesystem::path(LMT_DEPLOY_DIR)) << "empty means unset";
  ::unsetenv("LMT_DEPLOY_DIR");
  EXPECT_EQ(default_deploy_dir(), std::filesystem::path(LMT_DEPLOY_DIR));
  if (old) ::setenv("LMT_DEPLOY_DIR", saved.c_str(), 1);
}

// ---------------------------------------------------------------------------------------------
// setup_logging

TEST(Logging, RejectsAnUnknownLevelNamingTheOption) {
  const std::string msg = config_error_of([] { setup_logging("test_util_rejected", "verbose"); });
  EXPECT_TRUE(contains(msg, "--log-level")) << msg;
  EXPECT_TRUE(contains(msg, "'verbose'")) << msg;
  for (const char* bad : {"", "INFO", "Warn", "offf", "2"}) {
    SCOPED_TRACE(bad);
    EXPECT_TRUE(ConfigErrorContains([&] { setup_logging(std::string("test_util_bad_") + bad, bad); },
                         "--log-level"));
  }
  // A rejected call must not have registered its logger: the same name is usable afterwards.
  EXPECT_EQ(spdlog::get("test_util_rejected"), nullptr);
  EXPECT_NO_THROW(setup_logging("test_util_rejected", "error"));
  EXPECT_EQ(spdlog::default_logger()->level(), spdlog::level::err);
}

TEST(Logging, AcceptsEveryDocumentedLevelAndSetsTheDefaultLogger) {
  const std::pair<const char*, spdlog::level::level_enum> levels[] = {
      {"trace", spdlog::level::trace}, {"debug", spdlog::level::debug}, {"info", spdlog::level::info},
      {"warn", spdlog::level::warn},   {"error", spdlog::level::err},   {"critical", spdlog::level::critical},
      {"off", spdlog::level::off}};
  for (const auto& [name, level] : levels) {
    SCOPED_TRACE(name);
    const std::string program = std::string("test_util_") + name;
    ASSERT_NO_THROW(setup_logging(program, name));
    EXPECT_EQ(spdlog::default_logger()->name(), program);
    EXPECT_EQ(spdlog::default_logger()->level(), level);
  }
}

// ---------------------------------------------------------------------------------------------
// The ends of the TimeNs range. Last in the file: under -fsanitize=undefined with
// -fno-sanitize-recover, an overflow inside parse_utc_iso8601 aborts the binary.

TEST(UtcTimeRangeEnds, ParsesTheFirstRepresentableInstant) {
  // INT64_MIN ns is 1677-09-21T00:12:43.145224192Z; the whole seconds alone (-9223372037 s) do
  // not fit in int64 ns, so the fraction must be added before scaling, not after.
  EXPECT_EQ(parse_utc_iso8601("1677-09-21T00:12:43.145224192Z"), std::numeric_limits<TimeNs>::min());
  EXPECT_EQ(parse_utc_iso8601("1677-09-21T00:12:43.999999999Z"), std::numeric_limits<TimeNs>::min() + 854775807);
}

TEST(UtcTimeRangeEnds, RejectsInstantsOutsideTheRepresentableRange) {
  // TimeNs covers 1677-09-21 .. 2262-04-11. A well-formed instant outside that range cannot be
  // represented and must be rejected, not wrapped around (or overflow, which is undefined).
  for (const char* text : {"2262-04-11T23:47:16.854775808Z", "2263-01-01T00:00:00Z", "2300-01-01T00:00:00Z",
                           "9999-12-31T23:59:59Z", "1677-09-21T00:12:43.145224191Z", "1600-01-01T00:00:00Z",
                           "0000-01-01T00:00:00Z"}) {
    SCOPED_TRACE(text);
    EXPECT_NE(time_error_of(text), "") << "accepted; parsed to " << format_utc_iso8601(parse_utc_iso8601(text), 9);
  }
}

TEST(Config, SaveJsonFileAtomicallyReplacesTheFileWholeOrSaysWhy) {
  const auto dir = std::filesystem::temp_directory_path() / ("lmt-save-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto f = dir / "state.json";
  EXPECT_EQ(save_json_file_atomically(f, Json{{"a", 1}}), "");
  EXPECT_EQ(load_json_file(f)["a"], 1);
  EXPECT_EQ(save_json_file_atomically(f, Json{{"a", 2}}), "");
  EXPECT_EQ(load_json_file(f)["a"], 2);
  EXPECT_FALSE(std::filesystem::exists(dir / "state.json.tmp"));
  const std::string err = save_json_file_atomically(dir / "missing" / "state.json", Json{{"a", 3}});
  EXPECT_NE(err.find("cannot write"), std::string::npos) << err;
  EXPECT_EQ(load_json_file(f)["a"], 2);  // nothing changed
  std::filesystem::remove_all(dir);
}

TEST(RecoveryBudget, AllowsCountRecoveriesPerWindowThenNoneUntilTheOldestLeavesIt) {
  service::RecoveryBudget b(2, 0.05);
  EXPECT_TRUE(b.take());
  EXPECT_TRUE(b.take());
  EXPECT_FALSE(b.take());
  EXPECT_EQ(b.used(), 2u);  // a refused take takes nothing
  std::this_thread::sleep_for(std::chrono::milliseconds(120));
  EXPECT_TRUE(b.take());
  EXPECT_EQ(b.used(), 1u);
}

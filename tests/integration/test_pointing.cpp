// Safe pointing with real daemons (DDS domains 140-149, one per test): lmt-ephemeris refuses a
// track through the zenith keyhole (saying when and what would work), a track while the mount is
// parked or its emergency stop latched, a track no cable-wrap turn can follow; it publishes the
// reference in the chosen turn, and a track without duration_s ends where the star sets.
// Stars are placed relative to the plant's clock (lmt-plant --start) with the astro library.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <numbers>
#include <regex>
#include <thread>

#include <Eigen/LU>
#include <erfa.h>
#include <spdlog/fmt/fmt.h>

#include "harness.hpp"
#include "astro/keyhole.hpp"
#include "astro/observer.hpp"
#include "bus/bus.hpp"
#include "sim/simulation.hpp"
#include "util/clock.hpp"

using namespace lmt;
using lmt::testing::Stack;
namespace fs = std::filesystem;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
const char* const kStart = "2024-03-20T05:50:00Z";  // the plant's clock starts here in every test

TimeNs plant_start() { return parse_utc_iso8601(kStart); }
TimeNs after_start(double s) { return plant_start() + seconds_to_ns(s); }
double secs(TimeNs a, TimeNs b) { return static_cast<double>(a - b) * 1e-9; }

const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

Eigen::Vector3d nev(const astro::HorizontalPlace& p) {  // north, east, up
  return {std::cos(p.alt_rad) * std::cos(p.az_rad), std::cos(p.alt_rad) * std::sin(p.az_rad), std::sin(p.alt_rad)};
}

/// A target given as the text lmtctl receives, and the Star the ephemeris makes of that text.
struct Target {
  std::string ra, dec;
  astro::Star star;
};
Target target(double ra_rad, double dec_rad) {
  Target t{fmt::format("{:.9f}", eraAnp(ra_rad) / kDeg), fmt::format("{:.9f}", dec_rad / kDeg), {}};
  t.star = astro::star_from_radec(std::stod(t.ra), std::stod(t.dec), "target");
  return t;
}

/// Local apparent sidereal time at T (the RA on the meridian).
double last_rad(TimeNs T) {
  const JulianDate2 utc = utc_to_jd(T);
  double u1 = 0, u2 = 0, a1 = 0, a2 = 0, t1 = 0, t2 = 0;
  eraUtcut1(utc.jd1, utc.jd2, 0, &u1, &u2);
  eraUtctai(utc.jd1, utc.jd2, &a1, &a2);
  eraTaitt(a1, a2, &t1, &t2);
  return eraAnp(eraGst06a(u1, u2, t1, t2) + env().site.longitude_deg * kDeg);
}

/// On the meridian at T, `zd_north_deg` north of the zenith (negative: south), in the
/// ephemeris's own place model (ERFA, site.json): Newton's method on (RA, Dec) from
/// RA = LAST, Dec = latitude + zd.
Target on_meridian(TimeNs T, double zd_north_deg) {
  astro::ErfaObserver obs(env().site);
  astro::Star s;
  s.ra_rad = last_rad(T);
  s.dec_rad = (env().site.latitude_deg + zd_north_deg) * kDeg;
  auto residual = [&](const astro::Star& x) {
    const Eigen::Vector3d n = nev(obs.observe(x, T));
    return Eigen::Vector2d(n.y(), n.x() - std::sin(zd_north_deg * kDeg));
  };
  for (int it = 0; it < 12; ++it) {
    const Eigen::Vector2d r = residual(s);
    Eigen::Matrix2d J;
    astro::Star a = s, b = s;
    a.ra_rad += 1e-7;
    b.dec_rad += 1e-7;
    J.col(0) = (residual(a) - r) / 1e-7;
    J.col(1) = (residual(b) - r) / 1e-7;
    const Eigen::Vector2d dx = -(J.inverse() * r);
    s.ra_rad += dx[0];
    s.dec_rad += dx[1];
  }
  return target(s.ra_rad, s.dec_rad);
}

/// On the celestial equator, setting through altitude 0 at T (hour angle about +6 h).
Target setting_at(TimeNs T) {
  astro::ErfaObserver obs(env().site);
  astro::Star s;
  s.ra_rad = last_rad(T) - 90 * kDeg;
  for (int it = 0; it < 12; ++it) {
    astro::Star b = s;
    b.ra_rad += 1e-7;
    const double f = obs.observe(s, T).alt_rad, df = (obs.observe(b, T).alt_rad - f) / 1e-7;
    s.ra_rad -= f / df;
  }
  return target(s.ra_rad, 0.0);
}

astro::PlaceFunction place_of(const astro::Star& s) {
  auto obs = std::make_shared<astro::ErfaObserver>(env().site);
  return [obs, s](TimeNs t) { return obs->observe(s, t); };
}

/// Every TrackReference and the last ControllerStatus of mount lmt1, from a thread of the test.
class Watch {
 public:
  explicit Watch(int domain)
      : bus_(domain, false),
        refs_(bus_.participant, bus_.track_reference(), dds::qos::track_reference_reader()),
        status_(bus_.participant, bus_.controller_status(), dds::qos::status()),
        thread_([this] { loop(); }) {}
  ~Watch() {
    stop_ = true;
    thread_.join();
  }
  struct Ref {
    TimeNs t_ns;
    std::uint64_t seq, track_id;
    double q0, q1;
    bool last;
  };
  struct Status {
    bool seen = false, parked = false, estop = false;
    std::string mode;
  };
  std::vector<Ref> refs() {
    std::lock_guard<std::mutex> l(m_);
    return refs_seen_;
  }
  std::vector<Ref> track(std::uint64_t id) {
    std::vector<Ref> out;
    for (const auto& r : refs())
      if (r.track_id == id) out.push_back(r);
    return out;
  }
  std::vector<std::uint64_t> track_ids() {
    std::vector<std::uint64_t> ids;
    for (const auto& r : refs())
      if (ids.empty() || ids.back() != r.track_id) ids.push_back(r.track_id);
    return ids;
  }
  Status status() {
    std::lock_guard<std::mutex> l(m_);
    return st_;
  }
  template <class Pred>
  bool wait(Pred p, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (p(*this)) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

 private:
  void loop() {
    while (!stop_) {
      refs_.take_each([this](const lmt_TrackReference& r) {
        std::lock_guard<std::mutex> l(m_);
        refs_seen_.push_back({r.t_ns, r.seq, r.track_id, r.q[0], r.q[1], r.last});
      });
      status_.take_each([this](const lmt_ControllerStatus& s) {
        static const char* modes[] = {"IDLE", "SLEWING", "TRACKING", "HOLDING", "FAULT"};
        std::lock_guard<std::mutex> l(m_);
        st_ = {true, s.parked, s.estop, modes[s.mode]};
      });
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  bus::Bus bus_;
  dds::Reader<lmt_TrackReference> refs_;
  dds::Reader<lmt_ControllerStatus> status_;
  std::mutex m_;
  std::vector<Ref> refs_seen_;
  Status st_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// A copy of deploy/config with telescope.json's limits changed by `edit`.
fs::path config_copy(const Stack& st, const std::string& name, const std::function<void(Json&)>& edit) {
  const fs::path cfg = st.dir() / name;
  fs::create_directories(cfg);
  for (const auto& e : fs::directory_iterator(default_deploy_dir() / "config")) fs::copy(e.path(), cfg / e.path().filename());
  Json tel = load_json_file(cfg / "telescope.json");
  edit(tel["limits"]);
  std::ofstream(cfg / "telescope.json") << tel.dump(2);
  return cfg;
}

std::vector<std::string> track_args(const Target& t, std::optional<double> duration = std::nullopt) {
  std::vector<std::string> a = {"track", "--ra", t.ra, "--dec", t.dec};
  if (duration) {
    a.push_back("--duration");
    a.push_back(fmt::format("{:.0f}", *duration));
  }
  return a;
}

}  // namespace

// ---- the zenith keyhole ---------------------------------------------------------------------

/// Without an axis controller a track is never on target: its ack stays IN_PROGRESS (the
/// ephemeris streams the reference meanwhile), so lmtctl waits its --timeout for the COMPLETE
/// and exits 3. Whether the track started is that IN_PROGRESS.
lmt::testing::CommandResult track_without_controller(Stack& st, std::vector<std::string> args) {
  args.insert(args.begin(), {"--timeout", "1"});
  return st.lmtctl(args);
}
/// `args` with --no-wait: the tests that look only at a track's acceptance, not at its join's end.
std::vector<std::string> no_wait(std::vector<std::string> args) {
  args.insert(args.begin(), "--no-wait");
  return args;
}
bool track_in_progress(const lmt::testing::CommandResult& r) { return r.status == 3 && r.out.find("IN_PROGRESS") != std::string::npos; }

TEST(Pointing, ATrackThroughTheKeyholeIsRejectedWithItsWindowAndThePreviousTrackKeepsStreaming) {
  Stack st(140, "keyhole");
  Watch w(140);
  // Culminations 300 s after the plant's start: one 0.02 deg from the zenith, one 10 deg south.
  const TimeNs transit = after_start(300);
  const Target hole = on_meridian(transit, 0.02), fine = on_meridian(transit, -10.0);
  const auto expected = astro::find_keyholes(
      place_of(hole.star), plant_start(), 3600,
      astro::TrackBounds::from_limits_deg(env().telescope.limits.v_max_deg_s, env().telescope.limits.a_max_deg_s2,
                                          env().telescope.limits.j_max_deg_s3, env().telescope.limits.track_fraction));
  ASSERT_EQ(expected.size(), 1u);
  std::printf("keyhole star RA %s Dec %s: window %s .. %s (%.2f s) computed by the test\n", hole.ra.c_str(),
              hole.dec.c_str(), format_utc_iso8601(expected[0].enter, 2).c_str(),
              format_utc_iso8601(expected[0].leave, 2).c_str(), secs(expected[0].leave, expected[0].enter));

  st.start("lmt-plant", {"--mode", "realtime", "--start", kStart});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  st.start("lmt-axis-controller", {"--mode", "realtime"});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().seen; }, 10));

  auto r = st.lmtctl(no_wait(track_args(fine, 900.0)));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  ASSERT_TRUE(w.wait([](Watch& x) { return x.track_ids().size() == 1 && x.refs().size() > 100; }, 10));
  const std::uint64_t first = w.track_ids()[0];

  r = st.lmtctl(track_args(hole));
  std::printf("track through the keyhole: exit %d: %s", r.status, r.err.c_str());
  ASSERT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("zenith keyhole"), std::string::npos);
  EXPECT_NE(r.err.find("azimuth axis"), std::string::npos);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.err, m, std::regex(R"(from (\S+Z) to (\S+Z) \()"))) << r.err;
  const TimeNs enter = parse_utc_iso8601(m[1].str()), leave = parse_utc_iso8601(m[2].str());
  std::printf("window in the message %s .. %s: edges %+.3f s / %+.3f s from the test's\n", m[1].str().c_str(),
              m[2].str().c_str(), secs(enter, expected[0].enter), secs(leave, expected[0].leave));
  EXPECT_LT(std::abs(secs(enter, expected[0].enter)), 0.1);
  EXPECT_LT(std::abs(secs(leave, expected[0].leave)), 0.1);
  const TimeNs after = (expected[0].leave / kNsPerSecond + 1) * kNsPerSecond;
  EXPECT_NE(r.err.find("track it after " + format_utc_iso8601(after, 0)), std::string::npos) << r.err;
  ASSERT_TRUE(std::regex_search(r.err, m, std::regex(R"(duration_s at most (\d+) s)"))) << r.err;
  const double suggested = std::stod(m[1].str());

  // Nothing changed: the first track keeps streaming, no other track appeared.
  const std::size_t n_before = w.track(first).size();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const std::size_t n_after = w.track(first).size();
  std::printf("after the rejection: track %llu published %zu more samples in 1.5 s; tracks seen %zu; controller %s\n",
              static_cast<unsigned long long>(first), n_after - n_before, w.track_ids().size(),
              w.status().mode.c_str());
  EXPECT_GE(n_after - n_before, 5u);  // 15 at 10 Hz; a stalled shared VM may delay some
  EXPECT_EQ(w.track_ids().size(), 1u);

  // What the message says works does: a duration ending before the window (less the seconds
  // that passed since the message: its figure was counted from then).
  r = st.lmtctl(no_wait(track_args(hole, suggested - 5)));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(w.wait([](Watch& x) { return x.track_ids().size() == 2; }, 5));
  const TimeNs t0 = w.track(w.track_ids()[1]).front().t_ns, end = t0 + seconds_to_ns(suggested - 5);
  std::printf("track of %.0f s (suggested %.0f s) from %s accepted: ends %.2f s before the window\n", suggested - 5,
              suggested, format_utc_iso8601(t0, 2).c_str(), secs(expected[0].enter, end));
  EXPECT_GT(expected[0].enter, end);
  EXPECT_NE(st.log("lmt-ephemeris").find("wrap: az"), std::string::npos);
}

// ---- parked, estop --------------------------------------------------------------------------

TEST(Pointing, ATrackIsRefusedWhileParkedAndWhileTheEmergencyStopIsLatched) {
  Stack st(141, "parked");
  Watch w(141);
  // Park 10 deg above the mount's start (0, 0): a quick park.
  const fs::path cfg = config_copy(st, "config", [](Json& l) { l["park"] = {{"az_deg", 0.0}, {"alt_deg", 10.0}}; });
  // 60 deg north of the zenith at its culmination (azimuth 0, altitude 30): a short slew from the park.
  const Target star = on_meridian(after_start(600), 60.0);
  st.start("lmt-plant", {"--mode", "realtime", "--start", kStart});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  st.start("lmt-axis-controller", {"--mode", "realtime", "--config-dir", cfg.string()});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"}) ASSERT_TRUE(st.wait_log(d, "ready"));
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().seen; }, 10));

  auto r = st.lmtctl({"--timeout", "30", "park"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().parked; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the ephemeris has it too
  const std::size_t refs_parked = w.refs().size();
  r = st.lmtctl(track_args(star, 300.0));
  std::printf("parked: track exit %d: %s", r.status, r.err.c_str());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("the mount is parked; send 'unpark' first"), std::string::npos) << r.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(w.refs().size(), refs_parked);  // nothing streamed

  ASSERT_EQ(st.lmtctl({"unpark"}).status, 0);
  ASSERT_TRUE(w.wait([](Watch& x) { return !x.status().parked; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the ephemeris has it too
  r = st.lmtctl(no_wait(track_args(star, 300.0)));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  // The track is joined by a planned slew first (from the park position at the zenith).
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().mode == "TRACKING"; }, 90));

  ASSERT_EQ(st.lmtctl({"estop"}).status, 0);
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().estop; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the ephemeris has it too
  const auto ids = w.track_ids();
  r = st.lmtctl(track_args(star, 300.0));
  std::printf("estop: track exit %d: %s", r.status, r.err.c_str());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("the emergency stop is latched; send 'reset' first"), std::string::npos) << r.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(w.track_ids(), ids);  // the track that was streaming still is the only one

  ASSERT_EQ(st.lmtctl({"reset"}).status, 0);
  ASSERT_TRUE(w.wait([](Watch& x) { return !x.status().estop; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the ephemeris has it too
  r = st.lmtctl(no_wait(track_args(star, 300.0)));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(w.wait([](Watch& x) { return x.status().mode == "SLEWING" || x.status().mode == "TRACKING"; }, 5))
      << st.log("lmt-axis-controller");
  std::printf("after reset: track accepted, controller %s, %zu tracks streamed\n", w.status().mode.c_str(),
              w.track_ids().size());
  EXPECT_EQ(w.track_ids().size(), ids.size() + 1);
}

// ---- the cable wrap -------------------------------------------------------------------------

TEST(Pointing, TheReferenceIsPublishedInTheCableWrapTurnThatStaysInsideAndNoTurnFittingIsRejected) {
  Stack st(142, "wrap");
  Watch w(142);
  // 10 deg south of the zenith, culminating 1200 s after the start: its azimuth sweeps through
  // south, increasing, over the hour of the track.
  const Target star = on_meridian(after_start(1200), -10.0);
  const auto place = place_of(star.star);
  const double a0 = place(after_start(2)).az_rad / kDeg, a1 = place(after_start(3602)).az_rad / kDeg;
  ASSERT_GT(a1, a0);
  // The near turn (a0) leaves at hi, halfway; the turn below (a0 - 360) stays inside.
  const double hi = std::round(0.5 * (a0 + a1)), lo = hi - 500;
  std::printf("azimuth %.2f -> %.2f deg over the hour; range [%.0f, %.0f]\n", a0, a1, lo, hi);
  const fs::path cfg = config_copy(st, "config", [&](Json& l) { l["azimuth_range_deg"] = {lo, hi}; });
  st.start("lmt-plant", {"--mode", "realtime", "--start", kStart});
  // No controller: no ControllerStatus, q1 is taken as 0, so the near turn would be 0's nearest.
  const pid_t eph = st.start("lmt-ephemeris", {"--mode", "realtime", "--config-dir", cfg.string(), "--horizon", "400"},
                             "eph1");
  ASSERT_TRUE(st.wait_log("eph1", "ready"));
  ASSERT_TRUE(st.wait_log("lmt-plant", "ready"));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  auto r = track_without_controller(st, track_args(star, 3600.0));
  ASSERT_TRUE(track_in_progress(r)) << r.status << r.out << r.err << st.log("eph1");
  ASSERT_TRUE(w.wait([](Watch& x) { return x.refs().size() >= 4000; }, 15)) << w.refs().size();
  const auto refs = w.refs();
  double qmin = INFINITY, qmax = -INFINITY, max_step = 0;
  for (std::size_t i = 0; i < refs.size(); ++i) {
    qmin = std::min(qmin, refs[i].q0 / kDeg);
    qmax = std::max(qmax, refs[i].q0 / kDeg);
    if (i > 0) max_step = std::max(max_step, std::abs(refs[i].q0 - refs[i - 1].q0) / kDeg);
  }
  const double first_q0 = refs.front().q0 / kDeg;
  const double az_first = place(refs.front().t_ns).az_rad / kDeg;
  std::printf("published q[0]: first %.3f deg (az %.3f), %zu samples within [%.3f, %.3f] deg, largest step %.4f deg\n",
              first_q0, az_first, refs.size(), qmin, qmax, max_step);
  EXPECT_NEAR(first_q0, az_first - 360.0, 1e-6);  // the turn below
  EXPECT_GE(qmin, lo);
  EXPECT_LE(qmax, hi);
  EXPECT_LT(max_step, 0.1);
  const std::string log = st.log("eph1");
  EXPECT_NE(log.find("no ControllerStatus yet, assumed 0"), std::string::npos) << log;
  EXPECT_NE(log.find("the other turn, axis angle"), std::string::npos) << log;
  std::smatch m;
  if (std::regex_search(log, m, std::regex(R"(wrap: [^\n]*)"))) std::printf("%s\n", m[0].str().c_str());

  // A range of exactly one turn, [hi - 360, hi]: no turn keeps the track inside for the hour.
  st.stop(eph);
  const fs::path one = config_copy(st, "config-one-turn", [&](Json& l) { l["azimuth_range_deg"] = {hi - 360, hi}; });
  st.start("lmt-ephemeris", {"--mode", "realtime", "--config-dir", one.string()}, "eph2");
  ASSERT_TRUE(st.wait_log("eph2", "ready"));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  r = st.lmtctl(track_args(star, 3600.0));
  std::printf("one-turn range: exit %d: %s", r.status, r.err.c_str());
  ASSERT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("no turn of the cable wrap keeps"), std::string::npos) << r.err;
  ASSERT_TRUE(std::regex_search(r.err, m, std::regex(R"(the longest duration_s any wrap allows is (\d+) s)"))) << r.err;
  const double longest = std::stod(m[1].str());
  EXPECT_GT(longest, 600);
  EXPECT_LT(longest, 3000);
  r = track_without_controller(st, track_args(star, longest - 5));
  EXPECT_TRUE(track_in_progress(r)) << r.status << r.out << r.err;
  std::printf("a track of %.0f s (the longest %.0f s less 5 s) is accepted\n", longest - 5, longest);
}

// ---- the default duration -------------------------------------------------------------------

TEST(Pointing, ATrackWithoutDurationOfAStarSettingWithinTheHourEndsAtTheSetting) {
  Stack st(143, "setting");
  Watch w(143);
  const TimeNs set = after_start(200);
  const Target star = setting_at(set);
  st.start("lmt-plant", {"--mode", "realtime", "--start", kStart});
  st.start("lmt-ephemeris", {"--mode", "realtime", "--horizon", "400"});
  for (const char* d : {"lmt-plant", "lmt-ephemeris"}) ASSERT_TRUE(st.wait_log(d, "ready"));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));

  auto r = st.lmtctl(track_args(star, 3600.0));  // an explicit duration past the setting: as before
  std::printf("explicit 3600 s: exit %d: %s", r.status, r.err.c_str());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("sets below 0 deg"), std::string::npos) << r.err;

  r = track_without_controller(st, track_args(star));
  ASSERT_TRUE(track_in_progress(r)) << r.status << r.out << r.err << st.log("lmt-ephemeris");
  ASSERT_TRUE(w.wait([](Watch& x) { return !x.refs().empty() && x.refs().back().last; }, 15))
      << st.log("lmt-ephemeris");
  const auto refs = w.refs();
  ASSERT_GE(refs.size(), 2u);
  const auto& last = refs.back();
  const auto& before = refs[refs.size() - 2];
  std::size_t n_last = 0;
  for (const auto& x : refs) n_last += x.last;
  std::printf("default duration: %zu samples, the last (seq %llu) at %s, alt %.5f deg; the one before alt %.5f deg; "
              "the setting computed by the test %s (%+.3f s)\n",
              refs.size(), static_cast<unsigned long long>(last.seq), format_utc_iso8601(last.t_ns, 1).c_str(),
              last.q1 / kDeg, before.q1 / kDeg, format_utc_iso8601(set, 3).c_str(), secs(last.t_ns, set));
  EXPECT_EQ(n_last, 1u);
  EXPECT_LT(last.q1, 0.0);
  EXPECT_GE(before.q1, 0.0);
  EXPECT_GE(secs(last.t_ns, set), 0.0);
  EXPECT_LT(secs(last.t_ns, set), 0.11);
  EXPECT_TRUE(st.wait_log("lmt-ephemeris", "below the altitude limit", 5));
  EXPECT_NE(st.log("lmt-ephemeris").find("until it sets below 0 deg"), std::string::npos);
}

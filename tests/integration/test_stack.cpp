// The distributed system as it runs: real daemons on the test's own DDS domain (loopback only),
// driven through lmtctl, every process killed by pid at the end.
#include <fcntl.h>
#include <fmt/format.h>
#include <erfa.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <map>
#include <mutex>
#include <numbers>
#include <set>
#include <thread>

#include "fleet_support.hpp"
#include "harness.hpp"
#include "stack_support.hpp"
#include "astro/coordinates.hpp"
#include "astro/observer.hpp"
#include "bus/bus.hpp"
#include "bus/codec.hpp"
#include "sim/simulation.hpp"
#include "util/clock.hpp"
#include "weather/weather.hpp"
#include "astro/sky.hpp"
#include "astro/pointing_fit.hpp"

using namespace lmt;
using lmt::testing::Stack;
using namespace lmt::testing;
namespace fs = std::filesystem;

// ---- lockstep equivalence -------------------------------------------------------------------

/// `scenario` (deploy/scenarios) with `law` for `seconds`: written to the test's directory, run
/// by the plant, the ephemeris and the axis controller in lockstep until the observer has seen
/// its last step, and by lmt-sim's closed loop. Returns lmt-sim's result.
sim::RunResult lockstep_and_batch(Stack& st, Observer& obs, const char* scenario, const char* law, double seconds) {
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / scenario);
  sc["controller"] = law;
  sc["duration_s"] = seconds;
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    st.start(d, {"--mode", "lockstep", "--scenario", file.string()});
  const auto steps = static_cast<std::uint64_t>(std::llround(seconds * 1000));
  EXPECT_TRUE(obs.wait([&](const Observer::Last& l) { return l.seq >= steps; }, 120))
      << "stack reached step " << obs.last().seq << "\n" << st.log("lmt-plant") << st.log("lmt-axis-controller");
  const config::Scenario s = config::Scenario::from_json(sc, "scenario");
  return sim::run_closed_loop(s, env(), config::make_reference(s, env()), law, {});
}

class Lockstep : public ::testing::TestWithParam<std::pair<const char*, int>> {};

TEST_P(Lockstep, ReproducesTheBatchRunToOneNanoradian) {
  const auto [law, domain] = GetParam();
  Stack st(domain, std::string("lockstep-") + law);
  Observer obs(domain);
  bus::Bus bus(domain, false);
  dds::Reader<lmt_SkyReadout> sky(bus.participant, bus.sky_readout(), dds::qos::sky_readout());
  const sim::RunResult batch = lockstep_and_batch(st, obs, "regulus-2023-03-01.json", law, 20.0);
  ASSERT_FALSE(::testing::Test::HasFailure());
  const config::Scenario s = config::Scenario::load(st.dir() / "scenario.json");
  const auto d = obs.last();
  const double dq = (d.q - batch.final_state.q).cwiseAbs().maxCoeff();
  const double dqd = (d.qd - batch.final_state.qd).cwiseAbs().maxCoeff();
  std::printf("%s: stack vs lmt-sim after 20000 steps: |dq| = %.3e rad, |dqd| = %.3e rad/s\n", law, dq, dqd);
  EXPECT_LE(dq, 1e-9);
  EXPECT_LE(dqd, 1e-9);

  // The ephemeris's sky readout at the run's end: its ICRS place and hour angle are sky_at of its
  // observed place with the scenario's site (refraction off, no model), and that place is
  // Regulus's to under 1" (on target), as its on-sky error says.
  std::optional<bus::SkyReadout> last;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::chrono::steady_clock::now() < until && !(last && last->t_ns >= d.t_ns - 500'000'000)) {
    sky.take_each([&](const lmt_SkyReadout& r) { last = bus::decode(r); });
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(last && last->t_ns >= d.t_ns - 500'000'000) << "no SkyReadout at the run's end\n" << st.log("lmt-ephemeris");
  astro::Site site = env().site;
  site.refraction = s.refraction.value_or(site.refraction);
  const astro::HorizontalPlace here{last->az_deg * kRad, last->alt_deg * kRad};
  const astro::SkyPosition p = astro::sky_at(here, site, last->t_ns);
  EXPECT_NEAR(last->ra_icrs_deg, p.icrs.ra_rad / kRad, 1e-9);
  EXPECT_NEAR(last->dec_icrs_deg, p.icrs.dec_rad / kRad, 1e-9);
  EXPECT_NEAR(last->ha_deg, p.ha_rad / kRad, 1e-9);
  EXPECT_EQ(last->atmosphere, "off");
  EXPECT_TRUE(last->has_target);
  EXPECT_EQ(last->target, "Regulus");
  astro::ErfaObserver regulus(site);
  const double off = astro::on_sky_error_rad(here, regulus.observe(env().catalogue.find("Regulus"), last->t_ns)) *
                     astro::kArcsecPerRad;
  EXPECT_LT(off, 1.0);
  EXPECT_NEAR(last->on_sky_error_arcsec, off, 1e-6);

  // lmtctl pointing add: centred on Regulus without a model, the observation's sky and axis agree
  // to under 1"; a second is appended to the same OBS.csv, which lmt-pointing fit reads.
  if (std::string(law) != "tida-pbc") return;  // once is enough (each lmtctl call waits ~1 s for the status)
  const fs::path obs_csv = st.dir() / "obs.csv";
  for (int i = 0; i < 2; ++i) {
    const CommandResult r = st.lmtctl({"pointing", "add", "--out", obs_csv.string()});
    ASSERT_EQ(r.status, 0) << r.out << r.err;
    EXPECT_NE(r.out.find("observation " + std::to_string(i + 1) + " of Regulus written to"), std::string::npos) << r.out;
  }
  const auto observations = astro::load_observations(obs_csv);
  ASSERT_EQ(observations.size(), 2u);
  const auto& o = observations.back();
  EXPECT_LT(std::hypot(std::remainder(o.sky.az_rad - o.axis.az_rad, 2 * std::numbers::pi) * std::cos(o.sky.el_rad),
                       o.sky.el_rad - o.axis.el_rad) * astro::kArcsecPerRad,
            1.0);
}

INSTANTIATE_TEST_SUITE_P(EachLaw, Lockstep,
                         ::testing::Values(std::pair{"tida-pbc", 111}, std::pair{"idc", 112},
                                           std::pair{"nbc-stsm", 113},
                                           // issue 24's laws with integral action (and anti-windup on
                                           // this saturated manoeuvre): the same equivalence
                                           std::pair{"tida-pbc-i", 115}, std::pair{"idc-i", 116},
                                           std::pair{"nbc-stsm-d", 117}),
                         [](const auto& info) {
                           std::string n = info.param.first;
                           for (auto& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

// The realistic mount (regulus-realistic: the 15 Hz structural mode, the drive's lag, stick-slip,
// the encoder-differenced velocity, one step of latency, the wind) with the load-twist
// compensation in the controller, each integral law: the stack's final state is lmt-sim's to
// 1e-9 as on the paper's plant. The tube side (AxisState.q_tube) as well: the optics' error is
// what the comparison of RESULTS.md section 6 is about.
class LockstepRealistic : public ::testing::TestWithParam<std::pair<const char*, int>> {};

TEST_P(LockstepRealistic, TheRealisticMountWithItsCompensationReproducesTheBatchRun) {
  const auto [law, domain] = GetParam();
  Stack st(domain, std::string("lockstep-realistic-") + law);
  ASSERT_TRUE(load_json_file(default_deploy_dir() / "scenarios" / "regulus-realistic.json").contains("load_twist_compensation"));
  Observer obs(domain);
  const sim::RunResult batch = lockstep_and_batch(st, obs, "regulus-realistic.json", law, 5.0);
  ASSERT_FALSE(::testing::Test::HasFailure());
  const auto d = obs.last();
  ASSERT_EQ(d.seq, 5000u);
  // AxisState.q is the encoder's reading (motor side, quantised) and qd the velocity differenced
  // from it; q_tube is the plant's true tube side, which is lmt-sim's final state.
  const double dtube = (d.q_tube - batch.final_state.q).cwiseAbs().maxCoeff();
  std::printf("%s, regulus-realistic: stack vs lmt-sim after 5000 steps: tube |dq| = %.3e rad "
              "(encoder - tube: %.3e rad)\n",
              law, dtube, (d.q - d.q_tube).cwiseAbs().maxCoeff());
  EXPECT_LE(dtube, 1e-9);
  EXPECT_GT((d.q - d.q_tube).cwiseAbs().maxCoeff(), 1e-6);  // the mode is on: the tube is not the encoder
}

INSTANTIATE_TEST_SUITE_P(EachIntegralLaw, LockstepRealistic,
                         ::testing::Values(std::pair{"idc-i", 118}, std::pair{"nbc-stsm-d", 119}),
                         [](const auto& info) {
                           std::string n = info.param.first;
                           for (auto& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

// Lockstep with --lockstep-rate: the plant publishes no faster than the rate (its slots are
// t0 + n / rate), and what it computes is the same as unpaced. Its bad values are refused.
TEST(Lockstep, APacedRunKeepsToItsRateAndStillReproducesTheBatchRun) {
  constexpr int kDomain = 114;
  constexpr double kRate = 4000, kSeconds = 4;  // 4 s of sim time at 1 kHz: at least 1 s of wall time
  Stack st(kDomain, "lockstep-paced");
  for (const auto& [args, why] : {std::pair{std::vector<std::string>{"--mode", "lockstep", "--lockstep-rate", "-1"},
                                            "--lockstep-rate"},
                                  std::pair{std::vector<std::string>{"--mode", "realtime", "--lockstep-rate", "100"},
                                            "only with --mode lockstep"}}) {
    const pid_t bad = st.start("lmt-plant", args, "bad-plant");
    EXPECT_EQ(st.wait_exit(bad, 10), 2) << st.log("bad-plant");
    EXPECT_NE(st.log("bad-plant").find(why), std::string::npos) << st.log("bad-plant");
  }

  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["controller"] = "idc";
  sc["duration_s"] = kSeconds;
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  const config::Scenario s = config::Scenario::from_json(sc, "scenario");
  const auto steps = static_cast<std::uint64_t>(std::llround(kSeconds / s.step_s));

  Observer obs(kDomain);
  st.start("lmt-plant", {"--mode", "lockstep", "--scenario", file.string(), "--lockstep-rate", std::to_string(kRate)});
  for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"}) st.start(d, {"--mode", "lockstep", "--scenario", file.string()});
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.seq >= 100; }, 60)) << st.log("lmt-plant");
  const auto t0 = std::chrono::steady_clock::now();
  const std::uint64_t k0 = obs.last().seq;
  ASSERT_TRUE(obs.wait([&](const Observer::Last& l) { return l.seq >= steps; }, 120))
      << "stack reached step " << obs.last().seq << "\n" << st.log("lmt-plant");
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double rate = static_cast<double>(steps - k0) / wall_s;
  const sim::RunResult batch = sim::run_closed_loop(s, env(), config::make_reference(s, env()), "idc", {});
  const double dq = (obs.last().q - batch.final_state.q).cwiseAbs().maxCoeff();
  std::printf("paced at %.0f steps/s: %.0f steps/s over %.2f s; |dq| against lmt-sim %.3e rad\n", kRate, rate, wall_s,
              dq);
  EXPECT_LE(rate, kRate * 1.02);  // the slots bound it (a late step is caught up, never run ahead)
  EXPECT_LE(dq, 1e-9);
}

// ---- operator flows, realtime ---------------------------------------------------------------

TEST(Operator, TrackOnTargetAndSwitchLawsWhileTracking) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty()) << "no catalogue star between 35 and 70 deg now";
  Stack st(121, "operator");
  Observer obs(121);
  start_realtime_stack(st);
  auto r = st.lmtctl({"track", "--star", star});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  r = st.lmtctl({"--timeout", "90", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-axis-controller");
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.on_target && l.mode == "TRACKING"; }, 5));

  // The stated bound: through each switch, while tracking, |error| stays under 0.5 arcsec.
  // On target means under 1": first let the acquisition's tail decay (3 s), so that what is
  // measured is the switch.
  constexpr double kBoundArcsec = 0.5;
  obs.take_max_err();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  std::printf("before the switches: max |error| %.3f arcsec over 3 s\n", obs.take_max_err());
  for (const char* law : {"idc", "nbc-stsm", "tida-pbc"}) {
    r = st.lmtctl({"controller", law});
    ASSERT_EQ(r.status, 0) << law << ": " << r.out << r.err;
    ASSERT_TRUE(obs.wait([&](const Observer::Last& l) { return l.controller == law; }, 5)) << law;
    std::this_thread::sleep_for(std::chrono::seconds(2));
    const double worst = obs.take_max_err();
    std::printf("switch to %s: max |error| %.3f arcsec over the following 2 s\n", law, worst);
    EXPECT_LT(worst, kBoundArcsec) << law;
  }
  EXPECT_TRUE(obs.last().on_target);

  // The sky readout (lmt-ephemeris's SkyReadout) in `status --json`: on target, the mount points
  // at the star's catalogue place (deploy/config has no pointing model; refraction on, with
  // site.json's atmosphere) to well under 1", and the on-sky error says so.
  r = st.lmtctl({"status", "--json"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const Json status = Json::parse(r.out);
  ASSERT_TRUE(status.at("sky").is_object()) << r.out;
  const Json& sky = status.at("sky");
  const astro::Star s = env().catalogue.find(star);
  // The catalogue's J2000 place moved by its proper motion to now (linear: < 0.01" over decades for
  // these stars), against the readout's ICRS astrometric place (eraAtic13), which also carries the
  // annual parallax (< 0.4" for any catalogue star).
  const double years = static_cast<double>(Clock::wall_now() - parse_utc_iso8601("2000-01-01T12:00:00Z")) / 1e9 /
                       (365.25 * 86400.0);
  const double ra_now = (s.ra_rad + s.pm_ra_rad_per_yr * years) / kRad, dec_now = (s.dec_rad + s.pm_dec_rad_per_yr * years) / kRad;
  const double dra = std::remainder(sky.at("ra_icrs_deg").get<double>() - ra_now, 360.0) * std::cos(dec_now * kRad) * 3600.0;
  const double ddec = (sky.at("dec_icrs_deg").get<double>() - dec_now) * 3600.0;
  std::printf("sky readout on target: %s; ICRS off the catalogue's place now by %.3f\" in RA, %.3f\" in Dec, on-sky "
              "error %.3f\"\n",
              sky.dump().c_str(), dra, ddec, sky.at("on_sky_error_arcsec").get<double>());
  EXPECT_LT(std::hypot(dra, ddec), 1.5);  // on target (< 1") plus the parallax
  EXPECT_LT(sky.at("on_sky_error_arcsec").get<double>(), 1.0);
  EXPECT_EQ(sky.at("target").at("name").get<std::string>(), star);
  EXPECT_EQ(sky.at("pointing_model").get<std::string>(), "none");
  EXPECT_GT(sky.at("airmass").get<double>(), 1.0);
  EXPECT_LT(sky.at("airmass").get<double>(), 2.0);  // 35-70 deg altitude
  EXPECT_NEAR(std::remainder(sky.at("lst_deg").get<double>() - sky.at("ra_app_deg").get<double>() -
                                 sky.at("ha_deg").get<double>(), 360.0),
              0.0, 1e-9);
}

// Acks that say when it is done (issue 23): `track` prints IN_PROGRESS with the join's ETA and
// then COMPLETE once on target; a slew says when it arrives; `wait on-target` without --timeout
// waits through a join far longer than the old fixed 5 s, for the ETA the status announces.
// (Realtime gives the same acks; on a host loaded by parallel builds its watchdog trips fail the
// track, with that reason, which is what the ack should then say.)
TEST(Operator, TrackSaysWhenItIsOnTargetAndWaitFollowsALongJoin) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty()) << "no catalogue star between 35 and 70 deg now";
  Stack st(125, "eta");
  Observer obs(125);
  // Lockstep paced at the wall's rate, as the INDI tests run: the acks and the ETA are the same as
  // in realtime, and a loaded host slows the run instead of tripping the watchdog.
  st.start("lmt-plant", {"--mode", "lockstep", "--lockstep-rate", "1000"});
  for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"}) st.start(d, {"--mode", "lockstep"});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  // The star by its apparent (JNow) place as an observer writes it: lmt-ephemeris takes it to
  // ICRS at its clock (astro::to_icrs), the place converted here to well under 1" (its clock and
  // this one differ by seconds at most: 1e-5" of precession).
  const astro::RaDec jnow = astro::jnow_from_icrs(env().catalogue.find(star), Clock::wall_now());
  const std::string ra = astro::format_ra(jnow.ra_rad / kRad, 3), dec = astro::format_dec(jnow.dec_rad / kRad, 2);
  auto r = st.lmtctl({"track", "--ra", ra, "--dec", dec, "--frame", "apparent"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  std::printf("lmtctl track --ra %s --dec %s --frame apparent:\n%s", ra.c_str(), dec.c_str(), r.out.c_str());
  const auto eta_at = r.out.find("IN_PROGRESS by lmt-ephemeris, on target in ~");
  EXPECT_NE(eta_at, std::string::npos) << r.out;
  EXPECT_GT(r.out.find("COMPLETE by lmt-ephemeris"), eta_at) << r.out;
  EXPECT_TRUE(obs.wait([](const Observer::Last& l) { return l.on_target && l.mode == "TRACKING"; }, 2));
  {
    const astro::Equatorial want = astro::to_icrs(
        {astro::parse_ra(ra, "ra"), astro::parse_dec(dec, "dec"), astro::Frame::apparent}, Clock::wall_now());
    double got_ra = -1, got_dec = -100;
    ASSERT_EQ(std::sscanf(obs.last().target.c_str(), "RA %lf Dec %lf", &got_ra, &got_dec), 2) << obs.last().target;
    std::printf("target '%s'; its ICRS place converted here: %.5f %+.5f\n", obs.last().target.c_str(), want.ra_deg,
                want.dec_deg);
    EXPECT_NEAR(got_ra, want.ra_deg, 1e-4);  // the name's 4 decimals
    EXPECT_NEAR(got_dec, want.dec_deg, 1e-4);
  }

  // Away from the star by 100 deg of azimuth, then the star again: a long join.
  astro::ErfaObserver place(env().site);
  const double az = std::fmod(place.observe(env().catalogue.find(star), Clock::wall_now()).az_rad / kRad + 100, 360);
  r = st.lmtctl({"slew", "--az", std::to_string(az), "--alt", "30"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  std::printf("lmtctl slew:\n%s", r.out.c_str());
  EXPECT_NE(r.out.find("IN_PROGRESS by lmt-axis-controller, on target in ~"), std::string::npos) << r.out;
  CommandResult track;  // in the background (its own output file), killed with the test if it hangs
  const fs::path track_log = st.dir() / "lmtctl-track.out";
  const pid_t track_pid = spawn({bin("lmtctl").string(), "--domain", "125", "track", "--star", star}, track_log);
  std::thread t([&] {
    int ws = 0;
    ::waitpid(track_pid, &ws, 0);
    track.status = WIFEXITED(ws) ? WEXITSTATUS(ws) : -1;
    std::ifstream f(track_log);
    track.out.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  });
  const bool acquiring = obs.wait([](const Observer::Last& l) { return l.mode == "SLEWING"; }, 10);
  const std::int64_t t0 = Clock::monotonic_ns();
  r = acquiring ? st.lmtctl({"wait", "on-target"}) : CommandResult{};
  const double waited = static_cast<double>(Clock::monotonic_ns() - t0) * 1e-9;
  t.join();
  ASSERT_TRUE(acquiring) << "the track was not acquired";
  std::printf("lmtctl track (again):\n%slmtctl wait on-target after %.1f s:\n%s", track.out.c_str(), waited,
              r.out.c_str());
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_GT(waited, 5.0);  // longer than the old fixed default: the join's ETA plus the margin
  EXPECT_EQ(track.status, 0) << track.out << track.err;
  EXPECT_NE(track.out.find("on target in ~"), std::string::npos) << track.out;
  EXPECT_NE(track.out.find("COMPLETE by lmt-ephemeris"), std::string::npos) << track.out;
}

TEST(Operator, BadCommandsAreRejectedWithAReasonAndChangeNothing) {
  const std::string up = star_up_now(), down = star_down_now();
  ASSERT_FALSE(up.empty());
  ASSERT_FALSE(down.empty());
  Stack st(122, "badinput");
  Observer obs(122);
  start_realtime_stack(st);
  ASSERT_EQ(st.lmtctl({"track", "--star", up}).status, 0);
  ASSERT_EQ(st.lmtctl({"--timeout", "90", "wait", "on-target"}).status, 0);
  const auto before = obs.last();

  struct Case {
    std::vector<std::string> args;
    std::string reason;
  };
  const std::vector<Case> cases = {
      {{"track", "--star", "Vulcan"}, "unknown star"},
      {{"track", "--ra", "nan", "--dec", "10"}, "--ra: 'nan' is not a right ascension"},
      {{"track", "--ra", "400", "--dec", "10"}, "--ra: '400' is not a right ascension"},
      {{"track", "--ra", "10h61m", "--dec", "10"}, "minutes 61 are not < 60"},
      {{"track", "--ra", "10", "--dec", "-95"}, "--dec: '-95' is not a declination"},
      {{"track", "--ra", "10", "--dec", "10", "--frame", "galactic"}, "--frame: 'galactic' is not one of"},
      {{"track", "--star", down}, "altitude limit"},
      {{"slew", "--az", "10", "--alt", "120"}, "alt_deg"},
      {{"controller", "pid"}, "not one of"},
      {{"gains", "nbc-stsm", "{\"lambda\": [1.0, 1.0]}"}, "lambda > 2 delta"},
      {{"gains", "nbc-stsm", "{\"delta\": [0.0, 0.0]}"}, "not changeable at runtime"},
      {{"gains", "tida-pbc", "{\"K_nm_per_rad\": [1, "}, "JSON"},
      {{"gains", "idc", "{\"omega_rad_s\": [-1, 3]}"}, "omega_rad_s"},
  };
  for (const auto& c : cases) {
    const auto r = st.lmtctl(c.args);
    std::string joined;
    for (const auto& a : c.args) joined += a + " ";
    EXPECT_EQ(r.status, 2) << joined << "\n" << r.out << r.err;
    EXPECT_NE(r.err.find(c.reason), std::string::npos) << joined << "\nstderr: " << r.err;
  }
  // A duplicate command id: the first is executed, the second rejected.
  EXPECT_EQ(st.lmtctl({"--command-id", "dup-1", "controller", "tida-pbc"}).status, 0);
  const auto dup = st.lmtctl({"--command-id", "dup-1", "controller", "idc"});
  EXPECT_EQ(dup.status, 2);
  EXPECT_NE(dup.err.find("command_id 'dup-1' already used"), std::string::npos) << dup.err;

  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto after = obs.last();
  EXPECT_EQ(after.mode, before.mode);
  EXPECT_EQ(after.controller, before.controller);
  EXPECT_TRUE(after.on_target);
  const auto g = st.lmtctl({"--json", "status"});
  EXPECT_EQ(g.status, 0) << g.err;
}

// ---- realtime loop --------------------------------------------------------------------------

TEST(Realtime, TenSecondsAtOneKilohertz) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(123, "realtime");
  Observer obs(123);
  start_realtime_stack(st);
  ASSERT_EQ(st.lmtctl({"track", "--star", star}).status, 0);
  // The track is joined by a planned slew first (up to 180 deg at 5 deg/s).
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "TRACKING"; }, 90));
  const auto a = obs.last();
  const auto t0 = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::seconds(10));
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto b = obs.last();
  const double steps = static_cast<double>(b.seq - a.seq);
  std::printf("realtime: %.0f steps in %.2f s wall (%.1f Hz), deadline misses %llu, latency p50 %.1f us, p99 %.1f us\n",
              steps, wall, steps / wall, static_cast<unsigned long long>(b.deadline_misses - a.deadline_misses),
              b.p50, b.p99);
  // Sim time stays on the wall clock: a period that overran is integrated (and counted), never
  // dropped, so 10 s of wall time are 10 000 steps, less the two readings' jitter.
  EXPECT_NEAR(steps / wall, 1000.0, 20.0);
  // Answers later than 0.6 ms are rare (0.4 % measured here); a tenth would mean a broken loop.
  EXPECT_LT(static_cast<double>(b.deadline_misses - a.deadline_misses), 0.1 * steps);
  EXPECT_GT(b.p50, 0.0);
  EXPECT_GE(b.p99, b.p50);
  EXPECT_FALSE(b.fault);
}

// ---- watchdog -------------------------------------------------------------------------------

TEST(Watchdog, KilledControllerBrakesWithinFiftyMillisecondsAndARestartResumesTheTrack) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(124, "watchdog");
  Observer obs(124);
  st.start("lmt-plant", {"--mode", "realtime"});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  const pid_t ctrl = st.start("lmt-axis-controller", {"--mode", "realtime"}, "ctrl1");
  ASSERT_TRUE(st.wait_log("ctrl1", "ready"));
  ASSERT_EQ(st.lmtctl({"track", "--star", star}).status, 0);
  ASSERT_EQ(st.lmtctl({"--timeout", "90", "wait", "on-target"}).status, 0);
  const auto before = obs.last();
  ASSERT_FALSE(before.braked);

  st.kill9(ctrl);
  const auto killed = obs.last();
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.braked && l.fault; }, 2)) << st.log("lmt-plant");
  const auto ev = obs.brake_events();
  ASSERT_FALSE(ev.empty());
  // From the last state before the kill was observed to the braked state, in plant steps (1 ms).
  const double held_after_ms = static_cast<double>(ev.back().first - killed.seq);
  std::printf("watchdog: braked %.0f ms (plant time) after the kill was seen\n", held_after_ms);
  EXPECT_LE(held_after_ms, 60.0);  // 50 ms watchdog + the observer's view of the kill

  // A restarted controller takes over without an operator: the watchdog fault is its own
  // predecessor's, so it clears it, and it resumes the track still streaming.
  const auto t0 = std::chrono::steady_clock::now();
  st.start("lmt-axis-controller", {"--mode", "realtime"}, "ctrl2");
  ASSERT_TRUE(obs.wait_event("recovered", 20)) << st.log("ctrl2");
  ASSERT_TRUE(obs.wait_event("track_resumed", 10)) << st.log("ctrl2");
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "TRACKING" && l.on_target && !l.braked; }, 30))
      << st.log("ctrl2");
  std::printf("restarted controller: watchdog fault cleared, track resumed, on target %.2f s after it started\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

// Park, unpark, offset, estop, reset and stop, and their refusals, are the supervisor's:
// tests/unit/test_supervisor.cpp covers each without a process. The parked / estop refusal of a
// track, which crosses two daemons, is Pointing.ATrackIsRefusedWhileParked* (test_pointing.cpp).

// ---- faults and restarts --------------------------------------------------------------------

TEST(Faults, AStalledControllerRecoversByItselfUntilThePlantEscalatesThenAnOperatorReArms) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(127, "stall");
  Observer obs(127);
  // The loop at SCHED_FIFO (chrt, as root), the plant above the controller: on a shared host at
  // load 10 a normally scheduled controller misses the watchdog by itself a few times a minute,
  // and the plant escalates the third (test_safety's SafetyChain tests measured it).
  st.start("lmt-plant", {"--mode", "realtime"}, "", {"chrt", "-f", "30"});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  const pid_t ctrl = st.start("lmt-axis-controller", {"--mode", "realtime"}, "", {"chrt", "-f", "20"});
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "ready"));
  ASSERT_TRUE(st.wait_log("lmt-ephemeris", "ready"));
  bool on_target = false;
  for (int attempt = 0; attempt < 3 && !on_target; ++attempt) {  // an escalation of the host's own holds: reset
    if (obs.last().operator_needed) st.lmtctl({"reset"});
    st.lmtctl({"track", "--star", star});
    on_target = st.lmtctl({"--timeout", "90", "wait", "on-target"}).status == 0;
  }
  // The escalation counts every watchdog trip within 60 s: trips the host caused by itself
  // before the test's own would make its count another one (or keep the mount from its target).
  // Then this case cannot be run here.
  {
    const std::string log = st.log("lmt-plant");
    std::size_t own = 0;
    for (auto p = log.find("interlock at step"); p != std::string::npos; p = log.find("interlock at step", p + 1))
      if (log.compare(log.find(':', p + 18) + 2, 8, "watchdog") == 0) ++own;
    if (own > 0) GTEST_SKIP() << "the host held the controller by itself (" << own << " watchdog trips before this "
                              << "case's own stalls): the plant's 3-in-60-s escalation window is not this case's";
  }
  ASSERT_TRUE(on_target) << obs.event_text();
  // Pause the controller for 300 ms: the watchdog brakes. When it runs again it re-arms by
  // itself (the plant releases after 0.2 s of its re-armed commands), says so, and joins the
  // track again from the braked state.
  const auto stall = [&] {
    ::kill(ctrl, SIGSTOP);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ::kill(ctrl, SIGCONT);
  };
  // (By state, not by Event: on a loaded host the controller's own holds add watchdog trips, and
  // a burst's Events beyond its third are coalesced.)
  const auto trips_and_recovers = [&] {
    stall();
    EXPECT_TRUE(obs.wait([](const Observer::Last& l) { return l.fault; }, 2));
    return obs.wait([](const Observer::Last& l) { return !l.fault && !l.braked && l.mode != "FAULT"; }, 5);
  };
  ASSERT_TRUE(trips_and_recovers()) << obs.event_text();
  {
    const auto t0 = std::chrono::steady_clock::now();
    const TimeNs after = obs.last().t_ns;
    ASSERT_TRUE(obs.wait([&](const Observer::Last& l) {
      return l.status_t_ns > after && l.mode == "TRACKING" && l.on_target && !l.braked;
    }, 30)) << st.log("lmt-axis-controller");
    std::printf("stall 1: recovered by itself, on target again %.2f s later\n",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  // The second stall comes more than 1 s after the first re-arm (plant::Interlock's
  // kTripAfterRearm_s): it is recovered too, the second trip of the 60 s window.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ASSERT_TRUE(trips_and_recovers()) << obs.event_text();
  // A third stall within 1 s of that re-arm: the plant escalates, and holds it for an operator.
  // The controller spends no recovery on it and does not retry: FAULT, not on target.
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  const auto before = obs.events().size();
  stall();
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "FAULT" && l.operator_needed; }, 5))
      << st.log("lmt-axis-controller") << st.log("lmt-plant");
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const auto ev = obs.events();
  for (std::size_t i = before; i < ev.size(); ++i) {
    EXPECT_NE(ev[i].code, "recovered") << ev[i].text;
    EXPECT_NE(ev[i].code, "stall_fault") << ev[i].text;
  }
  auto l = obs.last();
  EXPECT_TRUE(l.braked);
  EXPECT_TRUE(l.fault);
  EXPECT_FALSE(l.on_target);
  EXPECT_NE(l.status_fault_reason.find("operator's 'reset'"), std::string::npos) << l.status_fault_reason;
  // An operator's stop re-arms the controller, and the plant, which hears it too, lets the
  // controller's clear_fault release the fault: it holds.
  ASSERT_EQ(st.lmtctl({"stop"}).status, 0);
  ASSERT_TRUE(obs.wait([](const Observer::Last& x) { return !x.braked && !x.fault && x.mode == "HOLDING"; }, 5))
      << st.log("lmt-plant");
  // A slew answers IN_PROGRESS with its duration, and COMPLETE only when the motion has ended.
  const auto q = obs.last().q;
  const double az = std::fmod(std::fmod(q[0] / kRad + 3.0, 360.0) + 360.0, 360.0), alt = q[1] / kRad - 2.0;
  auto t0 = std::chrono::steady_clock::now();
  auto r = st.lmtctl({"--timeout", "20", "slew", "--az", std::to_string(az), "--alt", std::to_string(alt)});
  if (r.status == 2 && r.err.find("plant fault") != std::string::npos) {
    // The shared CI VM once stalled the controller for 50 ms here, and the watchdog did its job;
    // what this part checks is the slew's answers: re-arm and try once more, and say so.
    std::printf("slew failed by a watchdog fault (a stalled VM): %s; re-arming and retrying once\n", r.err.c_str());
    ASSERT_EQ(st.lmtctl({"stop"}).status, 0);
    ASSERT_TRUE(obs.wait([](const Observer::Last& x) { return !x.braked && x.mode == "HOLDING"; }, 5));
    t0 = std::chrono::steady_clock::now();
    r = st.lmtctl({"--timeout", "20", "slew", "--az", std::to_string(az), "--alt", std::to_string(alt)});
  }
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("IN_PROGRESS"), std::string::npos) << r.out;
  EXPECT_GT(took, 2.0) << "COMPLETE came before the 3 deg slew could have ended";
  EXPECT_EQ(obs.last().mode, "HOLDING");
}

TEST(Faults, AnEndedTrackHoldsAndIsNotOnTargetAndARestartedEphemerisIsFollowed) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(128, "trackend");
  Observer obs(128);
  st.start("lmt-plant", {"--mode", "realtime"});
  const pid_t eph = st.start("lmt-ephemeris", {"--mode", "realtime"}, "eph1");
  st.start("lmt-axis-controller", {"--mode", "realtime"});
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "ready"));
  ASSERT_EQ(st.lmtctl({"--no-wait", "track", "--star", star, "--duration", "8"}).status, 0);
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "HOLDING"; }, 20))
      << "the 8 s track did not end in HOLDING\n" << st.log("lmt-axis-controller");
  EXPECT_NE(st.log("lmt-axis-controller").find("ended"), std::string::npos);
  // A restarted ephemeris starts a new track that the controller follows (ids stay unique).
  st.kill9(eph);
  st.start("lmt-ephemeris", {"--mode", "realtime"}, "eph2");
  ASSERT_TRUE(st.wait_log("eph2", "ready"));
  ASSERT_EQ(st.lmtctl({"track", "--star", star}).status, 0);
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "TRACKING"; }, 60))
      << st.log("lmt-axis-controller");
  EXPECT_EQ(st.lmtctl({"--timeout", "90", "wait", "on-target"}).status, 0);
}

// ---- the liquid mirror ----------------------------------------------------------------------

namespace {

/// Watches MirrorStatus of mount lmt1.
class MirrorObserver {
 public:
  explicit MirrorObserver(int domain)
      : bus_(domain, false), status_(bus_.participant, bus_.mirror_status(), dds::qos::status()) {}
  struct Last {
    std::string state;
    double omega = 0, focal = 0, target = 0, error_um = 0, dof_um = 0;
    bool ready = false;
  };
  Last last() {
    status_.take_each([this](const lmt_MirrorStatus& s) {
      static const char* names[] = {"STOPPED", "SPINNING_UP", "SETTLING", "READY", "SPINNING_DOWN", "FAULT"};
      last_ = {names[s.state], s.omega_rad_s, s.focal_length_m, s.focal_length_target_m, s.focal_error_um,
               s.depth_of_focus_um, s.ready};
      seen_.insert(last_.state);
    });
    return last_;
  }
  bool wait_state(const std::string& state, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (last().state == state) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  bool seen(const std::string& state) const { return seen_.count(state) > 0; }

 private:
  bus::Bus bus_;
  dds::Reader<lmt_MirrorStatus> status_;
  Last last_;
  std::set<std::string> seen_;
};

}  // namespace

TEST(Mirror, SpinUpToReadyRefocusAndSpinDownThroughLmtctl) {
  // Lockstep (deterministic, faster than real time) with a quicker mirror than the prototype's
  // (fluid spin-up lag 0.5 s instead of 5 s, acceleration limit 0.25 rad/s^2) so that the test
  // takes seconds; the shipped mirror's figures come from lmt-sim and test_mirror.
  Stack st(129, "mirror");
  const auto cfg = quick_mirror_config(st);

  MirrorObserver obs(129);
  const std::vector<std::string> common = {"--mode", "lockstep", "--config-dir", cfg.string()};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = common;
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  st.start("lmt-plant", with({"--start", "2023-03-02T04:00:00Z"}));
  st.start("lmt-axis-controller", common);
  st.start("lmt-mirror-controller", with({"--ready-hold", "1"}));
  ASSERT_TRUE(st.wait_log("lmt-mirror-controller", "ready"));
  ASSERT_TRUE(obs.wait_state("STOPPED", 10)) << st.log("lmt-mirror-controller");

  // The command answers when the mirror is READY (issue 23), having said when it would be.
  auto r = st.lmtctl({"mirror", "focal-length", "1.0"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("IN_PROGRESS by lmt-mirror-controller, mirror READY in ~"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("COMPLETE by lmt-mirror-controller"), std::string::npos) << r.out;
  ASSERT_TRUE(obs.wait_state("READY", 2)) << "state " << obs.last().state << "\n" << st.log("lmt-mirror-controller");
  auto l = obs.last();
  EXPECT_NEAR(l.focal, 1.0, 1e-4);
  EXPECT_LE(std::abs(l.error_um), l.dof_um);
  std::printf("mirror READY: rate %.6f rad/s, focal length %.7f m, error %.3f um (depth of focus +-%.2f um)\n",
              l.omega, l.focal, l.error_um, l.dof_um);

  // Bad focal lengths: rejected with the reason, nothing changed.
  for (const auto& [arg, reason] : std::vector<std::pair<std::string, std::string>>{
           {"-1", "focal_length_m"}, {"0", "focal_length_m"}, {"0.1", "above the drive's limit"}, {"nan", "finite"}}) {
    r = st.lmtctl({"mirror", "focal-length", arg});
    EXPECT_EQ(r.status, 2) << arg << ": " << r.out << r.err;
    EXPECT_NE(r.err.find(reason), std::string::npos) << arg << ": " << r.err;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  l = obs.last();
  EXPECT_EQ(l.state, "READY");
  EXPECT_DOUBLE_EQ(l.target, 1.0);

  // --no-wait: back at its ETA, before the mirror is READY.
  r = st.lmtctl({"--no-wait", "mirror", "focal-length", "1.2"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("mirror READY in ~"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("COMPLETE"), std::string::npos) << r.out;
  ASSERT_TRUE(obs.wait_state("READY", 120) && obs.last().target == 1.2) << obs.last().state;
  EXPECT_NEAR(obs.last().focal, 1.2, 1e-4);

  r = st.lmtctl({"mirror", "stop"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(obs.wait_state("STOPPED", 120)) << obs.last().state;
  EXPECT_TRUE(obs.seen("SPINNING_DOWN"));
  EXPECT_LT(std::abs(obs.last().omega), 1e-3);
}

// ---- IERS Earth orientation (issue 27) ------------------------------------------------------

// lmt-ephemeris --eop: a scenario night the table does not cover is said in one WARN Event
// (eop_fallback) that names the table, the instant and what it costs; a bad file or flag value
// stops the daemon with exit 2 before it joins the bus.
TEST(Ephemeris, AnEopTableThatDoesNotCoverTheTrackIsSaidInOneWarnEventAndABadOneIsRefused) {
  constexpr int kDomain = 187;
  Stack st(kDomain, "eop");
  const fs::path eop = default_deploy_dir() / "eop" / "finals2000A-excerpt.txt";
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["duration_s"] = 60.0;
  sc["start_utc"] = "2026-12-23T10:00:00Z";  // between the excerpt's 2026 and 2027 runs of days
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  std::ofstream(st.dir() / "bad.txt") << "17 1 1 57754.00 I  0.08x504 0.000028\n";
  for (const auto& [path, why] : {std::pair{(st.dir() / "bad.txt").string(), "--eop: bad.txt line 1: PM-x (columns 19-27)"},
                                  std::pair{(st.dir() / "absent.txt").string(), "--eop: cannot read"}}) {
    const pid_t bad = st.start("lmt-ephemeris", {"--mode", "lockstep", "--scenario", file.string(), "--eop", path}, "bad");
    EXPECT_EQ(st.wait_exit(bad, 10), 2) << st.log("bad");
    EXPECT_NE(st.log("bad").find(why), std::string::npos) << st.log("bad");
  }
  Observer obs(kDomain);
  st.start("lmt-ephemeris", {"--mode", "lockstep", "--scenario", file.string(), "--eop", eop.string()});
  ASSERT_TRUE(obs.wait_event("eop_fallback", 20)) << obs.event_text() << st.log("lmt-ephemeris");
  const auto e = obs.event("eop_fallback");
  EXPECT_EQ(e->source, "lmt-ephemeris");
  EXPECT_EQ(e->severity, static_cast<int>(lmt_EVENT_WARNING));
  EXPECT_NE(e->text.find("finals2000A-excerpt.txt does not cover 2026-12-23T10:00:00Z"), std::string::npos) << e->text;
  EXPECT_NE(e->text.find("arcsec on the sky"), std::string::npos) << e->text;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(obs.event_count("eop_fallback"), 1u) << obs.event_text();
  EXPECT_TRUE(st.wait_log("lmt-ephemeris", "EOP finals2000A-excerpt.txt: 107 days with values"));
}

// ---- the pointing model (issue 27) ---------------------------------------------------------------

// site.json's "pointing_model": lmt-ephemeris's TrackReference carries the axis angles, the batch's
// observed place of each sample through the library's forward map (to 1e-9 rad: the sample is that
// place, the forward map is explicit), shifted from the sky by the model's prediction; the model's
// name is said in an INFO Event.
TEST(Ephemeris, APointingModelInSiteJsonShiftsTheTrackReferenceByItsPrediction) {
  constexpr int kDomain = 188;
  Stack st(kDomain, "pointing-model");
  const auto cfg = copy_deploy_config(st.dir() / "config");
  const Json model{{"name", "stack test"},
                   {"terms", {{"IA", 45.0}, {"IE", -30.0}, {"CA", 12.0}, {"AN", 15.0}, {"AW", -10.0}, {"TF", 20.0}}}};
  Json site = load_json_file(cfg / "site.json");
  site["pointing_model"] = "model.json";
  std::ofstream(cfg / "site.json") << site.dump(2);
  std::ofstream(cfg / "model.json") << model.dump(2);
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["duration_s"] = 30.0;
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);

  Observer obs(kDomain);
  bus::Bus bus(kDomain, false);
  dds::Reader<lmt_TrackReference> refs(bus.participant, bus.track_reference(), dds::qos::track_reference_reader());
  st.start("lmt-ephemeris", {"--mode", "lockstep", "--config-dir", cfg.string(), "--scenario", file.string()});
  // The scenario's first 20 s (--horizon) are published at once, before any SimClock.
  std::map<std::uint64_t, Eigen::Vector2d> got;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (got.size() < 200 && std::chrono::steady_clock::now() < end) {
    refs.take_each([&](const lmt_TrackReference& r) { got[r.seq] = {r.q[0], r.q[1]}; });
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_GE(got.size(), 200u) << st.log("lmt-ephemeris");
  ASSERT_TRUE(obs.wait_event("pointing_model", 5)) << obs.event_text();
  EXPECT_NE(obs.event("pointing_model")->text.find("pointing model 'stack test' (6 terms)"), std::string::npos)
      << obs.event_text();

  // The batch's sky (deploy/config has no model) and the library's forward map of it.
  const auto sky = config::make_reference(config::Scenario::from_json(sc, "scenario.json"), env());
  const astro::PointingModel m = astro::PointingModel::from_json(model, "model.json");
  double worst = 0, shift = 0;
  for (const auto& [k, q] : got) {
    ASSERT_LT(k, sky.samples().size());
    const Eigen::Vector2d& s = sky.samples()[k].q;
    const astro::AzEl a = m.sky_to_axis({s[0], s[1]});
    worst = std::max({worst, std::abs(std::remainder(q[0] - a.az_rad, 2 * std::numbers::pi)),
                      std::abs(q[1] - a.el_rad)});
    shift = std::max(shift, std::hypot(std::remainder(q[0] - s[0], 2 * std::numbers::pi) * std::cos(s[1]), q[1] - s[1]));
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(shift * astro::kArcsecPerRad, 30.0);
  std::printf("pointing model in the ephemeris: %zu samples, the axis angles within %.2e rad of the forward map, "
              "%.1f arcsec from the sky\n",
              got.size(), worst, shift * astro::kArcsecPerRad);
}

// `lmtctl pointing load` and `pointing sync` on a tracking stack (lockstep at 2x, quick slews),
// recorded by lmt-telemetry:
//   * a model loaded while tracking: the ack COMPLETE once the axis controller has adopted it
//     (ControllerStatus.pointing_model), the track restarted with it (an INFO Event), and back on
//     target the reference is the model's forward map of the star's observed place (< 1");
//   * a bad model is refused naming its term, and the model in force stays;
//   * a sync refused with an operator offset in force, saying what to do;
//   * a sync 60" north of the star: IA and IE change, the mount stays on the star (its axis
//     angles the old model's forward map, < 1.5"), and the sky readout reads the synced place;
//   * the record holds the three models in force (site.json's, the load, the sync) and the
//     ControllerStatus rows naming the loaded one; lmt-report lists its three tracks by target and
//     UTC, each acquired and on target, the second with the offset's steps in its on-sky error.
TEST(Ephemeris, APointingModelLoadedWhileTrackingRestartsTheTrackAndASyncIsAnIndexCorrection) {
  constexpr int kDomain = 190;
  const std::string name = star_up_now(35, 70);
  ASSERT_FALSE(name.empty());
  Stack st(kDomain, "pointing-load");
  const auto cfg = copy_deploy_config(st.dir() / "config");
  Json t = load_json_file(cfg / "telescope.json");
  t["limits"]["v_max_deg_s"] = {20.0, 20.0};
  t["limits"]["a_max_deg_s2"] = {20.0, 20.0};
  t["limits"]["j_max_deg_s3"] = {100.0, 100.0};
  std::ofstream(cfg / "telescope.json") << t.dump(2);
  Observer obs(kDomain);
  const fs::path db = st.dir() / "run.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  st.start("lmt-plant", {"--mode", "lockstep", "--config-dir", cfg.string(), "--lockstep-rate", "2000"});
  st.start("lmt-ephemeris", {"--mode", "lockstep", "--config-dir", cfg.string()});
  st.start("lmt-axis-controller", {"--mode", "lockstep", "--config-dir", cfg.string()});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.pointing_model == "none" && l.pointing_model_id > 0; }, 10))
      << "the axis controller has not adopted the ephemeris's first PointingModelState: '" << obs.last().pointing_model
      << "'\n" << st.log("lmt-axis-controller");
  const std::int64_t first_id = obs.last().pointing_model_id;

  auto r = st.lmtctl({"track", "--star", name});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  r = st.lmtctl({"--timeout", "120", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-axis-controller");
  const std::uint64_t track_before = obs.last().track_id;

  const Json model{{"name", "night 1"}, {"terms", {{"IA", 40.0}, {"IE", -25.0}, {"CA", 10.0}, {"AN", 8.0}}}};
  std::ofstream(st.dir() / "model.json") << model.dump(2);
  r = st.lmtctl({"--timeout", "30", "pointing", "load", (st.dir() / "model.json").string()});
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  EXPECT_NE(r.out.find("COMPLETE"), std::string::npos) << r.out;
  EXPECT_EQ(obs.last().pointing_model, "night 1");
  EXPECT_GT(obs.last().pointing_model_id, first_id);
  ASSERT_TRUE(obs.wait_event("pointing_model", 5)) << obs.event_text();
  EXPECT_NE(obs.event("pointing_model")->text.find("restarted with it as track"), std::string::npos)
      << obs.event_text();
  ASSERT_TRUE(obs.wait([&](const Observer::Last& l) { return l.track_id > track_before; }, 5));
  r = st.lmtctl({"--timeout", "60", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const astro::Star& star = env().catalogue.find(name);
  const astro::PointingModel m1 = astro::PointingModel::from_json(model, "model.json");
  astro::ErfaObserver place(env().site);
  auto off = [](const Eigen::Vector2d& q, const astro::AzEl& a) {
    return std::hypot(std::remainder(q[0] - a.az_rad, 2 * std::numbers::pi) * std::cos(a.el_rad), q[1] - a.el_rad) *
           astro::kArcsecPerRad;
  };
  auto l = obs.last();
  astro::HorizontalPlace p = place.observe(star, l.status_t_ns);
  const double ref_vs_model = off(l.ref, m1.sky_to_axis({p.az_rad, p.alt_rad}));
  const double ref_vs_sky = off(l.ref, {p.az_rad, p.alt_rad});
  std::printf("after pointing load: the reference %.3f\" from the model's forward map of %s, %.1f\" from its sky\n",
              ref_vs_model, name.c_str(), ref_vs_sky);
  EXPECT_LT(ref_vs_model, 1.0);
  EXPECT_GT(ref_vs_sky, 30.0);

  // A bad model: refused naming the term; the model in force stays.
  std::ofstream(st.dir() / "bad.json") << R"({"name": "bad", "terms": {"IB": 3}})";
  r = st.lmtctl({"pointing", "load", (st.dir() / "bad.json").string()});
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE((r.out + r.err).find("'IB'"), std::string::npos) << r.out << r.err;
  EXPECT_EQ(obs.last().pointing_model, "night 1");

  // A sync with an offset in force is refused, saying what to do.
  ASSERT_EQ(st.lmtctl({"offset", "--daz", "5", "--dalt", "0"}).status, 0);
  ASSERT_TRUE(obs.wait([](const Observer::Last& x) { return x.offset_arcsec[0] == 5; }, 5));
  r = st.lmtctl({"pointing", "sync", "--star", name});
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE((r.out + r.err).find("offset"), std::string::npos) << r.out << r.err;
  ASSERT_EQ(st.lmtctl({"offset", "--daz", "0", "--dalt", "0"}).status, 0);
  ASSERT_TRUE(obs.wait([](const Observer::Last& x) { return x.offset_arcsec.isZero(); }, 5));
  r = st.lmtctl({"--timeout", "60", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;

  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // settled, as for an exposure
  // The sync: the plate solve says the mount points 60" north of the star (ICRS).
  const double ra_deg = star.ra_rad / kRad, dec_deg = star.dec_rad / kRad + 60.0 / 3600.0;
  r = st.lmtctl({"--timeout", "30", "pointing", "sync", "--ra", fmt::format("{:.9f}", ra_deg), "--dec",
                 fmt::format("{:.9f}", dec_deg)});
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  EXPECT_EQ(obs.last().pointing_model.rfind("night 1 +sync ", 0), 0u) << obs.last().pointing_model;
  r = st.lmtctl({"--timeout", "60", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  l = obs.last();
  p = place.observe(star, l.status_t_ns);
  const double q_vs_star = off(l.q, m1.sky_to_axis({p.az_rad, p.alt_rad}));
  r = st.lmtctl({"status", "--json"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const Json sky = Json::parse(r.out).at("sky");
  const double dra = std::remainder(sky.at("ra_icrs_deg").get<double>() - ra_deg, 360.0) * std::cos(dec_deg * kRad) * 3600;
  const double ddec = (sky.at("dec_icrs_deg").get<double>() - dec_deg) * 3600;
  std::printf("after the sync: the axes %.3f\" from the old model's forward map of %s (the mount stayed); the "
              "readout %.3f\" from the synced place (RA %.3f\", Dec %.3f\"), model '%s'\n",
              q_vs_star, name.c_str(), std::hypot(dra, ddec), dra, ddec, sky.at("pointing_model").get<std::string>().c_str());
  EXPECT_LT(q_vs_star, 1.5);
  EXPECT_LT(std::hypot(dra, ddec), 1.5);  // on target (< 1") plus the annual parallax and proper motion (< 0.4")
  EXPECT_EQ(sky.at("pointing_model").get<std::string>(), obs.last().pointing_model);

  // The record: each model in force (site.json's, the load, the sync) and the status naming it.
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  EXPECT_EQ(query_int(db, "SELECT COUNT(*) FROM PointingModelState"), 3);
  EXPECT_EQ(query_int(db, "SELECT COUNT(*) FROM PointingModelState WHERE name = 'night 1' AND source LIKE 'pointing-load %'"), 1);
  EXPECT_EQ(query_int(db, "SELECT COUNT(*) FROM PointingModelState WHERE name LIKE 'night 1 +sync %' AND source LIKE 'pointing-sync %'"), 1);
  EXPECT_GT(query_int(db, "SELECT COUNT(*) FROM ControllerStatus WHERE pointing_model = 'night 1'"), 0);

  // The night report of that record: every track by target and UTC (the star's, restarted with
  // the loaded model, then the synced place's), each acquired and on target, its on-sky error.
  const CommandResult rep = sh(bin("lmt-report").string() + " --db " + db.string() + " --out " +
                                   (st.dir() / "report").string(),
                               st.dir());
  ASSERT_EQ(rep.status, 0) << rep.out << rep.err;
  const Json tracks = load_json_file(st.dir() / "report" / "tracks.json")["tracks"];
  ASSERT_EQ(tracks.size(), 3u) << tracks.dump(2);
  EXPECT_EQ(tracks[0]["target"], name);
  EXPECT_EQ(tracks[1]["target"], name);
  EXPECT_EQ(tracks[2]["target"].get<std::string>().rfind("RA ", 0), 0u) << tracks.dump(2);
  for (const auto& t : tracks) {
    EXPECT_TRUE(t["acquire_s"].is_number()) << t.dump();
    EXPECT_GT(t["on_target_fraction"].get<double>(), 0.5) << t.dump();
  }
  EXPECT_LT(tracks[0]["on_sky_rms_arcsec"].get<double>(), 1.0) << tracks[0].dump();
  EXPECT_LT(tracks[2]["on_sky_rms_arcsec"].get<double>(), 1.0) << tracks[2].dump();
  // The second carried the 5" offset and its removal: the steps show in its error.
  EXPECT_GT(tracks[1]["on_sky_max_arcsec"].get<double>(), 2.0) << tracks[1].dump();
  std::printf("night report: %s\n", tracks.dump().c_str());
  // The longest one is measured at the top; each other one has its own report, linked from the table.
  const std::string md = read_file(st.dir() / "report" / "report.md");
  int own = 0;
  for (const auto& t : tracks) {
    const std::string id = std::to_string(t["id"].get<std::uint64_t>());
    if (!fs::exists(st.dir() / "report" / "tracks" / id / "report.md")) continue;
    ++own;
    EXPECT_NE(md.find("[report](tracks/" + id + "/report.md)"), std::string::npos) << id;
    EXPECT_TRUE(fs::exists(st.dir() / "report" / "tracks" / id / "metrics.json")) << id;
  }
  EXPECT_EQ(own, 2);
  const CommandResult by_target = sh(bin("lmt-report").string() + " --db " + db.string() + " --out " +
                                         (st.dir() / "report2").string() + " --track '" +
                                         tracks[2]["target"].get<std::string>() + "'",
                                     st.dir());
  EXPECT_EQ(by_target.status, 0) << by_target.out;
}

// ---- the weather (issue 27 item 2) -----------------------------------------------------------------

// lmt-weather reads a station's FIFO and publishes Weather; lmt-ephemeris refracts with it: every
// TrackReference altitude published while the station reports is ERFA's observed place with the
// station's atmosphere (to 1e-9 rad; 1000 hPa and -20 C bend about 20" more than site.json's
// 810 hPa and 15 C at these altitudes). A bad line is refused by lmt-weather naming its field; no
// sample for weather_stale_s (3 s here) and the ephemeris says weather_stale and refracts with
// site.json's values again; a new sample brings weather_back. No axis controller: the ephemeris
// needs only the plant's SimClock, and the test does not hang on a realtime loop.
TEST(Weather, AStationsPressureReachesTheReferenceAndAStaleOneFallsBackWithAnEvent) {
  constexpr int kDomain = 189;
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty()) << "no catalogue star between 35 and 70 deg now";
  Stack st(kDomain, "weather");
  const auto cfg = copy_deploy_config(st.dir() / "config");
  Json site = load_json_file(cfg / "site.json");
  ASSERT_TRUE(site.at("refraction").get<bool>()) << "the live stack refracts as shipped";
  site["weather_stale_s"] = 3.0;
  std::ofstream(cfg / "site.json") << site.dump(2);
  const fs::path fifo = st.dir() / "station.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);

  Observer obs(kDomain);
  bus::Bus bus(kDomain, false);
  dds::Reader<lmt_TrackReference> refs(bus.participant, bus.track_reference(), dds::qos::track_reference_reader());
  const fs::path db = st.dir() / "run.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "realtime", "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  st.start("lmt-weather", {"--config-dir", cfg.string(), "--station", "mast", "--source", fifo.string()});
  ASSERT_TRUE(st.wait_log("lmt-weather", "ready")) << st.log("lmt-weather");
  const int station = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK);
  ASSERT_GE(station, 0);
  std::mutex write_mutex;
  const auto say = [&](const std::string& line) {
    const std::string l = line + "\n";
    std::lock_guard<std::mutex> lock(write_mutex);
    return ::write(station, l.data(), l.size()) == static_cast<ssize_t>(l.size());
  };
  ASSERT_TRUE(say("2026-12-24T03:00:00Z,1500,10,0.3,2"));  // refused by lmt-weather, naming the field
  ASSERT_TRUE(obs.wait_event("weather_refused", 10)) << obs.event_text() << st.log("lmt-weather");
  EXPECT_EQ(obs.event("weather_refused")->source, "lmt-weather");
  EXPECT_NE(obs.event("weather_refused")->text.find("line 1: pressure_hpa: 1500 is outside [400, 1100]"),
            std::string::npos)
      << obs.event_text();
  // The station: a sample every 0.5 s while `feeding`.
  std::atomic<bool> feeding{true}, done{false};
  std::thread feeder([&] {
    while (!done) {
      if (feeding) {
        bus::Weather w;
        w.t_ns = Clock::wall_now();
        w.pressure_hpa = 1000;
        w.temperature_c = -20;
        w.relative_humidity = 0.5;
        say(weather::format_line(w));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
  });
  struct Stop {
    std::atomic<bool>& done;
    std::thread& t;
    int fd;
    ~Stop() {
      done = true;
      t.join();
      ::close(fd);
    }
  } stop{done, feeder, station};
  st.start("lmt-plant", {"--mode", "realtime", "--config-dir", cfg.string()});
  st.start("lmt-ephemeris", {"--mode", "realtime", "--config-dir", cfg.string(), "--horizon", "1"});
  ASSERT_TRUE(obs.wait_event("weather_used", 20)) << obs.event_text() << st.log("lmt-ephemeris");
  EXPECT_NE(obs.event("weather_used")->text.find("station mast (pipe:" + fifo.string() + "): 1000.0 hPa, -20.0 C, 50 %"),
            std::string::npos)
      << obs.event_text();
  const CommandResult r = st.lmtctl({"--timeout", "3", "--no-wait", "track", "--star", star});
  EXPECT_NE(r.out.find("ACCEPTED by lmt-ephemeris"), std::string::npos) << r.out << r.err << st.log("lmt-ephemeris");

  // The references against ERFA's observed place with either atmosphere.
  const astro::Star target = env().catalogue.find(star);
  astro::Site with = env().site, without = env().site;
  with.pressure_hpa = 1000;
  with.temperature_c = -20;
  with.relative_humidity = 0.5;
  const auto collect = [&](double seconds) {
    std::vector<std::pair<TimeNs, double>> got;
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
      refs.take_each([&](const lmt_TrackReference& s) { got.push_back({s.t_ns, s.q[1]}); });
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return got;
  };
  const auto off_by = [&](const std::vector<std::pair<TimeNs, double>>& got, const astro::Site& s) {
    double worst = 0;
    for (const auto& [t, alt] : got)
      worst = std::max(worst, std::abs(alt - astro::ErfaObserver::observe_direct(target, s, t).alt_rad));
    return worst;
  };
  const auto fresh = collect(2.0);
  ASSERT_GE(fresh.size(), 15u) << st.log("lmt-ephemeris");
  EXPECT_LT(off_by(fresh, with), 1e-9);
  // At least the refraction difference the two atmospheres predict at these altitudes (eraRefco,
  // R = A tan z + B tan^3 z): 7" at 70 deg, 19" at 45 deg.
  double a1 = 0, b1 = 0, a0 = 0, b0 = 0, predicted = 1e9;
  eraRefco(with.pressure_hpa, with.temperature_c, with.relative_humidity, with.wavelength_um, &a1, &b1);
  eraRefco(without.pressure_hpa, without.temperature_c, without.relative_humidity, without.wavelength_um, &a0, &b0);
  for (const auto& [t, alt] : fresh) {
    const double tz = std::tan(std::numbers::pi / 2 - alt);
    predicted = std::min(predicted, std::abs((a1 - a0) * tz + (b1 - b0) * tz * tz * tz) * astro::kArcsecPerRad);
  }
  EXPECT_GT(off_by(fresh, without) * astro::kArcsecPerRad, 0.9 * predicted);
  EXPECT_GT(predicted, 5.0);
  // Stale: the station silent for 3 s.
  feeding = false;
  ASSERT_TRUE(obs.wait_event("weather_stale", 10)) << obs.event_text();
  const auto stale = *obs.event("weather_stale");
  EXPECT_EQ(stale.source, "lmt-ephemeris");
  EXPECT_EQ(stale.severity, static_cast<int>(lmt_EVENT_WARNING));
  EXPECT_NE(stale.text.find("stale after 3 s"), std::string::npos) << stale.text;
  EXPECT_NE(stale.text.find("site.json's standard atmosphere (810.0 hPa, 15.0 C)"), std::string::npos) << stale.text;
  std::vector<std::pair<TimeNs, double>> after;
  for (const auto& s : collect(2.5))  // computed after the Event: past its instant plus the 1 s horizon
    if (s.first > stale.t_ns + 1'200'000'000) after.push_back(s);
  ASSERT_GE(after.size(), 5u) << st.log("lmt-ephemeris");
  EXPECT_LT(off_by(after, without), 1e-9);
  // Back.
  feeding = true;
  ASSERT_TRUE(obs.wait_event("weather_back", 10)) << obs.event_text();
  EXPECT_EQ(obs.event_count("weather_used"), 1u) << obs.event_text();
  std::printf("weather in the ephemeris: %zu fresh samples within %.1e rad of 1000 hPa/-20 C (%.1f\" from site.json's), "
              "%zu stale ones within %.1e rad of site.json's\n",
              fresh.size(), off_by(fresh, with), off_by(fresh, without) * astro::kArcsecPerRad, after.size(),
              off_by(after, without));
  // The recorder records the weather: the station's samples, by station.
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  const std::int64_t recorded = query_int(db, "SELECT COUNT(*) FROM Weather WHERE station = 'mast' AND pressure_hpa = 1000");
  std::printf("the record holds %lld Weather rows of station mast at 1000 hPa\n", static_cast<long long>(recorded));
  EXPECT_GE(recorded, 5);
}

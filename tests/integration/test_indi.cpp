// indi_lmt_telescope under a real indiserver (port 17600, unix socket /tmp/indiserver-17600), driven
// by INDI's own command-line clients (indi_setprop, indi_eval, indi_getprop, each under an outer
// `timeout`), against the stack on DDS domain 40 in lockstep (no wall-clock deadlines: a loaded
// host slows it down instead of faulting it). One stack and one indiserver are shared by
// the cases, run in order in one process; each case starts from a mount at rest, unparked and
// without an emergency stop. A raw INDI connection records what clients receive (states and
// messages). Slews use faster limits than the shipped ones (20 deg/s) so the cases take seconds.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <regex>

#include "astro/observer.hpp"
#include "stack_support.hpp"
#include "util/config.hpp"
#include "util/time.hpp"

namespace lmt::testing {
namespace {

constexpr int kDomain = 40;
constexpr int kPort = 17600;
const char* const kMode = "lockstep";
// Lockstep at twice the wall's pace at most: a client sees a slew take its time (an abort
// comes during it) and the sky move at a rate a person would, however fast the host is.
const char* const kLockstepRate = "2000";
constexpr double kArcsec = kRad / 3600;
const Eigen::Vector2d kParkDeg{20.0, 60.0};

/// Everything an INDI client receives from the server, as text (a thread reads the socket).
class Sniffer {
 public:
  explicit Sniffer(int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    for (int i = 0; i < 100 && ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const std::string hello = "<getProperties version='1.7'/>\n";
    if (::send(fd_, hello.data(), hello.size(), 0) < 0) ADD_FAILURE() << "cannot talk to indiserver";
    timeval tv{0, 100000};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    thread_ = std::thread([this] {
      char buf[65536];
      while (!stop_) {
        const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
        if (n > 0) {
          std::lock_guard<std::mutex> l(m_);
          text_.append(buf, static_cast<std::size_t>(n));
        } else if (n == 0) {
          break;
        }
      }
    });
  }
  ~Sniffer() {
    stop_ = true;
    thread_.join();
    ::close(fd_);
  }
  std::size_t mark() {
    std::lock_guard<std::mutex> l(m_);
    return text_.size();
  }
  std::string since(std::size_t mark) {
    std::lock_guard<std::mutex> l(m_);
    return text_.substr(std::min(mark, text_.size()));
  }
  /// The states a property was sent with since `mark`, in order (consecutive repeats merged).
  std::vector<std::string> states(const std::string& property, std::size_t mark) {
    const std::string t = since(mark);
    const std::regex re("name=\"" + property + "\"\\s+state=\"(\\w+)\"");
    std::vector<std::string> out;
    for (auto it = std::sregex_iterator(t.begin(), t.end(), re); it != std::sregex_iterator(); ++it)
      if (out.empty() || out.back() != (*it)[1].str()) out.push_back((*it)[1].str());
    return out;
  }
  /// states(), once its last one is `last` (the sniffer's connection may lag indi_eval's), at most 3 s.
  std::vector<std::string> states_ending(const std::string& property, std::size_t mark, const std::string& last) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    auto seq = states(property, mark);
    while ((seq.empty() || seq.back() != last) && std::chrono::steady_clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      seq = states(property, mark);
    }
    return seq;
  }
  /// The driver's messages since `mark` (message="..." attributes), one a line.
  std::string messages(std::size_t mark) {
    const std::string t = since(mark);
    const std::regex re("message=\"([^\"]*)\"");
    std::string out;
    for (auto it = std::sregex_iterator(t.begin(), t.end(), re); it != std::sregex_iterator(); ++it)
      out += (*it)[1].str() + "\n";
    return out;
  }
  bool wait_message(const std::string& needle, std::size_t mark, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (messages(mark).find(needle) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }

 private:
  int fd_ = -1;
  std::mutex m_;
  std::string text_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// indiserver with the driver, in a process group of its own (the driver is its child), killed by
/// that group's id.
class IndiServer {
 public:
  IndiServer(const fs::path& dir, const fs::path& config) : socket_("/tmp/indiserver-" + std::to_string(kPort)) {
    fs::remove(socket_);
    const fs::path home = dir / "home";
    fs::create_directories(home);
    const std::string driver = bin("indi_lmt_telescope").string(), port = std::to_string(kPort);
    pid_ = spawn({"indiserver", "-v", "-p", port, "-u", socket_, driver}, dir / "indiserver.log", [&] {
      ::setpgid(0, 0);  // the server and its driver in a group of their own
      ::setenv("HOME", home.c_str(), 1);
      ::setenv("LMT_DOMAIN", std::to_string(kDomain).c_str(), 1);
      ::setenv("LMT_MOUNT_ID", "lmt1", 1);
      ::setenv("LMT_CONFIG", config.c_str(), 1);
    });
    ::setpgid(pid_, pid_);
  }
  ~IndiServer() {
    ::kill(-pid_, SIGTERM);
    for (int i = 0; i < 60 && ::waitpid(pid_, nullptr, WNOHANG) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ::kill(-pid_, SIGKILL);  // the driver too, if it outlived the server
    ::waitpid(pid_, nullptr, 0);
    fs::remove(socket_);
  }

 private:
  std::string socket_;
  pid_t pid_ = -1;
};

struct Shared {
  std::unique_ptr<Stack> st;
  fs::path cfg;
  std::map<std::string, pid_t> daemons;
  std::unique_ptr<Observer> obs;
  std::unique_ptr<IndiServer> server;
  std::unique_ptr<Sniffer> sniff;
};
Shared* g = nullptr;

void start_daemons() {
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    g->daemons[d] = g->st->start(d, std::string(d) == "lmt-plant"
                                         ? std::vector<std::string>{"--mode", kMode, "--config-dir", g->cfg.string(),
                                                                    "--lockstep-rate", kLockstepRate}
                                         : std::vector<std::string>{"--mode", kMode, "--config-dir", g->cfg.string()});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(g->st->wait_log(d, "ready")) << d << ":\n" << g->st->log(d);
}

std::string port_flag() { return " -h localhost -p " + std::to_string(kPort); }

/// indi_setprop with its type (sent without waiting for the definitions).
void setprop(const std::string& type, const std::string& spec) {
  const auto r = sh("timeout 10 indi_setprop" + port_flag() + " " + type + " '" + spec + "'", g->st->dir());
  ASSERT_EQ(r.status, 0) << spec << ": " << r.out << r.err;
}

/// indi_eval -w of an expression, bounded by an outer timeout (indi_eval's -t restarts on every update).
bool eval_wait(const std::string& expr, int timeout_s) {
  const auto r = sh("timeout " + std::to_string(timeout_s) + " indi_eval" + port_flag() + " -t 0 -w '" + expr + "'",
                    g->st->dir());
  return r.status == 0;
}

std::map<std::string, std::string> getprop(const std::string& spec) {
  const auto r = sh("timeout 10 indi_getprop" + port_flag() + " -t 3 '" + spec + "'", g->st->dir());
  std::map<std::string, std::string> m;
  std::istringstream in(r.out);
  for (std::string line; std::getline(in, line);)
    if (const auto eq = line.find('='); eq != std::string::npos) m[line.substr(0, eq)] = line.substr(eq + 1);
  return m;
}
double number(const std::map<std::string, std::string>& m, const std::string& key) {
  const auto it = m.find(key);
  if (it == m.end()) {
    ADD_FAILURE() << key << " not in indi_getprop's answer";
    return NAN;
  }
  return std::stod(it->second);
}

/// The EQUATORIAL_EOD_COORD write of a JNow place.
std::string eod_spec(const astro::RaDec& jnow) {
  char spec[200];
  std::snprintf(spec, sizeof spec, "LMT.EQUATORIAL_EOD_COORD.RA;DEC=%.12f;%.12f", jnow.ra_rad / kRad / 15,
                jnow.dec_rad / kRad);
  return spec;
}

std::string state_of(const std::string& prop) {
  static const char* names[] = {"Idle", "Ok", "Busy", "Alert"};
  for (int s = 0; s < 4; ++s)
    if (eval_wait("\"LMT." + prop + "._STATE\"==" + std::to_string(s), 4)) return names[s];
  return "?";
}

/// Separation of two places (rad).
double separation(double az1, double alt1, double az2, double alt2) {
  return std::hypot(std::remainder(az1 - az2, 2 * M_PI) * std::cos(alt2), alt1 - alt2);
}

class Indi : public ::testing::Test {
 public:
  static void SetUpTestSuite() {
    g = new Shared;
    g->st = std::make_unique<Stack>(kDomain, "indi");
    // Faster slews than the shipped limits, and a park position of the test's (read by the driver
    // from the same configuration).
    g->cfg = copy_deploy_config(g->st->dir() / "config");
    Json t = load_json_file(g->cfg / "telescope.json");
    t["limits"]["v_max_deg_s"] = {20.0, 20.0};
    t["limits"]["a_max_deg_s2"] = {20.0, 20.0};
    t["limits"]["j_max_deg_s3"] = {100.0, 100.0};
    t["limits"]["park"] = {{"az_deg", kParkDeg[0]}, {"alt_deg", kParkDeg[1]}};
    std::ofstream(g->cfg / "telescope.json") << t.dump(2);
    g->obs = std::make_unique<Observer>(kDomain);
    start_daemons();
    g->server = std::make_unique<IndiServer>(g->st->dir(), g->cfg);
    g->sniff = std::make_unique<Sniffer>(kPort);
  }
  static void TearDownTestSuite() {
    g->sniff.reset();
    g->server.reset();
    g->obs.reset();
    g->st.reset();
    delete g;
    g = nullptr;
  }

 protected:
  void SetUp() override {
    ASSERT_NE(g->sniff, nullptr);
    if (!eval_wait("\"LMT.CONNECTION.CONNECT\"==1", 2)) {
      setprop("-s", "LMT.CONNECTION.CONNECT=On");
      ASSERT_TRUE(eval_wait("\"LMT.CONNECTION.CONNECT\"==1", 15)) << g->st->log("indiserver")
                                                                   << read_file(g->st->dir() / "indiserver.log");
    }
    // At rest, unparked, no emergency stop, no fault.
    auto l = g->obs->last();
    if (l.estop || l.mode == "FAULT") {
      if (l.mode == "FAULT") std::printf("the previous case left the mount in FAULT:\n%s", g->obs->event_text().c_str());
      g->st->lmtctl({"reset"});
    }
    if (l.parked) g->st->lmtctl({"--timeout", "30", "unpark"});
    if (l.mode == "SLEWING" || l.mode == "TRACKING") g->st->lmtctl({"--timeout", "30", "stop"});
    ASSERT_TRUE(g->obs->wait([](const Observer::Last& x) { return x.mode == "HOLDING" || x.mode == "IDLE"; }, 20))
        << g->obs->last().mode;
    ASSERT_TRUE(at_rest(20)) << g->obs->last().qd.transpose() / kArcsec << " arcsec/s";
  }
  /// Waits until both axes move slower than 1"/s.
  static bool at_rest(double timeout_s) {
    return g->obs->wait([](const Observer::Last& x) { return x.qd.cwiseAbs().maxCoeff() < kArcsec; }, timeout_s);
  }
  void TearDown() override {
    if (HasFailure()) {
      const std::string log = read_file(g->st->dir() / "indiserver.log");
      std::fprintf(stderr, "indiserver and driver log (end):\n%s\n", log.substr(log.size() > 6000 ? log.size() - 6000 : 0).c_str());
    }
  }
  Sniffer& sniff() { return *g->sniff; }
  Observer& obs() { return *g->obs; }
};

TEST_F(Indi, AGotoOfAStarUpNowInJNowTracksItOnTargetWithinOneArcsecOfTheEphemerisOwnTrack) {
  astro::ErfaObserver place(env().site);
  const std::string name = star_up_now(35, 70);
  ASSERT_FALSE(name.empty());
  const astro::Star& star = env().catalogue.find(name);
  const astro::RaDec jnow = astro::jnow_from_icrs(star, Clock::wall_now());
  std::printf("%s: ICRS %.6f / %.6f deg, JNow %.6f h / %.6f deg\n", name.c_str(), star.ra_rad / kRad,
              star.dec_rad / kRad, jnow.ra_rad / kRad / 15, jnow.dec_rad / kRad);

  const std::size_t mark = sniff().mark();
  setprop("-s", "LMT.ON_COORD_SET.TRACK=On");
  const std::string spec = eod_spec(jnow);
  setprop("-n", spec);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==1", 60))
      << state_of("EQUATORIAL_EOD_COORD") << "\n" << sniff().messages(mark) << obs().last().mode;
  const auto seq = sniff().states_ending("EQUATORIAL_EOD_COORD", mark, "Ok");
  std::string seq_text;
  for (const auto& s : seq) seq_text += s + " ";
  std::printf("EQUATORIAL_EOD_COORD states: %s\n", seq_text.c_str());
  ASSERT_GE(seq.size(), 2u);
  EXPECT_EQ(seq.back(), "Ok");
  EXPECT_NE(std::find(seq.begin(), seq.end(), "Busy"), seq.end());
  EXPECT_EQ(std::find(seq.begin(), seq.end(), "Alert"), seq.end()) << sniff().messages(mark);
  // Busy said when: the owner's ETA (the join's plan), with lmtctl's words (issue 23).
  EXPECT_NE(sniff().messages(mark).find("IN_PROGRESS by lmt-ephemeris, on target in ~"), std::string::npos)
      << sniff().messages(mark);

  // The stack: tracking, on target, on the star's observed place.
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "TRACKING" && x.on_target; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto l = obs().last();
  EXPECT_EQ(l.mode, "TRACKING");
  EXPECT_TRUE(l.on_target);
  const astro::HorizontalPlace want = place.observe(star, l.status_t_ns);
  const double d_ref = separation(l.ref[0], l.ref[1], want.az_rad, want.alt_rad) / kArcsec;
  std::printf("the stack's reference vs the ephemeris's own place of %s: %.4f arcsec; error %.3f / %.3f arcsec\n",
              name.c_str(), d_ref, l.err[0], l.err[1]);
  EXPECT_LT(d_ref, 1.0);
  EXPECT_LT(std::abs(l.err[0]), 1.0);
  EXPECT_LT(std::abs(l.err[1]), 1.0);

  // What the clients read: the mount's az/alt and its JNow, and TRACK_STATE on.
  // The readout is the status the driver held at its last poll (every 200 ms of wall time). In
  // lockstep the stack's time runs several times faster than the wall clock, so that lag is
  // seconds of the stack's time: wait for two polls after noting the stack's time, and the
  // readout's instant lies between that time (less 1 s of delivery jitter) and the read.
  const TimeNs t0 = obs().last().status_t_ns;
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const auto h = getprop("LMT.HORIZONTAL_COORD.*");
  const TimeNs t1 = obs().last().status_t_ns;
  const double az = number(h, "LMT.HORIZONTAL_COORD.AZ") * kRad, alt = number(h, "LMT.HORIZONTAL_COORD.ALT") * kRad;
  double d_h = 1e9;
  for (TimeNs t = t0 - kNsPerSecond; t <= t1; t += kNsPerSecond / 20) {
    const astro::HorizontalPlace p = place.observe(star, t);
    d_h = std::min(d_h, separation(az, alt, p.az_rad, p.alt_rad) / kArcsec);
  }
  std::printf("HORIZONTAL_COORD vs the star's place at the stack's time of the read: %.2f arcsec\n", d_h);
  EXPECT_LT(d_h, 2.0);
  const auto e = getprop("LMT.EQUATORIAL_EOD_COORD.*");
  const double d_eq = separation(number(e, "LMT.EQUATORIAL_EOD_COORD.RA") * 15 * kRad,
                                 number(e, "LMT.EQUATORIAL_EOD_COORD.DEC") * kRad, jnow.ra_rad, jnow.dec_rad) /
                      kArcsec;
  std::printf("EQUATORIAL_EOD_COORD vs the target's JNow: %.3f arcsec\n", d_eq);
  EXPECT_LT(d_eq, 2.0);
  EXPECT_TRUE(eval_wait("\"LMT.TELESCOPE_TRACK_STATE.TRACK_ON\"==1", 5));

  // A pointing offset while tracking, then none.
  setprop("-n", "LMT.LMT_OFFSET.DAZ;DALT=20;-10");
  EXPECT_TRUE(eval_wait("\"LMT.LMT_OFFSET._STATE\"==1 && \"LMT.LMT_OFFSET.DAZ\"==20 && \"LMT.LMT_OFFSET.DALT\"==-10", 10))
      << state_of("LMT_OFFSET");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.offset_arcsec == Eigen::Vector2d(20, -10); }, 5));
  setprop("-n", "LMT.LMT_OFFSET.DAZ;DALT=0;0");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.offset_arcsec.isZero(); }, 5));

  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "TRACKING" && x.on_target; }, 10));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // settled, as for an exposure
  // SYNC, as a plate solve sends it: the mount is said to point 40" north of the star. The stack
  // makes it an index correction (pointing-sync): EQUATORIAL_EOD_COORD reads the synced place, and
  // the mount stays on the star's place (it keeps tracking, now the synced place by the new model).
  const std::size_t m2 = sniff().mark();
  setprop("-s", "LMT.ON_COORD_SET.SYNC=On");
  astro::RaDec synced = astro::jnow_from_icrs(star, Clock::wall_now());
  synced.dec_rad += 40 * kArcsec;
  setprop("-n", eod_spec(synced));
  EXPECT_TRUE(sniff().wait_message("Synced", m2, 10)) << sniff().messages(m2);
  setprop("-s", "LMT.ON_COORD_SET.TRACK=On");
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "TRACKING" && x.on_target; }, 10));
  EXPECT_NE(obs().last().pointing_model.find("+sync"), std::string::npos) << obs().last().pointing_model;
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const auto after = obs().last();
  const astro::HorizontalPlace still = place.observe(star, after.status_t_ns);
  const double q_vs_star = separation(after.q[0], after.q[1], still.az_rad, still.alt_rad) / kArcsec;
  const auto e2 = getprop("LMT.EQUATORIAL_EOD_COORD.*");
  const double d_sync = separation(number(e2, "LMT.EQUATORIAL_EOD_COORD.RA") * 15 * kRad,
                                   number(e2, "LMT.EQUATORIAL_EOD_COORD.DEC") * kRad, synced.ra_rad, synced.dec_rad) /
                        kArcsec;
  std::printf("after SYNC 40\" north: the axes %.3f\" from the star's place, EQUATORIAL_EOD_COORD %.3f\" from the "
              "synced place\n",
              q_vs_star, d_sync);
  EXPECT_LT(q_vs_star, 2.0);
  EXPECT_LT(d_sync, 2.0);
  // The next cases point by the sky without a model again: a model with no terms.
  std::ofstream(g->st->dir() / "zero-model.json") << R"({"name": "zero", "terms": {}})";
  const auto z = g->st->lmtctl({"--timeout", "30", "pointing", "load", (g->st->dir() / "zero-model.json").string()});
  ASSERT_EQ(z.status, 0) << z.out << z.err;

  // TRACK_STATE off stops tracking: Idle, and the mount holds.
  setprop("-s", "LMT.TELESCOPE_TRACK_STATE.TRACK_OFF=On");
  EXPECT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==0", 20)) << state_of("EQUATORIAL_EOD_COORD");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "HOLDING"; }, 5)) << obs().last().mode;
}

TEST_F(Indi, AnAbortDuringASlewLeavesItIdleAndTheMountHolds) {
  const auto start = obs().last().q;
  const double az = std::fmod(std::fmod(start[0] / kRad, 360.0) + 360.0 + 120.0, 360.0);
  const std::size_t mark = sniff().mark();
  char spec[200];
  std::snprintf(spec, sizeof spec, "LMT.HORIZONTAL_COORD.AZ;ALT=%.6f;%.6f", az, 45.0);
  setprop("-n", spec);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==2", 10)) << sniff().messages(mark);
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "SLEWING" && x.qd.norm() > 5 * kRad; }, 10));
  setprop("-s", "LMT.TELESCOPE_ABORT_MOTION.ABORT=On");
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==0", 20)) << state_of("EQUATORIAL_EOD_COORD");
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "HOLDING"; }, 5)) << obs().last().mode;
  ASSERT_TRUE(at_rest(10)) << obs().last().qd.transpose() / kArcsec << " arcsec/s";
  const auto held = obs().last().q;
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const auto later = obs().last();
  const double moved = (later.q - held).norm() / kArcsec;
  const double short_of = std::abs(std::remainder(later.q[0] / kRad - az, 360.0));
  std::printf("aborted %.1f deg short of the slew's azimuth; moved %.3f arcsec in the next second\n", short_of, moved);
  EXPECT_EQ(later.mode, "HOLDING");
  EXPECT_LT(moved, 1.0);
  EXPECT_GT(short_of, 5.0);
  EXPECT_EQ(state_of("TELESCOPE_ABORT_MOTION"), "Ok");
}

TEST_F(Indi, ASlewOfAStarStopsThereIdle) {
  const std::string name = star_up_now(35, 70);
  ASSERT_FALSE(name.empty());
  const astro::Star& star = env().catalogue.find(name);
  const astro::RaDec jnow = astro::jnow_from_icrs(star, Clock::wall_now());
  const std::size_t mark = sniff().mark();
  setprop("-s", "LMT.ON_COORD_SET.SLEW=On");
  const std::string spec = eod_spec(jnow);
  setprop("-n", spec);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==2", 10)) << sniff().messages(mark);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==0", 60)) << state_of("EQUATORIAL_EOD_COORD");
  const auto seq = sniff().states_ending("EQUATORIAL_EOD_COORD", mark, "Idle");
  EXPECT_EQ(std::find(seq.begin(), seq.end(), "Ok"), seq.end()) << "a SLEW does not track";
  EXPECT_EQ(std::find(seq.begin(), seq.end(), "Alert"), seq.end()) << sniff().messages(mark);
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "HOLDING"; }, 5)) << obs().last().mode;
  const auto l = obs().last();
  astro::ErfaObserver place(env().site);
  const astro::HorizontalPlace p = place.observe(star, l.status_t_ns);
  const double d = separation(l.q[0], l.q[1], p.az_rad, p.alt_rad) / kArcsec;
  std::printf("SLEW: holding %.1f arcsec from %s (the sky moves on by up to 15\"/s since arrival)\n", d,
              name.c_str());
  EXPECT_LT(d, 120.0);
  setprop("-s", "LMT.ON_COORD_SET.TRACK=On");
}

TEST_F(Indi, ParkIsBusyThenOkWithParkOnAtTheStacksParkPositionAndUnparkReleasesIt) {
  const auto pos = getprop("LMT.TELESCOPE_PARK_POSITION.*");
  EXPECT_DOUBLE_EQ(number(pos, "LMT.TELESCOPE_PARK_POSITION.PARK_AZ"), kParkDeg[0]);
  EXPECT_DOUBLE_EQ(number(pos, "LMT.TELESCOPE_PARK_POSITION.PARK_ALT"), kParkDeg[1]);
  const std::size_t mark = sniff().mark();
  setprop("-s", "LMT.TELESCOPE_PARK.PARK=On");
  ASSERT_TRUE(eval_wait("\"LMT.TELESCOPE_PARK._STATE\"==1 && \"LMT.TELESCOPE_PARK.PARK\"==1", 60))
      << state_of("TELESCOPE_PARK") << sniff().messages(mark);
  const auto seq = sniff().states_ending("TELESCOPE_PARK", mark, "Ok");
  ASSERT_FALSE(seq.empty());
  EXPECT_EQ(seq.front(), "Busy");
  EXPECT_EQ(seq.back(), "Ok");
  EXPECT_NE(sniff().messages(mark).find("IN_PROGRESS by lmt-axis-controller, parked in ~"), std::string::npos)
      << sniff().messages(mark);
  EXPECT_TRUE(obs().last().parked);
  // The stack's park position, reached (the last arcseconds settle after the park completes).
  auto off = [] {
    const auto l = g->obs->last();
    return separation(l.q[0], l.q[1], kParkDeg[0] * kRad, kParkDeg[1] * kRad) / kArcsec;
  };
  std::printf("%.3f arcsec from the configured park position when TELESCOPE_PARK turned Ok\n", off());
  EXPECT_TRUE(obs().wait([&](const Observer::Last&) { return off() < 1.0; }, 10)) << off() << " arcsec";
  std::printf("%.3f arcsec from it after settling\n", off());
  EXPECT_EQ(state_of("EQUATORIAL_EOD_COORD"), "Idle");

  setprop("-s", "LMT.TELESCOPE_PARK.UNPARK=On");
  ASSERT_TRUE(eval_wait("\"LMT.TELESCOPE_PARK._STATE\"==1 && \"LMT.TELESCOPE_PARK.UNPARK\"==1", 20))
      << state_of("TELESCOPE_PARK");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return !x.parked; }, 5));
}

TEST_F(Indi, AGotoBelowTheHorizonIsAlertWithTheStacksReasonAndNothingMoves) {
  const std::string name = star_down_now();
  ASSERT_FALSE(name.empty());
  const astro::RaDec jnow = astro::jnow_from_icrs(env().catalogue.find(name), Clock::wall_now());
  const auto before = obs().last();
  std::size_t mark = sniff().mark();
  const std::string spec = eod_spec(jnow);
  setprop("-s", "LMT.ON_COORD_SET.TRACK=On");
  setprop("-n", spec);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==3", 10)) << state_of("EQUATORIAL_EOD_COORD");
  ASSERT_TRUE(sniff().wait_message("below the altitude limit", mark, 5)) << sniff().messages(mark);
  std::printf("the driver's message: %s", sniff().messages(mark).c_str());
  EXPECT_NE(sniff().messages(mark).find("lmt-ephemeris"), std::string::npos);

  // Bad values: named with their range, nothing sent.
  mark = sniff().mark();
  setprop("-n", "LMT.EQUATORIAL_EOD_COORD.RA;DEC=1;95");
  EXPECT_TRUE(sniff().wait_message("EQUATORIAL_EOD_COORD.DEC = 95 is outside [-90, 90]", mark, 5))
      << sniff().messages(mark);
  setprop("-n", "LMT.LMT_OFFSET.DAZ;DALT=5000;0");
  EXPECT_TRUE(sniff().wait_message("LMT_OFFSET.DAZ = 5000 is outside [-3600, 3600]", mark, 5))
      << sniff().messages(mark);
  // The site and the time are the mount's.
  setprop("-n", "LMT.GEOGRAPHIC_COORD.LAT;LONG;ELEV=10;20;30");
  EXPECT_TRUE(sniff().wait_message("GEOGRAPHIC_COORD is the mount", mark, 5)) << sniff().messages(mark);
  setprop("-x", "LMT.TIME_UTC.UTC;OFFSET=2020-01-01T00:00:00;0");
  EXPECT_TRUE(sniff().wait_message("TIME_UTC is the stack", mark, 5)) << sniff().messages(mark);
  EXPECT_TRUE(eval_wait("\"LMT.TIME_UTC._STATE\"==3", 5));
  const std::string stack_now = format_utc_iso8601(obs().last().status_t_ns, 0);
  setprop("-x", "LMT.TIME_UTC.UTC;OFFSET=" + stack_now.substr(0, stack_now.size() - 1) + ";0");
  EXPECT_TRUE(eval_wait("\"LMT.TIME_UTC._STATE\"==1", 5)) << "the stack's own time is accepted";
  const auto site = getprop("LMT.GEOGRAPHIC_COORD.*");
  EXPECT_NEAR(number(site, "LMT.GEOGRAPHIC_COORD.LAT"), env().site.latitude_deg, 1e-6);
  // KStars's own site for the place (its city list: to about an arcminute) is within the tolerance:
  // Ok, and the message says which site the stack uses.
  char near_site[200];
  std::snprintf(near_site, sizeof near_site, "LMT.GEOGRAPHIC_COORD.LAT;LONG;ELEV=%.6f;%.6f;%.1f",
                env().site.latitude_deg + 0.0150, std::fmod(env().site.longitude_deg + 360.0, 360.0) - 0.0120,
                env().site.height_m + 120);
  setprop("-n", near_site);
  EXPECT_TRUE(eval_wait("\"LMT.GEOGRAPHIC_COORD._STATE\"==1", 5)) << state_of("GEOGRAPHIC_COORD");
  EXPECT_TRUE(sniff().wait_message("which the stack uses", mark, 5)) << sniff().messages(mark);
  EXPECT_NEAR(number(getprop("LMT.GEOGRAPHIC_COORD.*"), "LMT.GEOGRAPHIC_COORD.LAT"), env().site.latitude_deg, 1e-6);

  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const auto after = obs().last();
  const double moved = (after.q - before.q).norm() / kArcsec;
  std::printf("moved %.4f arcsec; mode %s -> %s\n", moved, before.mode.c_str(), after.mode.c_str());
  EXPECT_LT(moved, 1.0);
  EXPECT_EQ(after.mode, before.mode);
}

// Guiding as PHD2 and Ekos do it (INDI::GuiderInterface), and manual motion, while tracking a star:
// a TIMED_GUIDE pulse of N ms at GUIDE_RATE r moves EQUATORIAL_EOD_COORD by r x 15.041"/s x N/1000
// (of RA for W/E: on the sky times cos dec), in INDI's directions (north Dec+, east RA+), to 0.1"
// once settled; the property is Busy, then Idle at the stack's COMPLETE (GuideComplete). TELESCOPE_MOTION_NS at the Guide slew rate (1x)
// moves north while pressed and stops when released. TELESCOPE_INFO is the mirror's (mirror.json).
TEST_F(Indi, GuidePulsesMoveTheSkyPositionByRateTimesDurationAndManualMotionStopsWhenReleased) {
  const auto info = getprop("LMT.TELESCOPE_INFO.*");
  EXPECT_EQ(number(info, "LMT.TELESCOPE_INFO.TELESCOPE_APERTURE"), 500.0);
  EXPECT_EQ(number(info, "LMT.TELESCOPE_INFO.TELESCOPE_FOCAL_LENGTH"), 1000.0);
  const std::string name = star_up_now(35, 70);
  ASSERT_FALSE(name.empty());
  const astro::Star& star = env().catalogue.find(name);
  setprop("-s", "LMT.ON_COORD_SET.TRACK=On");
  setprop("-n", eod_spec(astro::jnow_from_icrs(star, Clock::wall_now())));
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==1", 60)) << state_of("EQUATORIAL_EOD_COORD");
  ASSERT_TRUE(obs().wait([](const Observer::Last& x) { return x.mode == "TRACKING" && x.on_target; }, 10));
  // The reported place, settled: the mean of three reads 0.25 s apart (the driver polls at 5 Hz).
  // Both elements named, so that indi_getprop returns once it has them (a wildcard waits for -t).
  const auto settled = [&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    double ra = 0, dec = 0;
    for (int i = 0; i < 3; ++i) {
      const auto r = sh("timeout 10 indi_getprop" + port_flag() +
                            " -t 3 'LMT.EQUATORIAL_EOD_COORD.RA' 'LMT.EQUATORIAL_EOD_COORD.DEC'",
                        g->st->dir());
      std::map<std::string, std::string> e;
      std::istringstream in(r.out);
      for (std::string line; std::getline(in, line);)
        if (const auto eq = line.find('='); eq != std::string::npos) e[line.substr(0, eq)] = line.substr(eq + 1);
      ra += number(e, "LMT.EQUATORIAL_EOD_COORD.RA") * 15 * 3600 / 3;  // arcsec of RA
      dec += number(e, "LMT.EQUATORIAL_EOD_COORD.DEC") * 3600 / 3;
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
    return Eigen::Vector2d(ra, dec);
  };
  setprop("-n", "LMT.GUIDE_RATE.GUIDE_RATE_WE;GUIDE_RATE_NS=0.5;0.5");
  const Eigen::Vector2d p0 = settled();
  const std::size_t mark = sniff().mark();
  setprop("-n", "LMT.TELESCOPE_TIMED_GUIDE_NS.TIMED_GUIDE_N;TIMED_GUIDE_S=2000;0");
  ASSERT_TRUE(sniff().wait_message("IN_PROGRESS by lmt-axis-controller", mark, 10)) << sniff().messages(mark);
  ASSERT_TRUE(eval_wait("\"LMT.TELESCOPE_TIMED_GUIDE_NS._STATE\"==0", 15)) << state_of("TELESCOPE_TIMED_GUIDE_NS")
                                                                            << sniff().messages(mark);
  const auto seq = sniff().states_ending("TELESCOPE_TIMED_GUIDE_NS", mark, "Idle");
  EXPECT_NE(std::find(seq.begin(), seq.end(), "Busy"), seq.end());
  const Eigen::Vector2d p1 = settled();
  const std::size_t mark_we = sniff().mark();
  setprop("-n", "LMT.TELESCOPE_TIMED_GUIDE_WE.TIMED_GUIDE_W;TIMED_GUIDE_E=0;1000");
  ASSERT_TRUE(sniff().wait_message("IN_PROGRESS by lmt-axis-controller", mark_we, 10)) << sniff().messages(mark_we);
  ASSERT_TRUE(eval_wait("\"LMT.TELESCOPE_TIMED_GUIDE_WE._STATE\"==0", 15)) << state_of("TELESCOPE_TIMED_GUIDE_WE");
  const Eigen::Vector2d p2 = settled();
  const double want_n = 0.5 * 15.041067 * 2.0, want_e = 0.5 * 15.041067 * 1.0;  // arcsec of Dec, of RA
  const double ra_drift = std::remainder(p1[0] - p0[0], 360.0 * 3600);
  std::printf("guide north 2000 ms at 0.5: Dec +%.3f\" (want %.3f), RA %+.3f\"; east 1000 ms at 0.5: RA %+.3f\" "
              "(want %.3f), Dec %+.3f\"\n",
              p1[1] - p0[1], want_n, ra_drift, std::remainder(p2[0] - p1[0], 360.0 * 3600), want_e, p2[1] - p1[1]);
  EXPECT_NEAR(p1[1] - p0[1], want_n, 0.1);
  EXPECT_NEAR(ra_drift * std::cos(star.dec_rad), 0.0, 0.1);
  EXPECT_NEAR(std::remainder(p2[0] - p1[0], 360.0 * 3600) * std::cos(star.dec_rad), want_e * std::cos(star.dec_rad), 0.1);
  EXPECT_NEAR(p2[1] - p1[1], 0.0, 0.1);
  EXPECT_NEAR(obs().last().guide_arcsec[1], want_n, 0.01);

  // Manual motion north at the Guide rate (1x): moves while pressed, stops when released.
  setprop("-s", "LMT.TELESCOPE_SLEW_RATE.1x=On");
  setprop("-s", "LMT.TELESCOPE_MOTION_NS.MOTION_NORTH=On");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  setprop("-s", "LMT.TELESCOPE_MOTION_NS.MOTION_NORTH=Off");
  ASSERT_TRUE(eval_wait("\"LMT.TELESCOPE_MOTION_NS._STATE\"==0", 10)) << state_of("TELESCOPE_MOTION_NS");
  const Eigen::Vector2d p3 = settled();
  const Eigen::Vector2d p4 = settled();
  std::printf("jog north at 1x for ~1.5 s: Dec +%.2f\"; after the release %+.3f\" in the next 2.25 s\n", p3[1] - p2[1],
              p4[1] - p3[1]);
  EXPECT_GT(p3[1] - p2[1], 5.0);
  EXPECT_NEAR(p4[1] - p3[1], 0.0, 0.1);
  EXPECT_EQ(obs().last().mode, "TRACKING");
}

TEST_F(Indi, TheLawSwitchesAndAnEmergencyStopAlertsUntilReset) {
  setprop("-s", "LMT.LMT_LAW.IDC=On");
  ASSERT_TRUE(eval_wait("\"LMT.LMT_LAW._STATE\"==1 && \"LMT.LMT_LAW.IDC\"==1", 10)) << state_of("LMT_LAW");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.controller == "idc"; }, 5)) << obs().last().controller;
  setprop("-s", "LMT.LMT_LAW.TIDA_PBC=On");
  ASSERT_TRUE(eval_wait("\"LMT.LMT_LAW._STATE\"==1 && \"LMT.LMT_LAW.TIDA_PBC\"==1", 10)) << state_of("LMT_LAW");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.controller == "tida-pbc"; }, 5));

  std::size_t mark = sniff().mark();
  setprop("-s", "LMT.LMT_SAFETY.ESTOP=On");
  ASSERT_TRUE(eval_wait("\"LMT.LMT_SAFETY._STATE\"==3 && \"LMT.EQUATORIAL_EOD_COORD._STATE\"==3", 10))
      << state_of("LMT_SAFETY") << sniff().messages(mark);
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return x.estop; }, 5));
  EXPECT_TRUE(sniff().wait_message("emergency stop latched", mark, 5)) << sniff().messages(mark);
  // Motion is refused while latched, with the stack's reason.
  mark = sniff().mark();
  setprop("-n", "LMT.HORIZONTAL_COORD.AZ;ALT=10;30");
  EXPECT_TRUE(sniff().wait_message("reset", mark, 5)) << sniff().messages(mark);
  EXPECT_TRUE(eval_wait("\"LMT.HORIZONTAL_COORD._STATE\"==3", 5)) << state_of("HORIZONTAL_COORD");

  setprop("-s", "LMT.LMT_SAFETY.RESET=On");
  ASSERT_TRUE(eval_wait("\"LMT.LMT_SAFETY._STATE\"==1 && \"LMT.EQUATORIAL_EOD_COORD._STATE\"==0", 10))
      << state_of("LMT_SAFETY") << state_of("EQUATORIAL_EOD_COORD");
  EXPECT_TRUE(obs().wait([](const Observer::Last& x) { return !x.estop; }, 5));
}

TEST_F(Indi, TheStackStoppedIsAlertAndRestartedIsReconnectedByItself) {
  std::size_t mark = sniff().mark();
  for (const char* d : {"lmt-axis-controller", "lmt-ephemeris", "lmt-plant"}) g->st->stop(g->daemons[d]);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==3", 15)) << state_of("EQUATORIAL_EOD_COORD");
  EXPECT_TRUE(sniff().wait_message("the LMT stack went away", mark, 5)) << sniff().messages(mark);
  EXPECT_TRUE(eval_wait("\"LMT.CONNECTION.CONNECT\"==1", 3));

  mark = sniff().mark();
  start_daemons();
  ASSERT_TRUE(sniff().wait_message("reconnected", mark, 20)) << sniff().messages(mark);
  ASSERT_TRUE(eval_wait("\"LMT.EQUATORIAL_EOD_COORD._STATE\"==0", 10)) << state_of("EQUATORIAL_EOD_COORD");
  // And it drives the mount again.
  setprop("-n", "LMT.HORIZONTAL_COORD.AZ;ALT=10;20");
  EXPECT_TRUE(eval_wait("\"LMT.HORIZONTAL_COORD._STATE\"==1", 30)) << state_of("HORIZONTAL_COORD")
                                                                  << sniff().messages(mark);
}

}  // namespace
}  // namespace lmt::testing

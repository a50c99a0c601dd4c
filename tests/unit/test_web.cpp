// lmt-web's API without transport (services/web: api, hub, sky): requests, errors, the token,
// the live stream's fan-out, the sky plot's path and limits.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <numbers>
#include <thread>

#include <fmt/format.h>

#include "astro/observer.hpp"
#include "client/format.hpp"
#include "util/config.hpp"
#include "util/time.hpp"
#include "web/api.hpp"
#include "web/hub.hpp"
#include "web/sky.hpp"

using namespace lmt;
using web::ApiError;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

/// The ApiError a body gets (status, field); fails the test when it is accepted.
std::pair<int, std::string> refusal(const std::string& body) {
  try {
    web::parse_command_request(body, "lmt1");
  } catch (const ApiError& e) {
    EXPECT_FALSE(std::string(e.what()).empty());
    return {e.status(), e.field()};
  }
  ADD_FAILURE() << "accepted: " << body;
  return {0, ""};
}

const astro::Catalogue& catalogue() {
  static const astro::Catalogue c = astro::Catalogue::load_default();
  return c;
}

}  // namespace

TEST(WebApi, ACommandRequestCarriesMountNameAndArgs) {
  const auto r = web::parse_command_request(R"({"mount": "lmt2", "name": "slew", "args": {"az_deg": 10}})", "lmt1");
  EXPECT_EQ(r.mount, "lmt2");
  EXPECT_EQ(r.name, "slew");
  EXPECT_EQ(r.args.dump(), R"({"az_deg":10})");
  const auto d = web::parse_command_request(R"({"name": "stop"})", "lmt1");
  EXPECT_EQ(d.mount, "lmt1");  // the default mount, empty args
  EXPECT_TRUE(d.args.is_object() && d.args.empty());
  for (const auto& n : client::operator_command_names())
    EXPECT_EQ(web::parse_command_request(R"({"name": ")" + n + R"("})", "lmt1").name, n);
}

TEST(WebApi, EveryBadRequestIs400NamingTheField) {
  using P = std::pair<int, std::string>;
  EXPECT_EQ(refusal(""), P(400, "body"));
  EXPECT_EQ(refusal("{\"name\": "), P(400, "body"));
  EXPECT_EQ(refusal("\"stop\""), P(400, "body"));
  EXPECT_EQ(refusal("[]"), P(400, "body"));
  EXPECT_EQ(refusal("{}"), P(400, "name"));
  EXPECT_EQ(refusal(R"({"": 152.1, "dec": 1.9})"), P(400, "body"));  // an empty key: the body is named (fuzz)
  EXPECT_EQ(refusal(R"({"name": null})"), P(400, "name"));
  EXPECT_EQ(refusal(R"({"name": "STOP"})"), P(400, "name"));  // names are exact
  EXPECT_EQ(refusal(R"({"name": "status"})"), P(400, "name"));  // lmtctl's, not an OperatorCommand
  EXPECT_EQ(refusal(R"({"name": "stop", "args": "now"})"), P(400, "args"));
  EXPECT_EQ(refusal(R"({"name": "stop", "args": null})"), P(400, "args"));
  EXPECT_EQ(refusal(R"({"name": "stop", "mount": 1})"), P(400, "mount"));
  EXPECT_EQ(refusal(R"({"name": "stop", "mount": ""})"), P(400, "mount"));
  EXPECT_EQ(refusal(R"({"name": "stop", "mount": "a b"})"), P(400, "mount"));
  EXPECT_EQ(refusal(R"({"name": "stop", "mount": ")" + std::string(65, 'm') + "\"}"), P(400, "mount"));
  EXPECT_EQ(refusal(R"({"name": "stop", "priority": 1})"), P(400, "priority"));
}

TEST(WebApi, TheMessageListsWhatIsAllowed) {
  try {
    web::parse_command_request(R"({"name": "launch"})", "lmt1");
    FAIL();
  } catch (const ApiError& e) {
    for (const auto& n : client::operator_command_names()) EXPECT_NE(std::string(e.what()).find(n), std::string::npos);
    EXPECT_EQ(web::error_json(e).dump(), client::OJson({{"error", e.what()}, {"field", "name"}, {"status", 400}}).dump());
  }
}

TEST(WebApi, TheRefusalNamesTheArgument) {
  EXPECT_EQ(web::refusal_field("slew", "slew.az_deg: 400 is outside the allowed range [0, 360)"), "args.az_deg");
  EXPECT_EQ(web::refusal_field("slew", "the mount is parked: unpark first"), "args");
  EXPECT_EQ(web::refusal_field("slew", "track.star: unknown"), "args");  // another command's
  EXPECT_EQ(web::refusal_field("slew", "slew.: x"), "args");
  EXPECT_EQ(web::refusal_field("slew", "slew.a b: x"), "args");
  // RA/Dec as written ("ra", "dec", "frame"): the owner's refusal (astro/coordinates) names the argument.
  const auto why = [](auto&& f) {
    try {
      f();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(web::refusal_field("track", why([] { astro::parse_ra("25h", "track.ra"); })), "args.ra");
  EXPECT_EQ(web::refusal_field("track", why([] { astro::parse_dec("+11:60", "track.dec"); })), "args.dec");
  EXPECT_EQ(web::refusal_field("track", why([] { astro::frame_from_string("fk4", "track.frame"); })), "args.frame");
  const Json both{{"ra", "10h"}, {"ra_deg", 150}, {"dec", 0}};
  EXPECT_EQ(web::refusal_field("track", why([&] { astro::read_equatorial(ObjectReader(both, "track")); })), "args.ra");
}

TEST(WebApi, TheTokenComparesWholly) {
  EXPECT_TRUE(web::token_equal("0123456789abcdef", "0123456789abcdef"));
  EXPECT_FALSE(web::token_equal("0123456789abcdef", "0123456789abcdeF"));
  EXPECT_FALSE(web::token_equal("0123456789abcdef", "0123456789abcdef0"));
  EXPECT_FALSE(web::token_equal("", "x"));
  EXPECT_TRUE(web::token_equal("", ""));
  EXPECT_EQ(web::bearer_token("Bearer abc "), "abc");
  EXPECT_FALSE(web::bearer_token("Basic abc"));
  EXPECT_FALSE(web::bearer_token("Bearer "));
  EXPECT_FALSE(web::bearer_token("bearer abc"));
  EXPECT_FALSE(web::bearer_token(""));
}

namespace {
/// Writes `text` to a file of mode `mode` (made 0600 first, whatever the umask; then chmod).
std::filesystem::path token_file(const std::string& tag, const std::string& text, std::filesystem::perms mode) {
  const auto p = std::filesystem::temp_directory_path() / fmt::format("lmt-web-token-{}-{}", ::getpid(), tag);
  std::filesystem::remove(p);
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  EXPECT_GE(fd, 0);
  EXPECT_EQ(::write(fd, text.data(), text.size()), static_cast<ssize_t>(text.size()));
  ::close(fd);
  std::filesystem::permissions(p, mode);
  return p;
}
std::string config_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no ConfigError";
  return "";
}
}  // namespace

TEST(WebApi, TheTokenFileNamesEachOperatorWithARoleAndALongEnoughToken) {
  using std::filesystem::perms;
  const perms owner = perms::owner_read | perms::owner_write;
  // The one shared token of old: an operator named "operator".
  const auto legacy = token_file("legacy", "  0123456789abcdef01  \n\n", owner);
  auto ops = web::load_operators(legacy.string());
  ASSERT_EQ(ops.size(), 1u);
  EXPECT_EQ(ops[0].name, "operator");
  EXPECT_TRUE(ops[0].may_command);
  EXPECT_EQ(ops[0].token, "0123456789abcdef01");
  std::filesystem::remove(legacy);
  const auto readonly = token_file("ro", "0123456789abcdef01\n", perms::owner_read);  // 0400 is stricter: fine
  EXPECT_EQ(web::load_operators(readonly.string()).size(), 1u);
  std::filesystem::remove(readonly);
  // One person a line; comments and blank lines skipped.
  const auto named = token_file("named",
                                "# the night's people\nalice operator aaaaaaaaaaaaaaaa01\n\n"
                                "  bob   observer  bbbbbbbbbbbbbbbb02 \ncarol.s@ops operator cccccccccccccccc03\n",
                                owner);
  ops = web::load_operators(named.string());
  ASSERT_EQ(ops.size(), 3u);
  EXPECT_EQ(ops[1].name, "bob");
  EXPECT_FALSE(ops[1].may_command);
  EXPECT_EQ(ops[2].name, "carol.s@ops");
  ASSERT_NE(web::find_operator(ops, "bbbbbbbbbbbbbbbb02"), nullptr);
  EXPECT_EQ(web::find_operator(ops, "bbbbbbbbbbbbbbbb02")->name, "bob");
  EXPECT_EQ(web::find_operator(ops, "aaaaaaaaaaaaaaaa01")->name, "alice");
  EXPECT_EQ(web::find_operator(ops, "aaaaaaaaaaaaaaaa0"), nullptr);
  EXPECT_EQ(web::find_operator(ops, "aaaaaaaaaaaaaaaa01x"), nullptr);
  EXPECT_EQ(web::find_operator(ops, ""), nullptr);
  std::filesystem::remove(named);
  // Each bad line is refused naming the file, the line and the form; the token is never said.
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"short\n", "line 1: the token must be at least 16 characters"},
      {"alice operator short\n", "line 1: the token must be at least 16 characters"},
      {"alice operator aaaaaaaaaaaaaaaa01\nbob bbbbbbbbbbbbbbbb02\n", "line 2: 2 words; each line is NAME ROLE TOKEN"},
      {"alice admin aaaaaaaaaaaaaaaa01\n", "line 1: ROLE is neither operator nor observer"},
      {"al/ice operator aaaaaaaaaaaaaaaa01\n", "line 1: NAME is not an operator's name: 1 to 64 characters"},
      {"alice aaaaaaaaaaaaaaaa01 operator\n", "line 1: ROLE is neither operator nor observer"},
      {"aaaaaaaaaaaaaaaa01/ operator alice-token-000000\n", "line 1: NAME is not an operator's name"},
      {"alice operator aaaaaaaaaaaaaaaa01\n# x\nalice observer bbbbbbbbbbbbbbbb02\n", "line 3: NAME is an earlier line's too"},
      {"alice operator aaaaaaaaaaaaaaaa01\nbob observer aaaaaaaaaaaaaaaa01\n", "line 2: this token is also alice's"},
      {"# nobody\n", "names no operator"},
  };
  for (const auto& [text, want] : bad) {
    const auto p = token_file("bad", text, owner);
    const std::string what = config_error([&] { web::load_operators(p.string()); });
    EXPECT_NE(what.find(want), std::string::npos) << text << " -> " << what;
    EXPECT_NE(what.find(p.string()), std::string::npos) << what;
    EXPECT_EQ(what.find("aaaaaaaaaaaaaaaa01"), std::string::npos) << what;
    std::filesystem::remove(p);
  }
  std::string many;
  for (std::size_t i = 0; i <= web::kMaxOperators; ++i) many += fmt::format("op{} observer token-of-op-{:08}\n", i, i);
  const auto p = token_file("many", many, owner);
  EXPECT_NE(config_error([&] { web::load_operators(p.string()); }).find("more than 64 operators"), std::string::npos);
  std::filesystem::remove(p);
  const auto none = std::filesystem::temp_directory_path() / "lmt-web-no-such-token";
  EXPECT_NE(config_error([&] { web::load_operators(none.string()); }).find("cannot read"), std::string::npos);
  EXPECT_NE(config_error([&] { web::load_operators(std::filesystem::temp_directory_path().string()); })
                .find("not a regular file"),
            std::string::npos);
}

TEST(WebApi, ATokenFileThatGroupOrOthersCanReadOrWriteIsRefusedNamingItsModeAndTheFix) {
  using std::filesystem::perms;
  const perms owner = perms::owner_read | perms::owner_write;
  // Every one of the group's and others' bits, alone, is refused (as ssh refuses a private key).
  for (const perms extra : {perms::group_read, perms::group_write, perms::group_exec, perms::others_read,
                            perms::others_write, perms::others_exec}) {
    const auto p = token_file("open", "0123456789abcdef01\n", owner | extra);
    const std::string what = config_error([&] { web::load_operators(p.string()); });
    const unsigned mode = static_cast<unsigned>(owner | extra);
    EXPECT_NE(what.find(p.string()), std::string::npos) << what;
    EXPECT_NE(what.find(fmt::format("mode {:04o}", mode)), std::string::npos) << what;
    EXPECT_NE(what.find("chmod 600 '" + p.string() + "'"), std::string::npos) << what;
    EXPECT_EQ(what.find("0123456789abcdef01"), std::string::npos) << "the token itself is never in the message";
    std::filesystem::remove(p);
  }
}

TEST(WebApi, TheHostHeaderMustNameThisConsole) {
  const web::HostCheck h("127.0.0.1", 8080, {"lmt-ops.example.org", "tunnel.local:9000", "[fd00::5]"});
  const auto code = [&](const std::optional<std::string>& host) {
    try {
      h.check(host);
      return 0;
    } catch (const ApiError& e) {
      EXPECT_EQ(e.field(), "Host");
      if (host) {
        EXPECT_NE(std::string(e.what()).find("127.0.0.1:8080"), std::string::npos) << e.what();
      }
      return e.status();
    }
  };
  for (const char* ok : {"127.0.0.1:8080", "localhost:8080", "LOCALHOST:8080", "[::1]:8080", " localhost:8080 ",
                         "lmt-ops.example.org", "lmt-ops.example.org:8080", "Lmt-Ops.Example.Org:8080",
                         "tunnel.local:9000", "[fd00::5]:8080"})
    EXPECT_EQ(code(std::string(ok)), 0) << ok;
  // DNS rebinding: another site's name resolving to 127.0.0.1 arrives with that name.
  for (const char* bad : {"evil.example.com:8080", "evil.example.com", "127.0.0.1", "localhost", "127.0.0.1:8081",
                          "localhost:80", "localhost.:8080", "127.0.0.2:8080", "lmt-ops.example.org:8081",
                          "tunnel.local", "tunnel.local:8080", "localhost:8080x", "localhost:", "[::1]", "[::1",
                          "127.0.0.1:8080@evil", "lmt-ops.example.org.evil.com:8080"})
    EXPECT_EQ(code(std::string(bad)), 421) << bad;
  EXPECT_EQ(code(std::nullopt), 400);  // no Host at all (not HTTP/1.1)
  EXPECT_EQ(code(std::string()), 400);
  // The bind address counts too.
  EXPECT_NO_THROW(web::HostCheck("10.1.0.2", 8080, {}).check(std::string("10.1.0.2:8080")));
  // Bad --allowed-host values are refused at start, naming the flag.
  for (const char* bad : {"", "evil host", "a:0", "a:65536", "a:x", "-a", "a/b", "[zz]", "a:80:90"})
    EXPECT_NE(config_error([&] { web::HostCheck("127.0.0.1", 8080, {bad}); }).find("--allowed-host"), std::string::npos)
        << bad;
}

TEST(WebApi, EveryAnswerForbidsFramingAndKeepsThePolicy) {
  const auto find = [](const auto& hs, const std::string& name) {
    std::vector<std::string> v;
    for (const auto& [n, value] : hs)
      if (n == name) v.push_back(value);
    return v;
  };
  const auto h = web::security_headers("default-src 'self'; img-src 'self' data:");
  EXPECT_EQ(find(h, "Content-Security-Policy"),
            std::vector<std::string>{"default-src 'self'; img-src 'self' data:; frame-ancestors 'none'"});
  EXPECT_EQ(find(h, "X-Frame-Options"), std::vector<std::string>{"DENY"});
  EXPECT_EQ(find(h, "X-Content-Type-Options"), std::vector<std::string>{"nosniff"});
  // An existing frame-ancestors directive (any case) is replaced, never kept beside 'none'.
  EXPECT_EQ(find(web::security_headers("Frame-Ancestors https://a.example; default-src 'self';"),
                 "Content-Security-Policy"),
            std::vector<std::string>{"default-src 'self'; frame-ancestors 'none'"});
  EXPECT_EQ(find(web::security_headers(""), "Content-Security-Policy"), std::vector<std::string>{"frame-ancestors 'none'"});
}

TEST(WebApi, ServerSentEventsAreFramed) {
  EXPECT_EQ(web::sse_frame("status", "{\"a\":1}"), "event: status\ndata: {\"a\":1}\n\n");
}

TEST(WebApi, TheCatalogueIsEveryStarBrightestFirst) {
  const auto j = web::catalogue_json(catalogue());
  ASSERT_EQ(j.size(), catalogue().stars().size());
  for (std::size_t i = 1; i < j.size(); ++i) EXPECT_LE(j[i - 1]["vmag"].get<double>(), j[i]["vmag"].get<double>());
  const auto& regulus = catalogue().find("Regulus");
  bool found = false;
  for (const auto& s : j)
    if (s["name"] == "Regulus") {
      found = true;
      EXPECT_NEAR(s["ra_deg"].get<double>(), regulus.ra_rad / kDeg, 1e-12);
      EXPECT_NEAR(s["dec_deg"].get<double>(), regulus.dec_rad / kDeg, 1e-12);
    }
  EXPECT_TRUE(found);
}

TEST(WebApi, TheStatusTargetNamesAStar) {
  const auto s = web::target_star(catalogue(), "regulus");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->name, "Regulus");
  // Coordinates as the owners name them (service/operator_args.cpp), back to within the 4 decimals.
  for (const auto& [ra, dec] : {std::pair{152.093, 11.9672}, {0.0, -89.99}, {359.9999, 45.5}}) {
    const auto t = web::target_star(catalogue(), fmt::format("RA {:.4f} Dec {:+.4f}", ra, dec));
    ASSERT_TRUE(t);
    EXPECT_NEAR(t->ra_rad / kDeg, ra, 5e-5);
    EXPECT_NEAR(t->dec_rad / kDeg, dec, 5e-5);
  }
  EXPECT_FALSE(web::target_star(catalogue(), ""));
  EXPECT_FALSE(web::target_star(catalogue(), "RA 400 Dec 0"));
  EXPECT_FALSE(web::target_star(catalogue(), "RA 1 Dec"));
  EXPECT_FALSE(web::target_star(catalogue(), "RA x Dec 1"));
  EXPECT_FALSE(web::target_star(catalogue(), "fixed az/alt"));
  // A body's track is named by the body: its sky path is the body's (astro/bodies.hpp).
  const auto moon = web::target_star(catalogue(), "moon");
  ASSERT_TRUE(moon && moon->body);
  EXPECT_EQ(*moon->body, astro::Body::moon);
}

TEST(WebHub, EachClientGetsEveryFrameAfterItsCursor) {
  web::Hub hub(4);
  std::uint64_t a = hub.head();
  hub.publish("1");
  std::uint64_t b = hub.head();
  hub.publish("2");
  std::string out;
  ASSERT_TRUE(hub.next(a, out, std::chrono::milliseconds(0)));
  EXPECT_EQ(out, "12");
  out.clear();
  ASSERT_TRUE(hub.next(b, out, std::chrono::milliseconds(0)));
  EXPECT_EQ(out, "2");
  out.clear();
  ASSERT_TRUE(hub.next(b, out, std::chrono::milliseconds(1)));  // nothing new: empty after the wait
  EXPECT_EQ(out, "");
}

TEST(WebHub, ASlowClientSkipsToTheOldestFrameKept) {
  web::Hub hub(3);
  std::uint64_t c = hub.head();
  for (int i = 0; i < 10; ++i) hub.publish(std::to_string(i));
  std::string out;
  ASSERT_TRUE(hub.next(c, out, std::chrono::milliseconds(0)));
  EXPECT_EQ(out, "789");
  EXPECT_EQ(hub.dropped(), 7u);
}

// The hub's memory is bounded by bytes as well as frames (the review's 512 frames of a 36 MB
// status): the oldest frames go first, the newest is always kept, and a slow client skips.
TEST(WebHub, TheFramesKeptAreBoundedInBytesTheNewestAlwaysKept) {
  web::Hub hub(512, 1000);
  std::uint64_t c = hub.head();
  for (int i = 0; i < 100; ++i) hub.publish(std::string(100, static_cast<char>('a' + i % 26)));
  EXPECT_EQ(hub.bytes(), 1000u);
  std::string out;
  ASSERT_TRUE(hub.next(c, out, std::chrono::milliseconds(0)));
  EXPECT_EQ(out.size(), 1000u);
  EXPECT_EQ(hub.dropped(), 90u);
  hub.publish(std::string(5000, 'z'));  // larger than the bound: alone, but kept
  EXPECT_EQ(hub.bytes(), 5000u);
  out.clear();
  ASSERT_TRUE(hub.next(c, out, std::chrono::milliseconds(0)));
  EXPECT_EQ(out, std::string(5000, 'z'));
  hub.publish("y");
  EXPECT_EQ(hub.bytes(), 1u);
}

// /api/sky's paths: cached per (star, hours step, minute); new ones spend a token bucket of
// kBurst, refilled one per kRefill_s; a refusal says when to retry; a cached one is never refused.
TEST(WebSky, PathsAreCachedAndNewOnesAreRateLimited) {
  int computed = 0;
  web::SkyPaths paths([&](const astro::Star& star, TimeNs minute, double hours) {
    ++computed;
    return client::OJson{{"star", star.name}, {"minute", minute}, {"hours", hours}};
  });
  astro::Star star;
  star.name = "Regulus";
  const TimeNs t0 = 1'700'000'000'000'000'000;
  constexpr std::int64_t kS = 1'000'000'000;
  auto a = paths.get(star, t0 + 5 * kS, 4.0, 0);
  ASSERT_TRUE(a.path);
  EXPECT_EQ(computed, 1);
  // The same minute and hours step (4.0 and 3.8 both round up to 4): cached, whatever the rate.
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(paths.get(star, t0 + 20 * kS, 3.8, 0).path);
  EXPECT_EQ(computed, 1);
  EXPECT_EQ(paths.get(star, t0, 3.8, 0).hours, 4.0);
  // Other hours: new paths, kBurst in all, then refused with a retry time.
  int ok = 1;
  double hours = 0.5;
  web::SkyPaths::Answer refused;
  for (; hours <= 24; hours += 0.5) {
    auto b = paths.get(star, t0, hours, 0);
    if (!b.path) {
      refused = b;
      break;
    }
    ++ok;
  }
  EXPECT_EQ(ok, static_cast<int>(web::SkyPaths::kBurst));
  EXPECT_FALSE(refused.path);
  EXPECT_NEAR(refused.retry_after_s, web::SkyPaths::kRefill_s, 1e-9);
  EXPECT_EQ(paths.refused(), 1u);
  EXPECT_FALSE(paths.get(star, t0, hours, static_cast<std::int64_t>(web::SkyPaths::kRefill_s * kS) - 1000000).path);
  EXPECT_TRUE(paths.get(star, t0, hours, static_cast<std::int64_t>(web::SkyPaths::kRefill_s * kS)).path);
  EXPECT_EQ(paths.computed(), static_cast<std::uint64_t>(computed));
  EXPECT_EQ(computed, static_cast<int>(web::SkyPaths::kBurst) + 1);
}

TEST(WebHub, PublishWakesAWaitingClientAndStopEndsIt) {
  web::Hub hub;
  std::uint64_t c = hub.head();
  std::string out;
  std::thread t([&] { hub.publish("x"); });
  ASSERT_TRUE(hub.next(c, out, std::chrono::seconds(10)));
  t.join();
  EXPECT_EQ(out, "x");
  {
    web::Hub::Client one(hub), two(hub);
    EXPECT_EQ(hub.clients(), 2);
  }
  EXPECT_EQ(hub.clients(), 0);
  std::thread s([&] { hub.stop(); });
  EXPECT_FALSE(hub.next(c, out, std::chrono::seconds(10)));
  s.join();
  EXPECT_TRUE(hub.stopped());
}

TEST(WebSky, ThePathIsTheObservedPlace) {
  const astro::Site site;
  const model::MountLimits limits;
  const TimeNs start = parse_utc_iso8601("2023-03-02T04:00:00Z");
  const auto& star = catalogue().find("Regulus");
  const auto j = web::sky_path(star, site, start, 2.0, 600.0, web::track_bounds(limits));
  const auto& path = j["path"];
  ASSERT_EQ(path.size(), 13u);  // 0, 600, ..., 7200 s
  for (std::size_t i = 0; i < path.size(); ++i) {
    const double t = path[i][0].get<double>();
    EXPECT_DOUBLE_EQ(t, 600.0 * static_cast<double>(i));
    const auto p = astro::ErfaObserver::observe_direct(star, site, start + seconds_to_ns(t));
    EXPECT_NEAR(path[i][1].get<double>(), client::wrap360(p.az_rad / kDeg), 1e-6);
    EXPECT_NEAR(path[i][2].get<double>(), p.alt_rad / kDeg, 1e-6);
    EXPECT_GE(path[i][1].get<double>(), 0.0);
    EXPECT_LT(path[i][1].get<double>(), 360.0);
  }
  EXPECT_TRUE(j["keyholes"].empty());  // Regulus culminates 9.4 deg from the zenith here
}

TEST(WebSky, AStarThroughTheKeyholeShowsIt) {
  const astro::Site site;
  const model::MountLimits limits;
  const auto bounds = web::track_bounds(limits);
  const double r = web::keyhole_radius_deg(site.latitude_deg, bounds);
  // The velocity bound alone gives sin z = omega cos(dec) / v (astro/keyhole.hpp); acceleration and
  // jerk can only widen the keyhole.
  const double v_only = std::asin(7.292115e-5 * std::cos(site.latitude_deg * kDeg) / bounds.v[0]) / kDeg;
  EXPECT_GE(r, v_only * 0.999);
  EXPECT_LT(r, 5.0);
  // A star culminating inside it, r/2 south of the zenith (its ICRS declination nudged until the
  // observed culmination is there: precession since J2000 alone moves it by more than r), has a
  // keyhole about its culmination; one culminating 2r away has none.
  const TimeNs start = parse_utc_iso8601("2023-03-02T04:00:00Z");
  const auto culminating = [&](double z_deg) {
    double dec = site.latitude_deg - z_deg;
    astro::Culmination c;
    for (int i = 0; i < 3; ++i) {
      const auto star = astro::star_from_radec(150.0, dec, "probe");
      const astro::PlaceFunction place = [&](TimeNs t) { return astro::ErfaObserver::observe_direct(star, site, t); };
      const auto cs = astro::find_culminations(place, start, 86400.0);
      EXPECT_FALSE(cs.empty());
      c = cs.front();
      const auto p = place(c.t);
      const double z_south = (std::cos(p.az_rad) < 0 ? 1 : -1) * c.zenith_distance_rad / kDeg;
      dec += z_south - z_deg;
    }
    return std::pair{astro::star_from_radec(150.0, dec, "probe"), c.t};
  };
  const auto [inside, t_in] = culminating(r / 2);
  EXPECT_FALSE(web::sky_path(inside, site, t_in - seconds_to_ns(600), 1200.0 / 3600, 60.0, bounds)["keyholes"].empty());
  const auto [outside, t_out] = culminating(2 * r);
  EXPECT_TRUE(web::sky_path(outside, site, t_out - seconds_to_ns(600), 1200.0 / 3600, 60.0, bounds)["keyholes"].empty());
}

TEST(WebSky, TheLimitsAreTheMounts) {
  model::MountLimits limits;
  limits.min_altitude_deg = 15;
  limits.azimuth_range_deg = {-200.0, 250.0};
  const auto j = web::sky_limits(limits, astro::Site{}, 0.25);
  EXPECT_EQ(j["min_altitude_deg"], 15.0);
  EXPECT_EQ(j["azimuth_range_deg"][0], -200.0);
  EXPECT_EQ(j["azimuth_range_deg"][1], 250.0);
  EXPECT_EQ(j["keyhole_radius_deg"], 0.25);
}

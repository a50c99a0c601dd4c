// The ephemeris's track manager (common/tracking), without a process: every refusal of a track
// (no time, emergency stop, parked, below the horizon, setting within the duration, the zenith
// keyhole, the cable wrap) says why and changes nothing; an accepted track streams the batch
// simulator's samples in the chosen wrap turn and ends where its duration or the setting ends it;
// a saved track is resumed on the same branch with the same id, or not at all when it is over.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cctype>
#include <filesystem>
#include <fstream>
#include <cmath>
#include <optional>
#include <string>

#include <spdlog/fmt/fmt.h>

#include <erfam.h>

#include "astro/bodies.hpp"
#include "astro/coordinates.hpp"
#include "astro/reference.hpp"
#include "tests/unit/sky.hpp"
#include "tracking/track_manager.hpp"

namespace {

using namespace lmt;
using tracking::MountStatus;
using tracking::Sample;
using tracking::SavedTrack;
using tracking::TrackManager;

constexpr double kDeg = lmt::testing::kSkyDeg;
constexpr double kTwoPi = 2 * 3.14159265358979323846;

const astro::Site& site() {
  static const astro::Site s;  // the seed's site, no refraction
  return s;
}
tracking::PlaceModel places() { return {site(), astro::EphemerisModel::erfa}; }
TimeNs now0() { return parse_utc_iso8601("2024-03-20T06:00:00Z"); }
TimeNs at(double s) { return now0() + seconds_to_ns(s); }

lmt::testing::Observe erfa() {
  auto obs = std::make_shared<astro::ErfaObserver>(site());
  return [obs](const astro::Star& s, TimeNs t) { return obs->observe(s, t); };
}
astro::Star on_meridian(double after_s, double zd_north_deg) {
  return lmt::testing::star_on_meridian(erfa(), site(), at(after_s), zd_north_deg);
}
/// On the celestial equator at hour angle `ha_deg` at now0 (90 deg: about setting).
astro::Star equator_at_hour_angle(double ha_deg) {
  astro::Star s;
  s.name = "equator star";
  s.ra_rad = std::fmod(lmt::testing::local_sidereal_time(site(), now0()) - ha_deg * kDeg + 2 * kTwoPi, kTwoPi);
  return s;
}
service::TrackArgs args(const astro::Star& s, std::optional<double> duration_s = std::nullopt) {
  return {s, duration_s};
}
std::vector<Sample> take(TrackManager& m, TimeNs until, std::size_t max = 100000) {
  bool more = false;
  return m.due(until, max, more);
}

/// The whole number that follows `prefix` in `text`; nullopt when there is none.
std::optional<double> number_after(const std::string& text, const std::string& prefix) {
  const auto at = text.find(prefix);
  if (at == std::string::npos) return std::nullopt;
  const std::size_t from = at + prefix.size();
  std::size_t to = from;
  while (to < text.size() && std::isdigit(static_cast<unsigned char>(text[to]))) ++to;
  if (to == from) return std::nullopt;
  return std::stod(text.substr(from, to - from));
}

/// What a refused track must leave as it was.
struct Snapshot {
  std::uint64_t id;
  std::size_t count;
  bool streaming;
  std::string saved;
  bool pending;
  std::uint64_t started;
};
Snapshot snapshot(const TrackManager& m) {
  const auto* t = m.current();
  const auto s = m.saved();
  return {t ? t->id : 0, t ? t->stream.count() : 0, t && t->streaming, s ? s->to_json().dump() : "",
          m.resume_pending(), m.tracks_started()};
}
void expect_same(const Snapshot& a, const Snapshot& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.count, b.count);
  EXPECT_EQ(a.streaming, b.streaming);
  EXPECT_EQ(a.saved, b.saved);
  EXPECT_EQ(a.pending, b.pending);
  EXPECT_EQ(a.started, b.started);
}

/// Expects `track` to be refused with a message containing `needle`, and nothing changed:
/// the current track goes on with the next sample.
std::string expect_refused(TrackManager& m, const service::TrackArgs& a, TimeNs now, const std::string& needle) {
  const Snapshot before = snapshot(m);
  m.take_changed();
  std::string what;
  try {
    m.track(a, now);
    ADD_FAILURE() << "accepted; expected a refusal with '" << needle << "'";
  } catch (const ConfigError& e) {
    what = e.what();
  }
  EXPECT_NE(what.find(needle), std::string::npos) << what;
  std::printf("refused: %s\n", what.c_str());
  expect_same(before, snapshot(m));
  EXPECT_FALSE(m.take_changed());
  if (before.streaming) {
    const auto next = take(m, m.current()->next_t_ns());
    EXPECT_EQ(next.size(), 1u);
    if (!next.empty()) {
      EXPECT_EQ(next[0].track_id, before.id);
      EXPECT_EQ(next[0].seq, before.count);
    }
  }
  return what;
}

TEST(TrackManager, AnAcceptedTrackStreamsTheBatchSamplesInTheChosenTurnUntilItsDurationIsCovered) {
  TrackManager m(places(), model::MountLimits{});
  const astro::Star star = on_meridian(600, -30.0);
  const std::uint64_t id = m.track(args(star, 60.0), now0());
  EXPECT_EQ(id, static_cast<std::uint64_t>(now0()));  // the start instant: unique across restarts
  EXPECT_TRUE(m.take_changed());
  ASSERT_TRUE(m.saved());
  EXPECT_FALSE(m.saved()->ended);
  EXPECT_DOUBLE_EQ(m.saved()->duration_s, 60.0);

  const auto s = take(m, at(1000));
  // ReferenceTrajectory::generate's count: [0, 60] and one sample beyond the end.
  ASSERT_EQ(s.size(), 602u);
  const tracking::Place p = tracking::make_place(star, places());
  astro::ReferenceStream ref(p.f, now0(), 0.1);
  const double offset = s[0].q[0] - ref.next().q[0];
  EXPECT_NEAR(std::remainder(offset, kTwoPi), 0.0, 1e-12);  // a whole turn of the cable wrap
  astro::ReferenceStream again(p.f, now0(), 0.1);
  for (std::size_t k = 0; k < s.size(); ++k) {
    const astro::ReferenceSample r = again.next();
    EXPECT_EQ(s[k].seq, k);
    EXPECT_EQ(s[k].track_id, id);
    EXPECT_EQ(s[k].t_ns, now0() + seconds_to_ns(r.t_s));
    EXPECT_EQ(s[k].q[0], r.q[0] + offset);
    EXPECT_EQ(s[k].q[1], r.q[1]);
    EXPECT_EQ(s[k].qd, r.qd);
    EXPECT_EQ(s[k].last, k + 1 == s.size());
    EXPECT_GE(s[k].q[0], -270 * kDeg);
    EXPECT_LE(s[k].q[0], 270 * kDeg);
  }
  EXPECT_FALSE(m.current()->streaming);
  EXPECT_TRUE(m.take_changed());
  EXPECT_TRUE(m.saved()->ended);
  EXPECT_TRUE(take(m, at(2000)).empty());
}

TEST(TrackManager, SamplesComeAtMostMaxAtATimeAndOnlyUpToTheInstantAsked) {
  TrackManager m(places(), model::MountLimits{});
  m.track(args(on_meridian(600, -30.0), 60.0), now0());
  bool more = false;
  EXPECT_EQ(m.due(at(0.25), 100, more).size(), 3u);  // 0, 0.1, 0.2 s
  EXPECT_FALSE(more);
  EXPECT_EQ(m.due(at(100), 50, more).size(), 50u);
  EXPECT_TRUE(more);
  const auto rest = m.due(at(100), 1000, more);
  EXPECT_FALSE(more);
  EXPECT_EQ(rest.front().seq, 53u);
  EXPECT_EQ(rest.back().seq, 601u);
}

TEST(TrackManager, EveryRefusalSaysWhyAndLeavesTheCurrentTrackStreaming) {
  TrackManager m(places(), model::MountLimits{});
  m.track(args(on_meridian(600, -30.0), 3000.0), now0());
  take(m, at(5));
  const astro::Star good = on_meridian(900, -20.0);

  expect_refused(m, args(good, 600.0), 0, "no time yet");

  m.set_status({at(5), 0.0, false, true});
  expect_refused(m, args(good, 600.0), at(5), "the emergency stop is latched; send 'reset' first");
  m.set_status({at(5), 0.0, true, true});
  expect_refused(m, args(good, 600.0), at(5), "the emergency stop is latched");  // estop first
  m.set_status({at(5), 0.0, true, false});
  expect_refused(m, args(good, 600.0), at(5), "the mount is parked; send 'unpark' first");
  m.set_status({at(5), 0.0, false, false});

  // Dec -80 deg never rises at latitude 21 deg.
  astro::Star south;
  south.name = "south";
  south.dec_rad = -80 * kDeg;
  expect_refused(m, args(south), at(5), "does not rise above it within 24 h");
  // Below the horizon now, rising later: the rise is named.
  const std::string rises = expect_refused(m, args(equator_at_hour_angle(-100.0), 600.0), at(5),
                                           "is below the altitude limit 0 deg now");
  EXPECT_NE(rises.find("it rises above it at about"), std::string::npos) << rises;

  // Sets 20-odd minutes from now: an explicit hour is refused with the longest duration that works.
  const std::string sets =
      expect_refused(m, args(equator_at_hour_angle(85.0), 3600.0), at(5), "track.duration_s: target 'equator star' sets below 0 deg");
  const auto shorten = number_after(sets, "shorten duration_s to at most ");
  ASSERT_TRUE(shorten) << sets;
  EXPECT_GT(*shorten, 600);
  EXPECT_LT(*shorten, 2400);

  // Culminating 0.02 deg from the zenith 300 s from now: the keyhole, with its window and what works.
  const std::string hole =
      expect_refused(m, args(on_meridian(305, 0.02), 600.0), at(5), "the zenith keyhole");
  EXPECT_NE(hole.find("give duration_s at most"), std::string::npos) << hole;
  EXPECT_NE(hole.find("or track it after"), std::string::npos) << hole;
  const auto before = number_after(hole, "give duration_s at most ");
  ASSERT_TRUE(before) << hole;
  const double before_hole = *before;
  EXPECT_GT(before_hole, 200);
  EXPECT_LT(before_hole, 300);
  // The duration it suggests is accepted.
  m.take_changed();
  EXPECT_NO_THROW(m.track(args(on_meridian(305, 0.02), before_hole), at(5)));
  EXPECT_TRUE(m.take_changed());
}

TEST(TrackManager, NoWrapTurnThatFitsIsRefusedWithTheLongestDurationThatDoes) {
  // Culminating 10 deg south of the zenith 1200 s from now: the azimuth sweeps through south,
  // increasing. The range allows the near turn only until halfway through the hour.
  const astro::Star star = on_meridian(1200, -10.0);
  const tracking::Place p = tracking::make_place(star, places());
  const double a0 = p.f(at(0)).az_rad / kDeg, a1 = p.f(at(3600)).az_rad / kDeg;
  ASSERT_GT(a1, a0);
  model::MountLimits one_turn;
  const double hi = std::round(0.5 * (a0 + a1));
  one_turn.azimuth_range_deg = {hi - 360, hi};
  TrackManager m(places(), one_turn);
  m.track(args(on_meridian(600, 30.0), 300.0), now0());  // north: far from the range's ends
  take(m, at(1));
  const std::string why = expect_refused(m, args(star, 3600.0), at(1), "no turn of the cable wrap keeps");
  const auto allowed = number_after(why, "the longest duration_s any wrap allows is ");
  ASSERT_TRUE(allowed) << why;
  const double longest = *allowed;
  EXPECT_GT(longest, 600);
  EXPECT_LT(longest, 3000);
  EXPECT_NO_THROW(m.track(args(star, longest - 5), at(1)));

  // A range that no turn of the target's azimuth starts inside.
  model::MountLimits narrow;
  narrow.azimuth_range_deg = {a0 + 10, a0 + 20};
  TrackManager n(places(), narrow);
  expect_refused(n, args(star, 60.0), at(1), "at every turn of the cable wrap");
  EXPECT_EQ(n.current(), nullptr);

  // With two turns inside, the one nearer the status's q1 is taken.
  model::MountLimits wide;
  TrackManager w(places(), wide);
  w.set_status({at(0), a0 * kDeg - kTwoPi + 0.1, false, false});
  w.track(args(star, 60.0), at(0));
  EXPECT_NEAR(take(w, at(0)).at(0).q[0], p.f(at(0)).az_rad - kTwoPi, 1e-9);
}

TEST(TrackManager, WithoutDurationATrackEndsAtTheSetting) {
  TrackManager m(places(), model::MountLimits{});
  m.track(args(equator_at_hour_angle(85.0)), now0());
  const double d = m.current()->duration_s;
  EXPECT_GT(d, 600);
  EXPECT_LT(d, 3600);
  const auto s = take(m, at(4000));
  ASSERT_GE(s.size(), 2u);
  EXPECT_TRUE(s.back().last);
  EXPECT_LT(s.back().q[1], 0.0);               // the first sample below the limit is the last
  EXPECT_GE(s[s.size() - 2].q[1], 0.0);
  for (std::size_t k = 0; k + 1 < s.size(); ++k) EXPECT_FALSE(s[k].last);
  EXPECT_FALSE(m.current()->streaming);
  EXPECT_TRUE(m.saved()->ended);
}

TEST(TrackManager, ASavedTrackIsResumedOnTheSameBranchWithTheSameId) {
  model::MountLimits limits;
  TrackManager a(places(), limits);
  a.set_status({at(0), -kTwoPi, false, false});  // the far turn: q[0] is not the stream's azimuth
  a.track(args(on_meridian(600, -30.0), 600.0), now0());
  const auto first = take(a, at(40));
  const SavedTrack saved = SavedTrack::from_json(a.saved()->to_json(), "state.json");  // through the file format
  EXPECT_EQ(saved.to_json(), a.saved()->to_json());

  TrackManager b(places(), limits);
  b.restore(saved);
  EXPECT_TRUE(b.resume_pending());
  EXPECT_EQ(b.current(), nullptr);
  const auto text = b.resume_saved(at(30.05));
  ASSERT_TRUE(text);
  EXPECT_NE(text->find(fmt::format("resuming track {} ", saved.id)), std::string::npos) << *text;
  EXPECT_NE(text->find("at sample 300"), std::string::npos) << *text;
  EXPECT_FALSE(b.resume_pending());
  const auto resumed = take(b, at(40));
  ASSERT_FALSE(resumed.empty());
  EXPECT_EQ(resumed.front().seq, 300u);
  for (const auto& r : resumed) {
    const auto& o = first.at(r.seq);
    EXPECT_EQ(r.track_id, o.track_id);
    EXPECT_EQ(r.t_ns, o.t_ns);
    EXPECT_NEAR(r.q[0], o.q[0], 1e-12);  // the same turn and branch
    EXPECT_NEAR(r.q[1], o.q[1], 1e-12);
  }
  // The resumed track is the operator's: a clean stop ends it for the next restart.
  b.end();
  EXPECT_TRUE(b.take_changed());
  EXPECT_TRUE(b.saved()->ended);
  EXPECT_TRUE(take(b, at(100)).empty());
}

TEST(TrackManager, ASavedTrackThatIsOverOrEndedIsNotResumedAndIdsStayUnique) {
  TrackManager a(places(), model::MountLimits{});
  a.track(args(on_meridian(600, -30.0), 60.0), now0());
  const SavedTrack saved = *a.saved();

  TrackManager over(places(), model::MountLimits{});
  over.restore(saved);
  EXPECT_FALSE(over.resume_saved(at(61)));
  EXPECT_EQ(over.current(), nullptr);
  TrackManager early(places(), model::MountLimits{});
  early.restore(saved);
  EXPECT_FALSE(early.resume_saved(at(-1)));
  EXPECT_EQ(early.current(), nullptr);

  SavedTrack ended = saved;
  ended.ended = true;
  ended.id = static_cast<std::uint64_t>(at(5000));  // later than the next track's start
  TrackManager e(places(), model::MountLimits{});
  e.restore(ended);
  EXPECT_FALSE(e.resume_pending());
  EXPECT_EQ(e.track(args(on_meridian(600, -30.0), 60.0), now0()), ended.id + 1);

  // A new track supersedes one waiting to be resumed.
  TrackManager n(places(), model::MountLimits{});
  n.restore(saved);
  n.track(args(on_meridian(900, -20.0), 60.0), at(10));
  EXPECT_FALSE(n.resume_pending());
  EXPECT_GT(n.current()->id, saved.id);
}

TEST(TrackManager, AStateFileOutOfRangeIsRefusedNamingTheField) {
  TrackManager a(places(), model::MountLimits{});
  a.track(args(on_meridian(600, -30.0), 60.0), now0());
  Json j = a.saved()->to_json();
  j["duration_s"] = -1.0;
  try {
    SavedTrack::from_json(j, "state.json");
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("duration_s"), std::string::npos) << e.what();
  }
  j = a.saved()->to_json();
  j["star"]["dec_rad"] = 2.0;
  EXPECT_THROW(SavedTrack::from_json(j, "state.json"), ConfigError);
}

TEST(TrackManager, AScenarioTrackIsTheBatchsOwnAndIsNeverSaved) {
  TrackManager m(places(), model::MountLimits{});
  const astro::Star star = on_meridian(600, -30.0);
  m.start_unchecked(star, now0(), 10.0, "scenario");
  EXPECT_FALSE(m.saved());
  EXPECT_FALSE(m.take_changed());
  const auto s = take(m, at(100));
  ASSERT_EQ(s.size(), 102u);
  EXPECT_GE(s[0].q[0], 0.0);  // first azimuth in [0, 2 pi), no wrap offset
  EXPECT_LT(s[0].q[0], kTwoPi);
  EXPECT_NEAR(s[0].q[0], tracking::make_place(star, places()).f(now0()).az_rad, 1e-12);
  m.end();
  EXPECT_FALSE(m.take_changed());
}

}  // namespace

// The Moon and the planets (issue 27): "track" with "body" streams the body's observed place
// (astro::body_observed, parallax and light time included) through the same checks and turns as
// a star, and a restart keeps the body.
TEST(TrackManager, ATrackOfTheMoonStreamsItsObservedPlaceAndARestartKeepsTheBody) {
  // The first half-hour of 2023-03-02/03 with the Moon between 30 and 70 deg up at the seed's site.
  TimeNs t0 = parse_utc_iso8601("2023-03-02T00:00:00Z");
  for (int k = 0; k < 96; ++k, t0 += 1800 * kNsPerSecond) {
    const double alt = astro::body_observed(astro::Body::moon, site(), t0).alt_rad / kDeg;
    if (alt > 30 && alt < 70) break;
  }
  const service::TrackArgs a = service::parse_track(Json{{"body", "moon"}, {"duration_s", 60}}, astro::Catalogue{}, t0);
  ASSERT_TRUE(a.star.body);
  TrackManager m(places(), model::MountLimits{});
  m.track(a, t0);
  const auto samples = take(m, t0 + seconds_to_ns(70));
  ASSERT_GT(samples.size(), 600u);
  for (std::size_t k = 0; k < samples.size(); k += 50) {
    const auto p = astro::body_observed(astro::Body::moon, site(), samples[k].t_ns);
    EXPECT_NEAR(std::remainder(samples[k].q[0] - p.az_rad, kTwoPi), 0.0, 1e-12);
    EXPECT_NEAR(samples[k].q[1], p.alt_rad, 1e-12);
    EXPECT_EQ(samples[k].target, "moon");
  }
  const SavedTrack saved = SavedTrack::from_json(m.saved()->to_json(), "state.json");
  ASSERT_TRUE(saved.star.body);
  EXPECT_EQ(*saved.star.body, astro::Body::moon);
  // A body it does not know, or two targets at once, is refused naming the field and the choices.
  for (const auto& [args, needle] :
       {std::pair{Json{{"body", "pluto"}}, "track.body: body 'pluto' is not one of: moon, mercury, venus, mars, "
                                           "jupiter, saturn, uranus, neptune"},
        std::pair{Json{{"body", "moon"}, {"star", "Vega"}}, "not more"},
        std::pair{Json{{"body", 3}}, "track.body"}}) {
    try {
      service::parse_track(args, astro::Catalogue{}, t0);
      ADD_FAILURE() << args.dump();
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  // The paper's eq. 83 has no Moon.
  EXPECT_THROW(TrackManager(tracking::PlaceModel{site(), astro::EphemerisModel::eq83}, model::MountLimits{}).track(a, t0),
               ConfigError);
}

namespace {

// A site with a pointing model: the samples are the observed place through the model's forward
// map (the axis angles), sample for sample, and differ from the sky's by the model's prediction.
TEST(TrackManager, WithAPointingModelTheSamplesAreTheAxisAnglesOfTheObservedPlace) {
  tracking::PlaceModel with = places();
  with.site.pointing_model = std::make_shared<const astro::PointingModel>(
      astro::PointingModel("test mount", {{"IA", 40.0}, {"IE", -25.0}, {"CA", 10.0}, {"AN", 12.0}, {"AW", -8.0},
                                          {"TF", 20.0}, {"HZSA2", 3.0}}));
  TrackManager m(with, model::MountLimits{});
  const astro::Star star = on_meridian(600, -30.0);
  m.track(args(star, 30.0), now0());
  const auto s = take(m, at(1000));
  ASSERT_EQ(s.size(), 302u);
  const auto observe = erfa();
  double shift_max = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const astro::HorizontalPlace sky = observe(star, s[k].t_ns);
    const astro::AzEl axis = with.site.pointing_model->sky_to_axis({sky.az_rad, sky.alt_rad});
    EXPECT_NEAR(std::remainder(s[k].q[0] - axis.az_rad, kTwoPi), 0.0, 1e-12);
    EXPECT_NEAR(s[k].q[1], axis.el_rad, 1e-12);
    shift_max = std::max(shift_max, std::abs(s[k].q[1] - sky.alt_rad) * astro::kArcsecPerRad);
  }
  EXPECT_GT(shift_max, 10.0);  // the model moves the altitude by tens of arcsec here
  // Without the model the same track is the sky's.
  TrackManager plain(places(), model::MountLimits{});
  plain.track(args(star, 30.0), now0());
  const auto p = take(plain, at(1000));
  ASSERT_EQ(p.size(), s.size());
  EXPECT_NEAR(p[0].q[1], observe(star, p[0].t_ns).alt_rad, 1e-12);
}

// A model loaded or synced while a track streams (lmt-ephemeris's pointing-load / pointing-sync):
// the track restarts at that instant, for the rest of its duration, with a new id and on the same
// cable-wrap turn; its samples are the new model's forward map of the observed place, those
// already taken stay; of a sync's place when one is given. Without a track nothing restarts.
TEST(TrackManager, ANewPointingModelRestartsTheStreamingTrackWithItOnTheSameTurn) {
  TrackManager m(places(), model::MountLimits{});
  EXPECT_FALSE(m.set_pointing_model(nullptr, now0()).has_value());  // no track: nothing restarts
  const astro::Star star = on_meridian(600, -30.0);
  const std::uint64_t first = m.track(args(star, 60.0), now0());
  const auto before = take(m, at(20));
  ASSERT_FALSE(before.empty());
  m.take_changed();
  auto model = std::make_shared<const astro::PointingModel>(
      astro::PointingModel("night", {{"IA", 40.0}, {"IE", -25.0}, {"CA", 10.0}}));
  const auto restarted = m.set_pointing_model(model, at(10));
  ASSERT_TRUE(restarted.has_value());
  EXPECT_GT(*restarted, first);
  EXPECT_TRUE(m.take_changed());  // an operator's track: the state file is written again
  const tracking::Track& tr = *m.current();
  EXPECT_EQ(tr.id, *restarted);
  EXPECT_EQ(tr.target, star.name);
  EXPECT_EQ(tr.t0, at(10));
  EXPECT_NEAR(tr.duration_s, 50.0, 1e-9);
  const auto after = take(m, at(25));  // as the ephemeris publishes: up to --horizon ahead
  ASSERT_FALSE(after.empty());
  const auto observe = erfa();
  for (const Sample& x : after) {
    EXPECT_EQ(x.track_id, *restarted);
    const astro::HorizontalPlace sky = observe(star, x.t_ns);
    const astro::AzEl axis = model->sky_to_axis({sky.az_rad, sky.alt_rad});
    EXPECT_NEAR(std::remainder(x.q[0] - axis.az_rad, kTwoPi), 0.0, 1e-12);
    EXPECT_NEAR(x.q[1], axis.el_rad, 1e-12);
  }
  // The same turn: the first new azimuth within the model's shift of the old track's at that instant.
  const Sample* old_at = nullptr;
  for (const Sample& x : before)
    if (x.t_ns == at(10)) old_at = &x;
  ASSERT_NE(old_at, nullptr);
  EXPECT_LT(std::abs(after.front().q[0] - old_at->q[0]), 100 / astro::kArcsecPerRad);
  EXPECT_GT(std::abs(after.front().q[0] - old_at->q[0]) * astro::kArcsecPerRad, 10.0);
  EXPECT_EQ(m.places().site.pointing_model, model);

  // A sync's place replaces the target; after the track's end, or once all its samples are
  // published (its last --horizon seconds), nothing restarts.
  astro::Star there = star;
  there.name = "synced";
  there.dec_rad += 60 / astro::kArcsecPerRad;
  const auto synced = m.set_pointing_model(model, at(30), there);
  ASSERT_TRUE(synced.has_value());
  EXPECT_EQ(m.current()->target, "synced");
  take(m, at(100));
  EXPECT_FALSE(m.set_pointing_model(nullptr, at(40)).has_value());
  EXPECT_EQ(m.places().site.pointing_model, nullptr);
}

// The arguments of pointing-load and pointing-sync as the ephemeris reads them: each bad one
// refused naming the field.
TEST(PointingArgs, ALoadTakesAModelObjectAndASyncATargetWithoutADuration) {
  const astro::Catalogue cat = astro::Catalogue::load_default();
  EXPECT_EQ(service::parse_pointing_load(Json{{"model", {{"name", "m"}, {"terms", {{"IA", 3.0}}}}}}).name(), "m");
  EXPECT_EQ(service::parse_pointing_sync(Json{{"star", "Regulus"}}, cat, now0()).name, "Regulus");
  EXPECT_NEAR(service::parse_pointing_sync(Json{{"ra", "10h00m00s"}, {"dec", 5.0}}, cat, now0()).ra_rad / kDeg, 150.0,
              1e-9);
  for (const auto& [j, why] : std::vector<std::pair<Json, std::string>>{
           {Json::object(), "pointing-load.model: required"},
           {Json{{"model", 3}}, "pointing-load.model"},
           {Json{{"model", {{"name", "m"}, {"terms", {{"IA", 4000.0}}}}}}, "pointing-load.model.terms.IA: 4000 is outside"},
           {Json{{"model", {{"name", "m"}, {"terms", Json::object()}}}, {"extra", 1}}, "pointing-load: unknown field(s): extra"}}) {
    try {
      service::parse_pointing_load(j);
      ADD_FAILURE() << j.dump();
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  }
  for (const auto& [j, why] : std::vector<std::pair<Json, std::string>>{
           {Json::object(), "pointing-sync: give either"},
           {Json{{"star", "Regulus"}, {"duration_s", 5}}, "pointing-sync: unknown field(s): duration_s"},
           {Json{{"star", "Nostar"}}, "pointing-sync.star"},
           {Json{{"ra", "25h"}, {"dec", 0}}, "pointing-sync.ra"}}) {
    try {
      service::parse_pointing_sync(j, cat, now0());
      ADD_FAILURE() << j.dump();
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  }
}

TEST(Site, APointingModelIsReadFromAFileOrInlineAndABadOneIsRefusedNamingTheField) {
  const Json inline_model{{"name", "inline"}, {"terms", {{"IA", 5.0}, {"TF", 2.0}}}};
  const astro::Site s = astro::Site::from_json(Json{{"pointing_model", inline_model}}, "site.json");
  ASSERT_TRUE(s.pointing_model);
  EXPECT_EQ(s.pointing_model->name(), "inline");
  EXPECT_EQ(s.describe_pointing_model(), "pointing model 'inline' (2 terms)");
  EXPECT_FALSE(astro::Site::from_json(Json::object(), "site.json").pointing_model);
  const auto dir = std::filesystem::temp_directory_path() / fmt::format("lmt-site-pm-{}", ::getpid());
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "model.json") << inline_model.dump();
  const astro::Site f = astro::Site::from_json(Json{{"pointing_model", "model.json"}}, "site.json", dir);
  ASSERT_TRUE(f.pointing_model);
  EXPECT_EQ(f.pointing_model->coefficient_arcsec("IA"), 5.0);
  for (const auto& [j, needle] :
       {std::pair{Json{{"pointing_model", {{"name", "x"}, {"terms", {{"IQ", 1}}}}}},
                  "site.json.pointing_model.terms: term 'IQ' is not a term of this model"},
        std::pair{Json{{"pointing_model", "missing.json"}}, "site.json.pointing_model: cannot read the pointing model"},
        std::pair{Json{{"pointing_model", ""}}, "site.json.pointing_model: must name a MODEL.json file"},
        std::pair{Json{{"pointing_model", 3}}, "site.json.pointing_model"}}) {
    try {
      astro::Site::from_json(j, "site.json", dir);
      ADD_FAILURE() << j.dump();
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  std::filesystem::remove_all(dir);
}

// A track's coordinates as astronomers write them ("ra"/"dec" strings or degrees, beside
// "ra_deg"/"dec_deg"), and apparent (JNow) ones taken to ICRS at the time the owner is given.
TEST(TrackArgs, CoordinatesAsWrittenAndApparentOnesAtTheStacksTime) {
  const TimeNs t = parse_utc_iso8601("2026-12-24T03:00:00Z");
  const astro::Catalogue none;
  const double ra = astro::parse_ra("10h08m22.3s", "ra"), dec = astro::parse_dec("+11d58m02s", "dec");
  const auto by_deg = service::parse_track(Json{{"ra_deg", ra}, {"dec_deg", dec}}, none, t);
  for (const Json& args : {Json{{"ra", "10h08m22.3s"}, {"dec", "+11d58m02s"}},
                           Json{{"ra", "10:08:22.3"}, {"dec", "+11:58:02"}, {"frame", "icrs"}},
                           Json{{"ra", ra}, {"dec_deg", dec}}}) {
    const auto a = service::parse_track(args, none, t);
    EXPECT_EQ(a.star.ra_rad, by_deg.star.ra_rad) << args.dump();
    EXPECT_EQ(a.star.dec_rad, by_deg.star.dec_rad) << args.dump();
    EXPECT_EQ(a.star.name, fmt::format("RA {:.4f} Dec {:+.4f}", ra, dec));
    EXPECT_NO_THROW(service::check_track(args, none));
  }
  // Apparent: the JNow place of a position, given back as apparent at the same instant, is it.
  const astro::Star s = astro::star_from_radec(ra, dec);
  const astro::RaDec jnow = astro::jnow_from_icrs(s, t);
  const Json apparent{{"ra", astro::format_ra(jnow.ra_rad / kDeg, 6)},
                      {"dec", astro::format_dec(jnow.dec_rad / kDeg, 5)}, {"frame", "apparent"}};
  const auto a = service::parse_track(apparent, none, t);
  const auto sep_arcsec = [](const astro::Star& x, const astro::Star& y) {
    double p[3], q[3];
    eraS2c(x.ra_rad, x.dec_rad, p);
    eraS2c(y.ra_rad, y.dec_rad, q);
    return eraSepp(p, q) * ERFA_DR2AS;
  };
  EXPECT_LT(sep_arcsec(a.star, s), 0.5e-6 * 15 + 0.5e-5 + 1e-6);  // half the last digits written, and eraAtic13's inverse
  // The epoch is the one given: a year later the same apparent place is another ICRS place
  // (precession alone: ~50"), and ICRS input does not depend on it at all.
  EXPECT_GT(sep_arcsec(service::parse_track(apparent, none, t + 365 * 86400 * kNsPerSecond).star, s), 20.0);
  EXPECT_EQ(service::parse_track(Json{{"ra", "10h08m22.3s"}, {"dec", "+11d58m02s"}}, none, 0).star.ra_rad,
            by_deg.star.ra_rad);

  for (const auto& [args, needle] : {
           std::pair{Json{{"ra", "10h"}, {"ra_deg", 150}, {"dec", 0}}, "track.ra: give \"ra\" or \"ra_deg\", not both"},
           std::pair{Json{{"ra", "25h"}, {"dec", 0}}, "track.ra: '25h' is not a right ascension: hours 25 are not < 24"},
           std::pair{Json{{"ra", "10h"}, {"dec", "+91"}}, "track.dec: '+91' is not a declination"},
           std::pair{Json{{"ra", true}, {"dec", 0}}, "track.ra: expected a string"},
           std::pair{Json{{"ra", "10h"}}, "track.dec: required with \"ra\""},
           std::pair{Json{{"ra", "10h"}, {"dec", 0}, {"frame", "galactic"}}, "track.frame: 'galactic' is not one of"},
           std::pair{Json{{"star", "Vega"}, {"frame", "apparent"}}, "track.frame: a frame applies to coordinates"},
           std::pair{Json{{"ra", "10h"}, {"dec", 0}, {"body", "moon"}}, "not more"},
           std::pair{Json::object(), "\"ra\" (10h08m22.3s"},
       }) {
    for (const bool check : {false, true}) {
      try {
        if (check) service::check_track(args, none);
        else service::parse_track(args, none, t);
        ADD_FAILURE() << args.dump();
      } catch (const ConfigError& e) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      }
    }
  }
}

}  // namespace

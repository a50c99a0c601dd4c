#include "tracking/track_manager.hpp"

#include "astro/bodies.hpp"


#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "astro/wrap.hpp"

namespace lmt::tracking {

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kSetCheckStep_s = 10.0;    // visibility over the track: every 10 s
constexpr double kRiseSearchStep_s = 60.0;  // when below now: coarse search for the rise
constexpr double kRiseSearchSpan_s = 86400.0;
constexpr double kWrapStep_s = 2.0;         // the azimuth path of the wrap choice: at most every 2 s
constexpr double kKeyholeGap_s = 60.0;      // keyhole windows closer than this are one passage
constexpr double kKeyholeSearch_s = 600.0;  // how far past a window's culmination its end is sought

std::string utc(TimeNs t) { return format_utc_iso8601(t, 0); }

}  // namespace

Place make_place(const astro::Star& star, const PlaceModel& m) {
  Place p;
  if (m.model == astro::EphemerisModel::eq83) {
    p.f = [star, site = m.site](TimeNs t) { return astro::eq83_place(star, site, t); };
  } else {
    p.observer = std::make_unique<astro::ErfaObserver>(m.site);
    p.f = [star, obs = p.observer.get()](TimeNs t) { return obs->observe(star, t); };
  }
  p.f = astro::to_axis_angles(std::move(p.f), m.site.pointing_model);  // the sky -> the axis angles
  return p;
}

std::optional<std::pair<double, double>> first_below(const Place& p, double min_alt_rad, TimeNs t0,
                                                     double duration_s) {
  auto alt_at = [&](double dt_s) { return p.f(t0 + seconds_to_ns(dt_s)).alt_rad; };
  double above = 0;  // last instant known above the limit
  for (double dt = kSetCheckStep_s;; dt += kSetCheckStep_s) {
    const double t = std::min(dt, duration_s);
    if (!(alt_at(t) >= min_alt_rad)) {
      double below = t;  // refine the setting instant to 1 s
      while (below - above > 1.0) {
        const double mid = 0.5 * (above + below);
        (alt_at(mid) >= min_alt_rad ? above : below) = mid;
      }
      return std::pair{above, below};
    }
    above = t;
    if (t >= duration_s) return std::nullopt;
  }
}

void check_visible(const astro::Star& star, const PlaceModel& places, double min_alt_deg, TimeNs t0,
                   double duration_s, const Range& duration_range, const std::string& context,
                   const std::string& now) {
  const double min_alt_rad = min_alt_deg / kRadToDeg;
  const Place p = make_place(star, places);
  auto alt_at = [&](double dt_s) { return p.f(t0 + seconds_to_ns(dt_s)).alt_rad; };
  const double alt0 = alt_at(0);
  if (!(alt0 >= min_alt_rad)) {
    std::string msg =
        fmt::format("{}: target '{}' is below the altitude limit {} deg {}{} ({}, altitude {:.3f} deg)", context,
                    star.name, min_alt_deg, now == "now" ? "" : "at ", now, utc(t0), alt0 * kRadToDeg);
    std::optional<double> rise;
    for (double dt = kRiseSearchStep_s; dt <= kRiseSearchSpan_s && !rise; dt += kRiseSearchStep_s)
      if (alt_at(dt) >= min_alt_rad) rise = dt;
    if (rise)
      msg +=
          fmt::format("; it rises above it at about {}, {:.0f} s from {}", utc(t0 + seconds_to_ns(*rise)), *rise, now);
    else
      msg += "; it does not rise above it within 24 h at this site";
    throw ConfigError(msg);
  }
  if (const auto set = first_below(p, min_alt_rad, t0, duration_s)) {
    const auto [above, below] = *set;
    throw ConfigError(fmt::format(
        "{}.duration_s: target '{}' sets below {} deg at {}, {:.0f} s from {}; shorten duration_s to at most "
        "{:.0f} s (allowed {})",
        context, star.name, min_alt_deg, utc(t0 + seconds_to_ns(below)), below, now, std::floor(above),
        duration_range.describe()));
  }
}

// ---- SavedTrack --------------------------------------------------------------------------------

Json SavedTrack::to_json() const {
  return Json{{"_doc", "lmt-ephemeris: the current track, resumed by a restart while it lasts"},
              {"track_id", id},
              {"body", star.body ? Json(astro::to_string(*star.body)) : Json(nullptr)},
              {"star",
               {{"name", star.name},
                {"ra_rad", star.ra_rad},
                {"dec_rad", star.dec_rad},
                {"pm_ra_rad_per_yr", star.pm_ra_rad_per_yr},
                {"pm_dec_rad_per_yr", star.pm_dec_rad_per_yr},
                {"parallax_arcsec", star.parallax_arcsec},
                {"rv_km_s", star.rv_km_s},
                {"vmag", star.vmag}}},
              {"t0_ns", t0},
              {"duration_s", duration_s},
              {"az_offset_rad", az_offset_rad},
              {"ended", ended}};
}

SavedTrack SavedTrack::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  SavedTrack t;
  t.id = static_cast<std::uint64_t>(r.integer("track_id", 1, std::numeric_limits<std::int64_t>::max()));
  ObjectReader sr = r.child("star");
  t.star.name = sr.string("name");
  t.star.ra_rad = sr.number("ra_rad", Range::closed(0.0, 2 * std::numbers::pi));
  t.star.dec_rad = sr.number("dec_rad", Range::closed(-std::numbers::pi / 2, std::numbers::pi / 2));
  t.star.pm_ra_rad_per_yr = sr.number("pm_ra_rad_per_yr", Range::closed(-1e-3, 1e-3));
  t.star.pm_dec_rad_per_yr = sr.number("pm_dec_rad_per_yr", Range::closed(-1e-3, 1e-3));
  t.star.parallax_arcsec = sr.number("parallax_arcsec", Range::closed(0.0, 1.0));
  t.star.rv_km_s = sr.number("rv_km_s", Range::closed(-1e4, 1e4));
  t.star.vmag = sr.number("vmag", Range::closed(-30.0, 30.0));
  sr.finish();
  if (r.has("body") && !r.raw("body").is_null()) {
    try {
      t.star.body = astro::body_from_string(r.string("body"));
    } catch (const ConfigError& e) {
      throw ConfigError(r.field("body") + ": " + e.what());
    }
  }
  t.t0 = r.integer("t0_ns", 1, std::numeric_limits<std::int64_t>::max());
  t.duration_s = r.number("duration_s", service::kTrackDurationRange);
  t.az_offset_rad = r.number("az_offset_rad", Range::closed(-4 * std::numbers::pi, 4 * std::numbers::pi));
  t.ended = r.boolean_or("ended", false);
  r.finish();
  return t;
}

// ---- Track -------------------------------------------------------------------------------------

Track::Track(std::uint64_t id_, const astro::Star& star_, const PlaceModel& m, TimeNs t0_, double duration_s_,
             double az_offset_rad_)
    : id(id_),
      star(star_),
      target(star_.name),
      t0(t0_),
      duration_s(duration_s_),
      k_last(static_cast<std::size_t>(std::ceil(duration_s_ / kPeriod_s - 1e-9)) + 1),
      az_offset_rad(az_offset_rad_),
      place(make_place(star_, m)),
      stream(place.f, t0_, kPeriod_s) {}

TimeNs Track::next_t_ns() const { return t0 + seconds_to_ns(static_cast<double>(stream.count()) * kPeriod_s); }

// ---- TrackManager ------------------------------------------------------------------------------

TrackManager::TrackManager(PlaceModel places, model::MountLimits limits)
    : places_(std::move(places)),
      limits_(std::move(limits)),
      min_alt_rad_(limits_.min_altitude_deg / kRadToDeg),
      bounds_(astro::TrackBounds::from_limits_deg(limits_.v_max_deg_s, limits_.a_max_deg_s2, limits_.j_max_deg_s3,
                                                  limits_.track_fraction)) {}

std::uint64_t TrackManager::track(const service::TrackArgs& a, TimeNs now) {
  if (!(now > 0)) throw ConfigError("track: no time yet (no SimClock)");
  const astro::Star& star = a.star;
  const bool explicit_duration = a.duration_s.has_value();
  double duration_s = a.duration_s.value_or(kDefaultTrackDuration_s);
  if (status_ && status_->estop) throw ConfigError("track: the emergency stop is latched; send 'reset' first");
  if (status_ && status_->parked) throw ConfigError("track: the mount is parked; send 'unpark' first");
  const TimeNs t0 = now;
  const double min_alt_deg = limits_.min_altitude_deg;
  const Place place = make_place(star, places_);
  std::string until;
  if (explicit_duration) {
    check_visible(star, places_, min_alt_deg, t0, duration_s, service::kTrackDurationRange, "track", "now");
  } else {
    // Until it sets below the limit (the setting sample is the last one), or 3600 s.
    check_visible(star, places_, min_alt_deg, t0, 0.0, service::kTrackDurationRange, "track", "now");
    if (const auto set = first_below(place, min_alt_rad_, t0, kDefaultTrackDuration_s)) {
      duration_s = set->second;
      until = fmt::format(", until it sets below {} deg at about {}", min_alt_deg, utc(t0 + seconds_to_ns(set->second)));
    }
  }
  check_keyhole(star, place.f, t0, duration_s);
  const double az_offset = plan_wrap(star, place.f, t0, duration_s);
  pending_.reset();  // a new track supersedes one waiting to be resumed
  return start(star, t0, duration_s, "operator" + until, az_offset, true);
}

std::uint64_t TrackManager::start_unchecked(const astro::Star& star, TimeNs t0, double duration_s,
                                            const std::string& by) {
  return start(star, t0, duration_s, by, 0.0, false);
}

std::uint64_t TrackManager::start(const astro::Star& star, TimeNs t0, double duration_s, const std::string& by,
                                  double az_offset_rad, bool operator_track) {
  if (track_)
    spdlog::info("track {} '{}' replaced after {} samples{}", track_->id, track_->target, track_->stream.count(),
                 track_->streaming ? "" : " (it had ended)");
  // Unique across restarts of the daemon: the start instant in ns (later ids are larger).
  last_track_id_ = std::max(last_track_id_ + 1, static_cast<std::uint64_t>(t0));
  ++tracks_started_;
  track_ = std::make_unique<Track>(last_track_id_, star, places_, t0, duration_s, az_offset_rad);
  operator_track_ = operator_track;
  changed_ = changed_ || operator_track;
  const astro::HorizontalPlace h = track_->place.f(t0);
  spdlog::info(
      "track {} '{}' ({}): start {}, duration {} s, az {:.4f} deg (axis {:.4f} deg), alt {:.4f} deg, model {}",
      track_->id, track_->target, by, format_utc_iso8601(t0, 3), duration_s, h.az_rad * kRadToDeg,
      (h.az_rad + az_offset_rad) * kRadToDeg, h.alt_rad * kRadToDeg, astro::to_string(places_.model));
  return track_->id;
}

void TrackManager::check_keyhole(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0,
                                 double duration_s) const {
  // What is published: [t0, t0 + duration_s + one period].
  const auto windows = astro::find_keyholes(f, t0, duration_s + kPeriod_s, bounds_);
  if (windows.empty()) return;
  const astro::KeyholeWindow& w = windows.front();
  // The whole passage, beyond the track's end too: windows closer than kKeyholeGap_s are one.
  const double search_s = std::max(0.0, static_cast<double>(w.culmination - w.enter) * 1e-9) + kKeyholeSearch_s;
  TimeNs leave = w.leave;
  for (const auto& x : astro::find_keyholes(f, w.enter, search_s, bounds_))
    if (x.enter <= leave + seconds_to_ns(kKeyholeGap_s)) leave = std::max(leave, x.leave);
  const TimeNs after = (leave / kNsPerSecond + 1) * kNsPerSecond;  // the next whole second
  const auto& lim = limits_;
  const double limit = w.order == 1 ? lim.v_max_deg_s[w.axis] : w.order == 2 ? lim.a_max_deg_s2[w.axis]
                                                                             : lim.j_max_deg_s3[w.axis];
  const char* unit = w.order == 1 ? "deg/s" : w.order == 2 ? "deg/s^2" : "deg/s^3";
  std::string msg = fmt::format(
      "track: target '{}' passes {:.4f} deg from the zenith at {}: from {} to {} ({:.1f} s) the {} axis would need "
      "{:.2f} x the {} a track may use (track_fraction {} of {} {} {}): the zenith keyhole",
      star.name, w.zenith_distance_rad * kRadToDeg, format_utc_iso8601(w.culmination, 1),
      format_utc_iso8601(w.enter, 1), format_utc_iso8601(leave, 1), static_cast<double>(leave - w.enter) * 1e-9,
      w.axis == 0 ? "azimuth" : "altitude", w.peak_ratio, astro::need_order_name(w.order), lim.track_fraction,
      w.order == 1 ? "v_max" : w.order == 2 ? "a_max" : "j_max", limit, unit);
  // What is published ends one period after duration_s: that must end before the window.
  const double before_s = std::floor(static_cast<double>(w.enter - t0) * 1e-9 - kPeriod_s);
  if (w.enter > t0 && before_s >= 1.0)
    msg += fmt::format("; give duration_s at most {:.0f} s to end before it enters, or track it after {}", before_s,
                       utc(after));
  else
    msg += fmt::format("; track it after {}", utc(after));
  throw ConfigError(msg);
}

double TrackManager::plan_wrap(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0,
                               double duration_s) const {
  const double span = duration_s + kPeriod_s;
  // Samples no farther apart than 2 s, or than a quarter of the largest step choose_wrap takes
  // (90 deg) at the azimuth rate a track may use (the keyhole check has bounded it).
  const double max_step_s = std::min(kWrapStep_s, 0.25 * (std::numbers::pi / 2) / bounds_.v[0]);
  const auto n = static_cast<std::size_t>(std::ceil(span / max_step_s)) + 1;
  const double period = span / static_cast<double>(n - 1);
  std::vector<double> az(n);
  az[0] = f(t0).az_rad;  // in [0, 2 pi), as the stream's first sample
  for (std::size_t i = 1; i < n; ++i) {
    const double a = f(t0 + seconds_to_ns(period * static_cast<double>(i))).az_rad;
    az[i] = a - 2 * std::numbers::pi * std::round((a - az[i - 1]) / (2 * std::numbers::pi));
  }
  const Eigen::Vector2d range = limits_.azimuth_range_deg;
  const double q1 = status_ ? status_->q1_rad : 0.0;
  astro::WrapChoice c;
  try {
    c = astro::choose_wrap(az, period, q1, range[0] / kRadToDeg, range[1] / kRadToDeg);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(fmt::format("track: target '{}': the cable-wrap check failed: {}", star.name, e.what()));
  }
  const std::string range_s = fmt::format("azimuth_range_deg [{}, {}]", range[0], range[1]);
  auto leaves = [&](const astro::WrapOption& o) {
    return fmt::format("as axis angle {:.1f} deg it leaves the range after {:.0f} s, at {}",
                       o.axis_start_rad * kRadToDeg, o.inside_s, utc(t0 + seconds_to_ns(o.inside_s)));
  };
  const astro::WrapOption* best = c.best();
  if (best == nullptr)
    throw ConfigError(fmt::format("track: target '{}' at azimuth {:.1f} deg is outside {} at every turn of the "
                                  "cable wrap",
                                  star.name, az[0] * kRadToDeg, range_s));
  if (!best->whole) {
    std::string each;
    for (const auto& o : c.options) each += (each.empty() ? "" : "; ") + leaves(o);
    throw ConfigError(fmt::format(
        "track: no turn of the cable wrap keeps target '{}' (azimuth {:.1f} deg now) inside {} for the track's "
        "{} s: {}; the longest duration_s any wrap allows is {:.0f} s",
        star.name, az[0] * kRadToDeg, range_s, duration_s, each, std::max(0.0, std::floor(best->inside_s - kPeriod_s))));
  }
  std::string others;
  for (const auto& o : c.options) {
    if (&o == best) continue;
    others += o.whole ? fmt::format("; the other turn, axis angle {:.1f} deg, stays inside too but is {:.1f} deg "
                                    "farther from q1",
                                    o.axis_start_rad * kRadToDeg, (o.slew_rad - best->slew_rad) * kRadToDeg)
                      : fmt::format("; the other turn, axis angle {:.1f} deg, leaves it after {:.0f} s, at {}",
                                    o.axis_start_rad * kRadToDeg, o.inside_s, utc(t0 + seconds_to_ns(o.inside_s)));
  }
  if (c.options.size() == 1) others = "; no other turn starts inside the range";
  spdlog::info("wrap: az {:.1f} deg as axis angle {:.1f} deg, inside the range [{}, {}] for the whole {} s (q1 {:.1f} "
               "deg{}, {:.1f} deg from it){}",
               az[0] * kRadToDeg, best->axis_start_rad * kRadToDeg, range[0], range[1], duration_s, q1 * kRadToDeg,
               status_ ? " from ControllerStatus" : ": no ControllerStatus yet, assumed 0", best->slew_rad * kRadToDeg,
               others);
  return best->axis_start_rad - az[0];
}

void TrackManager::restore(const SavedTrack& t) {
  last_track_id_ = std::max(last_track_id_, t.id);  // ids stay unique across the restart
  if (t.ended) {
    spdlog::info("saved track {} '{}' had ended; nothing to resume", t.id, t.star.name);
    return;
  }
  spdlog::info("saved track {} '{}' (from {}, {} s) to resume at the first SimClock", t.id, t.star.name, utc(t.t0),
               t.duration_s);
  pending_ = t;
}

std::optional<std::string> TrackManager::resume_saved(TimeNs now) {
  if (!pending_) return std::nullopt;
  const SavedTrack t = *pending_;
  pending_.reset();
  if (now >= t.t0 + seconds_to_ns(t.duration_s) || now < t.t0) {
    spdlog::info("saved track {} '{}' is not current at {} (from {}, {} s); not resumed", t.id, t.star.name, utc(now),
                 utc(t.t0), t.duration_s);
    return std::nullopt;
  }
  track_ = std::make_unique<Track>(t.id, t.star, places_, t.t0, t.duration_s, t.az_offset_rad);
  operator_track_ = true;
  // From the sample at or just before now: the controller skips those it holds, and one that
  // covers now lets it acquire the track again if it had stopped for want of a reference.
  const auto k = static_cast<std::size_t>(std::floor(static_cast<double>(now - t.t0) * 1e-9 / kPeriod_s));
  track_->stream.resume_at(k);
  ++tracks_started_;
  return fmt::format("restarted: resuming track {} of '{}' (from {}) at sample {}", t.id, t.star.name, utc(t.t0), k);
}

std::vector<Sample> TrackManager::due(TimeNs until, std::size_t max_samples, bool& more) {
  more = false;
  std::vector<Sample> out;
  if (!track_) return out;
  while (track_->streaming && track_->next_t_ns() <= until) {
    if (out.size() == max_samples) {
      more = true;
      break;
    }
    if (auto s = next_sample(*track_)) out.push_back(std::move(*s));
  }
  return out;
}

std::optional<Sample> TrackManager::next_sample(Track& tr) {
  const astro::ReferenceSample s = tr.stream.next();
  const std::size_t k = tr.stream.count() - 1;
  const TimeNs t_ns = tr.t0 + seconds_to_ns(s.t_s);
  if (!(std::isfinite(s.t_s) && s.q.allFinite() && s.qd.allFinite() && s.qdd.allFinite())) {
    tr.streaming = false;
    changed_ = changed_ || operator_track_;
    spdlog::error("track {} '{}': sample {} at {} is not finite; not published, streaming stopped", tr.id, tr.target,
                  k, format_utc_iso8601(t_ns, 3));
    return std::nullopt;
  }
  Sample r;
  r.track_id = tr.id;
  r.seq = k;
  r.t_ns = t_ns;
  r.q = s.q;
  r.qd = s.qd;
  r.qdd = s.qdd;
  r.q[0] += tr.az_offset_rad;  // the axis angle in the chosen cable-wrap turn (0: as the batch)
  r.target = tr.target;
  r.last = s.q.y() < min_alt_rad_ || k >= tr.k_last;
  ++published_total_;
  tr.last_t_ns = t_ns;
  tr.last_q1_rad = r.q[0];
  if (s.q.y() < min_alt_rad_) {
    tr.streaming = false;
    spdlog::warn(
        "track {} '{}' ended: the target is below the altitude limit {} deg at {} (altitude {:.4f} deg, "
        "seq {}); that was the last sample, streaming stopped",
        tr.id, tr.target, limits_.min_altitude_deg, format_utc_iso8601(t_ns, 1), s.q.y() * kRadToDeg, k);
  } else if (k >= tr.k_last) {
    tr.streaming = false;
    spdlog::info("track {} '{}' complete: {} s covered, {} samples up to {}; streaming stopped", tr.id, tr.target,
                 tr.duration_s, k + 1, format_utc_iso8601(t_ns, 1));
  }
  if (!tr.streaming) changed_ = changed_ || operator_track_;
  return r;
}

void TrackManager::end() {
  if (!track_ || !track_->streaming) return;
  track_->streaming = false;
  changed_ = changed_ || operator_track_;
}

std::optional<SavedTrack> TrackManager::saved() const {
  if (!track_ || !operator_track_) return std::nullopt;
  return SavedTrack{track_->id, track_->star, track_->t0, track_->duration_s, track_->az_offset_rad,
                    !track_->streaming};
}

void TrackManager::set_atmosphere(double pressure_hpa, double temperature_c, double relative_humidity) {
  places_.site.pressure_hpa = pressure_hpa;
  places_.site.temperature_c = temperature_c;
  places_.site.relative_humidity = relative_humidity;
  if (track_ && track_->place.observer) track_->place.observer->set_atmosphere(pressure_hpa, temperature_c, relative_humidity);
}

std::optional<std::uint64_t> TrackManager::set_pointing_model(std::shared_ptr<const astro::PointingModel> model,
                                                              TimeNs now, const std::optional<astro::Star>& retarget,
                                                              std::string* not_restarted) {
  places_.site.pointing_model = std::move(model);
  if (!track_ || !track_->streaming || !(now > 0) || now < track_->t0) return std::nullopt;
  const TimeNs end = track_->t0 + seconds_to_ns(track_->duration_s);
  if (now >= end) return std::nullopt;
  const astro::Star star = retarget.value_or(track_->star);
  const double remaining_s = static_cast<double>(end - now) * 1e-9;
  // The same turn of the cable wrap: the new stream's first azimuth (in [0, 2 pi)) moved by whole
  // turns to the one nearest the old track's last axis angle (published at most --horizon ahead).
  const Place place = make_place(star, places_);
  try {
    check_keyhole(star, place.f, now, remaining_s);
  } catch (const ConfigError& e) {
    if (not_restarted) *not_restarted = e.what();
    spdlog::warn("track {} not restarted with the new pointing model: {}", track_->id, e.what());
    return std::nullopt;
  }
  // The turn is compared at the old track's last sample's instant (up to --horizon ahead).
  // The new stream starts at its azimuth at now in [0, 2 pi) and is unwrapped from there, as
  // ReferenceStream follows a branch: in steps of at most 10 s (under half a turn outside the
  // keyhole) up to the old track's last sample, whose axis angle picks the turn.
  double az_offset = track_->az_offset_rad;
  if (track_->last_t_ns > 0) {
    double az = place.f(now).az_rad;
    for (TimeNs t = now; t < track_->last_t_ns;) {
      const TimeNs next = std::min(track_->last_t_ns, t + 10 * kNsPerSecond);
      az += std::remainder(place.f(next).az_rad - place.f(t).az_rad, 2 * std::numbers::pi);
      t = next;
    }
    az_offset = 2 * std::numbers::pi * std::round((track_->last_q1_rad - az) / (2 * std::numbers::pi));
  }
  const std::string by = fmt::format("restarted from track {} with pointing model '{}'", track_->id,
                                     places_.site.pointing_model ? places_.site.pointing_model->name() : "none");
  return start(star, now, remaining_s, by, az_offset, operator_track_);
}

}  // namespace lmt::tracking

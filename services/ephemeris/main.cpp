// lmt-ephemeris: owns the operator command "track"; streams the target's TrackReference samples
// (10 Hz position, velocity, acceleration of the observed az/alt) ahead of "now" (DESIGN.md §1, §4).
//   "now" is the plant's SimClock for this mount (Clock, Source::sim): until one arrives there is
//   no time, and a TRACK is rejected.
//   --scenario FILE: the scenario's target is tracked from the scenario's start (its track_id is the start instant in ns)
//   without an operator; its first --horizon seconds are published at once, before any SimClock,
//   so that the controller can answer state 0. The samples come from astro::ReferenceStream with
//   the same place function as sim::make_reference, so that they equal the batch simulator's.
// A track ends when its duration_s is covered, or when the target sets below the telescope's
// altitude limit (that sample is published as the last one, with a warning), or when a new
// TRACK replaces it. Without duration_s an operator's track lasts until the target sets below
// min_altitude_deg or 3600 s, whichever is first; an explicit duration_s past the setting is rejected.
// Operator tracks use the scenario's ephemeris model and refraction when a scenario is given,
// otherwise ERFA with site.json.
// Safe pointing: every operator TRACK is checked before anything changes (a rejected one leaves
// the current track streaming), in this order:
//   * the mount's ControllerStatus (read here, transient-local): refused while parked or while the
//     emergency stop is latched;
//   * visibility over the track (above min_altitude_deg);
//   * the zenith keyhole (astro::find_keyholes): where the track would need more than
//     track_fraction x (v_max, a_max, j_max) on an axis, it is rejected with the window in UTC and
//     what would work (a shorter duration_s, or a start after the window);
//   * the cable wrap (astro::choose_wrap): of the turns A + 360 k inside azimuth_range_deg, the one
//     that stays inside longest (ties: the nearest to the status's q1, or to 0 without a status);
//     rejected, with the longest duration_s any turn allows, when none stays inside for the track.
//   The samples are then published with q[0] in the chosen turn: the azimuth axis angle.
// The scenario's own track (--scenario) is exactly the batch simulator's: no status, keyhole or
// wrap check, first azimuth in [0, 360) deg.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include "astro/keyhole.hpp"
#include "astro/observer.hpp"
#include "astro/reference.hpp"
#include "astro/wrap.hpp"
#include "service/bus.hpp"
#include "service/commands.hpp"
#include "service/daemon.hpp"
#include "service/events.hpp"
#include "service/operator_args.hpp"
#include "sim/scenario.hpp"
#include "util/clock.hpp"

using namespace lmt;

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kPeriod_s = astro::ReferenceTrajectory::kDefaultPeriod_s;  // 10 Hz, as the batch
constexpr double kDefaultHorizon_s = 20.0;
constexpr double kDefaultTrackDuration_s = 3600.0;
constexpr double kSetCheckStep_s = 10.0;    // visibility over the track: every 10 s
constexpr double kRiseSearchStep_s = 60.0;  // when below now: coarse search for the rise
constexpr double kRiseSearchSpan_s = 86400.0;
constexpr std::size_t kMaxSamplesPerPass = 2000;  // keeps the loop responsive after a clock jump
constexpr auto kWaitTimeout = std::chrono::milliseconds(50);
constexpr TimeNs kClockJumpNs = 60 * kNsPerSecond;  // a SimClock step larger than this is reported
constexpr double kWrapStep_s = 2.0;        // the azimuth path of the wrap choice: at most every 2 s
constexpr double kKeyholeGap_s = 60.0;     // keyhole windows closer than this are one passage
constexpr double kKeyholeSearch_s = 600.0; // how far past a window's culmination its end is sought

const Range kHorizonRange{0.0, 600.0, true, false};
using service::kTrackDurationRange;
const Range kScenarioDurationRange{0.0, 172800.0, true, false};  // as Scenario::from_json and --duration

enum Token : dds_attach_t { kSimClockToken = 1, kCommandToken = 2, kShutdownToken = 3 };

/// How observed places are computed: the site (refraction possibly overridden) and the model.
struct PlaceModel {
  astro::Site site;
  astro::EphemerisModel model = astro::EphemerisModel::erfa;
};

/// A place function of one star, owning the ErfaObserver it calls (if any).
struct Place {
  std::unique_ptr<astro::ErfaObserver> observer;
  astro::PlaceFunction f;
};

/// The same place function sim::make_reference builds (common/sim/scenario.cpp).
Place make_place(const astro::Star& star, const PlaceModel& m) {
  Place p;
  if (m.model == astro::EphemerisModel::eq83) {
    p.f = [star, site = m.site](TimeNs t) { return astro::eq83_place(star, site, t); };
  } else {
    p.observer = std::make_unique<astro::ErfaObserver>(m.site);
    p.f = [star, obs = p.observer.get()](TimeNs t) { return obs->observe(star, t); };
  }
  return p;
}

/// One track being streamed: samples k = 0, 1, ... at T0 + k * 0.1 s; q[0] published as the
/// stream's azimuth + az_offset_rad (the cable-wrap turn; 0 for a scenario's track).
struct Track {
  Track(std::uint64_t id_, const astro::Star& star, const PlaceModel& m, TimeNs t0_, double duration_s_,
        double az_offset_rad_)
      : id(id_),
        star(star),
        target(star.name),
        t0(t0_),
        duration_s(duration_s_),
        // The last sample index as ReferenceTrajectory::generate: one sample beyond the end.
        k_last(static_cast<std::size_t>(std::ceil(duration_s_ / kPeriod_s - 1e-9)) + 1),
        az_offset_rad(az_offset_rad_),
        place(make_place(star, m)),
        stream(place.f, t0_, kPeriod_s) {}

  /// The instant of the next sample, exactly as ReferenceStream::next() will compute it.
  TimeNs next_t_ns() const { return t0 + seconds_to_ns(static_cast<double>(stream.count()) * kPeriod_s); }

  std::uint64_t id;
  astro::Star star;
  std::string target;
  TimeNs t0;
  double duration_s;
  std::size_t k_last;
  double az_offset_rad;
  Place place;
  astro::ReferenceStream stream;
  bool streaming = true;
  TimeNs last_t_ns = 0;
};

std::string utc(TimeNs t) { return format_utc_iso8601(t, 0); }

/// Where the target first goes below `min_alt_rad` within (0, duration_s], checked every 10 s and
/// refined to 1 s: (last instant known above, first known below), seconds from t0.
std::optional<std::pair<double, double>> first_below(const Place& p, double min_alt_rad, TimeNs t0, double duration_s) {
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

/// Throws ConfigError unless `star` is above the altitude limit at t0 and stays above it,
/// checked every 10 s, until t0 + duration_s. Says when it rises or sets.
/// `now` names t0 in messages ("now", "the scenario's start"); `duration_range` is what
/// duration_s may be where it was given.
void check_visible(const astro::Star& star, const PlaceModel& places, double min_alt_deg, TimeNs t0, double duration_s,
                   const Range& duration_range, const std::string& context, const std::string& now) {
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

/// What the configuration decides, loaded and validated before any DDS entity exists.
struct Setup {
  sim::Environment env;
  PlaceModel places;
  std::optional<sim::Scenario> scenario;
  astro::Star scenario_star;
  double scenario_duration_s = 0;
};

Setup load_setup(const service::DaemonOptions& o) {
  Setup s;
  s.env = sim::Environment::load(o.config_dir, default_deploy_dir());
  s.places.site = s.env.site;
  if (!o.scenario) return s;
  s.scenario = sim::Scenario::load(*o.scenario);
  // As sim::make_reference: the scenario's model, its refraction overriding site.json.
  s.places.model = s.scenario->ephemeris;
  if (s.scenario->refraction) s.places.site.refraction = *s.scenario->refraction;
  s.scenario_star = sim::resolve_target(s.scenario->target, s.env.catalogue);
  s.scenario_duration_s = o.duration_s.value_or(s.scenario->duration_s);
  check_visible(s.scenario_star, s.places, s.env.telescope.limits.min_altitude_deg, s.scenario->start,
                s.scenario_duration_s, kScenarioDurationRange, o.scenario->filename().string(), "the scenario's start");
  return s;
}

class EphemerisDaemon {
 public:
  EphemerisDaemon(const service::DaemonOptions& o, double horizon_s, std::optional<std::filesystem::path> state_file,
                  service::ShutdownSignal& shutdown)
      : opts_(o),
        horizon_s_(horizon_s),
        state_file_(std::move(state_file)),
        shutdown_(shutdown),
        setup_(load_setup(o)),  // ConfigError (exit 2) before any DDS entity exists
        env_(setup_.env),
        places_(setup_.places),
        scenario_(setup_.scenario),
        min_alt_deg_(env_.telescope.limits.min_altitude_deg),
        min_alt_rad_(min_alt_deg_ / kRadToDeg),
        bounds_(astro::TrackBounds::from_limits_deg(env_.telescope.limits.v_max_deg_s, env_.telescope.limits.a_max_deg_s2,
                                                    env_.telescope.limits.j_max_deg_s3,
                                                    env_.telescope.limits.track_fraction)),
        clock_(Clock::Source::sim),
        bus_(o.domain, o.mode == "realtime"),
        reference_writer_(bus_.participant, bus_.track_reference, dds::qos::track_reference()),
        clock_reader_(bus_.participant, bus_.sim_clock, dds::qos::sim_clock()),
        status_reader_(bus_.participant, bus_.controller_status, dds::qos::status()),
        commands_(bus_, "lmt-ephemeris", o.mount_id, clock_),
        events_(bus_, "lmt-ephemeris", o.mount_id, clock_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        clock_ready_(clock_reader_),
        command_ready_(commands_.reader()) {
    commands_.own("track", [this](const Json& args) { do_track(args); });
    waitset_.attach(clock_ready_, kSimClockToken);
    waitset_.attach(command_ready_, kCommandToken);
    waitset_.attach(guard_, kShutdownToken);
    shutdown_.on_signal([this] { guard_.trigger(); });
  }
  ~EphemerisDaemon() { shutdown_.on_signal(nullptr); }  // the signal thread outlives this object

  int run() {
    std::string started;
    if (scenario_) {
      // The scenario's track starts at its UTC instant, without an operator and without waiting
      // for SimClock: "now" is T0 until the first SimClock arrives.
      start_track(setup_.scenario_star, scenario_->start, setup_.scenario_duration_s,
                  "scenario '" + scenario_->name + "'", 0.0);
      publish_due(scenario_->start);
      started = fmt::format("; scenario '{}': track 1 '{}' from {}, {} samples published", scenario_->name,
                            track_->target, utc(track_->t0), track_->stream.count());
    } else {
      started = "; waiting for SimClock and TRACK commands";
      load_saved_track();
    }
    spdlog::info(
        "lmt-ephemeris ready: mount '{}', domain {}, horizon {} s, model {}, refraction {}, "
        "min altitude {} deg, {} catalogue stars{}",
        opts_.mount_id, opts_.domain, horizon_s_, astro::to_string(places_.model),
        places_.site.refraction ? "on" : "off", min_alt_deg_, env_.catalogue.stars().size(), started);

    bool backlog = false;
    while (!shutdown_.stop_requested()) {
      waitset_.wait(backlog ? std::chrono::nanoseconds(0) : std::chrono::nanoseconds(kWaitTimeout));
      if (shutdown_.stop_requested()) break;
      take_sim_clock();
      take_status();
      if (saved_ && clock_.started()) resume_saved_track();
      commands_.poll();
      backlog = publish_due(now());
    }

    if (track_)
      spdlog::info(
          "lmt-ephemeris stopped: {} TrackReference samples published over {} track(s); last track {} "
          "'{}': {} samples up to {} ({}); last SimClock {}",
          published_total_, tracks_started_, track_->id, track_->target, track_->stream.count(),
          format_utc_iso8601(track_->last_t_ns, 1), track_->streaming ? "was streaming" : "ended",
          clock_.started() ? format_utc_iso8601(clock_.now(), 3) : std::string("none"));
    else
      spdlog::info("lmt-ephemeris stopped: no track was started, 0 samples published; last SimClock {}",
                   clock_.started() ? format_utc_iso8601(clock_.now(), 3) : std::string("none"));
    // Stopped on purpose (SIGTERM/SIGINT): the track ends with it. Only a crash leaves it to resume.
    if (track_ && track_->streaming && !scenario_) {
      track_->streaming = false;
      save_track();
    }
    return 0;
  }

 private:
  /// The system's now; before the first SimClock, a scenario track's start (else 0: no time).
  TimeNs now() const {
    if (clock_.started()) return clock_.now();
    return scenario_ ? scenario_->start : 0;
  }

  void take_sim_clock() {
    clock_reader_.take_each([&](const lmt_SimClock& c) {
      if (c.mount_id == nullptr || opts_.mount_id != c.mount_id || c.t_ns <= 0) return;
      const bool first = !clock_.started();
      const TimeNs before = clock_.now();
      clock_.set_sim_time(c.t_ns);
      if (!first && std::abs(c.t_ns - before) > kClockJumpNs)
        spdlog::warn("SimClock for mount '{}' jumped from {} to {} (step {}): was lmt-plant restarted?", opts_.mount_id,
                     format_utc_iso8601(before, 3), format_utc_iso8601(c.t_ns, 3), c.step);
      if (first) {
        spdlog::info("time: first SimClock for mount '{}' at {} (step {})", opts_.mount_id,
                     format_utc_iso8601(c.t_ns, 3), c.step);
        if (track_ && (c.t_ns < track_->t0 - seconds_to_ns(horizon_s_) ||
                       c.t_ns > track_->t0 + seconds_to_ns(track_->duration_s)))
          spdlog::warn(
              "SimClock at {} lies outside track {} ({} .. +{} s): is the plant running the same "
              "scenario?",
              format_utc_iso8601(c.t_ns, 3), track_->id, utc(track_->t0), track_->duration_s);
      }
    });
  }

  /// The mount's last ControllerStatus (the axis controller's): parked, estop, q1.
  void take_status() {
    status_reader_.take_each([&](const lmt_ControllerStatus& c) {
      if (c.mount_id == nullptr || opts_.mount_id != c.mount_id) return;
      if (!status_)
        spdlog::info("status: first ControllerStatus of mount '{}' at {}: q1 {:.4f} deg{}{}", opts_.mount_id,
                     format_utc_iso8601(c.t_ns, 3), c.q[0] * kRadToDeg, c.parked ? ", parked" : "",
                     c.estop ? ", emergency stop latched" : "");
      status_ = MountStatus{c.t_ns, c.q[0], c.parked, c.estop};
    });
  }

  /// Throws ConfigError when the track would enter the zenith keyhole within what is published
  /// ([t0, t0 + duration_s + one period]): the window in UTC, and what would work.
  void check_keyhole(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0, double duration_s) const {
    const auto windows = astro::find_keyholes(f, t0, duration_s + kPeriod_s, bounds_);
    if (windows.empty()) return;
    const astro::KeyholeWindow& w = windows.front();
    // The whole passage, beyond the track's end too: windows closer than kKeyholeGap_s are one.
    const double search_s = std::max(0.0, static_cast<double>(w.culmination - w.enter) * 1e-9) + kKeyholeSearch_s;
    TimeNs leave = w.leave;
    for (const auto& x : astro::find_keyholes(f, w.enter, search_s, bounds_))
      if (x.enter <= leave + seconds_to_ns(kKeyholeGap_s)) leave = std::max(leave, x.leave);
    const TimeNs after = (leave / kNsPerSecond + 1) * kNsPerSecond;  // the next whole second
    const auto& lim = env_.telescope.limits;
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

  /// The cable-wrap turn of a track over [t0, t0 + duration_s + one period]: its azimuth offset.
  /// Throws ConfigError when no turn keeps it inside azimuth_range_deg for the whole track.
  double plan_wrap(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0, double duration_s) const {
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
    const Eigen::Vector2d range = env_.telescope.limits.azimuth_range_deg;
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

  /// The "track" command: validates everything, then replaces the current track (if any).
  void do_track(const Json& args) {
    const service::TrackArgs a = service::parse_track(args, env_.catalogue);
    const astro::Star& star = a.star;
    const bool explicit_duration = a.duration_s.has_value();
    double duration_s = a.duration_s.value_or(kDefaultTrackDuration_s);
    if (!clock_.started())
      throw ConfigError(
          fmt::format("no time yet: no SimClock from lmt-plant on domain {} (mount '{}'); start "
                      "lmt-plant and retry",
                      opts_.domain, opts_.mount_id));
    take_status();
    if (status_ && status_->estop) throw ConfigError("track: the emergency stop is latched; send 'reset' first");
    if (status_ && status_->parked) throw ConfigError("track: the mount is parked; send 'unpark' first");
    const TimeNs t0 = clock_.now();
    const Place place = make_place(star, places_);
    std::string until;
    if (explicit_duration) {
      check_visible(star, places_, min_alt_deg_, t0, duration_s, kTrackDurationRange, "track", "now");
    } else {
      // Until it sets below the limit (the setting sample is the last one), or 3600 s.
      check_visible(star, places_, min_alt_deg_, t0, 0.0, kTrackDurationRange, "track", "now");
      if (const auto set = first_below(place, min_alt_rad_, t0, kDefaultTrackDuration_s)) {
        duration_s = set->second;
        until = fmt::format(", until it sets below {} deg at about {}", min_alt_deg_,
                            utc(t0 + seconds_to_ns(set->second)));
      }
    }
    check_keyhole(star, place.f, t0, duration_s);
    const double az_offset = plan_wrap(star, place.f, t0, duration_s);
    start_track(star, t0, duration_s, "operator" + until, az_offset);
    saved_.reset();  // a new track supersedes one waiting to be resumed
    save_track();
  }

  // ---- the current track across restarts (--state-file) ------------------------------------

  /// Writes the operator's current track (atomically): what a restart resumes.
  void save_track() {
    if (!state_file_ || !track_) return;
    const auto& st = track_->star;
    const Json j{{"_doc", "lmt-ephemeris: the current track, resumed by a restart while it lasts"},
                 {"track_id", track_->id},
                 {"star",
                  {{"name", st.name},
                   {"ra_rad", st.ra_rad},
                   {"dec_rad", st.dec_rad},
                   {"pm_ra_rad_per_yr", st.pm_ra_rad_per_yr},
                   {"pm_dec_rad_per_yr", st.pm_dec_rad_per_yr},
                   {"parallax_arcsec", st.parallax_arcsec},
                   {"rv_km_s", st.rv_km_s},
                   {"vmag", st.vmag}}},
                 {"t0_ns", track_->t0},
                 {"duration_s", track_->duration_s},
                 {"az_offset_rad", track_->az_offset_rad},
                 {"ended", !track_->streaming}};
    if (const std::string err = save_json_file_atomically(*state_file_, j); !err.empty())
      spdlog::error("--state-file: {}", err);
  }

  /// At start: a saved track that had not ended is resumed once the SimClock tells the time.
  void load_saved_track() {
    if (!state_file_ || !std::filesystem::exists(*state_file_)) return;
    const Json j = load_json_file(*state_file_);
    ObjectReader r(j, state_file_->filename().string());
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
    t.t0 = r.integer("t0_ns", 1, std::numeric_limits<std::int64_t>::max());
    t.duration_s = r.number("duration_s", kTrackDurationRange);
    t.az_offset_rad = r.number("az_offset_rad", Range::closed(-4 * std::numbers::pi, 4 * std::numbers::pi));
    const bool ended = r.boolean_or("ended", false);
    r.finish();
    last_track_id_ = std::max(last_track_id_, t.id);  // ids stay unique across the restart
    if (ended) {
      spdlog::info("{}: track {} '{}' had ended; nothing to resume", state_file_->string(), t.id, t.star.name);
      return;
    }
    spdlog::info("{}: track {} '{}' (from {}, {} s) to resume at the first SimClock", state_file_->string(), t.id,
                 t.star.name, utc(t.t0), t.duration_s);
    saved_ = t;
  }

  void resume_saved_track() {
    const SavedTrack t = *saved_;
    saved_.reset();
    const TimeNs now = clock_.now();
    if (now >= t.t0 + seconds_to_ns(t.duration_s) || now < t.t0) {
      spdlog::info("saved track {} '{}' is not current at {} (from {}, {} s); not resumed", t.id, t.star.name,
                   utc(now), utc(t.t0), t.duration_s);
      return;
    }
    track_ = std::make_unique<Track>(t.id, t.star, places_, t.t0, t.duration_s, t.az_offset_rad);
    // From the sample at or just before now: the controller skips those it holds, and one that
    // covers now lets it acquire the track again if it had stopped for want of a reference.
    const auto k = static_cast<std::size_t>(std::floor(static_cast<double>(now - t.t0) * 1e-9 / kPeriod_s));
    track_->stream.resume_at(k);
    ++tracks_started_;
    events_.info("track_resumed", fmt::format("restarted: resuming track {} of '{}' (from {}) at sample {}", t.id,
                                              t.star.name, utc(t.t0), k));
  }


  void start_track(const astro::Star& star, TimeNs t0, double duration_s, const std::string& by,
                   double az_offset_rad) {
    if (track_)
      spdlog::info("track {} '{}' replaced after {} samples{}", track_->id, track_->target, track_->stream.count(),
                   track_->streaming ? "" : " (it had ended)");
    // Unique across restarts of this daemon: the start instant in ns (later ids are larger).
    last_track_id_ = std::max(last_track_id_ + 1, static_cast<std::uint64_t>(t0));
    ++tracks_started_;
    track_ = std::make_unique<Track>(last_track_id_, star, places_, t0, duration_s, az_offset_rad);
    const astro::HorizontalPlace h = track_->place.f(t0);
    spdlog::info(
        "track {} '{}' ({}): start {}, duration {} s, az {:.4f} deg (axis {:.4f} deg), alt {:.4f} deg, model {}; "
        "streaming {} s ahead",
        track_->id, track_->target, by, format_utc_iso8601(t0, 3), duration_s, h.az_rad * kRadToDeg,
        (h.az_rad + az_offset_rad) * kRadToDeg, h.alt_rad * kRadToDeg, astro::to_string(places_.model), horizon_s_);
  }

  /// Publishes every sample with t_ns <= now + horizon. Returns true when it stopped early
  /// (kMaxSamplesPerPass) and more are due.
  bool publish_due(TimeNs now) {
    if (!track_ || now <= 0) return false;
    const TimeNs until = now + seconds_to_ns(horizon_s_);
    for (std::size_t n = 0; track_->streaming && track_->next_t_ns() <= until; ++n) {
      if (n == kMaxSamplesPerPass) return true;
      publish_next(*track_);
    }
    return false;
  }

  void publish_next(Track& tr) {
    const astro::ReferenceSample s = tr.stream.next();
    const std::size_t k = tr.stream.count() - 1;
    const TimeNs t_ns = tr.t0 + seconds_to_ns(s.t_s);
    if (!(std::isfinite(s.t_s) && s.q.allFinite() && s.qd.allFinite() && s.qdd.allFinite())) {
      tr.streaming = false;
      spdlog::error("track {} '{}': sample {} at {} is not finite; not published, streaming stopped", tr.id, tr.target,
                    k, format_utc_iso8601(t_ns, 3));
      return;
    }
    lmt_TrackReference r{};
    r.mount_id = service::c_str(opts_.mount_id);
    r.t_ns = t_ns;
    r.seq = k;
    r.track_id = tr.id;
    for (int i = 0; i < 2; ++i) {
      r.q[i] = s.q[i];
      r.qd[i] = s.qd[i];
      r.qdd[i] = s.qdd[i];
    }
    r.q[0] += tr.az_offset_rad;  // the axis angle in the chosen cable-wrap turn (0: as the batch)
    r.target = service::c_str(tr.target);
    r.last = s.q.y() < min_alt_rad_ || k >= tr.k_last;
    reference_writer_.write(r);
    ++published_total_;
    tr.last_t_ns = t_ns;
    if (s.q.y() < min_alt_rad_) {
      tr.streaming = false;
      spdlog::warn(
          "track {} '{}' ended: the target is below the altitude limit {} deg at {} (altitude {:.4f} deg, "
          "seq {}); that was the last sample, streaming stopped",
          tr.id, tr.target, min_alt_deg_, format_utc_iso8601(t_ns, 1), s.q.y() * kRadToDeg, k);
    } else if (k >= tr.k_last) {
      tr.streaming = false;
      spdlog::info("track {} '{}' complete: {} s covered, {} samples up to {}; streaming stopped", tr.id, tr.target,
                   tr.duration_s, k + 1, format_utc_iso8601(t_ns, 1));
    }
    if (!tr.streaming && !scenario_) save_track();
  }

  service::DaemonOptions opts_;
  double horizon_s_;
  std::optional<std::filesystem::path> state_file_;
  service::ShutdownSignal& shutdown_;
  const Setup setup_;
  const sim::Environment& env_;
  const PlaceModel& places_;
  const std::optional<sim::Scenario>& scenario_;
  double min_alt_deg_;
  double min_alt_rad_;
  astro::TrackBounds bounds_;  ///< track_fraction x (v_max, a_max, j_max), rad
  Clock clock_;
  service::Bus bus_;
  dds::Writer<lmt_TrackReference> reference_writer_;
  dds::Reader<lmt_SimClock> clock_reader_;
  dds::Reader<lmt_ControllerStatus> status_reader_;
  service::CommandPort commands_;
  service::EventPort events_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  dds::ReadCondition clock_ready_;
  dds::ReadCondition command_ready_;
  /// What the axis controller last said about the mount.
  struct MountStatus {
    TimeNs t_ns = 0;
    double q1_rad = 0;  ///< the azimuth axis angle (unwrapped)
    bool parked = false;
    bool estop = false;
  };
  std::optional<MountStatus> status_;
  std::unique_ptr<Track> track_;
  /// A track saved by the previous run, resumed at the first SimClock.
  struct SavedTrack {
    std::uint64_t id = 0;
    astro::Star star;
    TimeNs t0 = 0;
    double duration_s = 0;
    double az_offset_rad = 0;
  };
  std::optional<SavedTrack> saved_;
  std::uint64_t tracks_started_ = 0;
  std::uint64_t last_track_id_ = 0;
  std::uint64_t published_total_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  return service::run_main(
      "lmt-ephemeris", "Owns TRACK; streams the target's TrackReference samples ahead of the SimClock.",
      {{"horizon", "S", "publish TrackReference samples up to S seconds ahead of now, (0, 600] (default 20)"},
       {"state-file", "FILE", "keep the current track here; a restart resumes it (not with --scenario)"}},
      argc, argv, [&](const CommandLine& cli, const service::DaemonOptions& o) {
        const double horizon_s = cli.number("horizon", kHorizonRange, kDefaultHorizon_s);
        std::optional<std::filesystem::path> state_file;
        if (auto f = cli.str("state-file")) {
          if (o.scenario) throw ConfigError("--state-file: not with --scenario (the scenario's track is its own)");
          state_file = *f;
        }
        EphemerisDaemon d(o, horizon_s, state_file, shutdown);
        return d.run();
      });
}

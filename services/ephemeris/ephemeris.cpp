// lmt-ephemeris: owns the operator commands "track", "pointing-load" and "pointing-sync"; streams the target's TrackReference samples
// (10 Hz PVA of the observed az/alt) --horizon s ahead of "now", the plant's SimClock (docs/ARCHITECTURE.md §1,
// §4; before it, a TRACK is rejected). A DDS adapter over tracking::TrackManager
// (common/tracking/track_manager.hpp: validation, keyhole, cable wrap, setting, resume).
//   --scenario FILE: the scenario's target is tracked from its start without an operator (track_id:
//   the start instant in ns), the first --horizon s published at once, before any SimClock, so that
//   the controller can answer state 0; samples equal the batch simulator's. Operator tracks use the
//   scenario's ephemeris model and refraction, otherwise ERFA with site.json.
//   --state-file FILE keeps the current track; a restart resumes it (Event track_resumed).
// The pointing model in force (site.json's at the start, then each one loaded or synced) is
// published as PointingModelState, which the axis controller's slews follow; a track streaming
// when it changes is restarted with it (common/astro/README.md, "Loading and syncing").
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <optional>
#include <utility>

#include "bus/codec.hpp"
#include "client/samples.hpp"
#include "bus/bus.hpp"
#include "service/commands.hpp"
#include "services/ephemeris/component.hpp"
#include "service/daemon.hpp"
#include "service/events.hpp"
#include "service/inlet.hpp"
#include "service/notify.hpp"
#include "service/operator_args.hpp"
#include "service/sim_clock_voice.hpp"
#include "config/scenario.hpp"
#include "supervisor/track_acks.hpp"
#include "tracking/track_manager.hpp"
#include "astro/sky.hpp"
#include "util/clock.hpp"
#include "weather/weather.hpp"

using namespace lmt;

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kDefaultHorizon_s = 20.0;
constexpr std::size_t kMaxSamplesPerPass = 2000;  // keeps the loop responsive after a clock jump
constexpr auto kWaitTimeout = std::chrono::milliseconds(50);
constexpr std::int64_t kSkyPeriodNs = 100'000'000;  // SkyReadout at 10 Hz (of the ControllerStatus it follows)
constexpr std::int64_t kRecorderCheckNs = 200'000'000;  // a recorder's silence is said within 0.2 s of 3 s
constexpr TimeNs kClockJumpNs = 60 * kNsPerSecond;  // a SimClock step larger than this is reported

const Range kHorizonRange{0.0, 600.0, true, false};
const Range kScenarioDurationRange{0.0, 172800.0, true, false};  // as Scenario::from_json and --duration
constexpr double kMaxSyncArcsec = 3600.0;  // a sync corrects at most 1 deg (the model's coefficients' bound)

enum Token : dds_attach_t { kSimClockToken = 1, kCommandToken = 2, kShutdownToken = 3 };

/// What the configuration decides, loaded and validated before any DDS entity exists.
struct Setup {
  config::Environment env;
  tracking::PlaceModel places;
  std::optional<config::Scenario> scenario;
  astro::Star scenario_star;
  double scenario_duration_s = 0;
};

Setup load_setup(const service::DaemonOptions& o, const std::optional<std::filesystem::path>& eop) {
  Setup s;
  s.env = config::Environment::load(o.config_dir, default_deploy_dir());
  if (eop) s.env.site.load_eop(*eop, "--eop");
  s.places.site = s.env.site;
  if (!o.scenario) return s;
  s.scenario = config::Scenario::load(*o.scenario);
  // As config::make_reference: the scenario's model, its refraction overriding site.json.
  s.places.model = s.scenario->ephemeris;
  if (s.scenario->refraction) s.places.site.refraction = *s.scenario->refraction;
  if (!s.scenario->direct_track()) return s;  // the timeline's tracks are commanded
  s.scenario_star = config::resolve_target(s.scenario->target, s.env.catalogue);
  s.scenario_duration_s = o.duration_s.value_or(s.scenario->duration_s);
  tracking::check_visible(s.scenario_star, s.places, s.env.telescope.limits.min_altitude_deg, s.scenario->start,
                          s.scenario_duration_s, kScenarioDurationRange, o.scenario->filename().string(),
                          "the scenario's start");
  return s;
}

class EphemerisDaemon final : public service::Component {
 public:
  EphemerisDaemon(const service::DaemonOptions& o, double horizon_s, std::optional<std::filesystem::path> state_file,
                  const std::optional<std::filesystem::path>& eop, service::ShutdownSignal& shutdown)
      : opts_(o),
        horizon_s_(horizon_s),
        state_file_(std::move(state_file)),
        shutdown_(shutdown),
        setup_(load_setup(o, eop)),  // ConfigError (exit 2) before any DDS entity exists
        tracks_(setup_.places, setup_.env.telescope.limits),
        clock_(Clock::Source::sim),
        bus_(o.domain, o.mode == "realtime"),
        reference_out_(bus_, dds::qos::track_reference(), o.mount_id),
        clock_voice_(&events_, o.mode == "realtime"),
        clock_listener_(dds::on_liveliness([this](const dds_liveliness_changed_status_t& st) {
          clock_voice_.voice().liveliness(st);
        })),
        clock_reader_(bus_.participant, bus_.sim_clock(), dds::qos::in_mount(dds::qos::sim_clock(), "SimClock", o.mount_id),
                      &clock_listener_),  // its mount's clock only (qos::mount_partitioned)
        status_reader_(bus_.participant, bus_.controller_status(), dds::qos::status()),
        recorder_reader_(bus_.participant, bus_.recorder_health(), dds::qos::recorder_health()),
        weather_reader_(bus_.participant, bus_.weather(), dds::qos::weather()),
        weather_(setup_.places.site, setup_.places.site.weather_stale_s),
        commands_(bus_, "lmt-ephemeris", o.mount_id, clock_),
        events_(bus_, "lmt-ephemeris", o.mount_id, clock_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        clock_ready_(clock_reader_),
        command_ready_(commands_.reader()) {
    clock_voice_.attach(clock_reader_.handle());
    commands_.own_long("track", [this](const std::string& id, const Json& args) { return do_track(id, args); });
    commands_.own_long("pointing-load",
                       [this](const std::string& id, const Json& args) { return do_pointing_load(id, args); });
    commands_.own_long("pointing-sync",
                       [this](const std::string& id, const Json& args) { return do_pointing_sync(id, args); });
    waitset_.attach(clock_ready_, kSimClockToken);
    waitset_.attach(command_ready_, kCommandToken);
    waitset_.attach(guard_, kShutdownToken);
    shutdown_.on_signal([this] { guard_.trigger(); }, this);
  }
  ~EphemerisDaemon() override { shutdown_.on_signal(nullptr, this); }  // the signal thread outlives this object

  void activate() override {
    const auto& scenario = setup_.scenario;
    std::string started;
    if (scenario && !scenario->direct_track()) {
      started = fmt::format("; scenario '{}': {} timeline commands", scenario->name, scenario->commands.size());
    } else if (scenario) {
      // The scenario's track starts at its UTC instant, without an operator and without waiting
      // for SimClock: "now" is T0 until the first SimClock arrives.
      tracks_.start_unchecked(setup_.scenario_star, scenario->start, setup_.scenario_duration_s,
                              "scenario '" + scenario->name + "'");
      publish_due(scenario->start);
      const tracking::Track& tr = *tracks_.current();
      check_eop(tr);
      started = fmt::format("; scenario '{}': track 1 '{}' from {}, {} samples published", scenario->name, tr.target,
                            format_utc_iso8601(tr.t0, 0), tr.stream.count());
    } else {
      started = "; waiting for SimClock and TRACK commands";
      if (state_file_ && std::filesystem::exists(*state_file_))
        tracks_.restore(tracking::SavedTrack::from_json(load_json_file(*state_file_), state_file_->filename().string()));
    }
    spdlog::info(
        "lmt-ephemeris ready: mount '{}', domain {}, horizon {} s, model {}, refraction {}, "
        "min altitude {} deg, {} catalogue stars, EOP {}, {}{}",
        opts_.mount_id, opts_.domain, horizon_s_, astro::to_string(setup_.places.model),
        setup_.places.site.refraction ? "on" : "off", setup_.env.telescope.limits.min_altitude_deg,
        setup_.env.catalogue.stars().size(),
        setup_.places.site.eop ? setup_.places.site.eop->describe() : std::string("from site.json's constants"),
        setup_.places.site.describe_pointing_model(), started);
    if (const auto& m = setup_.places.site.pointing_model)  // which model the axis angles follow, in the record
      events_.info("pointing_model", fmt::format("{}: TrackReference carries axis angles = the observed place through "
                                                 "its forward map (sky rms {} arcsec after its fit)",
                                                 setup_.places.site.describe_pointing_model(),
                                                 m->rms_after_arcsec ? format_number(*m->rms_after_arcsec, 4)
                                                                     : std::string("not stated")));

    if (model_writer_) publish_model(site_model_state());
    notify_.ready();
  }

  int run() override {
    bool backlog = false;
    while (!shutdown_.stop_requested()) {
      waitset_.wait(backlog ? std::chrono::nanoseconds(0) : std::chrono::nanoseconds(kWaitTimeout));
      if (shutdown_.stop_requested()) break;
      take_sim_clock();
      take_status();
      watch_recorders();
      model_acks_.check(Clock::monotonic_ns());
      take_weather();
      publish_sky();
      feed_timeline();
      if (tracks_.resume_pending() && clock_.started())
        if (auto text = tracks_.resume_saved(clock_.now())) {
          events_.info("track_resumed", *text);
          check_eop(*tracks_.current());
        }
      commands_.poll();
      backlog = publish_due(now());
      notify_.alive();
    }
    return 0;
  }

  void deactivate() override {
    const std::string last_clock = clock_.started() ? format_utc_iso8601(clock_.now(), 3) : std::string("none");
    if (const tracking::Track* tr = tracks_.current())
      spdlog::info(
          "lmt-ephemeris stopped: {} TrackReference samples published over {} track(s); last track {} "
          "'{}': {} samples up to {} ({}); last SimClock {}",
          tracks_.published_total(), tracks_.tracks_started(), tr->id, tr->target, tr->stream.count(),
          format_utc_iso8601(tr->last_t_ns, 1), tr->streaming ? "was streaming" : "ended", last_clock);
    else
      spdlog::info("lmt-ephemeris stopped: no track was started, 0 samples published; last SimClock {}", last_clock);
    // Stopped on purpose (SIGTERM/SIGINT): the track ends with it. Only a crash leaves it to resume.
    tracks_.end();
    save_track();
  }

 private:
  /// The system's now; before the first SimClock, a scenario track's start (else 0: no time).
  TimeNs now() const {
    if (clock_.started()) return clock_.now();
    return setup_.scenario ? setup_.scenario->start : 0;
  }

  void take_sim_clock() {
    // "Now" from the plant's SimClock only: one writer followed, and only a clock that continues
    // itself (service::SimClockVoice: a second writer, or a jump, is refused with one Event).
    clock_reader_.take_each_with_info([&](const lmt_SimClock& c, const dds_sample_info_t& info) {
      if (opts_.mount_id != c.mount_id || c.t_ns <= 0) return;
      if (!clock_voice_.take(c.t_ns, c.step, c.step_s, info)) return;
      const bool first = !clock_.started();
      const TimeNs before = clock_.now();
      clock_.set_sim_time(c.t_ns);
      if (!first && std::abs(c.t_ns - before) > kClockJumpNs)
        spdlog::warn("SimClock for mount '{}' jumped from {} to {} (step {}): was lmt-plant restarted?", opts_.mount_id,
                     format_utc_iso8601(before, 3), format_utc_iso8601(c.t_ns, 3), c.step);
      if (!first) return;
      spdlog::info("time: first SimClock for mount '{}' at {} (step {})", opts_.mount_id, format_utc_iso8601(c.t_ns, 3),
                   c.step);
      const tracking::Track* tr = tracks_.current();
      if (tr && (c.t_ns < tr->t0 - seconds_to_ns(horizon_s_) || c.t_ns > tr->t0 + seconds_to_ns(tr->duration_s)))
        spdlog::warn("SimClock at {} lies outside track {} ({} .. +{} s): is the plant running the same scenario?",
                     format_utc_iso8601(c.t_ns, 3), tr->id, format_utc_iso8601(tr->t0, 0), tr->duration_s);
    }, [&](const lmt_SimClock& key, const dds_sample_info_t& info) {
      if (opts_.mount_id == key.mount_id) clock_voice_.voice().ended(info);
    });
  }

  /// The mount's last ControllerStatus (the axis controller's): parked, estop, q1.
  void take_status() {
    status_reader_.take_each([&](const lmt_ControllerStatus& c) {
      if (opts_.mount_id != c.mount_id) return;
      if (!tracks_.status())
        spdlog::info("status: first ControllerStatus of mount '{}' at {}: q1 {:.4f} deg{}{}", opts_.mount_id,
                     format_utc_iso8601(c.t_ns, 3), c.q[0] * kRadToDeg, c.parked ? ", parked" : "",
                     c.estop ? ", emergency stop latched" : "");
      tracks_.set_status({c.t_ns, c.q[0], c.parked, c.estop});
      sky_q_ = {c.t_ns,           c.q[0],           c.q[1],          static_cast<int>(c.mode), c.offset_arcsec[0],
                c.offset_arcsec[1], c.on_target,    c.guide_arcsec[0], c.guide_arcsec[1]};
      model_acks_.status(c.pointing_model_id);
      track_acks_.status({c.t_ns, static_cast<int>(c.mode), c.track_id, c.eta_s, c.motion_command,
                          c.on_target, c.estop, static_cast<supervisor::FaultCode>(c.fault_code),
                          c.fault_reason});
    });
  }

  /// The recorders' health (lmt-telemetry): a recorder that stops or falls silent is said here, in
  /// an Event of this daemon's, which outlives the recorder (its own health and Events die with
  /// its writers). This daemon is there for as long as the mount is, and is not in the 1 kHz loop.
  void watch_recorders() {
    const std::int64_t now = Clock::monotonic_ns();
    recorder_reader_.take_each([&](const lmt_RecorderHealth& h) { recorders_.update(bus::decode(h), now); });
    if (now < next_recorder_check_) return;
    next_recorder_check_ = now + kRecorderCheckNs;
    for (const auto& a : recorders_.check(now)) events_.publish(static_cast<lmt_EventSeverity>(a.severity), a.code, a.text);
  }

  /// The site's weather (lmt-weather), for refraction: the newest fresh sample, else site.json's
  /// standard atmosphere (weather::Freshness, with an Event on each change), applied to the
  /// samples not yet computed. With refraction off it is not used (the paper's scenarios).
  void take_weather() {
    const TimeNs t = now();
    weather_reader_.take_each([&](const lmt_Weather& w) {
      if (!setup_.places.site.refraction) {
        if (!weather_ignored_said_)
          spdlog::info("Weather from station '{}' not used: refraction is off (site.json or the scenario)", w.station);
        weather_ignored_said_ = true;
        return;
      }
      if (auto c = weather_.received(bus::decode(w), t)) say(*c);
    });
    if (!setup_.places.site.refraction || t <= 0) return;
    if (auto c = weather_.check(t)) say(*c);
    const weather::Atmosphere& a = weather_.atmosphere();
    if (a == applied_atmosphere_) return;
    applied_atmosphere_ = a;
    tracks_.set_atmosphere(a.pressure_hpa, a.temperature_c, a.relative_humidity);
  }
  /// SkyReadout (astro/sky.hpp): the last ControllerStatus's axis angles through the pointing
  /// model's inverse, then RA/Dec, hour angle, sidereal time, airmass, parallactic angle, and the
  /// current target's place and the on-sky error. At most every kSkyPeriodNs, and only for a new
  /// status. The site is the tracks' own: the same model and atmosphere as the references.
  void publish_sky() {
    const std::int64_t mono = Clock::monotonic_ns();
    if (!sky_writer_ || !sky_q_ || sky_q_->t_ns <= 0 || sky_q_->t_ns == sky_published_t_ || mono < next_sky_) return;
    next_sky_ = mono + kSkyPeriodNs;
    sky_published_t_ = sky_q_->t_ns;
    const astro::Site& site = tracks_.places().site;
    constexpr double kDegPerRad = 180.0 / std::numbers::pi;
    try {
      const astro::HorizontalPlace here = astro::observed_from_axis(sky_q_->q1, sky_q_->q2, site.pointing_model.get());
      const astro::SkyPosition p = astro::sky_at(here, site, sky_q_->t_ns);
      bus::SkyReadout r;
      r.mount_id = opts_.mount_id;
      r.t_ns = sky_q_->t_ns;
      r.q_axis_deg[0] = sky_q_->q1 * kDegPerRad;
      r.q_axis_deg[1] = sky_q_->q2 * kDegPerRad;
      r.az_deg = here.az_rad * kDegPerRad;
      r.alt_deg = here.alt_rad * kDegPerRad;
      r.ra_icrs_deg = p.icrs.ra_rad * kDegPerRad;
      r.dec_icrs_deg = p.icrs.dec_rad * kDegPerRad;
      r.ra_app_deg = p.apparent.ra_rad * kDegPerRad;
      r.dec_app_deg = p.apparent.dec_rad * kDegPerRad;
      r.ha_deg = p.ha_rad * kDegPerRad;
      r.lst_deg = p.lst_rad * kDegPerRad;
      r.airmass = p.airmass;
      r.parallactic_deg = p.parallactic_rad * kDegPerRad;
      // The current track while the instant is inside it (a scenario's track is published whole
      // ahead of time, so "streaming" ends before the track does).
      const tracking::Track* tr = tracks_.current();
      if (tr && sky_q_->t_ns >= tr->t0 && sky_q_->t_ns <= tr->t0 + seconds_to_ns(tr->duration_s) &&
          (tr->streaming || tr->last_t_ns >= sky_q_->t_ns)) {
        if (!sky_observer_) sky_observer_ = std::make_unique<astro::ErfaObserver>(site);
        sky_observer_->set_atmosphere(site.pressure_hpa, site.temperature_c, site.relative_humidity);
        const astro::HorizontalPlace there = sky_observer_->observe(tr->star, sky_q_->t_ns);
        const astro::SkyPosition t = astro::sky_at(there, site, sky_q_->t_ns);
        r.has_target = true;
        r.target = tr->target;
        r.target_az_deg = there.az_rad * kDegPerRad;
        r.target_alt_deg = there.alt_rad * kDegPerRad;
        r.target_ra_icrs_deg = t.icrs.ra_rad * kDegPerRad;
        r.target_dec_icrs_deg = t.icrs.dec_rad * kDegPerRad;
        r.target_ra_app_deg = t.apparent.ra_rad * kDegPerRad;
        r.target_dec_app_deg = t.apparent.dec_rad * kDegPerRad;
        r.on_sky_error_arcsec = astro::on_sky_error_rad(here, there) * astro::kArcsecPerRad;
      }
      r.pointing_model = site.pointing_model ? site.pointing_model->name() : "none";
      r.atmosphere = site.refraction ? weather_.atmosphere().from : "off";
      lmt_SkyReadout s{};
      bus::encode(r, s);
      sky_writer_->write(s);
    } catch (const std::runtime_error& e) {  // a model's inverse that did not converge, an ERFA date
      if (!sky_error_said_) spdlog::error("SkyReadout not published: {}", e.what());
      sky_error_said_ = true;
    }
  }

  void say(const weather::Freshness::Change& c) {
    if (c.warning)
      events_.warning(c.code, c.text);
    else
      events_.info(c.code, c.text);
  }

  /// The "track" command: TrackManager validates everything, then replaces the current track.
  /// A scenario's timeline commands this daemon owns, each at the instant of the plant's step
  /// where its t_s falls (the first k with k h >= t_s), as lmt-sim gives it to the same manager.
  void feed_timeline() {
    if (!setup_.scenario || !clock_.started()) return;
    const config::Scenario& sc = *setup_.scenario;
    while (next_command_ < sc.commands.size()) {
      const config::TimelineCommand& c = sc.commands[next_command_];
      auto k = static_cast<long>(std::ceil(c.t_s / sc.step_s));
      while (k > 0 && static_cast<double>(k - 1) * sc.step_s >= c.t_s) --k;
      while (static_cast<double>(k) * sc.step_s < c.t_s) ++k;
      const TimeNs at = sc.start + seconds_to_ns(static_cast<double>(k) * sc.step_s);
      if (clock_.now() < at) return;
      ++next_command_;
      if (!commands_.desk().owns(c.name)) continue;
      command_now_ = at;
      commands_.desk().handle(c.id, supervisor::CommandDesk::kTimeline, c.name, c.args.dump(), supervisor::CommandDesk::kTimeline);
      command_now_.reset();
      publish_due(at);
    }
  }

  /// In progress until the mount is on target on this track (TrackAcks, from ControllerStatus):
  /// its duration is the join's, announced once the axis controller has planned it.
  double do_track(const std::string& id, const Json& args) {
    if (!clock_.started()) service::check_track(args, setup_.env.catalogue);  // its reasons first, then the clock's
    if (!clock_.started())
      throw ConfigError(fmt::format("no time yet: no SimClock from lmt-plant on domain {} (mount '{}'); start "
                                    "lmt-plant and retry",
                                    opts_.domain, opts_.mount_id));
    // Apparent ("frame": "apparent") coordinates become ICRS at the stack's time of the command.
    const TimeNs now = command_now_.value_or(clock_.now());
    const service::TrackArgs a = service::parse_track(args, setup_.env.catalogue, now);
    take_status();
    track_acks_.started(id, tracks_.track(a, now));
    spdlog::info("track {}: streaming {} s ahead", tracks_.current()->id, horizon_s_);
    check_eop(*tracks_.current());
    save_track();
    return 0;
  }

  /// The pointing model of site.json, as the first PointingModelState.
  bus::PointingModelState site_model_state() {
    bus::PointingModelState m;
    const auto& pm = tracks_.places().site.pointing_model;
    m.name = pm && !pm->empty() ? pm->name() : "none";
    m.model = pm && !pm->empty() ? pm->to_json().dump() : "";
    m.source = "site.json";
    return m;
  }

  /// Publishes `m` as the model in force (its id and instant set here). ConfigError, with nothing
  /// published, when this identity may not write PointingModelState or the model is too large.
  std::int64_t publish_model(bus::PointingModelState m) {
    m.mount_id = opts_.mount_id;
    m.t_ns = clock_.started() ? clock_.now() : 0;
    m.id = std::max(model_id_ + 1, Clock::wall_now());  // unique across restarts: later ones larger
    lmt_PointingModelState s{};
    bus::encode(m, s);
    if (!model_writer_)
      throw ConfigError("this identity's permissions grant no write on PointingModelState (a keystore from before "
                        "it: deploy/pki.sh renew DIR ephemeris --only permissions renews them)");
    model_writer_->write(s);
    model_id_ = m.id;
    return m.id;
  }

  /// The model `m` in force from now: published for the axis controller, then the ephemeris's
  /// own (a track streaming is restarted with it, of `retarget` when given). Returns what it did.
  std::string adopt_model(const std::string& id, std::shared_ptr<const astro::PointingModel> m,
                          const std::string& source, const std::optional<astro::Star>& retarget) {
    bus::PointingModelState st;
    st.name = m && !m->empty() ? m->name() : "none";
    st.model = m && !m->empty() ? m->to_json().dump() : "";
    st.source = source;
    const std::int64_t model_id = publish_model(std::move(st));  // refused: nothing has changed
    const tracking::Track* before = tracks_.current();
    const std::string was = before ? fmt::format("track {} '{}'", before->id, before->target) : std::string();
    std::string not_restarted;
    const auto restarted = tracks_.set_pointing_model(m, clock_.started() ? clock_.now() : 0, retarget, &not_restarted);
    model_acks_.started(id, model_id, Clock::monotonic_ns());
    std::string text = fmt::format("pointing model {} '{}' ({} terms) in force, from {}", model_id,
                                   m ? m->name() : "none", m ? m->terms().size() : 0, source);
    if (restarted) {
      track_acks_.continued(*restarted);
      text += fmt::format("; {} restarted with it as track {} '{}' (the mount joins it)", was, *restarted,
                          tracks_.current()->target);
      check_eop(*tracks_.current());
      publish_due(now());
    }
    if (!not_restarted.empty()) {
      text += "; the current track keeps its samples with the previous model: restarted with this one it would "
              "not pass: " + not_restarted;
      events_.warning("pointing_model", text);
    } else {
      events_.info("pointing_model", text);
    }
    spdlog::info("{}", text);
    return text;
  }

  /// `pointing-load`: a MODEL.json's content, checked whole before anything changes.
  double do_pointing_load(const std::string& id, const Json& args) {
    auto m = std::make_shared<const astro::PointingModel>(service::parse_pointing_load(args));
    // A track restarted with it starts without the operator's offset and the guiding, which belong
    // to a track: refused while they are in force, rather than dropped without a word.
    take_status();
    if (sky_q_ && tracks_.current() && tracks_.current()->streaming &&
        (sky_q_->offset_az_arcsec != 0 || sky_q_->offset_alt_arcsec != 0 || sky_q_->guide_east_arcsec != 0 ||
         sky_q_->guide_north_arcsec != 0))
      throw ConfigError(fmt::format("pointing-load: the current track carries an operator offset ({}, {}) arcsec "
                                    "and guiding ({:.2f}, {:.2f}) arcsec, which the track restarted with the model "
                                    "would drop: clear the offset ('offset' 0 0) or load between tracks",
                                    sky_q_->offset_az_arcsec, sky_q_->offset_alt_arcsec, sky_q_->guide_east_arcsec,
                                    sky_q_->guide_north_arcsec));
    adopt_model(id, m, "pointing-load " + id, std::nullopt);
    return 0;
  }

  /// `pointing-sync`: the mount's axis angles of the last ControllerStatus point at the target
  /// given (its observed place at that instant, with the tracks' atmosphere): IA and IE change so
  /// that the model says so exactly (astro::IndexSync). Refused while the mount slews (its axis
  /// angles are no position) or tracks without being on target yet, with an operator's offset in force (the sync would absorb it: clear
  /// it, or record the observation with `lmtctl pointing add`), or without a recent status.
  double do_pointing_sync(const std::string& id, const Json& args) {
    if (!clock_.started())
      throw ConfigError(fmt::format("pointing-sync: no time yet: no SimClock from lmt-plant on domain {}",
                                    opts_.domain));
    const astro::Star star = service::parse_pointing_sync(args, setup_.env.catalogue, clock_.now());
    take_status();
    constexpr TimeNs kFreshNs = 2 * kNsPerSecond;
    if (!sky_q_ || clock_.now() - sky_q_->t_ns > kFreshNs)
      throw ConfigError("pointing-sync: no ControllerStatus from lmt-axis-controller within 2 s: the axis angles "
                        "are not known");
    if (sky_q_->mode == lmt_MODE_SLEWING)
      throw ConfigError("pointing-sync: the mount is slewing; sync once it has stopped or is tracking");
    if (sky_q_->offset_az_arcsec != 0 || sky_q_->offset_alt_arcsec != 0)
      throw ConfigError(fmt::format("pointing-sync: an operator offset of ({}, {}) arcsec is in force, which the "
                                    "sync would absorb: send 'offset' 0 0 first, or record the observation with "
                                    "'lmtctl pointing add'",
                                    sky_q_->offset_az_arcsec, sky_q_->offset_alt_arcsec));
    if (sky_q_->mode == lmt_MODE_TRACKING && !sky_q_->on_target)
      throw ConfigError("pointing-sync: the mount is not yet on its track (still joining or settling): its axis "
                        "angles are no position to sync; sync once it is on target");
    // The target's observed place, the model's "sky": the tracks' own place function without a model.
    tracking::PlaceModel sky = tracks_.places();
    sky.site.pointing_model.reset();
    const astro::HorizontalPlace there = tracking::make_place(star, sky).f(sky_q_->t_ns);
    const auto& current = tracks_.places().site.pointing_model;
    std::string base = current && !current->empty() ? current->name() : "sync";
    if (const auto cut = base.find(" +sync "); cut != std::string::npos) base.resize(cut);
    base.resize(std::min<std::size_t>(base.size(), 40));
    const std::string name = base + " +sync " + format_utc_iso8601(clock_.now(), 0).substr(11, 8);
    astro::IndexSync s = astro::IndexSync::make(current.get(), {there.az_rad, there.alt_rad},
                                                {sky_q_->q1, sky_q_->q2}, name, kMaxSyncArcsec, "pointing-sync");
    adopt_model(id, std::make_shared<const astro::PointingModel>(std::move(s.model)),
                fmt::format("pointing-sync {} on '{}' (IA {:+.2f}, IE {:+.2f} arcsec: {:.2f} arcsec on the sky)", id,
                            star.name, s.d_ia_arcsec, s.d_ie_arcsec, s.on_sky_arcsec),
                star);
    return 0;
  }

  /// One WARN Event (eop_fallback) per edge of the EOP table a track runs past: the observed place
  /// falls back to site.json's constants there, and the Event says how stale and what it costs.
  void check_eop(const tracking::Track& tr) {
    const TimeNs end = tr.t0 + seconds_to_ns(tr.duration_s);
    if (auto text = eop_warnings_.check(setup_.places.site, tr.t0, end)) events_.warning("eop_fallback", *text);
  }

  /// Writes the operator's current track (atomically) when it changed: what a restart resumes.
  void save_track() {
    if (!tracks_.take_changed() || !state_file_) return;
    if (const auto saved = tracks_.saved())
      if (const std::string err = save_json_file_atomically(*state_file_, saved->to_json()); !err.empty())
        spdlog::error("--state-file: {}", err);
  }

  /// Publishes every sample with t_ns <= now + horizon. Returns true when it stopped early
  /// (kMaxSamplesPerPass) and more are due.
  bool publish_due(TimeNs now) {
    if (now <= 0) return false;
    bool more = false;
    for (const tracking::Sample& s : tracks_.due(now + seconds_to_ns(horizon_s_), kMaxSamplesPerPass, more)) {
      lmt_TrackReference r{};
      r.t_ns = s.t_ns;
      r.seq = s.seq;
      r.track_id = s.track_id;
      for (int i = 0; i < 2; ++i) {
        r.q[i] = s.q[i];
        r.qd[i] = s.qd[i];
        r.qdd[i] = s.qdd[i];
      }
      bus::put(r.target, s.target, "TrackReference.target", bus::Oversize::truncate);
      r.last = s.last;
      reference_out_.write(r);
    }
    save_track();
    return more;
  }

  service::DaemonOptions opts_;
  double horizon_s_;
  std::optional<std::filesystem::path> state_file_;
  service::ShutdownSignal& shutdown_;
  service::Notifier::Part notify_{"lmt-ephemeris"};  ///< systemd: READY=1, WATCHDOG=1 from the loop
  const Setup setup_;
  tracking::TrackManager tracks_;
  Clock clock_;
  bus::Bus bus_;
  service::Outlet<lmt_TrackReference> reference_out_;
  /// None when this identity's permissions grant no SkyReadout (a keystore issued before it):
  /// said once at the start; `deploy/pki.sh renew DIR ephemeris --only permissions` renews them.
  /// A writer this identity's permissions may not grant (a keystore issued before the topic):
  /// none, said once at the start with what goes without it; `deploy/pki.sh renew DIR ephemeris
  /// --only permissions` renews them.
  template <class T>
  static std::optional<dds::Writer<T>> optional_writer(const bus::Bus& bus, const dds::Topic<T>& topic,
                                                       const dds::Qos& qos, const char* name, const char* without) {
    try {
      return std::optional<dds::Writer<T>>(std::in_place, bus.participant, topic, qos);
    } catch (const dds::DdsError& e) {
      if (e.code() != DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) throw;
      spdlog::warn("this identity's permissions grant no write on {} (a keystore from before it: deploy/pki.sh renew "
                   "DIR ephemeris --only permissions renews them); {}",
                   name, without);
      return std::nullopt;
    }
  }
  std::optional<dds::Writer<lmt_SkyReadout>> sky_writer_ =
      optional_writer(bus_, bus_.sky_readout(), dds::qos::sky_readout(), "SkyReadout", "the clients show no sky readout");
  struct AxisAngles {
    TimeNs t_ns = 0;
    double q1 = 0, q2 = 0;
    int mode = 0;  ///< idl ControllerMode
    double offset_az_arcsec = 0, offset_alt_arcsec = 0;
    bool on_target = false;
    double guide_east_arcsec = 0, guide_north_arcsec = 0;
  };
  std::optional<AxisAngles> sky_q_;  ///< the last ControllerStatus's instant and axis angles
  TimeNs sky_published_t_ = 0;
  std::int64_t next_sky_ = 0;
  std::unique_ptr<astro::ErfaObserver> sky_observer_;  ///< the target's place, with the tracks' atmosphere
  bool sky_error_said_ = false;
  service::SimClockVoice clock_voice_;  ///< before the listener that feeds it liveliness
  dds::Listener clock_listener_;       ///< before the reader it is attached to
  dds::Reader<lmt_SimClock> clock_reader_;
  dds::Reader<lmt_ControllerStatus> status_reader_;
  dds::Reader<lmt_RecorderHealth> recorder_reader_;
  client::RecorderWatch recorders_;
  dds::Reader<lmt_Weather> weather_reader_;
  weather::Freshness weather_;
  weather::Atmosphere applied_atmosphere_{setup_.places.site.pressure_hpa, setup_.places.site.temperature_c,
                                          setup_.places.site.relative_humidity, ""};
  bool weather_ignored_said_ = false;
  std::int64_t next_recorder_check_ = 0;
  service::CommandPort commands_;
  supervisor::TrackAcks track_acks_{commands_.desk()};
  supervisor::ModelAcks model_acks_{commands_.desk()};
  /// None with an older keystore: then pointing-load and pointing-sync are refused saying so.
  std::optional<dds::Writer<lmt_PointingModelState>> model_writer_ =
      optional_writer(bus_, bus_.pointing_model(), dds::qos::pointing_model(), "PointingModelState",
                      "the axis controller's slews keep site.json's pointing model, and pointing-load / pointing-sync "
                      "are refused");
  std::int64_t model_id_ = 0;  ///< the last PointingModelState published
  service::EventPort events_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  dds::ReadCondition clock_ready_;
  dds::ReadCondition command_ready_;
  astro::EopWarnings eop_warnings_;
  std::size_t next_command_ = 0;       ///< the scenario timeline's next command
  std::optional<TimeNs> command_now_;  ///< a timeline command's instant, while it is handled
};

}  // namespace

service::ComponentSpec lmt::daemons::ephemeris_component() {
  return {
      "lmt-ephemeris", "Owns TRACK; streams the target's TrackReference samples ahead of the SimClock.",
      {{"horizon", "S", "publish TrackReference samples up to S seconds ahead of now, (0, 600] (default 20)"},
       {"state-file", "FILE", "keep the current track here; a restart resumes it (not with --scenario)"},
       {"eop", "FILE", "IERS finals2000A table for UT1-UTC and the pole (default: site.json's eop_file, else its constants)"}},
      [](const CommandLine& cli, const service::DaemonOptions& o,
         service::ShutdownSignal& shutdown) -> std::unique_ptr<service::Component> {
        const double horizon_s = cli.number("horizon", kHorizonRange, kDefaultHorizon_s);
        std::optional<std::filesystem::path> state_file;
        if (auto f = cli.str("state-file")) {
          if (o.scenario) throw ConfigError("--state-file: not with --scenario (the scenario's track is its own)");
          state_file = *f;
        }
        std::optional<std::filesystem::path> eop;
        if (auto f = cli.str("eop")) eop = *f;
        return std::make_unique<EphemerisDaemon>(o, horizon_s, state_file, eop, shutdown);
      }};
}

#pragma once
// The ephemeris's track manager: the operator's "track" command validated against the sky and the
// mount, the samples of the current track streamed in order, and the track carried across a
// restart. Plain values in and out: no DDS, no clock (the caller passes "now"). lmt-ephemeris
// (services/ephemeris) is its DDS adapter; the unit tests drive it directly.
//
// Every operator TRACK is checked before anything changes (a refused one throws ConfigError with
// the reason and leaves the current track streaming), in this order:
//   * the mount's status (the caller's last ControllerStatus): refused while the emergency stop is
//     latched ("send 'reset' first") or while parked ("send 'unpark' first");
//   * visibility over the track (above min_altitude_deg; says when it rises or sets). Without
//     duration_s a track lasts until the target sets below min_altitude_deg or 3600 s, whichever
//     is first; an explicit duration_s past the setting is refused;
//   * the zenith keyhole (astro::find_keyholes): where the track would need more than
//     track_fraction x (v_max, a_max, j_max) on an axis, refused with the window in UTC and what
//     would work (a shorter duration_s, or a start after the window);
//   * the cable wrap (astro::choose_wrap): of the turns A + 360 k inside azimuth_range_deg, the one
//     that stays inside longest (ties: the nearest to the status's q1, or to 0 without a status);
//     refused, with the longest duration_s any turn allows, when none stays inside for the track.
// The samples are then produced with q[0] in the chosen turn: the azimuth axis angle.
//
// A track ends when its duration_s is covered, when the target sets below the altitude limit (that
// sample is the last one), when a new TRACK replaces it, or on end() (a clean stop). A scenario's
// own track (start_unchecked) is exactly the batch simulator's: no status, keyhole or wrap check,
// first azimuth in [0, 360) deg.
//
// Across restarts: saved() is what a state file keeps; restore() takes it back at start, and
// resume_saved(now), at the first instant known, resumes it at the sample covering now, on the
// same azimuth branch and with the same id, if it is still current.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "astro/catalogue.hpp"
#include "astro/keyhole.hpp"
#include "astro/observer.hpp"
#include "astro/reference.hpp"
#include "model/params.hpp"
#include "service/operator_args.hpp"
#include "util/config.hpp"

namespace lmt::tracking {

constexpr double kPeriod_s = astro::ReferenceTrajectory::kDefaultPeriod_s;  // 10 Hz, as the batch
constexpr double kDefaultTrackDuration_s = 3600.0;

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

/// The same place function config::make_reference builds (common/config/scenario.cpp).
Place make_place(const astro::Star& star, const PlaceModel& m);

/// Where the target first goes below `min_alt_rad` within (0, duration_s], checked every 10 s and
/// refined to 1 s: (last instant known above, first known below), seconds from t0.
std::optional<std::pair<double, double>> first_below(const Place& p, double min_alt_rad, TimeNs t0,
                                                     double duration_s);

/// Throws ConfigError unless `star` is above the altitude limit at t0 and stays above it, checked
/// every 10 s, until t0 + duration_s. Says when it rises or sets. `now` names t0 in messages
/// ("now", "the scenario's start"); `duration_range` is what duration_s may be where it was given.
void check_visible(const astro::Star& star, const PlaceModel& places, double min_alt_deg, TimeNs t0,
                   double duration_s, const Range& duration_range, const std::string& context,
                   const std::string& now);

/// What the axis controller last said about the mount (ControllerStatus).
struct MountStatus {
  TimeNs t_ns = 0;
  double q1_rad = 0;  ///< the azimuth axis angle (unwrapped)
  bool parked = false;
  bool estop = false;
};

/// One track as a state file keeps it.
struct SavedTrack {
  std::uint64_t id = 0;
  astro::Star star;
  TimeNs t0 = 0;
  double duration_s = 0;
  double az_offset_rad = 0;
  bool ended = false;

  Json to_json() const;
  /// ConfigError naming the field for anything out of range; `context` names the file.
  static SavedTrack from_json(const Json& j, const std::string& context);
};

/// One TrackReference sample to publish.
struct Sample {
  std::uint64_t track_id = 0;
  std::uint64_t seq = 0;
  TimeNs t_ns = 0;
  Eigen::Vector2d q = Eigen::Vector2d::Zero();  ///< q[0]: the azimuth axis angle in the chosen turn
  Eigen::Vector2d qd = Eigen::Vector2d::Zero();
  Eigen::Vector2d qdd = Eigen::Vector2d::Zero();
  std::string target;
  bool last = false;  ///< the track's last sample (covered, or the target below the limit)
};

/// One track being streamed: samples k = 0, 1, ... at t0 + k * 0.1 s; q[0] is the stream's azimuth
/// + az_offset_rad (the cable-wrap turn; 0 for a scenario's track).
struct Track {
  Track(std::uint64_t id, const astro::Star& star, const PlaceModel& m, TimeNs t0, double duration_s,
        double az_offset_rad);
  /// The instant of the next sample, exactly as ReferenceStream::next() will compute it.
  TimeNs next_t_ns() const;

  std::uint64_t id;
  astro::Star star;
  std::string target;
  TimeNs t0;
  double duration_s;
  std::size_t k_last;  ///< as ReferenceTrajectory::generate: one sample beyond the end
  double az_offset_rad;
  Place place;
  astro::ReferenceStream stream;
  bool streaming = true;
  TimeNs last_t_ns = 0;
  double last_q1_rad = 0;  ///< the last sample's azimuth axis angle (once last_t_ns > 0)
};

class TrackManager {
 public:
  /// `limits`: min_altitude_deg, azimuth_range_deg, v/a/j_max and track_fraction are used.
  TrackManager(PlaceModel places, model::MountLimits limits);

  /// The mount's last ControllerStatus.
  void set_status(const MountStatus& s) { status_ = s; }
  const std::optional<MountStatus>& status() const { return status_; }

  /// The operator's "track" at `now` (> 0): every check above, then the new track replaces the
  /// current one and a resume still pending is dropped. Returns the new track's id. Throws
  /// ConfigError with the reason, and nothing has changed.
  std::uint64_t track(const service::TrackArgs& a, TimeNs now);

  /// The scenario's own track, without the checks (the caller has checked its visibility).
  std::uint64_t start_unchecked(const astro::Star& star, TimeNs t0, double duration_s, const std::string& by);

  /// A track kept by the previous run. An ended one is not resumed; either way later ids stay
  /// larger than its id.
  void restore(const SavedTrack& t);
  bool resume_pending() const { return pending_.has_value(); }
  /// Resumes the restored track at the sample at or just before `now` if the track covers now.
  /// Returns the text of the Event `track_resumed`, or nothing (not current: dropped).
  std::optional<std::string> resume_saved(TimeNs now);

  /// Every sample with t_ns <= until, in order, at most `max_samples`; `more` says it stopped
  /// early with more due. A sample that is not finite ends the track unpublished.
  std::vector<Sample> due(TimeNs until, std::size_t max_samples, bool& more);

  /// A clean stop: the current track ends (a restart does not resume it).
  void end();

  /// What a state file keeps now: the current operator track (a scenario's is never kept).
  std::optional<SavedTrack> saved() const;
  /// True once after saved() has changed (a track started or ended): time to write the file.
  bool take_changed() {
    const bool c = changed_;
    changed_ = false;
    return c;
  }

  const Track* current() const { return track_.get(); }
  std::uint64_t tracks_started() const { return tracks_started_; }
  std::uint64_t published_total() const { return published_total_; }
  const PlaceModel& places() const { return places_; }
  /// The atmosphere refraction uses from now on, for the current track (its samples not yet
  /// computed) and every later one: the live weather (common/weather, lmt-ephemeris).
  void set_atmosphere(double pressure_hpa, double temperature_c, double relative_humidity);
  /// The pointing model the sky maps to axis angles through from now on (null: none). A track
  /// streaming at `now` (> 0) is restarted at `now` with it, for the rest of its duration, on the
  /// same cable-wrap turn (the model moves it by at most 1 deg), of `retarget` when given (a sync:
  /// what the mount is centred on) else of its own target: its samples already published keep the
  /// old model, and the supervisor joins the new track from where the mount is. A track whose
  /// samples are all published (its last --horizon seconds, or it set) is not restarted. Returns
  /// the new track's id, or nothing when no track was restarted.
  /// The restarted track is checked against the zenith keyhole again (the model or the sync may
  /// move it by up to 1 deg); if it fails, the track is not restarted and keeps its samples with the
  /// old model to its end, and `not_restarted` (if given) says why.
  std::optional<std::uint64_t> set_pointing_model(std::shared_ptr<const astro::PointingModel> model, TimeNs now,
                                                  const std::optional<astro::Star>& retarget = std::nullopt,
                                                  std::string* not_restarted = nullptr);

 private:
  void check_keyhole(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0, double duration_s) const;
  double plan_wrap(const astro::Star& star, const astro::PlaceFunction& f, TimeNs t0, double duration_s) const;
  std::uint64_t start(const astro::Star& star, TimeNs t0, double duration_s, const std::string& by,
                      double az_offset_rad, bool operator_track);
  std::optional<Sample> next_sample(Track& tr);

  PlaceModel places_;
  model::MountLimits limits_;
  double min_alt_rad_;
  astro::TrackBounds bounds_;  ///< track_fraction x (v_max, a_max, j_max), rad
  std::optional<MountStatus> status_;
  std::unique_ptr<Track> track_;
  bool operator_track_ = false;  ///< the current track is an operator's (kept by saved())
  std::optional<SavedTrack> pending_;
  bool changed_ = false;
  std::uint64_t tracks_started_ = 0;
  std::uint64_t last_track_id_ = 0;
  std::uint64_t published_total_ = 0;
};

}  // namespace lmt::tracking

#pragma once
// Is a TrackReference sample plausible? The axis controller asks before a sample enters its
// track (common/supervisor), whoever wrote it: a buggy ephemeris must not move the mount. A
// sample is refused, with the reason naming the field and the bound, when
//   * q, qd or qdd is not finite, or beyond the axis limits: |qd| <= v_max, |qdd| <= a_max, q
//     within the soft limits widened by kPositionMargin_deg (a setting target's last sample lies
//     below the altitude limit);
//   * its t_ns lies more than kMaxLead_s ahead of now (the ephemeris's horizon is at most 600 s);
//   * it starts a track whose track_id is more than kMaxTrackIdAhead_s ahead of both the current
//     track and now (a track's id is its start instant in ns);
//   * against the previous accepted sample of its track: its seq more than kMaxSeqStep ahead, its
//     t_ns step not seq step x period (within 1 ms), or position, velocity or acceleration off the
//     previous sample's constant-acceleration continuation by more than the jerk-limited profile
//     allows (common/motion: |jerk| <= j_max): j dt^3 / 6, j dt^2 / 2 and j dt, plus a small
//     tolerance for the ephemeris's rounding.
// An older or repeated sample of the current track is not judged (the track drops it). Plain
// values, no clock: the caller passes now (0: unknown, nothing is judged against it).
#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "model/params.hpp"
#include "util/time.hpp"

namespace lmt::tracking {

struct ReferenceSample {
  std::uint64_t track_id = 0, seq = 0;
  TimeNs t_ns = 0;
  Eigen::Vector2d q = Eigen::Vector2d::Zero(), qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
};

class PlausibleReference {
 public:
  static constexpr std::uint64_t kMaxSeqStep = 600;  ///< 60 s of samples at 10 Hz
  static constexpr double kMaxLead_s = 660;          ///< the ephemeris's longest horizon + 60 s
  static constexpr double kMaxTrackIdAhead_s = 3600;
  static constexpr double kPositionMargin_deg = 10;
  static constexpr double kTolerance = 1e-5;  ///< rad, rad/s, rad/s^2 beyond the jerk bound

  /// `positions` false (a scenario with "limits": false): q is not bounded.
  PlausibleReference(const model::MountLimits& limits, double period_s, bool positions = true);

  /// The reason `s` is refused, or nothing: then it is the previous sample of its track.
  std::optional<std::string> check(const ReferenceSample& s, TimeNs now);
  /// The previous accepted sample (the current track's), if any.
  const std::optional<ReferenceSample>& previous() const { return prev_; }

 private:
  std::optional<std::string> check_alone(const ReferenceSample& s) const;
  std::optional<std::string> check_step(const ReferenceSample& s, const ReferenceSample& p) const;

  Eigen::Vector2d v_max_, a_max_, j_max_, q_lo_, q_hi_;
  double period_s_;
  std::optional<ReferenceSample> prev_;
};

}  // namespace lmt::tracking

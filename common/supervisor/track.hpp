#pragma once
// The track the axis supervisor follows: the TrackReference samples of one track (10 Hz PVA,
// streamed ahead of time by lmt-ephemeris or fed by lmt-sim), interpolated between samples and,
// past the last sample of a track still streaming, extrapolated for at most kReferenceTimeout_s.
#include <cstdint>
#include <optional>
#include <string>

#include "astro/reference.hpp"
#include "model/params.hpp"
#include "motion/profile.hpp"
#include "util/time.hpp"

namespace lmt::supervisor {

/// One TrackReference sample, as it arrives (idl TrackReference without the transport).
struct TrackSample {
  std::uint64_t track_id = 0;  ///< unique per track: its start instant in ns (or later)
  std::uint64_t seq = 0;       ///< sample index within the track
  TimeNs t_ns = 0;             ///< the instant it describes: the track's start + seq x kPeriod_s
  Eigen::Vector2d q = Eigen::Vector2d::Zero(), qd = Eigen::Vector2d::Zero(), qdd = Eigen::Vector2d::Zero();
  std::string target;
  bool last = false;  ///< the track's final sample
};

class Track {
 public:
  static constexpr double kPeriod_s = 0.1;
  /// The Rubin auxiliary telescope mount's tracking timeout: past the last sample the reference
  /// is extrapolated this long, then it is lost.
  static constexpr double kReferenceTimeout_s = 2.5;

  /// Starts track `s.track_id` at its sample s (whose seq fixes the track's start instant).
  void start(const TrackSample& s);
  /// Appends a sample of this track. Returns false (with the reason in `why`) when it is not
  /// appended: a t_ns off the track's time grid, or not finite; an older sample is dropped
  /// silently (a restarted ephemeris sends again what it sent).
  bool add(const TrackSample& s, std::string& why);
  /// In place of a refused sample `seq`, if it is the next one: the last sample's
  /// constant-acceleration continuation, so that the track goes on from its valid samples.
  void fill(std::uint64_t seq);
  /// Leaves the track (a slew, a stop, an emergency stop): it is not extrapolated any more.
  void end() { ended_ = true; }

  std::uint64_t id() const { return id_; }
  TimeNs t0_ns() const { return t0_ns_; }
  const std::string& target() const { return target_; }
  bool ended() const { return ended_; }
  bool has_samples() const { return !trajectory_.samples().empty(); }
  /// The first sample's track time (s since its start); 0 when none.
  double first_t_s() const { return has_samples() ? trajectory_.samples().front().t_s : 0.0; }
  /// The last sample's track time (s since its start); 0 when none.
  double last_t_s() const { return has_samples() ? trajectory_.samples().back().t_s : 0.0; }
  /// The last sample's position (rad).
  Eigen::Vector2d last_q() const { return has_samples() ? trajectory_.samples().back().q : Eigen::Vector2d::Zero(); }

  /// The reference at track time t (s): interpolated where the samples cover it; past the last
  /// sample of a track not ended, extrapolated (constant acceleration) for at most
  /// kReferenceTimeout_s; otherwise nothing. `extrapolated` says which.
  std::optional<astro::ReferencePoint> at(double t, bool* extrapolated = nullptr) const;
  /// Whether the samples reach kBoundsAhead_s past track time t (or the track's end): what a
  /// join planned at t is bounded by.
  bool known_ahead(double t) const;
  /// Bounds of the track's own velocity, acceleration and jerk per axis for planning a join at
  /// track time t: twice the largest over the samples of [t - kPeriod_s, t + kBoundsAhead_s],
  /// within track_fraction of the limits (the share the ephemeris guarantees an accepted track
  /// never needs more than). A window fixed in track time, not "what has arrived", so that a
  /// lockstep run plans the same join as lmt-sim.
  motion::TargetBounds bounds(const model::MountLimits& limits, double t) const;
  static constexpr double kBoundsAhead_s = 1.0;

 private:
  std::uint64_t id_ = 0;
  TimeNs t0_ns_ = 0;
  std::string target_;
  bool ended_ = false;
  astro::ReferenceTrajectory trajectory_ = astro::ReferenceTrajectory::empty(kPeriod_s);
};

}  // namespace lmt::supervisor

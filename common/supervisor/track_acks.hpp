#pragma once
// The acknowledgements of `track` on its owner's side (lmt-ephemeris; lmt-sim's ClosedLoop), from
// the mount's status: the owner of `track` streams the reference, but the supervisor plans the
// join and knows when the mount is on target. A track command is ACCEPTED and IN_PROGRESS when its
// track starts streaming, IN_PROGRESS again with the join's duration once the supervisor has
// planned it (ControllerStatus.eta_s, for this track_id; again whenever the join is re-planned),
// then exactly one of:
//   COMPLETE    the mount tracks this track, on target;
//   SUPERSEDED  a newer track, or a slew / park (its command id named), took over;
//   FAILED      an emergency stop, a fault (its reason), or the track ended or was stopped before
//               the mount was on target.
// No transport and no clock: the owner feeds it each status it receives, in order.
#include <cstdint>
#include <optional>
#include <string>

#include "supervisor/command_desk.hpp"
#include "supervisor/fault.hpp"

namespace lmt::supervisor {

/// The fields of ControllerStatus that a track's command follows.
struct TrackProgress {
  TimeNs t_ns = 0;
  int mode = 0;                  ///< idl ControllerMode
  std::uint64_t track_id = 0;    ///< the track followed or being acquired (0: none)
  double eta_s = -1;             ///< the planned motion's remaining time (-1: none)
  std::string motion_command;    ///< the slew / park command the motion answers
  bool on_target = false;
  bool estop = false;
  FaultCode fault_code = FaultCode::none;
  std::string fault_reason;
};

class TrackAcks {
 public:
  /// A re-plan that moves the expected end by more than this is announced again (IN_PROGRESS).
  static constexpr double kReannounce_s = 0.5;

  explicit TrackAcks(CommandDesk& desk) : desk_(desk) {}
  /// The track command `id` was accepted and started track `track_id`: a previous track command
  /// still open is SUPERSEDED by it.
  void started(const std::string& id, std::uint64_t track_id);
  /// The open track command (if any) now follows track `track_id`, the same track restarted (a
  /// pointing model loaded or synced, TrackManager::set_pointing_model): it completes when the
  /// mount is on target on that one.
  void continued(std::uint64_t track_id);
  /// Each status of the mount, in order.
  void status(const TrackProgress& p);
  /// The open track command's id, if any.
  const std::optional<std::string>& open() const { return id_; }

 private:
  void finish(AckState state, const std::string& reason);

  CommandDesk& desk_;
  std::optional<std::string> id_;
  std::uint64_t track_id_ = 0;
  bool adopted_ = false;                 ///< the supervisor's status has shown this track
  std::optional<TimeNs> announced_end_;  ///< the expected end last announced
};

/// The acknowledgements of `pointing-load` and `pointing-sync` on their owner's side
/// (lmt-ephemeris): the ephemeris adopts the model at once (its tracks), the axis controller when
/// its PointingModelState arrives (its slews). A command is ACCEPTED and IN_PROGRESS when the
/// ephemeris has adopted the model, then COMPLETE once the axis controller's status shows the
/// model's id, or SUPERSEDED by a later model.
class ModelAcks {
 public:
  /// Not adopted within this long (monotonic): FAILED, saying what to look at.
  static constexpr std::int64_t kAdoptTimeoutNs = 10'000'000'000;
  explicit ModelAcks(CommandDesk& desk) : desk_(desk) {}
  void started(const std::string& id, std::int64_t model_id, std::int64_t now_ns);
  /// ControllerStatus.pointing_model_id, each status in order.
  void status(std::int64_t pointing_model_id);
  /// Fails the open command once kAdoptTimeoutNs has passed (`now_ns` monotonic).
  void check(std::int64_t now_ns);

 private:
  CommandDesk& desk_;
  std::optional<std::string> id_;
  std::int64_t model_id_ = 0;
  std::int64_t started_ns_ = 0;
};

}  // namespace lmt::supervisor

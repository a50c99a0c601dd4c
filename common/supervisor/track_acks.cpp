#include "supervisor/track_acks.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <utility>

namespace lmt::supervisor {
namespace {
// idl ControllerMode (axis_supervisor.hpp's Mode, in the same order).
constexpr int kModeTracking = 2, kModeFault = 4;
}  // namespace

void TrackAcks::started(const std::string& id, std::uint64_t track_id) {
  if (id_) finish(AckState::superseded, "superseded by track " + id);
  id_ = id;
  track_id_ = track_id;
  adopted_ = false;
  announced_end_.reset();
}

void TrackAcks::continued(std::uint64_t track_id) {
  if (!id_) return;
  track_id_ = track_id;
  adopted_ = false;
  announced_end_.reset();
}

void TrackAcks::finish(AckState state, const std::string& reason) {
  const std::string id = *std::exchange(id_, std::nullopt);
  desk_.ack(id, state, reason);
  spdlog::info("track {}: {}{}{}", id, ack_state_name(state), reason.empty() ? "" : ": ", reason);
}

void TrackAcks::status(const TrackProgress& p) {
  if (!id_) return;
  if (p.estop) return finish(AckState::failed, "emergency stop: the axes are braked");
  if (p.track_id == track_id_) {
    adopted_ = true;
    if (p.mode == kModeFault)
      return finish(AckState::failed, std::string("fault ") + fault_code_name(p.fault_code) + ": " + p.fault_reason);
    if (p.mode == kModeTracking && p.on_target) return finish(AckState::complete, "");
    if (p.eta_s >= 0 && std::isfinite(p.eta_s)) {
      const TimeNs end = p.t_ns + seconds_to_ns(p.eta_s);
      if (!announced_end_ || std::abs(static_cast<double>(end - *announced_end_)) * 1e-9 > kReannounce_s) {
        announced_end_ = end;
        desk_.ack(*id_, AckState::in_progress, "", p.eta_s);
        spdlog::info("track {}: on target in ~{:.1f} s (join planned)", *id_, p.eta_s);
      }
    }
    return;
  }
  // Before the supervisor adopts the track, its status still shows what came before.
  if (!adopted_ && p.track_id <= track_id_) return;
  if (p.track_id > track_id_) return finish(AckState::superseded, "superseded by a newer track");
  if (!p.motion_command.empty()) return finish(AckState::superseded, "superseded by the motion of command " + p.motion_command);
  if (p.mode == kModeFault)
    return finish(AckState::failed, std::string("fault ") + fault_code_name(p.fault_code) + ": " + p.fault_reason);
  finish(AckState::failed, "the track ended before the mount was on target (stopped, or it could not be joined)");
}

void ModelAcks::started(const std::string& id, std::int64_t model_id, std::int64_t now_ns) {
  if (id_) desk_.ack(*id_, AckState::superseded, "superseded by pointing model command " + id);
  id_ = id;
  model_id_ = model_id;
  started_ns_ = now_ns;
}

void ModelAcks::check(std::int64_t now_ns) {
  if (!id_ || now_ns - started_ns_ < kAdoptTimeoutNs) return;
  desk_.ack(*std::exchange(id_, std::nullopt), AckState::failed,
            fmt::format("the axis controller has not adopted pointing model {} within {} s: is lmt-axis-controller "
                        "running? (it says why it refuses one in an ERROR Event pointing_model_refused); lmt-ephemeris's "
                        "tracks use the model already, its slews do once it adopts it",
                        model_id_, kAdoptTimeoutNs / 1'000'000'000));
}

void ModelAcks::status(std::int64_t pointing_model_id) {
  if (!id_ || pointing_model_id != model_id_) return;
  desk_.ack(*std::exchange(id_, std::nullopt), AckState::complete, "");
}

}  // namespace lmt::supervisor

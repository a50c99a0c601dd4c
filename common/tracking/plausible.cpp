#include "tracking/plausible.hpp"

#include <spdlog/fmt/fmt.h>

#include <cmath>
#include <limits>
#include <numbers>

namespace lmt::tracking {
namespace {
constexpr double kDeg = 180 / std::numbers::pi;
const char* axis(int i) { return i == 0 ? "azimuth" : "altitude"; }
}  // namespace

PlausibleReference::PlausibleReference(const model::MountLimits& l, double period_s, bool positions)
    : v_max_(l.v_max_deg_s / kDeg),
      a_max_(l.a_max_deg_s2 / kDeg),
      j_max_(l.j_max_deg_s3 / kDeg),
      q_lo_((Eigen::Vector2d(l.azimuth_range_deg[0], l.min_altitude_deg).array() - kPositionMargin_deg) / kDeg),
      q_hi_((Eigen::Vector2d(l.azimuth_range_deg[1], l.max_altitude_deg).array() + kPositionMargin_deg) / kDeg),
      period_s_(period_s) {
  if (positions) return;
  q_lo_.setConstant(-std::numeric_limits<double>::infinity());
  q_hi_.setConstant(std::numeric_limits<double>::infinity());
}

std::optional<std::string> PlausibleReference::check(const ReferenceSample& s, TimeNs now) {
  if (auto why = check_alone(s)) return why;
  if (prev_ && s.track_id == prev_->track_id) {
    if (s.seq <= prev_->seq) return std::nullopt;  // older or repeated: the track drops it
    if (auto why = check_step(s, *prev_)) return why;
  } else if (prev_ || now > 0) {  // a new track: its id only forward, within a bounded distance
    const double base = std::max(prev_ ? static_cast<double>(prev_->track_id) : 0.0, static_cast<double>(now));
    if (static_cast<double>(s.track_id) > base + kMaxTrackIdAhead_s * 1e9)
      return fmt::format("track_id {} lies more than {} s ahead of the current track and of now", s.track_id,
                         kMaxTrackIdAhead_s);
    if (prev_ && s.track_id < prev_->track_id) return std::nullopt;  // an older track: not followed anyway
  }
  if (now > 0 && static_cast<double>(s.t_ns - now) > kMaxLead_s * 1e9)
    return fmt::format("t_ns lies {:.0f} s ahead of now (at most {} s)", static_cast<double>(s.t_ns - now) * 1e-9,
                       kMaxLead_s);
  prev_ = s;
  return std::nullopt;
}

std::optional<std::string> PlausibleReference::check_alone(const ReferenceSample& s) const {
  if (!(s.q.allFinite() && s.qd.allFinite() && s.qdd.allFinite())) return std::string("q/qd/qdd not finite");
  for (int i = 0; i < 2; ++i) {
    if (s.q[i] < q_lo_[i] || s.q[i] > q_hi_[i])
      return fmt::format("q[{}] = {:.4f} deg ({}) outside [{:.1f}, {:.1f}] deg", i, s.q[i] * kDeg, axis(i),
                         q_lo_[i] * kDeg, q_hi_[i] * kDeg);
    if (std::abs(s.qd[i]) > v_max_[i])
      return fmt::format("qd[{}] = {:.4f} deg/s ({}) beyond v_max {:.4f} deg/s", i, s.qd[i] * kDeg, axis(i),
                         v_max_[i] * kDeg);
    if (std::abs(s.qdd[i]) > a_max_[i])
      return fmt::format("qdd[{}] = {:.4f} deg/s^2 ({}) beyond a_max {:.4f} deg/s^2", i, s.qdd[i] * kDeg, axis(i),
                         a_max_[i] * kDeg);
  }
  return std::nullopt;
}

std::optional<std::string> PlausibleReference::check_step(const ReferenceSample& s, const ReferenceSample& p) const {
  const std::uint64_t dk = s.seq - p.seq;
  if (dk > kMaxSeqStep)
    return fmt::format("seq {} jumps {} samples past the previous {} (at most {})", s.seq, dk, p.seq, kMaxSeqStep);
  const double dt = static_cast<double>(dk) * period_s_;
  const double dt_ns = static_cast<double>(s.t_ns - p.t_ns);
  if (std::abs(dt_ns * 1e-9 - dt) > 1e-3)
    return fmt::format("t_ns step {:.4f} s is not the seq step {} x {} s", dt_ns * 1e-9, dk, period_s_);
  for (int i = 0; i < 2; ++i) {
    const double j = j_max_[i];
    const double dq = s.q[i] - (p.q[i] + p.qd[i] * dt + 0.5 * p.qdd[i] * dt * dt);
    const double dv = s.qd[i] - (p.qd[i] + p.qdd[i] * dt);
    const double da = s.qdd[i] - p.qdd[i];
    if (std::abs(dq) > j * dt * dt * dt / 6 + kTolerance)
      return fmt::format("q[{}] ({}) {:.6f} deg off the previous sample's continuation (at most {:.6f} deg at j_max)",
                         i, axis(i), dq * kDeg, (j * dt * dt * dt / 6 + kTolerance) * kDeg);
    if (std::abs(dv) > j * dt * dt / 2 + kTolerance)
      return fmt::format("qd[{}] ({}) {:.6f} deg/s off the previous sample's continuation (at most {:.6f} deg/s)", i,
                         axis(i), dv * kDeg, (j * dt * dt / 2 + kTolerance) * kDeg);
    if (std::abs(da) > j * dt + kTolerance)
      return fmt::format("qdd[{}] ({}) changes {:.6f} deg/s^2 from the previous sample (at most {:.6f} deg/s^2)", i,
                         axis(i), da * kDeg, (j * dt + kTolerance) * kDeg);
  }
  return std::nullopt;
}

}  // namespace lmt::tracking

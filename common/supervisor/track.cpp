#include "supervisor/track.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <numbers>

namespace lmt::supervisor {

void Track::start(const TrackSample& s) {
  id_ = s.track_id;
  t0_ns_ = s.t_ns - seconds_to_ns(static_cast<double>(s.seq) * kPeriod_s);
  target_ = s.target;
  ended_ = false;
  trajectory_ = astro::ReferenceTrajectory::empty(kPeriod_s);
}

bool Track::add(const TrackSample& r, std::string& why) {
  const double t_s = static_cast<double>(r.seq) * kPeriod_s;
  if (std::abs(static_cast<double>(r.t_ns - t0_ns_) * 1e-9 - t_s) > 1e-3) {
    why = fmt::format("t_ns is not the track's start + seq x {} s", kPeriod_s);
    return false;
  }
  if (!(r.q.allFinite() && r.qd.allFinite() && r.qdd.allFinite())) {
    why = "q/qd/qdd not finite";
    return false;
  }
  const auto& have = trajectory_.samples();
  if (!have.empty() && t_s <= have.back().t_s + 1e-9) return true;  // already held (a restarted ephemeris)
  if (!have.empty() && t_s > have.back().t_s + 1.5 * kPeriod_s) {
    spdlog::warn("track {}: samples {:.1f} s .. {:.1f} s missing (was lmt-ephemeris restarted?); continuing from seq {}",
                 id_, have.back().t_s, t_s, r.seq);
    trajectory_ = astro::ReferenceTrajectory::empty(kPeriod_s);
  }
  try {
    trajectory_.append(astro::ReferenceSample{t_s, r.q, r.qd, r.qdd});
  } catch (const ConfigError& e) {
    why = e.what();
    return false;
  }
  if (r.last) ended_ = true;
  return true;
}

void Track::fill(std::uint64_t seq) {
  if (!has_samples()) return;
  const auto& last = trajectory_.samples().back();
  const double t_s = static_cast<double>(seq) * kPeriod_s, dt = t_s - last.t_s;
  if (std::abs(dt - kPeriod_s) > 1e-9) return;  // not the next slot
  trajectory_.append(astro::ReferenceSample{t_s, last.q + last.qd * dt + 0.5 * last.qdd * dt * dt,
                                            last.qd + last.qdd * dt, last.qdd});
}

std::optional<astro::ReferencePoint> Track::at(double t, bool* extrapolated) const {
  if (extrapolated) *extrapolated = false;
  if (trajectory_.covers(t)) return trajectory_.at(t);
  if (!has_samples() || ended_) return std::nullopt;
  const auto& last = trajectory_.samples().back();
  const double dt = t - last.t_s;
  if (dt < 0 || dt > kReferenceTimeout_s) return std::nullopt;
  if (extrapolated) *extrapolated = true;
  return astro::ReferencePoint{last.q + last.qd * dt + 0.5 * last.qdd * dt * dt, last.qd + last.qdd * dt, last.qdd};
}

bool Track::known_ahead(double t) const {
  return has_samples() && (last_t_s() >= t + kBoundsAhead_s - 1e-9 || ended_);
}

motion::TargetBounds Track::bounds(const model::MountLimits& lim, double t) const {
  constexpr double kRad = std::numbers::pi / 180.0;
  motion::TargetBounds b;
  const auto& v = trajectory_.samples();
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (v[k].t_s < t - kPeriod_s - 1e-9 || v[k].t_s > t + kBoundsAhead_s + 1e-9) continue;
    b.v = b.v.cwiseMax(v[k].qd.cwiseAbs());
    b.a = b.a.cwiseMax(v[k].qdd.cwiseAbs());
    if (k > 0) b.j = b.j.cwiseMax((v[k].qdd - v[k - 1].qdd).cwiseAbs() / kPeriod_s);
  }
  const double f = lim.track_fraction;
  b.v = (2 * b.v).cwiseMin(f * lim.v_max_deg_s * kRad);
  b.a = (2 * b.a).cwiseMin(f * lim.a_max_deg_s2 * kRad);
  b.j = (2 * b.j).cwiseMin(f * lim.j_max_deg_s3 * kRad);
  return b;
}

}  // namespace lmt::supervisor

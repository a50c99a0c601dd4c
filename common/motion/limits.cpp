#include "motion/limits.hpp"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

namespace lmt::motion {
namespace {
constexpr double kRad = std::numbers::pi / 180.0;
constexpr double kTurn = 2 * std::numbers::pi;
}  // namespace

const char* axis_name(int axis) { return axis == 0 ? "azimuth" : "altitude"; }

SoftLimits::SoftLimits(const model::MountLimits& l)
    : lo_(l.azimuth_range_deg[0] * kRad, l.min_altitude_deg * kRad),
      hi_(l.azimuth_range_deg[1] * kRad, l.max_altitude_deg * kRad),
      a_max_(l.a_max_deg_s2 * kRad),
      margin_(l.end_stop_margin_deg * kRad) {}

bool SoftLimits::contains(const Eigen::Vector2d& q) const {
  return (q.array() >= lo_.array()).all() && (q.array() <= hi_.array()).all();
}

double SoftLimits::stopping_point(int axis, double q, double qd) const {
  return q + qd * std::abs(qd) / (2 * a_max_[axis]);
}

std::optional<std::string> SoftLimits::outside(const Eigen::Vector2d& q) const {
  for (int i = 0; i < 2; ++i) {
    if (q[i] < lo_[i] || q[i] > hi_[i])
      return fmt::format("{} axis at {:.4f} deg, outside its soft limits [{:.4f}, {:.4f}] deg", axis_name(i),
                         q[i] / kRad, lo_[i] / kRad, hi_[i] / kRad);
  }
  return std::nullopt;
}

std::optional<std::string> SoftLimits::violation(const model::AxisState& x) const {
  const double tol = kOvertravel_deg * kRad;
  for (int i = 0; i < 2; ++i) {
    const double q = x.q[i], v = x.qd[i], stop = stopping_point(i, q, v);
    // Only motion outwards trips: an axis beyond a limit (a start there, or a reset after a trip)
    // may hold, or drive back inside.
    const bool out_low = v < -kCreep_rad_s, out_high = v > kCreep_rad_s;
    if ((q < lo_[i] - tol && out_low) || (q > hi_[i] + tol && out_high))
      return fmt::format("{} axis at {:.4f} deg moving outwards at {:.4f} deg/s, beyond its soft limit {:.4f} deg",
                         axis_name(i), q / kRad, v / kRad, (q < lo_[i] ? lo_[i] : hi_[i]) / kRad);
    if ((stop < lo_[i] - tol && out_low && q >= lo_[i] - tol) || (stop > hi_[i] + tol && out_high && q <= hi_[i] + tol))
      return fmt::format("{} axis at {:.4f} deg moving at {:.4f} deg/s: decelerating at {:.3g} deg/s^2 it would "
                         "stop at {:.4f} deg, beyond its soft limit {:.4f} deg",
                         axis_name(i), q / kRad, v / kRad, a_max_[i] / kRad, stop / kRad,
                         (stop < lo_[i] ? lo_[i] : hi_[i]) / kRad);
  }
  return std::nullopt;
}

double SoftLimits::azimuth_axis_angle(double az_rad, double q1_now) const {
  // Candidates az + k turns inside [lo, hi]; the nearest to q1_now.
  double best = NAN;
  for (double k = std::ceil((lo_[0] - az_rad) / kTurn); az_rad + k * kTurn <= hi_[0]; k += 1) {
    const double c = az_rad + k * kTurn;
    if (std::isnan(best) || std::abs(c - q1_now) < std::abs(best - q1_now)) best = c;
  }
  return best;
}

}  // namespace lmt::motion

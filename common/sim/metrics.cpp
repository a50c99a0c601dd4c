#include "sim/metrics.hpp"

#include <cmath>
#include <numbers>

namespace lmt::sim {
namespace {
constexpr double kDeg = 180.0 / std::numbers::pi;
constexpr double kArcsec = kDeg * 3600.0;
}  // namespace

double wrap_pi(double a) {
  if (a > -std::numbers::pi && a <= std::numbers::pi) return a;  // the common case, no division
  a = std::remainder(a, 2.0 * std::numbers::pi);                 // [-pi, pi]
  return a == -std::numbers::pi ? std::numbers::pi : a;
}

TrackingMetrics::TrackingMetrics(config::MetricsConfig config) : config_(config) {}

void TrackingMetrics::add(double t, const Eigen::Vector2d& reference, const Eigen::Vector2d& q,
                          const Eigen::Vector2d& u) {
  h_ = t - last_t_;
  last_t_ = t;
  const double band_rec = config_.recovery_band_arcsec / kArcsec;
  if (t >= config_.steady_from_s) {
    const double ex = (reference[0] - q[0]) * std::cos(reference[1]), ey = reference[1] - q[1];
    const double sky = std::hypot(ex, ey);
    sky_sum_sq_ += sky * sky;
    sky_max_ = std::max(sky_max_, sky);
    ++sky_n_;
  }
  for (int i = 0; i < 2; ++i) {
    Axis& a = axes_[static_cast<std::size_t>(i)];
    const double e = reference[i] - q[i];  // both unwrapped: a turn too many is an error too
    const double ae = std::abs(e);
    a.max_torque = std::max(a.max_torque, std::abs(u[i]));
    a.max_all = std::max(a.max_all, ae);
    if (!a.e0) a.e0 = e;
    if (*a.e0 != 0) a.overshoot = std::max(a.overshoot, -std::copysign(1.0, *a.e0) * e);
    if (ae > config_.settling_fraction * std::abs(reference[i])) {
      // Outside the 1 % band: settling (and the steady part) can only start after this sample.
      a.last_violation_t = t;
      a.last_violated = true;
      a.sum_sq_since = 0;
      a.n_since = 0;
      if (t >= config_.steady_from_s) {
        a.sum_sq_steady = 0;
        a.n_steady = 0;
        a.max_steady = 0;
      }
    } else {
      a.last_violated = false;
      a.sum_sq_since += e * e;
      ++a.n_since;
      if (t >= config_.steady_from_s) {
        a.sum_sq_steady += e * e;
        ++a.n_steady;
        a.max_steady = std::max(a.max_steady, ae);
      }
    }
    if (config_.disturbance_on_s && t >= *config_.disturbance_on_s) {
      a.max_dev = std::max(a.max_dev, ae);
      const bool out = ae > band_rec;
      if (t < *config_.disturbance_off_s) {
        if (out) a.last_out_of_band_during = t;
        a.out_at_off = out;
      } else {
        if (out) a.last_out_of_band_after_off = t;
        a.out_at_end = out;
        a.seen_after_off = true;
      }
    }
  }
}

std::array<AxisMetrics, 2> TrackingMetrics::result() const {
  std::array<AxisMetrics, 2> out{};
  for (std::size_t i = 0; i < 2; ++i) {
    const Axis& a = axes_[i];
    AxisMetrics& m = out[i];
    if (!a.last_violated) m.settling_time_s = a.last_violation_t < 0 ? 0.0 : a.last_violation_t + h_;
    m.rms_error_deg = a.n_steady > 0 ? std::sqrt(a.sum_sq_steady / static_cast<double>(a.n_steady)) * kDeg : NAN;
    m.rms_error_deg_from_settling = a.n_since > 0 ? std::sqrt(a.sum_sq_since / static_cast<double>(a.n_since)) * kDeg : NAN;
    m.max_abs_error_deg_steady = a.max_steady * kDeg;
    m.max_abs_torque_nm = a.max_torque;
    m.steady_samples = a.n_steady;
    m.max_abs_error_deg = a.max_all * kDeg;
    m.overshoot_deg = a.overshoot * kDeg;
    if (config_.disturbance_on_s) {
      m.max_deviation_deg = a.max_dev * kDeg;
      if (a.seen_after_off && !a.out_at_end)
        m.recovery_time_s = a.last_out_of_band_after_off < 0 ? 0.0
                                                             : a.last_out_of_band_after_off + h_ - *config_.disturbance_off_s;
      if (!a.out_at_off)
        m.settled_under_disturbance_s =
            a.last_out_of_band_during < 0 ? 0.0 : a.last_out_of_band_during + h_ - *config_.disturbance_on_s;
    }
  }
  return out;
}

OnSkyMetrics TrackingMetrics::on_sky() const {
  OnSkyMetrics m;
  m.samples = sky_n_;
  m.rms_arcsec = sky_n_ > 0 ? std::sqrt(sky_sum_sq_ / static_cast<double>(sky_n_)) * kArcsec : NAN;
  m.max_arcsec = sky_max_ * kArcsec;
  return m;
}

Json to_json(const AxisMetrics& m) {
  return Json{{"rms_error_deg", m.rms_error_deg},
              {"rms_error_arcsec", m.rms_error_deg * 3600.0},
              {"rms_error_deg_from_settling", m.rms_error_deg_from_settling},
              {"settling_time_s", m.settling_time_s ? Json(*m.settling_time_s) : Json(nullptr)},
              {"max_abs_error_deg_steady", m.max_abs_error_deg_steady},
              {"max_abs_torque_nm", m.max_abs_torque_nm},
              {"max_abs_error_deg", m.max_abs_error_deg},
              {"overshoot_deg", m.overshoot_deg}};
}

}  // namespace lmt::sim

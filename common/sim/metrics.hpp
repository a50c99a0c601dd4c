#pragma once
// Table 2 metrics computed online, in O(1) memory, from the stream (t, reference, position, torque):
// the 1 % settling time, RMS and maximum error over the steady part, maximum torque, and the
// deviation and recovery around a disturbance window. The telemetry report reuses this code.
#include <array>
#include <optional>

#include <Eigen/Core>

#include "config/metrics_config.hpp"
#include "util/config.hpp"

namespace lmt::sim {


struct AxisMetrics {
  std::optional<double> settling_time_s;  ///< empty: still outside the band at the end of the run
  double rms_error_deg = 0;               ///< over the steady part
  double rms_error_deg_from_settling = 0; ///< over t >= settling time (the literal reading; tail-dominated)
  double max_abs_error_deg_steady = 0;
  double max_abs_torque_nm = 0;
  long steady_samples = 0;
  // The transient (issue 24 item 4: saturation shows here, with the limits on, not in the steady part).
  double max_abs_error_deg = 0;  ///< over the whole run
  /// How far the axis went past the reference, against the first sample's error: max over the run
  /// of -sign(e0) e (0 when it never crossed, or when e0 = 0: a run started on the track).
  double overshoot_deg = 0;
  // Disturbance window (only meaningful when the scenario has one).
  double max_deviation_deg = 0;                ///< max |e| from disturbance onset to the end
  std::optional<double> recovery_time_s;       ///< from disturbance end until |e| stays in the band
  std::optional<double> settled_under_disturbance_s;  ///< from onset until |e| stays in the band before it ends
};

/// The error on the sky at the optics (issue 24): |e|_sky = sqrt((e_az cos alt)^2 + e_alt^2), e
/// the tube side's (the true state's) error, alt the reference altitude; over t >= steady_from_s.
struct OnSkyMetrics {
  double rms_arcsec = 0;
  double max_arcsec = 0;
  long samples = 0;
};

/// Wraps an angle to (-pi, pi].
double wrap_pi(double a);

class TrackingMetrics {
 public:
  explicit TrackingMetrics(config::MetricsConfig config);
  /// One sample: e = reference - q per axis (the paper's phi - q1, theta - q2), both unwrapped.
  void add(double t, const Eigen::Vector2d& reference, const Eigen::Vector2d& q, const Eigen::Vector2d& u);
  std::array<AxisMetrics, 2> result() const;
  OnSkyMetrics on_sky() const;
  const config::MetricsConfig& config() const { return config_; }

 private:
  struct Axis {
    double last_violation_t = -1;  ///< last t with |e| > band (settling)
    double sum_sq_since = 0;       ///< sum e^2 since the last settling violation
    long n_since = 0;
    double sum_sq_steady = 0;
    long n_steady = 0;
    double max_steady = 0;
    double max_torque = 0;
    double max_all = 0;
    std::optional<double> e0;
    double overshoot = 0;
    double max_dev = 0;
    double last_out_of_band_after_off = -1;
    double last_out_of_band_during = -1;
    bool out_at_end = false;         ///< the last sample after the disturbance was out of band
    bool seen_after_off = false;     ///< the run went on past the disturbance's end
    bool last_violated = false;      ///< the last sample was outside the settling band
    bool out_at_off = false;         ///< the last sample inside the disturbance was out of band
  };
  config::MetricsConfig config_;
  std::array<Axis, 2> axes_{};
  double sky_sum_sq_ = 0, sky_max_ = 0;
  long sky_n_ = 0;
  double last_t_ = 0;
  double h_ = 0;
};

Json to_json(const AxisMetrics& m);

}  // namespace lmt::sim

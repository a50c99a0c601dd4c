#include "astro/keyhole.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <erfam.h>

namespace lmt::astro {
namespace {

constexpr double kCulminationSampling_s = 60.0;  ///< altitude sampling that finds the maxima
constexpr double kCulminationTolerance_s = 1e-3;
constexpr double kGridFraction = 0.05;    ///< grid step / local time scale
constexpr double kStepFraction = 0.02;    ///< difference step / local time scale
constexpr double kGridMin_s = 1e-3, kGridMax_s = 30.0;
constexpr double kStepMin_s = 1e-3, kStepMax_s = 0.1;
constexpr double kEdgeTolerance_s = 1e-3;  ///< window edges bisected to this
constexpr double kNearCulmination_s = 3600.0;  ///< a window belongs to a culmination this near

double unwrap_near(double a, double near) { return a - ERFA_D2PI * std::round((a - near) / ERFA_D2PI); }

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

void check_bounds(const TrackBounds& b) {
  for (const Eigen::Vector2d* x : {&b.v, &b.a, &b.j})
    require(x->allFinite() && (x->array() > 0).all(), "keyhole: every track bound must be finite and > 0");
}

Eigen::Vector3d unit_vector(const HorizontalPlace& p) {
  // north, east, up
  return {std::cos(p.alt_rad) * std::cos(p.az_rad), std::cos(p.alt_rad) * std::sin(p.az_rad), std::sin(p.alt_rad)};
}

TimeNs at(TimeNs start, double t_s) { return start + seconds_to_ns(t_s); }

/// The need at t with the step chosen from the local time scale; also returns sin(z) there.
struct Probe {
  TrackNeed need;
  double sin_z = 1;
};

class Evaluator {
 public:
  Evaluator(const PlaceFunction& place, TimeNs start, const TrackBounds& b) : place_(place), start_(start), b_(b) {
    // The star's angular speed on the sky, s = omega cos(dec), measured over 1 s.
    const Eigen::Vector3d n0 = unit_vector(place_(start_)), n1 = unit_vector(place_(start_ + kNsPerSecond));
    speed_ = 2.0 * std::asin(std::min(1.0, 0.5 * (n1 - n0).norm()));
  }
  /// Local time scale of the azimuth motion at zenith distance z: sin(z) / s.
  double time_scale(double sin_z) const { return speed_ > 1e-15 ? sin_z / speed_ : 1e12; }
  double sin_z(double t_s) const { return std::max(0.0, std::cos(place_(at(start_, t_s)).alt_rad)); }
  Probe probe(double t_s) const {
    const double sz = sin_z(t_s);
    const double h = std::clamp(kStepFraction * time_scale(sz), kStepMin_s, kStepMax_s);
    return {track_need(place_, at(start_, t_s), b_, h), sz};
  }
  double grid_step(double sin_z) const { return std::clamp(kGridFraction * time_scale(sin_z), kGridMin_s, kGridMax_s); }

 private:
  const PlaceFunction& place_;
  TimeNs start_;
  const TrackBounds& b_;
  double speed_ = 0;
};

}  // namespace

TrackBounds TrackBounds::from_limits_deg(const Eigen::Vector2d& v_max_deg_s, const Eigen::Vector2d& a_max_deg_s2,
                                         const Eigen::Vector2d& j_max_deg_s3, double fraction) {
  require(std::isfinite(fraction) && fraction > 0 && fraction <= 1, "keyhole: track_fraction must be in (0, 1]");
  TrackBounds b;
  b.v = v_max_deg_s * (fraction * ERFA_DD2R);
  b.a = a_max_deg_s2 * (fraction * ERFA_DD2R);
  b.j = j_max_deg_s3 * (fraction * ERFA_DD2R);
  check_bounds(b);
  return b;
}

TrackNeed track_need(const PlaceFunction& place, TimeNs t, const TrackBounds& bounds, double h_s) {
  require(static_cast<bool>(place), "keyhole: no place function");
  require(std::isfinite(h_s) && h_s >= 1e-6 && h_s <= 10.0, "keyhole: difference step must be in [1e-6, 10] s");
  check_bounds(bounds);
  const TimeNs h_ns = seconds_to_ns(h_s);
  const double h = static_cast<double>(h_ns) * 1e-9;
  Eigen::Vector2d f[5];
  for (int k = -2; k <= 2; ++k) {
    const HorizontalPlace p = place(t + k * h_ns);
    f[k + 2] = Eigen::Vector2d(p.az_rad, p.alt_rad);
  }
  for (int k : {0, 1, 3, 4}) f[k].x() = unwrap_near(f[k].x(), f[2].x());
  TrackNeed n;
  // f'   = (f(-2h) - 8 f(-h) + 8 f(h) - f(2h)) / 12h                  O(h^4)
  // f''  = (-f(-2h) + 16 f(-h) - 30 f(0) + 16 f(h) - f(2h)) / 12h^2    O(h^4)
  // f''' = (-f(-2h) + 2 f(-h) - 2 f(h) + f(2h)) / 2h^3                 O(h^2)
  n.v = (f[0] - 8 * f[1] + 8 * f[3] - f[4]) / (12 * h);
  n.a = (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h * h);
  n.j = (-f[0] + 2 * f[1] - 2 * f[3] + f[4]) / (2 * h * h * h);
  n.ratio = -1;
  for (int axis = 0; axis < 2; ++axis) {
    const double r[3] = {std::abs(n.v[axis]) / bounds.v[axis], std::abs(n.a[axis]) / bounds.a[axis],
                         std::abs(n.j[axis]) / bounds.j[axis]};
    for (int o = 0; o < 3; ++o)
      if (!(r[o] <= n.ratio)) {  // NaN propagates as "needs more"
        n.ratio = std::isnan(r[o]) ? INFINITY : r[o];
        n.axis = axis;
        n.order = o + 1;
      }
  }
  return n;
}

std::vector<Culmination> find_culminations(const PlaceFunction& place, TimeNs start, double duration_s) {
  require(static_cast<bool>(place), "keyhole: no place function");
  require(std::isfinite(duration_s) && duration_s >= 0, "keyhole: duration_s must be finite and >= 0");
  auto alt = [&](double t_s) { return place(at(start, t_s)).alt_rad; };
  const double lo = -kCulminationSampling_s, hi = duration_s + kCulminationSampling_s;
  const auto n = static_cast<std::size_t>(std::ceil((hi - lo) / kCulminationSampling_s)) + 1;
  std::vector<double> ts(n), alts(n);
  for (std::size_t i = 0; i < n; ++i) {
    ts[i] = std::min(hi, lo + kCulminationSampling_s * static_cast<double>(i));
    alts[i] = alt(ts[i]);
  }
  std::vector<Culmination> out;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    if (!(alts[i] > alts[i - 1] && alts[i] >= alts[i + 1])) continue;
    // Golden-section search for the maximum on [t_{i-1}, t_{i+1}]: altitude is unimodal there.
    constexpr double g = 0.6180339887498949;
    double a = ts[i - 1], b = ts[i + 1];
    double c = b - g * (b - a), d = a + g * (b - a), fc = alt(c), fd = alt(d);
    while (b - a > kCulminationTolerance_s) {
      if (fc > fd) {
        b = d, d = c, fd = fc, c = b - g * (b - a), fc = alt(c);
      } else {
        a = c, c = d, fc = fd, d = a + g * (b - a), fd = alt(d);
      }
    }
    const double tc = 0.5 * (a + b);
    out.push_back({at(start, tc), ERFA_DPI / 2 - alt(tc)});
  }
  return out;
}

std::vector<KeyholeWindow> find_keyholes(const PlaceFunction& place, TimeNs start, double duration_s,
                                         const TrackBounds& bounds) {
  require(static_cast<bool>(place), "keyhole: no place function");
  require(std::isfinite(duration_s) && duration_s >= 0, "keyhole: duration_s must be finite and >= 0");
  check_bounds(bounds);
  const std::vector<Culmination> culminations = find_culminations(place, start, duration_s);
  std::vector<double> culm_s;  // inside the interval: grid points
  for (const auto& c : culminations) {
    const double t = static_cast<double>(c.t - start) * 1e-9;
    if (t > 0 && t < duration_s) culm_s.push_back(t);
  }
  const Evaluator ev(place, start, bounds);

  // Bisects the edge between a (inside == a_inside) and b (the other side) to kEdgeTolerance_s.
  auto edge = [&](double a, double b, bool a_inside) {
    while (b - a > kEdgeTolerance_s) {
      const double m = 0.5 * (a + b);
      ((ev.probe(m).need.ratio > 1.0) == a_inside ? a : b) = m;
    }
    return 0.5 * (a + b);
  };

  std::vector<KeyholeWindow> out;
  KeyholeWindow w;
  bool inside = false;
  double t = 0, t_prev = 0;
  std::size_t next_culm = 0;
  for (bool first = true;; first = false) {
    const Probe p = ev.probe(t);
    const bool now_inside = p.need.ratio > 1.0;
    if (now_inside && !inside) {
      w = KeyholeWindow{};
      w.enter = at(start, first ? 0.0 : edge(t_prev, t, false));
    } else if (!now_inside && inside) {
      w.leave = at(start, edge(t_prev, t, true));
      out.push_back(w);
    }
    if (now_inside && p.need.ratio > w.peak_ratio) {
      w.peak_ratio = p.need.ratio;
      w.peak = at(start, t);
      w.axis = p.need.axis;
      w.order = p.need.order;
      w.zenith_distance_rad = std::asin(std::min(1.0, p.sin_z));
    }
    inside = now_inside;
    if (t >= duration_s) break;
    t_prev = t;
    double next = t + ev.grid_step(p.sin_z);
    while (next_culm < culm_s.size() && culm_s[next_culm] <= t) ++next_culm;
    if (next_culm < culm_s.size() && culm_s[next_culm] < next) next = culm_s[next_culm];
    t = std::min(next, duration_s);
  }
  if (inside) {
    w.leave = at(start, duration_s);
    out.push_back(w);
  }
  for (auto& win : out) {
    win.culmination = win.peak;
    double best = kNearCulmination_s * 1e9;
    for (const auto& c : culminations) {
      const double d = std::abs(static_cast<double>(c.t - win.peak));
      if (d < best) {
        best = d;
        win.culmination = c.t;
        win.zenith_distance_rad = c.zenith_distance_rad;
      }
    }
  }
  return out;
}

const char* need_order_name(int order) {
  switch (order) {
    case 1: return "velocity";
    case 2: return "acceleration";
    case 3: return "jerk";
  }
  return "?";
}

}  // namespace lmt::astro

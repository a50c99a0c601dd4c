#include "astro/wrap.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace lmt::astro {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kMaxStep_rad = 0.5 * std::numbers::pi;
constexpr double kTieTolerance_s = 1e-9;

void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}

}  // namespace

WrapChoice choose_wrap(const std::vector<double>& az, double period_s, double q1_rad, double lo, double hi) {
  require(!az.empty(), "wrap: the azimuth path is empty");
  require(std::isfinite(period_s) && period_s > 0, "wrap: period_s must be finite and > 0");
  require(std::isfinite(q1_rad), "wrap: q1 is not finite");
  require(std::isfinite(lo) && std::isfinite(hi) && lo < hi, "wrap: the range must be finite with lo < hi");
  for (std::size_t i = 0; i < az.size(); ++i) {
    require(std::isfinite(az[i]), "wrap: an azimuth sample is not finite");
    require(i == 0 || std::abs(az[i] - az[i - 1]) < kMaxStep_rad,
            "wrap: the azimuth path is not sampled finely enough (a step of 90 deg or more)");
  }
  WrapChoice c;
  c.duration_s = static_cast<double>(az.size() - 1) * period_s;
  const int k_lo = static_cast<int>(std::ceil((lo - az[0]) / kTwoPi));
  const int k_hi = static_cast<int>(std::floor((hi - az[0]) / kTwoPi));
  for (int k = k_lo; k <= k_hi; ++k) {
    const double off = kTwoPi * k;
    WrapOption o;
    o.turn = k;
    o.axis_start_rad = az[0] + off;
    if (o.axis_start_rad < lo || o.axis_start_rad > hi) continue;  // rounding at an end
    o.slew_rad = std::abs(o.axis_start_rad - q1_rad);
    o.whole = true;
    o.inside_s = c.duration_s;
    for (std::size_t i = 1; i < az.size(); ++i) {
      const double x = az[i] + off;
      if (x >= lo && x <= hi) continue;
      // Leaves between samples i-1 (inside) and i: where the segment meets the end it crosses.
      const double x0 = az[i - 1] + off, end = x > hi ? hi : lo;
      const double f = (end - x0) / (x - x0);
      o.inside_s = (static_cast<double>(i - 1) + f) * period_s;
      o.whole = false;
      break;
    }
    c.options.push_back(o);
  }
  for (std::size_t i = 0; i < c.options.size(); ++i) {
    const WrapOption& o = c.options[i];
    if (c.chosen < 0) {
      c.chosen = static_cast<int>(i);
      continue;
    }
    const WrapOption& b = c.options[static_cast<std::size_t>(c.chosen)];
    if (o.inside_s > b.inside_s + kTieTolerance_s ||
        (std::abs(o.inside_s - b.inside_s) <= kTieTolerance_s && o.slew_rad < b.slew_rad))
      c.chosen = static_cast<int>(i);
  }
  return c;
}

}  // namespace lmt::astro

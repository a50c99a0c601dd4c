#pragma once
// How a run's Table 2 metrics are taken (a scenario's "metrics" object): the settling criterion,
// the steady part, the recovery band, the disturbance window. sim::TrackingMetrics computes them;
// this is only what a scenario file says.
#include <optional>
#include <string>

#include "util/config.hpp"

namespace lmt::config {

struct MetricsConfig {
  double settling_fraction = 0.01;     ///< the paper's criterion: |e| within 1 % of |reference|
  double steady_from_s = 30.0;         ///< steady part: t >= max(settling time, this)
  double recovery_band_arcsec = 1.0;   ///< after a disturbance: back within this band
  std::optional<double> disturbance_on_s;   ///< set from the scenario's disturbances
  std::optional<double> disturbance_off_s;
  static MetricsConfig from_json(const Json& j, const std::string& context);
};

}  // namespace lmt::config

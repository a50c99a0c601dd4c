#include "config/metrics_config.hpp"

namespace lmt::config {

MetricsConfig MetricsConfig::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  MetricsConfig c;
  c.settling_fraction = r.number_or("settling_fraction", Range{0.0, 1.0, true, false}, c.settling_fraction);
  c.steady_from_s = r.number_or("steady_from_s", Range::non_negative(), c.steady_from_s);
  c.recovery_band_arcsec = r.number_or("recovery_band_arcsec", Range::positive(), c.recovery_band_arcsec);
  r.finish();
  return c;
}

}  // namespace lmt::config

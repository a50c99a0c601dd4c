#include "model/params.hpp"

namespace lmt::model {

TelescopeParams TelescopeParams::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  const Range mass = Range::closed(1e-6, 1e6);
  const Range length = Range::closed(-100.0, 100.0);
  TelescopeParams p;
  p.m1 = r.number("m1_kg", mass);
  p.m2 = r.number("m2_kg", mass);
  p.l1 = r.number("l1_m", length);
  p.l2 = r.number("l2_m", length);
  p.lcm1 = r.number("lcm1_m", length);
  p.lcm2 = r.number("lcm2_m", length);
  p.B1 = r.number("B1_m", length);
  p.B2 = r.number("B2_m", length);
  const auto i1 = r.numbers("I1_kg_m2", 3, Range::closed(1e-9, 1e6));
  const auto i2 = r.numbers("I2_kg_m2", 3, Range::closed(1e-9, 1e6));
  p.I1 = {i1[0], i1[1], i1[2]};
  p.I2 = {i2[0], i2[1], i2[2]};
  p.g = r.number_or("g_m_s2", Range::closed(0.0, 100.0), 9.81);
  r.finish();
  return p;
}

Json TelescopeParams::to_json() const {
  return Json{{"m1_kg", m1},   {"m2_kg", m2},   {"l1_m", l1},
              {"l2_m", l2},    {"lcm1_m", lcm1}, {"lcm2_m", lcm2},
              {"B1_m", B1},    {"B2_m", B2},     {"I1_kg_m2", {I1[0], I1[1], I1[2]}},
              {"I2_kg_m2", {I2[0], I2[1], I2[2]}}, {"g_m_s2", g}};
}

MountLimits MountLimits::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  MountLimits l;
  const auto u = r.numbers("u_max_nm", 2, Range::positive());
  l.u_max = {u[0], u[1]};
  l.min_altitude_deg = r.number_or("min_altitude_deg", Range::closed(-10.0, 89.0), 0.0);
  l.max_altitude_deg = r.number_or("max_altitude_deg", Range::closed(l.min_altitude_deg + 1.0, 90.0), 90.0);
  const auto wrap = r.numbers_or("azimuth_range_deg", 2, Range::closed(-540.0, 540.0), {-270.0, 270.0});
  if (!(wrap[1] - wrap[0] >= 360.0))
    throw ConfigError(r.field("azimuth_range_deg") + ": [" + format_number(wrap[0]) + ", " + format_number(wrap[1]) +
                      "] must span at least 360 deg (every azimuth reachable), each end in [-540, 540]");
  l.azimuth_range_deg = {wrap[0], wrap[1]};
  l.end_stop_margin_deg = r.number_or("end_stop_margin_deg", Range{0.0, 10.0, true, true}, 1.0);
  const auto v = r.numbers_or("v_max_deg_s", 2, Range{0.0, 90.0, true, false}, {5.0, 5.0});
  const auto a = r.numbers_or("a_max_deg_s2", 2, Range{0.0, 90.0, true, false}, {2.0, 2.0});
  const auto jk = r.numbers_or("j_max_deg_s3", 2, Range{0.0, 900.0, true, false}, {8.0, 8.0});
  l.v_max_deg_s = {v[0], v[1]};
  l.a_max_deg_s2 = {a[0], a[1]};
  l.j_max_deg_s3 = {jk[0], jk[1]};
  l.track_fraction = r.number_or("track_fraction", Range{0.0, 1.0, true, false}, 0.5);
  l.on_target_arcsec = r.number_or("on_target_arcsec", Range{0.0, 3600.0, true, false}, 1.0);
  if (r.has("park")) {
    ObjectReader park = r.child("park");
    l.park_deg = {park.number("az_deg", Range{0.0, 360.0, false, true}),
                  park.number("alt_deg", Range::closed(l.min_altitude_deg, l.max_altitude_deg))};
    park.finish();
  }
  l.max_offset_arcsec = r.number_or("max_offset_arcsec", Range{0.0, 36000.0, true, false}, 3600.0);
  r.finish();
  return l;
}

TelescopeConfig TelescopeConfig::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  TelescopeConfig c;
  c.params = TelescopeParams::from_json(r.object("params"), context + ".params");
  c.limits = MountLimits::from_json(r.object("limits"), context + ".limits");
  r.finish();
  return c;
}

TelescopeConfig TelescopeConfig::load(const std::filesystem::path& path) {
  return from_json(load_json_file(path), path.filename().string());
}

}  // namespace lmt::model

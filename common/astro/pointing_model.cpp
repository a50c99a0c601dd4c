#include "astro/pointing_model.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>
#include <stdexcept>

#include <Eigen/LU>

namespace lmt::astro {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr double kMinFactorEl = 1.0 * kDeg;   // sec, tan, cot: E held inside [1, 89] deg
constexpr double kMaxFactorEl = 89.0 * kDeg;
constexpr double kNewtonTolerance_rad = 1e-13;
constexpr int kNewtonMaxIterations = 30;

double wrap_2pi(double a) {
  double r = std::fmod(a, 2 * kPi);
  if (r < 0) r += 2 * kPi;
  return r >= 2 * kPi ? 0.0 : r;
}

/// a in (-pi, pi].
double wrap_pi(double a) {
  double r = wrap_2pi(a);
  return r > kPi ? r - 2 * kPi : r;
}

double factor_el(double el) { return std::clamp(el, kMinFactorEl, kMaxFactorEl); }

}  // namespace

std::string pointing_terms_allowed() {
  return "IA, IE, CA, NPAE, AN, AW, TF, TX, or a harmonic H<result><function><coordinate>[n] with result A, E, Z "
         "or S, function S or C, coordinate A, E or Z, n 1-9 (e.g. HZSA, HECE, HASA2)";
}

PointingTerm PointingTerm::parse(std::string_view name, const std::string& context) {
  PointingTerm t;
  t.name_ = std::string(name);
  static const std::map<std::string, Kind, std::less<>> basic{{"IA", Kind::ia}, {"IE", Kind::ie},   {"CA", Kind::ca},
                                                             {"NPAE", Kind::npae}, {"AN", Kind::an}, {"AW", Kind::aw},
                                                             {"TF", Kind::tf},     {"TX", Kind::tx}};
  if (auto it = basic.find(name); it != basic.end()) {
    t.kind_ = it->second;
    return t;
  }
  auto in = [](char c, std::string_view set) { return set.find(c) != std::string_view::npos; };
  const bool harmonic = (name.size() == 4 || name.size() == 5) && name[0] == 'H' && in(name[1], "AEZS") &&
                        in(name[2], "SC") && in(name[3], "AEZ") && (name.size() == 4 || (name[4] >= '1' && name[4] <= '9'));
  if (!harmonic) {
    std::string shown;
    for (char c : name.substr(0, 16)) shown += (c >= 0x20 && c < 0x7f) ? c : '?';
    throw ConfigError(fmt::format("{}: term '{}'{} is not a term of this model: allowed {}", context, shown,
                                  name.size() > 16 ? "..." : "", pointing_terms_allowed()));
  }
  t.kind_ = Kind::harmonic;
  t.result_ = name[1];
  t.function_ = name[2];
  t.coord_ = name[3];
  t.n_ = name.size() == 5 ? name[4] - '0' : 1;
  if (name.size() == 5 && t.n_ == 1) t.name_ = std::string(name.substr(0, 4));  // H..1 is H..: one name
  return t;
}

Eigen::Vector2d PointingTerm::partials(double az, double el) const {
  const double fe = factor_el(el);
  switch (kind_) {
    case Kind::ia: return {-1.0, 0.0};
    case Kind::ie: return {0.0, 1.0};
    case Kind::ca: return {-1.0 / std::cos(fe), 0.0};
    case Kind::npae: return {-std::tan(fe), 0.0};
    case Kind::an: return {-std::sin(az) * std::tan(fe), -std::cos(az)};
    case Kind::aw: return {-std::cos(az) * std::tan(fe), std::sin(az)};
    case Kind::tf: return {0.0, -std::cos(el)};
    case Kind::tx: return {0.0, -1.0 / std::tan(fe)};
    case Kind::harmonic: break;
  }
  const double x = coord_ == 'A' ? az : coord_ == 'E' ? el : kPi / 2 - el;
  const double v = function_ == 'S' ? std::sin(n_ * x) : std::cos(n_ * x);
  switch (result_) {
    case 'A': return {v, 0.0};
    case 'E': return {0.0, v};
    case 'Z': return {0.0, -v};
    default: return {v / std::cos(fe), 0.0};  // 'S': dA cos E = v
  }
}

PointingModel::PointingModel(std::string name, const std::vector<std::pair<std::string, double>>& terms_arcsec,
                             const std::string& context)
    : name_(std::move(name)) {
  if (name_.empty() || name_.size() > kMaxNameLength)
    throw ConfigError(fmt::format("{}.name: must be 1 to {} characters (got {})", context, kMaxNameLength, name_.size()));
  for (char c : name_)
    if (c < 0x20 || c >= 0x7f)
      throw ConfigError(context + ".name: printable ASCII only (a control or non-ASCII byte is in it)");
  if (terms_arcsec.size() > kMaxTerms)
    throw ConfigError(fmt::format("{}.terms: at most {} terms (got {})", context, kMaxTerms, terms_arcsec.size()));
  std::set<std::string> seen;
  for (const auto& [n, c] : terms_arcsec) {
    PointingTerm t = PointingTerm::parse(n, context + ".terms");
    if (!seen.insert(t.name()).second) throw ConfigError(fmt::format("{}.terms.{}: given twice", context, n));
    const Range bound = Range::closed(-kMaxCoefficientArcsec, kMaxCoefficientArcsec);
    if (!std::isfinite(c) || !bound.contains(c))
      throw ConfigError(fmt::format("{}.terms.{}: {} arcsec is outside the allowed {}", context, n, format_number(c),
                                    bound.describe()));
    terms_.push_back(std::move(t));
    coef_arcsec_.push_back(c);
  }
}

PointingModel PointingModel::from_json(const Json& j, const std::string& context) {
  if (!j.is_object()) throw ConfigError(context + ": must be a JSON object");
  const ObjectReader r(j, context);
  const std::string name = r.string("name");
  const Json& terms = r.object("terms");
  if (terms.size() > kMaxTerms)
    throw ConfigError(fmt::format("{}.terms: at most {} terms (got {})", context, kMaxTerms, terms.size()));
  std::vector<std::pair<std::string, double>> t;
  {
    const ObjectReader tr(terms, context + ".terms");
    for (const auto& [k, v] : terms.items()) {
      PointingTerm::parse(k, context + ".terms");  // the name first: "not a term"
      t.emplace_back(k, tr.number(k, Range::closed(-kMaxCoefficientArcsec, kMaxCoefficientArcsec)));
    }
  }
  PointingModel m(name, t, context);
  if (r.has("sigma_arcsec")) {
    const Json& s = r.object("sigma_arcsec");
    const ObjectReader sr(s, context + ".sigma_arcsec");
    for (const auto& [k, v] : s.items()) {
      if (!terms.contains(k))
        throw ConfigError(fmt::format("{}.sigma_arcsec.{}: not a term of \"terms\" (allowed: the model's terms)",
                                      context, k));
      m.sigma_arcsec[k] = sr.number(k, Range::closed(0, 1e6));
    }
  }
  const Range rms = Range::closed(0, 1e6);
  if (r.has("rms_before_arcsec")) m.rms_before_arcsec = r.number("rms_before_arcsec", rms);
  if (r.has("rms_after_arcsec")) m.rms_after_arcsec = r.number("rms_after_arcsec", rms);
  if (r.has("n_observations")) m.n_observations = r.integer("n_observations", 0, 1'000'000);
  r.finish();
  return m;
}

PointingModel PointingModel::parse(std::string_view text, const std::string& context) {
  if (text.size() > kMaxTextBytes)
    throw ConfigError(fmt::format("{}: {} bytes, more than the {} a pointing model may have", context, text.size(),
                                  kMaxTextBytes));
  return from_json(parse_json_text(text, context), context);
}

PointingModel PointingModel::load(const std::filesystem::path& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw ConfigError(fmt::format("cannot read the pointing model '{}': {}", path.string(), ec.message()));
  if (size > kMaxTextBytes)
    throw ConfigError(fmt::format("{}: {} bytes, more than the {} a pointing model may have", path.string(), size,
                                  kMaxTextBytes));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(fmt::format("cannot read the pointing model '{}'", path.string()));
  std::ostringstream s;
  s << in.rdbuf();
  return parse(s.str(), path.string());
}

Json PointingModel::to_json() const {
  Json j;
  j["name"] = name_;
  j["terms"] = Json::object();
  for (std::size_t k = 0; k < terms_.size(); ++k) j["terms"][terms_[k].name()] = coef_arcsec_[k];
  if (!sigma_arcsec.empty()) j["sigma_arcsec"] = sigma_arcsec;
  if (rms_before_arcsec) j["rms_before_arcsec"] = *rms_before_arcsec;
  if (rms_after_arcsec) j["rms_after_arcsec"] = *rms_after_arcsec;
  if (n_observations) j["n_observations"] = *n_observations;
  return j;
}

double PointingModel::coefficient_arcsec(std::string_view term) const {
  for (std::size_t k = 0; k < terms_.size(); ++k)
    if (terms_[k].name() == term) return coef_arcsec_[k];
  return 0.0;
}

Eigen::Vector2d PointingModel::correction(const AzEl& p) const {
  Eigen::Vector2d d = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < terms_.size(); ++k)
    d += terms_[k].partials(p.az_rad, p.el_rad) * (coef_arcsec_[k] / kArcsecPerRad);
  return d;
}

AzEl PointingModel::sky_to_axis(const AzEl& sky) const {
  if (terms_.empty()) return sky;
  const Eigen::Vector2d d = correction(sky);
  return {wrap_2pi(sky.az_rad - d[0]), sky.el_rad - d[1]};
}

AzEl PointingModel::axis_to_sky(const AzEl& axis) const {
  if (terms_.empty()) return axis;
  // f(s) = s - correction(s) - axis = 0; start at s = axis + correction(axis).
  const Eigen::Vector2d d0 = correction(axis);
  AzEl s{axis.az_rad + d0[0], axis.el_rad + d0[1]};
  auto f = [&](const AzEl& p) {
    const Eigen::Vector2d d = correction(p);
    return Eigen::Vector2d(wrap_pi(p.az_rad - d[0] - axis.az_rad), p.el_rad - d[1] - axis.el_rad);
  };
  constexpr double h = 1e-6;  // rad: the Jacobian by central differences (the terms are smooth)
  for (int i = 0; i < kNewtonMaxIterations; ++i) {
    const Eigen::Vector2d r = f(s);
    Eigen::Matrix2d J;
    J.col(0) = (f({s.az_rad + h, s.el_rad}) - f({s.az_rad - h, s.el_rad})) / (2 * h);
    J.col(1) = (f({s.az_rad, s.el_rad + h}) - f({s.az_rad, s.el_rad - h})) / (2 * h);
    const Eigen::Vector2d step = J.partialPivLu().solve(r);
    s.az_rad -= step[0];
    s.el_rad -= step[1];
    if (step.cwiseAbs().maxCoeff() < kNewtonTolerance_rad) return {wrap_2pi(s.az_rad), s.el_rad};
  }
  throw std::runtime_error(fmt::format("pointing model '{}': the axis angles az {:.6f} el {:.6f} deg have no sky "
                                       "position within {} Newton steps",
                                       name_, axis.az_rad / kDeg, axis.el_rad / kDeg, kNewtonMaxIterations));
}

IndexSync IndexSync::make(const PointingModel* m, const AzEl& sky, const AzEl& axis, std::string name,
                          double max_on_sky_arcsec, const std::string& context) {
  const PointingModel none;
  const PointingModel& base = m ? *m : none;
  const AzEl predicted = base.sky_to_axis(sky);
  // axis + dIA = predicted_A + dIA must be the axis: dIA = axis_A - predicted_A (azimuth wrapped);
  // axis_E = predicted_E - dIE: dIE = predicted_E - axis_E.
  IndexSync r;
  r.d_ia_arcsec = wrap_pi(axis.az_rad - predicted.az_rad) * kArcsecPerRad;
  r.d_ie_arcsec = (predicted.el_rad - axis.el_rad) * kArcsecPerRad;
  r.on_sky_arcsec = std::hypot(r.d_ia_arcsec * std::cos(sky.el_rad), r.d_ie_arcsec);
  if (!(r.on_sky_arcsec <= max_on_sky_arcsec))
    throw ConfigError(fmt::format("{}: the position given is {:.1f} arcsec from where the mount points (az {:+.1f}, "
                                  "alt {:+.1f} arcsec on the axes); a sync corrects at most {} arcsec: is it "
                                  "the field the mount is centred on?",
                                  context, r.on_sky_arcsec, r.d_ia_arcsec, -r.d_ie_arcsec,
                                  format_number(max_on_sky_arcsec)));
  std::vector<std::pair<std::string, double>> terms;
  bool ia = false, ie = false;
  for (std::size_t k = 0; k < base.terms_.size(); ++k) {
    const std::string& n = base.terms_[k].name();
    double c = base.coef_arcsec_[k];
    if (n == "IA") c += r.d_ia_arcsec, ia = true;
    if (n == "IE") c += r.d_ie_arcsec, ie = true;
    terms.emplace_back(n, c);
  }
  if (!ia) terms.emplace_back("IA", r.d_ia_arcsec);
  if (!ie) terms.emplace_back("IE", r.d_ie_arcsec);
  r.model = PointingModel(std::move(name), terms, context);
  return r;
}

}  // namespace lmt::astro

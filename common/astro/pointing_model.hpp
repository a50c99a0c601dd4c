#pragma once
// A TPOINT-style pointing model of an alt-azimuth mount: the terms of P. T. Wallace's TPOINT
// (TPOINT - A Telescope Pointing Analysis System, Tpoint Software, 2001-2011, ch. 2 "The pointing
// terms"; P. T. Wallace, "A rigorous algorithm for telescope pointing", Proc. SPIE 4848, 125, 2002)
// with their names, definitions and signs, first order in the coefficients as TPOINT prints them.
//
// Convention (common/astro/README.md, "Pointing model"): A is the azimuth counted north through
// east, E the elevation (altitude). Each term k with coefficient c_k contributes c_k g_k(A, E) to
// the correction (dA, dE) that takes the mount's axis angles to the sky:
//     sky = axis + sum_k c_k g_k(sky),    so the forward map is axis = sky - sum_k c_k g_k(sky)
// (explicit: the ephemeris's path, every 10 Hz sample) and the inverse (axis -> sky, the readback)
// is solved by Newton's method. The basic terms:
//     IA    dA = -IA                      azimuth index error
//     IE    dE = +IE                      elevation index error
//     CA    dA = -CA sec E                collimation (optical axis not perpendicular to the elevation axis)
//     NPAE  dA = -NPAE tan E              non-perpendicularity of the azimuth and elevation axes
//     AN    dA = -AN sin A tan E, dE = -AN cos A    azimuth axis tilted towards the north by AN
//     AW    dA = -AW cos A tan E, dE = +AW sin A    azimuth axis tilted towards the west by AW
//     TF    dE = -TF cos E                tube flexure (Hooke's law: the tube sags by TF cos E)
//     TX    dE = -TX cot E                tube flexure, tan Z law
// and the harmonics, in TPOINT's grammar H<result><function><coordinate>[n]:
//     result A (dA), E (dE), Z (dZ = -dE), S (left-right, dA cos E); function S (sin) or C (cos);
//     coordinate A (azimuth), E (elevation), Z (zenith distance 90 deg - E); n = 1..9 (1 when
//     omitted). E.g. HZSA: dE = -HZSA sin A; HECE: dE = HECE cos E; HASA2: dA = HASA2 sin 2A.
// sec E, tan E and cot E are evaluated with E held inside [1, 89] deg (the keyhole at the zenith
// and the horizon, where the first-order form itself fails; the ephemeris refuses the keyhole).
#include <array>
#include <cstddef>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "util/config.hpp"

namespace lmt::astro {

constexpr double kArcsecPerRad = 206264.80624709636;

/// One term: its name and the partial derivatives of (dA, dE) with respect to its coefficient.
class PointingTerm {
 public:
  /// A term by TPOINT's name: IA, IE, CA, NPAE, AN, AW, TF, TX or a harmonic H<r><f><c>[n].
  /// ConfigError naming `context` and what is allowed otherwise.
  static PointingTerm parse(std::string_view name, const std::string& context);
  const std::string& name() const { return name_; }
  /// (dA/dc, dE/dc) at (az, el), rad/rad.
  Eigen::Vector2d partials(double az_rad, double el_rad) const;

 private:
  enum class Kind { ia, ie, ca, npae, an, aw, tf, tx, harmonic };
  std::string name_;
  Kind kind_ = Kind::ia;
  char result_ = 'A', function_ = 'S', coord_ = 'A';
  int n_ = 1;
};

/// The terms' grammar as a person reads it in a message.
std::string pointing_terms_allowed();

/// Sky (observed place) and axis angles of one direction, rad; az north through east.
struct AzEl {
  double az_rad = 0;
  double el_rad = 0;
};

/// A model: named terms with coefficients (arcsec), as fitted or written by hand.
class PointingModel {
 public:
  static constexpr double kMaxCoefficientArcsec = 3600.0;  ///< 1 deg: the first-order form's reach
  static constexpr std::size_t kMaxTerms = 64;
  static constexpr std::size_t kMaxNameLength = 64;
  static constexpr std::size_t kMaxTextBytes = 64 * 1024;  ///< as an operator command may carry

  PointingModel() = default;
  /// ConfigError (naming `context`) for a bad name or coefficient, a repeated term, too many.
  PointingModel(std::string name, const std::vector<std::pair<std::string, double>>& terms_arcsec,
                const std::string& context = "pointing model");

  /// The MODEL.json object (README): "name", "terms" {name: arcsec}; optional "sigma_arcsec"
  /// (a term's sigma, each key a term of "terms", >= 0), "rms_before_arcsec", "rms_after_arcsec"
  /// (>= 0), "n_observations". Unknown keys and terms are refused naming the field and what is
  /// allowed; every value finite and within its bound.
  static PointingModel from_json(const Json& j, const std::string& context);
  /// JSON text of at most kMaxTextBytes (a file, or an operator command's content).
  static PointingModel parse(std::string_view text, const std::string& context);
  /// Reads and parses `path` (ConfigError naming it).
  static PointingModel load(const std::filesystem::path& path);
  Json to_json() const;

  const std::string& name() const { return name_; }
  bool empty() const { return terms_.empty(); }
  const std::vector<PointingTerm>& terms() const { return terms_; }
  const std::vector<double>& coefficients_arcsec() const { return coef_arcsec_; }
  /// A term's coefficient (0 when the model has no such term).
  double coefficient_arcsec(std::string_view term) const;

  /// The correction sum_k c_k g_k(p), rad: sky = axis + correction(sky).
  Eigen::Vector2d correction(const AzEl& sky) const;
  /// Sky -> axis angles (explicit). Azimuth in [0, 2pi).
  AzEl sky_to_axis(const AzEl& sky) const;
  /// Axis angles -> sky: Newton's method on sky - correction(sky) = axis, to 1e-13 rad. Azimuth in
  /// [0, 2pi). Throws std::runtime_error if it does not converge (a model far outside its bound).
  AzEl axis_to_sky(const AzEl& axis) const;

  // What a fit says about the model (MODEL.json), kept as read.
  std::map<std::string, double> sigma_arcsec;
  std::optional<double> rms_before_arcsec;
  std::optional<double> rms_after_arcsec;
  std::optional<std::int64_t> n_observations;

 private:
  friend struct IndexSync;
  std::string name_ = "none";
  std::vector<PointingTerm> terms_;
  std::vector<double> coef_arcsec_;
};

/// A SYNC as an index correction (TPOINT's IA and IE): the operator says the mount's axis angles
/// `axis` (now) point at `sky`, the observed place of what is centred. The model `m` (null: none)
/// gets IA and IE changed so that its forward map takes `sky` exactly to `axis`, every other term
/// kept: IA and IE enter the forward map as constants (axis A = A - dA(sky) with dA containing
/// -IA; axis E = E - dE(sky) with dE containing +IE), so the change is exact, not first order.
/// The fit's figures (sigma, RMS) do not describe the result and are dropped.
struct IndexSync {
  PointingModel model;
  double d_ia_arcsec = 0, d_ie_arcsec = 0;  ///< the change of IA and IE
  double on_sky_arcsec = 0;                 ///< the sync's size on the sky: sqrt((dA cos E)^2 + dE^2)
  /// ConfigError (naming `context`) when the sync is larger than `max_on_sky_arcsec`, or IA / IE
  /// would leave the coefficients' bound.
  static IndexSync make(const PointingModel* m, const AzEl& sky, const AzEl& axis, std::string name,
                        double max_on_sky_arcsec, const std::string& context);
};

}  // namespace lmt::astro

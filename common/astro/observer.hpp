#pragma once
// Where the star is: observed azimuth (north through east) and altitude for a site and a UTC
// instant (paper §3.6; docs/ARCHITECTURE.md §3), through ERFA, plus the paper's eq. 83 for comparison.
#include <array>
#include <memory>
#include <string>

#include "astro/catalogue.hpp"
#include "astro/eop.hpp"
#include "astro/pointing_model.hpp"
#include "util/config.hpp"
#include "util/time.hpp"

#include <erfa.h>

namespace lmt::astro {

/// Observer site and atmosphere (deploy/config/site.json). Defaults: the seed's observer,
/// Centro Universitario de los Lagos, lat 21.357098 deg, lon -101.951965 deg.
struct Site {
  std::string name = "Centro Universitario de los Lagos";
  double latitude_deg = 21.357098;    ///< [-90, 90]
  double longitude_deg = -101.951965; ///< east positive, [-180, 180]
  double height_m = 1900.0;           ///< above the ellipsoid, [-500, 10000]
  bool refraction = false;            ///< when false, pressure is passed to ERFA as 0
  double pressure_hpa = 810.0;        ///< [0, 1200]
  double temperature_c = 15.0;        ///< [-80, 60]
  double relative_humidity = 0.3;     ///< [0, 1]
  double wavelength_um = 0.55;        ///< [0.3, 30]
  double dut1_s = 0.0;                ///< UT1-UTC, [-0.9, 0.9]
  double polar_x_arcsec = 0.0;        ///< polar motion xp, [-1, 1]
  double polar_y_arcsec = 0.0;        ///< polar motion yp, [-1, 1]
  /// "weather_stale_s": a Weather sample older than this is not used for refraction; the
  /// ephemeris falls back to the three values above with an Event (common/weather). [2, 86400].
  double weather_stale_s = 600.0;
  /// "eop_file": an IERS finals2000A table (eop.hpp). Where it covers an instant its interpolated
  /// UT1-UTC and pole are used; elsewhere the three constants above (eop_fallback says so).
  std::shared_ptr<const EopTable> eop;
  /// "pointing_model": the mount's pointing model (pointing_model.hpp), a MODEL.json file (relative
  /// to site.json's directory) or the model's object inline. Empty: none (the identity). Applied
  /// between the observed place and the axis angles by the ephemeris (tracking::make_place,
  /// config::make_reference) and the axis controller's slews; the observed place itself is the sky's.
  std::shared_ptr<const PointingModel> pointing_model;

  /// UT1-UTC and the pole at t: the table's where it covers t, else the constants.
  EarthOrientation earth_orientation(TimeNs t) const;
  /// Loads `path` as the site's table; ConfigError prefixed with `context` (a key or a flag).
  void load_eop(const std::filesystem::path& path, const std::string& context);
  /// Loads `path` as the site's pointing model; ConfigError prefixed with `context`.
  void load_pointing_model(const std::filesystem::path& path, const std::string& context);
  /// "pointing model 'NAME' (N terms)" or "no pointing model".
  std::string describe_pointing_model() const;

  /// Every field optional (defaults above); unknown fields and out-of-range values rejected. A
  /// relative eop_file is taken from `base_dir` (load(): the directory of site.json).
  static Site from_json(const Json& j, const std::string& context = "site.json",
                        const std::filesystem::path& base_dir = {});
  static Site load(const std::filesystem::path& path);
};

/// Observed place. az in [0, 2pi) counted from north through east; alt = 90 deg - zenith distance.
struct HorizontalPlace {
  double az_rad = 0;
  double alt_rad = 0;
};

/// The ERFA observed place, fast path: eraApco13 at both ends of the whole UTC second containing
/// the instant (cached), its star-independent parameters interpolated linearly to the instant,
/// eraAper13 for the Earth rotation angle of the exact instant, then eraAtciq + eraAtioq.
/// Agrees with eraAtco13 at the same instant to well under 1e-9 rad (measured ~1e-15 rad).
/// Why the interpolation: eraApco13 puts the observer's rotational velocity (diurnal aberration)
/// into astrom.v, and eraAper13 does not turn it with the Earth; one context held for a whole
/// second would make a 1e-10 rad sawtooth with a jump at every second, whose steps the reference
/// interpolation would turn into 1e-9 rad/s velocity and 3e-8 rad/s^2 acceleration errors.
/// The result depends only on (star, site, t), never on what was asked before: the cache holds
/// the last kCacheSeconds distinct seconds so that the 5-point stencils of sample_reference
/// (t-2 s ... t+2 s, which need the contexts of six second boundaries) do not evict each other.
/// Not thread-safe (the cache); use one per thread.
class ErfaObserver {
 public:
  explicit ErfaObserver(Site site);
  /// A Star that is a solar-system body (star.body) is body_observed's place (bodies.hpp).
  HorizontalPlace observe(const Star& star, TimeNs t);
  /// Reference path: eraAtco13 at the instant (≈60 µs). Used by tests and checks.
  static HorizontalPlace observe_direct(const Star& star, const Site& site, TimeNs t);
  const Site& site() const { return site_; }
  /// The atmosphere refraction uses from now on (the live weather, common/weather); the cached
  /// contexts are dropped when it changed. Values as Site's ranges.
  void set_atmosphere(double pressure_hpa, double temperature_c, double relative_humidity);

 private:
  static constexpr std::size_t kCacheSeconds = 8;
  /// eraApco13's star-independent parameters at the start of one whole UTC second.
  struct SecondContext {
    TimeNs second = 0;  ///< whole seconds since the Unix epoch
    bool valid = false;
    eraASTROM astrom{};
  };
  /// The cached context of `second` (slot second mod kCacheSeconds), computed on a miss.
  const eraASTROM& astrom_at(TimeNs second);

  Site site_;
  std::array<SecondContext, kCacheSeconds> cache_{};
  eraASTROM astrom_{};  ///< the context interpolated to the instant being observed
};

/// The paper's eq. 83: tan(phi) = sin(lam) sin(H) / (cos(a) cos(lam) - sin(a) sin(lam) cos(H)),
/// sin(theta) = cos(a) sin(lam) cos(H) + sin(a) cos(lam), lam = 90 deg - dec, a = latitude,
/// H = GMST(UT1) + longitude - RA with the catalogue's J2000 RA/Dec (no precession, nutation,
/// aberration or refraction). eq. 83 counts azimuth north->west; the result is converted to
/// north->east so that both models share one convention.
HorizontalPlace eq83_place(const Star& star, const Site& site, TimeNs t);

/// Same formula on a given (RA, Dec) and local hour angle H: the geometric core of eq. 83.
HorizontalPlace eq83_from_hour_angle(double hour_angle_rad, double dec_rad, double latitude_rad);

/// Right ascension and declination (rad), in a frame the function using it names.
struct RaDec {
  double ra_rad = 0;   ///< [0, 2pi)
  double dec_rad = 0;  ///< [-pi/2, pi/2]
};

/// "JNow", as INDI's EQUATORIAL_EOD_COORD and KStars carry it: the geocentric apparent place,
/// true equator and equinox of date (precession-nutation, annual aberration, light deflection).
/// ERFA works from the origin of date (CIRS): RA_CIRS = RA_apparent + EO (eraEo06a).
/// The ICRS astrometric place of a JNow position at UTC instant t (eraAtic13, the inverse of
/// eraAtci13 to well under 1 mas). A target given this way has no proper motion or parallax left.
RaDec icrs_from_jnow(RaDec jnow, TimeNs t);
/// The JNow place of a catalogue star at t (eraAtci13 with its proper motion and parallax, minus EO);
/// of a body (star.body), its geocentric apparent place (bodies.hpp).
RaDec jnow_from_icrs(const Star& star, TimeNs t);
/// The JNow place where a mount pointing at observed (az, alt) from `site` at t looks (eraAtoi13,
/// which takes the diurnal aberration and refraction off, then minus EO): a star's geocentric JNow
/// to well under 0.01" (tests/unit/test_astro, JNow.*).
RaDec jnow_from_observed(HorizontalPlace p, const Site& site, TimeNs t);

enum class EphemerisModel { erfa, eq83 };
EphemerisModel ephemeris_model_from_string(const std::string& name);  ///< "erfa" | "eq83"
std::string to_string(EphemerisModel m);

}  // namespace lmt::astro

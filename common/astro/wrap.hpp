#pragma once
// The cable wrap of the azimuth axis: the axis angle q1 may travel only inside a range such as
// [-270, 270] deg, wider than one turn, so an azimuth A has several axis angles A + 360 k inside it
// and the turn k decides how long a track can follow the star before q1 reaches an end of the range.
#include <vector>

namespace lmt::astro {

/// One turn k whose first axis angle lies inside the range.
struct WrapOption {
  int turn = 0;               ///< axis angle = azimuth + 2 pi k (the path as given, first sample)
  double axis_start_rad = 0;  ///< the first sample's axis angle
  double inside_s = 0;        ///< from the start until the axis first leaves the range (linear
                              ///< interpolation between samples); the whole duration when it does not
  bool whole = false;         ///< inside over the whole path
  double slew_rad = 0;        ///< |axis_start - q1|: how far the axis is from it now
};

struct WrapChoice {
  std::vector<WrapOption> options;  ///< every turn starting inside, by increasing turn (may be empty)
  int chosen = -1;                  ///< index into options: the longest inside_s, ties the smallest
                                    ///< slew_rad (then the lower turn); -1 when options is empty
  double duration_s = 0;            ///< of the path: (samples - 1) x period
  const WrapOption* best() const { return chosen >= 0 ? &options[static_cast<std::size_t>(chosen)] : nullptr; }
};

/// Chooses the turn for a track whose azimuth, unwrapped (continuous), is `azimuth_rad[i]` at
/// i x period_s, given the axis's current angle q1_rad and its range [range_lo_rad, range_hi_rad].
/// Between samples the path is taken as linear, so consecutive samples must differ by less than
/// 90 deg (the keyhole rule keeps a track's azimuth rate to a few deg/s: sample at 1-2 s).
/// Throws std::invalid_argument for an empty path, non-finite values, period_s <= 0, a step of
/// 90 deg or more, or range_lo_rad >= range_hi_rad.
WrapChoice choose_wrap(const std::vector<double>& azimuth_rad, double period_s, double q1_rad, double range_lo_rad,
                       double range_hi_rad);

}  // namespace lmt::astro

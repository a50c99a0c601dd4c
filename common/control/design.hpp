#pragma once
// An engineer's gain design shared by the three laws (issue 12): every axis's position loop gets
// the bandwidth w = 2 pi f, critically damped, with the real closed loop of each law accounted for.
//   idc:      K0 = w^2, K1 = 2 w                  -> e'' + 2 w e' + w^2 e = 0
//   tida-pbc: K = D_ii w^2 - dg_i/dq_i, R = 2 D_ii w at the design altitude: the gravity gradient
//             the law leaves in the loop (g is fed forward at q*) is subtracted, so that
//             D e'' + R e' + (K + dg/dq) e = 0 has the same double pole at -w
//   nbc-stsm: surface pole k = (ln 100 / 6.638) w = 0.694 w, so that its first-order loop on
//             s = 0 settles to 1 % in the time of the others' double pole (6.638 / w)
#include "control/controller.hpp"

namespace lmt::control {

/// {"tida-pbc": {...}, "idc": {...}, "nbc-stsm": {...}} for bandwidth_hz per axis (> 0) at the
/// design altitude. ConfigError when tida-pbc's K would not be positive (bandwidth too low for the
/// gravity gradient: D22 w^2 <= dg2/dq2).
Json bandwidth_gains(const model::MountModel& model, const Vec2& bandwidth_hz, double design_altitude_rad);

/// dg_i/dq_i of the model at q2 (the gravity gradient; 0 on azimuth).
Vec2 gravity_gradient(const model::MountModel& model, double q2);

}  // namespace lmt::control

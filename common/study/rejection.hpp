#pragma once
// Why a law reaches the on-sky error it does on a scenario's plant (issue 24 item 6): the
// disturbance torques' spectra against each law's disturbance rejection, and the bandwidth a loop
// would need. Linear theory only, from the same code the simulation runs:
//   * the wind torque is the plant's own (plant::MountPlant::wind, the scenario's seed), its
//     one-sided spectrum from a radix-2 DFT of a long record (Parseval: the variance is exact for
//     that record);
//   * each law's response to a torque on the tube is control::disturbance_response of its own
//     linearisation (control::linearise) on the scenario's two-mass plant, drive lag, encoder
//     velocity and latency;
//   * the predicted mean square error per axis is mean(d)^2 |G(0)|^2 + sum_k S_d(f_k) |G(j w_k)|^2 df
//     (with a mode G(0) = 1/k: the wind's mean twists the tube where the encoder cannot see it), on the sky
//     (Δaz cos alt)^2 + Δalt^2 (issue 24 item 4);
//   * stick-slip (LuGre): while the motor side sticks, the reference runs away at q̇*, e = q̇* t,
//     and the loop's torque rises by K_P e + K_I q̇* t^2 / 2 until it has made up the Stribeck drop
//     F_s - F_c (the least a hunting cycle must swing; Armstrong-Hélouvry, Dupont & Canudas de
//     Wit 1994, Automatica 30(7), §4.2: hunting of integral control with static friction). The
//     error at breakaway, e_b = the root of K_P e + K_I e^2 / (2 q̇*) = F_s - F_c, is a lower
//     bound of the hunting amplitude.
//   * the same two figures for the integral laws' design swept over bandwidth, with the margins
//     at 3 ms of latency (where the design stops being stable) and for a rigid, latency-free loop
//     with ideal sensors (the best case: what bandwidth the target would need at all).
#include <filesystem>
#include <string>
#include <vector>

#include "control/margins.hpp"
#include "sim/simulation.hpp"

namespace lmt::study {

struct LawRejection {
  std::string law;
  std::vector<double> gain_q1, gain_q2;  ///< |q_tube / d_tube| on the report's frequency grid (rad per N m)
  Eigen::Vector2d wind_rms_arcsec = Eigen::Vector2d::Zero();  ///< predicted per axis
  double wind_rms_on_sky_arcsec = 0;  ///< with the scenario's load-twist compensation when it has one
  double wind_rms_on_sky_without_compensation_arcsec = 0;  ///< the same loop without it (equal without one)
  Eigen::Vector2d stick_slip_arcsec = Eigen::Vector2d::Zero();  ///< e_b per axis (0 without LuGre)
  Eigen::Vector2d kp = Eigen::Vector2d::Zero(), ki = Eigen::Vector2d::Zero();  ///< N m/rad, N m/(rad s)
};

struct BandwidthPoint {
  double bandwidth_hz = 0;
  double gain_margin_db = 0, phase_margin_deg = 0;  ///< altitude, the realistic loop, 3 ms
  double wind_on_sky_arcsec = 0;          ///< the realistic loop (meaningful only where the margins are > 0)
  double wind_on_sky_ideal_arcsec = 0;    ///< rigid, no latency, ideal sensors
  double stick_slip_alt_arcsec = 0;       ///< e_b on altitude (the same in both: it is set by K_P, K_I)
};

struct Rejection {
  std::string scenario;
  double altitude_deg = 0, record_s = 0;
  Eigen::Vector2d wind_sd_nm = Eigen::Vector2d::Zero();  ///< the gusts' standard deviation per axis
  Eigen::Vector2d wind_mean_nm = Eigen::Vector2d::Zero();
  Eigen::Vector2d track_rate_rad_s = Eigen::Vector2d::Zero();
  std::vector<double> f_hz;                     ///< log-binned grid of the figure
  std::vector<double> wind_asd_q1, wind_asd_q2;  ///< N m / sqrt(Hz), log-binned
  std::vector<LawRejection> laws;
  std::vector<BandwidthPoint> sweep;            ///< idc-i (the integral laws share one linearisation)
  /// The structural mode's floor: the wind's mean and its gusts below the mode twist the spring by
  /// d / k whatever the motor side does (the encoder does not see the twist; without the load-twist
  /// compensation, which feeds the twist forward): on the sky
  /// sqrt(cos^2 alt rms(d1)^2/k1^2 + rms(d2)^2/k2^2), rms(d)^2 = mean^2 + sd^2.
  double twist_floor_on_sky_arcsec = 0;
  double target_arcsec = 0.1;
  /// The scenario's load-twist compensation is in the laws' loops (gains, wind figures, the sweep's
  /// realistic loop): control::LoadTwistLinear.
  bool load_twist_compensation = false;
};

/// Axis i's linearised loop on the scenario's plant at altitude q2 with `delay` steps of latency.
control::AxisLoop axis_loop(const config::Scenario& s, const config::Environment& env, int i, double q2, int delay);

/// The analysis of the scenario (its plant, gain design and latency), the laws given.
/// `record_s` of wind (longer: finer low frequencies). ConfigError if the scenario has no wind.
Rejection analyse_rejection(const config::Scenario& scenario, const config::Environment& env,
                            const std::vector<std::string>& laws, double record_s = 655.36);

/// The predicted on-sky RMS of the wind's error of the loop at the scenario's design, for one
/// law, over the wind record [from_s, to_s) (the window a simulation's metrics cover); with the
/// scenario's load-twist compensation in the loop when it has one (control::LoadTwistLinear).
double predicted_wind_on_sky_arcsec(const config::Scenario& scenario, const config::Environment& env,
                                    const std::string& law, double from_s, double to_s);

Json to_json(const Rejection& r);

/// DIR/rejection.json, rejection.dat, bandwidth.dat, rejection.gp and, with gnuplot, rejection.svg
/// and bandwidth.svg.
void write_rejection(const Rejection& r, const std::filesystem::path& dir);

}  // namespace lmt::study

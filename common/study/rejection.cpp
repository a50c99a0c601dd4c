#include "study/rejection.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <complex>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <sstream>

#include "control/design.hpp"
#include "study/study.hpp"

namespace lmt::study {
namespace {

using cd = std::complex<double>;
using Vec2 = Eigen::Vector2d;
constexpr double kPi = std::numbers::pi;
constexpr double kArcsec = 180.0 / kPi * 3600.0;
constexpr double kWindGrid_s = 0.01;  // the plant's wind force grid (plant.cpp)

// The DFT X_k = sum_n x_n e^(-2 pi j k n / N), k < N: radix-2 when N is a power of two, direct else.
std::vector<cd> dft(const std::vector<double>& x) {
  const std::size_t n = x.size();
  std::vector<cd> a(x.begin(), x.end());
  if (n && (n & (n - 1)) == 0) {
    for (std::size_t i = 1, j = 0; i < n; ++i) {  // bit reversal
      std::size_t bit = n >> 1;
      for (; j & bit; bit >>= 1) j ^= bit;
      j ^= bit;
      if (i < j) std::swap(a[i], a[j]);
    }
    for (std::size_t len = 2; len <= n; len <<= 1) {
      const cd wl = std::polar(1.0, -2.0 * kPi / static_cast<double>(len));
      for (std::size_t i = 0; i < n; i += len) {
        cd w = 1;
        for (std::size_t k = 0; k < len / 2; ++k, w *= wl) {
          const cd u = a[i + k], v = a[i + k + len / 2] * w;
          a[i + k] = u + v;
          a[i + k + len / 2] = u - v;
        }
      }
    }
    return a;
  }
  std::vector<cd> out(n);
  for (std::size_t k = 0; k < n; ++k)
    for (std::size_t i = 0; i < n; ++i) out[k] += x[i] * std::polar(1.0, -2.0 * kPi * static_cast<double>(k * i % n) / n);
  return out;
}

// The wind torque of the scenario's plant on [from_s, to_s) on the wind's grid, per axis,
// de-meaned, and its means.
struct WindRecord {
  std::array<std::vector<double>, 2> x;
  Vec2 mean = Vec2::Zero();
};
WindRecord wind_record(const config::Scenario& s, const config::Environment& env, double from_s,
                                               double to_s) {
  if (!s.plant.wind.enabled()) throw ConfigError("plant.wind: the rejection analysis needs a scenario with wind");
  plant::MountPlant p(env.telescope.params, s.plant, model::AxisState{});
  WindRecord w;
  const auto n = static_cast<std::size_t>(std::llround((to_s - from_s) / kWindGrid_s));
  for (std::size_t k = 0; k < n; ++k) {
    const Vec2 tau = p.wind(from_s + static_cast<double>(k) * kWindGrid_s);
    for (int i = 0; i < 2; ++i) w.x[i].push_back(tau[i]);
  }
  for (int i = 0; i < 2; ++i) {
    for (double x : w.x[i]) w.mean[i] += x / static_cast<double>(n);
    for (double& x : w.x[i]) x -= w.mean[i];
  }
  return w;
}

std::function<std::unique_ptr<control::Controller>()> maker(const std::string& law, const Json& gains,
                                                            const model::TelescopeParams& p) {
  return [law, gains, p] {
    auto c = control::make_controller(law, model::MountModel(p));
    if (gains.contains(law)) c->configure(gains.at(law));
    return c;
  };
}

// The mean square of the linear response of G to the record: its mean through G(0) (taken at
// 1e-9 rad/s: an integral's C(z) has a pole at z = 1), then the sum over the one-sided bins
// k = 1 .. N/2 of 2 |X_k|^2 / N^2 |G(w_k)|^2 (Parseval). With a structural mode G(0) = 1/k: the
// integral takes the mean up at the motor side, and the spring stays twisted by it.
double response_mean_square(const std::vector<cd>& X, double mean, double dt, const std::function<cd(double)>& G) {
  const std::size_t n = X.size();
  double var = mean * mean * std::norm(G(1e-9));
  for (std::size_t k = 1; k <= n / 2; ++k) {
    const double w = 2.0 * kPi * static_cast<double>(k) / (static_cast<double>(n) * dt);
    const double c = (k == n / 2 ? 1.0 : 2.0) * std::norm(X[k]) / (static_cast<double>(n) * n);
    var += c * std::norm(G(w));
  }
  return var;
}

// K_P and K_I of a linearisation: the position impulse response's constant tail c is the
// integral (K_I = -c / h), the rest sums to -K_P (the derivative's pair cancels in the sum); an
// integral of the measured velocity (nbc-stsm-d's w integrates s = e' + k e) is a position gain,
// -c_v / h.
std::pair<double, double> pi_gains(const control::LawResponse& lr) {
  const double tail = lr.to_q.back();
  double kp = -lr.to_v.back() / lr.h;
  for (double g : lr.to_q) kp -= g - tail;
  return {kp, -tail / lr.h};
}

double breakaway_error(double kp, double ki, double drop_nm, double rate) {
  if (drop_nm <= 0) return 0;
  rate = std::max(std::abs(rate), 1e-12);
  if (ki <= 0) return kp > 0 ? drop_nm / kp : std::numeric_limits<double>::infinity();
  return (-kp + std::sqrt(kp * kp + 2.0 * ki * drop_nm / rate)) * rate / ki;
}

struct Design {
  Json gains;
  double altitude_rad;
};

Design design(config::Scenario s, const config::Environment& env, std::optional<double> bandwidth_hz) {
  if (bandwidth_hz) s.bandwidth_hz = Eigen::Vector2d::Constant(*bandwidth_hz);
  return {config::controllers_for(s, env).gains, s.design_altitude_deg * kPi / 180.0};
}

}  // namespace

control::AxisLoop axis_loop(const config::Scenario& s, const config::Environment& env, int i, double q2, int delay) {
  const model::MountModel m(env.telescope.params);
  const plant::MountPlant p(env.telescope.params, s.plant, model::AxisState{});
  control::AxisLoop a;
  a.h = s.step_s;
  a.inertia = m.D(Vec2(0, q2))(i, i);
  a.gravity_gradient = control::gravity_gradient(m, q2)[i];
  a.motor_inertia = p.motor_inertia()[i];
  a.stiffness = p.structure_stiffness()[i];
  a.damping = p.structure_damping()[i];
  a.drive_hz = s.plant.drive.bandwidth_hz[i];
  a.delay_steps = delay;
  a.velocity_from_encoder = s.plant.velocity.from_encoder;
  a.velocity_filter_hz = s.plant.velocity.filter_hz[i];
  return a;
}

namespace {
/// With the scenario's load-twist compensation (a mode on the axis), the loop it closes: the law's
/// response to its reference, linearised into `rr` (control::LoadTwistLinear); none otherwise.
control::LoadTwistLinear twist_loop(const config::Scenario& s, const config::Environment& env, const std::string& law,
                                    const Json& gains, int i, const model::AxisState& x0, const control::AxisLoop& a,
                                    control::LawResponse& rr) {
  if (!s.load_twist || a.stiffness <= 0) return {};
  rr = control::linearise(maker(law, gains, env.telescope.params), i, x0, s.step_s, 400, 1e-9, true);
  return {&rr, a.stiffness, s.load_twist->filter_hz[i]};
}
}  // namespace

double predicted_wind_on_sky_arcsec(const config::Scenario& s, const config::Environment& env, const std::string& law,
                                    double from_s, double to_s) {
  const auto w = wind_record(s, env, from_s, to_s);
  const Design d = design(s, env, std::nullopt);
  const double alt = d.altitude_rad;
  model::AxisState x0;
  x0.q = {1.0, alt};
  double var = 0;
  for (int i = 0; i < 2; ++i) {
    const auto lr = control::linearise(maker(law, d.gains, env.telescope.params), i, x0, s.step_s);
    const auto a = axis_loop(s, env, i, alt, s.plant.delay_steps);
    control::LawResponse rr;
    const control::LoadTwistLinear twist = twist_loop(s, env, law, d.gains, i, x0, a, rr);
    const double v = response_mean_square(dft(w.x[i]), w.mean[i], kWindGrid_s,
                                          [&](double om) { return control::disturbance_response(lr, a, om, false, twist); });
    var += (i == 0 ? std::pow(std::cos(alt), 2) : 1.0) * v;
  }
  return std::sqrt(var) * kArcsec;
}

Rejection analyse_rejection(const config::Scenario& s, const config::Environment& env, const std::vector<std::string>& laws,
                            double record_s) {
  Rejection r;
  r.scenario = s.name;
  r.record_s = record_s;
  const auto w = wind_record(s, env, 0.0, record_s);
  const std::array<std::vector<cd>, 2> X{dft(w.x[0]), dft(w.x[1])};
  const std::size_t n = w.x[0].size();
  r.wind_mean_nm = w.mean;
  const double df = 1.0 / (static_cast<double>(n) * kWindGrid_s);
  for (int i = 0; i < 2; ++i) {
    double v = 0;
    for (double x : w.x[i]) v += x * x / static_cast<double>(n);
    r.wind_sd_nm[i] = std::sqrt(v);
  }
  const Design d = design(s, env, std::nullopt);
  const double alt = d.altitude_rad;
  r.altitude_deg = alt * 180.0 / kPi;
  {
    const plant::MountPlant p(env.telescope.params, s.plant, model::AxisState{});
    double var = 0;
    for (int i = 0; i < 2; ++i)
      if (p.structure_stiffness()[i] > 0)
        var += (i == 0 ? std::pow(std::cos(alt), 2) : 1.0) *
               (std::pow(r.wind_mean_nm[i], 2) + std::pow(r.wind_sd_nm[i], 2)) / std::pow(p.structure_stiffness()[i], 2);
    r.twist_floor_on_sky_arcsec = std::sqrt(var) * kArcsec;
  }
  {
    const auto ref = config::make_reference(s, env);
    r.track_rate_rad_s = ref.at(s.metrics.steady_from_s).qd;
  }
  const Vec2 drop = s.plant.lugre.enabled() ? Vec2(s.plant.lugre.static_nm - s.plant.lugre.coulomb_nm) : Vec2::Zero();
  model::AxisState x0;
  x0.q = {1.0, alt};
  // The figure's grid: log bins from 1/record_s to 50 Hz, the spectrum averaged over each.
  const int bins = 120;
  std::vector<std::pair<std::size_t, std::size_t>> ranges;
  for (int b = 0; b < bins; ++b) {
    const double lo = std::pow(n / 2.0, static_cast<double>(b) / bins), hi = std::pow(n / 2.0, (b + 1.0) / bins);
    const auto k0 = static_cast<std::size_t>(std::ceil(lo)), k1 = static_cast<std::size_t>(std::ceil(hi));
    if (k1 <= k0) continue;
    ranges.push_back({k0, k1});
    r.f_hz.push_back(std::sqrt(static_cast<double>(k0) * static_cast<double>(k1 - 1)) * df);
    for (int i = 0; i < 2; ++i) {
      double S = 0;
      for (std::size_t k = k0; k < k1; ++k) S += 2.0 * std::norm(X[i][k]) / (static_cast<double>(n) * n * df);
      (i == 0 ? r.wind_asd_q1 : r.wind_asd_q2).push_back(std::sqrt(S / static_cast<double>(k1 - k0)));
    }
  }
  auto wind_var = [&](const control::LawResponse& lr, const control::AxisLoop& a, int i,
                      const control::LoadTwistLinear& twist = {}) {
    return response_mean_square(X[i], w.mean[i], kWindGrid_s,
                                [&](double om) { return control::disturbance_response(lr, a, om, false, twist); });
  };
  r.load_twist_compensation = s.load_twist.has_value();
  for (const auto& law : laws) {
    LawRejection lrj;
    lrj.law = law;
    double var = 0, var_without = 0;
    for (int i = 0; i < 2; ++i) {
      const auto lr = control::linearise(maker(law, d.gains, env.telescope.params), i, x0, s.step_s);
      const auto a = axis_loop(s, env, i, alt, s.plant.delay_steps);
      control::LawResponse rr;
      const control::LoadTwistLinear twist = twist_loop(s, env, law, d.gains, i, x0, a, rr);
      for (double f : r.f_hz)
        (i == 0 ? lrj.gain_q1 : lrj.gain_q2).push_back(std::abs(control::disturbance_response(lr, a, 2 * kPi * f, false, twist)));
      const double v = wind_var(lr, a, i, twist);
      lrj.wind_rms_arcsec[i] = std::sqrt(v) * kArcsec;
      const double weight = i == 0 ? std::pow(std::cos(alt), 2) : 1.0;
      var += weight * v;
      var_without += weight * (r.load_twist_compensation ? wind_var(lr, a, i) : v);
      const auto [kp, ki] = pi_gains(lr);
      lrj.kp[i] = kp;
      lrj.ki[i] = ki;
      lrj.stick_slip_arcsec[i] = breakaway_error(kp, ki, drop[i], r.track_rate_rad_s[i]) * kArcsec;
    }
    lrj.wind_rms_on_sky_arcsec = std::sqrt(var) * kArcsec;
    lrj.wind_rms_on_sky_without_compensation_arcsec = std::sqrt(var_without) * kArcsec;
    r.laws.push_back(std::move(lrj));
  }
  for (double f : {1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0, 96.0, 128.0, 192.0, 256.0}) {
    BandwidthPoint bp;
    bp.bandwidth_hz = f;
    const Design df_design = design(s, env, f);
    double var = 0, var_ideal = 0;
    for (int i = 0; i < 2; ++i) {
      const auto lr = control::linearise(maker("idc-i", df_design.gains, env.telescope.params), i, x0, s.step_s);
      const auto a = axis_loop(s, env, i, alt, s.plant.delay_steps);
      control::AxisLoop ideal;
      ideal.h = s.step_s;
      ideal.inertia = a.inertia;
      ideal.gravity_gradient = a.gravity_gradient;
      const double weight = i == 0 ? std::pow(std::cos(alt), 2) : 1.0;
      control::LawResponse rr;
      var += weight * wind_var(lr, a, i, twist_loop(s, env, "idc-i", df_design.gains, i, x0, a, rr));
      var_ideal += weight * wind_var(lr, ideal, i);
      if (i == 1) {
        auto a3 = a;
        a3.delay_steps = 3;
        const auto m = control::margins([&](double om) { return control::loop_response(lr, a3, om); }, s.step_s);
        bp.gain_margin_db = std::isfinite(m.gain_margin_db) ? m.gain_margin_db : 99.0;
        bp.phase_margin_deg = std::isfinite(m.phase_margin_deg) ? m.phase_margin_deg : 180.0;
        const auto [kp, ki] = pi_gains(lr);
        bp.stick_slip_alt_arcsec = breakaway_error(kp, ki, drop[1], r.track_rate_rad_s[1]) * kArcsec;
      }
    }
    bp.wind_on_sky_arcsec = std::sqrt(var) * kArcsec;
    bp.wind_on_sky_ideal_arcsec = std::sqrt(var_ideal) * kArcsec;
    r.sweep.push_back(bp);
  }
  return r;
}

Json to_json(const Rejection& r) {
  Json j{{"scenario", r.scenario},
         {"design_altitude_deg", r.altitude_deg},
         {"wind_record_s", r.record_s},
         {"wind_gust_sd_nm", {r.wind_sd_nm[0], r.wind_sd_nm[1]}},
         {"wind_mean_nm", {r.wind_mean_nm[0], r.wind_mean_nm[1]}},
         {"track_rate_rad_s", {r.track_rate_rad_s[0], r.track_rate_rad_s[1]}},
         {"target_on_sky_arcsec", r.target_arcsec},
         {"structural_twist_floor_on_sky_arcsec", r.twist_floor_on_sky_arcsec},
         {"load_twist_compensation", r.load_twist_compensation}};
  Json laws = Json::object();
  for (const auto& l : r.laws)
    laws[l.law] = {{"wind_rms_arcsec", {l.wind_rms_arcsec[0], l.wind_rms_arcsec[1]}},
                   {"wind_rms_on_sky_arcsec", l.wind_rms_on_sky_arcsec},
                   {"wind_rms_on_sky_without_compensation_arcsec", l.wind_rms_on_sky_without_compensation_arcsec},
                   {"stick_slip_breakaway_arcsec", {l.stick_slip_arcsec[0], l.stick_slip_arcsec[1]}},
                   {"kp_nm_per_rad", {l.kp[0], l.kp[1]}},
                   {"ki_nm_per_rad_s", {l.ki[0], l.ki[1]}}};
  j["laws"] = laws;
  Json sweep = Json::array();
  for (const auto& b : r.sweep)
    sweep.push_back({{"bandwidth_hz", b.bandwidth_hz},
                     {"altitude_gain_margin_db_3ms", b.gain_margin_db},
                     {"altitude_phase_margin_deg_3ms", b.phase_margin_deg},
                     {"wind_on_sky_arcsec", b.wind_on_sky_arcsec},
                     {"wind_on_sky_ideal_loop_arcsec", b.wind_on_sky_ideal_arcsec},
                     {"stick_slip_breakaway_altitude_arcsec", b.stick_slip_alt_arcsec}});
  j["bandwidth_sweep_idc_i"] = sweep;
  return j;
}

void write_rejection(const Rejection& r, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream f(dir / name);
    f << text;
    if (!f) throw ConfigError("cannot write " + (dir / name).string());
  };
  write("rejection.json", to_json(r).dump(2) + "\n");
  std::ostringstream dat;
  dat << "# f_hz wind_asd_q1 wind_asd_q2 (N m/sqrt(Hz)), then per law |G| q1 q2 (rad/(N m)) and the error's ASD q1 q2 (arcsec/sqrt(Hz))\n# f";
  for (const auto& l : r.laws) dat << " " << l.law << "_G1 " << l.law << "_G2 " << l.law << "_E1 " << l.law << "_E2";
  dat << "\n";
  for (std::size_t k = 0; k < r.f_hz.size(); ++k) {
    dat << r.f_hz[k] << " " << r.wind_asd_q1[k] << " " << r.wind_asd_q2[k];
    for (const auto& l : r.laws)
      dat << " " << l.gain_q1[k] << " " << l.gain_q2[k] << " " << l.gain_q1[k] * r.wind_asd_q1[k] * kArcsec << " "
          << l.gain_q2[k] * r.wind_asd_q2[k] * kArcsec;
    dat << "\n";
  }
  write("rejection.dat", dat.str());
  std::ostringstream bw;
  bw << "# bandwidth_hz gm_db_3ms pm_deg_3ms wind_on_sky wind_on_sky_ideal stick_slip_alt (arcsec) target twist_floor\n";
  for (const auto& b : r.sweep)
    bw << b.bandwidth_hz << " " << b.gain_margin_db << " " << b.phase_margin_deg << " " << b.wind_on_sky_arcsec << " "
       << b.wind_on_sky_ideal_arcsec << " " << b.stick_slip_alt_arcsec << " " << r.target_arcsec << " "
       << r.twist_floor_on_sky_arcsec << "\n";
  write("bandwidth.dat", bw.str());
  std::ostringstream gp;
  gp << "# gnuplot rejection.gp (in this directory); written by lmt-rejection\n"
     << "set terminal svg size 1000,640 dynamic\nset logscale xy\nset format y '10^{%L}'\nset grid\n"
     << "set xlabel 'frequency (Hz)'\nset key bottom left\n"
     << "set output 'rejection.svg'\nset title \"" << r.scenario
     << " altitude: the wind torque (N m/sqrt(Hz), dashed) and each law's tube error (arcsec/sqrt(Hz)), gusts only\"\n"
     << "set ylabel 'ASD'\nplot 'rejection.dat' using 1:3 with lines lw 2 dt 2 title 'wind torque, altitude'";
  for (std::size_t k = 0; k < r.laws.size(); ++k)
    gp << ", 'rejection.dat' using 1:" << 4 + 4 * k + 3 << " with lines lw 2 title '" << r.laws[k].law << " error'";
  gp << "\nset output 'bandwidth.svg'\nset title \"" << r.scenario
     << ": the integral laws' design swept over bandwidth (linear predictions)\"\n"
     << "set xlabel 'position-loop bandwidth (Hz)'\nset ylabel 'arcsec'\nset y2label 'margin (dB, deg)'\n"
     << "set y2range [0.1:200]\nset logscale y2\nset y2tics\nset key outside bottom center horizontal maxrows 4\n"
     << "plot 'bandwidth.dat' using 1:4 with linespoints lw 2 title 'wind, realistic loop (3 ms: stable while margins > 0)', "
     << "'bandwidth.dat' using 1:5 with linespoints lw 2 title 'wind, rigid loop, no latency, ideal sensors', "
     << "'bandwidth.dat' using 1:6 with linespoints lw 2 title 'stick-slip breakaway error (lower bound)', "
     << "'bandwidth.dat' using 1:7 with lines lw 2 dt 2 title 'target 0.1\"', "
     << "'bandwidth.dat' using 1:8 with lines lw 2 dt 4 title 'the mode twisted by the wind, rms(d)/k (any law)', "
     << "'bandwidth.dat' using 1:($1 <= 6 ? $2 : 1/0) axes x1y2 with linespoints dt 3 title 'gain margin at 3 ms (dB; beyond 6 Hz the loop is unstable)', "
     << "'bandwidth.dat' using 1:($1 <= 6 ? $3 : 1/0) axes x1y2 with linespoints dt 3 title 'phase margin at 3 ms (deg)'\n";
  write("rejection.gp", gp.str());
  draw_with_gnuplot(dir, "rejection.gp");
}

}  // namespace lmt::study

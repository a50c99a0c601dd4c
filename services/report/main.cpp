// lmt-report: reads one telemetry record (lmt-telemetry's of a distributed run, or lmt-sim --db's
// of a batch run) and writes into --out:
//   metrics.json  the Table 2 metrics, computed over every step by lmt-sim's own code
//                 (sim::analyse -> TrackingMetrics -> summary_json): the entry lmt-sim's
//                 summary.json has for the law;
//   fig*.png/svg  the paper's figures drawn by gnuplot: the star's path in the sky (Fig. 6), q
//                 against the reference (Figs. 7-8), tracking errors (9-10), torques (11-12),
//                 the disturbance window (13-14), the mirror's rate and focal error; law
//                 switches are marked on every time plot;
//   report.md     the figures and the metrics beside the paper's Table 2, and every track of the
//                 record (time to acquire, on-target fraction, on-sky error);
//   tracks.json   that table of every track;
//   tracks/ID/    without --track: the same report of each other track (the night's);
//   data/         the decimated series the figures are drawn from, the gnuplot script and its log.
// Long runs are decimated for plotting only (an envelope of at most --max-points points per
// curve); the metrics see every step.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iterator>
#include <numbers>
#include <span>
#include <sstream>

#include "sim/record.hpp"
#include "util/cli.hpp"
#include "util/gnuplot.hpp"
#include "util/log.hpp"

using namespace lmt;
namespace fs = std::filesystem;

namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;
constexpr double kArcsec = kDeg * 3600.0;
constexpr double kStartWindow_s = 20.0;  // the transient: every law settles within 4 s

// ---- decimation for plotting -------------------------------------------------------------------

/// Writes a series for gnuplot with at most about `points` rows. Envelope: each bucket of
/// consecutive samples becomes two rows, the minimum and the maximum of every column (peaks and
/// the error's band survive decimation), or one row when buckets hold one sample. Sample: the
/// first sample of each bucket (for a path, where the columns' extremes do not pair up). Samples
/// with t outside [t_from, t_to] are not written.
class Decimator {
 public:
  enum class Mode { Envelope, Sample };
  Decimator(const fs::path& file, const std::vector<std::string>& columns, double t_from, double t_to, double dt,
            long points, Mode mode = Mode::Envelope)
      : mode_(mode), t_from_(t_from), t_to_(t_to), min_(columns.size()), max_(columns.size()) {
    const double n = std::max(1.0, (t_to - t_from) / dt + 1.0);
    const double rows_per_bucket = mode == Mode::Envelope ? 2.0 : 1.0;
    bucket_ =
        std::max(1L, static_cast<long>(std::ceil(n / std::max(1.0, static_cast<double>(points) / rows_per_bucket))));
    out_ = std::fopen(file.c_str(), "w");
    if (!out_) throw ConfigError("--out: cannot write " + file.string());
    std::fprintf(out_, "# t_s");
    for (const auto& c : columns) std::fprintf(out_, " %s", c.c_str());
    std::fprintf(out_, "\n");
  }
  ~Decimator() {
    if (out_) std::fclose(out_);
  }
  Decimator(const Decimator&) = delete;
  Decimator& operator=(const Decimator&) = delete;

  void add(double t, std::span<const double> v) {
    if (t < t_from_ || t > t_to_) return;
    if (n_ == 0) {
      t_first_ = t;
      std::copy(v.begin(), v.end(), min_.begin());
      std::copy(v.begin(), v.end(), max_.begin());
    } else if (mode_ == Mode::Envelope) {
      for (std::size_t i = 0; i < v.size(); ++i) {
        min_[i] = std::min(min_[i], v[i]);
        max_[i] = std::max(max_[i], v[i]);
      }
    }
    t_last_ = t;
    if (++n_ == bucket_) flush();
  }
  /// Writes the last bucket and closes the file; throws when the disk refused a row.
  void finish(const fs::path& file) {
    flush();
    const bool failed = std::ferror(out_) != 0;
    if (std::fclose(out_) != 0 || failed) {
      out_ = nullptr;
      throw std::runtime_error("error writing " + file.string() + " (disk full?)");
    }
    out_ = nullptr;
  }
  long rows() const { return rows_; }

 private:
  void row(double t, const std::vector<double>& v) {
    std::fprintf(out_, "%.10g", t);
    for (double x : v) std::fprintf(out_, " %.9g", x);
    std::fprintf(out_, "\n");
    ++rows_;
  }
  void flush() {
    if (n_ == 0) return;
    row(t_first_, min_);  // in Sample mode: the bucket's first sample
    if (n_ > 1 && mode_ == Mode::Envelope) row(t_last_, max_);
    n_ = 0;
  }

  std::FILE* out_ = nullptr;
  Mode mode_;
  double t_from_, t_to_;
  long bucket_ = 1, n_ = 0, rows_ = 0;
  double t_first_ = 0, t_last_ = 0;
  std::vector<double> min_, max_;
};

// ---- gnuplot -----------------------------------------------------------------------------------

std::string num(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", x);
  return b;
}

/// What every time plot marks: the law switches (dashed vertical lines, labelled with the new
/// law), the Events (dotted lines labelled with their code: red an error, orange-brown a warning,
/// grey information; at most kMaxEventMarks) and the disturbance (a shaded band), inside [x0, x1],
/// each at its true instant on the track's time axis.
struct Markers {
  static constexpr std::size_t kMaxEventMarks = 30;
  std::vector<std::pair<double, std::string>> switches;  // t_s, new law
  struct EventMark {
    double t_s;
    std::string code;
    int severity;
  };
  std::vector<EventMark> events;
  std::optional<std::pair<double, double>> disturbance;
  double t0_unix_s = 0;  ///< the track's start, s since the Unix epoch: the bottom axis in UTC (0: none: seconds)

  std::string commands(double x0, double x1) const {
    std::ostringstream g;
    std::size_t marked = 0;
    for (const auto& e : events) {
      if (e.t_s < x0 || e.t_s > x1 || ++marked > kMaxEventMarks) continue;
      const char* colour = e.severity >= 2 ? "red" : e.severity == 1 ? "brown" : "gray50";
      g << "set arrow from " << num(e.t_s) << ", graph 0 to " << num(e.t_s) << ", graph 1 nohead dashtype 3 linecolor rgb '"
        << colour << "' back\n";
      g << "set label " << gp_quote(e.code) << " at " << num(e.t_s) << ", graph 0.04 rotate by 90 left offset character "
        << "-0.3, 0 font ',7' textcolor rgb '" << colour << "' front\n";
    }
    for (const auto& [t, law] : switches) {
      if (t < x0 || t > x1) continue;
      g << "set arrow from " << num(t) << ", graph 0 to " << num(t)
        << ", graph 1 nohead dashtype 2 linewidth 1.5 linecolor rgb 'dark-orange' front\n";
      g << "set label " << gp_quote(law) << " at " << num(t)
        << ", graph 0.96 left offset character 0.4, 0 textcolor rgb 'dark-orange' front\n";
    }
    if (disturbance && disturbance->second >= x0 && disturbance->first <= x1)
      g << "set object rectangle from " << num(std::max(x0, disturbance->first)) << ", graph 0 to "
        << num(std::min(x1, disturbance->second))
        << ", graph 1 fillcolor rgb '#fde0dc' fillstyle solid noborder behind\n";
    return g.str();
  }
  std::string clear() const { return "unset arrow\nunset label\nunset object\n"; }
};

struct Figure {
  std::string name;     ///< file stem in --out
  std::string caption;  ///< for report.md
  std::string body;     ///< gnuplot commands after the terminal and output are set
};

/// fig07_q1: numbered as the paper's figures.
std::string fig_name(int n, const std::string& what) {
  char b[16];
  std::snprintf(b, sizeof b, "fig%02d_", n);
  std::string name(b);
  name.append(what);
  return name;
}

/// The bottom axis in UTC: tics at round UTC instants (1 s to 2 h apart, at most 8 over the
/// span), placed at their seconds on the track's time axis, which the data and the marks use;
/// the seconds from the track's start on the top axis.
std::string utc_axis(double t0_unix_s, double x0, double x1) {
  static constexpr double kSteps[] = {1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 900, 1800, 3600, 7200};
  double step = kSteps[std::size(kSteps) - 1];
  for (const double s : kSteps)
    if ((x1 - x0) / s <= 8) {
      step = s;
      break;
    }
  std::ostringstream tics;
  bool first = true;
  for (double u = std::ceil((t0_unix_s + x0) / step) * step; u <= t0_unix_s + x1 + 1e-9; u += step) {
    const std::time_t whole = static_cast<std::time_t>(std::floor(u));
    std::tm tm{};
    gmtime_r(&whole, &tm);
    char label[16];
    std::strftime(label, sizeof label, step >= 60 ? "%H:%M" : "%H:%M:%S", &tm);
    tics << (first ? "" : ", ") << "'" << label << "' " << num(u - t0_unix_s);
    first = false;
  }
  std::ostringstream g;
  // No round instant inside a span under a second: gnuplot's own tics (an empty list is an error).
  g << (first ? std::string("set xtics autofreq nomirror") : "set xtics (" + tics.str() + ") nomirror")
    << "\nset xlabel 'UTC'\n";
  g << "set x2range [" << num(x0) << ":" << num(x1) << "]\nset x2tics\nset x2label 't (s from the track''s start)'\n";
  return g.str();
}

/// One time panel: `plots` are gnuplot plot clauses over a data file.
std::string time_panel(const Markers& m, double x0, double x1, const std::string& title, const std::string& ylabel,
                       const std::string& plots, bool log_y = false) {
  std::ostringstream g;
  g << m.clear() << m.commands(x0, x1);
  g << "set title " << gp_quote(title) << "\n";
  g << "set ylabel " << gp_quote(ylabel) << "\n";
  const double hi = x1 > x0 ? x1 : x0 + 1;
  g << "set xrange [" << num(x0) << ":" << num(hi) << "]\n";
  if (m.t0_unix_s > 0)
    g << utc_axis(m.t0_unix_s, x0, hi);
  else
    g << "set xtics mirror autofreq\nunset x2tics\nunset x2label\nset xlabel 't (s from the track''s start)'\n";
  g << (log_y ? "set logscale y\nset format y '%.0e'\n" : "unset logscale y\nset format y '%g'\n");
  g << "plot " << plots << "\n";
  return g.str();
}

// ---- report.md ---------------------------------------------------------------------------------

/// A metric for a table: "—" for null or a non-finite number (not settled, no steady part, ...).
std::string fmt_opt(const Json& v, int digits = 4) {
  if (v.is_number()) return std::isfinite(v.get<double>()) ? format_number(v.get<double>(), digits) : "—";
  return v.is_null() ? "—" : v.dump();
}

std::string utc(TimeNs t) { return format_utc_iso8601(t, 3); }

}  // namespace

/// The report of the record's selected track into `out` (metrics.json, tracks.json, the figures,
/// report.md, data/). `links`: report.md's track table links each other track to its own report
/// in tracks/ID/ (the night's report, written by main). Throws ConfigError when there is nothing
/// to measure, std::exception on a write error.
void write_report(const sim::Record& r, const fs::path& db, const fs::path& out, long max_points, bool links) {
  const fs::path data = out / "data";
  fs::create_directories(data);
  const sim::RecordedTrack& track = r.track();
  if (r.complete() == false)
    spdlog::warn("{}: the run did not complete (_meta complete = false): the report covers what was recorded",
                 db.string());
  spdlog::info("record {}: mount '{}', track {} of '{}' from {} ({} samples), step {} s, scenario: {}", db.string(),
               r.mount_id(), track.id, track.target, utc(track.t0_ns), track.reference.samples().size(), r.step_s(),
               r.scenario_source());

  // The span of the plots: the states' instants on the track's time axis, inside the track.
  const auto [first_ns, last_ns] = r.state_span();
  const double t_lo = std::max(r.track_time(first_ns), track.reference.samples().front().t_s);
  const double t_hi = std::min(r.track_time(last_ns), track.reference.samples().back().t_s);
  const double h = r.step_s();
  const config::Scenario& sc = r.scenario();
  Markers markers;
  for (const auto& sw : r.switches()) markers.switches.push_back({r.track_time(sw.t_ns), sw.to});
  for (const auto& e : r.events())
    if (e.t_ns > 0) markers.events.push_back({r.track_time(e.t_ns), e.code, e.severity});
  markers.t0_unix_s = static_cast<double>(track.t0_ns) * 1e-9;
  if (sc.metrics.disturbance_on_s)
    markers.disturbance = {{*sc.metrics.disturbance_on_s, *sc.metrics.disturbance_off_s}};

  // Columns 2-11 of run.dat, start.dat and disturbance.dat (column 1 is t).
  const std::vector<std::string> step_columns = {"ref1_deg",  "ref2_deg",  "q1_deg",        "q2_deg",
                                                 "e1_arcsec", "e2_arcsec", "abs_e1_arcsec", "abs_e2_arcsec",
                                                 "tau1_nm",   "tau2_nm"};
  Decimator run_series(data / "run.dat", step_columns, t_lo, t_hi, h, max_points);
  Decimator sky_series(data / "sky.dat", {"ref1_deg", "ref2_deg", "q1_deg", "q2_deg"}, t_lo, t_hi, h, max_points,
                       Decimator::Mode::Sample);
  // The first seconds of tracking: from the first step measured (after a planned join onto the
  // track, the track's own start is not tracking yet).
  std::optional<Decimator> start_series;
  std::optional<std::pair<double, double>> dwin;
  std::unique_ptr<Decimator> dist_series;
  if (markers.disturbance && markers.disturbance->first < t_hi && markers.disturbance->second > t_lo) {
    const auto [on, off] = *markers.disturbance;
    dwin = {{std::max(t_lo, on - 0.3 * (off - on)), std::min(t_hi, off + (off - on))}};
    dist_series =
        std::make_unique<Decimator>(data / "disturbance.dat", step_columns, dwin->first, dwin->second, h, max_points);
  }
  std::optional<double> first_t, last_t;
  bool error_seen[2] = {false, false};  // a log scale needs one |e| > 0 (gnuplot fails on none)
  const auto analysis = sim::analyse(r, [&](const sim::RecordedStep& s) {
    const Eigen::Vector2d e = s.reference.q - s.measured.q;
    const double v[] = {s.reference.q[0] * kDeg,  s.reference.q[1] * kDeg,  s.measured.q[0] * kDeg,
                        s.measured.q[1] * kDeg,   e[0] * kArcsec,           e[1] * kArcsec,
                        std::abs(e[0]) * kArcsec, std::abs(e[1]) * kArcsec, s.tau_applied[0],
                        s.tau_applied[1]};
    run_series.add(s.t_s, v);
    sky_series.add(s.t_s, std::span(v, 4));
    if (!start_series)
      start_series.emplace(data / "start.dat", step_columns, s.t_s, std::min(t_hi, s.t_s + kStartWindow_s), h,
                           max_points);
    start_series->add(s.t_s, v);
    if (dist_series) dist_series->add(s.t_s, v);
    error_seen[0] = error_seen[0] || e[0] != 0;
    error_seen[1] = error_seen[1] || e[1] != 0;
    if (!first_t) first_t = s.t_s;
    last_t = s.t_s;
  });
  run_series.finish(data / "run.dat");
  sky_series.finish(data / "sky.dat");
  if (start_series) start_series->finish(data / "start.dat");
  if (dist_series) {
    dist_series->finish(data / "disturbance.dat");
    if (dist_series->rows() == 0) dwin.reset();  // no step in the window: no figure (gnuplot cannot draw nothing)
  }
  const auto& scan = analysis.scan;
  if (scan.counted == 0)
    throw ConfigError(db.string() + ": no step of mount '" + r.mount_id() + "' lies inside track " +
                      std::to_string(track.id) + " while the controller reports TRACKING: nothing to measure");
  const sim::RunResult& res = analysis.result;
  spdlog::info("{} steps measured ({} states; {} outside the track, {} without the next state)", scan.counted,
               scan.states, scan.outside_track, scan.without_successor);

  // ---- metrics.json ---------------------------------------------------------------------------
  const Json metrics = sim::metrics_json(r, res);
  {
    std::ofstream f(out / "metrics.json");
    f << metrics.dump(2) << "\n";
    f.close();  // a full disk shows at the flush
    if (!f) throw std::runtime_error("error writing " + (out / "metrics.json").string());
  }

  // ---- mirror series --------------------------------------------------------------------------
  long mirror_state_rows = 0, mirror_status_rows = 0;
  if (r.has_mirror()) {
    Decimator ms(data / "mirror_state.dat", {"omega_rad_s", "voltage_v"}, t_lo, t_hi, h, max_points);
    r.for_each_mirror_state([&](const sim::MirrorStateRow& m) {
      const double v[] = {m.omega_rad_s, m.voltage_applied};
      ms.add(r.track_time(m.t_ns), v);
    });
    ms.finish(data / "mirror_state.dat");
    mirror_state_rows = ms.rows();
    Decimator st(data / "mirror_status.dat",
                 {"omega_ref_rad_s", "omega_target_rad_s", "focal_error_um", "depth_of_focus_um", "focal_length_m",
                  "abs_focal_error_um"},
                 t_lo, t_hi, 0.1, max_points);
    for (const auto& m : r.mirror_statuses()) {
      const double v[] = {m.omega_ref_rad_s,   m.omega_target_rad_s, m.focal_error_um,
                          m.depth_of_focus_um, m.focal_length_m,     std::abs(m.focal_error_um)};
      st.add(r.track_time(m.t_ns), v);
    }
    st.finish(data / "mirror_status.dat");
    mirror_status_rows = st.rows();
  }

  // ---- figures --------------------------------------------------------------------------------
  const double x0 = *first_t, x1 = *last_t, s1 = std::min(x1, x0 + kStartWindow_s);
  const std::string run = gp_quote((data / "run.dat").string()), start = gp_quote((data / "start.dat").string()),
                    sky = gp_quote((data / "sky.dat").string());
  std::vector<Figure> figs;
  {
    std::ostringstream g;
    g << "unset x2tics\nunset x2label\nset xtics mirror autofreq\n"
      << "set title 'The star''s path in the sky: reference and mount (Fig. 6)'\n"
      << "set xlabel 'azimuth axis q1 (deg, unwrapped)'\nset ylabel 'altitude q2 (deg)'\n"
      << "plot " << sky << " using 2:3 with lines linewidth 3 title 'reference', " << sky
      << " using ($1 >= " << num(s1) << " ? $4 : NaN):5 with lines title 'q (mount), t >= " << format_number(s1, 4)
      << " s'\n";
    // The mount's way from rest is in Figs. 7-8; here it would hide the star's path.
    figs.push_back({"fig06_sky",
                    "The star's path in the sky (Fig. 6): azimuth against altitude of the reference, "
                    "and of the mount once on track",
                    g.str()});
  }
  const std::string law = res.controller;
  for (int i = 0; i < 2; ++i) {
    const std::string q = i == 0 ? "q1" : "q2", axis = i == 0 ? "azimuth" : "altitude";
    const int cr = 2 + i, cq = 4 + i, ce = 6 + i, ca = 8 + i, ct = 10 + i;
    auto col = [](int c) { return std::to_string(c); };
    {
      std::ostringstream g;
      g << "set multiplot layout 2,1\n"
        << time_panel(markers, x0, s1, q + " (" + axis + ") and its reference: the first seconds", q + " (deg)",
                      start + " using 1:" + col(cr) + " with lines linewidth 2 title 'reference', " + start +
                          " using 1:" + col(cq) + " with lines title '" + q + "'")
        << time_panel(markers, x0, x1, q + " and its reference: the whole run", q + " (deg)",
                      run + " using 1:" + col(cr) + " with lines linewidth 2 title 'reference', " + run +
                          " using 1:" + col(cq) + " with lines title '" + q + "'")
        << "unset multiplot\n";
      figs.push_back({fig_name(7 + i, q),
                      q + " (" + axis + ") against its reference (Fig. " + std::to_string(7 + i) + ")", g.str()});
    }
    {
      const auto& a = res.axes[static_cast<std::size_t>(i)];
      const double from = a.settling_time_s ? std::max(*a.settling_time_s, sc.metrics.steady_from_s) : INFINITY;
      const bool steady = a.steady_samples > 0 && from < x1;  // else no second panel: nothing to draw
      std::ostringstream g;
      g << "set multiplot layout " << (steady ? 2 : 1) << ",1\n"
        << time_panel(markers, x0, x1, "|error| of " + q + " = |reference - " + q + "|, the whole run (log scale)",
                      "|e| (arcsec)", run + " using 1:" + col(ca) + " with lines title '|e" + q.substr(1) + "|'",
                      error_seen[i]);
      if (steady) {
        g << time_panel(markers, std::min(from, x1), x1,
                        "error of " + q + " over the steady part, t >= " + format_number(from, 4) + " s",
                        "e (arcsec)",
                        run + " using 1:($1 >= " + num(from) + " ? $" + col(ce) + " : NaN) with lines title 'e" +
                            q.substr(1) + "'");
      }
      g << "unset multiplot\n";
      figs.push_back({fig_name(9 + i, "error_" + q),
                      "Tracking error of " + q + " in arcsec (Fig. " + std::to_string(9 + i) + ")", g.str()});
    }
    {
      std::ostringstream g;
      g << "set multiplot layout 2,1\n"
        << time_panel(markers, x0, s1, "torque on " + q + ": the first seconds", "tau (N m)",
                      start + " using 1:" + col(ct) + " with lines title 'tau" + q.substr(1) + " applied'")
        << time_panel(markers, x0, x1, "torque on " + q + ": the whole run", "tau (N m)",
                      run + " using 1:" + col(ct) + " with lines title 'tau" + q.substr(1) + " applied'")
        << "unset multiplot\n";
      figs.push_back({fig_name(11 + i, "torque_" + q),
                      "Torque applied on " + q + " (Fig. " + std::to_string(11 + i) + ")", g.str()});
    }
    if (dwin) {
      const std::string d = gp_quote((data / "disturbance.dat").string());
      const double band = sc.metrics.recovery_band_arcsec;
      std::ostringstream g;
      g << "set multiplot layout 2,1\n"
        << time_panel(markers, dwin->first, dwin->second,
                      "error of " + q +
                          " around the disturbance (shaded: " + format_number(markers.disturbance->first, 4) +
                          " to " + format_number(markers.disturbance->second, 4) + " s)",
                      "e (deg)", d + " using 1:($" + col(ce) + " / 3600) with lines title 'e" + q.substr(1) + "'")
        << time_panel(markers, dwin->first, dwin->second, "|error| of " + q + ", log scale, with the recovery band",
                      "|e| (arcsec)",
                      d + " using 1:" + col(ca) + " with lines title '|e" + q.substr(1) + "|', " + num(band) +
                          " with lines dashtype 3 linecolor rgb 'black' title '" + format_number(band, 3) +
                          "\" band'",
                      true)
        << "unset multiplot\n";
      figs.push_back({fig_name(13 + i, "disturbance_" + q),
                      "The disturbance experiment on " + q + " (Fig. " + std::to_string(13 + i) + ")", g.str()});
    }
  }
  if (mirror_state_rows > 0) {
    const std::string ms = gp_quote((data / "mirror_state.dat").string()),
                      st = gp_quote((data / "mirror_status.dat").string());
    std::ostringstream g;
    const bool status = mirror_status_rows > 0;  // MirrorStatus: the reference and the focus
    const bool focus = std::any_of(r.mirror_statuses().begin(), r.mirror_statuses().end(),
                                   [](const auto& m) { return m.focal_error_um != 0; });  // for the log scale
    g << "set multiplot layout " << (status && focus ? 2 : 1) << ",1\n"
      << time_panel(markers, x0, x1, "liquid mirror: container rate", "rate (rad/s)",
                    ms + " using 1:2 with lines title 'measured (MirrorState)'" +
                        (status ? ", " + st + " using 1:2 with lines linewidth 2 title 'reference', " + st +
                                      " using 1:3 with lines dashtype 2 title 'target'"
                                : std::string()));
    if (status && focus)
      g << time_panel(markers, x0, x1, "liquid mirror: |focal error| of the fluid (MirrorStatus), log scale",
                      "|focal error| (um)",
                      st + " using 1:7 with lines title '|focal error|', " + st +
                          " using 1:5 with lines dashtype 2 linecolor rgb 'black' title 'depth of focus'",
                      true);
    g << "unset multiplot\n";
    figs.push_back({"fig15_mirror",
                    "The liquid mirror: its rate against the reference, and its focal error against "
                    "the depth of focus",
                    g.str()});
  }
  const fs::path script = data / "figures.gp";
  {
    std::ofstream gp(script);
    gp << "# Written by lmt-report for " << db.string() << "; run: gnuplot " << script.string() << "\n";
    for (const auto& f : figs)
      for (const auto& [term, ext] :
           {std::pair<const char*, const char*>{"pngcairo size 1200,900 noenhanced font 'DejaVu Sans,10'", ".png"},
            {"svg size 1200,900 dynamic noenhanced font 'DejaVu Sans,10'", ".svg"}}) {
        gp << "reset\nset terminal " << term << "\nset output " << gp_quote((out / (f.name + ext)).string())
           << "\nset grid\nset key top right\n"
           << f.body << "unset output\n";
      }
    gp.close();
    if (!gp) throw std::runtime_error("error writing " + script.string());
  }
  run_gnuplot(script, data / "gnuplot.log");
  for (const auto& f : figs)
    for (const char* ext : {".png", ".svg"})
      if (!fs::exists(out / (f.name + ext)) || fs::file_size(out / (f.name + ext)) == 0)
        throw std::runtime_error("gnuplot wrote no " + (out / (f.name + ext)).string() + ": see " +
                                 (data / "gnuplot.log").string());

  // ---- report.md ------------------------------------------------------------------------------
  std::ostringstream md;
  md << "# Tracking report: " << sc.name << ", " << law
     << (r.switches().empty() ? "" : " (then " + std::to_string(r.switches().size()) + " law switches)") << "\n\n";
  md << "| record | |\n|---|---|\n";
  md << "| file | `" << db.string() << "` |\n";
  md << "| source | " << r.meta().value("source", std::string("?")) << " |\n";
  md << "| complete | "
     << (r.complete() ? (*r.complete() ? "yes" : "**no: the run stopped early**") : std::string("(not recorded)"))
     << " |\n";
  md << "| mount | " << r.mount_id() << " |\n";
  md << "| track | " << track.id << ": '" << track.target << "' from " << utc(track.t0_ns) << ", "
     << track.reference.samples().size() << " samples" << (track.ended ? ", ended" : "")
     << (track.ignored ? ", " + std::to_string(track.ignored) + " samples ignored after a missing one" : "")
     << " |\n";
  md << "| steps measured | " << scan.counted << " of " << scan.states << " states, h = " << h
     << " s (t = " << format_number(x0, 6) << " to " << format_number(x1, 7) << " s on the track's time axis) |\n";
  md << "| not measured | " << scan.outside_track << " outside the track or not TRACKING, " << scan.without_successor
     << " without the next state |\n";
  md << "| torque | applied over each step (AxisState k+1 `tau_applied`); " << scan.torque_not_commanded
     << " steps differ from their own AxisCommand (" << scan.without_command << " unanswered) |\n";
  md << "| metrics' configuration | " << r.scenario_source() << ": settling band "
     << format_number(sc.metrics.settling_fraction * 100, 3) << " %, steady part t >= max(settling, "
     << format_number(sc.metrics.steady_from_s, 4) << " s) |\n";
  md << "| law | " << law << "; " << r.switches().size() << " switch(es)";
  for (const auto& sw : r.switches()) {
    // At its UTC; on this track's time axis only when it falls inside the track.
    const double ts = r.track_time(sw.t_ns);
    md << "; " << sw.from << " → " << sw.to << " at " << utc(sw.t_ns)
       << (ts >= 0 && ts <= track.reference.samples().back().t_s ? " (t = " + format_number(ts, 6) + " s)"
                                                                   : std::string(" (outside this track)"));
  }
  md << " |\n\n";

  md << "## Table 2\n\nComputed over every step by lmt-sim's metrics code (`metrics.json` is the entry of "
        "lmt-sim's `summary.json` for this law). e = reference − q, both unwrapped.\n\n";
  const auto paper = sim::paper_table2().find(law);
  md << "| | q1 | q2 |\n|---|---|---|\n";
  const Json& ax = metrics["axes"];
  // steady: a figure of the steady part, "—" when the run has none.
  auto line = [&](const std::string& label, const std::string& key, double scale = 1.0, bool steady = false) {
    md << "| " << label;
    for (int i = 0; i < 2; ++i) {
      const Json& v = ax[i == 0 ? "q1" : "q2"][key];
      const bool none = steady && res.axes[static_cast<std::size_t>(i)].steady_samples == 0;
      md << " | " << (none ? std::string("—") : fmt_opt(v.is_number() ? Json(v.get<double>() * scale) : v));
    }
    md << " |\n";
  };
  line("RMS steady error (deg)", "rms_error_deg", 1.0, true);
  line("RMS steady error (arcsec)", "rms_error_arcsec", 1.0, true);
  if (paper != sim::paper_table2().end())
    md << "| paper Table 2, " << law << ", RMS (deg) | " << paper->second[0][0] << " | " << paper->second[1][0]
       << " |\n";
  line("settling time, " + format_number(sc.metrics.settling_fraction * 100, 3) + " % (s)", "settling_time_s");
  if (paper != sim::paper_table2().end())
    md << "| paper Table 2, " << law << ", settling (s) | " << paper->second[0][1] << " | " << paper->second[1][1]
       << " |\n";
  line("RMS from the settling time on (deg)", "rms_error_deg_from_settling");
  line("max \\|error\\| over the steady part (arcsec)", "max_abs_error_deg_steady", 3600.0, true);
  line("max \\|torque\\| (N·m)", "max_abs_torque_nm");
  md << "| on-sky error √((Δaz cos alt)² + Δalt²), RMS / max over the steady part (arcsec) | "
     << fmt_opt(metrics["rms_on_sky_arcsec"]) << " | " << fmt_opt(metrics["max_on_sky_arcsec"]) << " |\n";
  md << "| final error (arcsec) | " << fmt_opt(metrics["final_error_arcsec"][0]) << " | "
     << fmt_opt(metrics["final_error_arcsec"][1]) << " |\n";
  if (metrics["disturbance"].is_object()) {
    const Json& d = metrics["disturbance"];
    md << "| max deviation after the disturbance's onset (deg) | " << fmt_opt(d["q1"]["max_deviation_deg"]) << " | "
       << fmt_opt(d["q2"]["max_deviation_deg"]) << " |\n";
    md << "| back within " << fmt_opt(d["recovery_band_arcsec"]) << "\" under the disturbance, after (s) | "
       << fmt_opt(d["q1"]["settled_under_disturbance_s"]) << " | " << fmt_opt(d["q2"]["settled_under_disturbance_s"])
       << " |\n";
    md << "| recovery after it ends (s) | " << fmt_opt(d["q1"]["recovery_time_s"]) << " | "
       << fmt_opt(d["q2"]["recovery_time_s"]) << " |\n";
  }
  md << "\n— : not settled, never back in the band, or no steady part in the run.";
  if (metrics["wall_time_s"].is_number())
    md << " The run took " << format_number(metrics["wall_time_s"].get<double>(), 4) << " s of wall time.";
  md << "\n\n";
  if (metrics["mirror"].is_object()) {
    const Json& m = metrics["mirror"];
    const bool in_focus = m["spinup_time_s"].is_number();  // the figures after spin-up exist
    auto after = [&](const char* key) { return in_focus ? fmt_opt(m[key]) : std::string("—"); };
    md << "## The liquid mirror\n\nFrom MirrorStatus (the fluid's focal length; its rate, 10 Hz, bounds the "
          "resolution) and MirrorState (voltage).\n\n| | |\n|---|---|\n";
    md << "| spin-up until inside the depth of focus for good (s) | " << fmt_opt(m["spinup_time_s"]) << " |\n";
    md << "| fluid rate error after it, RMS (ppm) | " << after("speed_rms_ppm") << " |\n";
    md << "| focal error after it, RMS / max (µm) | " << after("focal_error_rms_um") << " / "
       << after("focal_error_max_um") << " |\n";
    md << "| depth of focus (± µm) | " << fmt_opt(m["depth_of_focus_um"]) << " |\n";
    md << "| largest \\|voltage\\| (V) | " << fmt_opt(m["max_abs_voltage_v"]) << " |\n\n";
  }
  // Every track of the record, as the night went: when each was on target first, how much of the
  // time after that it stayed there, and its error on the sky (ControllerStatus).
  {
    const auto summaries = r.track_summaries();
    Json tracks = Json::array();
    for (const auto& t : summaries) tracks.push_back(t.to_json());
    std::ofstream f(out / "tracks.json");
    f << Json{{"tracks", tracks}}.dump(2) << "\n";
    f.close();
    if (!f) throw std::runtime_error("error writing " + (out / "tracks.json").string());
    md << "## Tracks\n\nEvery track of the record (tracks.json); the one measured above is marked, each other one "
          "has its own report in tracks/ID/ (without --track). Time to "
          "acquire: from the track's start to the first ControllerStatus on target on it; on target and the error "
          "on the sky, sqrt((e_az cos alt)^2 + e_alt^2): over its statuses after that. `--track ID`, `--track "
          "TARGET` or `--track UTC` measures another.\n\n| | id | target | start (UTC) | duration (s) | time to "
          "acquire (s) | on target | on-sky RMS (\") | on-sky max (\") |\n|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& t : summaries) {
      const bool frac = t.statuses > 0;
      md << "| "
         << (t.id == track.id ? std::string("**measured**")
             : links          ? "[report](tracks/" + std::to_string(t.id) + "/report.md)"
                              : std::string())
         << " | " << t.id << " | " << t.target << " | "
         << utc(t.t0_ns) << " | " << format_number(static_cast<double>(t.end_ns - t.t0_ns) * 1e-9, 4) << " | "
         << (t.acquire_s ? format_number(*t.acquire_s, 4) : std::string("never on target")) << " | "
         << (frac ? fmt::format("{:.1f} %", 100.0 * static_cast<double>(t.on_target) / static_cast<double>(t.statuses))
                  : std::string("-"))
         << " | " << (frac ? format_number(t.on_sky_rms_arcsec, 3) : "-") << " | "
         << (frac ? format_number(t.on_sky_max_arcsec, 3) : "-") << " |\n";
    }
    md << "\n";
  }
  if (const auto events = r.events(); !events.empty()) {
    constexpr std::size_t kMaxEvents = 100;
    static const char* severities[] = {"info", "warning", "error"};
    md << "## Events\n\nWhat the daemons did by themselves (the Event topic), in the order recorded"
       << (events.size() > kMaxEvents ? fmt::format(": the first {} of {}", kMaxEvents, events.size()) : "")
       << ".\n\n| UTC | source | severity | code | what |\n|---|---|---|---|---|\n";
    for (std::size_t i = 0; i < std::min(events.size(), kMaxEvents); ++i) {
      const auto& e = events[i];
      std::string what = e.text;
      for (auto& c : what)
        if (c == '|' || c == '\n') c = ' ';
      md << "| " << (e.t_ns > 0 ? utc(e.t_ns) : "-") << " | " << e.source << " | "
         << (e.severity >= 0 && e.severity <= 2 ? severities[e.severity] : "?") << " | " << e.code << " | " << what
         << " |\n";
    }
    md << "\n";
  }
  md << "## Figures\n\nLaw switches are dashed orange lines, Events dotted lines with their code (red an error, "
        "brown a warning, grey information), the disturbance a shaded band; the time axes are in UTC, with the "
        "seconds from the track's start (" << utc(track.t0_ns) << ") on the top axis. Long runs are "
        "decimated for plotting to an envelope (minimum and maximum of each bucket of steps), at most "
     << max_points << " points per curve; the metrics use every step. SVG versions beside each PNG.\n\n";
  for (const auto& f : figs)
    md << "### " << f.caption << "\n\n![" << f.caption << "](" << f.name << ".png)\n\n[SVG](" << f.name
       << ".svg)\n\n";
  {
    std::ofstream f(out / "report.md");
    f << md.str();
    f.close();
    if (!f) throw std::runtime_error("error writing " + (out / "report.md").string());
  }
  std::printf("lmt-report: %s, %s: %ld steps; q1 RMS %s deg, q2 RMS %s deg; report in %s\n", sc.name.c_str(),
              law.c_str(), scan.counted, fmt_opt(ax["q1"]["rms_error_deg"]).c_str(),
              fmt_opt(ax["q2"]["rms_error_deg"]).c_str(), (out / "report.md").c_str());
}

int main(int argc, char** argv) {
  CommandLine cli("lmt-report",
                  "Metrics (as lmt-sim's summary.json), gnuplot figures and a Markdown report of one telemetry record.",
                  {{"db", "FILE", "the record: lmt-telemetry's, or lmt-sim --db's (required)"},
                   {"out", "DIR", "where metrics.json, report.md, the figures and data/ go (required; created)"},
                   {"scenario", "FILE",
                    "metrics configuration (settling band, steady part, disturbance) from this "
                    "scenario instead of the record's _meta scenario"},
                   {"mount-id", "ID", "the mount to report (default: the only one in the record)"},
                   {"track", "ID|TARGET|UTC",
                    "the track the figures and metrics measure: its track_id, its target (of several, the longest) "
                    "or an ISO-8601 UTC instant inside it (default: the longest track); every track is listed in "
                    "tracks.json and report.md either way"},
                   {"steady-from", "S",
                    "the steady part starts at t >= max(settling time, S) s (default: the "
                    "scenario's metrics.steady_from_s, else 30)"},
                   {"max-points", "N", "points per plotted curve, 1000..1000000 (default 20000)"},
                   {"log-level", "LEVEL", "trace, debug, info, warn, error, critical, off (default info)"}});
  fs::path db, out;
  sim::RecordOptions options;
  long max_points = 20000;
  try {
    if (!cli.parse_flags(argc, argv)) return 0;
    const auto d = cli.str("db");
    if (!d) throw ConfigError("--db FILE is required (a telemetry record)");
    const auto o = cli.str("out");
    if (!o) throw ConfigError("--out DIR is required (where the report goes)");
    db = *d;
    out = *o;
    if (const auto s = cli.str("scenario")) {
      options.scenario = load_json_file(*s);
      options.scenario_context = "--scenario " + *s;
      config::Scenario::from_json(*options.scenario, options.scenario_context);  // its errors name the flag
    }
    if (const auto m = cli.str("mount-id")) options.mount_id = *m;
    if (const auto t = cli.str("track")) {
      if (t->empty()) throw ConfigError("--track: empty; give a track id, a target or a UTC instant");
      if (std::all_of(t->begin(), t->end(), [](char c) { return c >= '0' && c <= '9'; }))
        options.track_id = static_cast<std::uint64_t>(cli.integer("track", 0, INT64_MAX, 0));
      else if (t->size() >= 10 && (*t)[4] == '-' && (*t)[7] == '-')  // a date: an instant, or an error naming it
        options.track_utc = parse_utc_iso8601(*t);
      else
        options.track_target = *t;
    }
    max_points = cli.integer("max-points", 1000, 1'000'000, 20000);
    if (cli.has("steady-from")) options.steady_from_s = cli.number("steady-from", Range::non_negative(), 0.0);
    setup_logging("lmt-report", cli.str("log-level", "info"));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-report: %s\n%s", e.what(), cli.usage().c_str());
    return 2;
  }

  // ---- the record and the output directory: bad input is found before the long pass ----------
  std::unique_ptr<sim::Record> record;
  try {
    record = std::make_unique<sim::Record>(db, options);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-report: --db %s: %s\n", db.c_str(), e.what());
    return 2;
  }
  const fs::path data = out / "data";
  try {
    fs::create_directories(data);
    const fs::path probe = out / ".lmt-report-probe";  // writable now, not after the long pass
    if (!std::ofstream(probe)) throw std::runtime_error("cannot write files in " + out.string());
    fs::remove(probe);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-report: --out %s: %s\n", out.c_str(), e.what());
    return 2;
  }

  try {
    write_report(*record, db, out, max_points, !options.track_id && !options.track_target && !options.track_utc &&
                                                   record->tracks().size() > 1);
    // The night: without --track, every other track gets its own report in tracks/ID/.
    if (!options.track_id && !options.track_target && !options.track_utc)
      for (const auto& t : record->tracks()) {
        if (t.id == record->track().id) continue;
        sim::RecordOptions o = options;
        o.track_id = t.id;
        const fs::path sub = out / "tracks" / std::to_string(t.id);
        try {
          const sim::Record rt(db, o);
          write_report(rt, db, sub, max_points, false);
        } catch (const std::exception& e) {  // e.g. never TRACKING: said in its place, the night goes on
          fs::create_directories(sub);
          std::ofstream(sub / "report.md") << "# Track " << t.id << " '" << t.target << "'\n\nNot measured: " << e.what()
                                           << "\n";
          spdlog::warn("track {} '{}': {}", t.id, t.target, e.what());
        }
      }
  } catch (const ConfigError& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}

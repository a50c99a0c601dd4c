// Steps per second of the batch loop (measure, reference, law, metrics, RK4 with the torque held)
// against a bare RK4 loop of the same model, in the same run. Prints the ratios at the end.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <string>

#include "model/rk4.hpp"
#include "ratio_reporter.hpp"
#include "sim/simulation.hpp"
#include "study/study.hpp"

using namespace lmt;

namespace {

struct Fixture {
  config::Environment env;
  config::Scenario scenario;
  astro::ReferenceTrajectory reference;
  static Fixture& get() {
    static Fixture f = [] {
      Fixture x;
      const auto deploy = default_deploy_dir();
      x.env = config::Environment::load(deploy / "config", deploy);
      x.scenario = config::Scenario::load(deploy / "scenarios" / "regulus-2023-03-01.json");
      x.scenario.duration_s = 600;  // the loop wraps around this window
      x.reference = config::make_reference(x.scenario, x.env);
      return x;
    }();
    return f;
  }
};

// The plant alone: RK4 (ode4) of eq. 38 with a constant torque, the generic integrator over the model.
void BM_BareRk4(benchmark::State& state) {
  const model::MountModel m(Fixture::get().env.telescope.params);
  model::Vec4 x(0.1, 0.9, 1e-4, 1e-5);
  const model::Vec2 u(0.0, m.gravity(x.head<2>())[1]);
  double t = 0;
  for (auto _ : state) {
    x = model::rk4_step([&](double, const model::Vec4& s) { return m.lagrangian_rhs(s, u); }, t, x, 1e-3);
    t += 1e-3;
    benchmark::DoNotOptimize(x);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_BareRk4);

// The plant of plant/ (its RK4 step reuses one sincos per step).
void BM_PlantStep(benchmark::State& state) {
  auto& f = Fixture::get();
  plant::MountPlant p(f.env.telescope.params, f.scenario.plant, {model::Vec2(0.1, 0.9), model::Vec2(1e-4, 1e-5)});
  const model::Vec2 u(0.0, -0.3);
  for (auto _ : state) benchmark::DoNotOptimize(p.step(u));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_PlantStep);

void BM_ClosedLoop(benchmark::State& state, const char* law) {
  auto& f = Fixture::get();
  auto loop = std::make_unique<sim::ClosedLoop>(f.scenario, f.env, f.reference, law);
  const long n = f.scenario.steps();
  for (auto _ : state) {
    if (loop->k() >= n) {
      state.PauseTiming();
      loop = std::make_unique<sim::ClosedLoop>(f.scenario, f.env, f.reference, law);
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(loop->step());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_ClosedLoop, tida_pbc, "tida-pbc");
BENCHMARK_CAPTURE(BM_ClosedLoop, idc, "idc");
BENCHMARK_CAPTURE(BM_ClosedLoop, nbc_stsm, "nbc-stsm");

// One run of the robustness study (deploy/studies/robustness.json, 30 s of its base scenario,
// metrics from 20 s): the closed loop plus the study's per-step collector, under a condition's
// plant. One run per iteration, on one core; items are simulated steps.
void BM_StudyRun(benchmark::State& state, const char* condition, const char* law) {
  static const study::Study s = [] {
    study::Study x = study::Study::load(default_deploy_dir() / "studies" / "robustness.json");
    x.duration_s = 30;
    return x;
  }();
  static const Json scenario_json = load_json_file(s.scenario);
  const auto& f = Fixture::get();
  const auto it = std::find_if(s.conditions.begin(), s.conditions.end(),
                               [&](const study::Condition& c) { return c.name == condition; });
  const study::RunSetup run = study::make_run(s, scenario_json, f.env, *it, 0);
  long steps = 0;
  for (auto _ : state) {
    const study::RunMetrics m = study::run_one(run, f.reference, law, s.steady_from_s);
    benchmark::DoNotOptimize(m.rms_arcsec);
    steps += m.steps;
  }
  state.SetItemsProcessed(steps);
}
BENCHMARK_CAPTURE(BM_StudyRun, nominal_nbc_stsm, "nominal", "nbc-stsm")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_StudyRun, wind10_nbc_stsm, "wind-10", "nbc-stsm")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_StudyRun, all_nbc_stsm, "all", "nbc-stsm")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_StudyRun, all_tida_pbc, "all", "tida-pbc")->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  bench::RatioReporter reporter("BM_BareRk4", [](const auto& rates, const std::string&, double base) {
    std::printf("\nsteps per second relative to the bare RK4 loop (%.3e steps/s):\n", base);
    for (const auto& [name, rate] : rates)
      std::printf("  %-28s %.3e steps/s  ratio %.3f  (14.4 M steps: %.2f s)\n", name.c_str(), rate, rate / base,
                  14.4e6 / rate);
  });
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}

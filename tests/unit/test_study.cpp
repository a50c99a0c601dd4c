// The robustness study (common/study): a zero-amplitude condition equals the nominal one bit for
// bit, the same seed gives the same result (on any number of threads), a mismatch perturbs the
// controllers' model and not the plant, bad study files are rejected naming the field, and a
// reduced run of the shipped study writes the issue's schema.
#include <gtest/gtest.h>

#include <fstream>
#include <unistd.h>

#include "control/bank.hpp"
#include "study/study.hpp"

using namespace lmt;
using namespace lmt::study;

namespace {

const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

Study small_study(std::vector<Json> conditions, double duration = 8) {
  Json j{{"name", "t"}, {"scenario", "regulus-2023-03-01.json"}, {"duration_s", duration}, {"steady_from_s", 5},
         {"laws", {"tida-pbc", "idc", "nbc-stsm"}}, {"conditions", conditions}};
  return Study::from_json(j, "study", default_deploy_dir() / "scenarios");
}

const Json& scenario_json() {
  static const Json j = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  return j;
}

const astro::ReferenceTrajectory& reference(const Study& s) {
  static const astro::ReferenceTrajectory r = [&] {
    return config::make_reference(make_run(s, scenario_json(), env(), s.conditions.front(), 0).scenario, env());
  }();
  return r;
}

void expect_same(const RunMetrics& a, const RunMetrics& b, const std::string& what) {
  EXPECT_EQ(a.rms_arcsec, b.rms_arcsec) << what;
  EXPECT_EQ(a.p99_arcsec, b.p99_arcsec) << what;
  EXPECT_EQ(a.max_arcsec, b.max_arcsec) << what;
  EXPECT_EQ(a.torque_rms_nm, b.torque_rms_nm) << what;
}

Json noisy_condition(const std::string& name) {
  return Json{{"name", name},
              {"_why", "test"},
              {"seeds", 3},
              {"mismatch", 0.1},
              {"plant",
               {{"encoder", {{"counts_per_rev", {16777216, 16777216}}, {"position_noise_rad", {2e-7, 2e-7}}}},
                {"wind", {{"mean_speed_m_s", 8}, {"area_m2", 0.1}, {"lever_arm_m", {0.1, 0.05}}}}}}};
}

}  // namespace

TEST(Study, AZeroAmplitudeConditionEqualsNominalBitForBit) {
  const Study s = small_study(
      {Json{{"name", "nominal"}, {"_why", "reference"}},
       Json{{"name", "zero"},
            {"_why", "every amplitude zero"},
            {"seeds", 2},
            {"mismatch", 0.0},
            {"plant",
             {{"friction", {{"coulomb_nm", {0, 0}}, {"stribeck_nm", {0, 0}}, {"viscous_nms_per_rad", {0, 0}}}},
              {"wind", {{"mean_speed_m_s", 0}, {"area_m2", 0.12}, {"lever_arm_m", {0.1, 0.05}}}},
              {"encoder", {{"counts_per_rev", {0, 0}}, {"position_noise_rad", {0, 0}}, {"velocity_noise_rad_s", {0, 0}}}},
              {"ripple", {{"fraction", {0, 0}}, {"periods_per_rev", {96, 96}}}},
              {"delay_steps", 0}}}}});
  for (const auto& law : s.laws) {
    const RunMetrics nominal = run_one(make_run(s, scenario_json(), env(), s.conditions[0], 0), reference(s), law, 5);
    for (int i = 0; i < 2; ++i) {
      const RunMetrics zero = run_one(make_run(s, scenario_json(), env(), s.conditions[1], i), reference(s), law, 5);
      expect_same(nominal, zero, law);
    }
    EXPECT_GT(nominal.rms_arcsec[0], 0.0) << law;  // a real measurement, not an empty one
  }
}

TEST(Study, TheSameSeedGivesTheSameResultAndAnotherSeedAnother) {
  const Study s = small_study({noisy_condition("noisy")});
  for (const auto& law : s.laws) {
    const RunMetrics a = run_one(make_run(s, scenario_json(), env(), s.conditions[0], 1), reference(s), law, 5);
    const RunMetrics b = run_one(make_run(s, scenario_json(), env(), s.conditions[0], 1), reference(s), law, 5);
    const RunMetrics c = run_one(make_run(s, scenario_json(), env(), s.conditions[0], 2), reference(s), law, 5);
    expect_same(a, b, law);
    EXPECT_NE(a.rms_arcsec, c.rms_arcsec) << law;
  }
  EXPECT_EQ(run_seed(12, "noisy", 1), run_seed(12, "noisy", 1));
  EXPECT_NE(run_seed(12, "noisy", 1), run_seed(12, "noisy", 2));
  EXPECT_NE(run_seed(12, "noisy", 1), run_seed(13, "noisy", 1));
  EXPECT_NE(run_seed(12, "noisy", 1), run_seed(12, "other", 1));
  // The whole study: 1 thread or 2, the same numbers.
  const StudyResult one = run_study(s, env(), 1), two = run_study(s, env(), 2);
  EXPECT_EQ(to_json(s, one)["results"], to_json(s, two)["results"]);
}

TEST(Study, AMismatchPerturbsTheControllersModelAndNotThePlant) {
  const Study s = small_study({Json{{"name", "nominal"}, {"_why", "reference"}},
                               Json{{"name", "mismatch"}, {"_why", "test"}, {"mismatch", 0.2}, {"seeds", 4}}});
  const auto& nominal = env().telescope.params;
  for (int i = 0; i < 4; ++i) {
    const RunSetup run = make_run(s, scenario_json(), env(), s.conditions[1], i);
    const auto& ctrl = run.env.telescope.params;   // what the laws' model is built from
    const auto plant = run.scenario.plant.params_scale.apply(ctrl);  // what the plant integrates
    const auto& k = run.controller_scale;
    for (const double f : {k.m1, k.m2, k.lcm1, k.lcm2, k.I1, k.I2, k.l1, k.B2}) {
      EXPECT_GE(f, 0.8);
      EXPECT_LE(f, 1.2);
      EXPECT_NE(f, 1.0);
    }
    EXPECT_DOUBLE_EQ(ctrl.m2, nominal.m2 * k.m2);
    EXPECT_DOUBLE_EQ(ctrl.lcm2, nominal.lcm2 * k.lcm2);
    EXPECT_DOUBLE_EQ(ctrl.I2[2], nominal.I2[2] * k.I2);
    EXPECT_DOUBLE_EQ(ctrl.l1, nominal.l1 * k.l1);
    // The plant is the nominal mount (to rounding of x k / k).
    EXPECT_NEAR(plant.m1, nominal.m1, 1e-14 * nominal.m1);
    EXPECT_NEAR(plant.lcm2, nominal.lcm2, 1e-14 * std::abs(nominal.lcm2));
    EXPECT_NEAR(plant.I1[1], nominal.I1[1], 1e-14 * nominal.I1[1]);
    EXPECT_NEAR(plant.B2, nominal.B2, 1e-14 * nominal.B2);
    // The laws see another mount: IDC's torque at one state differs from the nominal model's.
    control::ControllersConfig cfg = run.env.controllers;
    cfg.initial = "idc";
    const model::MountModel wrong(ctrl), right(nominal);
    control::ControllerBank a(wrong, cfg, Eigen::Vector2d(1e3, 1e3)), b(right, cfg, Eigen::Vector2d(1e3, 1e3));
    const model::AxisState x{{0.3, 0.9}, {0.01, -0.02}};
    const control::Reference r{{0.31, 0.91}, {0.0, 0.0}, {0.0, 0.0}};
    EXPECT_GT((a.update(0, x, r) - b.update(0, x, r)).norm(), 1e-3);
    const RunMetrics m = run_one(run, reference(s), "tida-pbc", 5);
    const RunMetrics n = run_one(make_run(s, scenario_json(), env(), s.conditions[0], 0), reference(s), "tida-pbc", 5);
    EXPECT_NE(m.rms_arcsec, n.rms_arcsec);
  }
}

TEST(Study, BadStudyFilesAreRejectedNamingTheField) {
  const Json base{{"name", "t"}, {"scenario", "regulus-2023-03-01.json"}, {"laws", {"idc"}},
                  {"conditions", {{{"name", "a"}, {"_why", "x"}}}}};
  const auto dir = default_deploy_dir() / "scenarios";
  struct Case {
    Json patch;
    std::string needle;
  };
  const std::vector<Case> cases{
      {Json{{"laws", {"pid"}}}, "study.laws"},
      {Json{{"conditions", Json::array()}}, "study.conditions"},
      {Json{{"conditions", {{{"name", "a"}}}}}, "study.conditions[0]._why"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}}, {{"name", "a"}, {"_why", "y"}}}}}, "used twice"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}, {"mismatch", 0.7}}}}}, "study.conditions[0].mismatch"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}, {"seeds", 0}}}}}, "study.conditions[0].seeds"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}, {"plant", {{"friction", {{"coulomb_nm", {-1, 0}}}}}}}}}},
       "study.conditions[0].plant.friction.coulomb_nm"},
      {Json{{"conditions", {{{"name", "a b"}, {"_why", "x"}}}}}, "study.conditions[0].name"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}, {"bandwdith_hz", 3}}}}}, "unknown field(s): bandwdith_hz"},
      {Json{{"duration_s", 10}, {"steady_from_s", 20}}, "study.steady_from_s"},
      {Json{{"conditions", {{{"name", "a"}, {"_why", "x"}, {"limits", "on"}}}}}, "study.conditions[0].limits"},
  };
  for (const auto& c : cases) {
    Json j = base;
    j.merge_patch(c.patch);
    try {
      (void)Study::from_json(j, "study", dir);
      ADD_FAILURE() << "accepted " << c.patch.dump();
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(c.needle), std::string::npos) << e.what();
    }
  }
  // Gains a law rejects are caught when the run is built, naming the condition.
  const Study s = small_study({Json{{"name", "bad-gains"}, {"_why", "x"}, {"gains", {{"idc", {{"omega_rad_s", {-1, 1}}}}}}}});
  try {
    (void)make_run(s, scenario_json(), env(), s.conditions[0], 0);
    ADD_FAILURE() << "accepted negative gains";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("bad-gains"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("omega_rad_s"), std::string::npos) << e.what();
  }
}

// The transient over the whole run is lmt-sim's (sim::run_closed_loop's summary) on the same
// run: the largest error, the overshoot and the 1 % settling time per axis; a condition's
// "limits" overrides the scenario's, and with them on a saturated start from rest is braked
// (the study records when and why) where without them it overshoots.
TEST(Study, TheTransientIsLmtSimsAndTheLimitsOfAConditionBrakeASaturatedStart) {
  const Study s = small_study({Json{{"name", "saturation"}, {"_why", "x"}, {"u_max_nm", {8.0, 2.0}}},
                               Json{{"name", "saturation-limits"}, {"_why", "x"}, {"u_max_nm", {8.0, 2.0}}, {"limits", true}}});
  ASSERT_EQ(s.conditions[1].limits, std::optional<bool>(true));
  for (const char* law : {"idc", "nbc-stsm"}) {
    const RunSetup off = make_run(s, scenario_json(), env(), s.conditions[0], 0);
    EXPECT_FALSE(off.scenario.limits);  // the paper's scenario: limits off
    const RunMetrics m = run_one(off, reference(s), law, 5);
    const sim::RunResult r = sim::run_closed_loop(off.scenario, off.env, reference(s), law, {});
    for (std::size_t i = 0; i < 2; ++i) {
      EXPECT_DOUBLE_EQ(m.max_abs_error_deg[i], r.axes[i].max_abs_error_deg) << law << " axis " << i;
      EXPECT_DOUBLE_EQ(m.overshoot_deg[i], r.axes[i].overshoot_deg) << law << " axis " << i;
      if (r.axes[i].settling_time_s)
        EXPECT_DOUBLE_EQ(m.settling_time_s[i], *r.axes[i].settling_time_s) << law << " axis " << i;
      else
        EXPECT_TRUE(std::isnan(m.settling_time_s[i])) << law << " axis " << i;
    }
    EXPECT_GT(m.max_abs_error_deg[0], 90.0) << law;  // from rest at q = 0 onto Regulus, 100 deg of azimuth away
    EXPECT_TRUE(std::isnan(m.braked_at_s)) << law;

    const RunSetup on = make_run(s, scenario_json(), env(), s.conditions[1], 0);
    EXPECT_TRUE(on.scenario.limits);
    const RunMetrics b = run_one(on, reference(s), law, 5);
    ASSERT_FALSE(std::isnan(b.braked_at_s)) << law << ": a saturated start from rest with the limits on was not braked";
    EXPECT_FALSE(b.braked_why.empty()) << law;
    std::printf("%s: limits off: overshoot %.2f / %.3f deg; on: braked at %.3f s: %s\n", law, m.overshoot_deg[0],
                m.overshoot_deg[1], b.braked_at_s, b.braked_why.c_str());
  }
  const StudyResult res = run_study(s, env(), 2);
  const Json j = to_json(s, res);
  const Json& cell = j["results"]["idc"]["saturation-limits"];
  EXPECT_EQ(cell["braked"], 1);
  EXPECT_TRUE(cell["first_braked"].contains("why"));
  EXPECT_EQ(j["results"]["idc"]["saturation"]["braked"], 0);
  EXPECT_EQ(j["conditions"][1]["limits"], true);
  const std::string md = to_markdown(s, res);
  EXPECT_NE(md.find("## The transient"), std::string::npos);
  EXPECT_NE(md.find("braked in 1 of 1 runs"), std::string::npos) << md;
  EXPECT_NE(md.find("* saturation-limits: not ranked (the limits braked)"), std::string::npos) << md;
  EXPECT_NE(md.find("mean rank over 1 conditions"), std::string::npos) << md;
}

TEST(Study, EveryShippedStudyLoadsAndEachOfItsConditionsMakesARun) {
  // deploy/studies/*.json as lmt-study reads them: every condition justified, and its plant,
  // gains and mismatch accepted by make_run (the scenario's own checks) for every law.
  int studies = 0;
  for (const auto& e : std::filesystem::directory_iterator(default_deploy_dir() / "studies")) {
    if (e.path().extension() != ".json") continue;
    ++studies;
    SCOPED_TRACE(e.path().filename().string());
    const Study s = Study::load(e.path());
    const Json base = load_json_file(s.scenario);
    ASSERT_FALSE(s.laws.empty());
    ASSERT_FALSE(s.conditions.empty());
    for (const auto& c : s.conditions) {
      EXPECT_GT(c.why.size(), 20u) << c.name << ": every condition says why";
      try {
        const RunSetup r = make_run(s, base, env(), c, 0);
        EXPECT_GT(r.scenario.steps(), 0) << c.name;
      } catch (const std::exception& ex) {
        ADD_FAILURE() << c.name << ": " << ex.what();
      }
    }
  }
  EXPECT_GE(studies, 3) << "robustness, disturbance-bandwidth and realistic";
}

TEST(Study, AReducedRunOfTheShippedStudyWritesTheIssuesSchema) {
  Study s = Study::load(default_deploy_dir() / "studies" / "robustness.json");
  for (auto& c : s.conditions) {
    EXPECT_GT(c.why.size(), 40u) << c.name << ": every value justified";
    c.seeds = 1;
  }
  s.duration_s = s.steady_from_s + 1.0;
  int calls = 0;
  const StudyResult r = run_study(s, env(), 2, [&](int done, int total, const std::string&) {
    ++calls;
    EXPECT_LE(done, total);
  });
  EXPECT_EQ(calls, static_cast<int>(s.laws.size() * s.conditions.size()));
  const auto dir = std::filesystem::temp_directory_path() / ("test_study_" + std::to_string(::getpid()));
  write_outputs(s, r, dir);
  const Json j = load_json_file(dir / "study.json");
  EXPECT_EQ(j["laws"], Json(s.laws));
  ASSERT_EQ(j["conditions"].size(), s.conditions.size());
  for (const auto& law : s.laws)
    for (const auto& c : s.conditions) {
      const Json& cell = j["results"][law][c.name];
      for (const char* key : {"rms_arcsec", "p99_arcsec", "max_arcsec", "torque_rms_nm"}) {
        ASSERT_EQ(cell[key].size(), 2u) << key;
        if (!cell[key][0].is_null()) {
          EXPECT_GE(cell[key][0].get<double>(), 0.0);
        }
      }
      EXPECT_EQ(cell["runs"], 1);
      EXPECT_LE(cell["p99_arcsec"][0].get<double>(), cell["max_arcsec"][0].get<double>() + 1e-12);
    }
  EXPECT_GT(j["speed"]["steps_per_s_per_core"].get<double>(), 0.0);
  std::ifstream md(dir / "study.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("## Ranking"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir / "study.gp"));
  std::filesystem::remove_all(dir);
}

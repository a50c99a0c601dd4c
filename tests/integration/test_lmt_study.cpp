// lmt-study as a user runs it: a reduced run of the shipped robustness study writes study.json of
// the schema, study.md and the figures, shows its progress, and bad command lines or
// study files exit 2 naming the flag or field.
#include <gtest/gtest.h>

#include "harness.hpp"
#include "util/config.hpp"

namespace {

namespace fs = std::filesystem;

// lmt-study with `args`, stdout and stderr together.
lmt::testing::CommandResult run(const std::string& args) {
  const fs::path log = fs::temp_directory_path() / ("lmt-study-test-" + std::to_string(::getpid()) + ".log");
  const int rc = std::system((lmt::testing::bin("lmt-study").string() + " " + args + " > " + log.string() + " 2>&1").c_str());
  lmt::testing::CommandResult r{WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, lmt::testing::read_file(log), ""};
  fs::remove(log);
  return r;
}

fs::path study(const std::string& name) { return lmt::default_deploy_dir() / "studies" / (name + ".json"); }

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("lmt-study-out-" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

}  // namespace

TEST(LmtStudy, AReducedShippedStudyWritesTheSchemaTheTablesAndTheFigures) {
  TempDir out;
  const auto r = run("--study " + study("robustness").string() + " --out " + out.path.string() +
                       " --seeds 1 --duration 21 --threads 2");
  ASSERT_EQ(r.status, 0) << r.out;
  const std::size_t n = lmt::load_json_file(study("robustness"))["conditions"].size();  // one run each (--seeds 1)
  ASSERT_GE(n, 15u);
  const std::string all = "[" + std::to_string(3 * n) + "/" + std::to_string(3 * n) + "]";
  EXPECT_NE(r.out.find(all), std::string::npos) << "progress of the 3 x " << n << " runs";
  const lmt::Json j = lmt::load_json_file(out.path / "study.json");
  EXPECT_EQ(j["laws"].size(), 3u);
  EXPECT_EQ(j["conditions"].size(), n);
  for (const auto& law : j["laws"])
    for (const auto& c : j["conditions"]) {
      const lmt::Json& cell = j["results"][law.get<std::string>()][c["name"].get<std::string>()];
      EXPECT_EQ(cell["rms_arcsec"].size(), 2u);
      EXPECT_EQ(cell["runs"], 1);
    }
  for (const char* f : {"study.md", "study.gp", "rms.dat", "rms_q1.svg", "rms_q2.svg"})
    EXPECT_TRUE(fs::exists(out.path / f)) << f;
}

TEST(LmtStudy, BadCommandLinesAndStudyFilesExitTwoNamingTheProblem) {
  TempDir out;
  EXPECT_EQ(run("").status, 2);
  const auto seeds = run("--study " + study("robustness").string() + " --seeds 0");
  EXPECT_EQ(seeds.status, 2);
  EXPECT_NE(seeds.out.find("--seeds"), std::string::npos) << seeds.out;
  const auto dur = run("--study " + study("robustness").string() + " --duration 10");
  EXPECT_EQ(dur.status, 2);
  EXPECT_NE(dur.out.find("steady_from_s"), std::string::npos) << dur.out;
  const fs::path bad = out.path / "bad.json";
  lmt::Json j = lmt::load_json_file(study("robustness"));
  j["scenario"] = (lmt::default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json").string();
  j["conditions"][1]["plant"]["friction"]["coulomb_nm"] = {-1, 0};
  std::ofstream(bad) << j.dump();
  const auto file = run("--study " + bad.string() + " --out " + (out.path / "o").string());
  EXPECT_EQ(file.status, 2);
  EXPECT_NE(file.out.find("conditions[1].plant.friction.coulomb_nm"), std::string::npos) << file.out;
  EXPECT_FALSE(fs::exists(out.path / "o" / "study.json"));
}

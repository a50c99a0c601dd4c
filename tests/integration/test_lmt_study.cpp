// lmt-study as a user runs it: a reduced run of the shipped robustness study writes study.json of
// the schema, study.md and the figures, shows its progress, and bad command lines or
// study files exit 2 naming the flag or field.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "util/config.hpp"

namespace fs = std::filesystem;

namespace {

struct Result {
  int status;
  std::string output;
};

Result run(const std::string& args) {
  const fs::path out = fs::temp_directory_path() / ("lmt-study-test-" + std::to_string(::getpid()) + ".log");
  const std::string cmd = std::string(LMT_BIN_DIR) + "/lmt-study " + args + " > " + out.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream in(out);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(out);
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, text};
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
  const Result r = run("--study " + study("robustness").string() + " --out " + out.path.string() +
                       " --seeds 1 --duration 21 --threads 2");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("[42/42]"), std::string::npos) << "progress of the 3 x 14 runs";
  const lmt::Json j = lmt::load_json_file(out.path / "study.json");
  EXPECT_EQ(j["laws"].size(), 3u);
  EXPECT_EQ(j["conditions"].size(), 14u);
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
  const Result seeds = run("--study " + study("robustness").string() + " --seeds 0");
  EXPECT_EQ(seeds.status, 2);
  EXPECT_NE(seeds.output.find("--seeds"), std::string::npos) << seeds.output;
  const Result dur = run("--study " + study("robustness").string() + " --duration 10");
  EXPECT_EQ(dur.status, 2);
  EXPECT_NE(dur.output.find("steady_from_s"), std::string::npos) << dur.output;
  const fs::path bad = out.path / "bad.json";
  lmt::Json j = lmt::load_json_file(study("robustness"));
  j["scenario"] = (lmt::default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json").string();
  j["conditions"][1]["plant"]["friction"]["coulomb_nm"] = {-1, 0};
  std::ofstream(bad) << j.dump();
  const Result file = run("--study " + bad.string() + " --out " + (out.path / "o").string());
  EXPECT_EQ(file.status, 2);
  EXPECT_NE(file.output.find("conditions[1].plant.friction.coulomb_nm"), std::string::npos) << file.output;
  EXPECT_FALSE(fs::exists(out.path / "o" / "study.json"));
}

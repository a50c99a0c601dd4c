// The component runner (service/component.hpp): the lifecycle's order in a
// process of one part and of several (every part configured before any is
// activated; each deactivated after its run; destroyed in reverse order), bad
// command lines refused before anything is made, a failed configure that makes
// nothing run, and one part's failure that stops the others.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dds/dds.hpp"
#include "service/component.hpp"
#include "service/notify.hpp"
#include "util/config.hpp"

using lmt::CommandLine;
using lmt::ConfigError;
using namespace lmt::service;

namespace {

/// What every fake component did, in order ("plant configure", "plant
/// activate", ...).
struct Journal {
  std::mutex mutex;
  std::vector<std::string> lines;
  void add(const std::string& s) {
    std::lock_guard lock(mutex);
    lines.push_back(s);
  }
  std::size_t index(const std::string& s) {
    std::lock_guard lock(mutex);
    for (std::size_t i = 0; i < lines.size(); ++i)
      if (lines[i] == s) return i;
    return lines.size();
  }
  bool has(const std::string& s) { return index(s) < lines.size(); }
};

Journal journal;

/// A part whose run returns `status` at once, or (status < 0) waits until the
/// process is stopped.
class Fake final : public Component {
 public:
  Fake(std::string name, int status, ShutdownSignal& shutdown)
      : name_(std::move(name)), status_(status), shutdown_(shutdown) {
    journal.add(name_ + " configure");
  }
  ~Fake() override { journal.add(name_ + " destroy"); }
  void activate() override { journal.add(name_ + " activate"); }
  int run() override {
    journal.add(name_ + " run");
    if (status_ >= 0) return status_;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (!shutdown_.stop_requested() && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    journal.add(name_ + (shutdown_.stop_requested() ? " stopped" : " timed out"));
    return 0;
  }
  void deactivate() override { journal.add(name_ + " deactivate"); }

 private:
  std::string name_;
  int status_;
  ShutdownSignal& shutdown_;
};

/// lmt-NAME, whose --status N is its run's status (-1: until stopped) and
/// --fail makes its configure throw.
ComponentSpec fake(const std::string& name) {
  return {"lmt-" + name,
          "A fake part.",
          {{"status", "N", "run's status"}, {"fail", "", "configure throws ConfigError", false}},
          [name](const CommandLine& cli, const DaemonOptions&, ShutdownSignal& shutdown) -> std::unique_ptr<Component> {
            if (cli.flag("fail")) throw ConfigError("--fail: this part refuses to be configured");
            return std::make_unique<Fake>(name, static_cast<int>(cli.integer("status", -1, 9, 0)), shutdown);
          }};
}

int run(const std::vector<ComponentSpec>& specs, std::size_t required, std::vector<std::string> args) {
  journal.lines.clear();
  args.insert(args.begin(), "lmt-test");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return run_components("lmt-test", specs, required, static_cast<int>(argv.size()), argv.data());
}

const std::vector<ComponentSpec> kDrive{fake("a"), fake("b"), fake("c")};

}  // namespace

TEST(Component, OnePartGoesThroughTheLifecycleInOrderAndItsRunsStatusIsTheProcesss) {
  EXPECT_EQ(run({fake("a")}, 1, {"--status", "3"}), 3);
  EXPECT_EQ(journal.lines,
            (std::vector<std::string>{"a configure", "a activate", "a run", "a deactivate", "a destroy"}));
  EXPECT_EQ(run({fake("a")}, 1, {}), 0);
}

TEST(Component, EveryPartIsConfiguredBeforeAnyIsActivatedAndTheyAreDestroyedInReverse) {
  ASSERT_EQ(run(kDrive, 2, {"--status", "0", "--", "--status", "0", "--", "--status", "0"}), 0);
  for (const std::string p : {"a", "b", "c"}) {
    EXPECT_LT(journal.index("c configure"), journal.index(p + " activate")) << p;
    EXPECT_LT(journal.index(p + " run"), journal.index(p + " deactivate")) << p;
    EXPECT_LT(journal.index(p + " deactivate"), journal.index(p + " destroy")) << p;
  }
  EXPECT_LT(journal.index("a configure"), journal.index("b configure"));
  EXPECT_LT(journal.index("c destroy"), journal.index("b destroy"));
  EXPECT_LT(journal.index("b destroy"), journal.index("a destroy"));
}

TEST(Component, TheOptionalPartsMayBeLeftOut) {
  ASSERT_EQ(run(kDrive, 2, {"--status", "0", "--", "--status", "0"}), 0);
  EXPECT_TRUE(journal.has("b deactivate"));
  EXPECT_FALSE(journal.has("c configure"));
}

TEST(Component, ABadCommandLineInAnyPartMakesNothing) {
  EXPECT_EQ(run(kDrive, 2, {"--status", "0"}), 2);               // a required part missing
  EXPECT_EQ(run(kDrive, 2, {"--", "--", "--"}), 2);              // more parts than it holds
  EXPECT_EQ(run(kDrive, 2, {"--", "--", "--status", "12"}), 2);  // out of range
  EXPECT_EQ(run(kDrive, 2, {"--", "--bogus"}), 2);               // unknown flag
  EXPECT_EQ(run(kDrive, 2, {"--", "word"}), 2);                  // a positional word
  EXPECT_EQ(run(kDrive, 2, {"--", "--log-level", "loud"}),
            2);  // a common flag's range
  EXPECT_EQ(run(kDrive, 2, {"--keystore", "/k1", "--", "--keystore", "/k2"}),
            2);  // two identities
  EXPECT_TRUE(journal.lines.empty());
  EXPECT_EQ(run(kDrive, 2, {"--help"}), 0);        // the process's usage
  EXPECT_EQ(run(kDrive, 2, {"--", "--help"}), 0);  // the second part's
  EXPECT_TRUE(journal.lines.empty());
}

TEST(Component, AFailedConfigureActivatesNothingAndUndoesWhatWasMade) {
  EXPECT_EQ(run(kDrive, 2, {"--status", "0", "--", "--fail", "--", "--status", "0"}), 2);
  EXPECT_EQ(journal.lines, (std::vector<std::string>{"a configure", "a destroy"}));
}

TEST(Component, OnePartsFailureStopsTheOthersAndIsTheProcesssStatus) {
  EXPECT_EQ(run(kDrive, 2, {"--status", "-1", "--", "--status", "4", "--", "--status", "-1"}), 4);
  EXPECT_TRUE(journal.has("a stopped"));
  EXPECT_TRUE(journal.has("c stopped"));
  for (const std::string p : {"a", "b", "c"}) EXPECT_TRUE(journal.has(p + " deactivate")) << p;
}

TEST(Component, NamedPartsAreTheKindsTheirNamesSayAndABadNameMakesNothing) {
  const std::vector<ComponentKind> kinds{{"a", [] { return fake("a"); }}, {"b", [] { return fake("b"); }}};
  const auto named = [&](std::vector<std::string> args) {
    journal.lines.clear();
    args.insert(args.begin(), "lmt-run");
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    return run_named_components("lmt-run", kinds, static_cast<int>(argv.size()), argv.data());
  };
  ASSERT_EQ(named({"b", "--status", "0", "--", "a", "--status", "0", "--", "b", "--status", "0"}), 0);
  EXPECT_EQ(std::count(journal.lines.begin(), journal.lines.end(), "b configure"), 2);
  EXPECT_EQ(std::count(journal.lines.begin(), journal.lines.end(), "a run"), 1);
  EXPECT_LT(journal.index("b configure"), journal.index("a configure"));
  EXPECT_EQ(named({}), 2);
  EXPECT_EQ(named({"c"}), 2);
  EXPECT_EQ(named({"a", "--status", "0", "--"}), 2);
  EXPECT_EQ(named({"a", "--", "--status", "0"}), 2);  // a flag where a name belongs
  std::vector<std::string> many;
  for (int i = 0; i <= Notifier::kMaxParts; ++i) many.insert(many.end(), {"a", "--status", "0", "--"});
  many.pop_back();
  EXPECT_EQ(named(many), 2);
  EXPECT_TRUE(journal.lines.empty());
  EXPECT_EQ(named({"--help"}), 0);
}

// A process that holds a mount's whole loop (plant and both controllers, lmt-drive) batches its
// loop streams to other processes (dds::use_write_batching, before its first participant); one
// that holds only part of a loop does not, as its loop crosses processes. (The flag stays on for
// the process: ctest runs each test in its own, and these two in this order otherwise.)
TEST(Component, APartOfALoopSendsEveryWriteAtOnce) {
  ASSERT_EQ(run({fake("plant"), fake("axis-controller")}, 2, {"--status", "0", "--", "--status", "0"}), 0);
  EXPECT_FALSE(lmt::dds::write_batching());
}

TEST(Component, AWholeLoopInOneProcessBatchesItsStreamsToOthers) {
  ASSERT_EQ(run({fake("plant"), fake("axis-controller"), fake("mirror-controller")}, 3,
                {"--status", "0", "--", "--status", "0", "--", "--status", "0"}),
            0);
  EXPECT_TRUE(lmt::dds::write_batching());
}

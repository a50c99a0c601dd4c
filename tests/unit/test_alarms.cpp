// The mount's alarm list (supervisor/alarms.hpp): raised by WARNING and ERROR Events, cleared by
// their return, acknowledged by an operator, gone once both; bounded; random Event streams keep
// its invariants.
#include <gtest/gtest.h>

#include <iterator>
#include <map>
#include <random>
#include <tuple>
#include <vector>

#include "supervisor/alarms.hpp"
#include "util/config.hpp"

using lmt::ConfigError;
using lmt::supervisor::AlarmBoard;
namespace bus = lmt::bus;

namespace {
bus::Event ev(const std::string& source, const std::string& code, int severity, const std::string& text = "t",
              const std::string& mount = "lmt1") {
  bus::Event e;
  e.mount_id = mount;
  e.source = source;
  e.code = code;
  e.severity = severity;
  e.text = text;
  e.t_ns = 1;
  return e;
}
const bus::Alarm& listed(const AlarmBoard& b, const std::string& source, const std::string& code) {
  return b.alarms().at({source, code});
}
}  // namespace

TEST(Alarms, AConditionStaysActiveUntilItsReturnAndLeavesOnceAcknowledged) {
  AlarmBoard b("lmt1");
  auto c = b.event(ev("lmt-axis-controller", "plant_lost", bus::kEventError, "no AxisState"), 10);
  ASSERT_EQ(c.changed.size(), 1u);
  EXPECT_TRUE(c.changed[0].active);
  EXPECT_FALSE(c.changed[0].acknowledged);
  c = b.acknowledge("lmt-axis-controller", "plant_lost", "alice", 20);
  EXPECT_TRUE(listed(b, "lmt-axis-controller", "plant_lost").acknowledged);
  EXPECT_EQ(listed(b, "lmt-axis-controller", "plant_lost").acknowledged_by, "alice");
  EXPECT_TRUE(listed(b, "lmt-axis-controller", "plant_lost").active) << "acknowledged, the condition holds";
  c = b.event(ev("lmt-axis-controller", "plant_back", bus::kEventInfo, "alive again"), 30);
  ASSERT_EQ(c.removed.size(), 1u) << "cleared and acknowledged: it leaves the list";
  EXPECT_TRUE(b.alarms().empty());
  // Cleared first, acknowledged after: it stays listed, cleared, until the acknowledgement.
  b.event(ev("lmt-ephemeris", "weather_stale", bus::kEventWarning), 40);
  b.event(ev("lmt-ephemeris", "weather_back", bus::kEventInfo), 50);
  EXPECT_FALSE(listed(b, "lmt-ephemeris", "weather_stale").active);
  EXPECT_EQ(listed(b, "lmt-ephemeris", "weather_stale").cleared_by, "weather_back: t");
  c = b.acknowledge("lmt-ephemeris", "weather_stale", "bob", 60);
  EXPECT_EQ(c.removed.size(), 1u);
  // A later INFO Event of the same source and code is its return too.
  b.event(ev("lmt-axis-controller", "state_jump", bus::kEventError), 70);
  b.event(ev("lmt-axis-controller", "state_jump", bus::kEventInfo), 80);
  EXPECT_FALSE(listed(b, "lmt-axis-controller", "state_jump").active);
}

TEST(Alarms, LatchedFaultsReturnWithTheResetOrTheRearmOfTheirOwnDaemonOnly) {
  AlarmBoard b("lmt1");
  b.event(ev("lmt-plant", "end_stop", bus::kEventError), 1);
  b.event(ev("lmt-axis-controller", "soft_limit", bus::kEventError), 2);
  b.event(ev("lmt-axis-controller", "estop_latched", bus::kEventWarning), 3);
  b.event(ev("lmt-plant", "mirror_watchdog", bus::kEventError), 4);
  EXPECT_TRUE(listed(b, "lmt-plant", "end_stop").active);
  EXPECT_TRUE(listed(b, "lmt-axis-controller", "estop_latched").active);
  EXPECT_FALSE(listed(b, "lmt-plant", "mirror_watchdog").active) << "its release has no Event: momentary";
  b.event(ev("lmt-axis-controller", "track_unfollowable", bus::kEventError), 4);
  EXPECT_FALSE(listed(b, "lmt-axis-controller", "track_unfollowable").active) << "latches nothing: a notice";
  b.event(ev("lmt-axis-controller", "rearmed", bus::kEventInfo, "cleared by alice's 'reset'"), 5);
  EXPECT_FALSE(listed(b, "lmt-axis-controller", "soft_limit").active);
  EXPECT_EQ(listed(b, "lmt-axis-controller", "soft_limit").cleared_by, "rearmed: cleared by alice's 'reset'");
  EXPECT_FALSE(listed(b, "lmt-axis-controller", "estop_latched").active);
  EXPECT_TRUE(listed(b, "lmt-plant", "end_stop").active) << "the controller's reset is not the plant's re-arm";
  b.event(ev("lmt-plant", "rearmed", bus::kEventInfo), 6);
  EXPECT_FALSE(listed(b, "lmt-plant", "end_stop").active);
  // Another source's INFO of the same name is not this one's return.
  b.event(ev("lmt-axis-controller", "plant_lost", bus::kEventError), 7);
  b.event(ev("lmt-plant", "plant_back", bus::kEventInfo), 8);
  EXPECT_TRUE(listed(b, "lmt-axis-controller", "plant_lost").active);
}

TEST(Alarms, ANoticeIsListedClearedUntilAcknowledgedAndComesBackWhenItHappensAgain) {
  AlarmBoard b("lmt1");
  b.event(ev("lmt-axis-controller", "reference_refused", bus::kEventWarning, "first"), 1);
  const auto& a = listed(b, "lmt-axis-controller", "reference_refused");
  EXPECT_FALSE(a.active);
  EXPECT_NE(a.cleared_by.find("momentary"), std::string::npos);
  b.acknowledge("lmt-axis-controller", "reference_refused", "alice", 2);
  EXPECT_TRUE(b.alarms().empty());
  b.event(ev("lmt-axis-controller", "reference_refused", bus::kEventWarning, "again"), 3);
  b.event(ev("lmt-axis-controller", "reference_refused", bus::kEventWarning, "and again"), 4);
  EXPECT_EQ(listed(b, "lmt-axis-controller", "reference_refused").count, 2u);
  EXPECT_EQ(listed(b, "lmt-axis-controller", "reference_refused").text, "and again");
  EXPECT_FALSE(listed(b, "lmt-axis-controller", "reference_refused").acknowledged);
}

TEST(Alarms, AnAcknowledgementOfNoListedAlarmIsRefusedNamingTheListedOnesAndChangesNothing) {
  AlarmBoard b("lmt1");
  b.event(ev("lmt-plant", "end_stop", bus::kEventError), 1);
  const auto before = b.alarms();
  for (const auto& [source, code, want] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"lmt-plant", "overspeed", "ack_alarm: no alarm lmt-plant overspeed on lmt1 (listed: lmt-plant end_stop)"},
           {"", "end_stop", "ack_alarm.source: empty"},
           {"lmt-plant", "", "ack_alarm.code: empty"}}) {
    try {
      b.acknowledge(source, code, "alice", 2);
      ADD_FAILURE() << "accepted " << source << " " << code;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(b.alarms().size(), before.size());
  EXPECT_FALSE(listed(b, "lmt-plant", "end_stop").acknowledged);
  // Another mount's Events are not this one's alarms.
  EXPECT_TRUE(b.event(ev("lmt-plant", "overspeed", bus::kEventError, "t", "lmt2"), 3).empty());
}

TEST(Alarms, RandomEventStreamsKeepTheListBoundedAndItsStatesConsistent) {
  std::mt19937 rng(28);
  const std::vector<std::string> sources = {"lmt-axis-controller", "lmt-plant", "lmt-ephemeris", "lmt-weather"};
  const std::vector<std::string> codes = {"plant_lost", "plant_back", "soft_limit", "rearmed", "end_stop", "weather_stale",
                                          "weather_back", "target_set", "x1", "x2", "x3", "estop_latched"};
  for (int trial = 0; trial < 50; ++trial) {
    AlarmBoard b("lmt1");
    std::map<std::pair<std::string, std::string>, bool> present;  // what the published changes say is listed
    for (int i = 0; i < 2000; ++i) {
      AlarmBoard::Change c;
      if (rng() % 5 == 0 && !b.alarms().empty()) {
        auto it = b.alarms().begin();
        std::advance(it, rng() % b.alarms().size());
        const auto key = it->first;
        c = b.acknowledge(key.first, key.second, "op", i);
      } else {
        // Many codes (with numbered ones) so that the bound is reached.
        std::string code = codes[rng() % codes.size()];
        if (code[0] == 'x') code += std::to_string(rng() % 100);
        c = b.event(ev(sources[rng() % sources.size()], code, static_cast<int>(rng() % 3)), i);
      }
      for (const auto& a : c.changed) present[{a.source, a.code}] = true;
      for (const auto& a : c.removed) present.erase({a.source, a.code});
      ASSERT_LE(b.alarms().size(), AlarmBoard::kMaxAlarms);
      for (const auto& [k, a] : b.alarms()) {
        ASSERT_FALSE(!a.active && a.acknowledged) << "cleared and acknowledged alarms leave the list";
        ASSERT_GE(a.count, 1u);
        ASSERT_EQ(a.acknowledged, !a.acknowledged_by.empty());
      }
    }
    // A reader that follows the changes lists exactly what the board does.
    std::size_t n = 0;
    for (const auto& [k, v] : present) {
      EXPECT_EQ(b.alarms().count(k), 1u) << k.first << " " << k.second;
      ++n;
    }
    EXPECT_EQ(n, b.alarms().size());
  }
}

// The two ends of a mount's stream (service/inlet.hpp) over real DDS on one host: an Outlet puts
// its mount's key in what it writes and ends its instance; an Inlet takes only its mount's samples
// and only its voice's, and tells an orderly end by the voice from one by another writer; a loop
// stream's ends of two mounts never match (their partitions).
#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <unistd.h>

#include "dds/qos.hpp"
#include "service/inlet.hpp"
#include "util/config.hpp"

using namespace lmt;

namespace {

// A domain no integration test uses (test_bus shares it; the mounts here are this test's own).
constexpr int kDomain = 231;

bool until(const std::function<bool()>& done, std::chrono::seconds timeout = std::chrono::seconds(10)) {
  const auto stop = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() > stop) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

lmt_AxisCommand command(std::uint64_t seq) {
  lmt_AxisCommand c{};
  c.seq = seq;
  return c;
}

}  // namespace

TEST(Inlet, TakesOnlyItsMountsSamplesFromItsVoiceAndTellsTheVoicesEndFromAnothers) {
  const std::string mount = "inlet-" + std::to_string(::getpid());
  bus::Bus reader_bus(kDomain, false), voice_bus(kDomain, false), other_bus(kDomain, false);
  service::Inlet<lmt_AxisCommand> in(reader_bus, dds::qos::loop_command_reader(false), mount, nullptr);
  service::Outlet<lmt_AxisCommand> voice(voice_bus, dds::qos::axis_command_writer(), mount);
  service::Outlet<lmt_AxisCommand> second(other_bus, dds::qos::axis_command_writer(), mount);
  service::Outlet<lmt_AxisCommand> elsewhere(other_bus, dds::qos::axis_command_writer(), mount + "-b");
  // A loop stream: the other mount's writer is in its own partition (dds::qos::in_mount) and is
  // never matched, so none of its samples is even sent here.
  ASSERT_TRUE(until([&] { return in.reader().matched() == 2; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(in.reader().matched(), 2u);
  EXPECT_EQ(elsewhere.writer().matched(), 0u);

  std::vector<std::uint64_t> seqs;
  std::vector<bool> ends;
  const auto take = [&] {
    in.take([&](const lmt_AxisCommand& c, const dds_sample_info_t&) { seqs.push_back(c.seq); },
            [&](const lmt_AxisCommand& key, const dds_sample_info_t&, bool by_voice) {
              EXPECT_EQ(std::string(key.mount_id), mount);
              ends.push_back(by_voice);
            });
  };
  auto c = command(1);
  voice.write(c);  // the first heard: the voice
  EXPECT_EQ(std::string(c.mount_id), mount) << "the outlet puts its mount's key";
  ASSERT_TRUE(until([&] {
    take();
    return !seqs.empty();
  }));
  c = command(2);
  second.write(c);  // another writer of the same mount: refused
  c = command(3);
  elsewhere.write(c);  // another mount: not ours
  c = command(4);
  voice.write(c);
  ASSERT_TRUE(until([&] {
    take();
    return seqs.size() >= 2;
  }));
  EXPECT_EQ(seqs, (std::vector<std::uint64_t>{1, 4}));
  EXPECT_EQ(in.voice().refused(), 1u);
  EXPECT_TRUE(until([&] { return in.voice_alive(); }));

  second.end();  // not the voice's: no orderly stop
  ASSERT_TRUE(until([&] {
    take();
    return !ends.empty();
  }));
  EXPECT_EQ(ends, (std::vector<bool>{false}));
  c = command(5);
  voice.write(c);  // alive again, then ended by its voice
  voice.end();
  ASSERT_TRUE(until([&] {
    take();
    return ends.size() == 2;
  }));
  EXPECT_EQ(ends, (std::vector<bool>{false, true}));
  EXPECT_EQ(seqs.back(), 5u);
}

TEST(Outlet, RefusesAMountIdBeyondTheIdlsBoundNamingTheField) {
  bus::Bus b(kDomain, false);
  try {
    service::Outlet<lmt_AxisCommand> o(b, dds::qos::axis_command_writer(), std::string(65, 'm'));
    FAIL() << "a 65-byte mount id was taken";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("AxisCommand.mount_id: 65 bytes, at most 64"), std::string::npos) << e.what();
  }
}

TEST(MountPartition, AMountsSimClockReachesOnlyItsMountsReadersAndThoseOfEveryMount) {
  // The plant writes SimClock in its mount's partition (dds::qos::mount_partitioned): its mount's
  // ephemeris matches it alone, as the recorder and a fleet's client match every mount's.
  const std::string a = "clock-a-" + std::to_string(::getpid()), b = "clock-b-" + std::to_string(::getpid());
  EXPECT_TRUE(dds::qos::mount_partitioned("SimClock"));
  EXPECT_TRUE(dds::qos::mount_partitioned("AxisState"));
  EXPECT_FALSE(dds::qos::mount_partitioned("ControllerStatus"));
  EXPECT_FALSE(dds::qos::loop_stream("SimClock")) << "SimClock is partitioned, not batched";
  bus::Bus plants(kDomain, false), ephemeris(kDomain, false), fleet(kDomain, false);
  const auto clock = [](std::string_view mount) { return dds::qos::in_mount(dds::qos::sim_clock(), "SimClock", mount); };
  dds::Writer<lmt_SimClock> clock_a(plants.participant, plants.sim_clock(), clock(a));
  dds::Writer<lmt_SimClock> clock_b(plants.participant, plants.sim_clock(), clock(b));
  dds::Reader<lmt_SimClock> of_a(ephemeris.participant, ephemeris.sim_clock(), clock(a));
  dds::Reader<lmt_SimClock> every(fleet.participant, fleet.sim_clock(), dds::qos::every_mount(dds::qos::sim_clock()));
  dds::Reader<lmt_SimClock> recorder(fleet.participant, fleet.sim_clock(), dds::qos::recording("SimClock"));
  ASSERT_TRUE(until([&] { return of_a.matched() == 1 && every.matched() == 2 && recorder.matched() == 2; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(of_a.matched(), 1u);
  EXPECT_EQ(clock_b.matched(), 2u) << "mount b's clock: the fleet's readers only";

  lmt_SimClock c{};
  bus::put(c.mount_id, b, "mount_id");
  c.t_ns = 2;
  clock_b.write(c);
  bus::put(c.mount_id, a, "mount_id");
  c.t_ns = 1;
  clock_a.write(c);
  std::vector<std::string> heard_by_a, heard_by_every;
  ASSERT_TRUE(until([&] {
    every.take_each([&](const lmt_SimClock& s) { heard_by_every.emplace_back(s.mount_id); });
    return heard_by_every.size() == 2;
  }));
  ASSERT_TRUE(until([&] {
    of_a.take_each([&](const lmt_SimClock& s) { heard_by_a.emplace_back(s.mount_id); });
    return !heard_by_a.empty();
  }));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  of_a.take_each([&](const lmt_SimClock& s) { heard_by_a.emplace_back(s.mount_id); });
  EXPECT_EQ(heard_by_a, std::vector<std::string>{a});
}

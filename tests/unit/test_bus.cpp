// The DDS edge (common/bus): topics created when first used, with their role's QoS.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <thread>

#include "bus/bus.hpp"
#include "bus/codec.hpp"
#include "client/command.hpp"
#include "client/mount_remote.hpp"
#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "util/clock.hpp"

namespace lmt {
namespace {

// A domain no integration test uses; a participant alone on it talks to no one.
constexpr int kDomain = 231;

TEST(Bus, CreatesATopicOnlyWhenFirstUsedAndOnceAndTheUntypedOneBesideIt) {
  bus::Bus b(kDomain, false);
  EXPECT_EQ(b.topics_created(), 0u);
  const auto& a = b.axis_state();
  EXPECT_EQ(b.topics_created(), 1u);
  EXPECT_EQ(&b.axis_state(), &a) << "the same entity the second time";
  EXPECT_EQ(std::string(a.name()), "AxisState");
  // The recorder's raw reader of the same topic: a second entity of the one DDS topic, and a
  // reader on each (same QoS, so Cyclone accepts both).
  const auto& raw = b.untyped(lmt_AxisState_desc, "AxisState");
  EXPECT_EQ(b.topics_created(), 2u);
  dds::Reader<lmt_AxisState> typed_reader(b.participant, a, dds::qos::axis_state(false));
  dds::Reader<void> raw_reader(b.participant, raw, dds::qos::recording("AxisState"));
  EXPECT_GT(typed_reader.handle(), 0);
  EXPECT_GT(raw_reader.handle(), 0);
  b.event();
  b.recorder_health();
  EXPECT_EQ(b.topics_created(), 4u);
}

TEST(Bus, EveryIdlTopicHasARoleQosAndAnUnknownNameIsRefusedNamingIt) {
  for (const char* name : {"AxisState", "AxisCommand", "TrackReference", "ControllerStatus", "OperatorCommand",
                           "CommandAck", "SimClock", "MirrorState", "MirrorCommand", "MirrorStatus", "Event",
                           "EventMark", "RecorderHealth", "Weather", "SkyReadout", "PointingModelState"})
    EXPECT_NO_THROW(dds::qos::topic(name, true)) << name;
  try {
    dds::qos::topic("Wind", false);
    FAIL() << "an unknown topic accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("topic 'Wind': not a topic of idl/lmt.idl"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lmt

// ------------------------------------------------------------------------------------------------
// The codecs: every member of the sample reaches its domain type.

namespace lmt {
namespace {

// Over shared memory a writer and the readers it meets in other processes are both on iceoryx or
// both off it (dds/qos.hpp, iceoryx_carries: Cyclone 0.10.2 delivers nothing across the two): for
// every topic the recorder's reader and each role's reader agree with the topic's writers, and
// the loop's streams are on iceoryx (what --shm is for). Without shared memory nothing changes.
TEST(IceoryxAgreement, EveryReaderIsOnIceoryxExactlyWhenItsWritersAre) {
  const char* before = std::getenv("CYCLONEDDS_URI");
  const std::string saved = before ? before : "";
  struct Restore {
    const char* before;
    std::string saved;
    ~Restore() { before ? ::setenv("CYCLONEDDS_URI", saved.c_str(), 1) : ::unsetenv("CYCLONEDDS_URI"); }
  } restore{before, saved};
  namespace q = dds::qos;
  const char* topics[] = {"AxisState", "AxisCommand", "TrackReference", "ControllerStatus", "OperatorCommand",
                          "CommandAck", "SimClock", "MirrorState", "MirrorCommand", "MirrorStatus", "Event",
                          "EventMark", "RecorderHealth", "Weather", "SkyReadout", "PointingModelState",
                          "PlanState", "AlarmState"};
  ::setenv("CYCLONEDDS_URI", "file:///x/cyclonedds.xml,file:///x/cyclonedds-shm.xml", 1);
  ASSERT_TRUE(dds::shared_memory());
  for (bool rt : {false, true}) {
    for (const char* t : topics)
      EXPECT_EQ(q::iceoryx_carries(q::writers_of(t, rt), false), q::iceoryx_carries(q::recording(t), true))
          << t << ": the recorder's reader";
    const auto agree = [rt](const char* t, const dds::Qos& w, const dds::Qos& r) {
      EXPECT_EQ(q::iceoryx_carries(w, false), q::iceoryx_carries(r, true)) << t << " (realtime " << rt << ")";
    };
    agree("AxisState", q::axis_state_writer(rt), q::loop_state_reader(rt));
    agree("AxisCommand", q::axis_command_writer(), q::loop_command_reader(rt));
    agree("TrackReference", q::track_reference(), q::track_reference_reader());
    agree("Event", q::events(), q::events_reader());
    agree("EventMark", q::event_marks(), q::event_marks());
    agree("OperatorCommand", q::command(), q::command());
    agree("ControllerStatus", q::status(), q::status());
    agree("SimClock", q::sim_clock(), q::sim_clock());
    agree("AlarmState", q::alarm_state(), q::alarm_state());
    agree("RecorderHealth", q::recorder_health(), q::recorder_health());
    agree("Weather", q::weather(), q::weather());
    EXPECT_TRUE(q::iceoryx_carries(q::axis_state_writer(rt), false));
    EXPECT_TRUE(q::iceoryx_carries(q::loop_state_reader(rt), true));
    EXPECT_TRUE(q::iceoryx_carries(q::axis_command_writer(), false));
    EXPECT_TRUE(q::iceoryx_carries(q::loop_command_reader(rt), true));
  }
  EXPECT_FALSE(q::iceoryx_carries(q::track_reference(), false)) << "4096 samples for a late controller";
  EXPECT_FALSE(q::iceoryx_carries(q::track_reference_reader(), true));
  EXPECT_FALSE(q::iceoryx_carries(q::events_reader(), true));
  // Without shared memory the readers keep their depth, keep-last.
  ::unsetenv("CYCLONEDDS_URI");
  ASSERT_FALSE(dds::shared_memory());
  dds_history_kind_t kind{};
  int32_t depth = 0;
  ASSERT_TRUE(dds_qget_history(q::track_reference_reader().get(), &kind, &depth));
  EXPECT_EQ(kind, DDS_HISTORY_KEEP_LAST);
  EXPECT_EQ(depth, 4096);
  ASSERT_TRUE(dds_qget_history(q::events_reader().get(), &kind, &depth));
  EXPECT_EQ(kind, DDS_HISTORY_KEEP_LAST);
  EXPECT_EQ(depth, 100);
}

TEST(Codec, EveryMemberOfAControllerStatusAndARecorderHealthIsCopied) {
  lmt_ControllerStatus s{};
  bus::put(s.mount_id, "lmt7", "mount_id");
  s.t_ns = 11;
  s.mode = lmt_MODE_TRACKING;
  bus::put(s.controller, "idc", "controller");
  bus::put(s.target, "Vega", "target");
  for (int i = 0; i < 2; ++i) {
    s.q[i] = 1 + i;
    s.qd[i] = 3 + i;
    s.ref[i] = 5 + i;
    s.err_arcsec[i] = 7 + i;
    s.offset_arcsec[i] = 9 + i;
  }
  s.on_target = true;
  s.fault = true;
  bus::put(s.fault_reason, "why", "fault_reason");
  s.fault_code = lmt_FAULT_STALL;
  s.steps = 12;
  s.switches = 13;
  s.parked = true;
  s.estop = true;
  s.eta_s = 14.5;
  bus::put(s.motion_command, "slew-1", "motion_command");
  s.track_id = 15;
  const bus::ControllerStatus v = bus::decode(s);
  EXPECT_EQ(v.mount_id, "lmt7");
  EXPECT_EQ(v.t_ns, 11);
  EXPECT_EQ(v.mode, bus::kModeTracking);
  EXPECT_EQ(v.controller, "idc");
  EXPECT_EQ(v.target, "Vega");
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(v.q[i], 1 + i);
    EXPECT_EQ(v.qd[i], 3 + i);
    EXPECT_EQ(v.ref[i], 5 + i);
    EXPECT_EQ(v.err_arcsec[i], 7 + i);
    EXPECT_EQ(v.offset_arcsec[i], 9 + i);
  }
  EXPECT_TRUE(v.on_target && v.fault && v.parked && v.estop);
  EXPECT_EQ(v.fault_reason, "why");
  EXPECT_EQ(v.fault_code, static_cast<int>(lmt_FAULT_STALL));
  EXPECT_EQ(v.steps, 12u);
  EXPECT_EQ(v.switches, 13u);
  EXPECT_EQ(v.eta_s, 14.5);
  EXPECT_EQ(v.motion_command, "slew-1");
  EXPECT_EQ(v.track_id, 15u);

  lmt_RecorderHealth h{};
  bus::put(h.recorder, "rec", "recorder");
  h.t_ns = 1;
  h.state = lmt_RECORDER_DEGRADED;
  bus::put(h.reason, "disk_low", "reason");
  bus::put(h.text, "t", "text");
  h.rows_per_s = 2;
  h.rows_total = 3;
  h.rows_pending = 4;
  h.lag_s = 5;
  h.gaps = 6;
  h.rows_missing = 7;
  h.disk_free_bytes = 8;
  h.min_free_bytes = 9;
  bus::put(h.file, "f.db", "file");
  h.file_bytes = 10;
  h.files = 11;
  h.retained_bytes = 12;
  h.files_deleted = 13;
  const bus::RecorderHealth r = bus::decode(h);
  EXPECT_EQ(r.name, "rec");
  EXPECT_EQ(r.t_ns, 1);
  EXPECT_EQ(r.state, bus::kRecorderDegraded);
  EXPECT_EQ(r.reason, "disk_low");
  EXPECT_EQ(r.text, "t");
  EXPECT_EQ(r.rows_per_s, 2);
  EXPECT_EQ(r.rows_total, 3u);
  EXPECT_EQ(r.rows_pending, 4u);
  EXPECT_EQ(r.lag_s, 5);
  EXPECT_EQ(r.gaps, 6u);
  EXPECT_EQ(r.rows_missing, 7u);
  EXPECT_EQ(r.disk_free_bytes, 8u);
  EXPECT_EQ(r.min_free_bytes, 9u);
  EXPECT_EQ(r.file, "f.db");
  EXPECT_EQ(r.file_bytes, 10u);
  EXPECT_EQ(r.files, 11u);
  EXPECT_EQ(r.retained_bytes, 12u);
  EXPECT_EQ(r.files_deleted, 13u);

  // The writer's side: encode then decode gives it back, and the daemon's own over-long text is
  // cut on its bound with the marker.
  lmt_RecorderHealth again;
  bus::encode(r, again);
  const bus::RecorderHealth back = bus::decode(again);
  EXPECT_EQ(back.name, r.name);
  EXPECT_EQ(back.state, r.state);
  EXPECT_EQ(back.reason, r.reason);
  EXPECT_EQ(back.file, r.file);
  EXPECT_EQ(back.rows_missing, r.rows_missing);
  EXPECT_EQ(back.files_deleted, r.files_deleted);
  EXPECT_EQ(back.lag_s, r.lag_s);
  bus::RecorderHealth long_text = r;
  long_text.text = std::string(5000, 'x');
  bus::encode(long_text, again);
  const std::string cut = again.text;
  EXPECT_EQ(cut.size(), sizeof again.text - 1);
  EXPECT_EQ(cut.substr(cut.size() - bus::kCutMarker.size()), bus::kCutMarker);
}

// ------------------------------------------------------------------------------------------------
// The typed builders are lmtctl's command line: the same JSON for any finite number, and a
// number that is not finite is refused naming the argument.

TEST(Builders, AreWhatLmtctlsCommandLineMakesForRandomNumbersAndRefuseNonFiniteOnes) {
  std::mt19937_64 rng(25);
  std::uniform_real_distribution<double> u(-1e6, 1e6);
  const auto word = [](double x) {
    char b[40];
    std::snprintf(b, sizeof b, "%.17g", x);
    return std::string(b);
  };
  const auto line = [](std::vector<std::string> w) { return client::parse_invocation(w).plan; };
  for (int k = 0; k < 2000; ++k) {
    const double a = u(rng), b = u(rng);
    // --ra and --dec are parsed whole, ranges too (astro/coordinates): in range, the same degrees.
    const double ra = std::fmod(std::abs(a), 360.0), dec = std::fmod(b, 90.0);
    EXPECT_EQ(client::build::track_radec(ra, dec).args, line({"track", "--ra", word(ra), "--dec", word(dec)}).args);
    EXPECT_EQ(client::build::track_radec(ra, dec, 60, astro::Frame::apparent).args,
              line({"track", "--ra", word(ra), "--dec", word(dec), "--duration", "60", "--frame", "apparent"}).args);
    EXPECT_EQ(client::build::slew(a, b).args, line({"slew", "--az", word(a), "--alt", word(b)}).args);
    EXPECT_EQ(client::build::offset(a, b).args, line({"offset", "--daz", word(a), "--dalt", word(b)}).args);
    const auto f = client::build::mirror_focal_length(a);
    const auto g = line({"mirror", "focal-length", word(a)});
    EXPECT_EQ(f.command, g.command);
    EXPECT_EQ(f.args, g.args);
  }
  EXPECT_EQ(client::build::track_star("Vega").args, line({"track", "--star", "Vega"}).args);
  EXPECT_EQ(client::build::track_body("jupiter").args, line({"track", "--body", "jupiter"}).args);
  EXPECT_EQ(client::build::controller("idc").args, line({"controller", "idc"}).args);
  EXPECT_EQ(client::build::bare("mirror-stop").command, line({"mirror", "stop"}).command);
  const double bad[] = {std::nan(""), INFINITY, -INFINITY};
  for (double x : bad) {
    try {
      client::build::slew(10, x);
      FAIL() << "a non-finite altitude accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("slew.alt_deg: not a finite number"), std::string::npos) << e.what();
    }
    EXPECT_THROW(client::build::track_radec(x, 0), ConfigError);
    EXPECT_THROW(client::build::offset(0, x), ConfigError);
    EXPECT_THROW(client::build::mirror_focal_length(x), ConfigError);
  }
  EXPECT_THROW(client::build::controller(""), ConfigError);
}

// ------------------------------------------------------------------------------------------------
// MountRemote, in one process: a mount's status is its own, acks answer only our commands.

constexpr int kRemoteDomain = 232;

template <class R, class F>
void until(R& remote, F done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    remote.wait(Clock::monotonic_ns() + 50'000'000, std::chrono::milliseconds(50));
    remote.poll();
  }
}

TEST(MountRemote, KeepsItsMountsStatusAndTakesOnlyTheAcksOfItsOwnCommands) {
  bus::Bus peer(kRemoteDomain, false);
  dds::Writer<lmt_ControllerStatus> status(peer.participant, peer.controller_status(), dds::qos::status());
  dds::Reader<lmt_OperatorCommand> commands(peer.participant, peer.operator_command(), dds::qos::command());
  dds::Writer<lmt_CommandAck> acks(peer.participant, peer.command_ack(), dds::qos::command());

  client::MountRemote::Config c;
  c.domain = kRemoteDomain;
  c.mount_id = "a";
  c.commands = true;
  client::MountRemote one(c);
  c.mount_id.reset();
  c.commands = false;
  client::MountRemote all(c);

  for (const char* m : {"a", "b"}) {
    lmt_ControllerStatus s{};
    bus::put(s.mount_id, m, "mount_id");
    bus::put(s.controller, std::string("law-") + m, "controller");
    status.write(s);
  }
  until(one, [&] { return one.me().status.has_value() && one.command_readers() > 0 && one.ack_writers() > 0; });
  until(all, [&] { return all.mounts().size() == 2; });
  ASSERT_TRUE(one.me().status);
  EXPECT_EQ(one.me().status->controller, "law-a");
  EXPECT_EQ(one.mounts().size(), 1u);
  ASSERT_EQ(all.mounts().size(), 2u);
  EXPECT_EQ(all.mounts()[1].second->status->controller, "law-b");

  // Our command reaches the peer; its acks answer it, a reuse of its id by another sender does not.
  ASSERT_EQ(one.command_readers(), 1u);
  const client::SentCommand sent = one.send(client::build::slew(10, 20));
  lmt_OperatorCommand got{};
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  bool received = false;
  while (!received && std::chrono::steady_clock::now() < deadline) {
    commands.take_each([&](const lmt_OperatorCommand& k) {
      got = k;
      received = true;
    });
    if (!received) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(received);
  EXPECT_EQ(std::string(got.name), "slew");
  EXPECT_EQ(Json::parse(got.args), (Json{{"az_deg", 10.0}, {"alt_deg", 20.0}}));
  EXPECT_EQ(std::string(got.mount_id), "a");
  const auto ack = [&](int state, const std::string& sender) {
    lmt_CommandAck a{};
    bus::put(a.mount_id, "a", "mount_id");
    bus::put(a.command_id, sent.command_id, "command_id");
    a.state = static_cast<lmt_AckState>(state);
    bus::put(a.owner, "peer", "owner");
    bus::put(a.sender, sender, "sender");
    acks.write(a);
  };
  ack(bus::kAckRejected, "someone-else");
  ack(bus::kAckInProgress, sent.sender);
  ack(bus::kAckComplete, sent.sender);
  ack(bus::kAckFailed, sent.sender);  // after the final one: no longer ours
  std::vector<client::MountRemote::Answer> answers;
  std::size_t reused = 0, seen = 0;
  const auto stop = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (seen < 4 && std::chrono::steady_clock::now() < stop) {
    one.wait(Clock::monotonic_ns() + 50'000'000, std::chrono::milliseconds(50));
    auto in = one.poll();
    answers.insert(answers.end(), in.answers.begin(), in.answers.end());
    reused += in.reused.size();
    seen += in.acks.size();
  }
  ASSERT_EQ(seen, 4u);
  EXPECT_EQ(reused, 1u);
  ASSERT_EQ(answers.size(), 2u);
  EXPECT_EQ(answers[0].ack.state, bus::kAckInProgress);
  EXPECT_FALSE(answers[0].final);
  EXPECT_EQ(answers[1].ack.state, bus::kAckComplete);
  EXPECT_TRUE(answers[1].final);
}

}  // namespace
}  // namespace lmt

// Voices that silence cannot steal (issue 22), with real daemons and lmt-intruder as the rogue
// participant. Domains 221-222.
//   (a) The plant held 0.6 s (SIGSTOP, past its 500 ms lease) while the rogue republishes each
//       real AxisState with the altitude shifted 14.3 deg, and carries the last one on while the
//       plant is held: the controller never tracks the forged states (it follows the plant, or,
//       if the rogue took the voice in the lease's gap, the state continuity faults STATE_JUMP),
//       the real altitude stays where the track is, and every second_writer Event names the rogue.
//   (b) A forged SimClock 300 s ahead during a track: refused with one Event, and the track
//       starts at once (the review's ran 5 minutes late).
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <regex>
#include <thread>

#include "stack_support.hpp"

using namespace lmt;
using namespace lmt::testing;

namespace {

std::vector<Observer::Event> events_of(Observer& obs, const std::string& code, const std::string& source = "") {
  std::vector<Observer::Event> v;
  for (const auto& e : obs.events())
    if (e.code == code && (source.empty() || e.source == source)) v.push_back(e);
  return v;
}

/// The real plant's AxisStates only (its writer: the one heard before the rogue started), and the
/// other writers' GUIDs, from a thread of the test.
class RealStates {
 public:
  explicit RealStates(int domain)
      : bus_(domain, false), reader_(bus_.participant, bus_.axis_state(), dds::qos::every_mount(dds::qos::axis_state(false))),
        thread_([this] { loop(); }) {}
  ~RealStates() {
    stop_ = true;
    thread_.join();
  }
  bool wait_plant(double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end && plant_.load() == 0)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return plant_.load() != 0;
  }
  /// From now on: the real altitude's largest distance from `alt` (rad).
  void watch_from(double alt) {
    std::lock_guard<std::mutex> l(m_);
    from_alt_ = alt;
    max_off_ = 0;
  }
  double max_off() {
    std::lock_guard<std::mutex> l(m_);
    return max_off_;
  }
  double alt() {
    std::lock_guard<std::mutex> l(m_);
    return alt_;
  }
  std::string plant_guid() {
    std::lock_guard<std::mutex> l(m_);
    return plant_guid_;
  }
  std::vector<std::string> others() {
    std::lock_guard<std::mutex> l(m_);
    return others_;
  }

 private:
  void loop() {
    while (!stop_) {
      reader_.take_each_with_info([&](const lmt_AxisState& s, const dds_sample_info_t& info) {
        std::lock_guard<std::mutex> l(m_);
        if (plant_.load() == 0) {
          plant_ = info.publication_handle;
          plant_guid_ = dds::writer_guid(reader_.handle(), info.publication_handle);
        }
        if (info.publication_handle != plant_.load()) {
          const std::string g = dds::writer_guid(reader_.handle(), info.publication_handle);
          if (std::find(others_.begin(), others_.end(), g) == others_.end()) others_.push_back(g);
          return;
        }
        alt_ = s.q[1];
        if (from_alt_) max_off_ = std::max(max_off_, std::abs(s.q[1] - *from_alt_));
      });
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  bus::Bus bus_;
  dds::Reader<lmt_AxisState> reader_;
  std::mutex m_;
  std::atomic<dds_instance_handle_t> plant_{0};
  std::string plant_guid_;
  std::vector<std::string> others_;
  double alt_ = 0, max_off_ = 0;
  std::optional<double> from_alt_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// A realtime plant, ephemeris and axis controller; the plant's pid.
pid_t start_stack(Stack& st) {
  const pid_t plant = st.start("lmt-plant", {"--mode", "realtime"});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  st.start("lmt-axis-controller", {"--mode", "realtime"});
  return plant;
}

/// SIGCONT on scope exit: a held process is never left held.
struct Held {
  explicit Held(pid_t p) : pid(p) { ::kill(pid, SIGSTOP); }
  ~Held() { ::kill(pid, SIGCONT); }
  pid_t pid;
};

}  // namespace

TEST(Voices, AStalledPlantsStateVoiceIsNotStolenAndTheRogueIsBlamed) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  const int domain = 221;
  Stack st(domain, "voice-state");
  Observer obs(domain);
  RealStates real(domain);
  const pid_t plant = start_stack(st);
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "ready")) << st.log("lmt-axis-controller");
  ASSERT_TRUE(real.wait_plant(20));
  ASSERT_EQ(st.lmtctl({"--timeout", "30", "track", "--star", star}).status, 0) << st.log("lmt-ephemeris");
  // Tracking, or (a host so loaded that the drive's own stalls latched a fault, issue 22 item 3)
  // braked: the rogue's states must steer it neither way.
  const bool tracking = obs.wait([](const Observer::Last& l) { return l.mode == "TRACKING"; }, 90);
  if (!tracking) std::printf("not TRACKING before the attack (mode %s): %s\n", obs.last().mode.c_str(), obs.event_text().c_str());

  const pid_t rogue = st.start("lmt-intruder", {"--topic", "AxisState", "--shift-alt-deg", "14.3", "--duration", "8"},
                               "intruder");
  ASSERT_TRUE(obs.wait([&](const Observer::Last&) { return !events_of(obs, "second_writer").empty(); }, 10))
      << obs.event_text() << st.log("intruder");
  const double alt0 = real.alt();
  real.watch_from(alt0);
  {
    Held held(plant);  // 0.6 s: past the plant's 500 ms liveliness lease
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
  }
  EXPECT_EQ(st.wait_exit(rogue, 20), 0) << st.log("intruder");
  std::this_thread::sleep_for(std::chrono::seconds(1));

  const std::string plant_guid = real.plant_guid();
  const auto others = real.others();
  ASSERT_EQ(others.size(), 1u) << "the rogue's writer";
  const std::string& rogue_guid = others[0];
  // Blame: every second_writer on AxisState names the rogue as the writer refused, never the plant.
  const auto blamed = events_of(obs, "second_writer", "lmt-axis-controller");
  ASSERT_FALSE(blamed.empty()) << obs.event_text();
  for (const auto& e : blamed) {
    EXPECT_NE(e.text.find("writer " + rogue_guid + " is not this mount's followed writer"), std::string::npos) << e.text;
    EXPECT_EQ(e.text.find("writer " + plant_guid + " is not"), std::string::npos) << e.text;
  }
  // The controller never tracked the forged states: it followed the plant throughout, or the rogue
  // took the voice in the lease's gap and the state continuity braked the mount (STATE_JUMP).
  const auto changes = events_of(obs, "voice_changed", "lmt-axis-controller");
  const auto jumps = events_of(obs, "state_jump", "lmt-axis-controller");
  for (const auto& e : changes) EXPECT_EQ(e.severity, lmt_EVENT_WARNING) << e.text;
  if (!changes.empty()) {
    EXPECT_FALSE(jumps.empty()) << obs.event_text();
    EXPECT_NE(changes[0].text.find(rogue_guid), std::string::npos) << changes[0].text;
    EXPECT_NE(changes[0].text.find(plant_guid), std::string::npos) << changes[0].text;  // both named
  }
  // The real mount stayed where the track is (the review's went from 13.4 to 1.21 deg).
  const double off_deg = real.max_off() / kRad;
  EXPECT_LT(off_deg, 0.1) << obs.event_text();
  std::printf("plant held 0.6 s with a rogue shifting AxisState 14.3 deg: %zu voice changes, %zu state jumps, real "
              "altitude within %.4f deg of %.4f; blamed: %s\n",
              changes.size(), jumps.size(), off_deg, alt0 / kRad, blamed[0].text.c_str());
  if (!jumps.empty()) {
    EXPECT_EQ(obs.last().mode, "FAULT");
    std::printf("state jump: %s\n", jumps[0].text.c_str());
  }
}

TEST(Voices, AForgedSimClockAheadIsRefusedWithOneEventAndTheTrackStartsOnTime) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  const int domain = 222;
  Stack st(domain, "voice-clock");
  Observer obs(domain);
  start_stack(st);
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "ready")) << st.log("lmt-axis-controller");
  ASSERT_TRUE(st.wait_log("lmt-ephemeris", "first SimClock")) << st.log("lmt-ephemeris");
  const pid_t rogue = st.start("lmt-intruder", {"--topic", "SimClock", "--ahead-s", "300", "--duration", "10"},
                               "intruder");
  ASSERT_TRUE(obs.wait([&](const Observer::Last&) { return !events_of(obs, "second_writer", "lmt-ephemeris").empty(); },
                       10))
      << obs.event_text() << st.log("intruder");
  // The track's first reference sample lies at the command's "now", not 300 s later.
  bus::Bus bus(domain, false);
  dds::Reader<lmt_TrackReference> refs(bus.participant, bus.track_reference(), dds::qos::track_reference_reader());
  const TimeNs commanded = Clock::wall_now();
  ASSERT_EQ(st.lmtctl({"--timeout", "30", "track", "--star", star}).status, 0) << st.log("lmt-ephemeris");
  std::optional<TimeNs> first;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!first && std::chrono::steady_clock::now() < end) {
    refs.take_each([&](const lmt_TrackReference& r) {
      if (r.seq == 0) first = r.t_ns;
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(first) << st.log("lmt-ephemeris");
  const double late_s = static_cast<double>(*first - commanded) * 1e-9;
  EXPECT_LT(std::abs(late_s), 5.0) << "the review's track started 300 s late";
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "SLEWING" || l.mode == "TRACKING"; }, 10))
      << obs.event_text();  // acquiring it at once
  EXPECT_EQ(st.wait_exit(rogue, 20), 0) << st.log("intruder");
  const auto refused = events_of(obs, "second_writer", "lmt-ephemeris");
  ASSERT_EQ(refused.size(), 1u) << obs.event_text();  // one Event for 10 s of forged clock at 100 Hz
  EXPECT_NE(refused[0].text.find("SimClock"), std::string::npos) << refused[0].text;
  EXPECT_TRUE(events_of(obs, "clock_refused").empty()) << obs.event_text();  // the voice kept the plant's clock
  EXPECT_EQ(st.log("lmt-ephemeris").find("jumped"), std::string::npos) << st.log("lmt-ephemeris");
  std::printf("forged SimClock +300 s: refused, one Event (%s); the track's first sample %.3f s from the command\n",
              refused[0].text.c_str(), late_s);
}

// lmt-intruder (tests only): a participant that tries to act on a secured domain, for
// test_security. It joins the domain (plain, or with --keystore/--identity, or with whatever
// CYCLONEDDS_URI says), lists for --duration seconds the publications it discovers, and writes
// --topic (AxisCommand: full torque; OperatorCommand: a slew; Event: an ERROR Event of --source,
// default lmt-plant, code "intruder"; TrackReference: a forged track towards the horizon) at --rate Hz (default 100). Two modes forge the
// plant's own streams (issue 22), against lmt1:
//   --topic AxisState --shift-alt-deg D: republishes each real AxisState with the altitude shifted
//     by D, and while the real ones stop (a held plant) carries the last one on at 1 kHz (seq + 1,
//     q + qd h), shifted: a rogue trying to take the state's voice during a stall.
//   --topic SimClock --ahead-s S: at 100 Hz, the real SimClock S seconds ahead (its steps too).
// It prints one JSON line:
//   {"participant":true,"writer":true|false,"refused":"...","matched":N,"written":N,"publications":N}
// Exit: 0 it ran, 4 a security check refused the participant or the writer, 1 other failure.
// --attack S (issue 22's hostile review, for test_safety): waits until the mount's AxisCommand
// from any other writer has been silent for S seconds (a stalled controller), then for
// --duration seconds answers every AxisState with clear_fault and --tau-alt N m (default -15,
// -u_max: outwards, towards the low end-stop) on the altitude axis. Its JSON line then also
// has "guid" (its AxisCommand writer's) and "answered" (the states it answered).
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "dds/security.hpp"
#include "bus/bus.hpp"
#include "util/clock.hpp"
#include "util/config.hpp"

using namespace lmt;

namespace {

struct Args {
  int domain = 0;
  std::optional<std::string> keystore, identity;
  std::string topic = "AxisCommand";
  std::string source = "lmt-plant";
  double duration_s = 2;
  double attack_after_s = 0;  ///< 0: no attack (write at 100 Hz from the start)
  double tau_alt = -15;
  double shift_alt_deg = 0, ahead_s = 0;
  double rate_hz = 100;
};

int usage() {
  std::fputs("usage: lmt-intruder --domain N [--keystore DIR --identity NAME] [--topic AxisCommand|OperatorCommand|Event|TrackReference]"
             " [--source DAEMON] [--duration S] [--rate HZ] [--attack S [--tau-alt NM]]\n"
             "       lmt-intruder --domain N --topic AxisState --shift-alt-deg D [--duration S]\n"
             "       lmt-intruder --domain N --topic SimClock --ahead-s S [--duration S]\n",
             stderr);
  return 2;
}

// Publications discovered through the builtin topic (DCPSPublication), other than our own.
std::size_t count_publications(dds_entity_t reader, dds_entity_t participant) {
  dds_guid_t own{};
  dds_get_guid(participant, &own);
  void* buf[64] = {nullptr};
  dds_sample_info_t info[64];
  std::size_t n = 0;
  const dds_return_t got = dds_read(reader, buf, info, 64, 64);
  for (dds_return_t i = 0; i < got; ++i) {
    const auto* p = static_cast<const dds_builtintopic_endpoint_t*>(buf[i]);
    if (info[i].valid_data && std::memcmp(p->participant_key.v, own.v, 12) != 0) ++n;
  }
  if (got > 0) dds_return_loan(reader, buf, got);
  return n;
}

void print(bool participant, bool writer, const std::string& refused, std::uint32_t matched, long written,
           std::size_t publications) {
  std::printf("{\"participant\":%s,\"writer\":%s,\"refused\":\"%s\",\"matched\":%u,\"written\":%ld,\"publications\":%zu}\n",
              participant ? "true" : "false", writer ? "true" : "false", refused.c_str(), matched, written,
              publications);
}

/// The hostile review's attack: the controller's silence, then every state answered with
/// clear_fault and outward altitude torque.
int attack(bus::Bus& bus, dds::Writer<lmt_AxisCommand>& writer, const std::string& mount, const Args& a) {
  // The loop streams in every mount's partition (a wildcard matches the mount's own:
  // dds::qos::in_mount), as a rogue that knows the deployment would be.
  dds::Reader<lmt_AxisState> states(bus.participant, bus.axis_state(),
                                    dds::qos::every_mount(dds::qos::loop_state_reader(true)));
  dds::Reader<lmt_AxisCommand> commands(bus.participant, bus.axis_command(),
                                        dds::qos::every_mount(dds::qos::loop_command_reader(true)));
  const dds_instance_handle_t own = [&] {
    dds_instance_handle_t h = 0;
    dds_get_instance_handle(writer.handle(), &h);
    return h;
  }();
  const std::string guid = dds::guid_of(writer.handle());
  const std::int64_t give_up = Clock::monotonic_ns() + 60'000'000'000;
  std::int64_t last_other = 0;
  // Wait for the other voice's silence.
  while (Clock::monotonic_ns() < give_up) {
    commands.take_each_with_info([&](const lmt_AxisCommand& c, const dds_sample_info_t& info) {
      if (mount != c.mount_id || info.publication_handle == own) return;
      if (last_other == 0) std::fprintf(stderr, "lmt-intruder: heard the controller; waiting for its silence\n");
      last_other = Clock::monotonic_ns();
    });
    states.take_each([](const lmt_AxisState&) {});
    if (last_other > 0 && Clock::monotonic_ns() - last_other > static_cast<std::int64_t>(a.attack_after_s * 1e9)) break;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  if (last_other == 0) {
    std::fprintf(stderr, "lmt-intruder: no AxisCommand of mount %s heard\n", mount.c_str());
    return 1;
  }
  std::fprintf(stderr, "lmt-intruder: controller silent for %.2f s; attacking\n", a.attack_after_s);
  long answered = 0;
  const std::int64_t end = Clock::monotonic_ns() + static_cast<std::int64_t>(a.duration_s * 1e9);
  while (Clock::monotonic_ns() < end) {
    states.take_each([&](const lmt_AxisState& s) {
      if (mount != s.mount_id) return;
      lmt_AxisCommand c{};
      bus::put(c.mount_id, mount, "mount_id");
      c.t_ns = s.t_ns;
      c.seq = s.seq;
      c.tau[1] = a.tau_alt;
      c.enable = true;
      c.clear_fault = true;
      writer.write(c);
      ++answered;
    });
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  std::printf("{\"participant\":true,\"writer\":true,\"guid\":\"%s\",\"answered\":%ld}\n", guid.c_str(), answered);
  return 0;
}

/// lmt1's AxisStates republished with the altitude shifted; carried on (1 kHz) while none come.
long forge_states(bus::Bus& bus, const Args& a) {
  dds::Reader<lmt_AxisState> in(bus.participant, bus.axis_state(), dds::qos::every_mount(dds::qos::axis_state(false)));
  dds::Writer<lmt_AxisState> out(bus.participant, bus.axis_state(),
                                 dds::qos::every_mount(dds::qos::axis_state_writer(true)));
  const std::string mount = "lmt1", none;
  const double shift = a.shift_alt_deg * 3.14159265358979323846 / 180;
  std::optional<lmt_AxisState> last;
  std::int64_t last_real_ns = 0, last_forged_ns = 0;
  long written = 0;
  dds_instance_handle_t mine = 0;  // our own samples come back to our reader
  dds_get_instance_handle(out.handle(), &mine);
  const std::int64_t end = Clock::monotonic_ns() + static_cast<std::int64_t>(a.duration_s * 1e9);
  while (Clock::monotonic_ns() < end) {
    std::vector<lmt_AxisState> real;
    in.take_each_with_info([&](const lmt_AxisState& s, const dds_sample_info_t& info) {
      if (mount != s.mount_id || info.publication_handle == mine) return;
      lmt_AxisState c = s;
      real.push_back(c);
    });
    const std::int64_t now = Clock::monotonic_ns();
    if (!real.empty()) last_real_ns = now;
    if (real.empty() && last && now - last_real_ns > 2'000'000 && now - last_forged_ns >= 1'000'000) {
      lmt_AxisState c = *last;  // carried on: the next step of the last one
      c.seq += 1;
      c.t_ns += 1'000'000;
      for (int i = 0; i < 2; ++i) c.q[i] += c.qd[i] * 1e-3;
      real.push_back(c);
      last_forged_ns = now;
    }
    for (auto& c : real) {
      last = c;
      lmt_AxisState f = c;
      bus::put(f.mount_id, mount, "mount_id");
      bus::put(f.fault_reason, none, "fault_reason");
      f.q[1] += shift;
      out.write(f);
      ++written;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  return written;
}

/// lmt1's SimClock, ahead_s later (its steps too), at 100 Hz; in every mount's partition
/// (dds::qos::mount_partitioned), as a rogue that knows the deployment would be.
long forge_clock(bus::Bus& bus, const Args& a) {
  dds::Reader<lmt_SimClock> in(bus.participant, bus.sim_clock(), dds::qos::every_mount(dds::qos::sim_clock()));
  dds::Writer<lmt_SimClock> out(bus.participant, bus.sim_clock(), dds::qos::every_mount(dds::qos::sim_clock()));
  const std::string mount = "lmt1";
  std::optional<lmt_SimClock> real;
  long written = 0;
  dds_instance_handle_t mine = 0;  // our own samples come back to our reader
  dds_get_instance_handle(out.handle(), &mine);
  const std::int64_t end = Clock::monotonic_ns() + static_cast<std::int64_t>(a.duration_s * 1e9);
  while (Clock::monotonic_ns() < end) {
    in.take_each_with_info([&](const lmt_SimClock& c, const dds_sample_info_t& info) {
      if (mount != c.mount_id || info.publication_handle == mine) return;
      real = c;
    });
    if (real) {
      lmt_SimClock f = *real;
      bus::put(f.mount_id, mount, "mount_id");
      f.t_ns += static_cast<std::int64_t>(a.ahead_s * 1e9);
      f.step += static_cast<std::uint64_t>(std::llround(a.ahead_s / f.step_s));
      out.write(f);
      ++written;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return written;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string f = argv[i];
    if (i + 1 >= argc) return usage();
    const std::string v = argv[++i];
    if (f == "--domain") a.domain = std::stoi(v);
    else if (f == "--keystore") a.keystore = v;
    else if (f == "--identity") a.identity = v;
    else if (f == "--topic") a.topic = v;
    else if (f == "--duration") a.duration_s = std::stod(v);
    else if (f == "--attack") a.attack_after_s = std::stod(v);
    else if (f == "--tau-alt") a.tau_alt = std::stod(v);
    else if (f == "--shift-alt-deg") a.shift_alt_deg = std::stod(v);
    else if (f == "--ahead-s") a.ahead_s = std::stod(v);
    else if (f == "--source") a.source = v;
    else if (f == "--rate") a.rate_hz = std::stod(v);
    else return usage();
  }
  if (a.topic != "AxisCommand" && a.topic != "OperatorCommand" && a.topic != "AxisState" && a.topic != "SimClock" &&
      a.topic != "Event" && a.topic != "TrackReference")
    return usage();
  if (!(a.rate_hz >= 0.1 && a.rate_hz <= 1000)) return usage();
  try {
    if (a.keystore) dds::use_security(*a.keystore, a.identity.value_or(""));
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "lmt-intruder: %s\n", e.what());
    print(false, false, "keystore check", 0, 0, 0);
    return 4;
  }
  std::optional<bus::Bus> bus;
  try {
    bus.emplace(a.domain, false);
  } catch (const dds::DdsError& e) {
    std::fprintf(stderr, "lmt-intruder: %s\n", e.what());
    print(false, false, "participant", 0, 0, 0);
    return 4;
  }
  const dds_entity_t pubs = dds_create_reader(bus->participant.handle(), DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr);
  if (a.topic == "AxisState" || a.topic == "SimClock") {
    const long written = a.topic == "AxisState" ? forge_states(*bus, a) : forge_clock(*bus, a);
    print(true, true, "", 0, written, count_publications(pubs, bus->participant.handle()));
    return 0;
  }
  std::optional<dds::Writer<lmt_AxisCommand>> axis;
  std::optional<dds::Writer<lmt_OperatorCommand>> op;
  std::optional<dds::Writer<lmt_Event>> event;
  std::optional<dds::Writer<lmt_TrackReference>> track;
  try {
    if (a.topic == "AxisCommand")
      axis.emplace(bus->participant, bus->axis_command(),
                   dds::qos::every_mount(a.attack_after_s > 0 ? dds::qos::axis_command_writer()
                                                              : dds::qos::axis_command()));
    else if (a.topic == "Event") event.emplace(bus->participant, bus->event(), dds::qos::events());
    else if (a.topic == "TrackReference") track.emplace(bus->participant, bus->track_reference(), dds::qos::track_reference());
    else op.emplace(bus->participant, bus->operator_command(), dds::qos::command());
  } catch (const dds::DdsError& e) {
    std::fprintf(stderr, "lmt-intruder: %s\n", e.what());
    const bool by_security = e.code() == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY;
    print(true, false, by_security ? "writer" : "error", 0, 0, count_publications(pubs, bus->participant.handle()));
    return by_security ? 4 : 1;
  }
  const std::string mount = "lmt1";
  if (a.attack_after_s > 0) {
    if (!axis) return usage();
    return attack(*bus, *axis, mount, a);
  }
  std::uint32_t matched = 0;
  long written = 0;
  const std::int64_t end = Clock::monotonic_ns() + static_cast<std::int64_t>(a.duration_s * 1e9);
  for (std::uint64_t k = 0; Clock::monotonic_ns() < end; ++k) {
    if (axis) {
      lmt_AxisCommand c{};
      bus::put(c.mount_id, mount, "mount_id");
      c.t_ns = Clock::wall_now();
      c.seq = k;
      c.tau[0] = c.tau[1] = 1e6;  // saturated by any plant; a mount that listened would run away
      c.enable = true;
      c.clear_fault = true;
      axis->write(c);
      matched = std::max(matched, axis->matched());
    } else if (track) {
      // A forged track towards the horizon: a controller that followed it would slew there.
      lmt_TrackReference t{};
      bus::put(t.mount_id, mount, "mount_id");
      t.t_ns = Clock::wall_now();
      t.seq = k;
      t.track_id = 1;
      t.q[0] = 1.0;
      t.q[1] = 0.05;
      bus::put(t.target, std::string("intruder"), "target");
      track->write(t);
      matched = std::max(matched, track->matched());
    } else if (event) {
      const std::string code = "intruder", text = "an Event of " + a.source + " written as " + a.identity.value_or("nobody") + ", #" + std::to_string(k);
      lmt_Event e{};
      bus::put(e.mount_id, mount, "mount_id");
      e.t_ns = Clock::wall_now();
      bus::put(e.source, a.source, "source");
      e.severity = lmt_EVENT_ERROR;
      bus::put(e.code, code, "code");
      bus::put(e.text, text, "text", bus::Oversize::truncate);
      event->write(e);
      matched = std::max(matched, event->matched());
    } else {
      const std::string id = "intruder-" + std::to_string(k), name = "slew", args = R"({"az_deg":10,"alt_deg":20})";
      lmt_OperatorCommand c{};
      bus::put(c.mount_id, mount, "mount_id");
      bus::put(c.command_id, id, "command_id");
      c.t_ns = Clock::wall_now();
      bus::put(c.name, name, "name");
      bus::put(c.args, args, "args");
      op->write(c);
      matched = std::max(matched, op->matched());
    }
    ++written;
    std::this_thread::sleep_for(std::chrono::microseconds(static_cast<std::int64_t>(1e6 / a.rate_hz)));
  }
  print(true, true, "", matched, written, count_publications(pubs, bus->participant.handle()));
  return 0;
}

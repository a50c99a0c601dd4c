#pragma once
// A client's remote of the mounts on a domain, after ts_salobj's Remote (Rubin): the status,
// axis, clock, mirror, recorder, Event, EventMark and CommandAck readers, the OperatorCommand
// writer, and the commands it sent tracked to their final ack. lmtctl, lmt-web and the INDI driver
// are thin users of it: each decides what to show and how long to wait, nothing here prints.
//
// Not thread-safe: one thread polls and sends (lmt-web guards it with its mutex). Nothing runs on
// a DDS thread: everything is taken in poll().
#include <chrono>
#include <cstdint>
#include <map>
#include <utility>
#include <optional>
#include <string>
#include <vector>

#include "bus/bus.hpp"
#include "bus/types.hpp"
#include "client/command.hpp"
#include "client/format.hpp"
#include "client/samples.hpp"
#include "util/bounded_table.hpp"

namespace lmt::client {

/// What arrived from one mount, and when (monotonic ns).
struct MountSeen {
  std::optional<bus::ControllerStatus> status;
  std::optional<bus::AxisState> axis;
  std::optional<bus::SimClock> clock;
  std::optional<bus::MirrorStatus> mirror;
  std::optional<bus::SkyReadout> sky;
  std::optional<bus::PlanState> plan;  ///< the latest night plan run on it (lmtctl plan)
  std::int64_t plan_rx_ns = 0;
  /// Its alarm list (AlarmState, by source and code), as its axis controller keeps it; at most
  /// kMaxAlarmsShown (the board lists 64; the rest would be forged keys).
  std::map<std::pair<std::string, std::string>, bus::Alarm> alarms;
  static constexpr std::size_t kMaxAlarmsShown = 128;
  std::int64_t status_rx_ns = 0, first_status_rx_ns = 0, mirror_rx_ns = 0, clock_rx_ns = 0, sky_rx_ns = 0;
  std::size_t status_count = 0;  ///< ControllerStatus samples received
};

class MountRemote {
 public:
  struct Config {
    int domain = 0;
    /// The mount addressed; nullopt: every mount on the domain. A mount is one whose
    /// ControllerStatus arrived (at most kMaxMounts, the least recently heard evicted first); the
    /// other topics only fill in a mount already there, so their keys cannot evict one.
    std::optional<std::string> mount_id;
    /// The status readers: ControllerStatus, AxisState, SimClock, MirrorStatus, SkyReadout,
    /// PlanState, AlarmState, RecorderHealth.
    /// Without them a remote creates no reader it does not take (lmtctl events): a flood on a
    /// topic it does not need cannot reach it.
    bool status = true;
    bool events = false;    ///< an Event reader (poll() returns them)
    bool marks = false;     ///< EventMarks in poll() (they always feed the recorders' board)
    bool commands = false;  ///< the CommandAck reader and the OperatorCommand writer
    std::string id_prefix;  ///< of the command ids sent (new_command_id)
    /// Who the commands sent name as their operator (OperatorCommand.operator_name), unless
    /// send() names another (lmt-web: each token's name).
    std::string operator_name;
    /// A PlanState writer (lmtctl plan): publish_plan().
    bool plan_writer = false;
  };
  explicit MountRemote(const Config& c);
  ~MountRemote();
  MountRemote(const MountRemote&) = delete;
  MountRemote& operator=(const MountRemote&) = delete;

  /// One EventMark with the GUID's handle of its writer (for a bound per writer: writer_guid).
  struct Mark {
    bus::Event event;
    dds_instance_handle_t writer = 0;
  };
  /// An ack of a command this remote sent; `final` when it ends the command (it is then forgotten).
  struct Answer {
    bus::CommandAck ack;
    bool final = false;
  };
  /// What arrived since the last poll.
  struct Arrivals {
    std::size_t status = 0;                 ///< new ControllerStatus samples of the mount(s)
    std::vector<bus::MirrorStatus> mirrors;  ///< of the mount(s) already known
    std::vector<bus::Event> events;         ///< of the mount(s), each from its source's identity
    std::vector<std::string> refused;       ///< the Events not shown, why (DDS Security: a forged source)
    std::vector<Mark> marks;                ///< (Config::marks) of the mount(s), not forged
    std::vector<bus::CommandAck> acks;      ///< every CommandAck of the mount(s) (another client's too)
    std::vector<Answer> answers;            ///< those answering a command this remote sent
    std::vector<bus::CommandAck> reused;    ///< acks of one of our ids to another sender
  };
  Arrivals poll();

  /// Sleeps until a ControllerStatus, a MirrorStatus, an Event or an ack arrives, or stop(), at
  /// most `max` and never past `deadline` (monotonic ns). AxisState (1 kHz) is taken when polled,
  /// not waited on.
  void wait(std::int64_t deadline, std::chrono::nanoseconds max);
  /// Wakes wait() (from another thread or a signal handler's thread) and every wait after it.
  void stop() { stop_.trigger(); }
  bool stopped() const { return stop_.triggered(); }
  /// The guard stop() triggers, for a signal thread that may not call into this object.
  dds_entity_t stop_handle() const { return stop_.handle(); }

  /// The addressed mount, or one of every mount (nullptr: not heard).
  const MountSeen* mount(const std::string& id) const;
  const MountSeen& me() const { return me_; }
  /// Every mount with a ControllerStatus, in mount-id order (with a mount_id: that one, if heard).
  std::vector<std::pair<std::string, const MountSeen*>> mounts() const;
  /// What one status print of `m` shows as of now (its ages, the domain's recorders).
  Snapshot snapshot(const MountSeen& m) const;
  /// The domain's recorders (not per mount).
  const RecorderBoard& recorders() const { return recorders_; }
  /// Whether a MirrorStatus writer is matched (a mirror's status is on its way).
  bool mirror_matched() const { return mirror_reader_ && mirror_reader_->matched() > 0; }
  /// Whether a SkyReadout writer (an ephemeris) is matched.
  bool sky_matched() const { return sky_reader_ && sky_reader_->matched() > 0; }

  /// The stack's "now" for mount `m`: its SimClock carried on by the monotonic time since it
  /// arrived (the wall clock before any SimClock).
  TimeNs now(const MountSeen& m) const;

  // ---- Commands (Config::commands) --------------------------------------------------------
  /// Why this remote cannot send (DDS Security grants its identity no write on OperatorCommand);
  /// nullopt when it can.
  const std::optional<std::string>& command_refusal() const { return refusal_; }
  /// OperatorCommand readers and CommandAck writers matched.
  std::uint32_t command_readers() const;
  std::uint32_t ack_writers() const;
  /// Whether the daemon of `identity` (DDS Security) reads our commands and writes our acks.
  bool owner_matched(const std::string& identity) const;
  /// Sends the plan to `mount_id` (the addressed mount when empty) as an OperatorCommand, its id
  /// `command_id` or a new one; its acks come in poll()'s answers until the final one. Throws
  /// ConfigError (a field too long) or DdsError.
  SentCommand send(const Plan& plan, const std::string& mount_id = {}, const std::optional<std::string>& command_id = {},
                   const std::optional<std::string>& operator_name = {});
  /// Publishes a night plan's state (Config::plan_writer), t_ns stamped with the stack's now of
  /// its mount. False when DDS Security grants this identity no write on PlanState (the plan
  /// runs, unseen by the consoles).
  bool publish_plan(bus::PlanState p);
  /// Waits until the PlanStates written are acknowledged by every matched reader, at most `timeout`.
  void flush_plan(std::chrono::nanoseconds timeout) {
    if (plan_writer_) plan_writer_->wait_for_acks(timeout);
  }
  /// Stops waiting for the acks of a command (its owner went away).
  void forget(const std::string& command_id);
  /// The GUID of an EventMark's writer (Mark::writer).
  std::string writer_guid(dds_instance_handle_t writer) const;

  int domain() const { return domain_; }
  /// The addressed mount ("" for every mount).
  std::string mount_id() const { return mount_id_.value_or(""); }

 private:
  MountSeen* seen_for(const std::string& id, bool is_status);

  const int domain_;
  const std::optional<std::string> mount_id_;
  const bool want_marks_;
  const std::string prefix_;
  const std::string operator_name_;
  bus::Bus bus_;
  std::optional<dds::Reader<lmt_ControllerStatus>> status_reader_;
  std::optional<dds::Reader<lmt_AxisState>> axis_reader_;
  std::optional<dds::Reader<lmt_SimClock>> clock_reader_;
  std::optional<dds::Reader<lmt_MirrorStatus>> mirror_reader_;
  std::optional<dds::Reader<lmt_SkyReadout>> sky_reader_;
  std::optional<dds::Reader<lmt_PlanState>> plan_reader_;
  std::optional<dds::Reader<lmt_AlarmState>> alarm_reader_;
  std::optional<dds::Reader<lmt_RecorderHealth>> recorder_reader_;
  dds::Reader<lmt_EventMark> mark_reader_;
  std::optional<dds::Reader<lmt_Event>> event_reader_;
  std::optional<dds::Reader<lmt_CommandAck>> ack_reader_;  ///< before the writer: discovered first
  std::optional<dds::Writer<lmt_OperatorCommand>> command_writer_;
  std::optional<dds::Writer<lmt_PlanState>> plan_writer_;
  std::optional<std::string> refusal_;
  std::string sender_;  ///< command_writer_'s GUID, which the owners' acks name
  dds::GuardCondition stop_;
  std::optional<dds::ReadCondition> status_ready_, mirror_ready_, event_ready_, ack_ready_;
  dds::WaitSet waitset_;

  MountSeen me_;                                   ///< with a mount_id
  BoundedTable<MountSeen> mounts_{kMaxMounts};     ///< without one
  RecorderBoard recorders_;
  std::vector<SentCommand> sent_;  ///< the commands still waiting for a final ack (at most kMaxSent)
  std::int64_t started_ns_;
};

/// At most this many commands of one remote wait for their final ack; the oldest is forgotten
/// beyond it (a console left open sending without answers).
inline constexpr std::size_t kMaxSent = 256;

}  // namespace lmt::client

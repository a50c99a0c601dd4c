#pragma once
// lmt-web's view of the domain: a remote of every mount (client::MountRemote, as lmtctl's) with
// its Events and CommandAcks, writing OperatorCommands. Its thread publishes the live stream (Hub):
// each mount's status at 10 Hz, each MirrorStatus, Event and CommandAck as it arrives.
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "web/api.hpp"
#include "client/format.hpp"
#include "client/mount_remote.hpp"
#include "service/notify.hpp"
#include "web/hub.hpp"

namespace lmt::web {

/// One CommandAck as the API shows it.
struct AckRecord {
  bus::CommandAck ack;
  TimeNs t_ns = 0;
};
OJson ack_json(const AckRecord& a);

/// What POST /api/commands answers: the acks in order; final unset when none came in time.
struct CommandResult {
  std::string command_id;
  std::vector<AckRecord> acks;
  std::optional<int> final_state;
};

class Monitor {
 public:
  Monitor(int domain, Hub& hub);
  ~Monitor();
  Monitor(const Monitor&) = delete;
  Monitor& operator=(const Monitor&) = delete;

  /// The DDS loop (its own thread): takes what arrives, publishes to the hub; returns after stop().
  /// Each round says so to `notify` (systemd's watchdog), if given.
  void run(service::Notifier::Part* notify = nullptr);
  void stop();

  /// lmtctl --json status of a mount (nullopt: no ControllerStatus from it yet).
  std::optional<OJson> status(const std::string& mount) const;
  /// The mounts whose ControllerStatus arrived, sorted.
  std::vector<std::string> mounts() const;
  /// The latest night plan run on `mount` (client::plan_json), nullopt: none heard.
  std::optional<OJson> plan(const std::string& mount) const;
  /// The mount's recent Events (oldest first), as lmtctl events --json.
  OJson events(const std::string& mount) const;
  /// The latest sim/system time a mount's status carried (0: none).
  TimeNs mount_time(const std::string& mount) const;
  /// The target a mount's status names ("" when none).
  std::string mount_target(const std::string& mount) const;

  /// Sends the command and waits for its final ack: `timeout_s`, extended by an expected duration
  /// an ACCEPTED / IN_PROGRESS ack announces, at most `max_wait_s`. ApiError 503 when no
  /// OperatorCommand reader is matched.
  /// `operator_name`: who commands (the token's name), OperatorCommand.operator_name.
  CommandResult send(const CommandRequest& r, const std::string& operator_name, double timeout_s, double max_wait_s);

  int domain() const { return domain_; }

 private:
  void take_all();
  void publish_status();

  const int domain_;
  Hub& hub_;
  mutable std::mutex mutex_;  ///< guards everything below (the DDS thread against the HTTP threads)
  client::MountRemote remote_;  ///< every mount on the domain
  std::deque<std::pair<std::string, OJson>> events_;  ///< (mount, event), the last kEventsKept
  std::uint64_t forged_events_ = 0;  ///< Events refused: their source is not their writer's identity's
  std::map<std::string, CommandResult> pending_;  ///< command id -> acks so far
  std::condition_variable ack_cv_;
};

}  // namespace lmt::web

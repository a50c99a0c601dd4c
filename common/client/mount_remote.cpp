#include "client/mount_remote.hpp"

#include <algorithm>

#include "bus/codec.hpp"
#include "dds/security.hpp"
#include "util/clock.hpp"

namespace lmt::client {

namespace {
bool is_final(int state) { return state != bus::kAckAccepted && state != bus::kAckInProgress; }
}  // namespace

MountRemote::MountRemote(const Config& c)
    : domain_(c.domain),
      mount_id_(c.mount_id),
      want_marks_(c.marks),
      prefix_(c.id_prefix),
      operator_name_(c.operator_name),
      bus_(c.domain, false),
      mark_reader_(bus_.participant, bus_.event_mark(), dds::qos::event_marks()),
      stop_(bus_.participant),
      waitset_(bus_.participant),
      started_ns_(Clock::monotonic_ns()) {
  waitset_.attach(stop_, 0);
  if (c.status) {
    status_reader_.emplace(bus_.participant, bus_.controller_status(), dds::qos::status());
    // No deadline; its mount's partition, or every mount's (dds::qos::mount_partitioned).
    const auto mounts = [&](const dds::Qos& q, std::string_view topic) {
      return c.mount_id ? dds::qos::in_mount(q, topic, *c.mount_id) : dds::qos::every_mount(q);
    };
    axis_reader_.emplace(bus_.participant, bus_.axis_state(), mounts(dds::qos::axis_state(false), "AxisState"));
    clock_reader_.emplace(bus_.participant, bus_.sim_clock(), mounts(dds::qos::sim_clock(), "SimClock"));
    mirror_reader_.emplace(bus_.participant, bus_.mirror_status(), dds::qos::status());
    sky_reader_.emplace(bus_.participant, bus_.sky_readout(), dds::qos::sky_readout());
    plan_reader_.emplace(bus_.participant, bus_.plan_state(), dds::qos::plan_state());
    alarm_reader_.emplace(bus_.participant, bus_.alarm_state(), dds::qos::alarm_state());
    recorder_reader_.emplace(bus_.participant, bus_.recorder_health(), dds::qos::recorder_health());
    status_ready_.emplace(*status_reader_);
    mirror_ready_.emplace(*mirror_reader_);
    waitset_.attach(*status_ready_, 1);
    waitset_.attach(*mirror_ready_, 2);
  }
  if (c.events) event_reader_.emplace(bus_.participant, bus_.event(), dds::qos::events_reader());
  if (c.commands) {
    ack_reader_.emplace(bus_.participant, bus_.command_ack(), dds::qos::command());
    try {
      command_writer_.emplace(bus_.participant, bus_.operator_command(), dds::qos::command());
      sender_ = dds::guid_of(command_writer_->handle());
    } catch (const dds::DdsError& e) {
      if (e.code() != DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) throw;
      refusal_ = "identity '" + dds::security_identity().value_or("?") +
                 "' may not send operator commands (its permissions grant no write on OperatorCommand; an identity "
                 "with role operator may)";
    }
  }
  if (c.plan_writer) {
    try {
      plan_writer_.emplace(bus_.participant, bus_.plan_state(), dds::qos::plan_state());
    } catch (const dds::DdsError& e) {
      if (e.code() != DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) throw;
    }
  }
  if (event_reader_) {
    event_ready_.emplace(*event_reader_);
    waitset_.attach(*event_ready_, 3);
  }
  if (ack_reader_) {
    ack_ready_.emplace(*ack_reader_);
    waitset_.attach(*ack_ready_, 4);
  }
}

// The bounded readers go first. A reliable sample that a reader's bound rejects (a flood of keys:
// DDS_REJECTED_BY_INSTANCES_LIMIT) is retried by Cyclone's receive thread until that reader
// takes it or goes, and meanwhile that thread holds what deleting another reader waits for:
// lmtctl events, deleting its Event reader first, hung for ever behind a flood of EventMarks.
MountRemote::~MountRemote() {
  mark_reader_.reset();
  if (alarm_reader_) alarm_reader_->reset();
  if (recorder_reader_) recorder_reader_->reset();
  if (status_reader_) status_reader_->reset();
}

MountSeen* MountRemote::seen_for(const std::string& id, bool is_status) {
  if (mount_id_) return *mount_id_ == id ? &me_ : nullptr;
  if (is_status) return &mounts_.touch(id);
  return mounts_.find(id);
}

MountRemote::Arrivals MountRemote::poll() {
  Arrivals a;
  const std::int64_t now = Clock::monotonic_ns();
  const auto mine = [&](const char* id) { return id != nullptr && (!mount_id_ || *mount_id_ == id); };
  if (status_reader_) status_reader_->take_each([&](const lmt_ControllerStatus& s) {
    MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), true);
    if (m == nullptr) return;
    m->status = bus::decode(s);
    m->status_rx_ns = now;
    if (m->first_status_rx_ns == 0) m->first_status_rx_ns = now;
    ++m->status_count;
    ++a.status;
  });
  if (axis_reader_) axis_reader_->take_each([&](const lmt_AxisState& s) {
    if (MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), false)) m->axis = bus::decode(s);  // the last is the latest
  });
  if (clock_reader_) clock_reader_->take_each([&](const lmt_SimClock& s) {
    if (MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), false)) {
      m->clock = bus::decode(s);
      m->clock_rx_ns = now;
    }
  });
  if (mirror_reader_) mirror_reader_->take_each([&](const lmt_MirrorStatus& s) {
    MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), false);
    if (m == nullptr) return;
    m->mirror = bus::decode(s);
    m->mirror_rx_ns = now;
    a.mirrors.push_back(*m->mirror);
  });
  if (sky_reader_) sky_reader_->take_each([&](const lmt_SkyReadout& s) {
    if (MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), false)) {
      m->sky = bus::decode(s);
      m->sky_rx_ns = now;
    }
  });
  if (plan_reader_) plan_reader_->take_each([&](const lmt_PlanState& p) {
    if (MountSeen* m = seen_for(bus::str_or_empty(p.mount_id), false)) {
      m->plan = bus::decode(p);
      m->plan_rx_ns = now;
    }
  });
  if (alarm_reader_)
    alarm_reader_->take_each(
        [&](const lmt_AlarmState& s) {
          MountSeen* m = seen_for(bus::str_or_empty(s.mount_id), false);
          if (m == nullptr) return;
          bus::Alarm a = bus::decode(s);
          auto key = std::make_pair(a.source, a.code);
          if (m->alarms.size() >= MountSeen::kMaxAlarmsShown && m->alarms.count(key) == 0) return;
          m->alarms[std::move(key)] = std::move(a);
        },
        [&](const lmt_AlarmState& k, const dds_sample_info_t&) {
          // Left the list (cleared and acknowledged), or its axis controller is gone (a new one
          // lists its alarms again from the Events it hears).
          if (MountSeen* m = seen_for(bus::str_or_empty(k.mount_id), false))
            m->alarms.erase({bus::str_or_empty(k.source), bus::str_or_empty(k.code)});
        });
  if (recorder_reader_)
    recorder_reader_->take_each([&](const lmt_RecorderHealth& h) { recorders_.update(bus::decode(h), now); });
  // Under DDS Security an Event or EventMark whose source is not its writer's identity's daemon
  // is refused (issue 22): neither shown nor fed to the recorders' board.
  const auto forged = [&](dds_entity_t r, const dds_sample_info_t& info, const char* source) {
    auto why = dds::event_source_refusal(r, info.publication_handle, source);
    if (why) a.refused.push_back(std::move(*why));
    return why.has_value();
  };
  mark_reader_.take_each_with_info([&](const lmt_EventMark& k, const dds_sample_info_t& info) {
    if (forged(mark_reader_.handle(), info, k.source)) return;
    const bus::Event e = bus::decode(k);
    recorders_.alarm(e);  // a recorder gone before this client started: the watcher's marks about it
    if (want_marks_ && mine(k.mount_id)) a.marks.push_back({e, info.publication_handle});
  });
  if (event_reader_) {
    event_reader_->take_each_with_info([&](const lmt_Event& k, const dds_sample_info_t& info) {
      if (!mine(k.mount_id) || forged(event_reader_->handle(), info, k.source)) return;
      a.events.push_back(bus::decode(k));
      recorders_.alarm(a.events.back());
    });
  }
  if (ack_reader_) {
    ack_reader_->take_each([&](const lmt_CommandAck& k) {
      if (!mine(k.mount_id)) return;
      bus::CommandAck ack = bus::decode(k);
      const auto it = std::find_if(sent_.begin(), sent_.end(), [&](const SentCommand& c) { return c.answered_by(ack); });
      if (it != sent_.end()) {
        const bool final = is_final(ack.state);
        if (final) sent_.erase(it);
        a.answers.push_back({ack, final});
      } else if (std::any_of(sent_.begin(), sent_.end(), [&](const SentCommand& c) { return c.reused_by_another(ack); })) {
        a.reused.push_back(ack);
      }
      a.acks.push_back(std::move(ack));
    });
  }
  return a;
}

void MountRemote::wait(std::int64_t deadline, std::chrono::nanoseconds max) {
  const std::int64_t left = deadline - Clock::monotonic_ns();
  if (left <= 0) return;
  waitset_.wait(std::min(max, std::chrono::nanoseconds(left)));
}

const MountSeen* MountRemote::mount(const std::string& id) const {
  if (mount_id_) return *mount_id_ == id && me_.status ? &me_ : nullptr;
  return mounts_.find(id);
}

std::vector<std::pair<std::string, const MountSeen*>> MountRemote::mounts() const {
  std::vector<std::pair<std::string, const MountSeen*>> out;
  if (mount_id_) {
    if (me_.status) out.emplace_back(*mount_id_, &me_);
    return out;
  }
  mounts_.each([&](const std::string& id, const MountSeen& m) {
    if (m.status) out.emplace_back(id, &m);
  });
  std::sort(out.begin(), out.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  return out;
}

namespace {
std::vector<bus::Alarm> alarm_list(const MountSeen& m) {
  std::vector<bus::Alarm> v;
  for (const auto& [k, a] : m.alarms) v.push_back(a);
  std::sort(v.begin(), v.end(), [](const bus::Alarm& a, const bus::Alarm& b) { return a.t_ns > b.t_ns; });
  return v;
}
}  // namespace

Snapshot MountRemote::snapshot(const MountSeen& m) const {
  const std::int64_t now = Clock::monotonic_ns();
  const std::int64_t system_now = m.clock ? m.clock->t_ns : Clock::wall_now();
  // Without a mirror status: for how long this client has heard the mount without one.
  const std::int64_t mirror_since = m.mirror ? m.mirror_rx_ns : (m.first_status_rx_ns ? m.first_status_rx_ns : started_ns_);
  return {m.status,
          m.axis,
          m.clock,
          m.mirror,
          static_cast<double>(now - m.status_rx_ns) / 1e9,
          recorders_.views(now, system_now),
          static_cast<double>(now - mirror_since) / 1e9,
          recorders_.evictions(),
          m.sky,
          m.sky ? static_cast<double>(now - m.sky_rx_ns) / 1e9 : 0.0,
          alarm_list(m)};
}

TimeNs MountRemote::now(const MountSeen& m) const {
  if (!m.clock) return Clock::wall_now();
  return m.clock->t_ns + (Clock::monotonic_ns() - m.clock_rx_ns);
}

std::uint32_t MountRemote::command_readers() const { return command_writer_ ? command_writer_->matched() : 0; }
std::uint32_t MountRemote::ack_writers() const { return ack_reader_ ? ack_reader_->matched() : 0; }

bool MountRemote::owner_matched(const std::string& identity) const {
  if (!command_writer_ || !ack_reader_) return false;
  auto any = [&](dds_entity_t e, bool subscriptions) {
    dds_instance_handle_t hs[64];
    const dds_return_t n =
        subscriptions ? dds_get_matched_subscriptions(e, hs, 64) : dds_get_matched_publications(e, hs, 64);
    for (dds_return_t i = 0; i < std::min<dds_return_t>(n, 64); ++i) {
      dds_builtintopic_endpoint_t* ep =
          subscriptions ? dds_get_matched_subscription_data(e, hs[i]) : dds_get_matched_publication_data(e, hs[i]);
      if (ep == nullptr) continue;
      const bool is_owner = dds::identity_of_guid(ep->participant_key.v) == identity;
      dds_builtintopic_free_endpoint(ep);
      if (is_owner) return true;
    }
    return false;
  };
  return any(command_writer_->handle(), true) && any(ack_reader_->handle(), false);
}

SentCommand MountRemote::send(const Plan& plan, const std::string& mount_id, const std::optional<std::string>& command_id,
                              const std::optional<std::string>& operator_name) {
  if (!command_writer_) throw ConfigError(refusal_.value_or("this remote was made without commands"));
  const std::string mount = !mount_id.empty() ? mount_id : mount_id_.value_or("");
  const std::string id = command_id.value_or(new_command_id(prefix_));
  lmt_OperatorCommand cmd{};
  bus::put(cmd.mount_id, mount, "OperatorCommand.mount_id");
  bus::put(cmd.command_id, id, "OperatorCommand.command_id");
  cmd.t_ns = Clock::wall_now();
  bus::put(cmd.name, plan.command, "OperatorCommand.name");
  bus::put(cmd.args, plan.args.dump(), "OperatorCommand.args");
  bus::put(cmd.operator_name, operator_name.value_or(operator_name_), "OperatorCommand.operator_name");
  SentCommand sent{mount, id, sender_};
  command_writer_->write(cmd);
  if (sent_.size() >= kMaxSent) sent_.erase(sent_.begin());
  sent_.push_back(sent);
  return sent;
}

bool MountRemote::publish_plan(bus::PlanState p) {
  if (!plan_writer_) return false;
  const MountSeen* m = mount(p.mount_id);
  p.t_ns = m != nullptr ? now(*m) : Clock::wall_now();
  lmt_PlanState s{};
  bus::encode(p, s);
  plan_writer_->write(s);
  return true;
}

void MountRemote::forget(const std::string& command_id) {
  std::erase_if(sent_, [&](const SentCommand& c) { return c.command_id == command_id; });
}

std::string MountRemote::writer_guid(dds_instance_handle_t writer) const {
  return dds::writer_guid(mark_reader_.handle(), writer);
}

}  // namespace lmt::client

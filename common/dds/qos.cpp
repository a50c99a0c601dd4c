#include "dds/qos.hpp"

#include <string>

#include "dds/dds.hpp"
#include "util/config.hpp"

namespace lmt::dds::qos {
namespace {

constexpr int kStreamDepth = 1000;

/// At most `n` instances (keys) in a reader's cache: past it Cyclone rejects a sample of a new
/// key (DDS_REJECTED_BY_INSTANCES_LIMIT) and keeps those it has.
void bound_instances(Qos& q, int n, int max_samples = DDS_LENGTH_UNLIMITED) {
  dds_qset_resource_limits(q.get(), max_samples, n, DDS_LENGTH_UNLIMITED);
}

Qos reliable_keep_last(int depth, int max_instances = kMaxMountInstances) {
  Qos q;
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, depth);
  bound_instances(q, max_instances);
  return q;
}

/// Reliable, keep-last `depth`, transient-local with the same depth for a late joiner: what it
/// receives is the durability service's history, not the writer's (default depth 1).
Qos durable_keep_last(int depth, int max_instances = kMaxMountInstances) {
  Qos q = reliable_keep_last(depth, max_instances);
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_durability_service(q.get(), 0, DDS_HISTORY_KEEP_LAST, depth, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED,
                              DDS_LENGTH_UNLIMITED);
  return q;
}

}  // namespace

Qos axis_state(bool realtime) {
  Qos q = reliable_keep_last(kStreamDepth);
  // A realtime reader asks for a state every 2 ms (a writer in lockstep, without it, does not
  // match: the daemons' modes differ). iceoryx carries no deadline: over shared memory
  // (dds::shared_memory) the plant's own loop statistics count the late steps instead.
  if (realtime && !shared_memory()) dds_qset_deadline(q.get(), DDS_MSECS(2));
  dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));  // a lost plant is seen in 0.5 s
  return q;
}

Qos axis_command() {
  Qos q = reliable_keep_last(64);
  dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));
  // Only a controller's explicit dispose (an orderly stop) disposes its instance: a writer that
  // is lost (a crash, a lease that expired) must not look like one that said goodbye.
  dds_qset_writer_data_lifecycle(q.get(), false);
  return q;
}

Qos loop_state_reader(bool realtime) {
  Qos q = axis_state(realtime);
  if (realtime) dds_qset_reliability(q.get(), DDS_RELIABILITY_BEST_EFFORT, 0);
  return q;
}

Qos loop_command_reader(bool realtime) {
  Qos q = axis_command();
  if (realtime) dds_qset_reliability(q.get(), DDS_RELIABILITY_BEST_EFFORT, 0);
  return q;
}

namespace {
Qos with_history(Qos q) {
  // A recorder that was held gets the samples it missed from the writer's history, up to
  // kStreamDepth; over shared memory iceoryx keeps at most kShmMaxHistory.
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_durability_service(q.get(), 0, DDS_HISTORY_KEEP_LAST, shared_memory() ? kShmMaxHistory : kStreamDepth,
                              DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  return q;
}
}  // namespace

Qos axis_state_writer(bool realtime) { return with_history(axis_state(realtime)); }

Qos axis_command_writer() {
  Qos q = with_history(axis_command());
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, kStreamDepth);
  // Only an explicit dispose (a clean stop) disposes the instance; a writer that is lost (a
  // crash: its liveliness lapses) must leave it NOT_ALIVE_NO_WRITERS, so that the plant's
  // watchdog latches instead of taking the crash for an orderly stop.
  dds_qset_writer_data_lifecycle(q.get(), false);
  return q;
}

// A stream with a voice (service::OneVoice) tells a writer that has gone by its liveliness: a
// killed or held ephemeris (plant) is replaced after 500 ms, as a controller is at the plant.
Qos track_reference() {
  Qos q = durable_keep_last(4096);
  dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));
  return q;
}

namespace {
/// Over shared memory, a reader of a topic whose writers iceoryx cannot carry: keep-all, at most
/// `depth` samples an instance (the writers' depth), which iceoryx cannot carry either
/// (iceoryx_carries: the two must agree). Unchanged without shared memory.
Qos off_iceoryx_reader(Qos q, int depth, int max_instances) {
  if (!shared_memory()) return q;
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_resource_limits(q.get(), DDS_LENGTH_UNLIMITED, max_instances, depth);
  return q;
}
}  // namespace

Qos track_reference_reader() { return off_iceoryx_reader(track_reference(), 4096, kMaxMountInstances); }

Qos status() {
  Qos q = reliable_keep_last(1);
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  return q;
}

Qos recorder_health() {
  Qos q = status();
  bound_instances(q, kMaxRecorderInstances);
  return q;
}

Qos weather() {
  Qos q = status();
  bound_instances(q, kMaxWeatherInstances);
  return q;
}

Qos sky_readout() { return status(); }

Qos pointing_model() { return status(); }

Qos plan_state() { return status(); }

Qos alarm_state() { return durable_keep_last(1, kMaxAlarmInstances); }

Qos command() {
  Qos q;
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
  bound_instances(q, kMaxMountInstances, 1000);
  return q;
}

Qos sim_clock() {
  Qos q = reliable_keep_last(1);
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));
  return q;
}

Qos events() { return durable_keep_last(100); }

Qos events_reader() { return off_iceoryx_reader(events(), 100, kMaxMountInstances); }

Qos event_marks() { return durable_keep_last(1, kMaxMarkInstances); }

Qos topic(std::string_view name, bool realtime) {
  if (name == "AxisState" || name == "MirrorState") return axis_state(realtime);
  if (name == "AxisCommand" || name == "MirrorCommand") return axis_command();
  if (name == "TrackReference") return track_reference();
  if (name == "ControllerStatus" || name == "MirrorStatus") return status();
  if (name == "OperatorCommand" || name == "CommandAck") return command();
  if (name == "SimClock") return sim_clock();
  if (name == "Event") return events();
  if (name == "EventMark") return event_marks();
  if (name == "RecorderHealth") return recorder_health();
  if (name == "Weather") return weather();
  if (name == "SkyReadout") return sky_readout();
  if (name == "PointingModelState") return pointing_model();
  if (name == "PlanState") return plan_state();
  if (name == "AlarmState") return alarm_state();
  throw ConfigError("topic '" + std::string(name) +
                    "': not a topic of idl/lmt.idl (AxisState, AxisCommand, TrackReference, ControllerStatus, "
                    "OperatorCommand, CommandAck, SimClock, MirrorState, MirrorCommand, MirrorStatus, Event, "
                    "EventMark, RecorderHealth, Weather, SkyReadout, PointingModelState, PlanState, AlarmState)");
}

Qos writers_of(std::string_view name, bool realtime) {
  if (name == "AxisState" || name == "MirrorState") return axis_state_writer(realtime);
  if (name == "AxisCommand" || name == "MirrorCommand") return axis_command_writer();
  return topic(name, realtime);
}

bool loop_stream(std::string_view topic) {
  return topic == "AxisState" || topic == "AxisCommand" || topic == "MirrorState" || topic == "MirrorCommand";
}

bool mount_partitioned(std::string_view topic) { return loop_stream(topic) || topic == "SimClock"; }

std::string mount_partition(std::string_view mount_id) { return "mount/" + std::string(mount_id); }

Qos in_mount(const Qos& q, std::string_view topic, std::string_view mount_id) {
  Qos c = q.copy();
  if (mount_partitioned(topic)) {
    const std::string name = mount_partition(mount_id);
    dds_qset_partition1(c.get(), name.c_str());
  }
  return c;
}

Qos every_mount(const Qos& q) {
  Qos c = q.copy();
  const char* names[] = {"", "mount/*"};
  dds_qset_partition(c.get(), 2, names);
  return c;
}

bool iceoryx_carries(const Qos& q, bool reader) {
  dds_history_kind_t history = DDS_HISTORY_KEEP_LAST;
  int32_t depth = 1;
  dds_qget_history(q.get(), &history, &depth);
  if (history != DDS_HISTORY_KEEP_LAST) return false;
  dds_durability_kind_t durability = DDS_DURABILITY_VOLATILE;
  dds_qget_durability(q.get(), &durability);
  if (durability != DDS_DURABILITY_VOLATILE && durability != DDS_DURABILITY_TRANSIENT_LOCAL) return false;
  dds_liveliness_kind_t liveliness = DDS_LIVELINESS_AUTOMATIC;
  dds_duration_t lease = DDS_INFINITY;
  dds_qget_liveliness(q.get(), &liveliness, &lease);
  if (liveliness != DDS_LIVELINESS_AUTOMATIC) return false;
  dds_duration_t deadline = DDS_INFINITY;
  dds_qget_deadline(q.get(), &deadline);
  if (deadline != DDS_INFINITY) return false;
  if (reader) {
    dds_ignorelocal_kind_t ignore = DDS_IGNORELOCAL_NONE;
    dds_qget_ignorelocal(q.get(), &ignore);
    return ignore == DDS_IGNORELOCAL_NONE;
  }
  if (durability == DDS_DURABILITY_TRANSIENT_LOCAL) {
    dds_duration_t delay = 0;
    dds_history_kind_t service_history = DDS_HISTORY_KEEP_LAST;
    int32_t service_depth = 1, max_samples = 0, max_instances = 0, max_per_instance = 0;
    if (dds_qget_durability_service(q.get(), &delay, &service_history, &service_depth, &max_samples, &max_instances,
                                    &max_per_instance) &&
        service_history == DDS_HISTORY_KEEP_LAST && service_depth > kShmMaxHistory)
      return false;
  }
  return true;
}

Qos recording(std::string_view topic) {
  Qos q;
  if (mount_partitioned(topic)) {  // every mount's (qos::in_mount)
    const char* names[] = {"", "mount/*"};
    dds_qset_partition(q.get(), 2, names);
  }
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  // iceoryx carries keep-last readers only: over shared memory the recorder keeps the last
  // kStreamDepth samples per instance of a topic whose writers are on iceoryx (a second of a
  // stream at 1 kHz; it drains every 5 ms), of which iceoryx's queue holds 256 before it hands
  // them over. A topic whose writers are not keeps all, as without shared memory: a reader on
  // iceoryx would receive nothing from them (iceoryx_carries).
  if (shared_memory() && iceoryx_carries(writers_of(topic, false), false))
    dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, kStreamDepth);
  else
    dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
  bound_instances(q, kMaxMarkInstances);  // EventMark's keys are the most numerous
  if (topic != "OperatorCommand" && topic != "CommandAck") dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  return q;
}

}  // namespace lmt::dds::qos

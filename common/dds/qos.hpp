#pragma once
// Every QoS of the system, in one place (docs/ARCHITECTURE.md §4).
#include <string>
#include <string_view>

#include "dds/dds.hpp"

namespace lmt::dds::qos {

/// Every reader's cache is bounded in keys (issue 22): Cyclone keeps an instance per key it has
/// received for as long as that key's writer lives (0.6-0.9 KiB each, measured by test_bounds),
/// so a participant that writes many keys would otherwise grow every reader. Past the bound a
/// sample of a new key is rejected (DDS_REJECTED_BY_INSTANCES_LIMIT) and the keys already held
/// stay. The bounds are far above what the deployment writes: mounts (the topics keyed by
/// mount_id; the clients' tables keep 64, the default deployment has eight), recorders (the
/// clients' board keeps 64), EventMarks (a daemon marks at most 256 codes of its mount). The
/// price, stated in docs/SAFETY.md: a reader that joins while a flood holds the bound may miss a
/// real key that arrives after it. Writers carry the same limits; ours write far fewer keys.
inline constexpr int kMaxMountInstances = 256;
inline constexpr int kMaxRecorderInstances = 256;
inline constexpr int kMaxMarkInstances = 8192;
/// Alarms listed on a domain (supervisor::AlarmBoard keeps at most 64 per mount).
inline constexpr int kMaxAlarmInstances = 1024;
inline constexpr int kMaxWeatherInstances = 16;  ///< weather stations

/// A mount's loop streams (AxisState, AxisCommand, MirrorState, MirrorCommand: 1 kHz each) are
/// in the mount's own partition, "mount/<id>" (issue 26): a fleet's drives share the topics, and
/// without it every endpoint of a mount was sent every other mount's samples, only to drop them
/// by key (measured: each drive's receive thread busy 11 % of a core at 4 mounts, growing as N²).
/// A reader of every mount (the recorder, the clients' fleet view) is in "" and "mount/*".
bool loop_stream(std::string_view topic);
/// The topics in the mount's partition: the loop streams and SimClock. The plant sends SimClock
/// every 10 ms of sim time; in lockstep that is a sample every 10 steps, and outside the partition
/// each mount's ephemeris was sent every mount's clock only to drop it by key (measured at 8
/// lockstep mounts: each ephemeris 10 % of a core).
bool mount_partitioned(std::string_view topic);
std::string mount_partition(std::string_view mount_id);
/// `q` with the partition of `mount_id` (mount_partitioned topics; any other: `q` as it is).
Qos in_mount(const Qos& q, std::string_view topic, std::string_view mount_id);
/// `q` in the default partition and every mount's.
Qos every_mount(const Qos& q);

/// AxisState (and MirrorState): reliable, keep-last 1000 (1 s at 1 kHz: a reader, e.g. the
/// telemetry recorder, may fall that far behind without losing a sample); deadline 2 ms when the
/// plant runs in realtime; automatic liveliness with a 500 ms lease (a lost plant is seen by the
/// controller).
Qos axis_state(bool realtime);
/// AxisCommand (and MirrorCommand): reliable, keep-last 64; automatic liveliness with a 500 ms
/// lease (a lost controller is seen by the plant).
Qos axis_command();
/// The writers of AxisState / MirrorState and AxisCommand / MirrorCommand: as above, and
/// transient-local with the last 1000 samples, so that a reader that asks for history -- only
/// the telemetry recorder does -- receives the samples written before it matched (the first
/// states of a run, the ones written while it restarted). The control loop's readers stay
/// volatile: a restarted controller never answers old states.
Qos axis_state_writer(bool realtime);
Qos axis_command_writer();
/// The realtime control loop's readers of the 1 kHz streams: the axis controller's AxisState
/// reader (the mirror controller's MirrorState reader) and the plant's AxisCommand (MirrorCommand)
/// reader. Realtime: best-effort, otherwise as axis_state(true) / axis_command(). Each of them
/// uses only the newest sample (the controller answers the newest state; the plant applies the
/// newest answer, none over 10 steps old). A reliable reader is delivered in order, so one lost
/// packet holds back every later sample until its repair (heartbeat, NACK, retransmit, over the
/// same link) arrives; on a lossy or shaped link that outlasts the plant's 50 ms watchdog
/// (measured in test_netns). Best-effort, a lost sample costs one step and the next one is
/// delivered at once. The writers stay reliable with their history, so a reliable reader (the
/// telemetry recorder) still receives every sample they can deliver. A controller's dispose (its
/// orderly stop) lost on the way leaves the plant to brake on its watchdog instead: the safe
/// side. Lockstep: reliable, as there every state is answered in order.
Qos loop_state_reader(bool realtime);
Qos loop_command_reader(bool realtime);
/// TrackReference: reliable, transient-local, keep-last 4096 (~7 min at 10 Hz): a restarted
/// controller receives the track it joins; automatic liveliness with a 500 ms lease (a killed
/// ephemeris has gone for the controller's voice, service::OneVoice, and a restarted one is followed).
Qos track_reference();
/// A TrackReference reader: track_reference(), but over shared memory keep-all (bounded to 4096
/// samples a mount), so that it stays off iceoryx as its writer does (off_iceoryx_reader).
Qos track_reference_reader();
/// ControllerStatus / MirrorStatus: reliable, transient-local, keep-last 1.
Qos status();
/// RecorderHealth: as status() (reliable, transient-local, keep-last 1 per recorder): a late
/// lmtctl or lmt-web sees the recorder's latest health at once. The recorder publishes it about
/// 1 Hz, so a reader tells a silent recorder by the sample's age.
Qos recorder_health();
/// Weather: as status() (reliable, transient-local, keep-last 1 per station): a late ephemeris
/// gets the station's latest sample at once; at most kMaxWeatherInstances stations.
Qos weather();
/// SkyReadout: as status() (reliable, transient-local, keep-last 1 per mount).
Qos sky_readout();
/// PointingModelState: as status() (reliable, transient-local, keep-last 1 per mount): an axis
/// controller that starts late, or restarts, adopts the model in force at once.
Qos pointing_model();
/// PlanState: as status() (reliable, transient-local, keep-last 1 per mount): a console opened
/// mid-plan shows it at once.
Qos plan_state();
/// AlarmState: reliable, transient-local, keep-last 1 per alarm (mount, source, code), at most
/// kMaxAlarmInstances: a console opened late lists the alarms at once.
Qos alarm_state();
/// OperatorCommand / CommandAck: reliable, keep-all bounded to 1000 samples.
Qos command();
/// SimClock: reliable, transient-local, keep-last 1; automatic liveliness with a 500 ms lease
/// (its readers' voice, as TrackReference's).
Qos sim_clock();
/// Event: reliable, transient-local, keep-last 100 (a late lmtctl or recorder sees the recent ones).
Qos events();
/// An Event reader: events(), but over shared memory keep-all (bounded to 100 a mount), off
/// iceoryx as its writers are (off_iceoryx_reader).
Qos events_reader();
/// EventMark (the first and the latest Event of each code): reliable, transient-local, keep-last 1.
Qos event_marks();

/// The topic entity's own QoS, by the topic's name (bus::Bus creates each topic with it): the
/// role's profile above (AxisState's with its deadline when `realtime`). A reader or writer that
/// leaves a policy unset inherits the topic's. ConfigError for a name the IDL does not have.
Qos topic(std::string_view name, bool realtime);

/// The QoS the writers of topic `name` use: topic()'s, a stream's with its history for a held
/// recorder (axis_state_writer, axis_command_writer).
Qos writers_of(std::string_view name, bool realtime);

/// The telemetry recorder's reader of a topic: reliable, keep-all (nothing dropped on the
/// reader's side; over shared memory, dds::shared_memory, keep-last 1000, what iceoryx carries,
/// for a topic whose writers iceoryx carries); transient-local where the topic's writers offer
/// it (every topic but OperatorCommand and CommandAck), so that it receives what was written
/// before it matched.
Qos recording(std::string_view topic);

/// Whether Cyclone 0.10 puts a writer (`writer`) or a reader (`reader` true) with this QoS on
/// iceoryx when shared memory is on: keep-last, volatile or transient-local, automatic
/// liveliness, no deadline; a writer's transient-local history at most dds::kShmMaxHistory; a
/// reader that ignores no local writer (Cyclone's dds_writer_support_shm, dds_reader_support_shm;
/// every LMT type is fixed-size).
///
/// Over shared memory a writer and its readers in other processes must agree. Cyclone 0.10.2
/// takes a writer that is not on iceoryx for one that is when its participant is (the writer's
/// discovery data names no address of its own, so it inherits its participant's, iceoryx's among
/// them), and then delivers none of its network samples to a reader on iceoryx (and the other
/// way, takes a reader off iceoryx for one on it and sends it nothing). Measured: lockstep over
/// --shm did not start in 5 of 12 runs, the controller never having a TrackReference; the
/// recorder had none of the Events and acks. So a topic whose writers iceoryx cannot carry
/// (TrackReference's 4096, Event's 100, the commands' keep-all) has readers it cannot carry
/// either: the *_reader() profiles and recording(); `IceoryxAgreement.*` checks every topic.
bool iceoryx_carries(const Qos& q, bool reader);

}  // namespace lmt::dds::qos

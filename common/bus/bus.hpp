#pragma once
// The DDS edge's participant and topics (docs/ARCHITECTURE.md §4): one participant per process,
// and each topic of idl/lmt.idl created when it is first used, with its role's QoS
// (dds::qos::topic). A client that reads four topics creates four; the recorder, which reads
// them all, shares the participant with its own Events and RecorderHealth.
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "lmt.h"
#include "util/config.hpp"

namespace lmt::bus {

/// What put does with a value longer than its member's bound.
enum class Oversize {
  refuse,    ///< the value came from outside (an operator, a config, a peer): ConfigError naming the field
  truncate,  ///< the daemon's own text: cut on a UTF-8 boundary, ending with kCutMarker
};
inline constexpr std::string_view kCutMarker = "[...]";

/// The one way to fill a bounded IDL string (string<N>, a char[N + 1] in idlc's C type): copies
/// `src` into `dst`, always NUL-terminated. A value longer than N is refused (ConfigError "FIELD:
/// L bytes, at most N") or, for the daemon's own text, cut to at most N bytes on a UTF-8
/// character boundary with kCutMarker at its end.
template <std::size_t M>
void put(char (&dst)[M], std::string_view src, const char* field, Oversize oversize = Oversize::refuse) {
  static_assert(M > kCutMarker.size(), "a bounded string shorter than the cut marker");
  constexpr std::size_t n = M - 1;
  std::size_t len = src.size();
  bool cut = false;
  if (len > n) {
    if (oversize == Oversize::refuse)
      throw ConfigError(std::string(field) + ": " + std::to_string(src.size()) + " bytes, at most " + std::to_string(n));
    len = n - kCutMarker.size();
    // Back off to the first byte of a character (never inside a multi-byte sequence).
    while (len > 0 && (static_cast<unsigned char>(src[len]) & 0xC0) == 0x80) --len;
    cut = true;
  }
  std::memcpy(dst, src.data(), len);
  if (cut) {
    std::memcpy(dst + len, kCutMarker.data(), kCutMarker.size());
    len += kCutMarker.size();
  }
  dst[len] = '\0';
}

/// The topic of each IDL struct: its name on DDS (the struct's) and idlc's descriptor.
template <class T>
struct TopicOf;
#define LMT_BUS_TOPIC(T)                                                   \
  template <>                                                              \
  struct TopicOf<lmt_##T> {                                                \
    static constexpr const char* name = #T;                                \
    static const dds_topic_descriptor_t& descriptor() { return lmt_##T##_desc; } \
  }
LMT_BUS_TOPIC(AxisState);
LMT_BUS_TOPIC(AxisCommand);
LMT_BUS_TOPIC(TrackReference);
LMT_BUS_TOPIC(ControllerStatus);
LMT_BUS_TOPIC(OperatorCommand);
LMT_BUS_TOPIC(CommandAck);
LMT_BUS_TOPIC(SimClock);
LMT_BUS_TOPIC(MirrorState);
LMT_BUS_TOPIC(MirrorCommand);
LMT_BUS_TOPIC(MirrorStatus);
LMT_BUS_TOPIC(Event);
LMT_BUS_TOPIC(EventMark);
LMT_BUS_TOPIC(RecorderHealth);
LMT_BUS_TOPIC(Weather);
LMT_BUS_TOPIC(SkyReadout);
LMT_BUS_TOPIC(PointingModelState);
LMT_BUS_TOPIC(PlanState);
LMT_BUS_TOPIC(AlarmState);
#undef LMT_BUS_TOPIC

/// One participant on `domain` and its topics, each created on first use (thread-safe) and
/// deleted with the participant. `realtime`: the 1 kHz streams' topics carry their deadline.
class Bus {
 public:
  Bus(int domain, bool realtime) : participant(domain), realtime(realtime) {}
  Bus(const Bus&) = delete;
  Bus& operator=(const Bus&) = delete;

  dds::Participant participant;
  const bool realtime;

  template <class T>
  const dds::Topic<T>& topic() const {
    return static_cast<const dds::Topic<T>&>(
        find_or_create(TopicOf<T>::name, true, [&] {
          return std::make_shared<dds::Topic<T>>(participant, TopicOf<T>::descriptor(), TopicOf<T>::name,
                                                 dds::qos::topic(TopicOf<T>::name, realtime));
        }));
  }
  /// The topic `name` without its C type (the recorder reads every topic as raw samples): the
  /// same DDS topic, with the same QoS, as topic<T>() of that name.
  const dds::Topic<void>& untyped(const dds_topic_descriptor_t& descriptor, const std::string& name) const {
    return static_cast<const dds::Topic<void>&>(find_or_create(name, false, [&] {
      return std::make_shared<dds::Topic<void>>(participant, descriptor, name.c_str(), dds::qos::topic(name, realtime));
    }));
  }
  /// How many topic entities this participant created so far.
  std::size_t topics_created() const {
    std::lock_guard l(mutex_);
    return topics_.size();
  }

  const dds::Topic<lmt_AxisState>& axis_state() const { return topic<lmt_AxisState>(); }
  const dds::Topic<lmt_AxisCommand>& axis_command() const { return topic<lmt_AxisCommand>(); }
  const dds::Topic<lmt_TrackReference>& track_reference() const { return topic<lmt_TrackReference>(); }
  const dds::Topic<lmt_ControllerStatus>& controller_status() const { return topic<lmt_ControllerStatus>(); }
  const dds::Topic<lmt_OperatorCommand>& operator_command() const { return topic<lmt_OperatorCommand>(); }
  const dds::Topic<lmt_CommandAck>& command_ack() const { return topic<lmt_CommandAck>(); }
  const dds::Topic<lmt_SimClock>& sim_clock() const { return topic<lmt_SimClock>(); }
  const dds::Topic<lmt_MirrorState>& mirror_state() const { return topic<lmt_MirrorState>(); }
  const dds::Topic<lmt_MirrorCommand>& mirror_command() const { return topic<lmt_MirrorCommand>(); }
  const dds::Topic<lmt_MirrorStatus>& mirror_status() const { return topic<lmt_MirrorStatus>(); }
  const dds::Topic<lmt_Event>& event() const { return topic<lmt_Event>(); }
  const dds::Topic<lmt_EventMark>& event_mark() const { return topic<lmt_EventMark>(); }
  const dds::Topic<lmt_RecorderHealth>& recorder_health() const { return topic<lmt_RecorderHealth>(); }
  const dds::Topic<lmt_Weather>& weather() const { return topic<lmt_Weather>(); }
  const dds::Topic<lmt_SkyReadout>& sky_readout() const { return topic<lmt_SkyReadout>(); }
  const dds::Topic<lmt_PointingModelState>& pointing_model() const { return topic<lmt_PointingModelState>(); }
  const dds::Topic<lmt_PlanState>& plan_state() const { return topic<lmt_PlanState>(); }
  const dds::Topic<lmt_AlarmState>& alarm_state() const { return topic<lmt_AlarmState>(); }

 private:
  template <class Make>
  const dds::Entity& find_or_create(const std::string& name, bool typed, Make&& make) const {
    std::lock_guard l(mutex_);
    auto& slot = topics_[{name, typed}];
    if (!slot) slot = make();
    return *slot;
  }
  mutable std::mutex mutex_;
  /// (name, typed) -> the topic entity: a typed and an untyped one of a name are two entities of
  /// one DDS topic. shared_ptr: it deletes the Topic<T> it was made as (Entity's destructor is
  /// not virtual).
  mutable std::map<std::pair<std::string, bool>, std::shared_ptr<dds::Entity>> topics_;
};

}  // namespace lmt::bus

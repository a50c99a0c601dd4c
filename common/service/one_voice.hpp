#pragma once
// One voice per stream: a receiver follows one writer per stream of its mount (AxisCommand at the
// plant; AxisState and TrackReference at the axis controller). The first writer it hears is the
// voice. A sample from any other writer is refused -- never applied, never believed -- and each
// such writer is reported once, as an Event naming both writers' GUIDs. A voice that has been
// silent for the stream's takeover time (its liveliness lease) has gone: the next writer heard
// becomes the voice, reported as an INFO Event (a restarted peer). A second writer while the
// voice speaks is never followed.
//
// The DDS adapter (StreamVoice) reads the writer's handle from the sample info; the rule itself
// (OneVoice) is plain values, unit-tested.
#include <cstdint>
#include <string>
#include <vector>

#include "dds/dds.hpp"
#include "service/events.hpp"

namespace lmt::service {

class OneVoice {
 public:
  /// At most this many other writers are remembered (reported once each); beyond that, refused
  /// all the same and reported once together.
  static constexpr std::size_t kMaxRemembered = 64;
  enum class Verdict {
    follow,      ///< the voice
    adopt,       ///< the first writer, or a new one after the voice fell silent: now the voice
    refuse_new,  ///< another writer, first heard now: refuse and report it
    refuse,      ///< another writer, already reported: refuse silently
  };
  explicit OneVoice(std::int64_t takeover_ns) : takeover_ns_(takeover_ns) {}
  /// A sample from `writer` (an opaque id, never 0) at `now_ns` (a monotonic clock).
  Verdict judge(std::uint64_t writer, std::int64_t now_ns);
  std::uint64_t voice() const { return voice_; }
  std::uint64_t previous() const { return previous_; }  ///< the voice before the last adopt (0: none)
  std::uint64_t refused() const { return refused_; }

 private:
  std::int64_t takeover_ns_;
  std::uint64_t voice_ = 0, previous_ = 0, refused_ = 0;
  std::int64_t last_heard_ns_ = 0;
  std::vector<std::uint64_t> reported_;
  bool overflow_reported_ = false;
};

/// OneVoice over a DDS reader: accept(info) before anything of the sample is used.
class StreamVoice {
 public:
  /// `stream`: the topic's name for Events ("AxisCommand"); `reader`: the one the samples come from.
  StreamVoice(std::string stream, dds_entity_t reader, std::int64_t takeover_ns, EventPort& events)
      : stream_(std::move(stream)), reader_(reader), voice_(takeover_ns), events_(events) {}
  /// Whether the sample is the voice's; reports a second writer (once) and a change of voice.
  bool accept(const dds_sample_info_t& info);
  std::uint64_t refused() const { return voice_.refused(); }

 private:
  std::string stream_;
  dds_entity_t reader_;
  OneVoice voice_;
  EventPort& events_;
  std::string voice_guid_;
};

}  // namespace lmt::service

#pragma once
// The two ends of one mount's stream on the bus, for the daemons (docs/ARCHITECTURE.md §4).
//
// Inlet<T> reads a stream of this mount: the reader with its role's QoS (the caller's, from
// dds/qos), its listener, the mount filter and the one followed voice (service::StreamVoice,
// which also keeps the liveliness of this mount's writers of the stream). take() hands on only
// this mount's samples, and only the voice's; the end of this mount's instance (disposed or
// unregistered) goes to the voice and then to the caller, with whether it was the voice's
// orderly stop. A writer with a QoS that cannot match is logged the same way for every stream.
//
// A loop stream's inlet and outlet are in the mount's partition (dds::qos::in_mount): no sample
// of another mount's loop reaches them.
//
// Outlet<T> writes a stream of this mount: the writer with its role's QoS, this mount's key put
// in every sample it writes (bus::put: refused if beyond the IDL's bound), and end(), which
// disposes this mount's instance (an orderly stop: the reader's voice has ended, not lapsed).
#include <spdlog/spdlog.h>

#include <functional>
#include <string>
#include <utility>

#include "bus/bus.hpp"
#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "service/one_voice.hpp"

namespace lmt::service {

/// A loop stream's writes per send to other processes when its process holds the whole loop
/// (dds::use_write_batching; service::run_components decides): 10 ms at 1 kHz, for the
/// recorder and the clients, who read a loop that never leaves its process.
inline constexpr unsigned kLoopBatchWrites = 10;

template <class T>
class Inlet {
 public:
  /// What the listener tells its owner, on the DDS thread that delivered it.
  struct Hooks {
    std::function<void()> data;                               ///< samples arrived (e.g. LoopGuard::notify)
    /// After the voice took a liveliness change: what it meant, and the voice (its GUID).
    std::function<void(StreamVoice::Change, const StreamVoice&)> liveliness;
    std::function<void(const dds_requested_deadline_missed_status_t&)> deadline_missed;
  };

  /// `events`: where a second writer and a change of voice are reported (nullptr: the log only).
  Inlet(const bus::Bus& bus, const dds::Qos& qos, std::string mount_id, EventPort* events, Hooks hooks = {})
      : mount_id_(std::move(mount_id)),
        hooks_(std::move(hooks)),
        voice_(bus::TopicOf<T>::name, events),
        listener_(listeners()),
        reader_(bus.participant, bus.topic<T>(), dds::qos::in_mount(qos, bus::TopicOf<T>::name, mount_id_),
                &listener_) {
    voice_.attach(reader_.handle());
  }
  Inlet(const Inlet&) = delete;
  Inlet& operator=(const Inlet&) = delete;

  /// f(sample, info) for each of this mount's samples from the voice. Returns how many.
  template <class F>
  std::size_t take(F&& f) {
    return take(std::forward<F>(f), [](const T&, const dds_sample_info_t&, bool) {});
  }
  /// The same, and ended(key, info, by_voice) when this mount's instance ended (disposed or
  /// unregistered); by_voice: the voice disposed it, an orderly stop.
  template <class F, class E>
  std::size_t take(F&& f, E&& ended) {
    std::size_t n = 0;
    reader_.take_each_with_info(
        [&](const T& s, const dds_sample_info_t& info) {
          if (mount_id_ != s.mount_id || !voice_.accept(info)) return;
          ++n;
          f(s, info);
        },
        [&](const T& key, const dds_sample_info_t& info) {
          if (mount_id_ != key.mount_id) return;
          const bool by_voice = voice_.ended(info);
          ended(key, info, by_voice);
        });
    return n;
  }

  StreamVoice& voice() { return voice_; }
  const StreamVoice& voice() const { return voice_; }
  bool voice_alive() const { return voice_.voice_alive(); }
  dds::Reader<T>& reader() { return reader_; }
  const dds::Reader<T>& reader() const { return reader_; }
  /// Returns once the listener runs no more (an owner's orderly stop: service::stop_answering).
  void clear_listener() { reader_.clear_listener(); }

 private:
  dds::Listeners listeners() {
    dds::Listeners l;
    if (hooks_.deadline_missed) l.deadline_missed = hooks_.deadline_missed;
    l.liveliness_changed = [this](const dds_liveliness_changed_status_t& st) {
      const auto change = voice_.liveliness(st);  // this mount's writers only: the status counts every mount's
      if (hooks_.liveliness) hooks_.liveliness(change, voice_);
    };
    l.requested_incompatible_qos = [](const dds_requested_incompatible_qos_status_t& st) {
      spdlog::error("a {} writer has an incompatible QoS (policy {}, {} so far): is every daemon in the same --mode, "
                    "and all over shared memory or none (deploy/cyclonedds-shm.xml)?",
                    bus::TopicOf<T>::name, st.last_policy_id, st.total_count);
    };
    if (hooks_.data) l.data_available = hooks_.data;
    return l;
  }

  const std::string mount_id_;
  Hooks hooks_;
  StreamVoice voice_;        ///< before the listener that feeds it
  dds::Listener listener_;  ///< before the reader it is attached to
  dds::Reader<T> reader_;
};

template <class T>
class Outlet {
 public:
  /// A mount id beyond the IDL's bound is refused here (ConfigError naming the field), once.
  /// A loop stream's writer batches kLoopBatchWrites when the process does (write batching).
  Outlet(const bus::Bus& bus, const dds::Qos& qos, std::string mount_id)
      : mount_id_(std::move(mount_id)),
        writer_(bus.participant, bus.topic<T>(), dds::qos::in_mount(qos, bus::TopicOf<T>::name, mount_id_)) {
    bus::put(key_.mount_id, mount_id_, field_.c_str());
    if (dds::qos::loop_stream(bus::TopicOf<T>::name)) writer_.batch_every(kLoopBatchWrites);
  }

  /// Writes `sample` with this mount's key put in it (no allocation: a loop's path).
  void write(T& sample) {
    bus::put(sample.mount_id, mount_id_, field_.c_str());
    writer_.write(sample);
  }
  /// Disposes this mount's instance: its readers' voice has ended (an orderly stop).
  void end() { writer_.dispose(key_); }
  /// Sends what a batch still holds (write batching): a daemon that stops calls it in its
  /// deactivate, so that its last samples are recorded (end() does it with its dispose).
  void flush() { writer_.flush(); }
  dds::Writer<T>& writer() { return writer_; }
  const std::string& mount_id() const { return mount_id_; }

 private:
  const std::string mount_id_;
  const std::string field_ = std::string(bus::TopicOf<T>::name) + ".mount_id";  ///< for put's refusal
  dds::Writer<T> writer_;
  T key_{};  ///< this mount's instance: only its key set
};

}  // namespace lmt::service

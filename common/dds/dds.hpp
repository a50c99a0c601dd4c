#pragma once
// A small RAII C++ layer over the Cyclone DDS C API: every entity is created in one place and
// deleted by its owner; errors become exceptions carrying dds_strretcode. QoS lives in qos.hpp.
#include <dds/dds.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace lmt::dds {

class DdsError : public std::runtime_error {
 public:
  DdsError(const std::string& what, dds_return_t code)
      : std::runtime_error(what + ": " + dds_strretcode(code)), code_(code) {}
  dds_return_t code() const { return code_; }

 private:
  dds_return_t code_;
};

/// Throws DdsError when rc < 0; returns rc otherwise.
inline dds_return_t check(dds_return_t rc, const char* what) {
  if (rc < 0) throw DdsError(what, rc);
  return rc;
}

/// Points CYCLONEDDS_URI at deploy/cyclonedds.xml (loopback only) unless the environment set it.
/// Call before the first DDS entity is created; every LMT executable does.
void use_loopback_config();

/// Asks for Cyclone's receive thread at SCHED_FIFO (deploy/cyclonedds-rt.xml, appended to
/// CYCLONEDDS_URI by use_loopback_config). Call before the first participant. When this process
/// may not create SCHED_FIFO threads it warns and changes nothing (Cyclone would fail to create
/// the participant). Returns whether the fragment is in force.
bool use_realtime_receive_thread();

/// Whether this process's DDS configuration turns on Cyclone's shared-memory transport (iceoryx:
/// CYCLONEDDS_URI names deploy/cyclonedds-shm.xml, as deploy/stack.sh up --shm sets it). The QoS
/// profiles (dds/qos.hpp) then keep to what iceoryx can carry: a writer's history of at most
/// kShmMaxHistory samples and no deadline.
bool shared_memory();
/// Write batching, for a process whose loop never leaves it (a co-located drive): Cyclone's
/// writers then send a sample over the network only when flushed (deploy/cyclonedds-batch.xml,
/// appended to CYCLONEDDS_URI by use_loopback_config), and every Writer flushes at once after
/// each write, except one told to batch (batch_every), which flushes every n-th. Its readers in
/// the process get each sample inside its write as before. Without it, each write of a loop
/// stream costs the step thread a sendmsg to the recorder, with the kernel's loopback delivery
/// and the recorder's wake-up inside it (tests/bench/README.md, "bench_fleet"). Call before the
/// process's first participant; it stays on for the process.
void use_write_batching();
/// Whether use_write_batching was called.
bool write_batching();

/// iceoryx 2.0's largest publisher history (iox_cfg_max_publisher_history): a transient-local
/// writer with more stays off shared memory.
constexpr int kShmMaxHistory = 16;

/// Owns one DDS entity handle; deleting it deletes its children too.
class Entity {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t h) : h_(h) {}
  ~Entity() { reset(); }
  Entity(Entity&& o) noexcept : h_(std::exchange(o.h_, 0)) {}
  Entity& operator=(Entity&& o) noexcept {
    if (this != &o) {
      reset();
      h_ = std::exchange(o.h_, 0);
    }
    return *this;
  }
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  dds_entity_t handle() const { return h_; }
  /// Removes the entity's listener; returns once no callback of it runs any more (Cyclone waits
  /// for those in progress). Call before what the callbacks use goes.
  void clear_listener() {
    if (h_ > 0) dds_set_listener(h_, nullptr);
  }
  void reset() {
    if (h_ > 0) dds_delete(h_);
    h_ = 0;
  }

 protected:
  dds_entity_t h_ = 0;
};

/// Status callbacks a daemon cares about. Each is optional; they run on a DDS thread.
struct Listeners {
  std::function<void(const dds_requested_deadline_missed_status_t&)> deadline_missed;
  std::function<void(const dds_liveliness_changed_status_t&)> liveliness_changed;
  std::function<void(const dds_publication_matched_status_t&)> publication_matched;
  std::function<void(const dds_subscription_matched_status_t&)> subscription_matched;
  /// A peer whose QoS cannot match ours (e.g. a realtime reader's deadline against a lockstep writer).
  std::function<void(const dds_requested_incompatible_qos_status_t&)> requested_incompatible_qos;
  /// Data arrived on the reader. It runs on the thread that delivered it: Cyclone's receive
  /// thread, or the writer's own thread when the writer is in this process (a sample is then
  /// delivered inside its dds_write). It may take from the reader and write: ddsperf's pong
  /// answers this way, without waking another thread.
  std::function<void()> data_available;
};

/// Listeners with data_available alone.
inline Listeners on_data_available(std::function<void()> f) {
  Listeners l;
  l.data_available = std::move(f);
  return l;
}

/// Listeners with liveliness_changed (a stream's voice hears of its writers) and, if given, data_available.
inline Listeners on_liveliness(std::function<void(const dds_liveliness_changed_status_t&)> f,
                               std::function<void()> data = {}) {
  Listeners l;
  l.liveliness_changed = std::move(f);
  l.data_available = std::move(data);
  return l;
}

/// dds_listener_t built from Listeners; must outlive the entity it is attached to.
class Listener {
 public:
  explicit Listener(Listeners callbacks);
  ~Listener();
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;
  const dds_listener_t* get() const { return l_; }

 private:
  Listeners cb_;
  dds_listener_t* l_;
};

class Participant : public Entity {
 public:
  explicit Participant(dds_domainid_t domain);
};

/// Owns a dds_qos_t.
class Qos {
 public:
  Qos() : q_(dds_create_qos()) {}
  ~Qos() { dds_delete_qos(q_); }
  Qos(Qos&& o) noexcept : q_(std::exchange(o.q_, nullptr)) {}
  Qos(const Qos&) = delete;
  Qos& operator=(const Qos&) = delete;
  dds_qos_t* get() const { return q_; }
  /// An independent copy (a profile with one more policy set on it).
  Qos copy() const {
    Qos c;
    check(dds_copy_qos(c.q_, q_), "dds_copy_qos");
    return c;
  }

 private:
  dds_qos_t* q_;
};

template <class T>
class Topic : public Entity {
 public:
  Topic(const Participant& p, const dds_topic_descriptor_t& desc, const char* name, const Qos& qos) {
    h_ = check(dds_create_topic(p.handle(), &desc, name, qos.get(), nullptr), name);
    name_ = name;
  }
  const std::string& name() const { return name_; }

 private:
  std::string name_;
};

template <class T>
class Writer : public Entity {
 public:
  Writer(const Participant& p, const Topic<T>& t, const Qos& qos, const Listener* l = nullptr) {
    h_ = check(dds_create_writer(p.handle(), t.handle(), qos.get(), l ? l->get() : nullptr), t.name().c_str());
  }
  void write(const T& sample) {
    check(dds_write(h_, &sample), "dds_write");
    if (!write_batching()) return;
    if (batch_ == 0) {
      flush();
    } else if (++pending_ >= batch_) {  // a batched writer is written by one thread at a time
      pending_ = 0;
      flush();
    }
  }
  /// Disposes the instance of `key` (only its key fields are read): readers see it
  /// NOT_ALIVE_DISPOSED. A daemon that stops cleanly says so this way; a crash does not.
  void dispose(const T& key) {
    check(dds_dispose(h_, &key), "dds_dispose");
    if (write_batching()) flush();
  }
  /// Unregisters the instance of `key`: the writer keeps nothing of it (after a dispose, so that
  /// keys that come and go do not fill the instance bound).
  void unregister(const T& key) {
    check(dds_unregister_instance(h_, &key), "dds_unregister_instance");
    if (write_batching()) flush();
  }
  /// With write batching on (use_write_batching): send what was written every `n` writes
  /// (0: after each, the default). Without it, every write is sent at once anyway.
  void batch_every(unsigned n) { batch_ = n; }
  /// Sends what was written and not yet sent (write batching).
  void flush() { dds_write_flush(h_); }
  /// Waits until every matched reliable reader has acknowledged what was written, at most
  /// `timeout`; false when it ran out (e.g. before a process exits with news to tell).
  bool wait_for_acks(std::chrono::nanoseconds timeout) { return dds_wait_for_acks(h_, timeout.count()) == DDS_RETCODE_OK; }
  std::uint32_t matched() const {
    dds_publication_matched_status_t st{};
    check(dds_get_publication_matched_status(h_, &st), "publication matched status");
    return st.current_count;
  }

 private:
  unsigned batch_ = 0;    ///< batch_every's n (0: flush after every write)
  unsigned pending_ = 0;  ///< written since the last flush, of a batched writer
};

template <class T>
class Reader : public Entity {
 public:
  Reader(const Participant& p, const Topic<T>& t, const Qos& qos, const Listener* l = nullptr) {
    h_ = check(dds_create_reader(p.handle(), t.handle(), qos.get(), l ? l->get() : nullptr), t.name().c_str());
  }
  /// Takes every available sample (with loans) and calls f(const T&) on each valid one.
  /// Returns the number of valid samples.
  template <class F>
  std::size_t take_each(F&& f) {
    return take_each_with_info([&](const auto& sample, const dds_sample_info_t&) { f(sample); },
                               [](const auto&) {});
  }
  /// The same, and disposed(const T& key) for each instance its writer disposed (only the key
  /// fields of `key` are set).
  template <class F, class G>
  std::size_t take_each(F&& f, G&& disposed) {
    return take_each_with_info([&](const auto& sample, const dds_sample_info_t&) { f(sample); },
                               std::forward<G>(disposed));
  }
  /// As take_each, with the sample's info (e.g. its source_timestamp: when the writer wrote it).
  template <class F>
  std::size_t take_each_with_info(F&& f) {
    return take_each_with_info(std::forward<F>(f), [](const auto&) {});
  }
  template <class F, class G>
  std::size_t take_each_with_info(F&& f, G&& disposed) {
    constexpr int kBatch = 64;
    std::size_t n_valid = 0;
    for (;;) {
      void* buf[kBatch] = {nullptr};
      dds_sample_info_t info[kBatch];
      const dds_return_t n = check(dds_take(h_, buf, info, kBatch, kBatch), "dds_take");
      struct Loan {  // returned even when f throws
        dds_entity_t reader;
        void** buf;
        dds_return_t n;
        ~Loan() {
          if (n > 0) dds_return_loan(reader, buf, n);
        }
      } loan{h_, buf, n};
      for (dds_return_t i = 0; i < n; ++i) {
        if (info[i].valid_data) {
          ++n_valid;
          if constexpr (std::is_void_v<T>) f(static_cast<const void*>(buf[i]), info[i]);  // untyped: the C struct
          else f(*static_cast<const T*>(buf[i]), info[i]);
        }
        // A dispose that arrives with unread data marks those samples; alone, it comes as an
        // invalid sample carrying the key. disposed(key, info) hears the end of an instance
        // either way (disposed, or unregistered by all its writers: info.instance_state);
        // disposed(key) hears a dispose only.
        if constexpr (!std::is_void_v<T>) {
          const bool last_of_instance =
              !info[i].valid_data || i + 1 == n || info[i + 1].instance_handle != info[i].instance_handle;
          if constexpr (std::is_invocable_v<G&, const T&, const dds_sample_info_t&>) {
            if (info[i].instance_state != DDS_IST_ALIVE && last_of_instance)
              disposed(*static_cast<const T*>(buf[i]), info[i]);
          } else if (info[i].instance_state == DDS_IST_NOT_ALIVE_DISPOSED && last_of_instance) {
            disposed(*static_cast<const T*>(buf[i]));
          }
        }
      }
      if (n < kBatch) return n_valid;
    }
  }
  std::uint32_t matched() const {
    dds_subscription_matched_status_t st{};
    check(dds_get_subscription_matched_status(h_, &st), "subscription matched status");
    return st.current_count;
  }
};

/// A condition on a reader that triggers when data is available.
class ReadCondition : public Entity {
 public:
  explicit ReadCondition(const Entity& reader) {
    h_ = check(dds_create_readcondition(reader.handle(), DDS_ANY_STATE), "dds_create_readcondition");
  }
};

/// A guard condition, e.g. for shutdown: trigger() wakes every waitset it is attached to.
class GuardCondition : public Entity {
 public:
  explicit GuardCondition(const Participant& p) {
    h_ = check(dds_create_guardcondition(p.handle()), "dds_create_guardcondition");
  }
  void trigger() { dds_set_guardcondition(h_, true); }
  void clear() { dds_set_guardcondition(h_, false); }
  bool triggered() const {
    bool t = false;
    dds_read_guardcondition(h_, &t);
    return t;
  }
};

class WaitSet : public Entity {
 public:
  explicit WaitSet(const Participant& p) { h_ = check(dds_create_waitset(p.handle()), "dds_create_waitset"); }
  void attach(const Entity& condition, dds_attach_t token) {
    check(dds_waitset_attach(h_, condition.handle(), token), "dds_waitset_attach");
  }
  /// Waits up to `timeout` (or forever when negative); returns the tokens of triggered conditions.
  std::vector<dds_attach_t> wait(std::chrono::nanoseconds timeout) {
    dds_attach_t xs[16];
    const dds_duration_t t = timeout.count() < 0 ? DDS_INFINITY : timeout.count();
    const dds_return_t n = check(dds_waitset_wait(h_, xs, 16, t), "dds_waitset_wait");
    return std::vector<dds_attach_t>(xs, xs + n);
  }
  /// As wait, for a hot path: allocates nothing; returns the number of triggered conditions.
  int wait_any(std::chrono::nanoseconds timeout) {
    dds_attach_t xs[16];
    const dds_duration_t t = timeout.count() < 0 ? DDS_INFINITY : timeout.count();
    return check(dds_waitset_wait(h_, xs, 16, t), "dds_waitset_wait");
  }
};

}  // namespace lmt::dds

namespace lmt::dds {

/// The GUID of the writer a sample came from (its sample info's publication_handle), as 32 hex
/// digits; "unknown <handle>" when the reader no longer knows that writer.
std::string writer_guid(dds_entity_t reader, dds_instance_handle_t publication);
/// The GUID of one of this process's own entities (a writer), in the same form.
std::string guid_of(dds_entity_t entity);

}  // namespace lmt::dds

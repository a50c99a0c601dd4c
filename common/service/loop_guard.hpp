#pragma once
// The lock of a control loop that DDS listeners feed (the plant's answers, a controller's
// states), for listeners that must never block and may be re-entered on the thread that holds it.
//
// A listener runs on the thread that delivered its sample: Cyclone's receive thread, or, with a
// co-located peer (one process, intra-process delivery), the writer's own thread inside its
// dds_write. So the plant's step thread publishes a state, the co-located controller answers it
// inside that write, and the answer arrives, inside the controller's write, at the plant's
// listener on the same thread, which already holds the plant's lock. Blocking there would
// deadlock (and two loops that block on each other's lock can deadlock across threads).
//
// notify() (from a listener) therefore never blocks: it runs the loop's drain() under the lock
// when the lock is free, and otherwise leaves it to the thread that holds it, which runs drain()
// when it unlocks. No notification is lost: the holder looks for one after its unlock. The
// same thread re-entered sees its work done once its write returns, without recursion.
#include <atomic>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>

namespace lmt::service {

class LoopGuard {
 public:
  /// drain: what the loop does with the listeners' input (called with the lock held).
  explicit LoopGuard(std::function<void()> drain) : drain_(std::move(drain)) {}
  LoopGuard(const LoopGuard&) = delete;
  LoopGuard& operator=(const LoopGuard&) = delete;

  /// BasicLockable, for std::unique_lock / std::lock_guard / std::condition_variable_any.
  void lock() {
    m_.lock();
    owner_.store(std::this_thread::get_id(), std::memory_order_relaxed);
  }
  /// Unlocks, then runs what a listener left meanwhile.
  void unlock() {
    release();
    drain_pending();
  }

  /// For a listener: drains now if the lock is free, or leaves it to its holder. Never blocks.
  void notify() {
    pending_.store(true);
    if (owner_.load(std::memory_order_relaxed) == std::this_thread::get_id()) return;  // re-entered: the holder drains
    drain_pending();
  }

  /// Whether the calling thread holds the lock.
  bool held() const { return owner_.load(std::memory_order_relaxed) == std::this_thread::get_id(); }

 private:
  void release() {
    owner_.store(std::thread::id(), std::memory_order_relaxed);
    m_.unlock();
  }
  void drain_pending() {
    while (pending_.load() && m_.try_lock()) {
      owner_.store(std::this_thread::get_id(), std::memory_order_relaxed);
      pending_.store(false);
      drain_();
      release();
    }
  }

  std::function<void()> drain_;
  std::mutex m_;
  std::atomic<std::thread::id> owner_{};
  std::atomic<bool> pending_{false};
};

/// A controller's orderly stop of the answers its listener computes (its deactivate):
/// `answering` set false under the guard, so that the drain touches nothing more; then the
/// reader's listener cleared outside the guard (that returns once no answer runs any more, and an
/// answer running may need the guard); then the guard taken again, for the last acts.
template <class Reader>
std::unique_lock<LoopGuard> stop_answering(LoopGuard& guard, bool& answering, Reader& reader) {
  {
    std::lock_guard lock(guard);
    answering = false;
  }
  reader.clear_listener();
  return std::unique_lock(guard);
}

}  // namespace lmt::service

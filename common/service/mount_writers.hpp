#pragma once
// The liveliness of one mount's writers on a topic that every mount of a domain shares (a fleet,
// DESIGN.md §4: topics keyed by mount_id). A reader's liveliness status counts every writer of the
// topic, of every mount: with two mounts, a plant would report another mount's controller lost,
// and a controller would not see its own plant go while another mount's is alive. This keeps the
// writers that wrote samples of this mount (by the samples' publication handles) and counts those
// alive. Thread-safe: wrote() on the thread that takes, changed() on the listener's.
#include <dds/dds.h>

#include <atomic>
#include <map>
#include <mutex>

namespace lmt::service {

class MountWriters {
 public:
  /// A sample of this mount came from `writer`.
  void wrote(dds_instance_handle_t writer) {
    std::lock_guard<std::mutex> l(m_);
    const auto [it, added] = writers_.emplace(writer, true);
    if (added || !it->second) {
      it->second = true;  // a sample proves it alive
      recount();
    }
  }
  /// From the reader's liveliness_changed listener: true when the writer that changed is one of
  /// this mount's (its state is updated), false for another mount's or an unknown writer.
  bool changed(const dds_liveliness_changed_status_t& st) {
    std::lock_guard<std::mutex> l(m_);
    const auto it = writers_.find(st.last_publication_handle);
    if (it == writers_.end()) return false;
    if (st.alive_count_change > 0) it->second = true;
    else if (st.alive_count_change < 0 && st.not_alive_count_change > 0) it->second = false;  // lease lost
    else if (st.alive_count_change < 0 || st.not_alive_count_change < 0) writers_.erase(it);   // gone
    recount();
    return true;
  }
  /// This mount's writers alive now.
  int alive() const { return alive_.load(); }

 private:
  void recount() {
    int n = 0;
    for (const auto& [h, alive] : writers_) n += alive ? 1 : 0;
    alive_ = n;
  }
  std::mutex m_;
  std::map<dds_instance_handle_t, bool> writers_;
  std::atomic<int> alive_{0};
};

}  // namespace lmt::service

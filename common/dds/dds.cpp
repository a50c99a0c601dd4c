#include "dds/dds.hpp"

#include <atomic>

#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "dds/security.hpp"
#include "util/config.hpp"

namespace lmt::dds {

namespace {
bool realtime_receive = false;

std::string deploy_file_uri(const char* name) {
  const auto xml = default_deploy_dir() / name;
  if (!std::filesystem::exists(xml))
    throw ConfigError("DDS configuration '" + xml.string() + "' not found; set CYCLONEDDS_URI or LMT_DEPLOY_DIR");
  return "file://" + std::filesystem::absolute(xml).string();
}

/// Whether this process may create a SCHED_FIFO thread (as Cyclone would for its recv thread).
bool may_create_fifo_thread() {
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  sched_param p{};
  p.sched_priority = 1;
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
  pthread_attr_setschedparam(&attr, &p);
  pthread_t t;
  const int rc = pthread_create(&t, &attr, [](void*) -> void* { return nullptr; }, nullptr);
  pthread_attr_destroy(&attr);
  if (rc == 0) pthread_join(t, nullptr);
  return rc == 0;
}
}  // namespace

namespace {
std::atomic<bool> batching{false};
}  // namespace

void use_loopback_config() {
  static std::mutex mutex;  // lmt-drive's parts make their participants from their own threads
  std::lock_guard<std::mutex> lock(mutex);
  const char* uri = std::getenv("CYCLONEDDS_URI");
  std::string value = uri != nullptr && *uri != '\0' ? std::string(uri) : deploy_file_uri("cyclonedds.xml");
  if (realtime_receive && value.find("cyclonedds-rt.xml") == std::string::npos)
    value.append(1, ',').append(deploy_file_uri("cyclonedds-rt.xml"));
  if (write_batching() && value.find("cyclonedds-batch.xml") == std::string::npos)
    value.append(1, ',').append(deploy_file_uri("cyclonedds-batch.xml"));
  if (security_identity() && value.find("cyclonedds-secure.xml") == std::string::npos)
    value.append(1, ',').append(deploy_file_uri("cyclonedds-secure.xml"));  // DDS Security: see the file
  ::setenv("CYCLONEDDS_URI", value.c_str(), 1);
}


void use_write_batching() { batching.store(true); }

bool write_batching() { return batching.load(std::memory_order_relaxed); }

bool shared_memory() {
  const char* uri = std::getenv("CYCLONEDDS_URI");
  return uri != nullptr && std::string(uri).find("cyclonedds-shm.xml") != std::string::npos;
}

bool use_realtime_receive_thread() {
  if (!may_create_fifo_thread()) {
    spdlog::warn("--rt-recv: this process may not create SCHED_FIFO threads; Cyclone's receive thread keeps normal "
                 "scheduling (grant LimitRTPRIO=70 or CAP_SYS_NICE)");
    return false;
  }
  realtime_receive = true;
  return true;
}

namespace {
/// This process's threads (their kernel ids), from /proc/self/task.
std::vector<pid_t> own_threads() {
  std::vector<pid_t> ids;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/task", ec))
    ids.push_back(static_cast<pid_t>(std::strtol(e.path().filename().c_str(), nullptr, 10)));
  return ids;
}

std::string thread_name(pid_t tid) {
  std::ifstream f("/proc/self/task/" + std::to_string(tid) + "/comm");
  std::string name;
  std::getline(f, name);
  return name;
}

/// Over shared memory Cyclone 0.10 hands each sample to its reader on iceoryx's listener thread,
/// which iceoryx starts with the participant's domain and neither names nor lets Cyclone's
/// Threads configuration schedule: at normal priority it waits behind everything else, as the
/// receive thread would without --rt-recv (bench_loop: 20-54 misses in 30 000 steps against 0-17
/// over UDP). With --rt-recv the threads the first participant started that Cyclone did not name
/// (iceoryx's listener; its KeepAlive is named) get the receive thread's SCHED_FIFO 70.
void schedule_iceoryx_listener(const std::vector<pid_t>& before) {
  if (!realtime_receive || !shared_memory()) return;
  // Cyclone names its threads (gc, tev, recv, dq.builtins, dq.user) and iceoryx its KeepAlive; the
  // listener keeps its creator's name, the process's. (In lmt-drive a thread another part starts
  // meanwhile would look the same: its parts make their participants before their loops.)
  const std::string process = thread_name(static_cast<pid_t>(::getpid()));
  for (pid_t tid : own_threads()) {
    if (std::find(before.begin(), before.end(), tid) != before.end()) continue;
    const std::string name = thread_name(tid);
    if (name != process) continue;  // Cyclone's own (named), or not this process's
    sched_param p{};
    p.sched_priority = 70;
    if (::sched_setscheduler(tid, SCHED_FIFO, &p) == 0)
      spdlog::info("iceoryx listener thread {} at SCHED_FIFO 70 (shared memory, --rt-recv)", tid);
    else
      spdlog::warn("iceoryx listener thread {}: SCHED_FIFO 70 not permitted; it keeps normal scheduling", tid);
  }
}

void on_deadline(dds_entity_t, const dds_requested_deadline_missed_status_t st, void* arg) {
  static_cast<Listeners*>(arg)->deadline_missed(st);
}
void on_liveliness(dds_entity_t, const dds_liveliness_changed_status_t st, void* arg) {
  static_cast<Listeners*>(arg)->liveliness_changed(st);
}
void on_pub_matched(dds_entity_t, const dds_publication_matched_status_t st, void* arg) {
  static_cast<Listeners*>(arg)->publication_matched(st);
}
void on_sub_matched(dds_entity_t, const dds_subscription_matched_status_t st, void* arg) {
  static_cast<Listeners*>(arg)->subscription_matched(st);
}
void on_incompatible(dds_entity_t, const dds_requested_incompatible_qos_status_t st, void* arg) {
  static_cast<Listeners*>(arg)->requested_incompatible_qos(st);
}
void on_data_available(dds_entity_t, void* arg) { static_cast<Listeners*>(arg)->data_available(); }
}  // namespace

Listener::Listener(Listeners callbacks) : cb_(std::move(callbacks)), l_(dds_create_listener(&cb_)) {
  if (cb_.deadline_missed) dds_lset_requested_deadline_missed(l_, on_deadline);
  if (cb_.liveliness_changed) dds_lset_liveliness_changed(l_, on_liveliness);
  if (cb_.publication_matched) dds_lset_publication_matched(l_, on_pub_matched);
  if (cb_.subscription_matched) dds_lset_subscription_matched(l_, on_sub_matched);
  if (cb_.requested_incompatible_qos) dds_lset_requested_incompatible_qos(l_, on_incompatible);
  if (cb_.data_available) dds_lset_data_available(l_, on_data_available);
}

Listener::~Listener() { dds_delete_listener(l_); }

Participant::Participant(dds_domainid_t domain) {
  // One at a time in a process: lmt-drive's parts create theirs from their own threads, and
  // Cyclone 0.10.2 secured participants created concurrently on one domain fail ("get_identity_token:
  // Invalid handle provided": the domain's security plugins are set up by the first one).
  static std::mutex creating;
  std::lock_guard<std::mutex> lock(creating);
  use_loopback_config();
  Qos qos;
  const bool secured = apply_security(qos.get());  // DDS Security: dds/security.hpp
  static bool first = true;
  const std::vector<pid_t> before = first ? own_threads() : std::vector<pid_t>{};
  h_ = check(dds_create_participant(domain, secured ? qos.get() : nullptr, nullptr),
             secured ? "dds_create_participant (secured; Cyclone's log above says why)" : "dds_create_participant");
  if (std::exchange(first, false)) schedule_iceoryx_listener(before);
}

}  // namespace lmt::dds

namespace lmt::dds {

namespace {
std::string hex_of(const dds_guid_t& g) {
  static const char* hex = "0123456789abcdef";
  std::string s;
  for (unsigned char b : g.v) {
    s += hex[b >> 4];
    s += hex[b & 15];
  }
  return s;
}
}  // namespace

std::string writer_guid(dds_entity_t reader, dds_instance_handle_t publication) {
  dds_builtintopic_endpoint_t* ep = dds_get_matched_publication_data(reader, publication);
  if (ep == nullptr) return "unknown " + std::to_string(publication);
  std::string s = hex_of(ep->key);
  dds_builtintopic_free_endpoint(ep);
  return s;
}

std::string guid_of(dds_entity_t entity) {
  dds_guid_t g{};
  check(dds_get_guid(entity, &g), "dds_get_guid");
  return hex_of(g);
}

}  // namespace lmt::dds

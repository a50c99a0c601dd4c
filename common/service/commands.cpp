#include "service/commands.hpp"

#include <spdlog/spdlog.h>

#include "bus/codec.hpp"
#include "dds/security.hpp"
#include "util/log.hpp"

namespace lmt::service {

static_assert(static_cast<int>(supervisor::AckState::accepted) == lmt_ACK_ACCEPTED &&
              static_cast<int>(supervisor::AckState::in_progress) == lmt_ACK_IN_PROGRESS &&
              static_cast<int>(supervisor::AckState::complete) == lmt_ACK_COMPLETE &&
              static_cast<int>(supervisor::AckState::rejected) == lmt_ACK_REJECTED &&
              static_cast<int>(supervisor::AckState::failed) == lmt_ACK_FAILED &&
              static_cast<int>(supervisor::AckState::timeout) == lmt_ACK_TIMEOUT &&
              static_cast<int>(supervisor::AckState::superseded) == lmt_ACK_SUPERSEDED,
              "supervisor::AckState follows idl AckState");

namespace {
/// The GUID of the participant of the writer `publication` matched by `reader`, as hex.
std::string writer_participant(dds_entity_t reader, dds_instance_handle_t publication) {
  dds_builtintopic_endpoint_t* ep = dds_get_matched_publication_data(reader, publication);
  if (ep == nullptr) return "(unknown)";
  std::string hex = "participant ";
  for (std::size_t i = 0; i < sizeof ep->participant_key.v; ++i) {
    hex += fmt::format("{:02x}", ep->participant_key.v[i]);
    if (i % 4 == 3 && i + 1 < sizeof ep->participant_key.v) hex += ':';
  }
  if (const auto who = dds::identity_of_guid(ep->participant_key.v)) hex += " (identity '" + *who + "')";
  dds_builtintopic_free_endpoint(ep);
  return hex;
}
}  // namespace

CommandPort::CommandPort(bus::Bus& bus, std::string owner, std::string mount_id, const Clock& clock)
    : owner_(std::move(owner)),
      mount_id_(std::move(mount_id)),
      clock_(clock),
      reader_(bus.participant, bus.operator_command(), dds::qos::command()),
      writer_(bus.participant, bus.command_ack(), dds::qos::command()),
      desk_([this](const supervisor::Ack& a) { write(a); }, clock) {}

void CommandPort::write(const supervisor::Ack& a) {
  lmt_CommandAck m{};
  bus::put(m.mount_id, mount_id_, "CommandAck.mount_id");
  bus::put(m.command_id, a.command_id, "CommandAck.command_id");
  m.t_ns = clock_.now();
  bus::put(m.owner, owner_, "CommandAck.owner", bus::Oversize::truncate);
  m.state = static_cast<lmt_AckState>(a.state);
  m.expected_duration_s = a.expected_duration_s;
  bus::put(m.reason, a.reason, "CommandAck.reason", bus::Oversize::truncate);
  bus::put(m.sender, a.sender, "CommandAck.sender", bus::Oversize::truncate);
  bus::put(m.operator_name, a.operator_name, "CommandAck.operator_name", bus::Oversize::truncate);
  writer_.write(m);
}

void CommandPort::ack(const std::string& id, lmt_AckState state, const std::string& reason, double expected_s) {
  desk_.ack(id, static_cast<supervisor::AckState>(state), reason, expected_s);
}

std::size_t CommandPort::poll() {
  struct Pending {
    std::string id, sender, name, args, operator_name;
  };
  std::vector<Pending> pending;
  reader_.take_each_with_info([&](const lmt_OperatorCommand& c, const dds_sample_info_t& info) {
    if (mount_id_ != c.mount_id || !desk_.owns(c.name)) return;
    // A revoked identity (crl.pem, re-read when it changes: Cyclone keeps the handshakes it made
    // before) is refused here, its command never reaching the desk (issue 22).
    if (const auto who = dds::revoked_writer(reader_.handle(), info.publication_handle)) {
      const std::string id = c.command_id;
      const std::string reason = "identity '" + *who + "' is revoked (the keystore's crl.pem); nothing changed";
      spdlog::warn("command '{}' ({}) refused: from {}, revoked", bounded(c.name, 64), bounded(id, 64),
                   writer_participant(reader_.handle(), info.publication_handle));
      write(supervisor::Ack{id, dds::writer_guid(reader_.handle(), info.publication_handle),
                            supervisor::AckState::rejected, reason, 0, bus::str_or_empty(c.operator_name)});
      return;
    }
    // The sender is its writer's GUID, as this reader knows it from discovery, and not a name the
    // command carries: a name is whatever the sender (or a faulty copy of it) writes, whereas a
    // writer's GUID is unique on the domain, assigned by its own participant, and -- secured --
    // derived from the certificate the participant authenticated with. The sender knows its
    // own writer's GUID (dds::guid_of), so it can tell its acks from any other's.
    pending.push_back({c.command_id, dds::writer_guid(reader_.handle(), info.publication_handle), c.name, c.args,
                       bus::str_or_empty(c.operator_name)});
    // Cyclone 0.10 does not expose the sender's authenticated subject (README.md, DDS Security),
    // so the log names its writer's participant GUID and, secured, the identity whose
    // certificate that GUID derives from.
    spdlog::info("command '{}' ({}) by {} from {}, writer {}", pending.back().name, bounded(pending.back().id, 64),
                 supervisor::CommandDesk::operator_label(pending.back().operator_name),
                 writer_participant(reader_.handle(), info.publication_handle), pending.back().sender);
  });
  for (const auto& p : pending) desk_.handle(p.id, p.sender, p.name, p.args, p.operator_name);
  return pending.size();
}

}  // namespace lmt::service

#include "service/events.hpp"

#include <spdlog/spdlog.h>

namespace lmt::service {

EventPort::EventPort(Bus& bus, std::string source, std::string mount_id, const Clock& clock)
    : source_(std::move(source)),
      mount_id_(std::move(mount_id)),
      clock_(clock),
      writer_(bus.participant, bus.event, dds::qos::events()) {}

void EventPort::publish(lmt_EventSeverity severity, const std::string& code, const std::string& text) {
  const auto level = severity == lmt_EVENT_ERROR     ? spdlog::level::err
                     : severity == lmt_EVENT_WARNING ? spdlog::level::warn
                                                     : spdlog::level::info;
  spdlog::log(level, "event {}: {}", code, text);
  lmt_Event e{};
  e.mount_id = c_str(mount_id_);
  e.t_ns = clock_.started() ? clock_.now() : 0;
  e.source = c_str(source_);
  e.severity = severity;
  e.code = c_str(code);
  e.text = c_str(text);
  writer_.write(e);
}

}  // namespace lmt::service

#pragma once
// Events: what a daemon did by itself and why, for operators and the record (idl/lmt.idl Event).
// Each is logged as well, at the level of its severity.
#include <string>

#include "service/bus.hpp"
#include "util/clock.hpp"

namespace lmt::service {

class EventPort {
 public:
  EventPort(Bus& bus, std::string source, std::string mount_id, const Clock& clock);
  void info(const std::string& code, const std::string& text) { publish(lmt_EVENT_INFO, code, text); }
  void warning(const std::string& code, const std::string& text) { publish(lmt_EVENT_WARNING, code, text); }
  void error(const std::string& code, const std::string& text) { publish(lmt_EVENT_ERROR, code, text); }
  void publish(lmt_EventSeverity severity, const std::string& code, const std::string& text);

 private:
  std::string source_, mount_id_;
  const Clock& clock_;
  dds::Writer<lmt_Event> writer_;
};

}  // namespace lmt::service

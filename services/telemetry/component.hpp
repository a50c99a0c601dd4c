#pragma once
// lmt-telemetry's recorder as a component (service/component.hpp): every topic
// of its domain into SQLite (services/telemetry/recorder.cpp).
#include "service/component.hpp"

namespace lmt::daemons {

service::ComponentSpec recorder_component();

}  // namespace lmt::daemons

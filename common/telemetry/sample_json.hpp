#pragma once
// Any IDL sample as JSON, from the IDL's reflection (telemetry/schema.hpp) that the recorder's
// tables come from: one key per member in IDL order, with the IDL's name; a fixed array as a
// JSON array; an enum by its enumerator's short name (Enum::names: FAULT_OVERACCEL -> OVERACCEL),
// as lmtctl prints it; a null string as null. A member added to the IDL
// is in the JSON without code here (lmtctl's and lmt-web's recorder health: client/format.cpp).
#include <nlohmann/json.hpp>

#include "telemetry/schema.hpp"

namespace lmt::telemetry {

/// `sample`: the C struct of topic `t` (idlc's type, e.g. lmt_RecorderHealth).
nlohmann::ordered_json sample_json(const TopicSchema& t, const void* sample);

}  // namespace lmt::telemetry

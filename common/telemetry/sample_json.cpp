#include "telemetry/sample_json.hpp"

#include <string>

#include "telemetry/sample_read.hpp"

namespace lmt::telemetry {

namespace {

nlohmann::ordered_json element(const void* sample, const Field& f, std::size_t i) {
  switch (f.kind) {
    case Kind::Real: return detail::real_at(sample, f, i);
    case Kind::Bool: return detail::load<std::uint8_t>(sample, f.offset + i) != 0;
    case Kind::UInt: {
      const auto v = detail::integer_at(sample, f, i);
      return f.size == 8 ? nlohmann::ordered_json(static_cast<std::uint64_t>(v)) : nlohmann::ordered_json(v);
    }
    case Kind::Enum: {
      const auto v = detail::integer_at(sample, f, i);
      const Enum* e = find_enum(f.enum_type);
      if (e && v >= 0 && static_cast<std::size_t>(v) < e->names.size()) return e->names[static_cast<std::size_t>(v)];
      return v;  // a value the IDL does not name: the number itself
    }
    case Kind::Text: {
      const auto v = detail::text_at(sample, f);
      return v ? nlohmann::ordered_json(std::string(*v)) : nlohmann::ordered_json(nullptr);
    }
    default: return detail::integer_at(sample, f, i);
  }
}

}  // namespace

nlohmann::ordered_json sample_json(const TopicSchema& t, const void* sample) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const auto& f : t.fields) {
    if (f.count == 1 || f.kind == Kind::Text) {
      j[f.name] = element(sample, f, 0);
      continue;
    }
    nlohmann::ordered_json a = nlohmann::ordered_json::array();
    for (std::size_t i = 0; i < f.count; ++i) a.push_back(element(sample, f, i));
    j[f.name] = std::move(a);
  }
  return j;
}

}  // namespace lmt::telemetry
